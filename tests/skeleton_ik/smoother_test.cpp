// The offline smoother (smoother.h) on a generated grasp take (pipeline/skeleton/motion.h) turned into
// two-hand-rig sensors with the LIBERTY noise model: jitter falls to near the truth's, fingertips get
// better (in the fast phases too: no lag), limits hold, gaps in the frame counter are respected.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "pipeline/skeleton/motion.h"
#include "stages/skeleton_ik/smoother.h"
#include "stages/skeleton_ik/take_frames.h"

namespace closecap::actor {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Take {
  skeleton::Skeleton sk;
  skeleton::MarkerSet ms;
  std::vector<TakeFrame> frames;
  std::vector<std::vector<Rigid3>> truth;  // FK of the true pose per frame
  std::vector<int> tips, hand_joints;
};

Take MakeTake() {
  Take t;
  const std::string dir = CLOSECAP_SOURCE_DIR;
  t.sk = *skeleton::LoadSkeleton(dir + "/configs/skeletons/adult.yaml");
  t.ms = *skeleton::LoadMarkerSet(dir + "/configs/marker_sets/intricate_two_hand.yaml");
  EXPECT_TRUE(skeleton::BindMarkerSet(t.sk, &t.ms).ok());
  const Rigid3 root = skeleton::StandingRootPose(t.sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  skeleton::GraspObject o;
  o.signed_distance = skeleton::CylinderSdf(0.035, 0.08);
  o.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  skeleton::MotionOptions mo;
  mo.seed = 3;
  auto motion = skeleton::GenerateGraspMotion(t.sk, root, o, mo);
  EXPECT_TRUE(motion.ok()) << motion.status().ToString();
  // LIBERTY spec noise: 0.71 mm and 0.15 deg per axis.
  const auto tracks = skeleton::AddSensorNoise(skeleton::SensorTrajectories(t.sk, t.ms, *motion), 0.71e-3, 0.15 * kDeg, 11);
  t.frames = TakeFramesFromPoses(tracks);
  for (size_t f = 0; f < tracks.size(); ++f)
    t.truth.push_back(skeleton::ForwardKinematics(t.sk, motion->frames[f].world_from_root, motion->frames[f].angles));
  for (size_t j = 0; j < t.sk.joints.size(); ++j) {
    const auto& jt = t.sk.joints[j];
    if (jt.end_site && jt.name.find("Tip") != std::string::npos)
      for (const auto& s : t.ms.sensors)
        if (s.joint == jt.parent) t.tips.push_back(static_cast<int>(j));
    if (jt.end_site) continue;
    for (int a = static_cast<int>(j); a >= 0; a = t.sk.joints[a].parent)
      if (t.sk.joints[a].name == "LeftHand" || t.sk.joints[a].name == "RightHand") {
        t.hand_joints.push_back(static_cast<int>(j));
        break;
      }
  }
  return t;
}

struct Figures {
  double jitter_mm = 0, truth_jitter_mm = 0, tip_rms_mm = 0, fast_tip_rms_mm = 0, limit_violation = 0;
};

// The eval's figures (eval_actor.h) over the hand joints: jitter = RMS second difference of positions;
// fingertip RMS overall and over the 10 % of frames where the true fingertips move fastest.
Figures Measure(const Take& t, const std::vector<ActorPose>& poses) {
  std::vector<std::vector<Rigid3>> est;
  Figures out;
  for (const auto& p : poses) {
    est.push_back(skeleton::ForwardKinematics(t.sk, p.world_from_root, p.angles));
    out.limit_violation = std::max(out.limit_violation, skeleton::MaxLimitViolation(t.sk, p.angles));
  }
  double se = 0, st = 0, stip = 0;
  long n = 0, ntip = 0;
  for (size_t f = 1; f + 1 < est.size(); ++f)
    for (int j : t.hand_joints) {
      se += (est[f - 1][j].translation - 2 * est[f][j].translation + est[f + 1][j].translation).squaredNorm();
      st += (t.truth[f - 1][j].translation - 2 * t.truth[f][j].translation + t.truth[f + 1][j].translation)
                .squaredNorm();
      ++n;
    }
  std::vector<std::pair<double, size_t>> speed;
  for (size_t f = 0; f < est.size(); ++f) {
    double v = 0;
    for (int j : t.tips) {
      stip += (est[f][j].translation - t.truth[f][j].translation).squaredNorm();
      ++ntip;
      if (f > 0) v = std::max(v, (t.truth[f][j].translation - t.truth[f - 1][j].translation).norm());
    }
    speed.push_back({v, f});
  }
  std::sort(speed.rbegin(), speed.rend());
  double sf = 0;
  long nf = 0;
  for (size_t i = 0; i < speed.size() / 10; ++i)
    for (int j : t.tips) {
      sf += (est[speed[i].second][j].translation - t.truth[speed[i].second][j].translation).squaredNorm();
      ++nf;
    }
  out.jitter_mm = std::sqrt(se / n) * 1e3;
  out.truth_jitter_mm = std::sqrt(st / n) * 1e3;
  out.tip_rms_mm = std::sqrt(stip / ntip) * 1e3;
  out.fast_tip_rms_mm = std::sqrt(sf / nf) * 1e3;
  return out;
}

TEST(Smoother, BringsJitterNearTheTruthWithoutLag) {
  const Take t = MakeTake();
  auto nominal = EstimateNominalRoot(t.sk, t.ms, t.frames);
  ASSERT_TRUE(nominal.ok()) << nominal.status().ToString();
  auto solver = ActorSolver::Create(t.sk, t.ms, std::nullopt, ActorIkOptions{}, *nominal);
  ASSERT_TRUE(solver.ok()) << solver.status().ToString();
  SmootherOptions off;
  off.enabled = false;
  const Figures raw = Measure(t, SolveTake(*solver, t.frames, off));
  const Figures smooth = Measure(t, SolveTake(*solver, t.frames, SmootherOptions{}));
  std::printf("per-frame: jitter %.4f mm (truth %.4f, %.1fx), fingertips %.3f mm, fastest 10 %% %.3f mm\n"
              "smoothed:  jitter %.4f mm (%.2fx), fingertips %.3f mm, fastest 10 %% %.3f mm\n",
              raw.jitter_mm, raw.truth_jitter_mm, raw.jitter_mm / raw.truth_jitter_mm, raw.tip_rms_mm,
              raw.fast_tip_rms_mm, smooth.jitter_mm, smooth.jitter_mm / smooth.truth_jitter_mm, smooth.tip_rms_mm,
              smooth.fast_tip_rms_mm);
  // Per frame the noise dominates: 0.71 mm per axis is a 1.7 mm second difference, against the truth's
  // 0.016 mm (this generated take is 3-5x smoother than the sample takes, whose truth is 0.05-0.12 mm).
  // Measured: 170x per frame; smoothed 2.0x (on the sample takes 0.7-1.0x). The bound is
  // 2.5x here: the smoother's defaults are set for the samples' brisker motion (SmootherOptions).
  EXPECT_GT(raw.jitter_mm / raw.truth_jitter_mm, 50.0);
  EXPECT_LT(smooth.jitter_mm / smooth.truth_jitter_mm, 2.5);
  // Fingertips get better, and in the fastest frames as much (no lag): measured 1.05 -> 0.32 mm overall,
  // 1.03 -> 0.31 mm in the fastest 10 %.
  EXPECT_LT(smooth.tip_rms_mm, 0.6 * raw.tip_rms_mm);
  EXPECT_LT(smooth.fast_tip_rms_mm, 0.6 * raw.fast_tip_rms_mm);
  EXPECT_LT(smooth.fast_tip_rms_mm, 1.5 * smooth.tip_rms_mm);
  EXPECT_EQ(smooth.limit_violation, 0.0);
}

TEST(Smoother, KeepsGapsAndMissingSamples) {
  const Take t = MakeTake();
  std::vector<TakeFrame> frames(t.frames.begin(), t.frames.begin() + 200);
  // A gap in the counter after frame 99 (frames 100.. become 1100..), and sensor 0 missing in 40-59.
  for (size_t i = 100; i < frames.size(); ++i) frames[i].frame += 1000;
  for (size_t i = 40; i < 60; ++i) frames[i].goals.erase(frames[i].goals.begin());
  // A step of 5 cm in sensor 1 across the gap: what is measured after a gap must not leak before it.
  for (size_t i = 100; i < frames.size(); ++i)
    for (auto& g : frames[i].goals)
      if (g.sensor == 1) g.world_from_sensor.translation.x() += 0.05;
  const auto smooth = SmoothSensorTrajectories(frames, static_cast<int>(t.ms.sensors.size()), SmootherOptions{});
  ASSERT_EQ(smooth.size(), frames.size());
  for (size_t i = 0; i < frames.size(); ++i) ASSERT_EQ(smooth[i].goals.size(), frames[i].goals.size());
  auto pos = [](const std::vector<TakeFrame>& f, size_t i, int sensor) {
    for (const auto& g : f[i].goals)
      if (g.sensor == sensor) return g.world_from_sensor.translation;
    return Vec3(Vec3::Constant(NAN));
  };
  // Next to the gap the smoothed sensor 1 is still within noise of the truth, not halfway up the step.
  const Vec3 before = pos(smooth, 99, 1), truth_before = skeleton::SensorPoses(t.ms, t.truth[99])[1].translation;
  EXPECT_LT((before - truth_before).norm(), 0.002);
  // Noise is reduced: RMS error against the truth over the first run, sensor 2.
  double raw = 0, sm = 0;
  for (size_t i = 0; i < 100; ++i) {
    const Vec3 tr = skeleton::SensorPoses(t.ms, t.truth[i])[2].translation;
    raw += (pos(frames, i, 2) - tr).squaredNorm();
    sm += (pos(smooth, i, 2) - tr).squaredNorm();
  }
  std::printf("sensor 2 error: raw %.3f mm, smoothed %.3f mm RMS\n", std::sqrt(raw / 100) * 1e3,
              std::sqrt(sm / 100) * 1e3);
  EXPECT_LT(sm, 0.3 * raw);
}

TEST(Smoother, OptionsCheckNamesTheKey) {
  SmootherOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.acceleration_m_s2 = 0;
  const Status s = o.Check();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("smoother_acceleration_m_s2"), std::string::npos) << s.ToString();
}

}  // namespace
}  // namespace closecap::actor
