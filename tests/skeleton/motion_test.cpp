// The grasp motion generator: limits, contacts, smoothness, object attachment,
// determinism and the full-body variant, all measured on generated takes.
#include <gtest/gtest.h>

#include "pipeline/skeleton/motion.h"
#include "tests/skeleton/test_util.h"

namespace closecap::skeleton {
namespace {

using testing::Adult;
constexpr double kDeg = M_PI / 180.0;

struct Scene {
  Skeleton sk = Adult();
  Rigid3 world_from_root;
  GraspObject object;
};

// Actor standing at the origin facing +y in a z-up world (+x is the actor's
// right); a 7 cm wide, 16 cm tall cylinder stands on a 0.97 m counter 32 cm in
// front of the actor, a little to the right.
Scene CylinderScene() {
  Scene s;
  s.world_from_root = StandingRootPose(s.sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  s.object.name = "cylinder";
  s.object.signed_distance = CylinderSdf(0.035, 0.08);
  s.object.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  return s;
}

Motion Generate(const Scene& s, const MotionOptions& opt = {}) {
  auto m = GenerateGraspMotion(s.sk, s.world_from_root, s.object, opt);
  if (!m.ok()) throw std::runtime_error(m.status().ToString());
  return std::move(m).value();
}

// Largest signed distance magnitude of the fingertips over every held frame.
double WorstTipDistance(const Scene& s, const Motion& m, int* held_frames) {
  auto chains = HandFingerChains(s.sk, m.hand);
  double worst = 0;
  *held_frames = 0;
  for (const MotionFrame& f : m.frames) {
    if (!f.object_held) continue;
    ++*held_frames;
    auto fk = ForwardKinematics(s.sk, f.world_from_root, f.angles);
    for (const FingerChain& c : *chains)
      worst = std::max(worst, std::abs(s.object.signed_distance(f.world_from_object.Inverse() *
                                                                 fk[c.tip_joint].translation)));
  }
  return worst;
}

TEST(Motion, FingertipsRestOnTheSurfaceWhileHeld) {
  Scene s = CylinderScene();
  Motion m = Generate(s);
  ASSERT_EQ(m.contacts.size(), 5u);
  for (const FingerContact& c : m.contacts) {
    EXPECT_TRUE(c.touching) << c.tip;
    EXPECT_LT(std::abs(c.signed_distance_m), 0.002) << c.tip;
  }
  int held = 0;
  const double worst = WorstTipDistance(s, m, &held);
  EXPECT_GT(held, 240);  // more than a second of manipulation
  EXPECT_LT(worst, 0.002) << "fingertip off the surface by " << worst * 1000 << " mm";
  // Penetration of the hand into the object over the whole take, measured at
  // the joints and at 4 points along every bone of the grasping hand.
  const std::vector<int> hand_joints = s.sk.Subtree(s.sk.Find("RightHand"));
  double deepest = 0;
  for (const MotionFrame& f : m.frames) {
    auto fk = ForwardKinematics(s.sk, f.world_from_root, f.angles);
    const Rigid3 object_from_world = f.world_from_object.Inverse();
    for (int j : hand_joints) {
      const int p = s.sk.joints[j].parent;
      for (double t : {0.0, 0.25, 0.5, 0.75}) {
        const Vec3 x = (1 - t) * fk[j].translation + t * fk[p].translation;
        const double d = -s.object.signed_distance(object_from_world * x);
        deepest = std::max(deepest, d);
      }
    }
  }
  std::printf("deepest hand bone point inside the object: %.2f mm\n", deepest * 1000);
  EXPECT_LT(deepest, 0.002);
}

TEST(Motion, StaysInsideJointLimits) {
  Scene s = CylinderScene();
  for (uint64_t seed : {1u, 2u, 3u}) {
    MotionOptions opt;
    opt.seed = seed;
    Motion m = Generate(s, opt);
    double worst = 0;
    for (const MotionFrame& f : m.frames) worst = std::max(worst, MaxLimitViolation(s.sk, f.angles));
    EXPECT_EQ(worst, 0.0) << "seed " << seed;
    std::printf("seed %d: %zu frames, manipulation scale %.2f\n", static_cast<int>(seed), m.frames.size(),
                m.manipulation_scale);
  }
}

TEST(Motion, IsSmooth) {
  Scene s = CylinderScene();
  Motion m = Generate(s);
  const double dt = 1.0 / m.rate_hz;
  double max_acc = 0, max_step = 0, max_hand_acc = 0;
  const int hand = s.sk.Find("RightHand");
  std::vector<Vec3> hand_pos;
  for (const MotionFrame& f : m.frames)
    hand_pos.push_back(ForwardKinematics(s.sk, f.world_from_root, f.angles)[hand].translation);
  for (size_t i = 1; i + 1 < m.frames.size(); ++i) {
    for (size_t j = 0; j < s.sk.joints.size(); ++j) {
      const Vec3 acc = (m.frames[i + 1].angles[j] - 2 * m.frames[i].angles[j] + m.frames[i - 1].angles[j]) / (dt * dt);
      max_acc = std::max(max_acc, acc.cwiseAbs().maxCoeff());
      const double step = (m.frames[i].angles[j] - m.frames[i - 1].angles[j]).cwiseAbs().maxCoeff();
      max_step = std::max(max_step, step);
    }
    max_hand_acc = std::max(max_hand_acc, ((hand_pos[i + 1] - 2 * hand_pos[i] + hand_pos[i - 1]) / (dt * dt)).norm());
  }
  std::printf("max joint acceleration %.1f rad/s^2, max step %.4f rad/frame, max wrist acceleration %.2f m/s^2\n",
              max_acc, max_step, max_hand_acc);
  // Minimum-jerk segments: peak acceleration 5.8 * amplitude / T^2 and peak
  // velocity 1.9 * amplitude / T; fingers open ~1 rad in ~0.4 s when releasing.
  EXPECT_LT(max_acc, 60.0);
  EXPECT_LT(max_step, 0.03);       // < 1.7 deg per 1/240 s (7 rad/s): no jumps
  EXPECT_LT(max_hand_acc, 8.0);    // everyday reaching peaks at a few m/s^2
}

TEST(Motion, ObjectFollowsTheHandOnlyWhileHeld) {
  Scene s = CylinderScene();
  Motion m = Generate(s);
  const int hand = s.sk.Find("RightHand");
  bool seen_held = false, released = false;
  double max_lift = 0;
  for (const MotionFrame& f : m.frames) {
    const Rigid3 w_hand = ForwardKinematics(s.sk, f.world_from_root, f.angles)[hand];
    if (f.object_held) {
      seen_held = true;
      const Rigid3 object_from_hand = f.world_from_object.Inverse() * w_hand;
      EXPECT_LT((object_from_hand.translation - m.object_from_hand.translation).norm(), 1e-9);
      EXPECT_LT(RotationErrorDeg(object_from_hand.rotation, m.object_from_hand.rotation), 1e-6);
      max_lift = std::max(max_lift, f.world_from_object.translation.z() - s.object.world_from_object.translation.z());
    } else if (!seen_held) {
      EXPECT_EQ(f.world_from_object.translation, s.object.world_from_object.translation);
    } else {
      released = true;
      EXPECT_EQ(f.world_from_object.translation, m.world_from_object_placed.translation);
    }
  }
  EXPECT_TRUE(seen_held);
  EXPECT_TRUE(released);
  EXPECT_GT(max_lift, 0.10);
  // Put down on the same counter (height unchanged, upright) within 1 mm / 0.1 deg.
  EXPECT_NEAR(m.world_from_object_placed.translation.z(), s.object.world_from_object.translation.z(), 0.001);
  EXPECT_LT(std::acos(std::min(1.0, (m.world_from_object_placed.rotation * Vec3::UnitZ()).z())) / kDeg, 0.1);
}

TEST(Motion, PhasesComeInOrder) {
  Scene s = CylinderScene();
  Motion m = Generate(s);
  std::vector<MotionPhase> seen;
  for (const MotionFrame& f : m.frames)
    if (seen.empty() || seen.back() != f.phase) seen.push_back(f.phase);
  std::vector<MotionPhase> expect = {MotionPhase::kIdle,     MotionPhase::kReach,   MotionPhase::kApproach,
                                     MotionPhase::kGrasp,    MotionPhase::kManipulate, MotionPhase::kPlace,
                                     MotionPhase::kRelease,  MotionPhase::kRetreat, MotionPhase::kReturn,
                                     MotionPhase::kIdle};
  EXPECT_EQ(seen, expect);
  EXPECT_NEAR(m.frames[1].time_s - m.frames[0].time_s, 1.0 / 240.0, 1e-12);
}

TEST(Motion, DeterministicForASeed) {
  Scene s = CylinderScene();
  MotionOptions opt;
  opt.seed = 42;
  Motion a = Generate(s, opt), b = Generate(s, opt);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (size_t i = 0; i < a.frames.size(); ++i)
    for (size_t j = 0; j < a.frames[i].angles.size(); ++j) ASSERT_EQ(a.frames[i].angles[j], b.frames[i].angles[j]);
  opt.seed = 43;
  Motion c = Generate(s, opt);
  EXPECT_NE(a.frames.size() == c.frames.size() ? (a.frames[300].angles[s.sk.Find("RightArm")] -
                                                  c.frames[300].angles[s.sk.Find("RightArm")]).norm()
                                               : 1.0,
            0.0);
}

TEST(Motion, OtherShapesAndTheLeftHand) {
  // Sphere (radius 4 cm): fingers reaching beyond its equator may miss, but
  // every finger that reaches the surface stops on it.
  Scene s = CylinderScene();
  s.object.signed_distance = SphereSdf(0.04);
  Motion m = Generate(s);
  int touching = 0;
  for (const FingerContact& c : m.contacts) {
    if (!c.touching) continue;
    ++touching;
    EXPECT_LT(std::abs(c.signed_distance_m), 0.002) << c.tip;
  }
  EXPECT_GE(touching, 4);
  // The mirrored case: the cylinder on the actor's left, grasped with the left hand.
  Scene l = CylinderScene();
  l.object.world_from_object.translation.x() = -0.12;
  MotionOptions opt;
  opt.hand = "Left";
  Motion ml = Generate(l, opt);
  for (const FingerContact& c : ml.contacts) EXPECT_TRUE(c.touching) << c.tip << " " << c.signed_distance_m;
  int held = 0;
  EXPECT_LT(WorstTipDistance(l, ml, &held), 0.002);
  EXPECT_GT(held, 0);
  EXPECT_NE(ml.contacts[0].tip.find("Left"), std::string::npos);
  // A 6 x 6 x 12 cm box: the palm lies flat on a side face and the fingers wrap
  // around the front edge. The thumb follows the fingers, its distal bone ends
  // up across that edge and its tip cannot reach a face without sinking in; the
  // generator reports that (touching = false) instead of forcing the tip in.
  Scene b = CylinderScene();
  b.object.signed_distance = BoxSdf(Vec3(0.03, 0.03, 0.06));
  Motion mb = Generate(b, {});
  int box_touching = 0;
  for (const FingerContact& c : mb.contacts) {
    EXPECT_EQ(c.touching, std::abs(c.signed_distance_m) < 0.002) << c.tip << " " << c.signed_distance_m;
    box_touching += c.touching;
    std::printf("box: %s %s %.1f mm\n", c.tip.c_str(), c.touching ? "touching" : "not touching",
                c.signed_distance_m * 1000);
  }
  EXPECT_GE(box_touching, 4);
}

TEST(Motion, FullBodyLeansToReachFurther) {
  // 62 cm in front of the feet, on a 0.8 m table: beyond the arm alone.
  Scene s = CylinderScene();
  s.object.world_from_object.translation = Vec3(0.15, 0.62, 0.88);
  auto arm_only = GenerateGraspMotion(s.sk, s.world_from_root, s.object, {});
  ASSERT_FALSE(arm_only.ok());
  EXPECT_EQ(arm_only.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(arm_only.status().message().find("out of reach"), std::string::npos) << arm_only.status().message();
  MotionOptions opt;
  opt.full_body = true;
  Motion m = Generate(s, opt);
  int held = 0;
  EXPECT_LT(WorstTipDistance(s, m, &held), 0.002);
  double max_lean = 0;
  const int spine = s.sk.Find("Spine"), spine1 = s.sk.Find("Spine1"), head = s.sk.Find("Head");
  double best_gaze = 180;
  for (const MotionFrame& f : m.frames) {
    max_lean = std::max(max_lean, f.angles[spine].x() + f.angles[spine1].x());
    if (f.phase == MotionPhase::kGrasp) {
      auto fk = ForwardKinematics(s.sk, f.world_from_root, f.angles);
      const Vec3 gaze = fk[head].rotation * Vec3::UnitZ();
      const Vec3 to_obj = (f.world_from_object.translation - fk[head].translation).normalized();
      best_gaze = std::min(best_gaze, std::acos(std::min(1.0, gaze.dot(to_obj))) / kDeg);
    }
  }
  std::printf("full body: max forward lean %.1f deg, gaze error at grasp %.1f deg\n", max_lean / kDeg, best_gaze);
  EXPECT_GT(max_lean, 10 * kDeg);
  EXPECT_LT(best_gaze, 5.0);
  for (const MotionFrame& f : m.frames) ASSERT_EQ(MaxLimitViolation(s.sk, f.angles), 0.0);
}

TEST(Motion, GraspsAcrossTheWorkspace) {
  // Near the midline and close to the chest the seeded side-grasp direction is
  // beyond the wrist's limits; the generator turns the approach instead.
  Scene s = CylinderScene();
  s.object.world_from_object.translation = Vec3(0.0, 0.25, 1.1);
  Motion near = Generate(s);
  for (const FingerContact& c : near.contacts) EXPECT_TRUE(c.touching) << c.tip;
  // Full body: a 2 x 2 x 2 grid from 25 to 55 cm ahead, 0 to 30 cm to the
  // right and 0.9 to 1.2 m high, every placement grasped with all five tips.
  MotionOptions opt;
  opt.full_body = true;
  int planned = 0;
  for (double x : {0.0, 0.3})
    for (double y : {0.25, 0.55})
      for (double z : {0.9, 1.2}) {
        s.object.world_from_object.translation = Vec3(x, y, z);
        auto m = GenerateGraspMotion(s.sk, s.world_from_root, s.object, opt);
        ASSERT_TRUE(m.ok()) << m.status().ToString();
        ++planned;
        for (const FingerContact& c : m->contacts) EXPECT_TRUE(c.touching) << c.tip << " at " << x << " " << y << " " << z;
      }
  EXPECT_EQ(planned, 8);
}

TEST(Motion, SensorTrajectoriesFollowTheFingertips) {
  Scene s = CylinderScene();
  Motion m = Generate(s);
  auto ms = LoadMarkerSet(testing::ConfigPath("marker_sets/intricate_two_hand.yaml"));
  ASSERT_TRUE(ms.ok());
  ASSERT_TRUE(BindMarkerSet(s.sk, &*ms).ok());
  auto tracks = SensorTrajectories(s.sk, *ms, m);
  ASSERT_EQ(tracks.size(), m.frames.size());
  ASSERT_EQ(tracks[0].size(), 12u);
  // The right index nail sensor stays within 2 cm of its fingertip in every frame
  // (it sits 55 % along a 2 cm distal phalanx, 9 mm above the bone).
  const int idx = ms->FindStation(2);
  const int tip = s.sk.Find("RightHandIndexTip");
  double worst = 0;
  for (size_t i = 0; i < m.frames.size(); ++i) {
    const Vec3 t = ForwardKinematics(s.sk, m.frames[i].world_from_root, m.frames[i].angles)[tip].translation;
    worst = std::max(worst, (tracks[i][idx].translation - t).norm());
  }
  EXPECT_NEAR(worst, std::hypot(0.45 * 0.020, 0.009), 1e-6);
}

TEST(Motion, FullBodyStepsTowardsAFarObject) {
  // 1 m ahead on a 0.8 m table: out of reach even leaning, reachable after a 40 cm step.
  Scene s = CylinderScene();
  s.object.world_from_object.translation = Vec3(0.15, 1.0, 0.88);
  MotionOptions opt;
  opt.full_body = true;
  EXPECT_FALSE(GenerateGraspMotion(s.sk, s.world_from_root, s.object, opt).ok());
  opt.step_length_m = 0.4;
  Motion m = Generate(s, opt);
  for (const FingerContact& c : m.contacts) EXPECT_TRUE(c.touching) << c.tip;
  const int lfoot = s.sk.Find("LeftFoot"), rfoot = s.sk.Find("RightFoot");
  const auto fk0 = ForwardKinematics(s.sk, m.frames[0].world_from_root, m.frames[0].angles);
  double stance_slip = 0, lowest_toe = 1e9, max_step = 0, max_lift = 0;
  bool stepped = false;
  for (size_t i = 0; i < m.frames.size(); ++i) {
    const MotionFrame& f = m.frames[i];
    stepped |= f.phase == MotionPhase::kStep;
    auto fk = ForwardKinematics(s.sk, f.world_from_root, f.angles);
    stance_slip = std::max(stance_slip, (fk[lfoot].translation - fk0[lfoot].translation).norm());
    for (const char* toe : {"LeftToeEnd", "RightToeEnd"}) lowest_toe = std::min(lowest_toe, fk[s.sk.Find(toe)].translation.z());
    max_lift = std::max(max_lift, fk[rfoot].translation.z() - fk0[rfoot].translation.z());
    ASSERT_EQ(MaxLimitViolation(s.sk, f.angles), 0.0);
    if (i > 0)
      for (size_t j = 0; j < f.angles.size(); ++j)
      {
        const double st = (f.angles[j] - m.frames[i - 1].angles[j]).cwiseAbs().maxCoeff();
        max_step = std::max(max_step, st);
      }
  }
  const auto fk_end = ForwardKinematics(s.sk, m.frames.back().world_from_root, m.frames.back().angles);
  std::printf("step: stance foot slip %.3f mm, lowest toe %.1f mm, foot lift %.1f mm, max step %.4f rad/frame\n",
              stance_slip * 1000, lowest_toe * 1000, max_lift * 1000, max_step);
  EXPECT_TRUE(stepped);
  EXPECT_LT(stance_slip, 0.001);
  EXPECT_GT(lowest_toe, -0.002);  // feet never sink into the floor
  EXPECT_NEAR(max_lift, 0.05, 0.005);
  EXPECT_NEAR((fk_end[rfoot].translation - fk0[rfoot].translation).dot(Vec3::UnitY()), 0.4, 0.002);
  EXPECT_LT(max_step, 0.03);
}

TEST(Motion, FullBodyHandsRestOnTheTable) {
  // The actor stands beside a 0.95 m high table whose edge is 0.27 m in front
  // of the pelvis; a 9 x 6 x 12 cm box stands on it 0.16 m in from the edge,
  // in front of the right hand (sample session s02's layout). At idle both hands rest on the table top near the edge
  // (not below it), the left hand stays there all take, and no hand part goes
  // into the table.
  Scene s = CylinderScene();
  const Vec3 table_half(0.75, 0.5, 0.02), table_center(0.0, 0.77, 0.95 - 0.02);
  const SignedDistanceFn table_box = BoxSdf(table_half);
  s.object.name = "box";
  s.object.signed_distance = BoxSdf(Vec3(0.045, 0.03, 0.06));
  s.object.world_from_object.translation = Vec3(0.12, 0.43, 0.95 + 0.06);
  s.object.world_support = [table_box, table_center](const Vec3& p) { return table_box(p - table_center); };
  MotionOptions opt;
  opt.full_body = true;
  opt.rest_hands_on_support = true;
  // Some stances have no reach from the rest that keeps off the table and the
  // box (the generator then fails and closecap-synth tries the next stance):
  // the actor shifts sideways like closecap-synth's stances until one works.
  std::optional<Motion> found;
  double shift_used = 0;
  for (double shift : {0.0, 0.03, -0.03, 0.06, -0.06, 0.09}) {
    Scene t = s;
    t.world_from_root = Rigid3(Quat::Identity(), Vec3(shift, 0, 0)) * s.world_from_root;
    auto r = GenerateGraspMotion(t.sk, t.world_from_root, t.object, opt);
    if (r.ok()) {
      found = std::move(*r);
      shift_used = shift;
      s = t;
      break;
    }
    std::printf("stance shifted %.2f m: %s\n", shift, r.status().ToString().c_str());
  }
  ASSERT_TRUE(found.has_value());
  std::printf("stance shifted %.2f m: planned\n", shift_used);
  const Motion& m = *found;
  int touching = 0;
  for (const FingerContact& c : m.contacts) touching += c.touching;
  EXPECT_GE(touching, 3);
  const int lhand = s.sk.Find("LeftHand"), rhand = s.sk.Find("RightHand");
  const auto fk0 = ForwardKinematics(s.sk, m.frames[0].world_from_root, m.frames[0].angles);
  const auto fk_end = ForwardKinematics(s.sk, m.frames.back().world_from_root, m.frames.back().angles);
  // At rest: both hands on the table top (above it, inside its footprint), in front of the body.
  for (int h : {lhand, rhand}) {
    const Vec3 wrist = fk0[h].translation;
    EXPECT_GT(wrist.y(), 0.15);
    EXPECT_LT(wrist.y(), 0.35);
    EXPECT_NEAR(wrist.z(), 0.95 + 0.03, 0.01);
    EXPECT_LT((fk_end[h].translation - wrist).norm(), 0.002) << "the take ends in the rest pose";
  }
  double lowest = 1e9, left_drift = 0;
  int tips_on_table = 0;
  for (const char* side : {"Left", "Right"}) {
    auto chains = HandFingerChains(s.sk, side);
    ASSERT_TRUE(chains.ok());
    for (const FingerChain& c : *chains) {
      // The tip end site is the skin's end: 9.5-11.5 mm above the table when the pulp lies on it.
      const double d = s.object.world_support(fk0[c.tip_joint].translation);
      std::printf("rest %s: %.1f mm above the table\n", c.tip.c_str(), d * 1000);
      tips_on_table += d < 0.016;
    }
  }
  EXPECT_GE(tips_on_table, 8);
  for (const MotionFrame& f : m.frames) {
    ASSERT_EQ(MaxLimitViolation(s.sk, f.angles), 0.0);
    const auto fk = ForwardKinematics(s.sk, f.world_from_root, f.angles);
    left_drift = std::max(left_drift, (fk[lhand].translation - fk0[lhand].translation).norm());
    // Finger bones are >= 7 mm thick (radius): joint centres stay that far above the top (1 mm tolerance);
    // the right hand between the rest and the pre-grasp (at the box its fingers may close onto the table).
    const bool free_phase = f.phase == MotionPhase::kIdle || f.phase == MotionPhase::kReach || f.phase == MotionPhase::kReturn;
    for (int h : {lhand, rhand})
      for (int j : s.sk.Subtree(h))
        if (h == lhand || free_phase) {
          lowest = std::min(lowest, s.object.world_support(fk[j].translation) - 0.007);
          // Nor does the reach from the rest pass through the box.
          if (f.phase != MotionPhase::kIdle)
            lowest = std::min(lowest, s.object.signed_distance(f.world_from_object.Inverse() * fk[j].translation) - 0.007);
        }
  }
  std::printf("rest: left hand drift %.2f mm, deepest hand joint in table or box %.2f mm (finger radius 7 mm)\n", left_drift * 1000,
              -lowest * 1000);
  EXPECT_LT(left_drift, 0.001);
  EXPECT_GT(lowest, -0.001);
}

TEST(Motion, RejectsBadInput) {
  Scene s = CylinderScene();
  MotionOptions bad;
  bad.rate_hz = 0;
  EXPECT_EQ(GenerateGraspMotion(s.sk, s.world_from_root, s.object, bad).status().code(), StatusCode::kInvalidArgument);
  bad = {};
  bad.hand = "Middle";
  EXPECT_FALSE(GenerateGraspMotion(s.sk, s.world_from_root, s.object, bad).ok());
  GraspObject o = s.object;
  o.grasp_center = Vec3(0, 0, 0.5);  // outside the cylinder
  auto r = GenerateGraspMotion(s.sk, s.world_from_root, o, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("not inside"), std::string::npos);
  o = s.object;
  o.signed_distance = nullptr;
  EXPECT_FALSE(GenerateGraspMotion(s.sk, s.world_from_root, o, {}).ok());
}

}  // namespace
}  // namespace closecap::skeleton
