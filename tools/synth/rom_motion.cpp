#include "tools/synth/rom_motion.h"

#include <algorithm>
#include <cmath>

#include "pipeline/skeleton/ik.h"

namespace closecap::synth {

namespace {

bool StartsWith(const std::string& s, const std::string& p) { return s.compare(0, p.size(), p) == 0; }

// Smooth 0 -> 1 -> 0 over u in [0, 1], flat in the middle half (so most of the segment is at full sweep).
double Envelope(double u) {
  if (u <= 0 || u >= 1) return 0.0;
  const double ramp = 0.2;
  auto s = [](double x) { return x * x * (3 - 2 * x); };
  if (u < ramp) return s(u / ramp);
  if (u > 1 - ramp) return s((1 - u) / ramp);
  return 1.0;
}

}  // namespace

Result<RomMotion> RomMotion::Create(const skeleton::Skeleton& sk, const Rigid3& world_from_root, const Vec3& hands_at_m,
                                    const Vec3& forward_in, double duration_s, bool full_body) {
  if (!(duration_s > 1.0)) return InvalidArgument("actor_calibration.duration_s must be > 1 s");
  RomMotion m;
  m.skeleton_ = sk;
  m.world_from_root_ = world_from_root;
  m.base_ = sk.ZeroAngles();
  const Vec3 up = Vec3::UnitZ();
  const Vec3 forward = (forward_in - forward_in.dot(up) * up).normalized();
  const Vec3 left = up.cross(forward);

  // Base pose: both wrists held in front, 0.36 m apart, fingers pointing forward (arm IK from the T-pose).
  std::vector<std::string> arm_joints;
  std::vector<skeleton::IkGoal> goals;
  for (const char* side : {"Left", "Right"}) {
    const double s = std::string(side) == "Left" ? 1.0 : -1.0;
    for (const char* j : {"Shoulder", "Arm", "ForeArm", "Hand"}) arm_joints.push_back(std::string(side) + j);
    const int hand = sk.Find(std::string(side) + "Hand"), middle = sk.Find(std::string(side) + "HandMiddle1");
    if (hand < 0 || middle < 0) return FailedPrecondition("skeleton " + sk.name + " has no " + side + "Hand/" + side + "HandMiddle1");
    const Vec3 wrist = hands_at_m + s * 0.18 * left;
    skeleton::IkGoal g;
    g.joint = hand;
    g.use_rotation = false;
    g.world_from_target = Rigid3(Quat::Identity(), wrist);
    goals.push_back(g);
    g.joint = middle;
    g.world_from_target = Rigid3(Quat::Identity(), wrist + forward * sk.joints[middle].offset.norm());
    goals.push_back(g);
  }
  CLOSECAP_ASSIGN_OR_RETURN(auto dofs, skeleton::FreeDofs(sk, arm_joints));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::IkResult ik, skeleton::SolveIk(sk, world_from_root, m.base_, dofs, goals));
  if (ik.position_error_m > 0.01)
    return FailedPrecondition("actor_calibration: the hands cannot be held at the ROM pose (IK residual " +
                              std::to_string(ik.position_error_m * 1e3) + " mm)");
  m.base_ = ik.angles;

  // Sweeps: every free axis of `joints`, centre/amplitude within the limits around the base pose.
  auto sweeps_of = [&](const std::vector<int>& joints, double fraction) {
    std::vector<Sweep> out;
    int k = 0;
    for (int j : joints)
      for (int a = 0; a < 3; ++a) {
        const auto& jt = sk.joints[j];
        if (!jt.IsFree(a)) continue;
        const double b = m.base_[j][a];
        // The sweep stays within [min, max] around the base angle: amplitude up to `fraction` of the range,
        // limited by the distance from the centre to the nearer limit.
        const double centre = 0.5 * (jt.min_angle[a] + jt.max_angle[a]);
        const double amp = std::min(fraction * 0.5 * (jt.max_angle[a] - jt.min_angle[a]),
                                    std::min(centre - jt.min_angle[a], jt.max_angle[a] - centre));
        // Different rates per axis (1, 1.5, 2, 2.5 cycles ...) and phases so the poses fill the range.
        out.push_back({j, a, centre - b, amp, 1.0 + 0.5 * (k % 4), 0.13 * k});
        ++k;
      }
    return out;
  };
  auto finger_joints = [&](const std::string& finger) {
    std::vector<int> js;
    for (size_t j = 0; j < sk.joints.size(); ++j) {
      const auto& n = sk.joints[j].name;
      if (sk.joints[j].end_site) continue;
      if (StartsWith(n, "LeftHand" + finger) || StartsWith(n, "RightHand" + finger)) js.push_back(static_cast<int>(j));
    }
    return js;
  };
  auto named = [&](const std::vector<std::string>& names) {
    std::vector<int> js;
    for (const auto& n : names)
      if (int j = sk.Find(n); j >= 0) js.push_back(j);
    return js;
  };
  std::vector<std::pair<std::string, std::vector<Sweep>>> plan;
  for (const char* f : {"Thumb", "Index", "Middle", "Ring", "Pinky"})
    plan.push_back({std::string("finger_") + f, sweeps_of(finger_joints(f), 0.8)});
  {
    std::vector<int> all;
    for (const char* f : {"Thumb", "Index", "Middle", "Ring", "Pinky"})
      for (int j : finger_joints(f)) all.push_back(j);
    auto s = sweeps_of(all, 0.6);
    for (auto& w : s) w.cycles = 1.0, w.phase = 0.0;  // fist and spread: every finger together
    auto wrists = sweeps_of(named({"LeftHand", "RightHand", "LeftForeArm", "RightForeArm"}), 0.6);
    s.insert(s.end(), wrists.begin(), wrists.end());
    plan.push_back({"fist_and_wrists", s});
  }
  if (full_body) {
    plan.push_back({"arms", sweeps_of(named({"LeftShoulder", "LeftArm", "LeftForeArm", "RightShoulder", "RightArm",
                                             "RightForeArm"}), 0.5)});
    plan.push_back({"spine_and_neck", sweeps_of(named({"Spine", "Spine1", "Spine2", "Neck", "Head"}), 0.5)});
    plan.push_back({"left_leg", sweeps_of(named({"LeftUpLeg", "LeftLeg", "LeftFoot"}), 0.4)});
    plan.push_back({"right_leg", sweeps_of(named({"RightUpLeg", "RightLeg", "RightFoot"}), 0.4)});
  }
  const double length = duration_s / plan.size();
  for (size_t i = 0; i < plan.size(); ++i) {
    Segment seg;
    seg.start = i * length;
    seg.length = length;
    seg.sweeps = plan[i].second;
    m.segments_.push_back(seg);
    m.phases_.push_back({plan[i].first, seg.start});
  }
  return m;
}

skeleton::JointAngles RomMotion::At(double t) const {
  skeleton::JointAngles q = base_;
  for (const Segment& s : segments_) {
    const double u = (t - s.start) / s.length;
    const double e = Envelope(u);
    if (e <= 0) continue;
    for (const Sweep& w : s.sweeps) {
      // base + e * (offset to the centre + sweep): at e = 1 the angle is centre + amplitude * sin(..), inside
      // the limits; in between it is a convex mix of that and the base angle (inside too).
      q[w.joint][w.axis] += e * (w.centre + w.amplitude * std::sin(2 * M_PI * (w.cycles * u + w.phase)));
    }
  }
  skeleton::ClampToLimits(skeleton_, &q);
  return q;
}

}  // namespace closecap::synth
