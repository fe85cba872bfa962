// Internal to closecap_field_calibration: the fitted field models.
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "stages/field_calibration/field_calibration.h"

namespace closecap::field_calibration {

// Rotation vector <-> unit quaternion (exact for any angle below pi).
Quat ExpRotation(const Vec3& w);
Vec3 LogRotation(const Quat& q);
// Markley et al. 2007: the mean rotation is the dominant eigenvector of sum q q^T
// (independent of the quaternions' signs); returned with w >= 0, so the same
// rotations give the same bytes.
Quat MarkleyMean(const std::vector<Quat>& q);

// The calibrated volume: an orthonormal frame (rows of `frame_from_world`,
// origin `origin`) and the box [lo, hi] in it, in metres.
struct Volume {
  Vec3 origin = Vec3::Zero();
  Mat3 frame_from_world = Mat3::Identity();
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();
  double margin_m = 0.0;

  Vec3 ToFrame(const Vec3& p) const { return frame_from_world * (p - origin); }
  bool Inside(const Vec3& p) const;
  // Nearest point of the box grown by the margin (p itself when inside it).
  Vec3 ClampGrown(const Vec3& p) const;
  nlohmann::json ToJson() const;
  static Result<Volume> FromJson(const nlohmann::json& j, const std::string& where);
};

// A correction field over the measured position: corrected position p + dp,
// corrected orientation exp(w) * q.
class FieldModel {
 public:
  virtual ~FieldModel() = default;
  // linear | rbf | poly, or "<position model>+<orientation model>" for a composite.
  virtual const std::string& Name() const = 0;
  // The "model" key of the serialised document.
  virtual std::string Kind() const { return Name(); }
  virtual void Eval(const Vec3& p, Vec3* dp, Vec3* w) const = 0;
  virtual nlohmann::json ParamsJson() const = 0;
  Volume volume;
};

// Builds a model from its serialised parameters (the only way a model is
// made, after fitting too, so loaded and fitted models are bit-identical).
Result<std::shared_ptr<const FieldModel>> ModelFromJson(const std::string& name,
                                                        const nlohmann::json& params,
                                                        const Volume& volume,
                                                        const std::string& where);

// Direct constructors used while cross-validating.
std::shared_ptr<FieldModel> MakeLinearModel(const Vec3& origin, const Mat3& A, std::array<int, 3> dims,
                                            std::vector<double> node_error, int iterations);
std::vector<std::array<int, 3>> PolyMonomials(int degree);

// ---------------------------------------------------------------------------
// Fitting helpers shared by the model families.

// Per-point fitting targets: dp = p_true - p_meas, w = log(q_true * q_meas^-1).
struct Targets {
  std::vector<Vec3> p;   // measured positions
  std::vector<Vec3> dp;
  std::vector<Vec3> w;
  std::vector<int> group;  // pole position index of each point
  int num_groups = 0;
};

// A regular lattice p = origin + A * (u, v, k) through the true positions.
struct Lattice {
  Vec3 origin = Vec3::Zero();
  Mat3 A = Mat3::Identity();  // columns: grid step along u, along v, pole step
  std::array<int, 3> dims{0, 0, 0};
  std::vector<int> node_of_point;  // u + nu * (v + nv * k)
  std::vector<int> point_of_node;
};
Result<Lattice> InferLattice(const std::vector<CalibrationPoint>& points, const Targets& targets);

// Held-out predictions of one family for one hyper-parameter setting.
struct CvPrediction {
  std::vector<Vec3> dp, w;  // per point, predicted while its position was held out
};

// Each family: cross-validates its candidates, picks its hyper-parameters and
// fits on all points. Returns the params JSON (for ModelFromJson), the
// report's parameter text and the held-out predictions of the chosen setting.
struct FamilyFit {
  nlohmann::json params;
  std::string description;
  CvPrediction cv;
};
Result<FamilyFit> FitLinearFamily(const Targets& t, const Lattice& lattice,
                                  const FieldCorrectionOptions& o);
Result<FamilyFit> FitRbfFamily(const Targets& t, const Volume& volume,
                               const FieldCorrectionOptions& o);
Result<FamilyFit> FitPolyFamily(const Targets& t, const Volume& volume,
                                const FieldCorrectionOptions& o);

// RMS position and orientation errors of corrections (dp_hat, w_hat) against
// the targets, over the points where mask is true (all when empty).
struct ErrorStats {
  double pos_rms = 0, pos_max = 0, rot_rms = 0, rot_max = 0;
};
ErrorStats Errors(const Targets& t, const std::vector<Vec3>& dp_hat,
                  const std::vector<Vec3>& w_hat);

}  // namespace closecap::field_calibration
