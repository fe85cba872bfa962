#include "pipeline/skeleton/motion.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>

#include "pipeline/skeleton/ik.h"

namespace closecap::skeleton {
namespace {

constexpr double kDeg = M_PI / 180.0;

// Deterministic across platforms (std:: distributions are implementation-defined).
class Rng {
 public:
  explicit Rng(uint64_t seed) : s_(seed ^ 0x9E3779B97F4A7C15ull) {}
  uint64_t Next() {  // splitmix64
    uint64_t z = (s_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * ((Next() >> 11) * 0x1.0p-53); }

 private:
  uint64_t s_;
};

double MinJerk(double u) {
  u = std::min(1.0, std::max(0.0, u));
  return u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
}

Rigid3 RotationAbout(const Vec3& point, const Vec3& axis, double angle) {
  Quat q(Eigen::AngleAxisd(angle, axis.normalized()));
  return Rigid3(q, point - q * point);
}

Rigid3 Translation(const Vec3& t) { return Rigid3(Quat::Identity(), t); }

struct HandModel {
  double side = -1.0;  // -1 right (hand points along -x), +1 left
  int hand = -1;
  std::vector<FingerChain> chains;
  std::vector<std::string> arm_joints;
  Vec3 palm_point = Vec3::Zero();  // palm surface centre in the hand frame
};

// Mirrors right-hand angles (x, y, z) to the left hand (x, -y, -z).
Vec3 Side(const HandModel& h, double x_deg, double y_deg, double z_deg) {
  const double m = h.side < 0 ? 1.0 : -1.0;
  return Vec3(x_deg * kDeg, m * y_deg * kDeg, m * z_deg * kDeg);
}

// Finger postures (right-hand degrees; per chain joint).
struct FingerPosture {
  Vec3 thumb[3];
  Vec3 finger[3];
};
const FingerPosture kOpen = {{{0, -10, -10}, {0, 0, 0}, {0, 0, 0}}, {{0, 0, 5}, {0, 0, 5}, {0, 0, 3}}};
const FingerPosture kClosed = {{{10, 10, 45}, {0, 5, 55}, {0, 0, 75}}, {{0, 0, 88}, {0, 0, 105}, {0, 0, 75}}};
const FingerPosture kRelaxed = {{{0, 0, 10}, {0, 0, 15}, {0, 0, 15}}, {{0, 0, 20}, {0, 0, 30}, {0, 0, 15}}};

void SetFingers(const HandModel& h, const FingerPosture& p, JointAngles* a) {
  for (size_t c = 0; c < h.chains.size(); ++c) {
    const Vec3* src = c == 0 ? p.thumb : p.finger;
    for (size_t k = 0; k < h.chains[c].joints.size() && k < 3; ++k)
      (*a)[h.chains[c].joints[k]] = Side(h, src[k].x(), src[k].y(), src[k].z());
  }
}

Result<HandModel> MakeHand(const Skeleton& sk, const std::string& hand) {
  HandModel h;
  if (hand != "Right" && hand != "Left") return InvalidArgument("MotionOptions.hand must be Right or Left, got '" + hand + "'");
  h.side = hand == "Right" ? -1.0 : 1.0;
  CLOSECAP_ASSIGN_OR_RETURN(h.hand, sk.Require(hand + "Hand"));
  CLOSECAP_ASSIGN_OR_RETURN(h.chains, HandFingerChains(sk, hand));
  h.arm_joints = {hand + "Shoulder", hand + "Arm", hand + "ForeArm", hand + "Hand"};
  for (const auto& n : h.arm_joints) CLOSECAP_RETURN_IF_ERROR(sk.Require(n).status());
  Vec3 mcp = Vec3::Zero();
  for (size_t c = 1; c < h.chains.size(); ++c) mcp += sk.joints[h.chains[c].joints[0]].offset;
  mcp /= static_cast<double>(h.chains.size() - 1);
  const double scale = std::abs(mcp.x()) / 0.088;  // 1 for the adult hand
  h.palm_point = Vec3(0.58 * mcp.x(), -0.017 * scale, 0.0);
  return h;
}

}  // namespace

SignedDistanceFn SphereSdf(double radius) {
  return [radius](const Vec3& p) { return p.norm() - radius; };
}

SignedDistanceFn BoxSdf(const Vec3& half) {
  return [half](const Vec3& p) {
    Vec3 q = p.cwiseAbs() - half;
    return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
  };
}

SignedDistanceFn CylinderSdf(double radius, double half_height) {
  return [radius, half_height](const Vec3& p) {
    double dr = std::hypot(p.x(), p.y()) - radius;
    double dz = std::abs(p.z()) - half_height;
    return std::min(std::max(dr, dz), 0.0) + std::hypot(std::max(dr, 0.0), std::max(dz, 0.0));
  };
}

const char* MotionPhaseName(MotionPhase phase) {
  switch (phase) {
    case MotionPhase::kIdle: return "idle";
    case MotionPhase::kReach: return "reach";
    case MotionPhase::kApproach: return "approach";
    case MotionPhase::kGrasp: return "grasp";
    case MotionPhase::kManipulate: return "manipulate";
    case MotionPhase::kPlace: return "place";
    case MotionPhase::kRelease: return "release";
    case MotionPhase::kRetreat: return "retreat";
    case MotionPhase::kReturn: return "return";
    case MotionPhase::kStep: return "step";
  }
  return "unknown";
}

Status MotionOptions::Check() const {
  if (!(rate_hz > 0)) return InvalidArgument("MotionOptions.rate_hz must be > 0");
  if (hand != "Right" && hand != "Left") return InvalidArgument("MotionOptions.hand must be Right or Left");
  const double d[] = {idle_s, reach_s, approach_s, grasp_s, lift_s, manipulate_s,
                      place_s, release_s, retreat_s, return_s, end_idle_s};
  for (double x : d)
    if (!(x > 0)) return InvalidArgument("MotionOptions: every phase duration must be > 0 seconds");
  if (!(duration_jitter >= 0 && duration_jitter < 0.9))
    return InvalidArgument("MotionOptions.duration_jitter must be in [0, 0.9)");
  if (!(lift_height_m >= 0 && lift_height_m < 0.5)) return InvalidArgument("MotionOptions.lift_height_m must be in [0, 0.5)");
  if (!(approach_distance_m >= 0)) return InvalidArgument("MotionOptions.approach_distance_m must be >= 0");
  if (!(palm_clearance_m >= 0)) return InvalidArgument("MotionOptions.palm_clearance_m must be >= 0");
  if (!(place_offset_m >= 0)) return InvalidArgument("MotionOptions.place_offset_m must be >= 0");
  if (!(idle_sway_deg >= 0 && idle_sway_deg < 10)) return InvalidArgument("MotionOptions.idle_sway_deg must be in [0, 10)");
  if (!(step_length_m >= 0 && step_length_m < 0.7)) return InvalidArgument("MotionOptions.step_length_m must be in [0, 0.7)");
  if (!(step_s > 0)) return InvalidArgument("MotionOptions.step_s must be > 0");
  if (!(step_height_m >= 0 && step_height_m < 0.3)) return InvalidArgument("MotionOptions.step_height_m must be in [0, 0.3)");
  return Status::Ok();
}

Result<std::vector<FingerChain>> HandFingerChains(const Skeleton& sk, const std::string& hand) {
  std::vector<FingerChain> chains;
  for (const char* f : {"Thumb", "Index", "Middle", "Ring", "Pinky"}) {
    FingerChain c;
    const std::string base = hand + "Hand" + f;
    for (int k = 1; k <= 3; ++k) {
      CLOSECAP_ASSIGN_OR_RETURN(int j, sk.Require(base + std::to_string(k)));
      c.joints.push_back(j);
    }
    c.tip = base + "Tip";
    CLOSECAP_ASSIGN_OR_RETURN(c.tip_joint, sk.Require(c.tip));
    chains.push_back(c);
  }
  return chains;
}

Result<Motion> GenerateGraspMotion(const Skeleton& sk, const Rigid3& world_from_root0, const GraspObject& object,
                                   const MotionOptions& opt) {
  // The stance for everything after the optional step (the start pose otherwise).
  Rigid3 world_from_root = world_from_root0;
  CLOSECAP_RETURN_IF_ERROR(opt.Check());
  if (!object.signed_distance) return InvalidArgument("object '" + object.name + "': no signed distance function");
  CLOSECAP_ASSIGN_OR_RETURN(HandModel hm, MakeHand(sk, opt.hand));
  Rng rng(opt.seed);
  const std::string& hand = opt.hand;
  const Quat& root_q = world_from_root.rotation;
  const Vec3 up = root_q * Vec3::UnitY();
  const Vec3 fwd = root_q * Vec3::UnitZ();
  const Vec3 outward = root_q * Vec3(hm.side, 0, 0);  // towards the grasping hand's side
  const Rigid3& world_from_object0 = object.world_from_object;
  auto sdf_world = [&](const Rigid3& world_from_object, const Vec3& p) {
    return object.signed_distance(world_from_object.Inverse() * p);
  };

  // ---- Seeded variation.
  auto dur = [&](double d) { return d * rng.Uniform(1.0 - opt.duration_jitter, 1.0 + opt.duration_jitter); };
  const double approach_angle = (opt.approach_angle_deg + rng.Uniform(-1, 1) * opt.approach_jitter_deg) * kDeg;
  const double lift_h = opt.lift_height_m * rng.Uniform(0.75, 1.25);
  const double rot1 = opt.rotate_deg * kDeg * rng.Uniform(0.5, 1.0) * (rng.Uniform(0, 1) < 0.5 ? -1 : 1);
  const double tilt = opt.tilt_deg * kDeg * rng.Uniform(0.5, 1.0);
  const double place_dir = rng.Uniform(0, 2 * M_PI);
  const double place_r = opt.place_offset_m * std::sqrt(rng.Uniform(0, 1));
  const double place_rot = rng.Uniform(-0.5, 0.5) * std::abs(rot1);
  const double sway_phase[3] = {rng.Uniform(0, 2 * M_PI), rng.Uniform(0, 2 * M_PI), rng.Uniform(0, 2 * M_PI)};

  // ---- Grasp: hand joint pose in the world at the grasp.
  const Vec3 center = world_from_object0 * object.grasp_center;
  if (sdf_world(world_from_object0, center) >= 0)
    return InvalidArgument("object '" + object.name + "': grasp centre is not inside the object (signed distance " +
                           std::to_string(sdf_world(world_from_object0, center)) + " m)");
  // ---- Keyframe postures.
  JointAngles idle = sk.ZeroAngles();
  idle[sk.Find("RightArm")] = Vec3(0, 8 * kDeg, 78 * kDeg);
  idle[sk.Find("LeftArm")] = Vec3(0, -8 * kDeg, -78 * kDeg);
  idle[sk.Find("RightForeArm")] = Vec3(0, 12 * kDeg, 0);
  idle[sk.Find("LeftForeArm")] = Vec3(0, -12 * kDeg, 0);
  {
    SetFingers(hm, kRelaxed, &idle);
    auto o = MakeHand(sk, hand == "Right" ? "Left" : "Right");
    if (o.ok()) SetFingers(*o, kRelaxed, &idle);
  }
  ClampToLimits(sk, &idle);

  // ---- Optional step (full body): the grasping-side foot steps forward, the
  // pelvis moves half as far and drops just enough for both legs to reach.
  const bool stepping = opt.full_body && opt.step_length_m > 0;
  JointAngles idle_start = idle;
  std::vector<IkDof> leg_dofs;
  int step_foot = -1, stance_foot = -1;
  Rigid3 world_from_step_foot0, world_from_stance_foot;
  if (stepping) {
    const std::string other = hand == "Right" ? "Left" : "Right";
    CLOSECAP_ASSIGN_OR_RETURN(leg_dofs, FreeDofs(sk, {"LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg",
                                                      "RightFoot"}));
    CLOSECAP_ASSIGN_OR_RETURN(step_foot, sk.Require(hand + "Foot"));
    CLOSECAP_ASSIGN_OR_RETURN(stance_foot, sk.Require(other + "Foot"));
    CLOSECAP_ASSIGN_OR_RETURN(int upleg, sk.Require(hand + "UpLeg"));
    // Soft knees before stepping: a straight knee sits on its limit and at the
    // IK singularity, and could not start bending. Feet stay flat (the toes rise 0.5 mm).
    for (const char* side : {"Left", "Right"}) {
      idle_start[sk.Find(std::string(side) + "UpLeg")].x() = -3 * kDeg;
      idle_start[sk.Find(std::string(side) + "Leg")].x() = 6 * kDeg;
      idle_start[sk.Find(std::string(side) + "Foot")].x() = -3 * kDeg;
    }
    ClampToLimits(sk, &idle_start);
    const std::vector<Rigid3> fk0 = ForwardKinematics(sk, world_from_root0, idle_start);
    world_from_step_foot0 = fk0[step_foot];
    world_from_stance_foot = fk0[stance_foot];
    const double leg = (fk0[upleg].translation - fk0[step_foot].translation).norm();
    const double half = 0.5 * opt.step_length_m;
    const double drop = leg - std::sqrt(std::max(0.0, leg * leg - half * half)) + 0.015;
    world_from_root = Translation(half * fwd - drop * up) * world_from_root0;
    JointAngles seed = idle_start;
    IkGoal a{step_foot, Translation(opt.step_length_m * fwd) * world_from_step_foot0};
    IkGoal b{stance_foot, world_from_stance_foot};
    CLOSECAP_ASSIGN_OR_RETURN(IkResult legs, SolveIk(sk, world_from_root, seed, leg_dofs, {a, b}));
    if (legs.position_error_m > 0.002 || legs.rotation_error_rad > 2 * kDeg)
      return FailedPrecondition("a step of " + std::to_string(opt.step_length_m) +
                                " m is beyond the legs (residual " + std::to_string(legs.position_error_m * 1000) +
                                " mm)");
    for (const IkDof& d : leg_dofs) idle[d.joint] = legs.angles[d.joint];
  }

  // Hands resting on the support (filled below when MotionOptions::rest_hands_on_support applies):
  // rest[0] the grasping hand (pinned while idle), rest[1] the other hand (on the support all take).
  struct RestHand {
    HandModel model;
    std::vector<IkDof> dofs;
    Rigid3 world_from_hand;
  };
  std::vector<RestHand> rest;
  IkOptions ik_opt;
  CLOSECAP_ASSIGN_OR_RETURN(std::vector<IkDof> dofs, FreeDofs(sk, hm.arm_joints));
  if (opt.full_body) {
    CLOSECAP_ASSIGN_OR_RETURN(std::vector<IkDof> spine, FreeDofs(sk, {"Spine", "Spine1"}));
    for (IkDof& d : spine) d.weight = 0.25;
    dofs.insert(dofs.end(), spine.begin(), spine.end());
  }
  // A reach-forward start for the solver, so it does not begin from the hanging arm.
  JointAngles reach_seed = idle;
  reach_seed[sk.Find(hand + "Arm")] = Side(hm, 0, 55, 25);
  reach_seed[sk.Find(hand + "ForeArm")] = Side(hm, -40, 60, 0);
  ClampToLimits(sk, &reach_seed);

  auto solve_hand = [&](const Rigid3& world_from_hand, const JointAngles& start, const char* what) -> Result<JointAngles> {
    IkGoal goal;
    goal.joint = hm.hand;
    goal.world_from_target = world_from_hand;
    // Keep the posture continuous: take the solution from `start` (the previous
    // keyframe) when it converges, and only fall back to the canonical reach
    // posture when it does not; otherwise the smaller residual wins.
    IkResult best;
    bool have = false;
    // With the hands resting on the support the other hand stays on it (the
    // spine may only lean as far as that allows); when it cannot, it lifts.
    std::vector<IkDof> d_pin = dofs;
    std::vector<IkGoal> g_pin = {goal};
    if (rest.size() == 2) {
      d_pin.insert(d_pin.end(), rest[1].dofs.begin(), rest[1].dofs.end());
      g_pin.push_back(IkGoal{rest[1].model.hand, rest[1].world_from_hand});
    }
    for (int pinned = rest.size() == 2 ? 1 : 0; pinned >= 0; --pinned) {
    for (const JointAngles* s : std::vector<const JointAngles*>{&start, &reach_seed}) {
      CLOSECAP_ASSIGN_OR_RETURN(IkResult r, pinned ? SolveIk(sk, world_from_root, *s, d_pin, g_pin, ik_opt)
                                                   : SolveIk(sk, world_from_root, *s, dofs, {goal}, ik_opt));
      const double cost = r.position_error_m + 0.1 * r.rotation_error_rad;
      const double best_cost = best.position_error_m + 0.1 * best.rotation_error_rad;
      if (!have || cost < best_cost - 1e-9) {
        best = r;
        have = true;
      }
      if (best.position_error_m < 1e-4 && best.rotation_error_rad < 1e-3) break;
    }
    // Pinned: only an exact solution (a compromise would leave the grasping hand off its target).
    if (pinned ? best.position_error_m <= 2e-4 && best.rotation_error_rad <= 0.2 * kDeg
               : best.position_error_m <= 0.005 && best.rotation_error_rad <= 3 * kDeg)
      break;
    have = false;
    }
    if (best.position_error_m > 0.005 || best.rotation_error_rad > 3 * kDeg) {
      const Vec3 shoulder = ForwardKinematics(sk, world_from_root, idle)[sk.Find(hand + "Arm")].translation;
      return FailedPrecondition("object '" + object.name + "': " + what + " pose out of reach of the " + hand +
                                " hand (hand target " + std::to_string((world_from_hand.translation - shoulder).norm()) +
                                " m from the shoulder; residual " + std::to_string(best.position_error_m * 1000) +
                                " mm, " + std::to_string(best.rotation_error_rad / kDeg) + " deg)");
    }
    return best.angles;
  };
  auto look_at = [&](JointAngles* a, const Vec3& target) {
    if (!opt.full_body) return;
    auto dof = FreeDofs(sk, {"Neck", "Head"});
    if (!dof.ok()) return;
    for (IkDof& d : *dof) d.weight = (d.axis == 2) ? 0.05 : 1.0;  // little head roll
    const int head = sk.Find("Head");
    std::vector<Rigid3> fk = ForwardKinematics(sk, world_from_root, *a);
    const double dist = (target - fk[head].translation).norm();
    IkGoal g;
    g.joint = head;
    g.joint_from_point = Translation(Vec3(0, 0.0, dist));
    g.world_from_target = Translation(target);
    g.use_rotation = false;
    IkOptions o;
    o.max_iterations = 60;
    auto r = SolveIk(sk, world_from_root, *a, *dof, {g}, o);
    if (r.ok()) *a = r->angles;
  };

  // Side grasp for an approach angle: palm normal (from the object towards the
  // hand) turned `angle` from the actor's grasping side towards the actor.
  auto plan_side_grasp = [&](double angle) -> Result<std::pair<Rigid3, Vec3>> {
    Vec3 n = std::cos(angle) * outward - std::sin(angle) * fwd;
    n = (n - n.dot(up) * up).normalized();
    // First surface crossing along n from the centre.
    double lo = 0.0, hi = 0.0;
    for (double t = 0.002; t <= 1.0; t += 0.002) {
      if (sdf_world(world_from_object0, center + t * n) > 0) {
        hi = t;
        break;
      }
      lo = t;
    }
    if (hi == 0.0) return InvalidArgument("object '" + object.name + "': no surface within 1 m of the grasp centre");
    for (int i = 0; i < 50; ++i) {
      double mid = 0.5 * (lo + hi);
      (sdf_world(world_from_object0, center + mid * n) > 0 ? hi : lo) = mid;
    }
    const Vec3 surface = center + hi * n;
    // Lay the palm flat on the surface: face the local surface normal (from the
    // SDF gradient) when it is roughly horizontal, e.g. a box side met at an angle.
    {
      const double h = 1e-4;
      Vec3 g;
      for (int a = 0; a < 3; ++a)
        g[a] = sdf_world(world_from_object0, surface + h * Vec3::Unit(a)) -
               sdf_world(world_from_object0, surface - h * Vec3::Unit(a));
      if (g.norm() > 1e-12) {
        g.normalize();
        const Vec3 horizontal = g - g.dot(up) * up;
        if (std::abs(g.dot(up)) < 0.7 && horizontal.norm() > 1e-6 && horizontal.normalized().dot(n) > 0.3)
          n = horizontal.normalized();
      }
    }
    // Hand axes: +y (back of the hand) = n; fingers along -x (right) / +x (left); thumb (+z) up.
    Vec3 fingers = hm.side < 0 ? up.cross(n) : n.cross(up);
    Mat3 r;
    r.col(0) = hm.side < 0 ? Vec3(-fingers) : fingers;
    r.col(1) = n;
    r.col(2) = r.col(0).cross(r.col(1));
    Quat q(r);
    return std::make_pair(Rigid3(q, surface + opt.palm_clearance_m * n - q * hm.palm_point), n);
  };

  // Finger closing (see "Close each finger" below): `fk_of` gives the joint
  // poses of a posture (the stance's forward kinematics, or a trial hand pose
  // while a pinch grasp is searched).
  using FkFn = std::function<std::vector<Rigid3>(const JointAngles&)>;
  const FkFn fk_stance = [&](const JointAngles& a) { return ForwardKinematics(sk, world_from_root, a); };
  auto probe_distance = [&](const Vec3& p) {
    double d = sdf_world(world_from_object0, p) - opt.fingertip_clearance_m;
    if (object.world_support) d = std::min(d, object.world_support(p));
    return d;
  };
  using DistFn = std::function<double(const Vec3&)>;
  auto close_fingers_with = [&](const HandModel& hm, const DistFn& probe_distance, const JointAngles& grasp_open,
                                const FkFn& fk_of, std::vector<FingerContact>* contacts) {
  JointAngles grasp_closed = grasp_open;
  // Closing works like an "autograsp": all three joints of a chain flex together
  // along the open->closed synergy until a point of the finger (knuckles, tip,
  // or points along the bones) meets the surface. When a point on segment k
  // touches first, joints 0..k stop and the distal ones keep flexing, until the
  // tip touches (or everything is fully flexed, or the distal bone itself lies
  // on the surface). Points already inside at the open pose (the thumb base on
  // a large object) are ignored so they cannot block the closing.
  for (size_t c = 0; c < hm.chains.size(); ++c) {
    const FingerChain& ch = hm.chains[c];
    const Vec3* o = c == 0 ? kOpen.thumb : kOpen.finger;
    const Vec3* cl = c == 0 ? kClosed.thumb : kClosed.finger;
    // Probe points: (segment k from joint k to the next joint or the tip, fraction along it).
    const int seg_end[3] = {ch.joints[1], ch.joints[2], ch.tip_joint};
    struct Probe {
      int level;
      double t;
    };
    std::vector<Probe> probes;
    for (int k = 0; k < 3; ++k)
      for (double t : {0.25, 0.5, 0.75, 1.0}) probes.push_back({k, t});
    const int tip_probe = static_cast<int>(probes.size()) - 1;
    double closure[3] = {0, 0, 0};
    auto pose_with = [&](int first_free, double s) {
      JointAngles a = grasp_closed;
      for (int k = 0; k < 3; ++k) {
        const double sk_ = k < first_free ? closure[k] : s;
        Vec3 deg = o[k] + sk_ * (cl[k] - o[k]);
        a[ch.joints[k]] = Side(hm, deg.x(), deg.y(), deg.z());
      }
      ClampToLimits(sk, &a);
      return a;
    };
    auto probe_sdf = [&](const JointAngles& a) {
      std::vector<Rigid3> fk = fk_of(a);
      std::vector<double> d(probes.size());
      for (size_t i = 0; i < probes.size(); ++i) {
        const Vec3 from = fk[ch.joints[probes[i].level]].translation, to = fk[seg_end[probes[i].level]].translation;
        d[i] = probe_distance(from + probes[i].t * (to - from));
      }
      return d;
    };
    std::vector<bool> eligible(probes.size());
    {
      std::vector<double> d0 = probe_sdf(pose_with(0, 0.0));
      for (size_t i = 0; i < probes.size(); ++i) eligible[i] = d0[i] > 0 || static_cast<int>(i) == tip_probe;
    }
    // The touching probe on a free segment (the tip preferred), -1 if none.
    auto touching = [&](int first_free, double s) {
      std::vector<double> d = probe_sdf(pose_with(first_free, s));
      if (d[tip_probe] <= 0) return tip_probe;
      for (size_t i = 0; i < probes.size(); ++i) {
        // The distal bone may sink in a little (finger pulp is soft, ~1.5 mm) so
        // that the tip can still reach a surface the bone meets at an edge.
        const double allowed = probes[i].level == 2 ? -0.0015 : 0.0;
        if (eligible[i] && probes[i].level >= first_free && d[i] <= allowed) return static_cast<int>(i);
      }
      return -1;
    };
    FingerContact fc;
    fc.tip = ch.tip;
    int first_free = 0;
    double s_now = 0.0;
    while (first_free < 3) {
      const int now = touching(first_free, s_now);
      if (now == tip_probe || (now >= 0 && probes[now].level == 2 && first_free == 2)) break;  // cannot flex further
      if (now >= 0) {
        // A contact on the distal bone while proximal joints still move: keep
        // only the distal joint flexing (it may rotate the tip down onto the surface).
        first_free = std::min(2, probes[now].level + 1);
        continue;
      }
      double lo = s_now, hi = -1.0;
      for (double s = s_now + 0.01; s <= 1.0 + 1e-9; s += 0.01) {
        if (touching(first_free, std::min(s, 1.0)) >= 0) {
          hi = std::min(s, 1.0);
          break;
        }
        lo = std::min(s, 1.0);
      }
      if (hi < 0) {  // no contact up to full flexion

        for (int k = first_free; k < 3; ++k) closure[k] = 1.0;
        break;
      }
      for (int i = 0; i < 40; ++i) {
        double mid = 0.5 * (lo + hi);
        (touching(first_free, mid) >= 0 ? hi : lo) = mid;
      }
      const int k = touching(first_free, hi);

      // Rest on the outside end of the bracket (on, not in, the surface).
      for (int j = first_free; j < 3; ++j) closure[j] = lo;
      s_now = lo;
      if (k == tip_probe || (probes[k].level == 2 && first_free == 2)) break;
      first_free = std::min(2, probes[k].level + 1);
    }
    grasp_closed = pose_with(3, 0.0);
    fc.signed_distance_m = object.world_support
                               ? sdf_world(world_from_object0, fk_of(grasp_closed)[ch.tip_joint].translation)
                               : probe_sdf(grasp_closed)[tip_probe] + opt.fingertip_clearance_m;
    fc.touching = std::abs(fc.signed_distance_m - opt.fingertip_clearance_m) < 0.002;
    fc.closure = (closure[0] + closure[1] + closure[2]) / 3.0;
    contacts->push_back(fc);
  }
  return grasp_closed;
  };
  auto close_fingers = [&](const JointAngles& grasp_open, const FkFn& fk_of, std::vector<FingerContact>* contacts) {
    return close_fingers_with(hm, probe_distance, grasp_open, fk_of, contacts);
  };

  // Pinch grasp from above (thin objects lying on a surface): the fingers run
  // across the object's axis (turned `yaw` about the vertical), the palm faces
  // down; the palm height above the grasp centre and its offset along the
  // fingers are searched (fingers closed on a trial hand pose, no IK) for the
  // placement whose thumb, index and middle tips end closest to the surface.
  const bool pinch = object.pinch && !object.object_from_hand;
  auto plan_pinch_grasp = [&](double yaw) -> Result<std::pair<Rigid3, Vec3>> {
    Vec3 axis = world_from_object0.rotation * object.pinch_axis;
    axis -= axis.dot(up) * up;
    if (axis.norm() < 1e-6)
      return InvalidArgument("object '" + object.name + "': pinch_axis is vertical (a pinch grasp needs a lying object)");
    axis.normalize();
    Vec3 fingers = up.cross(axis);
    if (fingers.dot(fwd + 0.5 * outward) < 0) fingers = -fingers;
    fingers = Quat(Eigen::AngleAxisd(yaw, up)) * fingers;
    Mat3 r;
    r.col(0) = hm.side < 0 ? Vec3(-fingers) : fingers;
    r.col(1) = up;
    r.col(2) = r.col(0).cross(r.col(1));
    const Quat q(r);
    JointAngles open = reach_seed;
    SetFingers(hm, kOpen, &open);
    const std::vector<Rigid3> fk_open = ForwardKinematics(sk, Rigid3(), open);
    const Rigid3 hand_from_root0 = fk_open[hm.hand].Inverse();
    const std::vector<int> hand_joints = sk.Subtree(hm.hand);
    double best = 1e9;
    Rigid3 best_pose;
    for (double h = 0.014; h <= 0.06 + 1e-9; h += 0.002)
      for (double f = -0.09; f <= 0.03 + 1e-9; f += 0.004) {
        const Rigid3 world_from_hand(q, center + h * up + f * fingers - q * hm.palm_point);
        const Rigid3 trial_root = world_from_hand * hand_from_root0;
        const FkFn fk_trial = [&](const JointAngles& a) { return ForwardKinematics(sk, trial_root, a); };
        // The open hand must be clear of the object and the support.
        bool clear = true;
        for (int j : hand_joints)
          if (probe_distance(trial_root * fk_open[j].translation) < 0.004) clear = false;
        if (!clear) continue;
        std::vector<FingerContact> c;
        close_fingers(open, fk_trial, &c);
        double worst = 0;
        for (size_t k = 0; k < 3 && k < c.size(); ++k) worst = std::max(worst, std::abs(c[k].signed_distance_m));
        if (worst < best - 1e-5) {
          best = worst;
          best_pose = world_from_hand;
        }
      }
    if (best > 0.01)
      return FailedPrecondition("object '" + object.name + "': no pinch placement brings thumb, index and middle onto the surface (best " +
                                std::to_string(best * 1000) + " mm)");
    return std::make_pair(best_pose, up);
  };

  // ---- Hands resting on the support (MotionOptions::rest_hands_on_support).
  // rest[0]: the grasping hand (pinned while idle), rest[1]: the other hand (pinned all take).
  if (opt.rest_hands_on_support && opt.full_body && object.world_support && !stepping) {
    const auto& support = object.world_support;
    // Where the object may be put down (the full place offset, either turn).
    const Vec3 shift = place_r * (std::cos(place_dir) * fwd + std::sin(place_dir) * up.cross(fwd));
    const Rigid3 place_full[2] = {Translation(shift) * RotationAbout(center, up, place_rot) * world_from_object0,
                                  Translation(shift) * RotationAbout(center, up, -place_rot) * world_from_object0};
    // First point of the support straight below `p` (from 0.7 m above it, 1.5 m down).
    auto drop = [&](const Vec3& p, Vec3* hit) {
      const Vec3 start = p + (0.7 - p.dot(up) + world_from_root.translation.dot(up)) * up;
      for (double t = 0; t < 1.5;) {
        const double d = support(start - t * up);
        if (d < 1e-6) {
          *hit = start - t * up;
          return true;
        }
        t += std::max(d, 5e-4);
      }
      return false;
    };
    // The support's edge in front of the pelvis and its top height there.
    const Vec3 base = world_from_root.translation;
    double lo = -1, hi = -1;
    Vec3 hit;
    for (double d = 0; d <= 1.2 + 1e-9; d += 0.01) {
      if (drop(base + d * fwd, &hit)) {
        hi = d;
        break;
      }
      lo = d;
    }
    const auto other = MakeHand(sk, hand == "Right" ? "Left" : "Right");
    if (hi > 0 && lo >= 0 && other.ok()) {
      for (int i = 0; i < 30; ++i) {
        const double mid = 0.5 * (lo + hi);
        (drop(base + mid * fwd, &hit) ? hi : lo) = mid;
      }
      const double edge = hi;
      drop(base + (edge + 0.1) * fwd, &hit);
      const double top = hit.dot(up);
      // Finger postures laid from extended (MCP slightly hyperextended) towards relaxed.
      const FingerPosture extended = {{{0, -10, -10}, {0, 0, 0}, {0, 0, 0}}, {{0, 0, -15}, {0, 0, 0}, {0, 0, 0}}};
      const FingerPosture curled = {{{0, 0, 15}, {0, 0, 25}, {0, 0, 25}}, {{0, 0, 30}, {0, 0, 45}, {0, 0, 30}}};
      // Each finger flexes along extended -> curled until its surface (bone line
      // minus its radius) touches the support: it lies on the surface.
      auto lay_fingers = [&](const HandModel& H, const Rigid3& trial_root, JointAngles* a) {
        for (size_t c = 0; c < H.chains.size(); ++c) {
          const FingerChain& ch = H.chains[c];
          const Vec3* e = c == 0 ? extended.thumb : extended.finger;
          const Vec3* r = c == 0 ? curled.thumb : curled.finger;
          const double radius = c == 0 ? 0.0115 : 0.0095;
          auto set = [&](double u) {
            for (int k = 0; k < 3; ++k) {
              const Vec3 deg = e[k] + u * (r[k] - e[k]);
              (*a)[ch.joints[k]] = Side(H, deg.x(), deg.y(), deg.z());
            }
            ClampToLimits(sk, a);
          };
          auto gap = [&](double u) {
            set(u);
            const std::vector<Rigid3> fk = ForwardKinematics(sk, trial_root, *a);
            const int ends[4] = {ch.joints[0], ch.joints[1], ch.joints[2], ch.tip_joint};
            double g = 1e9;
            for (int k = 0; k < 3; ++k)
              for (double t : {0.0, 0.25, 0.5, 0.75, 1.0}) {
                if (k == 0 && t == 0.0) continue;  // the knuckle is inside the palm
                const Vec3 p = fk[ends[k]].translation + t * (fk[ends[k + 1]].translation - fk[ends[k]].translation);
                g = std::min(g, support(p) - radius);
              }
            return g;
          };
          double u_lo = 0, u_hi = -1;
          if (gap(0) > 0) {
            for (double u = 0.02; u <= 1.0 + 1e-9; u += 0.02) {
              if (gap(std::min(u, 1.0)) <= 0) {
                u_hi = std::min(u, 1.0);
                break;
              }
              u_lo = std::min(u, 1.0);
            }
            if (u_hi > 0)
              for (int i = 0; i < 30; ++i) {
                const double mid = 0.5 * (u_lo + u_hi);
                (gap(mid) > 0 ? u_lo : u_hi) = mid;
              }
          }
          set(u_hi > 0 ? u_lo : (gap(0) > 0 ? 1.0 : 0.0));
        }
      };
      // A resting hand: wrist `inset` past the edge, `lateral` out from the
      // midline, fingers turned `yaw` towards the midline and pitched down so
      // that the front of the palm touches the surface with the wrist raised.
      auto rest_pose_for = [&](const HandModel& H, double lateral, double inset, double yaw, JointAngles* a) -> Result<Rigid3> {
        const Vec3 out = root_q * Vec3(H.side, 0, 0);
        const double pitch = 8 * kDeg;
        const Vec3 f = std::cos(yaw) * fwd - std::sin(yaw) * out;
        const Vec3 fp = std::cos(pitch) * f - std::sin(pitch) * up;
        const Vec3 n = std::cos(pitch) * up + std::sin(pitch) * f;
        Mat3 r;
        r.col(0) = H.side < 0 ? Vec3(-fp) : fp;
        r.col(1) = n;
        r.col(2) = r.col(0).cross(r.col(1));
        const Quat q(r);
        Vec3 p = base + (edge + inset) * fwd + lateral * out;
        p += (top + 0.03 - p.dot(up)) * up;
        // Palm surface points (wrist to knuckles, across the knuckles): the lowest touches.
        const double kx = H.palm_point.x() / 0.58;
        double zmin = 1e9, zmax = -1e9;
        for (size_t c = 1; c < H.chains.size(); ++c) {
          zmin = std::min(zmin, sk.joints[H.chains[c].joints[0]].offset.z());
          zmax = std::max(zmax, sk.joints[H.chains[c].joints[0]].offset.z());
        }
        double low = 1e9;
        for (double ux : {0.0, 0.5, 1.0})
          for (double z : {zmin - 0.009, zmax + 0.009})
            low = std::min(low, support(Rigid3(q, p) * Vec3(ux * kx, H.palm_point.y(), z)));
        p -= low * up;
        const Rigid3 world_from_hand(q, p);
        JointAngles open = *a;
        SetFingers(H, kOpen, &open);
        const std::vector<Rigid3> fk_open = ForwardKinematics(sk, Rigid3(), open);
        const Rigid3 trial_root = world_from_hand * fk_open[H.hand].Inverse();
        lay_fingers(H, trial_root, a);
        // Clear of the object where it rests and where it is put down.
        const std::vector<Rigid3> fk = ForwardKinematics(sk, trial_root, *a);
        for (int j : sk.Subtree(H.hand))
          if (sdf_world(world_from_object0, fk[j].translation) < 0.03 ||
              sdf_world(place_full[0], fk[j].translation) < 0.03 || sdf_world(place_full[1], fk[j].translation) < 0.03)
            return FailedPrecondition("rest too close to the object");
        for (const auto& other_object : object.keep_clear)
          for (int j : sk.Subtree(H.hand))
            if (other_object(fk[j].translation) < 0.10) return FailedPrecondition("rest too close to another object");
        return world_from_hand;
      };
      // Placements, most natural first: in front of the shoulder, then further
      // out (beside the grasped object, which is usually in front of its hand:
      // the reach need not pass over it), then nearer the midline.
      // The other hand: in front of its shoulder, or further out when the grasping hand rests near the midline.
      const std::vector<double> laterals[2] = {{0.17, 0.22, 0.27, 0.12, 0.07, 0.03, -0.01, -0.05}, {0.17, 0.22, 0.12, 0.27}};
      const double insets[] = {0.02, -0.03};
      JointAngles rest_idle = idle;
      bool ok = true;
      std::vector<Vec3> placed;
      for (int k = 0; k < 2 && ok; ++k) {
        RestHand rh;
        rh.model = k == 0 ? hm : *other;
        const std::vector<std::string>& arm = rh.model.arm_joints;
        auto d = FreeDofs(sk, arm);
        if (!d.ok()) { ok = false; break; }
        rh.dofs = *d;
        JointAngles seed_fwd = rest_idle;
        seed_fwd[sk.Find(arm[1])] = Side(rh.model, 0, 55, 25);
        seed_fwd[sk.Find(arm[2])] = Side(rh.model, -40, 60, 0);
        ClampToLimits(sk, &seed_fwd);
        bool found = false;
        for (double lateral : laterals[k]) {
          for (double inset : insets) {
            JointAngles a = rest_idle;
            auto w = rest_pose_for(rh.model, lateral, inset, 15 * kDeg, &a);
            if (!w.ok()) continue;
            bool apart = true;
            for (const Vec3& o : placed) apart &= (o - w->translation).norm() > 0.13;
            if (!apart) continue;
            IkGoal g{rh.model.hand, *w};
            IkResult best;
            bool have = false;
            for (const JointAngles* s : {&a, &seed_fwd}) {
              JointAngles start = *s;
              for (const FingerChain& ch : rh.model.chains)
                for (int j : ch.joints) start[j] = a[j];
              auto r = SolveIk(sk, world_from_root, start, rh.dofs, {g});
              if (r.ok() && (!have || r->position_error_m < best.position_error_m)) {
                best = *r;
                have = true;
              }
            }
            if (!have || best.position_error_m > 0.002 || best.rotation_error_rad > 2 * kDeg) continue;
            rest_idle = best.angles;
            rh.world_from_hand = *w;
            placed.push_back(w->translation);
            found = true;
            break;
          }
          if (found) break;
        }
        if (!found) ok = false;
        else rest.push_back(rh);
      }
      if (ok) {
        idle = rest_idle;
        ClampToLimits(sk, &idle);
        // The reach starts with the other arm already resting.
        for (const IkDof& d : rest[1].dofs) reach_seed[d.joint] = idle[d.joint];
        for (const FingerChain& ch : rest[1].model.chains)
          for (int j : ch.joints) reach_seed[j] = idle[j];
      } else {
        rest.clear();
      }
    }
  }
  const bool resting = !rest.empty();

  // The seeded approach angle first; when the wrist cannot take that
  // orientation, other angles in 15 degree steps (closest first), so objects
  // near the body's midline or far to the side are still grasped.
  std::vector<double> angles = {approach_angle};
  for (int k = 1; k <= 8; ++k)
    for (double sgn : {1.0, -1.0}) {
      const double a = approach_angle + sgn * k * 15 * kDeg;
      if (a >= -30 * kDeg && a <= 120 * kDeg) angles.push_back(a);
    }
  if (object.object_from_hand) angles.resize(1);
  if (pinch) angles = {0.0, 15 * kDeg, -15 * kDeg, 30 * kDeg, -30 * kDeg};  // finger yaw offsets
  JointAngles reach_start = reach_seed;
  SetFingers(hm, kOpen, &reach_start);
  Rigid3 world_from_hand_grasp;
  Vec3 palm_normal;  // from the object towards the hand
  JointAngles pre, grasp_open;
  Status first_failure = Status::Ok();
  bool grasp_found = false;
  for (double angle : angles) {
    if (object.object_from_hand) {
      world_from_hand_grasp = world_from_object0 * *object.object_from_hand;
      palm_normal = world_from_hand_grasp.rotation * Vec3::UnitY();
    } else {
      CLOSECAP_ASSIGN_OR_RETURN(auto g, pinch ? plan_pinch_grasp(angle) : plan_side_grasp(angle));
      world_from_hand_grasp = g.first;
      palm_normal = g.second;
    }
    const Rigid3 world_from_hand_pre = Translation(opt.approach_distance_m * palm_normal) * world_from_hand_grasp;
    auto p = solve_hand(world_from_hand_pre, reach_start, "pre-grasp");
    auto g = p.ok() ? solve_hand(world_from_hand_grasp, *p, "grasp") : Result<JointAngles>(p.status());
    if (!g.ok()) {
      if (first_failure.ok()) first_failure = g.status();
      continue;
    }
    pre = *p;
    grasp_open = *g;
    grasp_found = true;
    break;
  }
  if (!grasp_found) return first_failure;
  look_at(&pre, center);
  look_at(&grasp_open, center);

  // ---- Close each finger until its tip reaches the surface.
  Motion motion;
  motion.rate_hz = opt.rate_hz;
  motion.hand = hand;
  const JointAngles grasp_closed = close_fingers(grasp_open, fk_stance, &motion.contacts);

  // ---- Manipulation keyframes: the object follows the hand rigidly.
  const std::vector<Rigid3> fk_grasp = ForwardKinematics(sk, world_from_root, grasp_closed);
  const Rigid3 hand_from_object = fk_grasp[hm.hand].Inverse() * world_from_object0;
  motion.object_from_hand = hand_from_object.Inverse();
  auto hand_for_object = [&](const Rigid3& world_from_object) { return world_from_object * motion.object_from_hand; };

  JointAngles fingers_closed = grasp_closed;
  auto with_closed_fingers = [&](JointAngles a) {
    for (const FingerChain& ch : hm.chains)
      for (int j : ch.joints) a[j] = fingers_closed[j];
    return a;
  };
  // The sampled rotation/tilt may ask more of the wrist than its limits allow;
  // then the manipulation is scaled down (and the turn direction flipped) until
  // every keyframe is reachable, rather than failing the take.
  // (A palm facing down, as in a pinch grasp: tilt about the fingers' direction.)
  const Vec3 tilt_axis = up.cross(palm_normal).norm() > 1e-6
                             ? Vec3(up.cross(palm_normal).normalized())
                             : Vec3(world_from_hand_grasp.rotation * Vec3::UnitX());
  const Vec3 place_shift_full = place_r * (std::cos(place_dir) * fwd + std::sin(place_dir) * up.cross(fwd));
  const std::pair<double, double> attempts[] = {{1, 1}, {1, -1}, {0.6, 1}, {0.6, -1}, {0.3, 1}, {0.0, 1}};
  JointAngles lift, tilted, place;
  Rigid3 world_from_object_lift, world_from_object_tilt, world_from_object_place;
  Status last = Status::Ok();
  bool planned = false;
  for (const auto& [k, sign] : attempts) {
    world_from_object_lift = Translation(lift_h * (0.25 + 0.75 * k) * up) * RotationAbout(center, up, sign * k * rot1) *
                             world_from_object0;
    const Vec3 center_lift = world_from_object_lift * object.grasp_center;
    world_from_object_tilt =
        Translation(0.03 * k * fwd) * RotationAbout(center_lift, tilt_axis, -k * tilt) * world_from_object_lift;
    world_from_object_place =
        Translation(k * place_shift_full) * RotationAbout(center, up, sign * k * place_rot) * world_from_object0;
    auto l = solve_hand(hand_for_object(world_from_object_lift), grasp_closed, "lift");
    if (!l.ok()) { last = l.status(); continue; }
    auto t = solve_hand(hand_for_object(world_from_object_tilt), *l, "tilt");
    if (!t.ok()) { last = t.status(); continue; }
    auto p = solve_hand(hand_for_object(world_from_object_place), grasp_closed, "place");
    if (!p.ok()) { last = p.status(); continue; }
    lift = with_closed_fingers(*l);
    tilted = with_closed_fingers(*t);
    place = with_closed_fingers(*p);
    planned = true;
    motion.manipulation_scale = k;
    break;
  }
  if (!planned) return last;
  look_at(&lift, world_from_object_lift * object.grasp_center);
  look_at(&tilted, world_from_object_tilt * object.grasp_center);
  look_at(&place, world_from_object_place * object.grasp_center);
  JointAngles release = place;
  SetFingers(hm, kOpen, &release);
  const Rigid3 world_from_hand_place = ForwardKinematics(sk, world_from_root, place)[hm.hand];
  const Vec3 palm_normal_place = world_from_hand_place.rotation * Vec3::UnitY();
  CLOSECAP_ASSIGN_OR_RETURN(
      JointAngles retreat,
      solve_hand(Translation(opt.approach_distance_m * palm_normal_place) * world_from_hand_place, release, "retreat"));
  SetFingers(hm, kOpen, &retreat);


  // ---- Segments.
  struct Segment {
    MotionPhase phase;
    double duration;
    const JointAngles* to;
    bool held;
    bool sway;
  };
  std::vector<Segment> segs = {
      {MotionPhase::kIdle, dur(opt.idle_s), stepping ? &idle_start : &idle, false, true},
      {MotionPhase::kReach, dur(opt.reach_s), &pre, false, false},
      {MotionPhase::kApproach, dur(opt.approach_s), &grasp_open, false, false},
      {MotionPhase::kGrasp, dur(opt.grasp_s), &grasp_closed, false, false},
      {MotionPhase::kManipulate, dur(opt.lift_s), &lift, true, false},
      {MotionPhase::kManipulate, dur(opt.manipulate_s), &tilted, true, false},
      {MotionPhase::kPlace, dur(opt.place_s), &place, true, false},
      {MotionPhase::kRelease, dur(opt.release_s), &release, false, false},
      {MotionPhase::kRetreat, dur(opt.retreat_s), &retreat, false, false},
      {MotionPhase::kReturn, dur(opt.return_s), &idle, false, false},
      {MotionPhase::kIdle, dur(opt.end_idle_s), &idle, false, true},
  };
  if (stepping) segs.insert(segs.begin() + 1, Segment{MotionPhase::kStep, dur(opt.step_s), &idle, false, false});
  // Samples the segments into frames.
  Rigid3 object_rest = world_from_object0;
  auto sample = [&](const std::vector<Segment>& segs, std::vector<MotionFrame>* frames) -> Status {
  frames->clear();
  object_rest = world_from_object0;
  double total = 0;
  for (const Segment& s : segs) total += s.duration;
  const int n_frames = static_cast<int>(std::floor(total * opt.rate_hz)) + 1;
  const int spine = sk.Find("Spine"), neck = sk.Find("Neck");
  size_t si = 0;
  double seg_start = 0.0;
  const JointAngles* from = stepping ? &idle_start : &idle;
  JointAngles legs_prev = idle_start;
  frames->reserve(n_frames);
  for (int i = 0; i < n_frames; ++i) {
    const double t = i / opt.rate_hz;
    while (si + 1 < segs.size() && t >= seg_start + segs[si].duration) {
      seg_start += segs[si].duration;
      from = segs[si].to;
      ++si;
    }
    const Segment& s = segs[si];
    const double u = std::min(1.0, (t - seg_start) / s.duration);
    const double w = MinJerk(u);
    MotionFrame f;
    f.time_s = t;
    f.phase = s.phase;
    f.world_from_root = (stepping && si == 0) ? world_from_root0 : world_from_root;
    f.angles.resize(sk.joints.size());
    for (size_t j = 0; j < sk.joints.size(); ++j) f.angles[j] = (1.0 - w) * (*from)[j] + w * (*s.to)[j];
    if (s.phase == MotionPhase::kStep) {
      // Pelvis glides forward; the stepping foot follows a min-jerk path with a
      // sin^2 lift; the stance foot stays put. Legs by IK from the previous frame.
      f.world_from_root = Interpolate(world_from_root0, world_from_root, w);
      const Vec3 lift_off = opt.step_height_m * std::pow(std::sin(M_PI * u), 2) * up;
      IkGoal a{step_foot, Translation(w * opt.step_length_m * fwd + lift_off) * world_from_step_foot0};
      IkGoal b{stance_foot, world_from_stance_foot};
      JointAngles start = f.angles;
      for (const IkDof& d : leg_dofs) start[d.joint] = legs_prev[d.joint];
      CLOSECAP_ASSIGN_OR_RETURN(IkResult legs, SolveIk(sk, f.world_from_root, start, leg_dofs, {a, b}));
      for (const IkDof& d : leg_dofs) f.angles[d.joint] = legs.angles[d.joint];
      legs_prev = legs.angles;
    }
    if (s.sway && opt.idle_sway_deg > 0) {
      // Breathing-like sway that fades in and out (zero value and slope at the segment ends).
      const double env = std::pow(std::sin(M_PI * u), 2);
      const double a = opt.idle_sway_deg * kDeg * env;
      if (spine >= 0) {
        f.angles[spine].x() += a * std::sin(2 * M_PI * 0.3 * t + sway_phase[0]);
        f.angles[spine].z() += 0.5 * a * std::sin(2 * M_PI * 0.2 * t + sway_phase[1]);
      }
      if (neck >= 0) f.angles[neck].y() += a * std::sin(2 * M_PI * 0.25 * t + sway_phase[2]);
    }
    ClampToLimits(sk, &f.angles);
    f.object_held = s.held;
    if (s.held) {
      f.world_from_object = ForwardKinematics(sk, world_from_root, f.angles)[hm.hand] * hand_from_object;
      object_rest = f.world_from_object;
    } else {
      f.world_from_object = object_rest;
    }
    frames->push_back(std::move(f));
  }
  return Status::Ok();
  };

  // With a support (the table top, which the actor reaches over from beside
  // it) the hand must not sweep through it between the idle pose and the
  // pre-grasp: the reach and the return then pass a raised pose in front of
  // the body; a few are tried and the first whose hand, fingers and forearm
  // (as capsules) stay clear of the support all take is used.
  if (!object.world_support) {
    CLOSECAP_RETURN_IF_ERROR(sample(segs, &motion.frames));
  } else {
    const int forearm = sk.Find(hand + "ForeArm");
    std::vector<std::pair<int, double>> parts = {{forearm, 0.035}, {hm.hand, 0.02}};  // joint, capsule radius
    for (const FingerChain& ch : hm.chains) {
      for (int j : ch.joints) parts.push_back({j, 0.009});
      parts.push_back({ch.tip_joint, 0.007});  // the pulp beside the tip's end site
    }
    auto clearance = [&](const std::vector<MotionFrame>& frames) {
      double worst = 1e9;
      for (const MotionFrame& f : frames) {
        // Between idle and the pre-grasp (at the object the fingers may rest on the support).
        if (f.phase != MotionPhase::kIdle && f.phase != MotionPhase::kReach && f.phase != MotionPhase::kReturn) continue;
        // A resting hand is pinned to its (clear) rest pose while idle, below.
        if (resting && f.phase == MotionPhase::kIdle) continue;
        const std::vector<Rigid3> fk = ForwardKinematics(sk, f.world_from_root, f.angles);
        for (const auto& [j, r] : parts) {
          double c = object.world_support(fk[j].translation) - r;
          // From a rest beside the object the hand must not sweep through it either.
          if (resting) c = std::min(c, sdf_world(f.world_from_object, fk[j].translation) - r);
          worst = std::min(worst, c);
        }
      }
      return worst;
    };
    std::vector<MotionFrame> best_frames;
    double best = -1e9;
    CLOSECAP_RETURN_IF_ERROR(sample(segs, &best_frames));
    best = clearance(best_frames);
    const Rigid3 pre_hand = ForwardKinematics(sk, world_from_root, pre)[hm.hand];
    const Quat idle_hand = ForwardKinematics(sk, world_from_root, idle)[hm.hand].rotation;
    const Vec3 rest_hand = ForwardKinematics(sk, world_from_root, idle)[hm.hand].translation;
    Vec3 horiz = pre_hand.translation - world_from_root.translation;
    horiz = (horiz - horiz.dot(up) * up).normalized();
    const std::vector<IkDof> all_dofs = dofs;
    CLOSECAP_ASSIGN_OR_RETURN(std::vector<IkDof> arm_dofs, FreeDofs(sk, hm.arm_joints));
    // Candidate paths: raised poses (distance in front of the pelvis, height
    // above the support, fingers hanging down as at idle or turned as at the
    // pre-grasp), passed in order on the reach and in reverse on the return.
    // With the hands resting on the support (`resting`): `forward` is the
    // fraction of the way from the resting hand to the pre-grasp instead, the
    // hand first lifts off the surface, and the direct path is not used (it
    // would drag the hand over the surface).
    struct Via { double forward, height; bool fingers_down; };
    const std::vector<std::vector<Via>> rest_paths = {
        {{0.0, 0.06, true}},
        {{0.0, 0.06, true}, {0.5, 0.12, false}},
        {{0.0, 0.1, true}},
        {{0.0, 0.08, true}, {0.4, 0.18, false}},
        {{0.0, 0.1, true}, {0.5, 0.25, false}},
        {{0.0, 0.1, true}, {1.0, 0.22, false}},
        {{0.0, 0.08, true}, {0.6, 0.2, false}, {1.0, 0.2, false}},
        {{0.0, 0.12, true}, {0.5, 0.3, false}, {1.0, 0.25, false}},
    };
    const double direct = best;
    std::vector<MotionFrame> direct_frames;
    if (resting) {
      direct_frames = best_frames;
      best = -1e9;
    }
    const std::vector<std::vector<Via>> paths = resting ? rest_paths : std::vector<std::vector<Via>>{
        {{0.15, 0.25, true}, {0.25, 0.2, false}},
        {{0.05, 0.2, true}, {0.2, 0.25, false}},
        {{0.0, 0.15, true}, {0.1, 0.3, true}, {0.25, 0.25, false}},
        {{0.15, 0.3, true}, {0.3, 0.25, false}},
        {{0.2, 0.25, true}},
        {{0.1, 0.3, true}, {0.2, 0.3, false}, {0.3, 0.2, false}},
    };
    std::vector<JointAngles> raised(8), raised_back(8);
    for (const auto& path : paths) {
      if (best >= 0) break;
      bool ok = true;
      JointAngles start = pre;
      for (size_t k = 0; k < path.size() && ok; ++k) {
        const Via& v = path[k];
        Vec3 p = world_from_root.translation + v.forward * horiz;
        if (resting) p = rest_hand + v.forward * (pre_hand.translation - rest_hand);
        p += (v.height - object.world_support(p)) * up;
        dofs = arm_dofs;  // the spine keeps the pre-grasp lean: a twist would swing the other arm
        auto r = solve_hand(Rigid3(v.fingers_down ? idle_hand : pre_hand.rotation, p), start, "raised");
        dofs = all_dofs;
        if (!r.ok()) ok = false;
        else {
          raised[k] = *r;
          if (resting && v.fingers_down)  // lifting off: the fingers open only once the hand is clear
            for (const FingerChain& ch : hm.chains)
              for (int j : ch.joints) raised[k][j] = idle[j];
          raised_back[k] = raised[k];
          if (resting) {
            for (const FingerChain& ch : hm.chains)
              for (int j : ch.joints) raised_back[k][j] = idle[j];
          } else {
            SetFingers(hm, kRelaxed, &raised_back[k]);
          }
          start = raised[k];
        }
      }
      if (!ok) continue;
      std::vector<Segment> via_segs = segs;
      const size_t reach = stepping ? 2 : 1;
      const double n = static_cast<double>(path.size() + 1);
      via_segs[reach].duration /= n;
      for (size_t k = 0; k < path.size(); ++k)
        via_segs.insert(via_segs.begin() + reach + k, Segment{MotionPhase::kReach, via_segs[reach + k].duration, &raised[k], false, false});
      const size_t ret = via_segs.size() - 2;
      via_segs[ret].duration /= n;
      for (size_t k = 0; k < path.size(); ++k)
        via_segs.insert(via_segs.begin() + ret + k,
                        Segment{MotionPhase::kReturn, via_segs[ret + k].duration, &raised_back[path.size() - 1 - k], false, false});
      std::vector<MotionFrame> frames;
      CLOSECAP_RETURN_IF_ERROR(sample(via_segs, &frames));
      const double c = clearance(frames);
      if (c > best) {
        best = c;
        best_frames = std::move(frames);
      }
    }
    if (resting && best < 0 && direct > best) {
      best = direct;
      best_frames = std::move(direct_frames);
    }
    if (best < 0)
      return FailedPrecondition("object '" + object.name + "': the " + hand + " hand cannot reach it without passing " +
                                std::to_string(-best * 1000) + (resting ? " mm into the support or the object" : " mm into the support"));
    motion.frames = std::move(best_frames);
  }
  if (resting) {
    // The resting hands stay put on the support while the spine sways or
    // leans: the other hand all take, the grasping hand while idle (its pose
    // there differs from the rest only by the sway). Each frame's arm angles by
    // IK from the previous frame's.
    std::vector<JointAngles> pin_prev(rest.size(), idle);
    IkOptions o;
    o.max_iterations = 30;
    for (MotionFrame& f : motion.frames) {
      for (size_t k = 0; k < rest.size(); ++k) {
        if (k == 0 && f.phase != MotionPhase::kIdle) {
          pin_prev[k] = f.angles;
          continue;
        }
        JointAngles start = f.angles;
        for (const IkDof& d : rest[k].dofs) start[d.joint] = pin_prev[k][d.joint];
        IkGoal g{rest[k].model.hand, rest[k].world_from_hand};
        CLOSECAP_ASSIGN_OR_RETURN(IkResult r, SolveIk(sk, f.world_from_root, start, rest[k].dofs, {g}, o));
        for (const IkDof& d : rest[k].dofs) f.angles[d.joint] = r.angles[d.joint];
        pin_prev[k] = f.angles;
        if (k == 1)  // its fingers keep lying on the surface (the keyframes were planned with relaxed ones)
          for (const FingerChain& ch : rest[k].model.chains)
            for (int j : ch.joints) f.angles[j] = idle[j];
      }
    }
  }
  motion.world_from_object_placed = motion.frames.empty() ? object_rest : motion.frames.back().world_from_object;
  return motion;
}

std::vector<std::vector<Rigid3>> SensorTrajectories(const Skeleton& sk, const MarkerSet& ms, const Motion& motion) {
  std::vector<std::vector<Rigid3>> out;
  out.reserve(motion.frames.size());
  for (const MotionFrame& f : motion.frames)
    out.push_back(SensorPoses(ms, ForwardKinematics(sk, f.world_from_root, f.angles)));
  return out;
}

std::vector<std::vector<Rigid3>> AddSensorNoise(const std::vector<std::vector<Rigid3>>& tracks, double position_sigma_m,
                                                double rotation_sigma_rad, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<std::vector<Rigid3>> out = tracks;
  for (auto& frame : out)
    for (Rigid3& p : frame) {
      p.translation += position_sigma_m * Vec3(n01(rng), n01(rng), n01(rng));
      const Vec3 dr = rotation_sigma_rad * Vec3(n01(rng), n01(rng), n01(rng));
      if (dr.norm() > 0) p.rotation = (Quat(Eigen::AngleAxisd(dr.norm(), dr.normalized())) * p.rotation).normalized();
    }
  return out;
}

}  // namespace closecap::skeleton
