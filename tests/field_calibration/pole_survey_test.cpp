// Pole yaw and mount estimation from the operator's floor-frame survey
// (stages/field_calibration/pole_survey.h), on the independent synthetic field
// of synthetic_field.h: what the data pin, how well, and that the orientation
// correction fitted on estimated truth is never worse than the raw readings.
#include "stages/field_calibration/pole_survey.h"

#include <gtest/gtest.h>

#include <random>

#include "tests/field_calibration/synthetic_field.h"

namespace closecap::field_calibration {
namespace {

using testing::RotVec;
using testing::SyntheticField;

constexpr double kDeg = M_PI / 180.0;

struct PoleTruth {
  std::vector<double> yaw;
  std::vector<Quat> mount;
};

struct PoleSetup {
  bool field = true;           // apply the synthetic distortion
  double yaw_range_deg = 180;  // free pole: uniform in +-range; keyed: +-1
  double mount_lo_deg = 0.5, mount_hi_deg = 1.5;
  double survey_position_m = 0.0, survey_rotation_deg = 0.0;
  uint64_t seed = 7;
};

// 5x5 placements 0.25 m apart, 5 sensors 0.15 m apart on a pole along world z;
// world_from_transmitter nominal = identity (the synthetic field lives in the
// transmitter frame); the truth is off the survey by the setup's error.
struct Simulated {
  std::vector<PolePlacement> placements;
  PoleTruth truth;
  Rigid3 world_from_transmitter_true;
};

Simulated Simulate(const PoleSetup& s) {
  std::mt19937_64 rng(s.seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  auto unit = [&] { return Vec3(g(rng), g(rng), g(rng)).normalized(); };
  const SyntheticField field;
  Simulated out;
  out.world_from_transmitter_true =
      Rigid3(RotVec(unit() * s.survey_rotation_deg * kDeg), unit() * s.survey_position_m);
  const Rigid3 transmitter_from_world = out.world_from_transmitter_true.Inverse();
  for (int k = 0; k < 5; ++k)
    out.truth.mount.push_back(RotVec(unit() * (s.mount_lo_deg + 0.5 * (u(rng) + 1) * (s.mount_hi_deg - s.mount_lo_deg)) * kDeg));
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c) {
      PolePlacement p;
      p.recording = "r" + std::to_string(r) + "c" + std::to_string(c);
      p.base_world = Vec3(0.5 + 0.25 * c, -0.5 + 0.25 * r, -0.3);
      const double yaw = u(rng) * s.yaw_range_deg * kDeg;
      out.truth.yaw.push_back(yaw);
      const Vec3 placement_error(1.5e-3 * u(rng), 1.5e-3 * u(rng), 0);
      for (int k = 0; k < 5; ++k) {
        const Rigid3 world(Quat(Eigen::AngleAxisd(yaw, Vec3::UnitZ())) * out.truth.mount[k],
                           p.base_world + placement_error + Vec3(0, 0, 0.15 * k));
        Rigid3 m = transmitter_from_world * world;
        if (s.field) m = field.Distort(m);
        // Averaged readings: 240 samples of 0.15 deg / 0.71 mm noise.
        m.rotation = RotVec(Vec3(g(rng), g(rng), g(rng)) * (0.15 * kDeg / std::sqrt(240.0))) * m.rotation;
        m.translation += Vec3(g(rng), g(rng), g(rng)) * (0.71e-3 / std::sqrt(240.0));
        p.measured.push_back(m);
      }
      out.placements.push_back(p);
    }
  return out;
}

PoleSurveyOptions Options(bool free, double keyed_sigma_deg = 1.0) {
  PoleSurveyOptions o;
  o.pole_spacing_m = 0.15;
  o.yaw_free = free;
  o.yaw_keyed_sigma_rad = keyed_sigma_deg * kDeg;
  return o;
}

// The free-yaw gauge applied to the truth (mounts with zero mean twist), so
// estimate and truth can be compared rotation by rotation.
PoleTruth Gauged(const PoleTruth& t) {
  std::vector<Mat3> m;
  for (const Quat& q : t.mount) m.push_back(q.toRotationMatrix());
  const double c = BestTwist(m, Vec3::UnitZ());
  PoleTruth out = t;
  for (auto& q : out.mount) q = Quat(Eigen::AngleAxisd(-c, Vec3::UnitZ())) * q;
  for (auto& y : out.yaw) y += c;
  return out;
}

double WrapDeg(double rad) { return std::remainder(rad, 2 * M_PI) / kDeg; }

TEST(BestTwist, RecoversARotationAboutAnAxis) {
  const Vec3 axis = Vec3(0.2, -0.3, 1.0).normalized();
  for (double a : {-3.0, -1.0, 0.0, 0.4, 2.9}) {
    std::vector<Mat3> r = {Mat3(Eigen::AngleAxisd(a, axis))};
    EXPECT_NEAR(BestTwist(r, axis), a, 1e-12);
  }
}

TEST(PoleSurvey, FreeYawWithoutFieldRecoversYawsAndMountsExactly) {
  PoleSetup s;
  s.field = false;
  const Simulated sim = Simulate(s);
  auto est = EstimatePoleSurvey(sim.placements, Options(true));
  ASSERT_TRUE(est.ok()) << est.status().ToString();
  const PoleTruth truth = Gauged(sim.truth);
  double worst_yaw = 0, worst_mount = 0;
  for (size_t j = 0; j < truth.yaw.size(); ++j)
    worst_yaw = std::max(worst_yaw, std::abs(WrapDeg(est->yaw_rad[j] - truth.yaw[j])));
  for (size_t k = 0; k < truth.mount.size(); ++k)
    worst_mount = std::max(worst_mount, RotationErrorDeg(est->mount[k], truth.mount[k]));
  // Only the averaged reading noise (0.01 deg per axis) and the placements are left.
  EXPECT_LT(worst_yaw, 0.1);  // the frame gauge carries the 1.5 mm placement errors: ~0.05 deg
  EXPECT_LT(worst_mount, 0.03);
  EXPECT_LT(est->residual_rms_rad / kDeg, 0.05);
}

TEST(PoleSurvey, FreeYawWithFieldSeparatesMountTiltsFromTheField) {
  const Simulated sim = Simulate(PoleSetup{});
  auto est = EstimatePoleSurvey(sim.placements, Options(true));
  ASSERT_TRUE(est.ok()) << est.status().ToString();
  const PoleTruth truth = Gauged(sim.truth);
  // Tilt of each mount (the sensor's z axis), which the turning pole makes
  // observable (the field's rotation, 1-4 deg at 1-1.5 m in this synthetic
  // field, averages out only as well as 25 random yaws allow).
  double err2 = 0, tilt2 = 0;
  for (size_t k = 0; k < truth.mount.size(); ++k) {
    const Vec3 ze = est->mount[k] * Vec3::UnitZ(), zt = truth.mount[k] * Vec3::UnitZ();
    err2 += std::pow(std::acos(std::min(1.0, ze.dot(zt))) / kDeg, 2);
    tilt2 += std::pow(std::acos(std::min(1.0, zt.z())) / kDeg, 2);
  }
  const double err = std::sqrt(err2 / 5), tilt = std::sqrt(tilt2 / 5);
  std::printf("free yaw + field: mount tilt RMS %.3f deg, error of the estimate %.3f deg, residual %.3f deg\n", tilt,
              err, est->residual_rms_rad / kDeg);
  // Taking the mounts as nominal would leave the whole tilt: the estimate must
  // remove at least half of it.
  EXPECT_LT(err, 0.5 * tilt);
}

TEST(PoleSurvey, KeyedYawStaysWithinTheKey) {
  PoleSetup s;
  s.yaw_range_deg = 1.0;
  const Simulated sim = Simulate(s);
  auto est = EstimatePoleSurvey(sim.placements, Options(false, 1.0));
  ASSERT_TRUE(est.ok()) << est.status().ToString();
  for (size_t j = 0; j < sim.truth.yaw.size(); ++j)
    EXPECT_LT(std::abs(WrapDeg(est->yaw_rad[j])), 3.0) << j;  // 3 sigma of the key
}

TEST(PoleSurvey, RejectsMismatchedPlacements) {
  Simulated sim = Simulate(PoleSetup{});
  sim.placements[3].measured.pop_back();
  EXPECT_FALSE(EstimatePoleSurvey(sim.placements, Options(true)).ok());
  sim.placements.resize(2);
  EXPECT_FALSE(EstimatePoleSurvey(sim.placements, Options(true)).ok());
  PoleSurveyOptions bad = Options(false, 0.0);
  EXPECT_FALSE(bad.Check().ok());
}

// The property the stage relies on: a correction fitted against the estimated
// truth is never worse than raw, for orientation (gate) and position, at
// held-out points inside the calibrated volume. Errors are measured in the
// surveyed frame's gauge: corrected poses are compared with the truth mapped by
// transmitter_from_world_surveyed * world_from_transmitter_true.
void CheckNeverWorseThanRaw(const PoleSetup& s, bool free) {
  const Simulated sim = Simulate(s);
  PoleSurveyOptions o = Options(free);
  auto est = EstimatePoleSurvey(sim.placements, o);
  ASSERT_TRUE(est.ok());
  FitReport report;
  auto corr = FieldCorrection::Fit(est->points, FieldCorrectionOptions{}, &report);
  ASSERT_TRUE(corr.ok()) << corr.status().ToString();
  const SyntheticField field;
  const Rigid3 gauge = o.world_from_transmitter.Inverse() * sim.world_from_transmitter_true;
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double raw_p = 0, cor_p = 0, raw_r = 0, cor_r = 0;
  int n = 0;
  for (int i = 0; i < 400; ++i) {
    const Vec3 p(0.55 + 0.9 * u(rng), -0.45 + 0.9 * u(rng), -0.25 + 0.5 * u(rng));
    const Rigid3 truth(RotVec(Vec3(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5) * 2.0), p);
    const Rigid3 measured = field.Distort(truth);
    if (!corr->Inside(measured.translation)) continue;
    const Rigid3 corrected = corr->Apply(measured).pose;
    const Rigid3 target = gauge * truth;
    raw_p += (measured.translation - truth.translation).squaredNorm();
    cor_p += (corrected.translation - target.translation).squaredNorm();
    raw_r += std::pow(RotationErrorDeg(measured.rotation, truth.rotation), 2);
    cor_r += std::pow(RotationErrorDeg(corrected.rotation, target.rotation), 2);
    ++n;
  }
  ASSERT_GT(n, 100);
  raw_p = std::sqrt(raw_p / n) * 1e3, cor_p = std::sqrt(cor_p / n) * 1e3;
  raw_r = std::sqrt(raw_r / n), cor_r = std::sqrt(cor_r / n);
  std::printf("%s: position %.3f -> %.3f mm, orientation %.3f -> %.3f deg (%s; %s)\n", free ? "free" : "keyed", raw_p,
              cor_p, raw_r, cor_r, report.chosen.c_str(), report.orientation_gate.c_str());
  EXPECT_LT(cor_p, raw_p / 5);
  EXPECT_LE(cor_r, raw_r * 1.02);  // never worse than raw (2 % for the test points' own sampling)
}

TEST(PoleSurvey, FreeYawCorrectionNeverWorseThanRaw) {
  PoleSetup s;
  s.survey_position_m = 0.002;
  s.survey_rotation_deg = 0.5;
  CheckNeverWorseThanRaw(s, true);
}

TEST(PoleSurvey, KeyedYawCorrectionNeverWorseThanRaw) {
  PoleSetup s;
  s.yaw_range_deg = 1.0;
  s.survey_position_m = 0.002;
  s.survey_rotation_deg = 0.5;
  CheckNeverWorseThanRaw(s, false);
}

}  // namespace
}  // namespace closecap::field_calibration
