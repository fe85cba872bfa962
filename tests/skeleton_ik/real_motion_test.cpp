// The actor IK on real human motion: CMU subject 131 trial 01 (start, walk,
// stop; tests/data/mocap/131_01.bvh) retargeted to configs/skeletons/adult.yaml,
// turned into the full-body rig's sensors (configs/marker_sets/full_body.yaml)
// by forward kinematics with the LIBERTY noise model, solved with ActorSolver,
// and the recovered joints compared with the retargeted truth.
//
// Retargeting transfers world-frame segment orientations, not Euler channels:
// the two skeletons' rest poses differ (CMU's arms hang and its legs splay
// 20 deg outwards; ours is a T-pose with straight legs), their axes and
// rotation orders differ, and CMU has joints we do not (lowerback, lowerneck,
// LHipJoint, the wrists' twist joint, toes). For each of our segments mapped to
// a CMU segment, world_from_ours(t) = world_from_cmu(t) * cmu_from_ours, where
// cmu_from_ours is fixed: identity along the spine (both upright at rest), and
// for the limbs the least rotation that turns our rest bone direction onto
// CMU's (so our T-pose arm, rotated down to CMU's hanging rest, matches it).
// The arms are the exception: CMU's elbows have 3 channels, so its upper arms
// carry an arbitrary twist; ours take the twist that puts the forearm in the
// elbow's bending plane (positions), and the forearm the twist that brings the
// hand's orientation nearest CMU's (our wrists do not twist). Our local
// angles follow top-down from the clamped parent, the nearest inside our joint
// limits by a search that starts from the last frame (our hanging arms sit at
// their Euler order's singularity): the truth is our skeleton's motion, the
// nearest it can come to CMU's. What cannot map stays at rest: the fingers
// (CMU has one "fingers" and one "thumb" bone per hand, no phalanges), and
// the root carries the pelvis (the solver never moves the Hips joint's angles).
//
// Tolerances come from the LIBERTY noise (3-D RMS 1.23 mm, 0.26 deg) where a
// sensor observes; where none does (no pelvis sensor: the pelvis-spine split;
// no right forearm sensor: the right elbow's swivel) the error is the priors'
// choice, bounded by geometry, and a rig with those two sensors added shows
// the same solver recovering them.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <set>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/skeleton/bvh.h"
#include "stages/skeleton_ik/actor_ik.h"

namespace closecap::actor {
namespace {

constexpr double kDeg = M_PI / 180.0;
// LIBERTY noise per axis (FIELD_NOTES, docs/ground_truth.md).
constexpr double kPosSigmaM = 0.71e-3;
constexpr double kRotSigmaRad = 0.15 * kDeg;

// The BVH file: pipeline/skeleton/bvh.h (ParseBvh, BvhFramePose, BvhWorldRotations, BvhWorldPositions).
using skeleton::BvhFile;
using skeleton::BvhPose;
using Bvh = skeleton::BvhFile;
BvhPose PoseOf(const Bvh& b, const std::vector<double>& v) { return skeleton::BvhFramePose(b, v); }
std::vector<Quat> WorldRotations(const Bvh& b, const BvhPose& p) { return skeleton::BvhWorldRotations(b, p); }
std::vector<Vec3> WorldPositions(const Bvh& b, const BvhPose& p, const std::vector<Quat>& w) {
  return skeleton::BvhWorldPositions(b, p, w);
}
Result<Bvh> ReadBvh(const std::string& path) { return skeleton::ReadBvhFile(path); }

// The direction of a CMU segment at rest: the first non-zero offset down its first-child chain.
Vec3 CmuBoneDirection(const Bvh& b, int j) {
  for (int k = j; k >= 0;) {
    int child = -1;
    for (size_t c = 0; c < b.joints.size(); ++c)
      if (b.joints[c].parent == k) {
        child = static_cast<int>(c);
        break;
      }
    if (child < 0) return b.joints[k].has_end ? b.joints[k].end_offset.normalized() : Vec3::Zero();
    if (b.joints[child].offset.norm() > 1e-9) return b.joints[child].offset.normalized();
    k = child;
  }
  return Vec3::Zero();
}

// ---------------------------------------------------------------------------
// Retargeting.

struct Mapping {
  const char* ours;
  const char* cmu;
  const char* our_child;  // our segment's direction at rest (nullptr: the axial chain, no rest correction)
};
// Our joint <- the CMU segment that moves like it. CMU lowerback, lowerneck, LHipJoint/RHipJoint (zero-length),
// LeftWrist/RightWrist (the forearm twist; lhand/rhand carry the hand), toes, fingers and thumbs are not mapped.
const std::vector<Mapping> kMap = {
    {"Hips", "Hips", nullptr},
    {"Spine", "Chest", nullptr},
    {"Spine1", "Chest2", nullptr},
    {"Neck", "Neck", nullptr},
    {"Head", "Head", nullptr},
    {"LeftShoulder", "LeftCollar", "LeftArm"},
    {"LeftArm", "LeftShoulder", "LeftForeArm"},
    {"LeftForeArm", "LeftElbow", "LeftHand"},
    {"LeftHand", "lhand", "LeftHandMiddle1"},
    {"RightShoulder", "RightCollar", "RightArm"},
    {"RightArm", "RightShoulder", "RightForeArm"},
    {"RightForeArm", "RightElbow", "RightHand"},
    {"RightHand", "rhand", "RightHandMiddle1"},
    {"LeftUpLeg", "LeftHip", "LeftLeg"},
    {"LeftLeg", "LeftKnee", "LeftFoot"},
    {"LeftFoot", "LeftAnkle", "LeftToeEnd"},
    {"RightUpLeg", "RightHip", "RightLeg"},
    {"RightLeg", "RightKnee", "RightFoot"},
    {"RightFoot", "RightAnkle", "RightToeEnd"},
};

struct Truth {
  std::vector<Rigid3> root;
  std::vector<skeleton::JointAngles> angles;
  double scale = 0;                  // metres per BVH unit (from the standing ankle depth below the pelvis)
  double clamped_deg_rms = 0;        // how far the limits moved the mapped segments (world orientation)
  double bone_direction_rms_deg = 0; // our mapped bones against CMU's, after clamping
  double ankle_rms_m = 0;            // our ankles against CMU's (scaled), both feet
};

struct Retargeter {
  const skeleton::Skeleton& sk;
  const Bvh& bvh;
  std::vector<int> cmu_of;          // per our joint: CMU joint index or -1
  std::vector<Quat> cmu_from_ours;  // per our joint (mapped ones)
  std::vector<Quat> our_rest_world; // our rest world rotations (the thumbs' orients)
  double scale = 0;
  Rigid3 world_from_bvh;            // BVH is y-up; our world is z-up (as skeleton_ik's)

  Retargeter(const skeleton::Skeleton& s, const Bvh& b) : sk(s), bvh(b) {
    cmu_of.assign(sk.joints.size(), -1);
    cmu_from_ours.assign(sk.joints.size(), Quat::Identity());
    const auto rest = skeleton::ForwardKinematics(sk, Rigid3(), sk.ZeroAngles());
    for (const auto& r : rest) our_rest_world.push_back(r.rotation);
    for (const auto& m : kMap) {
      const int o = sk.Find(m.ours), c = bvh.Find(m.cmu);
      EXPECT_GE(o, 0) << m.ours;
      EXPECT_GE(c, 0) << m.cmu;
      if (o < 0 || c < 0) continue;
      cmu_of[o] = c;
      if (!m.our_child) continue;
      // Rest bone directions in the common rest frame (both +Y up, +Z forward, +X left; CMU's rest world
      // rotations are the identity). At CMU's rest our segment is its own rest turned by the least rotation
      // Q that takes our bone direction onto CMU's: cmu_from_ours = Q * our_rest_world.
      const int oc = sk.Find(m.our_child);
      const Vec3 d_ours = (rest[oc].translation - rest[o].translation).normalized();
      const Vec3 d_cmu = CmuBoneDirection(bvh, c);
      cmu_from_ours[o] = (Quat::FromTwoVectors(d_ours, d_cmu) * our_rest_world[o]).normalized();
    }
    // The standing height of the ankle below the pelvis (the hip joint's drop + thigh + shin) sets the scale:
    // our pelvis then moves at the height that puts our feet on the floor CMU's stand on.
    const auto len = [&](const char* a, const char* b) {
      return (rest[sk.Find(b)].translation - rest[sk.Find(a)].translation).norm();
    };
    const double ours = -rest[sk.Find("LeftUpLeg")].translation.y() + len("LeftUpLeg", "LeftFoot");
    const double cmu = -bvh.joints[bvh.Find("LeftHip")].offset.y() + bvh.joints[bvh.Find("LeftKnee")].offset.norm() +
                       bvh.joints[bvh.Find("LeftAnkle")].offset.norm();
    scale = ours / cmu;
    world_from_bvh = Rigid3(Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX())), Vec3::Zero());
  }

  // One frame: our root pose and clamped angles; accumulates the retargeting figures.
  skeleton::JointAngles previous;  // the last frame's angles: ties between clamped solutions go to continuity

  void Frame(const BvhPose& p, Rigid3* root, skeleton::JointAngles* angles, double* clamp2, double* dir2, int* n,
             int* nd, double* ankle2) {
    if (previous.empty()) previous = sk.ZeroAngles();
    const auto cmu_world = WorldRotations(bvh, p);
    *angles = sk.ZeroAngles();
    const int hips = 0;
    // The root carries the pelvis (the solver never moves the Hips joint's own angles).
    root->rotation = (world_from_bvh.rotation * cmu_world[cmu_of[hips]] * cmu_from_ours[hips]).normalized();
    root->translation = world_from_bvh.rotation * (scale * p.root);
    const auto cmu_x = WorldPositions(bvh, p, cmu_world);
    auto cmu_dir = [&](const char* a, const char* b) {
      return Vec3(world_from_bvh.rotation * (cmu_x[bvh.Find(b)] - cmu_x[bvh.Find(a)])).normalized();
    };
    auto target_of = [&](size_t j) {
      return Quat((world_from_bvh.rotation * cmu_world[cmu_of[j]] * cmu_from_ours[j]).normalized());
    };
    // parent_from_joint = orient * R(angles): the clamped angles nearest a world target.
    // The clamped angles nearest a target: the analytic Euler solutions (both branches) and the last frame's
    // angles, clamped, then refined by a shrinking coordinate search inside the limits. Our arms hang at the
    // Euler singularity of their order (YZX with z at -90 deg: y and x turn about the same axis), where the
    // analytic angles jump between equivalent pairs that clamp differently; the search from the last frame
    // keeps the truth continuous. A small pull to the last frame breaks the ties the singularity leaves.
    auto clamped = [&](size_t j, const Quat& parent, const Quat& target, bool refine = true) {
      const auto& jt = sk.joints[j];
      const Quat r = (jt.orient.conjugate() * parent.conjugate() * target).normalized();
      const Quat goal = jt.orient * r;
      auto cost = [&](const Vec3& c) {
        return skeleton::LocalRotation(jt, c).angularDistance(goal) + 0.01 * (c - previous[j]).norm();
      };
      auto clamp = [&](Vec3 c) {
        for (int k = 0; k < 3; ++k) c[k] = std::clamp(c[k], jt.min_angle[k], jt.max_angle[k]);
        return c;
      };
      const Vec3 e = skeleton::RotationToEuler(r.toRotationMatrix(), jt.rotation_order);
      auto wrap = [](double x) { return std::remainder(x, 2 * M_PI); };
      const int a0 = jt.rotation_order[0], a1 = jt.rotation_order[1], a2 = jt.rotation_order[2];
      std::vector<Vec3> starts = {clamp(e), clamp(previous[j])};
      for (double sgn : {1.0, -1.0}) {
        Vec3 c;
        c[a0] = wrap(e[a0] + M_PI);
        c[a1] = wrap(sgn * M_PI - e[a1]);
        c[a2] = wrap(e[a2] + M_PI);
        if (Quat(skeleton::EulerToRotation(c, jt.rotation_order)).angularDistance(r) < 1e-6) starts.push_back(clamp(c));
      }
      Vec3 best = starts[0];
      double best_cost = cost(best);
      for (const Vec3& c : starts)
        if (const double k = cost(c); k < best_cost) best_cost = k, best = c;
      for (double step = 4 * kDeg; refine && step > 1e-4 * kDeg; step *= 0.5) {
        for (bool moved = true; moved;) {
          moved = false;
          for (int k = 0; k < 3; ++k) {
            if (!jt.IsFree(k)) continue;
            for (double sgn : {1.0, -1.0}) {
              Vec3 c = best;
              c[k] = std::clamp(c[k] + sgn * step, jt.min_angle[k], jt.max_angle[k]);
              if (const double kc = cost(c); kc < best_cost - 1e-12) best_cost = kc, best = c, moved = true;
            }
          }
        }
      }
      return best;
    };
    std::vector<Quat> world(sk.joints.size());
    world[hips] = root->rotation;
    for (size_t j = 1; j < sk.joints.size(); ++j) {
      const auto& jt = sk.joints[j];
      const Quat parent = world[jt.parent];
      if (jt.end_site || cmu_of[j] < 0) {
        world[j] = (parent * jt.orient).normalized();  // at rest relative to the parent
        continue;
      }
      const bool left = jt.name.rfind("Left", 0) == 0;
      const std::string side = left ? "Left" : "Right";
      const bool upper_arm = jt.name == side + "Arm", forearm = jt.name == side + "ForeArm";
      Quat target = target_of(j);
      Vec3 a;
      if (upper_arm) {
        // CMU's elbows have 3 channels, so its upper arms carry an arbitrary twist that its elbows undo; ours
        // bend about one axis (local y). The upper arm's twist is the one that puts the forearm in its bending
        // plane: x along shoulder->elbow, y along the bend normal. A nearly straight arm has no plane: there the
        // twist blends into the least rotation from the rest pose (20 deg of bend to full weight).
        const Vec3 d1 = cmu_dir((side + "Shoulder").c_str(), (side + "Elbow").c_str());
        const Vec3 d2 = cmu_dir((side + "Elbow").c_str(), (side + "Wrist").c_str());
        const double sign_x = left ? 1.0 : -1.0;            // our arm bones lie along +x (left) / -x (right)
        const double flex_sign = left ? -1.0 : 1.0;          // elbow flexion is negative y (left) / positive (right)
        const Vec3 rest_dir = parent * (jt.orient * Vec3(sign_x, 0, 0));
        const Vec3 y_swing = Quat::FromTwoVectors(rest_dir, d1) * (parent * (jt.orient * Vec3::UnitY()));
        Vec3 y = y_swing - y_swing.dot(d1) * d1;
        const Vec3 nrm = d1.cross(d2);
        const double w = std::clamp(nrm.norm() / std::sin(20 * kDeg), 0.0, 1.0);
        if (nrm.norm() > 1e-6) y = (1 - w) * y.normalized() + w * (flex_sign * nrm.normalized());
        y = (y - y.dot(d1) * d1).normalized();
        Mat3 m;
        m.col(0) = sign_x * d1;
        m.col(1) = y;
        m.col(2) = m.col(0).cross(m.col(1));
        target = Quat(m).normalized();
        a = clamped(j, parent, target);
      } else if (forearm) {
        // Flexion (local y) from the forearm direction in the upper arm's frame; the twist (local x, the only
        // forearm rotation CMU's hand orientation can use: our wrists do not twist) is searched so that the
        // hand's clamped orientation comes nearest CMU's.
        const Vec3 d2 = cmu_dir((side + "Elbow").c_str(), (side + "Wrist").c_str());
        const Quat frame = parent * jt.orient;
        const Vec3 t = frame.conjugate() * d2;
        const Vec3 r(left ? 1.0 : -1.0, 0, 0);
        const Vec3 txz(t.x(), 0, t.z());
        a = Vec3::Zero();
        a.y() = std::clamp(std::atan2(r.cross(txz).y(), r.dot(txz)), jt.min_angle.y(), jt.max_angle.y());
        const int hand = sk.Find(side + "Hand");
        const Quat hand_target = target_of(hand);
        // A 1 deg grid, then 0.01 deg around the best (a coarse twist would make the hand step); continuity
        // breaks near-ties as for the other joints.
        auto cost = [&](double tw) {
          Vec3 c = a;
          c.x() = tw;
          const Quat fw = (parent * skeleton::LocalRotation(jt, c)).normalized();
          const Vec3 ha = clamped(hand, fw, hand_target, /*refine=*/false);
          return (fw * skeleton::LocalRotation(sk.joints[hand], ha)).angularDistance(hand_target) +
                 0.01 * std::abs(tw - previous[j].x());
        };
        double best = 1e9, best_tw = 0;
        for (double tw = jt.min_angle.x(); tw <= jt.max_angle.x() + 1e-9; tw += 1 * kDeg)
          if (const double c = cost(tw); c < best) best = c, best_tw = tw;
        const double lo = std::max(jt.min_angle.x(), best_tw - 1 * kDeg), hi = std::min(jt.max_angle.x(), best_tw + 1 * kDeg);
        for (double tw = lo; tw <= hi + 1e-12; tw += 0.01 * kDeg)
          if (const double c = cost(tw); c < best) best = c, best_tw = tw;
        a.x() = best_tw;
        target = (parent * skeleton::LocalRotation(jt, a)).normalized();  // its own figure goes to the hand
      } else {
        a = clamped(j, parent, target);
      }
      (*angles)[j] = a;
      world[j] = (parent * skeleton::LocalRotation(jt, a)).normalized();
      const double c = world[j].angularDistance(target);
      *clamp2 += c * c;
      ++*n;
    }
    // Bone directions of the mapped limbs against CMU's, in the world.
    const auto fk = skeleton::ForwardKinematics(sk, *root, *angles);
    for (const char* side : {"Left", "Right"}) {
      const Vec3 cmu_ankle = world_from_bvh.rotation * (scale * cmu_x[bvh.Find(std::string(side) + "Ankle")]);
      *ankle2 += (fk[sk.Find(std::string(side) + "Foot")].translation - cmu_ankle).squaredNorm();
    }
    for (const auto& m : kMap) {
      if (!m.our_child) continue;
      const int o = sk.Find(m.ours), oc = sk.Find(m.our_child), c = bvh.Find(m.cmu);
      const Vec3 d_ours = (fk[oc].translation - fk[o].translation).normalized();
      const Vec3 d_cmu = world_from_bvh.rotation * (cmu_world[c] * CmuBoneDirection(bvh, c));
      const double e = std::acos(std::clamp(d_ours.dot(d_cmu.normalized()), -1.0, 1.0));
      *dir2 += e * e;
      ++*nd;
    }
    previous = *angles;
  }
};

// CMU's 120 Hz resampled to the LIBERTY's 240 Hz (slerp of every local rotation, lerp of the root), then
// retargeted frame by frame.
Truth Retarget(const skeleton::Skeleton& sk, const Bvh& bvh, double rate_hz, int max_frames) {
  Retargeter rt(sk, bvh);
  Truth t;
  t.scale = rt.scale;
  const double duration = (bvh.frames.size() - 1) * bvh.frame_time;
  double clamp2 = 0, dir2 = 0, ankle2 = 0;
  int n = 0, nd = 0;
  for (int f = 0; f < max_frames && f / rate_hz <= duration + 1e-9; ++f) {
    const double u = f / rate_hz / bvh.frame_time;
    const size_t i0 = std::min(static_cast<size_t>(u), bvh.frames.size() - 1);
    const size_t i1 = std::min(i0 + 1, bvh.frames.size() - 1);
    const double w = u - i0;
    const BvhPose a = PoseOf(bvh, bvh.frames[i0]), b = PoseOf(bvh, bvh.frames[i1]);
    BvhPose p = a;
    p.root = (1 - w) * a.root + w * b.root;
    for (size_t j = 0; j < p.local.size(); ++j) p.local[j] = a.local[j].slerp(w, b.local[j]);
    Rigid3 root;
    skeleton::JointAngles q;
    rt.Frame(p, &root, &q, &clamp2, &dir2, &n, &nd, &ankle2);
    t.root.push_back(root);
    t.angles.push_back(q);
  }
  t.clamped_deg_rms = std::sqrt(clamp2 / std::max(n, 1)) / kDeg;
  t.bone_direction_rms_deg = std::sqrt(dir2 / std::max(nd, 1)) / kDeg;
  t.ankle_rms_m = std::sqrt(ankle2 / std::max<size_t>(2 * t.root.size(), 1));
  return t;
}

std::vector<TakeFrame> Sensors(const skeleton::Skeleton& sk, const skeleton::MarkerSet& ms, const Truth& truth,
                               double pos_sigma_m, double rot_sigma_rad, double rate_hz, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<TakeFrame> frames;
  for (size_t f = 0; f < truth.angles.size(); ++f) {
    const auto poses = skeleton::SensorPoses(ms, skeleton::ForwardKinematics(sk, truth.root[f], truth.angles[f]));
    TakeFrame tf;
    tf.frame = f;
    tf.host_time_ns = static_cast<int64_t>(std::llround(f * 1e9 / rate_hz));
    for (size_t s = 0; s < poses.size(); ++s) {
      Rigid3 p = poses[s];
      p.translation += pos_sigma_m * Vec3(n01(rng), n01(rng), n01(rng));
      const Vec3 dr = rot_sigma_rad * Vec3(n01(rng), n01(rng), n01(rng));
      if (dr.norm() > 0) p.rotation = (Quat(Eigen::AngleAxisd(dr.norm(), dr.normalized())) * p.rotation).normalized();
      tf.goals.push_back({static_cast<int>(s), p});
    }
    frames.push_back(tf);
  }
  return frames;
}

// ---------------------------------------------------------------------------
// Figures.

bool IsFinger(const std::string& n) {
  for (const char* f : {"HandThumb", "HandIndex", "HandMiddle", "HandRing", "HandPinky"})
    if (n.find(f) != std::string::npos) return true;
  return false;
}

// A motion of our skeleton: the truth, or a solve.
struct Track {
  std::vector<Rigid3> root;
  std::vector<skeleton::JointAngles> angles;
};
Track FromPoses(const std::vector<ActorPose>& poses) {
  Track t;
  for (const auto& p : poses) {
    t.root.push_back(p.world_from_root);
    t.angles.push_back(p.angles);
  }
  return t;
}

// Per joint (every joint and end site, by name), RMS over frames of b against a.
struct Figures {
  std::map<std::string, double> position_mm;  // joint origin
  std::map<std::string, double> segment_deg;  // world orientation of the joint's frame
  std::map<std::string, double> local_deg;    // local rotation (the joint's angles)
  std::map<std::string, double> sensor_mm;    // sensor residual of the solve (when frames are given)
  double finger_local_deg = 0;                // every solved finger joint together
  double limit_violation = 0;
};
Figures Compare(const skeleton::Skeleton& sk, const ActorSolver& solver, const Track& a, const Track& b,
                const std::vector<TakeFrame>* frames) {
  Figures e;
  std::set<std::string> solved;
  for (const auto& n : solver.SolvedJoints()) solved.insert(n);
  std::map<std::string, double> p2, s2, l2, r2;
  std::map<std::string, int> nr;
  double f2 = 0;
  int nf = 0;
  const size_t n = b.root.size();
  for (size_t f = 0; f < n; ++f) {
    const auto fa = skeleton::ForwardKinematics(sk, a.root[f], a.angles[f]);
    const auto fb = skeleton::ForwardKinematics(sk, b.root[f], b.angles[f]);
    for (size_t j = 0; j < sk.joints.size(); ++j) {
      const auto& jt = sk.joints[j];
      p2[jt.name] += (fb[j].translation - fa[j].translation).squaredNorm();
      const double so = fb[j].rotation.angularDistance(fa[j].rotation);
      s2[jt.name] += so * so;
      if (!solved.count(jt.name)) continue;
      const double lo =
          skeleton::LocalRotation(jt, b.angles[f][j]).angularDistance(skeleton::LocalRotation(jt, a.angles[f][j]));
      l2[jt.name] += lo * lo;
      if (IsFinger(jt.name)) {
        f2 += lo * lo;
        ++nf;
      }
    }
    if (frames) {
      ActorPose pose{b.root[f], b.angles[f], 0};
      for (const auto& r : solver.Residuals((*frames)[f].goals, pose)) {
        r2[solver.marker_set().sensors[r.sensor].name] += r.position_m * r.position_m;
        ++nr[solver.marker_set().sensors[r.sensor].name];
      }
    }
    e.limit_violation = std::max(e.limit_violation, skeleton::MaxLimitViolation(sk, b.angles[f]));
  }
  for (const auto& [k, v] : p2) e.position_mm[k] = std::sqrt(v / n) * 1e3;
  for (const auto& [k, v] : s2) e.segment_deg[k] = std::sqrt(v / n) / kDeg;
  for (const auto& [k, v] : l2) e.local_deg[k] = std::sqrt(v / n) / kDeg;
  for (const auto& [k, v] : r2) e.sensor_mm[k] = std::sqrt(v / nr[k]) * 1e3;
  e.finger_local_deg = std::sqrt(f2 / std::max(nf, 1)) / kDeg;
  return e;
}

double Rms(const std::map<std::string, double>& m, const std::function<bool(const std::string&)>& keep) {
  double s = 0;
  int n = 0;
  for (const auto& [k, v] : m)
    if (keep(k)) {
      s += v * v;
      ++n;
    }
  return std::sqrt(s / std::max(n, 1));
}

void Print(const char* what, const skeleton::Skeleton& sk, const Figures& e) {
  auto body = [&](const std::string& n) { return !IsFinger(n) && !sk.joints[sk.Find(n)].end_site; };
  std::printf("%s: body joints %.2f mm rms, body angles %.2f deg rms, finger angles %.2f deg rms\n  joints mm:", what,
              Rms(e.position_mm, body), Rms(e.local_deg, body), e.finger_local_deg);
  for (const auto& [n, v] : e.position_mm)
    if (body(n)) std::printf(" %s %.1f", n.c_str(), v);
  std::printf("\n  angles deg:");
  for (const auto& [n, v] : e.local_deg)
    if (body(n)) std::printf(" %s %.2f", n.c_str(), v);
  std::printf("\n  sensor residual mm:");
  for (const auto& [n, v] : e.sensor_mm) std::printf(" %s %.2f", n.c_str(), v);
  std::printf("\n");
}

struct Rig {
  skeleton::Skeleton sk;
  skeleton::MarkerSet ms;
};
Rig LoadRig(bool add_pelvis_and_right_forearm = false) {
  Rig r;
  auto sk = skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml");
  EXPECT_TRUE(sk.ok()) << sk.status().ToString();
  r.sk = *sk;
  auto ms = skeleton::LoadMarkerSet(std::string(CLOSECAP_SOURCE_DIR) + "/configs/marker_sets/full_body.yaml");
  EXPECT_TRUE(ms.ok()) << ms.status().ToString();
  r.ms = *ms;
  if (add_pelvis_and_right_forearm) {
    // The two places the shipped rig does not observe: the pelvis (sacrum, 10 cm behind the hip centre) and
    // the right forearm (mirroring left_forearm).
    skeleton::SensorPlacement pelvis, forearm;
    pelvis.station = 13;
    pelvis.name = "pelvis";
    pelvis.segment = "Hips";
    pelvis.segment_from_sensor = Rigid3(Quat::Identity(), Vec3(0, 0.02, -0.1));
    forearm = r.ms.sensors[r.ms.FindStation(9)];
    forearm.station = 14;
    forearm.name = "right_forearm";
    forearm.segment = "RightForeArm";
    forearm.segment_from_sensor.translation.x() *= -1;
    r.ms.sensors.push_back(pelvis);
    r.ms.sensors.push_back(forearm);
  }
  EXPECT_TRUE(skeleton::BindMarkerSet(r.sk, &r.ms).ok());
  return r;
}

const Bvh& Cmu() {
  static const Bvh b = [] {
    auto r = ReadBvh(std::string(CLOSECAP_SHARED_DATA) + "/mocap/131_01.bvh");
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return r.ok() ? *r : Bvh{};
  }();
  return b;
}

constexpr double kRate = 240.0;
constexpr int kFrames = 100000;  // the whole trial: 8.3 s

// LIBERTY noise, 3-D RMS: sqrt(3) * 0.71 mm = 1.23 mm of position, sqrt(3) * 0.15 = 0.26 deg of orientation.
const double kPos3d = std::sqrt(3.0) * kPosSigmaM;
const double kRot3d = std::sqrt(3.0) * kRotSigmaRad;

// What a joint carrying a sensor can be recovered to from that sensor alone: the sensor's position noise
// plus its orientation noise (the two axes across the lever) over the lever from the sensor to the joint.
double SensorBoundM(const skeleton::SensorPlacement& s) {
  const double lever = s.segment_from_sensor.translation.norm();
  return std::hypot(kPos3d, std::sqrt(2.0) * kRotSigmaRad * lever);
}

// The priors may pull a solve of a reachable, noise-free truth off the sensors, but by less than the noise:
// a larger bias would be a prior wrongly weighted, not a sensor's limit.
const double kMaxBiasM = 2 * kPos3d;

struct Solved {
  Track truth, clean, noisy;
  Figures clean_fig, noisy_fig, noise_effect;  // against the truth (noise-free, noisy), noisy against noise-free
};
// The retargeted trial (adult.yaml for every rig here), computed once.
const Truth& CmuTruth(const skeleton::Skeleton& sk) {
  static const Truth t = Retarget(sk, Cmu(), kRate, kFrames);
  return t;
}

Solved SolveCmu(const Rig& rig, const ActorIkOptions& options = {}) {
  Solved s;
  const Truth& t = CmuTruth(rig.sk);
  s.truth = Track{t.root, t.angles};
  auto solver = ActorSolver::Create(rig.sk, rig.ms, std::nullopt, options);
  EXPECT_TRUE(solver.ok()) << solver.status().ToString();
  const auto clean_frames = Sensors(rig.sk, rig.ms, t, 0, 0, kRate, 1);
  // Per frame, warm-started (SolveTake): the solver alone, without the stage's offline smoother.
  auto solve = [&](const std::vector<TakeFrame>& f) { return FromPoses(SolveTake(*solver, f)); };
  s.clean = solve(clean_frames);
  const auto frames = Sensors(rig.sk, rig.ms, t, kPosSigmaM, kRotSigmaRad, kRate, 131);
  s.noisy = solve(frames);
  s.clean_fig = Compare(rig.sk, *solver, s.truth, s.clean, &clean_frames);
  s.noisy_fig = Compare(rig.sk, *solver, s.truth, s.noisy, &frames);
  s.noise_effect = Compare(rig.sk, *solver, s.clean, s.noisy, nullptr);
  return s;
}

// The checks where a sensor observes: each sensor's residual, and the joint and the orientation of each
// segment carrying a sensor, to the noise (over the noise-free solve's bias, itself bounded); fingers to
// the split the distal sensor's position noise allows.
void ExpectObservedToTheNoise(const Rig& rig, const Solved& s, const ActorIkOptions& options = {}) {
  const Figures& clean = s.clean_fig;
  const Figures& noisy = s.noisy_fig;
  for (const auto& sensor : rig.ms.sensors) {
    const std::string& n = sensor.name;
    EXPECT_LT(clean.sensor_mm.at(n), kMaxBiasM * 1e3) << n;
    // noise-free bias + what the noise adds at most (the fit absorbs part of it)
    EXPECT_LT(noisy.sensor_mm.at(n), clean.sensor_mm.at(n) + kPos3d * 1e3) << n;
    const std::string& seg = sensor.segment;
    EXPECT_LT(clean.position_mm.at(seg), kMaxBiasM * 1e3) << seg;
    EXPECT_LT(noisy.position_mm.at(seg), clean.position_mm.at(seg) + SensorBoundM(sensor) * 1e3) << seg;
    // Orientation: the sensor's 0.26 deg, plus the position noise the solve may trade for orientation at
    // its weighting (metres_per_radian: 1.23 mm / 0.27 m = 0.26 deg), over the bias; the bias of an
    // orientation measured directly stays under kMaxBias over a 5 cm segment.
    EXPECT_LT(clean.segment_deg.at(seg), kMaxBiasM / 0.05 / kDeg) << seg;
    EXPECT_LT(noisy.segment_deg.at(seg),
              clean.segment_deg.at(seg) + (kRot3d + kPos3d / options.metres_per_radian) / kDeg) << seg;
  }
  // The distal sensor fixes the sum of a finger's flexions by its orientation and their split by its
  // position, 1.23 mm over the ~15 mm from the last finger joint: atan(1.23 / 15) = 4.7 deg.
  EXPECT_LT(noisy.finger_local_deg, std::atan(kPos3d / 0.015) / kDeg);
  EXPECT_EQ(noisy.limit_violation, 0.0);
}

// A joint no sensor carries, between its parent and its child: with both ends recovered it can still turn
// about the line joining them (the elbow's swivel, the knee's, the shoulder's about the clavicle). Its
// error is bounded per frame by twice its true distance from that line plus the two ends' errors (and the
// noise): what the priors choose within that circle the sensors cannot see. RMS of error and bound.
std::pair<double, double> SwivelCheck(const skeleton::Skeleton& sk, const Track& truth, const Track& est,
                                      const std::string& joint) {
  const int m = sk.Find(joint), p = sk.joints[m].parent;
  int d = -1;
  for (int c : sk.joints[m].children)
    if (!IsFinger(sk.joints[c].name) && (d < 0 || sk.joints[c].offset.norm() > sk.joints[d].offset.norm())) d = c;
  double e2 = 0, b2 = 0;
  for (size_t f = 0; f < truth.root.size(); ++f) {
    const auto ft = skeleton::ForwardKinematics(sk, truth.root[f], truth.angles[f]);
    const auto fe = skeleton::ForwardKinematics(sk, est.root[f], est.angles[f]);
    const Vec3 a = ft[p].translation, b = ft[d].translation, x = ft[m].translation;
    const Vec3 axis = (b - a).normalized();
    const double r = ((x - a) - (x - a).dot(axis) * axis).norm();
    const double bound = 2 * r + (fe[p].translation - a).norm() + (fe[d].translation - b).norm() + kPos3d;
    e2 += (fe[m].translation - x).squaredNorm();
    b2 += bound * bound;
  }
  return {std::sqrt(e2 / truth.root.size()), std::sqrt(b2 / truth.root.size())};
}

void ExpectUnobservedWithinSwivel(const Rig& rig, const Solved& s) {
  std::set<std::string> observed;
  for (const auto& sensor : rig.ms.sensors) observed.insert(sensor.segment);
  for (const auto& j : rig.sk.joints) {
    if (j.parent < 0 || j.end_site || IsFinger(j.name) || observed.count(j.name)) continue;
    const auto [err, bound] = SwivelCheck(rig.sk, s.truth, s.noisy, j.name);
    std::printf("  unobserved %s: %.1f mm rms, swivel bound %.1f mm\n", j.name.c_str(), err * 1e3, bound * 1e3);
    EXPECT_LT(err, bound) << j.name;
  }
}

TEST(RealMotion, CmuWalkRetargetsToOurSkeleton) {
  const Bvh& bvh = Cmu();
  ASSERT_EQ(bvh.joints.size(), 31u);
  ASSERT_EQ(bvh.frames.size(), 994u);
  Rig rig = LoadRig();
  const Truth& truth = CmuTruth(rig.sk);
  EXPECT_EQ(truth.root.size(), 1986u);  // 993 intervals of 1/120 s at 240 Hz
  const double travel = (truth.root.back().translation - truth.root.front().translation).norm();
  double hips_min = 1e9, hips_max = -1e9;
  for (const auto& r : truth.root) {
    hips_min = std::min(hips_min, r.translation.z());
    hips_max = std::max(hips_max, r.translation.z());
  }
  std::printf("CMU 131_01 -> adult: %zu frames at 240 Hz, %.5f m per BVH unit, root travels %.2f m, hips height "
              "%.3f-%.3f m; limits moved the mapped segments %.2f deg rms, bone directions %.2f deg rms off CMU's\n",
              truth.root.size(), truth.scale, travel, hips_min, hips_max, truth.clamped_deg_rms,
              truth.bone_direction_rms_deg);
  // The file's lengths are CMU's units (1/0.45 in = 0.05644 m), not metres as its README says: our pelvis to
  // ankle (0.91 m) against subject 131's (15.85 units = 0.89 m) gives a scale 2 % off that unit.
  EXPECT_NEAR(truth.scale, 0.0254 / 0.45, 0.05 * 0.0254 / 0.45);
  // Start, walk, stop: the actor moves metres; standing, the pelvis is at our hip height (0.91 m above the
  // soles), and the "Michael Jackson style" lean takes it down to about half of that.
  EXPECT_GT(travel, 2.0);
  EXPECT_GT(hips_min, 0.4);
  EXPECT_LT(hips_max, 1.1);
  // The legs: our ankles follow CMU's (scaled) as closely as the proportions allow (our thigh:shin and
  // pelvis width differ from subject 131's by a few cm); a wrong scale or leg mapping would be decimetres.
  // Bound: the hip joints' offset from the pelvis differs (CMU's sit 4 cm forward of its root) and so does the
  // leg length, both scaled; the leg directions are the same, so the ankles differ by at most their sum.
  const auto rest = skeleton::ForwardKinematics(rig.sk, Rigid3(), rig.sk.ZeroAngles());
  const Vec3 cmu_hip = truth.scale * (bvh.joints[bvh.Find("LHipJoint")].offset + bvh.joints[bvh.Find("LeftHip")].offset);
  const double cmu_leg = truth.scale * (bvh.joints[bvh.Find("LeftKnee")].offset.norm() +
                                        bvh.joints[bvh.Find("LeftAnkle")].offset.norm());
  const double our_leg = (rest[rig.sk.Find("LeftFoot")].translation - rest[rig.sk.Find("LeftUpLeg")].translation).norm();
  const double ankle_bound = (rest[rig.sk.Find("LeftUpLeg")].translation - cmu_hip).norm() + std::abs(our_leg - cmu_leg);
  std::printf("ankles %.1f mm rms from CMU's (bound from the proportions %.1f mm)\n", truth.ankle_rms_m * 1e3,
              ankle_bound * 1e3);
  EXPECT_LT(truth.ankle_rms_m, ankle_bound);
  // Our joint limits (the shoulder swings 40 deg behind the body, ankles and knees have one or two axes)
  // and fewer joints bend the motion: measured 11.4 deg rms of bone direction, most of it in the arms
  // during the lean. A retargeting that mapped wrong segments or twists puts bones 40+ deg off (the first
  // try here, copying CMU's upper-arm twist: 43 deg).
  EXPECT_LT(truth.bone_direction_rms_deg, 15.0);
}

TEST(RealMotion, ObservedRigRecoversCmuWalkToTheNoise) {
  // The full-body rig plus the two sensors it lacks (pelvis, right forearm): then the pelvis and every arm
  // segment carry a sensor and come back to the noise; the rest (spine, hips, knees, shoulders) turn at
  // most within their swivel.
  Rig rig = LoadRig(true);
  const Solved s = SolveCmu(rig);
  Print("CMU walk, rig + pelvis + right forearm, noise-free", rig.sk, s.clean_fig);
  Print("CMU walk, rig + pelvis + right forearm, LIBERTY noise", rig.sk, s.noisy_fig);
  ExpectObservedToTheNoise(rig, s);
  ExpectUnobservedWithinSwivel(rig, s);
}

TEST(RealMotion, FullBodyRigOnCmuWalk) {
  Rig rig = LoadRig();
  const Solved s = SolveCmu(rig);
  Print("CMU walk, full_body rig, noise-free", rig.sk, s.clean_fig);
  Print("CMU walk, full_body rig, LIBERTY noise", rig.sk, s.noisy_fig);
  Print("CMU walk, full_body rig, noisy against noise-free", rig.sk, s.noise_effect);
  // Head and torso at the noise, not 50-73 mm (that is what a truth outside our joint limits gives: this
  // retargeting without the clamp puts the torso sensor 25 mm and the left hand 21 mm off).
  ExpectObservedToTheNoise(rig, s);
  // What the rig does not observe is the priors' choice: the right elbow's swivel and clavicle (no right
  // forearm sensor), the knees', and the pelvis-spine split (no pelvis sensor: the least spine bend).
  ExpectUnobservedWithinSwivel(rig, s);
  // The pelvis may be off by at most what straightening the true spine bend displaces it by: the bend angle
  // times the reach from the hips to the torso sensor (Spine + Spine1 offsets to the sensor, 0.37 m).
  double bend2 = 0;
  const int spine1 = rig.sk.Find("Spine1");
  for (size_t f = 0; f < s.truth.root.size(); ++f) {
    const auto fk = skeleton::ForwardKinematics(rig.sk, s.truth.root[f], s.truth.angles[f]);
    const double bend = fk[spine1].rotation.angularDistance(fk[0].rotation);
    bend2 += bend * bend;
  }
  const double bend_rms = std::sqrt(bend2 / s.truth.root.size());
  const auto rest = skeleton::ForwardKinematics(rig.sk, Rigid3(), rig.sk.ZeroAngles());
  const auto& torso = rig.ms.sensors[rig.ms.FindStation(8)];
  const double reach_m = (rest[spine1] * torso.segment_from_sensor.translation - rest[0].translation).norm();
  std::printf("  true spine bend %.1f deg rms x %.2f m reach: pelvis bound %.1f mm\n", bend_rms / kDeg, reach_m,
              bend_rms * reach_m * 1e3);
  EXPECT_LT(s.noisy_fig.position_mm.at("Hips"), bend_rms * reach_m * 1e3);
}

}  // namespace
}  // namespace closecap::actor
