// ActorSolver on synthetic sensors: known joint angles -> FK -> marker-set
// sensor poses (optionally with LIBERTY-like noise) -> IK -> compare.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "stages/skeleton_ik/actor_ik.h"
#include "stages/skeleton_ik/take_frames.h"

namespace closecap::actor {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Rig {
  skeleton::Skeleton sk;
  skeleton::MarkerSet ms;
};

Rig LoadRig(const std::string& marker_set) {
  Rig r;
  auto sk = skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml");
  EXPECT_TRUE(sk.ok()) << sk.status().ToString();
  r.sk = *sk;
  auto ms = skeleton::LoadMarkerSet(std::string(CLOSECAP_SOURCE_DIR) + "/configs/marker_sets/" + marker_set + ".yaml");
  EXPECT_TRUE(ms.ok()) << ms.status().ToString();
  r.ms = *ms;
  EXPECT_TRUE(skeleton::BindMarkerSet(r.sk, &r.ms).ok());
  return r;
}

bool IsFingerJoint(const std::string& n) {
  for (const char* f : {"HandThumb", "HandIndex", "HandMiddle", "HandRing", "HandPinky"})
    if (n.find(f) != std::string::npos) return true;
  return false;
}

// A smooth synthetic motion of every joint the solver moves: each free axis
// swings around the middle of its range by 30 % of the half range.
struct Truth {
  std::vector<Rigid3> root;
  std::vector<skeleton::JointAngles> angles;
};
Truth MakeMotion(const ActorSolver& solver, const Rigid3& root0, bool move_root, int frames, double spine_amp = -1) {
  const auto& sk = solver.skeleton();
  std::set<std::string> solved;
  for (const auto& n : solver.SolvedJoints()) solved.insert(n);
  Truth t;
  for (int f = 0; f < frames; ++f) {
    skeleton::JointAngles q = sk.ZeroAngles();
    int k = 0;
    for (size_t j = 0; j < sk.joints.size(); ++j) {
      if (!solved.count(sk.joints[j].name)) continue;
      for (int a = 0; a < 3; ++a, ++k) {
        const auto& jt = sk.joints[j];
        if (!jt.IsFree(a)) continue;
        double mid = 0.5 * (jt.min_angle[a] + jt.max_angle[a]);
        double amp = 0.3 * 0.5 * (jt.max_angle[a] - jt.min_angle[a]);
        const bool spine = jt.name.rfind("Spine", 0) == 0;
        if (spine && spine_amp >= 0) {
          // Like the sample takes: the spine bends by a few degrees around upright.
          mid = 0;
          amp = spine_amp;
        }
        q[j][a] = mid + amp * std::sin(2 * M_PI * f / 240.0 * 0.7 + 0.9 * k);
      }
    }
    t.angles.push_back(q);
    Rigid3 root = root0;
    if (move_root) {
      root.translation += Vec3(0.05 * std::sin(2 * M_PI * f / 480.0), 0.02 * std::sin(2 * M_PI * f / 300.0), 0.0);
      root.rotation = root.rotation * Quat(Eigen::AngleAxisd(0.1 * std::sin(2 * M_PI * f / 400.0), Vec3::UnitY()));
    }
    t.root.push_back(root);
  }
  return t;
}

std::vector<TakeFrame> Sensors(const Rig& rig, const Truth& truth, double pos_sigma_m, double rot_sigma_rad,
                               uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<TakeFrame> frames;
  for (size_t f = 0; f < truth.angles.size(); ++f) {
    auto fk = skeleton::ForwardKinematics(rig.sk, truth.root[f], truth.angles[f]);
    auto poses = skeleton::SensorPoses(rig.ms, fk);
    TakeFrame tf;
    tf.frame = f;
    tf.host_time_ns = static_cast<int64_t>(f * 1e9 / 240.0);
    for (size_t s = 0; s < poses.size(); ++s) {
      Rigid3 p = poses[s];
      Vec3 dp(n01(rng), n01(rng), n01(rng)), dr(n01(rng), n01(rng), n01(rng));
      p.translation += pos_sigma_m * dp;
      dr *= rot_sigma_rad;
      if (dr.norm() > 0) p.rotation = (Quat(Eigen::AngleAxisd(dr.norm(), dr.normalized())) * p.rotation).normalized();
      tf.goals.push_back({static_cast<int>(s), p});
    }
    frames.push_back(tf);
  }
  return frames;
}

struct Errors {
  double finger_rms_deg = 0, finger_max_deg = 0, tip_rms_mm = 0, sensor_max_mm = 0, limit_violation = 0;
  double root_max_mm = 0;
};
Errors Compare(const Rig& rig, const ActorSolver& solver, const Truth& truth, const std::vector<TakeFrame>& frames,
               const std::vector<ActorPose>& poses, bool noise_free_residual) {
  Errors e;
  std::set<std::string> solved;
  for (const auto& n : solver.SolvedJoints()) solved.insert(n);
  double sa = 0, st = 0;
  int na = 0, nt = 0;
  for (size_t f = 0; f < poses.size(); ++f) {
    for (size_t j = 0; j < rig.sk.joints.size(); ++j) {
      const auto& jt = rig.sk.joints[j];
      if (!solved.count(jt.name) || !IsFingerJoint(jt.name)) continue;
      for (int a = 0; a < 3; ++a) {
        if (!jt.IsFree(a)) continue;
        const double d = (poses[f].angles[j][a] - truth.angles[f][j][a]) / kDeg;
        sa += d * d;
        ++na;
        e.finger_max_deg = std::max(e.finger_max_deg, std::abs(d));
      }
    }
    auto fk_est = skeleton::ForwardKinematics(rig.sk, poses[f].world_from_root, poses[f].angles);
    auto fk_true = skeleton::ForwardKinematics(rig.sk, truth.root[f], truth.angles[f]);
    for (size_t j = 0; j < rig.sk.joints.size(); ++j) {
      const auto& n = rig.sk.joints[j].name;
      if (n.size() > 3 && n.compare(n.size() - 3, 3, "Tip") == 0 && solved.count(rig.sk.joints[rig.sk.joints[j].parent].name)) {
        st += (fk_est[j].translation - fk_true[j].translation).squaredNorm();
        ++nt;
      }
    }
    e.root_max_mm = std::max(e.root_max_mm, (poses[f].world_from_root.translation - truth.root[f].translation).norm() * 1e3);
    if (noise_free_residual)
      for (const auto& r : solver.Residuals(frames[f].goals, poses[f]))
        e.sensor_max_mm = std::max(e.sensor_max_mm, r.position_m * 1e3);
    e.limit_violation = std::max(e.limit_violation, skeleton::MaxLimitViolation(rig.sk, poses[f].angles));
  }
  e.finger_rms_deg = std::sqrt(sa / std::max(na, 1));
  e.tip_rms_mm = std::sqrt(st / std::max(nt, 1)) * 1e3;
  return e;
}

// The root of the hands-only rig: the sample sessions' seated pose.
const Rigid3 kSeatedRoot(Quat(0.5, 0.5, -0.5, -0.5), Vec3(0.82, -0.22, 0.035));

TEST(ActorIk, TwoHandRigRecoversFingerAnglesNoiseFree) {
  Rig rig = LoadRig("intricate_two_hand");
  auto solver = ActorSolver::Create(rig.sk, rig.ms, kSeatedRoot, ActorIkOptions{});
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  Truth truth = MakeMotion(*solver, kSeatedRoot, false, 240);
  auto frames = Sensors(rig, truth, 0, 0, 1);
  auto poses = SolveTake(*solver, frames);
  Errors e = Compare(rig, *solver, truth, frames, poses, true);
  std::printf("noise-free two-hand: finger angle rms %.4f max %.4f deg, tip rms %.4f mm, sensor max %.4f mm\n",
              e.finger_rms_deg, e.finger_max_deg, e.tip_rms_mm, e.sensor_max_mm);
  // Every finger angle is observable (distal sensor pose: 6 numbers for at most 6 angles), so noise-free
  // sensors give the angles back up to the priors' bias (the temporal prior lags a motion of up to 60 deg/s
  // by ~0.1 deg; measured 0.06 deg rms, 0.37 max); the arms are redundant, so only their sensor (hand back)
  // is checked, through the residual (measured 0.12 mm at most).
  EXPECT_LT(e.finger_rms_deg, 0.2);
  EXPECT_LT(e.finger_max_deg, 1.0);
  EXPECT_LT(e.tip_rms_mm, 0.05);
  EXPECT_LT(e.sensor_max_mm, 0.3);
  EXPECT_EQ(e.limit_violation, 0.0);
}

TEST(ActorIk, TwoHandRigWithLibertyNoise) {
  Rig rig = LoadRig("intricate_two_hand");
  auto solver = ActorSolver::Create(rig.sk, rig.ms, kSeatedRoot, ActorIkOptions{});
  ASSERT_TRUE(solver.ok());
  Truth truth = MakeMotion(*solver, kSeatedRoot, false, 480);
  // LIBERTY spec noise: 0.71 mm and 0.15 deg per axis (docs/ground_truth.md).
  auto frames = Sensors(rig, truth, 0.71e-3, 0.15 * kDeg, 7);
  auto poses = SolveTake(*solver, frames);
  Errors e = Compare(rig, *solver, truth, frames, poses, false);
  std::printf("noisy two-hand: finger angle rms %.3f max %.3f deg, tip rms %.3f mm\n", e.finger_rms_deg,
              e.finger_max_deg, e.tip_rms_mm);
  // 0.71 mm on a sensor 1-3 cm from the joints it fixes is 1-4 deg of one flexion (the split between the
  // middle and distal flexion, mostly; the orientation pins their sum); the temporal prior averages some of
  // it out. Measured 2.5 deg rms (worst single angle 19 deg, a thumb), fingertips 1.04 mm rms.
  EXPECT_LT(e.finger_rms_deg, 4.0);
  EXPECT_LT(e.tip_rms_mm, 2.0);
  EXPECT_EQ(e.limit_violation, 0.0);
}

TEST(ActorIk, FullBodyRigSolvesTheRoot) {
  Rig rig = LoadRig("full_body");
  auto solver = ActorSolver::Create(rig.sk, rig.ms, std::nullopt, ActorIkOptions{});
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  Truth truth = MakeMotion(*solver, kSeatedRoot, true, 240, 0.05);
  auto frames = Sensors(rig, truth, 0, 0, 3);
  auto poses = SolveTake(*solver, frames);
  Errors e = Compare(rig, *solver, truth, frames, poses, true);
  std::printf("noise-free full body: finger angle rms %.4f deg, tip rms %.4f mm, sensor max %.4f mm, root max %.3f mm\n",
              e.finger_rms_deg, e.tip_rms_mm, e.sensor_max_mm, e.root_max_mm);
  EXPECT_LT(e.finger_rms_deg, 0.2);
  EXPECT_LT(e.sensor_max_mm, 0.5);  // measured 0.17 mm (priors' bias)
  // The pelvis is observed through the torso sensor only (each leg has exactly the foot's 6 DOF, the spine
  // another 6 between pelvis and torso): the least-spine-bend solution moves the pelvis by what the true
  // spine bend (here +-3 deg on 0.25 m) displaces. Measured 20 mm at worst.
  EXPECT_LT(e.root_max_mm, 40.0);
  EXPECT_EQ(e.limit_violation, 0.0);
}

// The sparse solver (default) and the pre-issue-15 dense one (dense_reference) minimise the same cost: from
// the same start, both iterated to convergence, they must land on the same pose. Noisy sensors, both root
// modes (the hands-only rig's root with its priors, the full body's free root), every frame from the
// previous frame's reference solution.
TEST(ActorIk, SparseSolverMatchesTheDenseReference) {
  for (const bool body : {false, true}) {
    Rig rig = LoadRig(body ? "full_body" : "intricate_two_hand");
    ActorIkOptions o;
    o.step_tolerance_rad = 1e-12;  // converge fully: the flat directions converge linearly (~0.7 per step)
    o.cost_tolerance = 0;
    ActorIkOptions od = o;
    od.dense_reference = true;
    std::optional<Rigid3> nominal;
    auto motion_solver = ActorSolver::Create(rig.sk, rig.ms, kSeatedRoot, o);
    ASSERT_TRUE(motion_solver.ok());
    Truth truth = MakeMotion(*motion_solver, kSeatedRoot, body, 60, 0.05);
    auto frames = Sensors(rig, truth, 0.71e-3, 0.15 * kDeg, 21);
    if (!body) nominal = *EstimateNominalRoot(rig.sk, rig.ms, frames);
    auto sparse = ActorSolver::Create(rig.sk, rig.ms, std::nullopt, o, nominal);
    auto dense = ActorSolver::Create(rig.sk, rig.ms, std::nullopt, od, nominal);
    ASSERT_TRUE(sparse.ok() && dense.ok()) << sparse.status().ToString();
    ActorPose start = dense->SolveCold(frames[0].goals);
    double worst_tip_um = 0, worst_angle_deg = 0, worst_cost_rel = 0;
    for (size_t f = 1; f < frames.size(); ++f) {
      const ActorPose a = sparse->Solve(frames[f].goals, start, 300);
      const ActorPose b = dense->Solve(frames[f].goals, start, 300);
      const double ca = sparse->Cost(frames[f].goals, a), cb = dense->Cost(frames[f].goals, b);
      worst_cost_rel = std::max(worst_cost_rel, std::abs(ca - cb) / cb);
      const auto fa = skeleton::ForwardKinematics(rig.sk, a.world_from_root, a.angles);
      const auto fb = skeleton::ForwardKinematics(rig.sk, b.world_from_root, b.angles);
      for (size_t j = 0; j < rig.sk.joints.size(); ++j) {
        const auto& n = rig.sk.joints[j].name;
        if (n.size() > 3 && n.compare(n.size() - 3, 3, "Tip") == 0)
          worst_tip_um = std::max(worst_tip_um, (fa[j].translation - fb[j].translation).norm() * 1e6);
        for (int ax = 0; ax < 3; ++ax)
          if (IsFingerJoint(n))
            worst_angle_deg = std::max(worst_angle_deg, std::abs(a.angles[j][ax] - b.angles[j][ax]) / kDeg);
      }
      start = b;
    }
    std::printf("%s: sparse vs dense, worst fingertip %.4f um, finger angle %.2e deg, cost %.2e relative\n",
                body ? "full body" : "two-hand", worst_tip_um, worst_angle_deg, worst_cost_rel);
    // Neither reaches a stationary point in 300 iterations: along the directions the sensors hardly fix
    // (finger flexion splits, the pelvis against hips and spine) Levenberg-Marquardt creeps, and each
    // factorisation rounds its own way, so either may be a little ahead (measured: fingertips <= 0.63 um
    // apart, finger angles <= 0.02 deg, costs <= 1.3e-5 relative, signs both ways). 1 um and 0.05 deg are
    // 700x and 6x below what the LIBERTY's noise moves them: the same optimum.
    EXPECT_LT(worst_tip_um, 1.0);
    EXPECT_LT(worst_angle_deg, 0.05);
    EXPECT_LT(worst_cost_rel, 5e-5);
  }
}

// The solver the stage uses (default options: sparse, cost_tolerance, the recovery rule) is at least as
// accurate as the pre-issue-15 one on the same noisy take.
TEST(ActorIk, SparseSolverIsAsAccurateAsTheDenseReference) {
  Rig rig = LoadRig("intricate_two_hand");
  ActorIkOptions od;
  od.dense_reference = true;
  auto sparse = ActorSolver::Create(rig.sk, rig.ms, kSeatedRoot, ActorIkOptions{});
  auto dense = ActorSolver::Create(rig.sk, rig.ms, kSeatedRoot, od);
  ASSERT_TRUE(sparse.ok() && dense.ok());
  Truth truth = MakeMotion(*sparse, kSeatedRoot, false, 480);
  auto frames = Sensors(rig, truth, 0.71e-3, 0.15 * kDeg, 7);
  Errors es = Compare(rig, *sparse, truth, frames, SolveTake(*sparse, frames), false);
  Errors ed = Compare(rig, *dense, truth, frames, SolveTake(*dense, frames), false);
  std::printf("noisy two-hand: sparse tips %.4f mm, angles %.3f deg; dense tips %.4f mm, angles %.3f deg\n",
              es.tip_rms_mm, es.finger_rms_deg, ed.tip_rms_mm, ed.finger_rms_deg);
  // Measured equal to 0.001 mm and 0.01 deg (cost_tolerance stops where the cost no longer moves).
  EXPECT_LT(es.tip_rms_mm, ed.tip_rms_mm + 0.01);
  EXPECT_LT(es.finger_rms_deg, ed.finger_rms_deg + 0.05);
  EXPECT_EQ(es.limit_violation, 0.0);
}

TEST(ActorIk, HandsOnlyRigWithoutRootIsAnError) {
  Rig rig = LoadRig("intricate_two_hand");
  auto solver = ActorSolver::Create(rig.sk, rig.ms, std::nullopt, ActorIkOptions{});
  ASSERT_FALSE(solver.ok());
  EXPECT_NE(solver.status().message().find("world_from_root"), std::string::npos) << solver.status().ToString();
}

TEST(ActorIk, HandsOnlyRigEstimatesTheRoot) {
  // No pelvis pose given: the root is estimated from the hand sensors (EstimateNominalRoot) and solved with a
  // prior towards it; the hands and fingers must come out as with the true root, the arms only plausible.
  Rig rig = LoadRig("intricate_two_hand");
  auto motion_solver = ActorSolver::Create(rig.sk, rig.ms, kSeatedRoot, ActorIkOptions{});
  ASSERT_TRUE(motion_solver.ok());
  Truth truth = MakeMotion(*motion_solver, kSeatedRoot, false, 240);
  auto frames = Sensors(rig, truth, 0, 0, 5);
  auto nominal = EstimateNominalRoot(rig.sk, rig.ms, frames);
  ASSERT_TRUE(nominal.ok()) << nominal.status().ToString();
  const double root_mm = (nominal->translation - kSeatedRoot.translation).norm() * 1e3;
  const double facing_deg = kSeatedRoot.rotation.angularDistance(nominal->rotation) / kDeg;
  auto solver = ActorSolver::Create(rig.sk, rig.ms, std::nullopt, ActorIkOptions{}, *nominal);
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  auto poses = SolveTake(*solver, frames);
  Errors e = Compare(rig, *solver, truth, frames, poses, true);
  std::printf("hands-only, estimated root: nominal root off by %.1f mm, root rotation off by %.1f deg; finger angle "
              "rms %.4f max %.4f deg, tip rms %.4f mm, sensor max %.4f mm, root max %.1f mm\n",
              root_mm, facing_deg, e.finger_rms_deg, e.finger_max_deg, e.tip_rms_mm, e.sensor_max_mm, e.root_max_mm);
  // The arms reach the hands exactly whatever the (plausible) root: the same bounds as with the true root.
  EXPECT_LT(e.finger_rms_deg, 0.2);
  EXPECT_LT(e.finger_max_deg, 1.0);
  EXPECT_LT(e.tip_rms_mm, 0.05);
  EXPECT_LT(e.sensor_max_mm, 0.3);
  EXPECT_EQ(e.limit_violation, 0.0);
  // Plausible placement only: this synthetic motion swings the arms around the middle of their ranges, far
  // from the nominal manipulation pose (measured 390 mm, 35 deg off; on the sample takes 0.3-0.37 m, mostly
  // height, and 5-7 deg). The bounds catch a root behind the actor or turned away from the hands.
  EXPECT_LT(facing_deg, 50.0);
  EXPECT_LT(root_mm, 600.0);
}

TEST(ActorIk, MissingStationNamesIt) {
  Rig rig = LoadRig("intricate_two_hand");
  std::map<int, std::string> rig_roles = {{1, "right_thumb_tip"}, {6, "right_hand_back"}, {13, "bottle"}};
  auto map = StationsToSensors(rig_roles, rig.ms, "session s01, take t01");
  ASSERT_TRUE(map.ok()) << map.status().ToString();
  EXPECT_EQ(map->size(), 2u);
  std::vector<tracker::TrackerSample> samples(1);
  samples[0].station = 6;
  samples[0].frame = 3;
  auto frames = BuildTakeFrames(samples, *map, rig.ms, nullptr, Sim3{}, TakeInputOptions{}, "session s01, take t01");
  ASSERT_FALSE(frames.ok());
  const std::string msg = frames.status().message();
  EXPECT_NE(msg.find("session s01, take t01"), std::string::npos) << msg;
  EXPECT_NE(msg.find("station 1"), std::string::npos) << msg;
  EXPECT_NE(msg.find("right_thumb_tip"), std::string::npos) << msg;
}

}  // namespace
}  // namespace closecap::actor
