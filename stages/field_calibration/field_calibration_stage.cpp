// Stage field_calibration (session scope): the pole recordings of a session's
// 5x5 grid -> a field-distortion correction that later stages apply to every
// tracker sample, plus a QA plot and the leave-one-position-out figures.
//
// Truth at each pole placement, two ways (docs/config.md, field_calibration):
//   - floor-frame survey (`transmitter` + `grid`, what an operator knows): the
//     nominal grid point of each placement and the tape survey of the
//     transmitter in the floor frame; the pole's yaw per placement and each
//     sensor's mount are estimated from the readings (pole_survey.h says what
//     the data can pin);
//   - transmitter-frame survey (base_m and yaw_deg per placement, a measured
//     pole_sensor_rotation): sensor k sits at
//       base_m + k * pole_spacing_m * pole_direction      (transmitter frame)
//     with rotation Rot(pole_direction, yaw_deg) * pole_sensor_rotation.
#include <cmath>

#include "pipeline/fs.h"
#include "pipeline/stage.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/field_calibration/pole_survey.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::field_calibration {
namespace {

constexpr double kDeg = M_PI / 180.0;

Quat QuatFromZyxDeg(const std::array<double, 3>& zyx) {
  return Quat(Eigen::AngleAxisd(zyx[0] * kDeg, Vec3::UnitZ()) * Eigen::AngleAxisd(zyx[1] * kDeg, Vec3::UnitY()) *
              Eigen::AngleAxisd(zyx[2] * kDeg, Vec3::UnitX()));
}

Vec3 RotationVectorDeg(const Quat& q) {
  const Eigen::AngleAxisd aa(q.normalized());
  return aa.axis() * (aa.angle() / kDeg);
}

class FieldCalibrationStage : public Stage {
 public:
  std::string Name() const override { return "field_calibration"; }
  int Version() const override { return 2; }
  Scope GetScope() const override { return Scope::kSession; }
  bool AppliesTo(const StageContext& ctx) const override { return ctx.session->field_calibration.has_value(); }
  std::vector<std::string> Outputs() const override { return {"correction.json", "qa.svg", "qa.json"}; }
  nlohmann::json DefaultOptions() const override {
    FieldCorrectionOptions f;
    AveragingOptions a;
    return {{"model", f.model}, {"extrapolation_margin_m", f.extrapolation_margin_m},
            {"outlier_threshold", a.outlier_threshold}, {"latency_ms", 3.5}};
  }
  static void FromJson(const nlohmann::json& o, FieldCorrectionOptions* f, AveragingOptions* a) {
    f->model = o.at("model");
    f->extrapolation_margin_m = o.at("extrapolation_margin_m");
    a->outlier_threshold = o.at("outlier_threshold");
  }
  Status CheckOptions(const nlohmann::json& o) const override {
    FieldCorrectionOptions f;
    AveragingOptions a;
    FromJson(o, &f, &a);
    CLOSECAP_RETURN_IF_ERROR(f.Check());
    return a.Check();
  }
  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    std::vector<std::string> raw{"session.yaml"};
    for (const auto& p : ctx.session->field_calibration->positions) {
      raw.push_back("liberty/" + p.recording + ".txt");
      raw.push_back("liberty/" + p.recording + ".idx");
    }
    return raw;
  }

  // Floor-frame survey -> calibration points with estimated yaws and mounts.
  static Result<std::vector<CalibrationPoint>> EstimateFromSurvey(const FieldCalibrationConfig& fc,
                                                                  const std::vector<PolePlacement>& placements,
                                                                  nlohmann::json* out, const std::string& where) {
    const TransmitterSurvey& tx = *fc.transmitter;
    PoleSurveyOptions so;
    so.world_from_transmitter =
        Rigid3(QuatFromZyxDeg(tx.rotation_zyx_deg), Vec3(tx.position_m[0], tx.position_m[1], tx.position_m[2]));
    so.pole_spacing_m = fc.pole_spacing_m;
    const auto& r = fc.pole_sensor_rotation_world;
    so.sensor_rotation_world = Quat(r[0], r[1], r[2], r[3]).normalized();
    so.yaw_free = fc.yaw_free;
    so.yaw_keyed_sigma_rad = fc.yaw_keyed_sigma_deg * kDeg;
    auto est = EstimatePoleSurvey(placements, so);
    if (!est.ok()) return est.status().WithContext(where);
    nlohmann::json yaws = nlohmann::json::array(), mounts = nlohmann::json::array();
    for (double y : est->yaw_rad) yaws.push_back(y / kDeg);
    for (size_t k = 0; k < est->mount.size(); ++k) {
      const Vec3 v = RotationVectorDeg(est->mount[k]);
      mounts.push_back({{"station", fc.pole_stations[k]}, {"tilt_deg", v.norm()},
                        {"rotation_vector_deg", {v.x(), v.y(), v.z()}}});
    }
    *out = {{"mode", fc.yaw_free ? "yaw free" : "yaw keyed"},
            {"yaw_deg", yaws},
            {"mounts", mounts},
            {"residual_rms_deg", est->residual_rms_rad / kDeg},
            {"note", "yaws and mounts estimated from the raw readings (pole_survey.h); the corrected frame is the "
                     "surveyed transmitter frame"}};
    return est->points;
  }

  Status Run(const StageContext& ctx) const override {
    const FieldCalibrationConfig& fc = *ctx.session->field_calibration;
    const std::string where = "session " + ctx.session->id + ", field_calibration";
    FieldCorrectionOptions fopt;
    AveragingOptions aopt;
    FromJson(ctx.options, &fopt, &aopt);
    if (!fc.model.empty()) fopt.model = fc.model;
    if (fc.pole_stations.empty()) return InvalidArgument(where + ": no pole_stations");
    Vec3 dir(fc.pole_direction[0], fc.pole_direction[1], fc.pole_direction[2]);
    if (dir.norm() < 1e-9) return InvalidArgument(where + ": pole_direction is zero");
    dir.normalize();
    Quat rot0(fc.pole_sensor_rotation[0], fc.pole_sensor_rotation[1], fc.pole_sensor_rotation[2],
              fc.pole_sensor_rotation[3]);
    rot0.normalize();
    tracker::ImportOptions iopt;
    iopt.latency_ms = ctx.options.at("latency_ms");

    std::vector<CalibrationPoint> points;
    std::vector<PolePlacement> survey_placements;
    nlohmann::json placements = nlohmann::json::array();
    for (const auto& p : fc.positions) {
      if (ctx.Cancelled()) return Interrupted("cancelled");
      const std::string pw = where + ", recording " + p.recording;
      if (!fc.transmitter && !p.base_m)
        return InvalidArgument(pw + ": the position needs base_m (surveyed base sensor position) or the session "
                                    "needs a floor-frame survey (field_calibration.transmitter and grid)");
      std::vector<tracker::TrackerSample> samples;
      tracker::ImportReport rep;
      CLOSECAP_RETURN_IF_ERROR(
          tracker::ImportRecording(ctx.session->path, p.recording, iopt, &samples, &rep).WithContext(pw));
      for (const auto& w : rep.warnings) ctx.Warn(pw + ": " + w);
      PolePlacement placement;
      placement.recording = p.recording;
      placement.base_world = Vec3(fc.grid.origin_m[0] + p.col * fc.grid.spacing_m,
                                  fc.grid.origin_m[1] + p.row * fc.grid.spacing_m, fc.grid.base_height_m);
      nlohmann::json sensors = nlohmann::json::array();
      for (size_t k = 0; k < fc.pole_stations.size(); ++k) {
        int st = fc.pole_stations[k];
        std::vector<Rigid3> poses;
        for (const auto& s : samples)
          if (s.station == st) poses.push_back(Rigid3(s.orientation, s.position_m));
        auto avg = AveragePoses(poses, aopt);
        if (!avg.ok()) return avg.status().WithContext(pw + ", station " + std::to_string(st));
        placement.measured.push_back(avg->pose);
        sensors.push_back({{"station", st}, {"samples", avg->num_samples}, {"rejected", avg->num_rejected},
                           {"spread_mm", avg->position_spread_m * 1e3}});
      }
      placements.push_back({{"recording", p.recording}, {"cell", {p.row, p.col}}, {"bad_records", rep.bad_records},
                            {"gaps", rep.gaps}, {"sensors", sensors}});
      survey_placements.push_back(std::move(placement));
    }
    nlohmann::json survey_j;
    if (fc.transmitter) {
      CLOSECAP_ASSIGN_OR_RETURN(points, EstimateFromSurvey(fc, survey_placements, &survey_j, where));
      for (size_t j = 0; j < survey_placements.size(); ++j) placements[j]["yaw_deg"] = survey_j["yaw_deg"][j];
    } else {
      // Transmitter-frame survey: each placement's truth as measured.
      for (size_t j = 0; j < fc.positions.size(); ++j) {
        const auto& p = fc.positions[j];
        const Vec3 base((*p.base_m)[0], (*p.base_m)[1], (*p.base_m)[2]);
        const Quat rot = Quat(Eigen::AngleAxisd(p.yaw_deg * M_PI / 180.0, dir)) * rot0;
        for (size_t k = 0; k < survey_placements[j].measured.size(); ++k) {
          CalibrationPoint cp;
          cp.position = p.recording;
          cp.sensor = static_cast<int>(k);
          cp.true_pose = Rigid3(rot, base + dir * (fc.pole_spacing_m * static_cast<double>(k)));
          cp.measured_pose = survey_placements[j].measured[k];
          points.push_back(cp);
        }
      }
    }
    FitReport report;
    auto corr = FieldCorrection::Fit(points, fopt, &report);
    if (!corr.ok()) return corr.status().WithContext(where);
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "correction.json", corr->ToJson(&report)));
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "qa.svg", RenderQaSvg(points, report)));
    nlohmann::json models = nlohmann::json::array();
    for (const auto& m : report.models)
      models.push_back({{"name", m.name}, {"ok", m.ok}, {"failure", m.failure}, {"parameters", m.parameters},
                        {"lopo_position_rms_mm", m.lopo_position_rms_m * 1e3},
                        {"lopo_orientation_rms_deg", m.lopo_orientation_rms_rad * 180.0 / M_PI}});
    nlohmann::json qa = {{"points", report.num_points},
                         {"positions", report.num_positions},
                         {"raw_position_rms_mm", report.raw_position_rms_m * 1e3},
                         {"raw_orientation_rms_deg", report.raw_orientation_rms_rad * 180.0 / M_PI},
                         {"chosen", report.chosen},
                         {"orientation_gate", report.orientation_gate},
                         {"orientation_corrected", !report.orientation_gated},
                         {"survey", fc.transmitter ? survey_j : nlohmann::json(nullptr)},
                         {"models", models},
                         {"placements", placements}};
    return WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(FieldCalibrationStage);

}  // namespace
}  // namespace closecap::field_calibration
