// Stage field_calibration (session scope): the pole recordings of a session's
// 5x5 grid -> a field-distortion correction that later stages apply to every
// tracker sample, plus a QA plot and the leave-one-position-out figures.
//
// Truth at each pole placement: sensor k (base first) sits at
//   base_m + k * pole_spacing_m * pole_direction          (transmitter frame)
// with rotation Rot(pole_direction, yaw_deg) * pole_sensor_rotation, all from
// the session config (the lab's survey of the grid and the pole).
#include <cmath>

#include "pipeline/fs.h"
#include "pipeline/stage.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::field_calibration {
namespace {

class FieldCalibrationStage : public Stage {
 public:
  std::string Name() const override { return "field_calibration"; }
  int Version() const override { return 1; }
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
    nlohmann::json placements = nlohmann::json::array();
    for (const auto& p : fc.positions) {
      if (ctx.Cancelled()) return Interrupted("cancelled");
      const std::string pw = where + ", recording " + p.recording;
      if (!p.base_m) return InvalidArgument(pw + ": the position needs base_m (surveyed base sensor position)");
      std::vector<tracker::TrackerSample> samples;
      tracker::ImportReport rep;
      CLOSECAP_RETURN_IF_ERROR(
          tracker::ImportRecording(ctx.session->path, p.recording, iopt, &samples, &rep).WithContext(pw));
      for (const auto& w : rep.warnings) ctx.Warn(pw + ": " + w);
      Vec3 base((*p.base_m)[0], (*p.base_m)[1], (*p.base_m)[2]);
      Quat rot = Quat(Eigen::AngleAxisd(p.yaw_deg * M_PI / 180.0, dir)) * rot0;
      nlohmann::json sensors = nlohmann::json::array();
      for (size_t k = 0; k < fc.pole_stations.size(); ++k) {
        int st = fc.pole_stations[k];
        std::vector<Rigid3> poses;
        for (const auto& s : samples)
          if (s.station == st) poses.push_back(Rigid3(s.orientation, s.position_m));
        auto avg = AveragePoses(poses, aopt);
        if (!avg.ok()) return avg.status().WithContext(pw + ", station " + std::to_string(st));
        CalibrationPoint cp;
        cp.position = p.recording;
        cp.sensor = static_cast<int>(k);
        cp.true_pose = Rigid3(rot, base + dir * (fc.pole_spacing_m * static_cast<double>(k)));
        cp.measured_pose = avg->pose;
        points.push_back(cp);
        sensors.push_back({{"station", st}, {"samples", avg->num_samples}, {"rejected", avg->num_rejected},
                           {"spread_mm", avg->position_spread_m * 1e3}});
      }
      placements.push_back({{"recording", p.recording}, {"cell", {p.row, p.col}}, {"bad_records", rep.bad_records},
                            {"gaps", rep.gaps}, {"sensors", sensors}});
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
                         {"models", models},
                         {"placements", placements}};
    return WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(FieldCalibrationStage);

}  // namespace
}  // namespace closecap::field_calibration
