// actor_calibration on a synthetic actor that differs from the nominal files the way the honest
// simulator draws it (every bone 5-10 % longer or shorter, every sensor 2 mm / 3 deg off its placement): the
// range-of-motion recording of tools/synth/rom_motion.h on the TRUE actor, LIBERTY noise, then the calibration
// from the nominal files. Checked against the truth: the bone lengths the calibration says it observed, the
// fingertips of a different motion solved by the IK with the calibrated vs the nominal actor, the residual.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "pipeline/skeleton/skeleton.h"
#include "stages/actor_calibration/actor_calibration.h"
#include "pipeline/fs.h"
#include "tests/common/child_process.h"
#include "tools/synth/rom_motion.h"

namespace closecap::actor {
namespace {

constexpr double kDeg = M_PI / 180.0;
// LIBERTY static accuracy, 1 sigma per axis (FIELD_NOTES.md).
constexpr double kNoiseM = 0.00071, kNoiseRad = 0.15 * kDeg;

struct Actor {
  skeleton::Skeleton sk;
  skeleton::MarkerSet ms;
};

Actor Nominal() {
  Actor a;
  auto sk = skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml");
  EXPECT_TRUE(sk.ok()) << sk.status().ToString();
  a.sk = *sk;
  auto ms = skeleton::LoadMarkerSet(std::string(CLOSECAP_SOURCE_DIR) + "/configs/marker_sets/intricate_two_hand.yaml");
  EXPECT_TRUE(ms.ok()) << ms.status().ToString();
  a.ms = *ms;
  EXPECT_TRUE(skeleton::BindMarkerSet(a.sk, &a.ms).ok());
  return a;
}

Actor TrueActor(const Actor& nominal) {
  Actor t = nominal;
  std::mt19937 rng(20261220);
  std::uniform_real_distribution<double> u(0.05, 0.10), coin(0, 1);
  std::normal_distribution<double> n01;
  for (auto& j : t.sk.joints)
    if (j.parent >= 0 && j.offset.norm() > 1e-9) j.offset *= 1.0 + (coin(rng) < 0.5 ? -1 : 1) * u(rng);
  for (auto& s : t.ms.sensors) {
    const Vec3 dir = Vec3(n01(rng), n01(rng), n01(rng)).normalized();
    const Vec3 axis = Vec3(n01(rng), n01(rng), n01(rng)).normalized();
    s.segment_from_sensor.translation += 0.002 * dir;
    s.segment_from_sensor.rotation = s.segment_from_sensor.rotation * Quat(Eigen::AngleAxisd(3 * kDeg, axis));
  }
  EXPECT_TRUE(skeleton::BindMarkerSet(t.sk, &t.ms).ok());
  return t;
}

// Noisy sensor goals of the true actor along `angles(t)`, 240 Hz.
template <typename AnglesAt>
std::vector<TakeFrame> Record(const Actor& truth, const Rigid3& root, double seconds, uint32_t seed, AnglesAt angles_at,
                              std::vector<skeleton::JointAngles>* angles = nullptr) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01;
  std::vector<TakeFrame> frames;
  for (int f = 0; f < static_cast<int>(seconds * 240); ++f) {
    const skeleton::JointAngles q = angles_at(f / 240.0);
    if (angles) angles->push_back(q);
    const auto fk = skeleton::ForwardKinematics(truth.sk, root, q);
    const auto poses = skeleton::SensorPoses(truth.ms, fk);
    TakeFrame tf;
    tf.frame = static_cast<uint64_t>(f);
    tf.host_time_ns = static_cast<int64_t>(f * 1e9 / 240);
    for (size_t s = 0; s < poses.size(); ++s) {
      Rigid3 p = poses[s];
      p.translation += kNoiseM * Vec3(n01(rng), n01(rng), n01(rng));
      const Vec3 w = kNoiseRad * Vec3(n01(rng), n01(rng), n01(rng));
      p.rotation = (Quat(Eigen::AngleAxisd(w.norm(), w.normalized())) * p.rotation).normalized();
      tf.goals.push_back({static_cast<int>(s), p});
    }
    frames.push_back(tf);
  }
  return frames;
}

struct World {
  Actor nominal, truth;
  Rigid3 root;
  std::vector<TakeFrame> rom;
  std::optional<Rigid3> nominal_root;
};

World MakeWorld() {
  World s;
  s.nominal = Nominal();
  s.truth = TrueActor(s.nominal);
  // As closecap-synth places the actor for a sample session (floor centre 0.5 m, a 0.95 m table).
  s.root = skeleton::StandingRootPose(s.truth.sk, Vec3(0.82, 0, -0.95), -Vec3::UnitX(), Vec3::UnitZ());
  auto rom = synth::RomMotion::Create(s.truth.sk, s.root, Vec3(0.48, 0, 0.18), -Vec3::UnitX(), 12.0, false);
  EXPECT_TRUE(rom.ok()) << rom.status().ToString();
  s.rom = Record(s.truth, s.root, 12.0, 1, [&](double t) { return rom->At(t); });
  auto nr = EstimateNominalRoot(s.nominal.sk, s.nominal.ms, s.rom);
  EXPECT_TRUE(nr.ok()) << nr.status().ToString();
  s.nominal_root = *nr;
  return s;
}

const World& Shared() {
  static const World s = MakeWorld();
  return s;
}

const ActorCalibrationResult& SharedResult() {
  static const ActorCalibrationResult r = [] {
    const World& s = Shared();
    auto r = CalibrateActor(s.nominal.sk, s.nominal.ms, s.rom, ActorIkOptions{}, s.nominal_root, ActorCalibrationOptions{});
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return *r;
  }();
  return r;
}

TEST(ActorCalibration, ObservedBonesMoveTowardsTheTruth) {
  const World& s = Shared();
  const ActorCalibrationResult& r = SharedResult();
  double e_nom = 0, e_est = 0;
  int n = 0;
  for (const auto& b : r.bones) {
    if (b.status != "observed") continue;
    const int j = s.truth.sk.Find(b.joint);
    ASSERT_GE(j, 0);
    const double truth = s.truth.sk.joints[j].offset.norm();
    e_nom += (b.nominal_m - truth) * (b.nominal_m - truth);
    e_est += (b.estimate_m - truth) * (b.estimate_m - truth);
    ++n;
  }
  // The hand's metacarpals and proximal/middle phalanges: 4 fingers x 2 hands at least.
  ASSERT_GE(n, 8);
  e_nom = std::sqrt(e_nom / n), e_est = std::sqrt(e_est / n);
  std::printf("observed bones %d: length RMS error nominal %.2f mm -> calibrated %.2f mm\n", n, e_nom * 1e3, e_est * 1e3);
  // The truth is 5-10 % off; what the data pins must come out at most half as far off.
  EXPECT_LT(e_est, 0.5 * e_nom);
  // Each observed bone's error is within 4 of its posterior sigmas (+0.5 mm): the reported sigma means something.
  for (const auto& b : r.bones) {
    if (b.status != "observed") continue;
    const double truth = s.truth.sk.joints[s.truth.sk.Find(b.joint)].offset.norm();
    EXPECT_LT(std::abs(b.estimate_m - truth), 4 * b.factor_sigma * b.nominal_m + 0.0005) << b.joint;
  }
}

TEST(ActorCalibration, ResidualFallsToTheNoise) {
  const ActorCalibrationResult& r = SharedResult();
  std::printf("residual %.2f -> %.2f mm, %.2f -> %.2f deg\n", r.position_rms_before_m * 1e3, r.position_rms_after_m * 1e3,
              r.orientation_rms_before_deg, r.orientation_rms_after_deg);
  // 3-D RMS of the simulated noise: 0.71 mm x sqrt(3) = 1.23 mm, 0.26 deg.
  EXPECT_LT(r.position_rms_after_m, kNoiseM * std::sqrt(3.0));
  EXPECT_LT(r.orientation_rms_after_deg, 0.15 * std::sqrt(3.0));
  EXPECT_GT(r.position_rms_before_m, 2 * r.position_rms_after_m);
  EXPECT_TRUE(r.covariance_ok);
}

TEST(ActorCalibration, StructurallyUnobservedLengthsAreReportedAsPrior) {
  const ActorCalibrationResult& r = SharedResult();
  int ends = 0, arms = 0;
  for (const auto& b : r.bones) {
    if (b.joint.find("Tip") != std::string::npos) {
      EXPECT_EQ(b.status, "prior") << b.joint;
      EXPECT_NE(b.why.find("end site"), std::string::npos) << b.joint;
      ++ends;
    }
    if (b.joint == "LeftForeArm" || b.joint == "RightHand") {
      // Hands-only rig: nothing above the hand backs, so the arm bones cannot be calibrated.
      EXPECT_EQ(b.status, "prior") << b.joint;
      EXPECT_DOUBLE_EQ(b.estimate_m, b.nominal_m) << b.joint;
      ++arms;
    }
  }
  EXPECT_EQ(ends, 10);
  EXPECT_EQ(arms, 2);
}

TEST(ActorCalibration, CalibratedActorImprovesTheFingertipsOfAnotherMotion) {
  const World& s = Shared();
  const ActorCalibrationResult& r = SharedResult();
  // Another motion: the range of motion of a 7 s recording (other rates and phases per segment) with other noise.
  auto rom = synth::RomMotion::Create(s.truth.sk, s.root, Vec3(0.45, 0.03, 0.2), -Vec3::UnitX(), 7.0, false);
  ASSERT_TRUE(rom.ok());
  std::vector<skeleton::JointAngles> truth_angles;
  const auto frames = Record(s.truth, s.root, 7.0, 2, [&](double t) { return rom->At(t); }, &truth_angles);
  auto tip_rms = [&](const skeleton::Skeleton& sk, const skeleton::MarkerSet& ms) {
    auto root = EstimateNominalRoot(sk, ms, frames);
    EXPECT_TRUE(root.ok());
    auto solver = ActorSolver::Create(sk, ms, std::nullopt, ActorIkOptions{}, *root);
    EXPECT_TRUE(solver.ok()) << solver.status().ToString();
    const auto poses = SolveTake(*solver, frames);
    double e = 0;
    long n = 0;
    for (size_t f = 0; f < frames.size(); f += 4) {
      const auto fe = skeleton::ForwardKinematics(sk, poses[f].world_from_root, poses[f].angles);
      const auto ft = skeleton::ForwardKinematics(s.truth.sk, s.root, truth_angles[f]);
      for (size_t j = 0; j < sk.joints.size(); ++j)
        if (sk.joints[j].end_site && sk.joints[j].name.find("Hand") != std::string::npos)
          e += (fe[j].translation - ft[j].translation).squaredNorm(), ++n;
    }
    return std::sqrt(e / n);
  };
  const double nominal = tip_rms(s.nominal.sk, s.nominal.ms), calibrated = tip_rms(r.skeleton, r.marker_set);
  std::printf("fingertip RMS on another motion: nominal %.2f mm, calibrated %.2f mm\n", nominal * 1e3, calibrated * 1e3);
  EXPECT_LT(calibrated, 0.7 * nominal);
}

TEST(ActorCalibration, TooFewFramesIsAnError) {
  const World& s = Shared();
  std::vector<TakeFrame> few(s.rom.begin(), s.rom.begin() + 5);
  auto r = CalibrateActor(s.nominal.sk, s.nominal.ms, few, ActorIkOptions{}, s.nominal_root, ActorCalibrationOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().ToString().find("at least 10"), std::string::npos) << r.status().ToString();
  ActorCalibrationOptions bad;
  bad.bone_sigma = 0;
  EXPECT_FALSE(bad.Check().ok());
}

// The stage's solve on plain files: the shared recording as the CSV `closecap actor-motion --sensors` writes,
// `closecap actor-calibrate`, then the written skeleton against the truth; and a sensor name the marker set does
// not have is a named error with exit status 2.
TEST(ActorCalibrateCommand, CalibratesFromACsvAndNamesBadInput) {
  const World& s = Shared();
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("cc_actor_calibrate_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::string csv = "frame,time_s,phase,name,station,x,y,z,qw,qx,qy,qz\n";
  char buf[256];
  for (const auto& f : s.rom)
    for (const auto& g : f.goals) {
      const Rigid3& p = g.world_from_sensor;
      std::snprintf(buf, sizeof buf, "%llu,%.6f,rom,%s,%d,%.7f,%.7f,%.7f,%.8f,%.8f,%.8f,%.8f\n",
                    static_cast<unsigned long long>(f.frame), f.host_time_ns * 1e-9, s.nominal.ms.sensors[g.sensor].name.c_str(),
                    s.nominal.ms.sensors[g.sensor].station, p.translation.x(), p.translation.y(), p.translation.z(),
                    p.rotation.w(), p.rotation.x(), p.rotation.y(), p.rotation.z());
      csv += buf;
    }
  ASSERT_TRUE(WriteFileAtomic(dir / "rom.csv", csv).ok());
  const std::string bin = std::string(CLOSECAP_BIN_DIR) + "/closecap";
  const std::string src = CLOSECAP_SOURCE_DIR;
  const std::string common = " --skeleton " + src + "/configs/skeletons/adult.yaml --marker-set " + src +
                             "/configs/marker_sets/intricate_two_hand.yaml";
  auto [rc, out] = testing::Sh(bin + " actor-calibrate " + (dir / "rom.csv").string() + common + " -o " + (dir / "actor").string() + " 2>&1");
  ASSERT_EQ(rc, 0) << out;
  auto sk = skeleton::LoadSkeleton((dir / "actor" / "skeleton.yaml").string());
  ASSERT_TRUE(sk.ok()) << sk.status().ToString();
  auto qa_text = ReadFile(dir / "actor" / "qa.json");
  ASSERT_TRUE(qa_text.ok());
  const auto qa = nlohmann::json::parse(*qa_text);
  double e_nom = 0, e_est = 0;
  int n = 0;
  for (const auto& b : qa["bones"]) {
    if (b["status"] != "observed") continue;
    const std::string name = b["joint"];
    const double truth = s.truth.sk.joints[s.truth.sk.Find(name)].offset.norm();
    e_est += std::pow(sk->joints[sk->Find(name)].offset.norm() - truth, 2);
    e_nom += std::pow(b["nominal_mm"].get<double>() * 1e-3 - truth, 2);
    ++n;
  }
  ASSERT_GE(n, 8) << out;
  EXPECT_LT(std::sqrt(e_est / n), 0.5 * std::sqrt(e_nom / n)) << out;
  EXPECT_TRUE(fs::exists(dir / "actor" / "marker_set.yaml"));
  EXPECT_TRUE(fs::exists(dir / "actor" / "qa.svg"));

  // A row naming no sensor of the marker set.
  ASSERT_TRUE(WriteFileAtomic(dir / "bad.csv", "frame,time_s,phase,name,station,x,y,z,qw,qx,qy,qz\n"
                                               "0,0,rom,right_elbow,3,0,0,0,1,0,0,0\n").ok());
  auto [rc2, out2] = testing::Sh(bin + " actor-calibrate " + (dir / "bad.csv").string() + common + " -o " + (dir / "bad").string() + " 2>&1");
  EXPECT_EQ(rc2, 2) << out2;
  EXPECT_NE(out2.find("bad.csv:2"), std::string::npos) << out2;
  EXPECT_NE(out2.find("right_elbow"), std::string::npos) << out2;
  EXPECT_FALSE(fs::exists(dir / "bad" / "skeleton.yaml"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace closecap::actor
