// world_from_magnetic from synthetic landmark sensors with LIBERTY-level noise.
#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "stages/world_alignment/camera.h"
#include "stages/world_alignment/magnetic_alignment.h"

using namespace closecap;
using namespace closecap::world;

namespace {

Sim3 Truth() {
  Sim3 s;
  s.scale = 1.004;  // a slightly distorted field
  // Transmitter under the table, turned: a large rotation about a tilted axis.
  s.rotation = Quat(Eigen::AngleAxisd(2.6, Vec3(0.3, -0.5, 0.8).normalized()));
  s.translation = Vec3(0.42, -0.31, 0.68);
  return s;
}

Vec3 InverseMap(const Sim3& s, const Vec3& w) { return s.rotation.conjugate() * ((w - s.translation) / s.scale); }

// Landmark sensors on the corners of 4 floor markers (0.6 m x 0.5 m layout),
// housings squared against the marker edges (world orientation = marker yaw).
std::vector<Landmark> MakeLandmarks(const Sim3& truth, double pos_sigma, double rot_sigma, uint32_t seed,
                                    const std::vector<int>& use = {0, 2, 4, 5, 7, 8, 13, 14}) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> np(0, pos_sigma), nr(0, rot_sigma);
  const Vec3 centres[4] = {{0, 0, 0}, {0.6, 0, 0}, {0, 0.5, 0}, {0.6, 0.5, 0}};
  const double yaw[4] = {0, M_PI / 2, -M_PI / 6, M_PI};
  std::vector<Landmark> out;
  for (int idx : use) {
    const int m = idx / 4, k = idx % 4;
    Landmark l;
    l.name = "marker" + std::to_string(m) + "_corner" + std::to_string(k);
    l.world_position = FloorMarkerCorners(centres[m], 0.15, yaw[m])[k];
    l.world_from_sensor = Quat(Eigen::AngleAxisd(yaw[m] + k * M_PI / 2, Vec3::UnitZ()));
    l.magnetic_position = InverseMap(truth, l.world_position) + Vec3(np(rng), np(rng), np(rng));
    const Quat noise(Eigen::AngleAxisd(nr(rng), Vec3::UnitX()) * Eigen::AngleAxisd(nr(rng), Vec3::UnitY()) *
                     Eigen::AngleAxisd(nr(rng), Vec3::UnitZ()));
    l.magnetic_from_sensor = truth.rotation.conjugate() * l.world_from_sensor * noise;
    out.push_back(l);
  }
  return out;
}

// Largest error of the estimate over the capture volume (1.6 x 1.5 x 1.2 m around the markers).
double MaxVolumeErrorMm(const Sim3& est, const Sim3& truth) {
  double worst = 0;
  for (double x = -0.5; x <= 1.1 + 1e-9; x += 0.4)
    for (double y = -0.5; y <= 1.0 + 1e-9; y += 0.5)
      for (double z = 0; z <= 1.2 + 1e-9; z += 0.4) {
        const Vec3 m = InverseMap(truth, Vec3(x, y, z));
        worst = std::max(worst, (est * m - truth * m).norm());
      }
  return worst * 1e3;
}

// LIBERTY static accuracy: 0.71 mm RMS and 0.15 deg RMS (3-D), per axis / sqrt(3).
const double kPosSigma = 0.71e-3 / std::sqrt(3.0);
const double kRotSigma = 0.15 * M_PI / 180.0 / std::sqrt(3.0);

TEST(Umeyama, ExactOnNoiselessPoints) {
  const Sim3 truth = Truth();
  std::vector<Vec3> src, dst;
  for (const auto& l : MakeLandmarks(truth, 0, 0, 1)) {
    src.push_back(l.magnetic_position);
    dst.push_back(l.world_position);
  }
  auto s = UmeyamaSim3(src, dst, true);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_NEAR(s->scale, truth.scale, 1e-9);
  EXPECT_LT(RotationErrorDeg(s->rotation, truth.rotation), 1e-6);
  EXPECT_LT((s->translation - truth.translation).norm(), 1e-9);
}

TEST(WorldFromMagnetic, LibertyNoiseWithin2mmAnd0p3deg) {
  const Sim3 truth = Truth();
  double worst_mm = 0, worst_deg = 0, worst_init_mm = 0, worst_init_deg = 0, rms_sum = 0, worst_t_mm = 0;
  const int trials = 30;
  for (int t = 0; t < trials; ++t) {
    auto lm = MakeLandmarks(truth, kPosSigma, kRotSigma, 1000 + t);
    auto r = EstimateWorldFromMagnetic(lm, MagneticAlignmentOptions{});
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_TRUE(r->used_orientations);
    ASSERT_EQ(r->residuals.size(), lm.size());
    worst_mm = std::max(worst_mm, MaxVolumeErrorMm(r->world_from_magnetic, truth));
    worst_deg = std::max(worst_deg, RotationErrorDeg(r->world_from_magnetic.rotation, truth.rotation));
    // Error at the landmarks' centre (the middle of the marker layout).
    const Vec3 mid = InverseMap(truth, Vec3(0.3, 0.25, 0));
    worst_t_mm = std::max(worst_t_mm, (r->world_from_magnetic * mid - truth * mid).norm() * 1e3);
    worst_init_mm = std::max(worst_init_mm, MaxVolumeErrorMm(r->initial, truth));
    worst_init_deg = std::max(worst_init_deg, RotationErrorDeg(r->initial.rotation, truth.rotation));
    rms_sum += r->rms_position_mm;
    // Residuals are at the noise level (0.71 mm, 0.15 deg RMS).
    for (const auto& res : r->residuals) {
      EXPECT_LT(res.position_error_mm, 2.5) << res.name;
      EXPECT_LT(res.orientation_error_deg, 0.5) << res.name;
    }
  }
  std::printf("[ measured ] %d trials, 8 landmarks: Umeyama start worst %.2f mm (volume) %.3f deg; "
              "Ceres (pos+orient) worst %.2f mm (volume 1.6x1.5x1.2 m), %.2f mm (layout centre), %.3f deg; "
              "mean landmark rms %.2f mm\n",
              trials, worst_init_mm, worst_init_deg, worst_mm, worst_t_mm, worst_deg, rms_sum / trials);
  EXPECT_LT(worst_mm, 2.0);
  EXPECT_LT(worst_deg, 0.3);
  // The orientations must help the rotation, not hurt it.
  EXPECT_LT(worst_deg, worst_init_deg);
}

TEST(WorldFromMagnetic, ResidualsFlagABadLandmark) {
  const Sim3 truth = Truth();
  auto lm = MakeLandmarks(truth, kPosSigma, kRotSigma, 77);
  lm[3].magnetic_position += Vec3(0.02, 0, 0);  // sensor placed on the wrong corner mark: 2 cm off
  auto r = EstimateWorldFromMagnetic(lm, MagneticAlignmentOptions{});
  ASSERT_TRUE(r.ok());
  int worst = 0;
  for (size_t i = 1; i < r->residuals.size(); ++i)
    if (r->residuals[i].position_error_mm > r->residuals[worst].position_error_mm) worst = static_cast<int>(i);
  EXPECT_EQ(r->residuals[worst].name, lm[3].name);
  EXPECT_GT(r->residuals[worst].position_error_mm, 10.0);
}

TEST(WorldFromMagnetic, TwoLandmarksWithOrientationsAreEnough) {
  const Sim3 truth = Truth();
  auto lm = MakeLandmarks(truth, kPosSigma, kRotSigma, 5, {0, 14});
  auto r = EstimateWorldFromMagnetic(lm, MagneticAlignmentOptions{});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  // Scale from one 0.8 m baseline and rotation from two sensors: looser than 8 landmarks.
  EXPECT_LT(RotationErrorDeg(r->world_from_magnetic.rotation, truth.rotation), 0.4);
  EXPECT_LT(MaxVolumeErrorMm(r->world_from_magnetic, truth), 8.0);
  std::printf("[ measured ] 2 landmarks + orientations: %.2f mm (volume), %.3f deg\n",
              MaxVolumeErrorMm(r->world_from_magnetic, truth),
              RotationErrorDeg(r->world_from_magnetic.rotation, truth.rotation));
}

TEST(WorldFromMagnetic, CollinearWithOrientationsIsAccepted) {
  const Sim3 truth = Truth();
  auto lm = MakeLandmarks(truth, kPosSigma, kRotSigma, 6, {0, 1});  // two corners of one edge + ...
  Landmark far = lm[0];
  far.name = "far";
  far.world_position = lm[0].world_position + 4.0 * (lm[1].world_position - lm[0].world_position);
  far.magnetic_position = InverseMap(truth, far.world_position);
  lm.push_back(far);
  auto r = EstimateWorldFromMagnetic(lm, MagneticAlignmentOptions{});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_LT(RotationErrorDeg(r->world_from_magnetic.rotation, truth.rotation), 0.4);
}

TEST(WorldFromMagnetic, TooFewAndDegenerateGiveClearErrors) {
  const Sim3 truth = Truth();
  MagneticAlignmentOptions positions_only;
  positions_only.use_orientations = false;

  auto one = MakeLandmarks(truth, kPosSigma, kRotSigma, 8, {0});
  auto r = EstimateWorldFromMagnetic(one, MagneticAlignmentOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("1 landmark(s), need at least 2 (with orientations)"), std::string::npos)
      << r.status().message();

  auto two = MakeLandmarks(truth, kPosSigma, kRotSigma, 8, {0, 14});
  r = EstimateWorldFromMagnetic(two, positions_only);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("2 landmark(s), need at least 3 non-collinear (positions only)"),
            std::string::npos)
      << r.status().message();

  // Three corners along one straight line (marker 0's top edge extended).
  auto line = MakeLandmarks(truth, kPosSigma, kRotSigma, 8, {0, 1});
  Landmark third = line[1];
  third.world_position = line[1].world_position + (line[1].world_position - line[0].world_position);
  third.magnetic_position = InverseMap(truth, third.world_position);
  line.push_back(third);
  r = EstimateWorldFromMagnetic(line, positions_only);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("positions are collinear"), std::string::npos) << r.status().message();

  // All sensors on (nearly) one spot.
  auto spot = MakeLandmarks(truth, kPosSigma, kRotSigma, 8, {0, 1, 2, 3});
  for (auto& l : spot) {
    l.world_position = spot[0].world_position + 0.01 * (l.world_position - spot[0].world_position);
    l.magnetic_position = InverseMap(truth, l.world_position);
  }
  r = EstimateWorldFromMagnetic(spot, MagneticAlignmentOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("degenerate landmarks: all world positions lie within"), std::string::npos)
      << r.status().message();

  // Magnetic positions in centimetres by mistake: the scale check catches it.
  auto cm = MakeLandmarks(truth, kPosSigma, kRotSigma, 9);
  for (auto& l : cm) l.magnetic_position *= 100.0;
  r = EstimateWorldFromMagnetic(cm, MagneticAlignmentOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("fitted scale 0.0100"), std::string::npos) << r.status().message();
}

TEST(WorldFromMagnetic, Deterministic) {
  auto lm = MakeLandmarks(Truth(), kPosSigma, kRotSigma, 3);
  auto a = EstimateWorldFromMagnetic(lm, MagneticAlignmentOptions{});
  auto b = EstimateWorldFromMagnetic(lm, MagneticAlignmentOptions{});
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->world_from_magnetic.translation, b->world_from_magnetic.translation);
  EXPECT_EQ(a->world_from_magnetic.rotation.coeffs(), b->world_from_magnetic.rotation.coeffs());
}

}  // namespace
