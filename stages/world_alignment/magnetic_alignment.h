// world_from_magnetic: the similarity that maps the LIBERTY transmitter
// (magnetic) frame onto the world frame of the floor markers.
//
// Each landmark sensor is placed at a known world position (a marker corner,
// see camera.h) with a known world orientation (its housing squared against the
// marker edges), and its 6-DOF pose is measured in the magnetic frame. We use
// positions AND orientations:
//   1. initial estimate: Umeyama (scale, rotation, translation) on the
//      positions when they span a plane; otherwise the rotation is the chordal
//      mean of the per-landmark world_R_sensor * (magnetic_R_sensor)^T and
//      scale/translation follow in closed form;
//   2. Ceres refinement of (log scale, quaternion, translation) with position
//      residuals (world_p - (s R magnetic_p + t)) / sigma_p and orientation
//      residuals log(world_R_sensor^T R magnetic_R_sensor) / sigma_r, so both
//      kinds are weighted by the sensor noise (LIBERTY: 0.71 mm, 0.15 deg RMS).
//
// When is it determined? (what we choose)
//   - positions only: >= 3 landmarks whose positions are not collinear;
//   - with orientations: >= 2 landmarks at distinct positions (rotation comes
//     from the orientations, scale from the distance between the two); with
//     estimate_scale = false a single landmark would do, but we still require
//     2 so a single bad reading cannot define the world silently.
// Coincident positions (spread < min_spread_m) are always refused; collinear
// positions are refused when orientations are not used.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::world {

struct Landmark {
  std::string name;                 // for messages and residual reports
  Vec3 world_position;              // metres
  Quat world_from_sensor;           // known orientation in the world
  Vec3 magnetic_position;           // measured, metres
  Quat magnetic_from_sensor;        // measured
  bool has_orientation = true;      // false: use the position only
};

struct MagneticAlignmentOptions {
  // Sensor position noise, 1 sigma per axis, metres. LIBERTY: 0.71 mm RMS (3-D)
  // -> 0.71 / sqrt(3) per axis. Only the ratio to orientation_sigma_rad changes
  // the estimate; the absolute values scale the residuals in Ceres' report.
  double position_sigma_m = 0.71e-3 / std::sqrt(3.0);
  // Sensor orientation noise, 1 sigma per axis, radians. LIBERTY: 0.15 deg RMS.
  double orientation_sigma_rad = 0.15 * M_PI / 180.0 / std::sqrt(3.0);
  // Use the orientation readings (residuals and determinacy).
  bool use_orientations = true;
  // Estimate the scale (magnetic field distortion / unit mismatch); else scale = 1.
  bool estimate_scale = true;
  // Positions closer than this to each other (or to a line, without
  // orientations) are degenerate, metres.
  double min_spread_m = 0.05;
  // Refuse a fit whose scale differs from 1 by more than this (unit mix-up).
  double max_scale_deviation = 0.2;
  // Ceres iterations.
  int max_iterations = 100;
  Status Check() const;
};

struct LandmarkResidual {
  std::string name;
  double position_error_mm = 0;      // |world_p - world_from_magnetic * magnetic_p|
  double orientation_error_deg = 0;  // angle between known and mapped orientation (0 if unused)
};

struct MagneticAlignment {
  Sim3 world_from_magnetic;
  Sim3 initial;                       // the closed-form start
  std::vector<LandmarkResidual> residuals;
  double rms_position_mm = 0;
  double rms_orientation_deg = 0;
  bool used_orientations = false;
  std::string solver_report;          // Ceres brief report
};

Result<MagneticAlignment> EstimateWorldFromMagnetic(const std::vector<Landmark>& landmarks,
                                                    const MagneticAlignmentOptions& options);

// Umeyama's closed-form similarity dst ~ s R src + t (least squares). Needs >= 3
// non-collinear points; exposed for tests and other stages.
Result<Sim3> UmeyamaSim3(const std::vector<Vec3>& src, const std::vector<Vec3>& dst, bool with_scale);

}  // namespace closecap::world
