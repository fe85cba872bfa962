// Inverse kinematics: reaches reachable targets exactly, respects limits, and
// ends at the closest pose (converged = false) for unreachable ones.
#include <gtest/gtest.h>

#include "pipeline/skeleton/ik.h"
#include "tests/skeleton/test_util.h"

namespace closecap::skeleton {
namespace {

constexpr double kDeg = M_PI / 180.0;

TEST(Ik, RecoversAPoseProducedByForwardKinematics) {
  Skeleton sk = testing::Adult();
  auto dofs = FreeDofs(sk, {"RightShoulder", "RightArm", "RightForeArm", "RightHand"});
  ASSERT_TRUE(dofs.ok());
  // Target = FK of a known in-limit posture; the solver starts elsewhere.
  JointAngles truth = sk.ZeroAngles();
  truth[sk.Find("RightArm")] = Vec3(10 * kDeg, 40 * kDeg, 50 * kDeg);
  truth[sk.Find("RightForeArm")] = Vec3(-30 * kDeg, 70 * kDeg, 0);
  truth[sk.Find("RightHand")] = Vec3(0, 10 * kDeg, -20 * kDeg);
  const int hand = sk.Find("RightHand");
  IkGoal goal;
  goal.joint = hand;
  goal.world_from_target = ForwardKinematics(sk, Rigid3(), truth)[hand];
  JointAngles start = sk.ZeroAngles();
  start[sk.Find("RightArm")] = Vec3(0, 55 * kDeg, 25 * kDeg);
  start[sk.Find("RightForeArm")] = Vec3(0, 60 * kDeg, 0);
  auto r = SolveIk(sk, Rigid3(), start, *dofs, {goal});
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->converged);
  EXPECT_LT(r->position_error_m, 1e-5);
  EXPECT_LT(r->rotation_error_rad, 1e-4);
  EXPECT_EQ(MaxLimitViolation(sk, r->angles), 0.0);
  // Only the listed joints moved.
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const std::string& n = sk.joints[j].name;
    if (n == "RightShoulder" || n == "RightArm" || n == "RightForeArm" || n == "RightHand") continue;
    EXPECT_EQ(r->angles[j], start[j]) << n;
  }
}

TEST(Ik, UnreachableTargetEndsAtFullStretch) {
  Skeleton sk = testing::Adult();
  auto dofs = FreeDofs(sk, {"RightArm", "RightForeArm"});
  ASSERT_TRUE(dofs.ok());
  const auto fk0 = ForwardKinematics(sk, Rigid3(), sk.ZeroAngles());
  const Vec3 shoulder = fk0[sk.Find("RightArm")].translation;
  IkGoal goal;
  goal.joint = sk.Find("RightHand");
  goal.use_rotation = false;
  goal.world_from_target = Rigid3(Quat::Identity(), shoulder + Vec3(0, 0, 1.0));  // 1 m straight ahead
  auto r = SolveIk(sk, Rigid3(), sk.ZeroAngles(), *dofs, {goal});
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->converged);
  // Arm length 0.53 m: the best is the arm straight towards the target, 0.47 m short.
  EXPECT_NEAR(r->position_error_m, 1.0 - 0.53, 2e-3);
  EXPECT_EQ(MaxLimitViolation(sk, r->angles), 0.0);
}

TEST(Ik, RejectsBadInput) {
  Skeleton sk = testing::Adult();
  IkGoal goal;
  goal.joint = 9999;
  EXPECT_FALSE(SolveIk(sk, Rigid3(), sk.ZeroAngles(), {}, {goal}).ok());
  IkOptions bad;
  bad.damping = 0;
  EXPECT_FALSE(bad.Check().ok());
  EXPECT_FALSE(FreeDofs(sk, {"NoSuchJoint"}).ok());
}

}  // namespace
}  // namespace closecap::skeleton
