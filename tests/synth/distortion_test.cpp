// The distortion field has the magnitudes of FIELD_NOTES.md: a few mm near the
// transmitter, 10-40 mm and 1-4 deg at 1-1.5 m, more near the metal region;
// and it is smooth (a static field, not noise).
#include <gtest/gtest.h>

#include "tools/synth/distortion.h"
#include "tools/synth/rng.h"

namespace closecap::synth {
namespace {

TEST(DistortionField, MagnitudesGrowWithDistanceAsSpecified) {
  DistortionOptions o;  // defaults = the sample scenes' values
  o.metal_position_m = 0;
  o.metal_rotation_deg = 0;
  DistortionField f(o, Rigid3(), 3);
  Rng rng(1, "points");
  double near_max = 0, far_min = 1e9, far_max = 0, rot_far_min = 1e9, rot_far_max = 0;
  for (int i = 0; i < 5000; ++i) {
    Vec3 dir(std::abs(rng.Normal()), rng.Normal(), rng.Normal());
    dir.normalize();
    double d = rng.Uniform(0.05, 1.5);
    Vec3 p = dir * d;
    double e = f.PositionError(p).norm(), r = f.RotationError(p).norm() * 180 / M_PI;
    if (d < 0.3) near_max = std::max(near_max, e);
    if (d >= 1.0) {
      far_min = std::min(far_min, e);
      far_max = std::max(far_max, e);
      rot_far_min = std::min(rot_far_min, r);
      rot_far_max = std::max(rot_far_max, r);
    }
  }
  std::printf("near (<0.3 m) max %.1f mm; 1-1.5 m: %.1f-%.1f mm, %.2f-%.2f deg\n", near_max * 1e3, far_min * 1e3,
              far_max * 1e3, rot_far_min, rot_far_max);
  EXPECT_LT(near_max, 0.005);
  EXPECT_GE(far_min, 0.010);
  EXPECT_LE(far_max, 0.040);
  EXPECT_GE(rot_far_min, 1.0);
  EXPECT_LE(rot_far_max, 4.0);
}

TEST(DistortionField, MetalRegionAddsErrorAndFieldIsSmooth) {
  DistortionOptions o;
  o.metal_center_m = Vec3(0.8, 0.3, 0.0);
  DistortionOptions clean = o;
  clean.metal_position_m = 0;
  clean.metal_rotation_deg = 0;
  DistortionField f(o, Rigid3(), 3), g(clean, Rigid3(), 3);
  // At one metal radius from the centre the bump peaks.
  Vec3 p = o.metal_center_m + Vec3(0, 0, o.metal_radius_m);
  EXPECT_NEAR((f.PositionError(p) - g.PositionError(p)).norm(), o.metal_position_m, 1e-9);
  Rng rng(2, "smooth");
  double worst = 0, worst_rot = 0;
  for (int i = 0; i < 2000; ++i) {
    Vec3 a(rng.Uniform(0.1, 1.4), rng.Uniform(-0.7, 0.7), rng.Uniform(-0.8, 0.2));
    Vec3 b = a + 0.01 * Vec3(rng.Normal(), rng.Normal(), rng.Normal()).normalized();
    worst = std::max(worst, (f.PositionError(a) - f.PositionError(b)).norm());
    worst_rot = std::max(worst_rot, (f.RotationError(a) - f.RotationError(b)).norm());
  }
  // A smooth field: over 1 cm the error changes by a small fraction of its
  // 10-40 mm / 1-4 deg size (so a 25 cm calibration grid can capture it).
  std::printf("largest change over 1 cm: %.2f mm, %.3f deg\n", worst * 1e3, worst_rot * 180 / M_PI);
  EXPECT_LT(worst, 0.002) << "position error changes more than 2 mm over 1 cm";
  EXPECT_LT(worst_rot * 180 / M_PI, 0.2) << "rotation error changes more than 0.2 deg over 1 cm";
  // Static: the same point gives the same error.
  EXPECT_EQ(f.PositionError(p), f.PositionError(p));
}

}  // namespace
}  // namespace closecap::synth
