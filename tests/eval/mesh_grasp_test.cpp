// The motion generator grasping a triangle-mesh object (through
// MeshSignedDistance), with contacts and penetration measured by closecap_eval.
#include <gtest/gtest.h>

#include "pipeline/eval/metrics.h"
#include "pipeline/skeleton/motion.h"

namespace closecap {
namespace {

TEST(MeshGrasp, FingertipsOnTheMeshAndNoDeepPenetration) {
  auto sk = skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml");
  ASSERT_TRUE(sk.ok()) << sk.status().ToString();
  const Rigid3 root = skeleton::StandingRootPose(*sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  // A 64-sided, 7.5 cm wide, 15 cm tall cylinder mesh on a counter in front of the actor.
  const eval::TriangleMesh mesh = eval::MakeCylinder(0.0375, 0.075, 64);
  eval::MeshSignedDistance sdf(mesh);
  skeleton::GraspObject obj;
  obj.name = "mesh_cylinder";
  obj.signed_distance = sdf.AsFunction();
  obj.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  skeleton::MotionOptions opt;
  opt.seed = 3;
  auto m = skeleton::GenerateGraspMotion(*sk, root, obj, opt);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  auto chains = skeleton::HandFingerChains(*sk, "Right");
  ASSERT_TRUE(chains.ok());
  double worst_tip = 0, worst_penetration = 0;
  int held = 0;
  for (size_t i = 0; i < m->frames.size(); i += 4) {
    const auto& f = m->frames[i];
    if (!f.object_held) continue;
    ++held;
    auto fk = skeleton::ForwardKinematics(*sk, f.world_from_root, f.angles);
    std::vector<Vec3> hand_points;
    for (int j : sk->Subtree(sk->Find("RightHand"))) hand_points.push_back(f.world_from_object.Inverse() * fk[j].translation);
    for (const auto& c : *chains)
      worst_tip = std::max(worst_tip, std::abs(sdf(f.world_from_object.Inverse() * fk[c.tip_joint].translation)));
    auto pen = eval::MaxPenetration(mesh, hand_points);
    ASSERT_TRUE(pen.ok());
    worst_penetration = std::max(worst_penetration, pen->max_depth_m);
  }
  std::printf("mesh grasp: %d held frames checked, worst fingertip distance %.3f mm, worst joint penetration %.3f mm\n",
              held, worst_tip * 1000, worst_penetration * 1000);
  EXPECT_GT(held, 50);
  EXPECT_LT(worst_tip, 0.002);
  EXPECT_LT(worst_penetration, 0.002);
}

}  // namespace
}  // namespace closecap
