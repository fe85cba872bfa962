// Contact-aware IK (stages/skeleton_ik/contact.h) on a synthetic grasp: the
// motion generator closes a right hand on a cylinder mesh, the fingers'
// capsules resting on its surface; the marker set's sensors are simulated
// with LIBERTY noise, solved with ActorSolver, and the contact pass must take
// the fingers that noise and solve put inside the mesh back to its surface
// without moving them away from the truth or from their sensors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <cmath>
#include <map>
#include <random>

#include "pipeline/eval/mesh.h"
#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "pipeline/skeleton/motion.h"
#include "stages/skeleton_ik/contact.h"
#include "stages/skeleton_ik/smoother.h"
#include "stages/skeleton_ik/take_frames.h"

namespace closecap::actor {
namespace {

constexpr double kDeg = M_PI / 180.0;
// LIBERTY noise per axis (actor_ik.h): 0.71 mm, 0.15 deg.
constexpr double kPosSigma = 0.00071;
constexpr double kRotSigma = 0.15 * kDeg;
// The test's finger capsules: 4 mm around the bone line (half a phalanx).
constexpr double kRadius = 0.004;

struct Scene {
  skeleton::Skeleton sk;  // the nominal actor the IK and the contact pass use
  skeleton::MarkerSet ms;
  skeleton::Skeleton true_sk;  // the actor that moved (phalanges scaled)
  skeleton::MarkerSet true_ms;
  eval::TriangleMesh mesh;
  skeleton::Motion motion;
  std::vector<TakeFrame> frames;
};

// A 64-sided 7.5 cm wide, 15 cm tall cylinder on a counter in front of a
// standing actor (tests/eval/mesh_grasp_test.cpp's scene), grasped with the
// fingers' bone lines stopping `clearance_m` off its surface: the truth's
// capsules of that radius touch it. Sensors: the two-hand marker set, with LIBERTY noise.
Scene MakeScene(uint64_t seed, double clearance_m, double phalanx_scale = 1.0) {
  Scene s;
  auto sk = skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml");
  EXPECT_TRUE(sk.ok()) << sk.status().ToString();
  s.sk = *sk;
  auto ms = skeleton::LoadMarkerSet(std::string(CLOSECAP_SOURCE_DIR) + "/configs/marker_sets/intricate_two_hand.yaml");
  EXPECT_TRUE(ms.ok()) << ms.status().ToString();
  s.ms = *ms;
  EXPECT_TRUE(skeleton::BindMarkerSet(s.sk, &s.ms).ok());
  // The actor's phalanges differ from the skeleton file (issue 15: real hands are 12-22 % larger).
  s.true_sk = s.sk;
  for (auto& j : s.true_sk.joints)
    if (j.parent >= 0 && s.sk.joints[j.parent].name.find("Hand") != std::string::npos &&
        s.sk.joints[j.parent].name != "RightHand" && s.sk.joints[j.parent].name != "LeftHand")
      j.offset *= phalanx_scale;
  s.true_ms = *ms;
  EXPECT_TRUE(skeleton::BindMarkerSet(s.true_sk, &s.true_ms).ok());
  const Rigid3 root = skeleton::StandingRootPose(s.sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  s.mesh = eval::MakeCylinder(0.0375, 0.075, 64);
  eval::MeshSignedDistance sdf(s.mesh);
  skeleton::GraspObject obj;
  obj.name = "mesh_cylinder";
  obj.signed_distance = sdf.AsFunction();
  obj.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  skeleton::MotionOptions mo;
  mo.seed = seed;
  mo.fingertip_clearance_m = clearance_m;
  auto m = skeleton::GenerateGraspMotion(s.true_sk, root, obj, mo);
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  s.motion = *m;
  s.frames = TakeFramesFromPoses(
      skeleton::AddSensorNoise(skeleton::SensorTrajectories(s.true_sk, s.true_ms, s.motion), kPosSigma, kRotSigma, seed));
  return s;
}

ContactOptions TestOptions(double radius) {
  ContactOptions o;
  o.proximal_radius_m = o.middle_radius_m = o.distal_radius_m = radius;
  return o;
}

ContactObject Cylinder(const Scene& s) {
  auto o = MakeContactObject("cylinder", s.mesh);
  EXPECT_TRUE(o.ok()) << o.status().ToString();
  for (size_t f = 0; f < s.motion.frames.size(); ++f) o->world_from_object[f] = s.motion.frames[f].world_from_object;
  return *o;
}

// RMS and max fingertip error (right hand) against the truth over the frames
// where the object is held.
struct TipError {
  double rms_m = 0, max_m = 0;
};
TipError FingertipError(const Scene& s, const std::vector<ActorPose>& poses) {
  auto chains = skeleton::HandFingerChains(s.sk, "Right");
  EXPECT_TRUE(chains.ok());
  double sum = 0;
  int n = 0;
  TipError e;
  for (size_t f = 0; f < poses.size(); ++f) {
    if (!s.motion.frames[f].object_held) continue;
    const auto fe = skeleton::ForwardKinematics(s.sk, poses[f].world_from_root, poses[f].angles);
    const auto ft = skeleton::ForwardKinematics(s.true_sk, s.motion.frames[f].world_from_root, s.motion.frames[f].angles);
    for (const auto& c : *chains) {
      const double d = (fe[c.tip_joint].translation - ft[c.tip_joint].translation).norm();
      sum += d * d;
      ++n;
      e.max_m = std::max(e.max_m, d);
    }
  }
  e.rms_m = std::sqrt(sum / std::max(n, 1));
  return e;
}

// The generator lets a distal bone sink up to 1.5 mm into the surface (soft
// pulp, pipeline/skeleton/motion.cpp) so the tip can still reach it.
constexpr double kGeneratorPulpAllowance = 0.0015;

// Jitter as eval measures it: RMS second difference of the right hand's
// fingertip positions over consecutive frames.
double TipJitter(const skeleton::Skeleton& sk, const std::vector<Rigid3>& root,
                 const std::vector<skeleton::JointAngles>& angles) {
  auto chains = skeleton::HandFingerChains(sk, "Right");
  EXPECT_TRUE(chains.ok());
  std::vector<std::vector<Vec3>> tips(angles.size());
  for (size_t f = 0; f < angles.size(); ++f) {
    const auto fk = skeleton::ForwardKinematics(sk, root[f], angles[f]);
    for (const auto& c : *chains) tips[f].push_back(fk[c.tip_joint].translation);
  }
  double sum = 0;
  int n = 0;
  for (size_t f = 1; f + 1 < tips.size(); ++f)
    for (size_t c = 0; c < tips[f].size(); ++c) {
      sum += (tips[f + 1][c] - 2 * tips[f][c] + tips[f - 1][c]).squaredNorm();
      ++n;
    }
  return std::sqrt(sum / std::max(n, 1));
}
double TipJitter(const Scene& s, const std::vector<ActorPose>& poses) {
  std::vector<Rigid3> root;
  std::vector<skeleton::JointAngles> angles;
  for (const auto& p : poses) root.push_back(p.world_from_root), angles.push_back(p.angles);
  return TipJitter(s.sk, root, angles);
}

TEST(Contact, TruthCapsulesRestOnTheCylinder) {
  const Scene s = MakeScene(3, kRadius);
  auto hand = BuildHandModel(s.sk, s.ms, TestOptions(kRadius));
  ASSERT_TRUE(hand.ok()) << hand.status().ToString();
  ASSERT_EQ(hand->fingers.size(), 10u);
  for (const auto& f : hand->fingers) EXPECT_EQ(f.sensors.size(), 1u) << f.name;  // the distal sensor
  std::vector<ActorPose> truth;
  for (const auto& f : s.motion.frames) truth.push_back({f.world_from_root, f.angles, 0});
  const auto fig = MeasureContacts(s.sk, *hand, {Cylinder(s)}, s.frames, truth, TestOptions(kRadius));
  std::printf("truth: %s\n", fig.ToJson().dump().c_str());
  EXPECT_EQ(fig.frames_with_objects, static_cast<int>(s.frames.size()));
  EXPECT_LT(fig.max_penetration_m, kGeneratorPulpAllowance);
  // The thumb's side lies on the cylinder while it is held (seconds at 240 Hz); the left hand never comes near.
  EXPECT_GT(fig.contact_frames.at("RightHandThumb"), 300);
  for (const char* f : {"LeftHandThumb", "LeftHandIndex", "LeftHandMiddle", "LeftHandRing", "LeftHandPinky"})
    EXPECT_EQ(fig.contact_frames.at(f), 0) << f;
}

// IK on noisy sensors, then the pass; every claim of contact.h checked against the truth.
// `smoothed`: as the stage runs (smoother.h, then the pass with its temporal smoothing); otherwise per-frame
// IK on the raw noisy sensors and per-frame corrections (smoothing off), where the noise alone puts fingers
// into the object.
struct PassFigures {
  double before_max_m = 0, before_p95_m = 0, after_max_m = 0, after_p95_m = 0;
  double tip_rms_before_m = 0, tip_rms_after_m = 0, jitter_ik_m = 0, jitter_after_m = 0;
};
PassFigures CheckPass(double radius, bool smoothed) {
  PassFigures out;
  const Scene s = MakeScene(3, radius);
  const Rigid3 root = s.motion.frames.front().world_from_root;
  auto solver = ActorSolver::Create(s.sk, s.ms, root, ActorIkOptions{});
  EXPECT_TRUE(solver.ok()) << solver.status().ToString();
  SmootherOptions sm;
  sm.enabled = smoothed;
  std::vector<ActorPose> poses = SolveTake(*solver, s.frames, sm);
  ContactOptions o = TestOptions(radius);
  if (!smoothed) o.rounds = 1, o.smoothing_frames = 0;
  auto hand = BuildHandModel(s.sk, s.ms, o);
  EXPECT_TRUE(hand.ok());
  const std::vector<ContactObject> objects = {Cylinder(s)};
  const auto before = MeasureContacts(s.sk, *hand, objects, s.frames, poses, o);
  const TipError tip_before = FingertipError(s, poses);
  const std::vector<ActorPose> ik = poses;
  const auto pass = ResolveContacts(*solver, *hand, objects, s.frames, o, &poses);
  const auto after = MeasureContacts(s.sk, *hand, objects, s.frames, poses, o);
  const TipError tip_after = FingertipError(s, poses);
  std::printf("radius %.1f mm: before max %.3f p95 %.3f mm (%d penetrating frames; %s); after max %.3f p95 %.3f mm (%s)\n"
              "  pass %s\n  fingertip rms %.3f -> %.3f mm, max %.3f -> %.3f mm\n",
              radius * 1e3, before.max_penetration_m * 1e3, before.p95_penetration_m * 1e3, before.penetrating_frames,
              before.deepest.c_str(), after.max_penetration_m * 1e3, after.p95_penetration_m * 1e3,
              after.deepest.c_str(), pass.ToJson().dump().c_str(), tip_before.rms_m * 1e3, tip_after.rms_m * 1e3,
              tip_before.max_m * 1e3, tip_after.max_m * 1e3);
  std::vector<Rigid3> true_root;
  std::vector<skeleton::JointAngles> true_angles;
  for (const auto& f : s.motion.frames) true_root.push_back(f.world_from_root), true_angles.push_back(f.angles);
  const double jitter_truth = TipJitter(s.true_sk, true_root, true_angles), jitter_ik = TipJitter(s, ik),
               jitter_after = TipJitter(s, poses);
  std::printf("  fingertip jitter: truth %.4f mm, IK %.4f mm, after the pass %.4f mm\n", jitter_truth * 1e3,
              jitter_ik * 1e3, jitter_after * 1e3);
  out = {before.max_penetration_m, before.p95_penetration_m, after.max_penetration_m, after.p95_penetration_m,
         tip_before.rms_m, tip_after.rms_m, jitter_ik, jitter_after};
  EXPECT_GT(pass.candidates, 100);
  // The worst tip no further from the truth than the allowed residual increase.
  EXPECT_LE(tip_after.max_m, tip_before.max_m + o.max_position_increase_m);
  // Per frame: sensor residuals within the noise of the IK's, limits kept, and only fingers in contact moved
  // (or eased into and out of a contact over the smoothing's +-3 sigma frames).
  const int ease = o.rounds * static_cast<int>(std::ceil(3 * o.smoothing_frames));
  std::map<std::string, std::vector<double>> depth_at_ik;  // finger -> per frame
  for (const auto& f : hand->fingers) {
    HandModel one;
    one.fingers = {f};
    for (size_t i = 0; i < poses.size(); ++i)
      depth_at_ik[f.name].push_back(MeasureContacts(s.sk, one, objects, {s.frames[i]}, {ik[i]}, o).max_penetration_m);
  }
  int moved = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(skeleton::MaxLimitViolation(s.sk, poses[i].angles), 0.0) << "frame " << i;
    const auto r0 = solver->Residuals(s.frames[i].goals, ik[i]);
    const auto r1 = solver->Residuals(s.frames[i].goals, poses[i]);
    for (size_t g = 0; g < r0.size(); ++g) {
      EXPECT_LE(r1[g].position_m - r0[g].position_m, o.max_position_increase_m + 1e-9) << "frame " << i;
      EXPECT_LE(r1[g].orientation_rad - r0[g].orientation_rad, o.max_orientation_increase_rad + 1e-9) << "frame " << i;
    }
    EXPECT_TRUE(poses[i].world_from_root.translation == ik[i].world_from_root.translation);
    for (const auto& f : hand->fingers) {
      bool changed = false;
      for (int j : f.joints) changed |= poses[i].angles[j] != ik[i].angles[j];
      if (!changed) continue;
      ++moved;
      bool contact_near = false;
      for (long m = std::max(0L, static_cast<long>(i) - ease); m <= std::min<long>(poses.size() - 1, i + ease); ++m)
        contact_near |= depth_at_ik[f.name][m] > o.resolve_above_m;
      EXPECT_TRUE(contact_near) << f.name << " moved at frame " << i << " with no contact within " << ease << " frames";
    }
    // Everything outside the fingers (hand, arms, spine) is the IK's.
    for (size_t j = 0; j < s.sk.joints.size(); ++j) {
      bool finger = false;
      for (const auto& f : hand->fingers) finger |= std::find(f.joints.begin(), f.joints.end(), static_cast<int>(j)) != f.joints.end();
      if (!finger) EXPECT_TRUE(poses[i].angles[j] == ik[i].angles[j]) << s.sk.joints[j].name << " frame " << i;
    }
  }
  EXPECT_GT(moved, 100);
  return out;
}

// Per-frame IK on raw sensors: noise puts capsules 4 mm in; per-frame re-solves take them out, the fingertips
// staying where they were (RMS within a quarter of the per-axis noise).
TEST(Contact, PassTakesNoisyCapsulesOutOfTheCylinder) {
  const PassFigures f = CheckPass(kRadius, false);
  EXPECT_GT(f.before_max_m, 0.003);
  EXPECT_LE(f.after_max_m, 0.002);
  EXPECT_LT(f.after_p95_m, 0.25 * f.before_p95_m);
  EXPECT_LE(f.tip_rms_after_m, f.tip_rms_before_m + kPosSigma / 4);
}

// The stage's default model (radius 0: the bone line, how the simulator closes
// fingers and what eval measures) on a grasp made with that model.
TEST(Contact, PassTakesNoisyBoneLinesOutOfTheCylinder) {
  EXPECT_EQ(ContactOptions{}.distal_radius_m, 0.0);
  const PassFigures f = CheckPass(0.0, false);
  EXPECT_GT(f.before_max_m, 0.003);
  EXPECT_LE(f.after_max_m, 0.002);
  EXPECT_LT(f.after_p95_m, 0.25 * f.before_p95_m);
  EXPECT_LE(f.tip_rms_after_m, f.tip_rms_before_m + kPosSigma / 4);
}

// As the stage runs: smoothed sensors leave the capsules ~1 mm in (the grasp's own pulp allowance and what
// the smoother keeps of the noise); the pass halves that and adds no jitter (the corrections are smoothed).
// The tips may move by the truth's 0.57 mm of distal sinking that the pass does not allow: half the noise.
TEST(Contact, SmoothedPassAddsNoJitter) {
  const PassFigures f = CheckPass(kRadius, true);
  EXPECT_GT(f.before_max_m, 0.0008);
  EXPECT_LE(f.after_max_m, 0.5 * f.before_max_m);
  EXPECT_LE(f.jitter_after_m, 1.1 * f.jitter_ik_m);
  EXPECT_LE(f.tip_rms_after_m, f.tip_rms_before_m + kPosSigma / 2);
}

TEST(Contact, OptionsRoundTripAndCheck) {
  ContactOptions o;
  o.distal_radius_m = 0.0035;
  o.max_iterations = 7;
  auto back = ContactOptionsFromJson(ContactOptionsToJson(o));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_NEAR(back->distal_radius_m, 0.0035, 1e-12);
  EXPECT_EQ(back->max_iterations, 7);
  EXPECT_NEAR(back->max_orientation_increase_rad, o.max_orientation_increase_rad, 1e-12);
  ContactOptions bad;
  bad.proximal_radius_m = 0.03;
  EXPECT_NE(bad.Check().message().find("radii"), std::string::npos) << bad.Check().ToString();
  bad = ContactOptions{};
  bad.samples_per_segment = 1;
  EXPECT_FALSE(bad.Check().ok());
  nlohmann::json j = ContactOptionsToJson(ContactOptions{});
  j.erase("penetration_weight");
  EXPECT_FALSE(ContactOptionsFromJson(j).ok());
}

TEST(Contact, ObjectPosesAreReadByColumnName) {
  // object_motion v2 adds flag columns after the pose; the order of the pose columns does not matter either.
  const std::string csv =
      "frame,host_time_ns,object,qw,qx,qy,qz,x,y,z,offset_method,offset_confident,flag\n"
      "7,100,cup,1,0,0,0,0.1,0.2,0.3,prior_icp,1,ok\n"
      "8,104,cup,0.7071068,0,0,0.7071068,0.1,0.2,0.4,prior_icp,1,ok\n";
  auto poses = ParseObjectPoses(csv, "objects.csv");
  ASSERT_TRUE(poses.ok()) << poses.status().ToString();
  ASSERT_EQ(poses->at("cup").size(), 2u);
  EXPECT_NEAR(poses->at("cup").at(8).translation.z(), 0.4, 1e-12);
  EXPECT_NEAR((poses->at("cup").at(8).rotation * Vec3::UnitX() - Vec3::UnitY()).norm(), 0.0, 1e-6);
  auto bad = ParseObjectPoses("frame,object,x,y,z,qw,qx,qy\n", "objects.csv");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("qz"), std::string::npos) << bad.status().ToString();
  auto nan = ParseObjectPoses("frame,object,x,y,z,qw,qx,qy,qz\n1,cup,nan,0,0,1,0,0,0\n", "objects.csv");
  ASSERT_FALSE(nan.ok());
  EXPECT_NE(nan.status().message().find("objects.csv:2"), std::string::npos) << nan.status().ToString();
}

TEST(Contact, NoObjectsMeansNoChange) {
  const Scene s = MakeScene(3, 0.0);
  auto solver = ActorSolver::Create(s.sk, s.ms, s.motion.frames.front().world_from_root, ActorIkOptions{});
  ASSERT_TRUE(solver.ok());
  std::vector<TakeFrame> frames(s.frames.begin(), s.frames.begin() + 50);
  std::vector<ActorPose> poses = SolveTake(*solver, frames);
  const auto ik = poses;
  auto hand = BuildHandModel(s.sk, s.ms, ContactOptions{});
  ASSERT_TRUE(hand.ok());
  const auto rep = ResolveContacts(*solver, *hand, {}, frames, ContactOptions{}, &poses);
  EXPECT_EQ(rep.candidates, 0);
  for (size_t i = 0; i < poses.size(); ++i) EXPECT_TRUE(poses[i].angles == ik[i].angles);
  EXPECT_EQ(MeasureContacts(s.sk, *hand, {}, frames, poses, ContactOptions{}).frames_with_objects, 0);
}


// The stage's use: objects.csv and mesh.ply files as skeleton_ik's optional
// inputs, the qa.json block, the warning threshold.
TEST(Contact, PostPassReadsTheStageInputs) {
  const Scene s = MakeScene(3, 0.0);
  auto solver = ActorSolver::Create(s.sk, s.ms, s.motion.frames.front().world_from_root, ActorIkOptions{});
  ASSERT_TRUE(solver.ok());
  std::vector<ActorPose> poses = SolveTake(*solver, s.frames, SmootherOptions{});
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "contact_post_pass";
  std::filesystem::create_directories(dir);
  TriangleMesh ply;
  ply.vertices = s.mesh.vertices;
  ply.faces = s.mesh.faces;
  ASSERT_TRUE(WritePlyMesh(dir / "mesh.ply", ply).ok());
  std::string csv = "frame,host_time_ns,object,x,y,z,qw,qx,qy,qz,flag\n";
  char row[200];
  for (size_t f = 0; f < s.motion.frames.size(); ++f) {
    const Rigid3& p = s.motion.frames[f].world_from_object;
    std::snprintf(row, sizeof row, "%zu,0,cylinder,%.6f,%.6f,%.6f,%.7f,%.7f,%.7f,%.7f,ok\n", f, p.translation.x(),
                  p.translation.y(), p.translation.z(), p.rotation.w(), p.rotation.x(), p.rotation.y(), p.rotation.z());
    csv += row;
  }
  ASSERT_TRUE(WriteFileAtomic(dir / "objects.csv", csv).ok());

  StageContext ctx;
  ctx.scope = {Scope::kTake, "s01", "", "t01"};
  ctx.options = {{"contacts", ContactOptionsToJson(ContactOptions{})}};
  auto none = ContactPostPass(ctx, *solver, s.frames, &poses);  // no inputs: nothing to touch, no change
  ASSERT_TRUE(none.ok()) << none.status().ToString();
  EXPECT_EQ((*none)["status"], "no_objects");

  ctx.inputs = {{"object_motion/objects.csv", {Scope::kTake, "s01", "", "t01"}, dir / "objects.csv", ""},
                {"poisson_mesh/mesh.ply", {Scope::kObject, "s01", "cylinder", ""}, dir / "mesh.ply", ""}};
  StageContext::WarningSink sink;
  ctx.warnings = &sink;
  auto qa = ContactPostPass(ctx, *solver, s.frames, &poses);
  ASSERT_TRUE(qa.ok()) << qa.status().ToString();
  std::printf("qa: %s\n", qa->dump().c_str());
  EXPECT_EQ((*qa)["status"], "ok");
  EXPECT_EQ((*qa)["objects"], nlohmann::json::array({"cylinder"}));
  // Smoothed IK of the bone-line grasp: ~1.5 mm in before, a fraction of that after.
  EXPECT_GT((*qa)["before"]["max_penetration_mm"].get<double>(), 1.0);
  EXPECT_LE((*qa)["after"]["max_penetration_mm"].get<double>(), 0.5 * (*qa)["before"]["max_penetration_mm"].get<double>());
  EXPECT_GT((*qa)["after"]["contact_frames"]["RightHandIndex"].get<int>(), 300);
  EXPECT_TRUE(sink.messages.empty());  // within the 2 mm threshold: no warning
  // A stricter threshold than what is left warns, naming the take.
  nlohmann::json strict = ContactOptionsToJson(ContactOptions{});
  strict["warn_penetration_mm"] = 0.01;
  ctx.options = {{"contacts", strict}};
  ASSERT_TRUE(ContactPostPass(ctx, *solver, s.frames, &poses).ok());
  ASSERT_EQ(sink.messages.size(), 1u);
  EXPECT_NE(sink.messages[0].find("session s01, take t01"), std::string::npos) << sink.messages[0];
}

}  // namespace
}  // namespace closecap::actor
