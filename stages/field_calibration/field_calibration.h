// Correction of the LIBERTY's static magnetic field distortion.
//
// Why: an AC magnetic tracker's error is static and repeatable in space (same
// place, same error) and grows quickly with distance from the transmitter and
// near metal: a few mm close to it, tens of mm at 1-1.5 m, with orientation
// errors of several degrees (see FIELD_NOTES.md). A calibration session places
// a pole carrying 5 sensors at regular, known spacing at each cell of a 5x5 grid
// of known base positions; each recording gives, per pole sensor, a stream of
// measured (distorted) poses whose true pose is known. This library
//   1. averages each pole sensor's stream robustly (AveragePoses),
//   2. fits models mapping a measured pose to a corrected pose
//      (FieldCorrection::Fit), scores every model by leave-one-position-out
//      cross-validation (all sensors of one pole position held out together,
//      so the score measures interpolation between poles, not noise fitting),
//      and keeps the best one unless the options name a model,
//   3. applies the fitted correction to any tracker sample
//      (FieldCorrection::Apply, 0.1-0.5 us per sample, see bench/field_calibration),
//   4. serialises it to deterministic JSON and draws a QA plot (SVG).
//
// Error model. Both position and orientation errors are fields over the
// measured position p_m:
//   corrected position    = p_m + d(p_m)
//   corrected orientation = exp(w(p_m)) * q_m
// where w is a rotation vector in the transmitter frame. The error rotation is
// thus assumed not to depend on the sensor's own orientation: the pole has one
// known orientation, so a calibration of this kind cannot observe that
// dependence.
//
// Models (FieldCorrectionOptions::model):
//   linear  the seed paper's baseline: the forward error (measured - true) on
//           the grid lattice (5x5 pole positions x 5 pole heights) is
//           interpolated trilinearly in true-space lattice coordinates and
//           inverted by a fixed-point iteration (the distortion's gradient is
//           far below 1, so it converges in a few steps). Needs the true
//           positions to form a complete regular lattice.
//   rbf     polyharmonic radial basis functions (cubic r^3 or linear r kernel)
//           with a linear polynomial and a smoothing term lambda on the
//           diagonal; lambda chosen by cross-validation, separately for the
//           position and the orientation field.
//   poly    a total-degree polynomial (degree 2..4, 35 coefficients at degree
//           4 as in Hagemeister et al. 2008) fitted by ridge-regularised least
//           squares; degree and ridge chosen by cross-validation, separately
//           for position and orientation.
//   auto    for the position field the family with the lowest cross-validated
//           position RMS, for the orientation field the one with the lowest
//           orientation RMS (the two fields are independent); when they differ
//           the result is a composite, named e.g. "rbf+poly". Reports rank
//           models by score = position_rms / 0.71 mm + orientation_rms /
//           0.15 deg, the error in units of the LIBERTY's specified accuracy.
//
// Extrapolation. The calibrated volume is the box (in the grid lattice's frame
// when the positions form a lattice, else axis-aligned) bounding the measured
// calibration positions. Samples outside it are flagged `extrapolated`. Up to
// `extrapolation_margin_m` outside, the model is evaluated as is; further out,
// the correction of the nearest point of the box grown by the margin is used,
// so the correction stays continuous and bounded instead of diverging.
#pragma once

#include <cmath>
#include <cstddef>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::field_calibration {

// ---------------------------------------------------------------------------
// Robust averaging of one pole sensor's recording.

struct AveragingOptions {
  // A sample is rejected when any position axis or rotation-vector axis lies
  // more than this many robust standard deviations (1.4826 * MAD) from the
  // median.
  double outlier_threshold = 4.0;
  // Floor of the robust position scale (the LIBERTY's ASCII output is
  // quantised, so the MAD of a still sensor can be ~0): 0.1 mm.
  double min_position_scale_m = 1e-4;
  // Floor of the robust orientation scale: 0.02 deg.
  double min_orientation_scale_rad = 0.02 * M_PI / 180.0;
  // Fraction trimmed from each end, per position axis, of the inliers before
  // averaging them (0 = plain mean of the inliers, < 0.5).
  double trim_fraction = 0.1;
  // Fail when fewer samples than this survive: a pole sensor whose recording
  // is mostly glitches should not silently calibrate the field.
  double min_inlier_fraction = 0.5;
  // Fail on recordings shorter than this.
  int min_samples = 3;
  Status Check() const;
};

struct AveragedPose {
  Rigid3 pose;                       // transmitter_from_sensor, averaged
  int num_samples = 0;               // samples given
  int num_rejected = 0;              // samples rejected as outliers
  double position_spread_m = 0.0;    // RMS distance of the inliers to the average
  double orientation_spread_rad = 0.0;  // RMS angle of the inliers to the average
};

// Position: per-axis median, MAD outlier rejection, trimmed mean of the
// inliers. Orientation: quaternions sign-aligned to the first sample, median of
// the rotation vectors relative to it, MAD rejection, then the Markley average
// (dominant eigenvector of sum q q^T, independent of quaternion signs). A
// sample rejected on position or orientation is rejected for both.
Result<AveragedPose> AveragePoses(const std::vector<Rigid3>& samples,
                                  const AveragingOptions& options = {});

// ---------------------------------------------------------------------------
// Fitting.

struct CalibrationPoint {
  std::string position;   // pole position id (all sensors of one placement)
  int sensor = 0;         // index along the pole, 0 = base
  Rigid3 true_pose;       // transmitter_from_sensor, known from the survey
  Rigid3 measured_pose;   // transmitter_from_sensor as the tracker reports it
};

struct FieldCorrectionOptions {
  // auto | linear | rbf | poly (see the header comment).
  std::string model = "auto";
  // RBF kernels tried by cross-validation: "cubic" (r^3) and/or "linear" (r).
  std::vector<std::string> rbf_kernels = {"cubic", "linear"};
  // RBF smoothing candidates (added to the kernel matrix diagonal; positions
  // are normalised so the calibrated box spans [-1, 1]).
  std::vector<double> rbf_smoothing = {0.0, 1e-4, 1e-3, 1e-2, 0.03, 0.1, 0.3, 1.0, 3.0};
  // Polynomial total degrees tried.
  std::vector<int> poly_degrees = {2, 3, 4};
  // Ridge candidates for the polynomial (penalty lambda * N * |c|^2 on the
  // non-constant coefficients, normalised coordinates).
  std::vector<double> poly_ridge = {0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2};
  // How far outside the calibrated box a model is still evaluated before its
  // correction is held at the grown box's boundary: 5 cm.
  double extrapolation_margin_m = 0.05;
  // Fixed-point iterations inverting the linear model's forward error.
  int linear_iterations = 6;
  // Apply the orientation field only when its leave-one-position-out RMS
  // beats the raw readings' RMS by more than the RMS estimate's own
  // uncertainty (two standard errors, 2 / sqrt(2 N) relative for N points);
  // otherwise the correction leaves orientations as measured ("<pos>+none").
  // Why: an orientation truth built from estimated yaws and mounts can carry
  // more error than the field itself; a correction must never be worse than raw.
  bool gate_orientation = true;
  Status Check() const;
};

// The cross-validation result of one model family.
struct ModelReport {
  std::string name;            // linear | rbf | poly | "<position>+<orientation>" (auto's composite)
  bool ok = false;             // false: the model could not be fitted
  std::string failure;         // why, when !ok
  std::string parameters;      // chosen hyper-parameters in words
  double lopo_position_rms_m = 0.0;
  double lopo_position_max_m = 0.0;
  double lopo_orientation_rms_rad = 0.0;
  double lopo_orientation_max_rad = 0.0;
  double score = 0.0;          // position_rms/0.71 mm + orientation_rms/0.15 deg
};

struct FitReport {
  int num_points = 0;
  int num_positions = 0;
  double raw_position_rms_m = 0.0;      // measured vs true
  double raw_orientation_rms_rad = 0.0;
  // linear, rbf, poly (in this order), then auto's composite if it made one.
  std::vector<ModelReport> models;
  std::string chosen;                   // name of the model kept
  // The orientation gate (FieldCorrectionOptions::gate_orientation) kept the
  // raw orientations: why, with the figures.
  bool orientation_gated = false;
  std::string orientation_gate;
  // Leave-one-position-out residuals of the chosen model, one per input point
  // in input order (corrected - true position; angle), for the QA plot.
  std::vector<Vec3> lopo_position_residual_m;
  std::vector<double> lopo_orientation_residual_rad;
  const ModelReport* Chosen() const;
};

struct CorrectedPose {
  Rigid3 pose;
  bool extrapolated = false;  // the measured position lies outside the calibrated volume
};

class FieldModel;  // internal

// A fitted correction. Cheap to copy (the fitted model is shared, immutable).
class FieldCorrection {
 public:
  FieldCorrection() = default;

  // Fits every model, cross-validates each, keeps the chosen one. `report` may
  // be null. Fails on too few points, non-finite values, or when the named
  // model cannot be fitted (e.g. "linear" without a complete lattice).
  static Result<FieldCorrection> Fit(const std::vector<CalibrationPoint>& points,
                                     const FieldCorrectionOptions& options,
                                     FitReport* report = nullptr);

  // Deterministic JSON: same fit, same bytes. Loading it back gives bit-identical
  // Apply results. `report`, when given, is embedded for the record.
  std::string ToJson(const FitReport* report = nullptr) const;
  // `source` names the file in error messages.
  static Result<FieldCorrection> FromJson(std::string_view json, const std::string& source);

  bool valid() const { return model_ != nullptr; }
  const std::string& model_name() const;

  // measured transmitter_from_sensor -> corrected transmitter_from_sensor.
  CorrectedPose Apply(const Rigid3& measured) const;
  // Whether a measured position lies inside the calibrated volume.
  bool Inside(const Vec3& measured_position) const;

 private:
  std::shared_ptr<const FieldModel> model_;
};

// ---------------------------------------------------------------------------
// QA plot.

// An SVG (top view: projected along the pole axis, one panel per pole height)
// of the raw error vectors (red) and the leave-one-position-out residuals of
// the chosen model (blue) at every calibration point, with a scale bar and the
// RMS figures in the title. `points` and `report` come from the same Fit().
std::string RenderQaSvg(const std::vector<CalibrationPoint>& points, const FitReport& report);

}  // namespace closecap::field_calibration
