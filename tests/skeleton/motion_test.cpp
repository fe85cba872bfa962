#include <gtest/gtest.h>

#include "pipeline/skeleton/motion.h"
#include "tests/skeleton/test_util.h"

namespace closecap::skeleton {
namespace {

using testing::Adult;

struct Scene {
  Skeleton sk = Adult();
  Rigid3 world_from_root;
  GraspObject object;
};

// Actor standing at the origin facing +y in a z-up world; a 7 cm wide, 16 cm tall
// cylinder stands on a 0.97 m counter 32 cm in front of the actor, a little to the right.
Scene CylinderScene() {
  Scene s;
  s.world_from_root = StandingRootPose(s.sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  s.object.name = "cylinder";
  s.object.signed_distance = CylinderSdf(0.035, 0.08);
  s.object.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  return s;
}

TEST(Motion, GraspTakeMeetsConstraints) {
  Scene s = CylinderScene();
  MotionOptions opt;
  auto m = GenerateGraspMotion(s.sk, s.world_from_root, s.object, opt);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  ASSERT_GT(m->frames.size(), 240u * 5);
  for (const FingerContact& c : m->contacts) {
    EXPECT_TRUE(c.touching) << c.tip;
    EXPECT_LT(std::abs(c.signed_distance_m), 0.002) << c.tip;
    std::printf("%s closure %.3f sdf %.5f\n", c.tip.c_str(), c.closure, c.signed_distance_m);
  }
}

}  // namespace
}  // namespace closecap::skeleton
