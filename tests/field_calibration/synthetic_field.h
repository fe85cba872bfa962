// A synthetic but realistic static distortion of an AC magnetic tracker, for
// the field calibration tests and benchmark. Written from the published
// behaviour (FIELD_NOTES.md), independently of any simulator in the project:
//  - a smooth field growing with the cube of the distance from the transmitter
//    (~1 mm at 0.5 m, ~10 mm at 1 m, ~35 mm at 1.5 m), with a direction that
//    varies with the bearing and a low-frequency non-polynomial ripple;
//  - a localised disturbance pulling towards a piece of metal below one corner
//    of the capture volume (peak ~9 mm, ~0.25 m wide);
//  - an orientation error field of the same shape (1-4 deg at 1-1.5 m), which
//    rotates the reported orientation in the transmitter frame.
// Noise: LIBERTY spec, 0.71 mm RMS per axis and 0.15 deg RMS per axis per sample;
// pole placement (survey) error, by default 0.2 mm / 0.05 deg per axis per pole
// position, that no averaging removes.
#pragma once

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "stages/field_calibration/field_calibration.h"

namespace closecap::field_calibration::testing {

inline Quat RotVec(const Vec3& w) {
  const double a = w.norm();
  if (a < 1e-15) return Quat::Identity();
  return Quat(Eigen::AngleAxisd(a, w / a));
}

struct SyntheticField {
  // Metal: centre below the (1.5, 0.5) corner of the grid.
  Vec3 metal = Vec3(1.3, 0.55, -0.45);
  double metal_sigma = 0.25;

  Vec3 PositionError(const Vec3& p) const {
    const double r = p.norm();
    const Vec3 u = p / r;
    Mat3 B;  // metres of error at 1 m, by bearing
    B << 9.0, 2.5, -1.5,
        -3.0, 7.0, 2.5,
         1.5, -2.0, 8.0;
    B *= 1e-3;
    const double s = r * r * r;
    const Vec3 ripple = 1.5e-3 * r * r *
                        Vec3(std::sin(2.1 * p.x() + 1.3 * p.y() + 0.4), std::cos(1.7 * p.y() - 1.1 * p.z()),
                             std::sin(1.9 * p.z() + 0.8 * p.x() - 0.3));
    const Vec3 d = metal - p;
    const Vec3 metal_pull = 15e-3 * std::exp(-d.squaredNorm() / (2 * metal_sigma * metal_sigma)) * d / metal_sigma;
    return s * (B * u) + ripple + metal_pull;
  }

  Vec3 RotationError(const Vec3& p) const {  // rotation vector, radians
    const double r = p.norm();
    const Vec3 u = p / r;
    Mat3 C;  // degrees at 1 m before the 1.6 scale
    C << 0.6, -0.5, 0.3,
         0.4, 0.7, -0.3,
        -0.2, 0.5, 0.8;
    C *= 1.6 * M_PI / 180.0;
    const Vec3 d = metal - p;
    const Vec3 metal_rot = (1.5 * M_PI / 180.0) * std::exp(-d.squaredNorm() / (2 * metal_sigma * metal_sigma)) *
                           Vec3(0.6, -0.5, 0.62).normalized();
    return r * r * r * (C * u) + metal_rot;
  }

  Rigid3 Distort(const Rigid3& truth) const {
    return Rigid3(RotVec(RotationError(truth.translation)) * truth.rotation,
                  truth.translation + PositionError(truth.translation));
  }
};

// Calibration grid: 5x5 pole positions, 0.25 m apart, x in [0.5, 1.5],
// y in [-0.5, 0.5]; 5 pole sensors 0.15 m apart, z in [-0.3, 0.3].
struct Grid {
  int n = 5;
  double x0 = 0.5, y0 = -0.5, z0 = -0.3, step = 0.25, pole_step = 0.15;
  Quat sensor_orientation = Quat(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()));
  Vec3 Lo() const { return Vec3(x0, y0, z0); }
  Vec3 Hi() const { return Vec3(x0 + (n - 1) * step, y0 + (n - 1) * step, z0 + (n - 1) * pole_step); }
};

struct Noise {
  double position_sigma_m = 0.71e-3;
  double orientation_sigma_rad = 0.15 * M_PI / 180.0;
  double placement_sigma_m = 0.2e-3;
  double placement_rot_sigma_rad = 0.05 * M_PI / 180.0;
  int samples = 240;          // one second at 240 Hz per pole position
  double glitch_fraction = 0.02;  // samples replaced by gross errors
};

// Simulates the recordings (streams of noisy measured poses, with glitches)
// and averages each pole sensor with AveragePoses. `rejected` counts samples
// rejected; `glitches` the glitches injected.
inline std::vector<CalibrationPoint> SimulateCalibration(const SyntheticField& field, const Grid& grid,
                                                         const Noise& noise, uint64_t seed, int* rejected,
                                                         int* glitches) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  auto gvec = [&](double s) { return Vec3(s * gauss(rng), s * gauss(rng), s * gauss(rng)); };
  std::vector<CalibrationPoint> pts;
  *rejected = 0;
  *glitches = 0;
  for (int iy = 0; iy < grid.n; ++iy)
    for (int ix = 0; ix < grid.n; ++ix) {
      const std::string id = "r" + std::to_string(iy) + "c" + std::to_string(ix);
      const Vec3 place_err = gvec(noise.placement_sigma_m);
      const Quat place_rot = RotVec(gvec(noise.placement_rot_sigma_rad));
      for (int k = 0; k < grid.n; ++k) {
        CalibrationPoint cp;
        cp.position = id;
        cp.sensor = k;
        cp.true_pose = Rigid3(grid.sensor_orientation,
                              Vec3(grid.x0 + ix * grid.step, grid.y0 + iy * grid.step, grid.z0 + k * grid.pole_step));
        const Rigid3 actual(place_rot * cp.true_pose.rotation, cp.true_pose.translation + place_err);
        const Rigid3 distorted = field.Distort(actual);
        std::vector<Rigid3> stream;
        for (int s = 0; s < noise.samples; ++s) {
          Rigid3 m(RotVec(gvec(noise.orientation_sigma_rad)) * distorted.rotation,
                   distorted.translation + gvec(noise.position_sigma_m));
          if (uni(rng) < noise.glitch_fraction) {  // a glitch: a jump of several cm and degrees
            m.translation += gvec(0.03);
            m.rotation = RotVec(gvec(0.2)) * m.rotation;
            ++*glitches;
          }
          if (uni(rng) < 0.5) m.rotation.coeffs() = -m.rotation.coeffs();  // same rotation, other sign
          stream.push_back(m);
        }
        auto avg = AveragePoses(stream);
        if (!avg.ok()) return {};
        *rejected += avg->num_rejected;
        cp.measured_pose = avg->pose;
        pts.push_back(cp);
      }
    }
  return pts;
}

}  // namespace closecap::field_calibration::testing
