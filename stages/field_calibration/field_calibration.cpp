// Robust averaging, fitting, model choice, serialisation and Apply.
#include "stages/field_calibration/field_calibration.h"

#include <Eigen/Eigenvalues>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include "stages/field_calibration/field_model.h"

namespace closecap::field_calibration {

namespace {

constexpr const char* kFormat = "closecap.field_correction";
constexpr int kVersion = 1;
constexpr double kPosUnit = 0.71e-3;
constexpr double kRotUnit = 0.15 * M_PI / 180.0;
constexpr double kRadToDeg = 180.0 / M_PI;

double Median(std::vector<double> v) {
  const size_t n = v.size();
  std::sort(v.begin(), v.end());
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Per-axis robust centre and scale (1.4826 * MAD, floored).
void RobustAxes(const std::vector<Vec3>& v, double floor, Vec3* med, Vec3* scale) {
  for (int a = 0; a < 3; ++a) {
    std::vector<double> x(v.size());
    for (size_t i = 0; i < v.size(); ++i) x[i] = v[i][a];
    (*med)[a] = Median(x);
    for (double& xi : x) xi = std::abs(xi - (*med)[a]);
    (*scale)[a] = std::max(1.4826 * Median(x), floor);
  }
}

double TrimmedMean(std::vector<double> v, double trim) {
  std::sort(v.begin(), v.end());
  const size_t cut = static_cast<size_t>(std::floor(trim * v.size()));
  double s = 0;
  size_t n = 0;
  for (size_t i = cut; i + cut < v.size(); ++i, ++n) s += v[i];
  return n ? s / n : Median(v);
}

bool FiniteRigid(const Rigid3& r) { return r.translation.allFinite() && r.rotation.coeffs().allFinite(); }

}  // namespace

// ---------------------------------------------------------------------------
// Options

Status AveragingOptions::Check() const {
  if (!(outlier_threshold >= 1.0))
    return InvalidArgument("averaging.outlier_threshold must be >= 1 (robust standard deviations)");
  if (!(min_position_scale_m > 0)) return InvalidArgument("averaging.min_position_scale_m must be > 0");
  if (!(min_orientation_scale_rad > 0)) return InvalidArgument("averaging.min_orientation_scale_rad must be > 0");
  if (!(trim_fraction >= 0 && trim_fraction < 0.5)) return InvalidArgument("averaging.trim_fraction must be in [0, 0.5)");
  if (!(min_inlier_fraction > 0 && min_inlier_fraction <= 1))
    return InvalidArgument("averaging.min_inlier_fraction must be in (0, 1]");
  if (min_samples < 1) return InvalidArgument("averaging.min_samples must be >= 1");
  return Status::Ok();
}

Status FieldCorrectionOptions::Check() const {
  if (model != "auto" && model != "linear" && model != "rbf" && model != "poly")
    return InvalidArgument("field calibration model '" + model + "' is not one of auto, linear, rbf, poly");
  if (rbf_kernels.empty()) return InvalidArgument("rbf_kernels must not be empty");
  for (const auto& k : rbf_kernels)
    if (k != "cubic" && k != "linear")
      return InvalidArgument("rbf kernel '" + k + "' is not one of cubic, linear");
  if (rbf_smoothing.empty()) return InvalidArgument("rbf_smoothing must hold at least one candidate");
  for (double s : rbf_smoothing)
    if (!(s >= 0 && std::isfinite(s))) return InvalidArgument("rbf_smoothing candidates must be finite and >= 0");
  if (poly_degrees.empty()) return InvalidArgument("poly_degrees must hold at least one candidate");
  for (int d : poly_degrees)
    if (d < 1 || d > 6) return InvalidArgument("poly_degrees must be in 1..6, got " + std::to_string(d));
  if (poly_ridge.empty()) return InvalidArgument("poly_ridge must hold at least one candidate");
  for (double r : poly_ridge)
    if (!(r >= 0 && std::isfinite(r))) return InvalidArgument("poly_ridge candidates must be finite and >= 0");
  if (!(extrapolation_margin_m >= 0 && std::isfinite(extrapolation_margin_m)))
    return InvalidArgument("extrapolation_margin_m must be finite and >= 0");
  if (linear_iterations < 0 || linear_iterations > 100)
    return InvalidArgument("linear_iterations must be in 0..100");
  return Status::Ok();
}

// ---------------------------------------------------------------------------
// Averaging

Quat MarkleyMean(const std::vector<Quat>& qs) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Zero();
  for (const Quat& qi : qs) {
    const Eigen::Vector4d q = qi.normalized().coeffs();
    M += q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> es(M);
  const Eigen::Vector4d c = es.eigenvectors().col(3);
  Quat q(c[3], c[0], c[1], c[2]);
  if (q.w() < 0) q.coeffs() = -q.coeffs();  // canonical sign: same bytes whatever the input signs
  return q;
}

Result<AveragedPose> AveragePoses(const std::vector<Rigid3>& samples, const AveragingOptions& o) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  const int n = static_cast<int>(samples.size());
  if (n < o.min_samples)
    return DataLoss("only " + std::to_string(n) + " samples, need at least " + std::to_string(o.min_samples));
  for (int i = 0; i < n; ++i)
    if (!FiniteRigid(samples[i]) || samples[i].rotation.norm() < 1e-9)
      return DataLoss("sample " + std::to_string(i) + " is not finite");

  std::vector<Vec3> pos(n), rv(n);
  const Quat q0 = samples[0].rotation.normalized();
  for (int i = 0; i < n; ++i) {
    pos[i] = samples[i].translation;
    rv[i] = LogRotation(samples[i].rotation.normalized() * q0.conjugate());
  }
  Vec3 pmed, pscale, rmed, rscale;
  RobustAxes(pos, o.min_position_scale_m, &pmed, &pscale);
  RobustAxes(rv, o.min_orientation_scale_rad, &rmed, &rscale);
  // Residuals relative to the median orientation, so the rejection does not
  // depend on which sample came first.
  const Quat qmed = ExpRotation(rmed) * q0;
  std::vector<Vec3> rr(n);
  for (int i = 0; i < n; ++i) rr[i] = LogRotation(samples[i].rotation.normalized() * qmed.conjugate());
  Vec3 rrmed, rrscale;
  RobustAxes(rr, o.min_orientation_scale_rad, &rrmed, &rrscale);

  std::vector<int> inliers;
  for (int i = 0; i < n; ++i) {
    const bool pos_ok = (((pos[i] - pmed).cwiseAbs()).array() <= o.outlier_threshold * pscale.array()).all();
    const bool rot_ok = (((rr[i] - rrmed).cwiseAbs()).array() <= o.outlier_threshold * rrscale.array()).all();
    if (pos_ok && rot_ok) inliers.push_back(i);
  }
  const int need = std::max(o.min_samples, static_cast<int>(std::ceil(o.min_inlier_fraction * n)));
  if (static_cast<int>(inliers.size()) < need)
    return DataLoss(std::to_string(n - static_cast<int>(inliers.size())) + " of " + std::to_string(n) +
                    " samples are outliers; at least " + std::to_string(need) + " inliers are needed");

  AveragedPose out;
  out.num_samples = n;
  out.num_rejected = n - static_cast<int>(inliers.size());
  Vec3 p;
  for (int a = 0; a < 3; ++a) {
    std::vector<double> x;
    for (int i : inliers) x.push_back(pos[i][a]);
    p[a] = TrimmedMean(std::move(x), o.trim_fraction);
  }
  std::vector<Quat> qs;
  for (int i : inliers) qs.push_back(samples[i].rotation);
  out.pose = Rigid3(MarkleyMean(qs), p);
  double sp = 0, sr = 0;
  for (int i : inliers) {
    sp += (pos[i] - p).squaredNorm();
    const double a = RotationErrorDeg(samples[i].rotation, out.pose.rotation) / kRadToDeg;
    sr += a * a;
  }
  out.position_spread_m = std::sqrt(sp / inliers.size());
  out.orientation_spread_rad = std::sqrt(sr / inliers.size());
  return out;
}

// ---------------------------------------------------------------------------
// Fit

const ModelReport* FitReport::Chosen() const {
  for (const auto& m : models)
    if (m.name == chosen) return &m;
  return nullptr;
}

const std::string& FieldCorrection::model_name() const {
  static const std::string none;
  return model_ ? model_->Name() : none;
}

namespace {

nlohmann::json ModelDoc(const FieldModel& m) {
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["model"] = m.Kind();
  j["volume"] = m.volume.ToJson();
  j["params"] = m.ParamsJson();
  return j;
}

nlohmann::json ReportJson(const FitReport& r) {
  nlohmann::json j;
  j["num_points"] = r.num_points;
  j["num_positions"] = r.num_positions;
  j["raw_position_rms_mm"] = r.raw_position_rms_m * 1e3;
  j["raw_orientation_rms_deg"] = r.raw_orientation_rms_rad * kRadToDeg;
  j["chosen"] = r.chosen;
  if (!r.orientation_gate.empty()) j["orientation_gate"] = r.orientation_gate;
  nlohmann::json models = nlohmann::json::array();
  for (const auto& m : r.models) {
    nlohmann::json e;
    e["name"] = m.name;
    e["ok"] = m.ok;
    if (!m.ok) {
      e["failure"] = m.failure;
    } else {
      e["parameters"] = m.parameters;
      e["lopo_position_rms_mm"] = m.lopo_position_rms_m * 1e3;
      e["lopo_position_max_mm"] = m.lopo_position_max_m * 1e3;
      e["lopo_orientation_rms_deg"] = m.lopo_orientation_rms_rad * kRadToDeg;
      e["lopo_orientation_max_deg"] = m.lopo_orientation_max_rad * kRadToDeg;
      e["score"] = m.score;
    }
    models.push_back(e);
  }
  j["models"] = models;
  return j;
}

}  // namespace

Result<FieldCorrection> FieldCorrection::Fit(const std::vector<CalibrationPoint>& points,
                                             const FieldCorrectionOptions& o, FitReport* report_out) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  const int N = static_cast<int>(points.size());
  Targets t;
  std::map<std::string, int> group_of;
  for (int i = 0; i < N; ++i) {
    const auto& pt = points[i];
    if (!FiniteRigid(pt.true_pose) || !FiniteRigid(pt.measured_pose))
      return InvalidArgument("calibration point " + std::to_string(i) + " (position '" + pt.position +
                             "', sensor " + std::to_string(pt.sensor) + ") is not finite");
    auto [it, inserted] = group_of.emplace(pt.position, t.num_groups);
    if (inserted) ++t.num_groups;
    t.group.push_back(it->second);
    t.p.push_back(pt.measured_pose.translation);
    t.dp.push_back(pt.true_pose.translation - pt.measured_pose.translation);
    t.w.push_back(LogRotation(pt.true_pose.rotation.normalized() * pt.measured_pose.rotation.normalized().conjugate()));
  }
  if (t.num_groups < 3)
    return InvalidArgument("field calibration needs at least 3 pole positions, got " +
                           std::to_string(t.num_groups));

  FitReport report;
  report.num_points = N;
  report.num_positions = t.num_groups;
  {
    const std::vector<Vec3> zero(N, Vec3::Zero());
    const ErrorStats raw = Errors(t, zero, zero);
    report.raw_position_rms_m = raw.pos_rms;
    report.raw_orientation_rms_rad = raw.rot_rms;
  }

  Result<Lattice> lattice = InferLattice(points, t);
  Volume vol;
  vol.margin_m = o.extrapolation_margin_m;
  if (lattice.ok()) {
    // Box axes along the grid: pole axis as z, first grid direction as x.
    const Vec3 e3 = lattice->A.col(2).normalized();
    const Vec3 a1 = lattice->A.col(0);
    const Vec3 e1 = (a1 - a1.dot(e3) * e3).normalized();
    const Vec3 e2 = e3.cross(e1);
    vol.frame_from_world.row(0) = e1.transpose();
    vol.frame_from_world.row(1) = e2.transpose();
    vol.frame_from_world.row(2) = e3.transpose();
    vol.origin = lattice->origin;
  }
  vol.lo = Vec3::Constant(1e300);
  vol.hi = Vec3::Constant(-1e300);
  for (const Vec3& p : t.p) {
    vol.lo = vol.lo.cwiseMin(vol.ToFrame(p));
    vol.hi = vol.hi.cwiseMax(vol.ToFrame(p));
  }

  const char* names[3] = {"linear", "rbf", "poly"};
  std::map<std::string, FamilyFit> fits;
  for (const char* name : names) {
    ModelReport mr;
    mr.name = name;
    Result<FamilyFit> f = FailedPrecondition("not run");
    if (mr.name == "linear")
      f = lattice.ok() ? FitLinearFamily(t, *lattice, o) : Result<FamilyFit>(lattice.status());
    else if (mr.name == "rbf")
      f = FitRbfFamily(t, vol, o);
    else
      f = FitPolyFamily(t, vol, o);
    if (!f.ok()) {
      mr.failure = f.status().message();
    } else {
      const ErrorStats e = Errors(t, f->cv.dp, f->cv.w);
      mr.ok = true;
      mr.parameters = f->description;
      mr.lopo_position_rms_m = e.pos_rms;
      mr.lopo_position_max_m = e.pos_max;
      mr.lopo_orientation_rms_rad = e.rot_rms;
      mr.lopo_orientation_max_rad = e.rot_max;
      mr.score = e.pos_rms / kPosUnit + e.rot_rms / kRotUnit;
      fits.emplace(mr.name, std::move(f).value());
    }
    report.models.push_back(mr);
  }

  std::string kind;
  const FamilyFit* chosen = nullptr;
  FamilyFit composite;
  if (o.model == "auto") {
    // Position and orientation are independent fields: take each from the
    // family that cross-validates best for it.
    const ModelReport *best_pos = nullptr, *best_rot = nullptr;
    for (const auto& m : report.models) {
      if (!m.ok) continue;
      if (!best_pos || m.lopo_position_rms_m < best_pos->lopo_position_rms_m) best_pos = &m;
      if (!best_rot || m.lopo_orientation_rms_rad < best_rot->lopo_orientation_rms_rad) best_rot = &m;
    }
    if (!best_pos) return FailedPrecondition("no field correction model could be fitted");
    if (best_pos == best_rot) {
      report.chosen = best_pos->name;
    } else {
      const FamilyFit& fp = fits.at(best_pos->name);
      const FamilyFit& fr = fits.at(best_rot->name);
      composite.cv.dp = fp.cv.dp;
      composite.cv.w = fr.cv.w;
      composite.params["position"] = {{"model", best_pos->name}, {"params", fp.params}};
      composite.params["orientation"] = {{"model", best_rot->name}, {"params", fr.params}};
      composite.description = "position: " + best_pos->name + ", " + fp.description + "; orientation: " +
                              best_rot->name + ", " + fr.description;
      ModelReport mr;
      mr.name = best_pos->name + "+" + best_rot->name;
      mr.ok = true;
      mr.parameters = composite.description;
      mr.lopo_position_rms_m = best_pos->lopo_position_rms_m;
      mr.lopo_position_max_m = best_pos->lopo_position_max_m;
      mr.lopo_orientation_rms_rad = best_rot->lopo_orientation_rms_rad;
      mr.lopo_orientation_max_rad = best_rot->lopo_orientation_max_rad;
      mr.score = mr.lopo_position_rms_m / kPosUnit + mr.lopo_orientation_rms_rad / kRotUnit;
      report.chosen = mr.name;
      report.models.push_back(mr);
      chosen = &composite;
      kind = "composite";
    }
  } else {
    report.chosen = o.model;
    for (const auto& m : report.models)
      if (m.name == o.model && !m.ok)
        return FailedPrecondition("field correction model '" + o.model + "' cannot be fitted: " + m.failure);
  }
  if (!chosen) {
    chosen = &fits.at(report.chosen);
    kind = report.chosen;
  }
  FamilyFit gated;
  if (o.gate_orientation) {
    const ModelReport* cm = report.Chosen();
    const double margin = 2.0 / std::sqrt(2.0 * N);
    const double limit = report.raw_orientation_rms_rad * (1.0 - margin);
    char why[256];
    std::snprintf(why, sizeof(why), "orientation field %s: cross-validated %.3f deg vs raw %.3f deg (needs < %.3f deg)",
                  cm->lopo_orientation_rms_rad < limit ? "applied" : "not applied",
                  cm->lopo_orientation_rms_rad * kRadToDeg, report.raw_orientation_rms_rad * kRadToDeg,
                  limit * kRadToDeg);
    report.orientation_gate = why;
    if (!(cm->lopo_orientation_rms_rad < limit)) {
      report.orientation_gated = true;
      const std::string pos_name = kind == "composite" ? chosen->params["position"]["model"].get<std::string>() : kind;
      gated.params["position"] = kind == "composite" ? chosen->params["position"]
                                                     : nlohmann::json{{"model", kind}, {"params", chosen->params}};
      gated.params["orientation"] = {{"model", "none"}, {"params", nlohmann::json::object()}};
      gated.cv.dp = chosen->cv.dp;
      gated.cv.w.assign(N, Vec3::Zero());
      gated.description = chosen->description + "; orientation: none (gated)";
      ModelReport mr = *cm;
      mr.name = pos_name + "+none";
      mr.parameters = gated.description;
      const ErrorStats raw = Errors(t, std::vector<Vec3>(N, Vec3::Zero()), std::vector<Vec3>(N, Vec3::Zero()));
      mr.lopo_orientation_rms_rad = raw.rot_rms;
      mr.lopo_orientation_max_rad = raw.rot_max;
      mr.score = mr.lopo_position_rms_m / kPosUnit + mr.lopo_orientation_rms_rad / kRotUnit;
      report.chosen = mr.name;
      report.models.push_back(mr);
      chosen = &gated;
      kind = "composite";
    }
  }
  for (int i = 0; i < N; ++i) {
    report.lopo_position_residual_m.push_back(chosen->cv.dp[i] - t.dp[i]);
    report.lopo_orientation_residual_rad.push_back(
        2.0 * std::asin(std::min(1.0, (ExpRotation(chosen->cv.w[i]) * ExpRotation(t.w[i]).conjugate()).vec().norm())));
  }

  FieldCorrection fc;
  CLOSECAP_ASSIGN_OR_RETURN(fc.model_, ModelFromJson(kind, chosen->params, vol, "fitted correction"));
  if (report_out) *report_out = std::move(report);
  return fc;
}

// ---------------------------------------------------------------------------
// Serialisation

std::string FieldCorrection::ToJson(const FitReport* report) const {
  if (!model_) return "{}\n";
  nlohmann::json j = ModelDoc(*model_);
  if (report) j["report"] = ReportJson(*report);
  return j.dump(1) + "\n";
}

Result<FieldCorrection> FieldCorrection::FromJson(std::string_view text, const std::string& source) {
  nlohmann::json j = nlohmann::json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return DataLoss(source + ": not valid JSON");
  if (!j.is_object() || j.value("format", "") != kFormat)
    return DataLoss(source + ": not a field correction (expected \"format\": \"" + kFormat + "\")");
  if (!j.contains("version") || !j["version"].is_number_integer() || j["version"].get<int>() != kVersion)
    return DataLoss(source + ": unsupported field correction version (expected " + std::to_string(kVersion) + ")");
  if (!j.contains("model") || !j["model"].is_string()) return DataLoss(source + ": missing 'model'");
  if (!j.contains("volume")) return DataLoss(source + ": missing 'volume'");
  if (!j.contains("params")) return DataLoss(source + ": missing 'params'");
  CLOSECAP_ASSIGN_OR_RETURN(Volume vol, Volume::FromJson(j["volume"], source));
  FieldCorrection fc;
  CLOSECAP_ASSIGN_OR_RETURN(fc.model_, ModelFromJson(j["model"].get<std::string>(), j["params"], vol, source));
  return fc;
}

// ---------------------------------------------------------------------------
// Apply

bool FieldCorrection::Inside(const Vec3& p) const { return model_ && model_->volume.Inside(p); }

CorrectedPose FieldCorrection::Apply(const Rigid3& measured) const {
  CorrectedPose out;
  if (!model_) {  // no correction: pass through, flagged as uncalibrated
    out.pose = measured;
    out.extrapolated = true;
    return out;
  }
  const FieldModel& f = *model_;
  out.extrapolated = !f.volume.Inside(measured.translation);
  const Vec3 pe = out.extrapolated ? f.volume.ClampGrown(measured.translation) : measured.translation;
  Vec3 dp, w;
  f.Eval(pe, &dp, &w);
  out.pose.translation = measured.translation + dp;
  out.pose.rotation = (ExpRotation(w) * measured.rotation).normalized();
  return out;
}

}  // namespace closecap::field_calibration
