// closecap field-calibrate / field-correct.
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/field_calibration/field_calibration_csv.h"

namespace closecap {
namespace {

namespace fc = field_calibration;

[[noreturn]] void Fail(const std::string& command, const Status& st) {
  std::cerr << "closecap " << command << ": " << st.message() << "\n";
  ExitWith(st.code() == StatusCode::kInvalidArgument ? 2 : 1);
}

struct CalibrateArgs {
  std::string input, output, svg, units = "m";
  fc::FieldCorrectionOptions options;
  fc::AveragingOptions averaging;
};

void RunCalibrate(const CalibrateArgs& a) {
  const char* cmd = "field-calibrate";
  Status st = a.options.Check();
  if (!st.ok()) Fail(cmd, st);
  st = a.averaging.Check();
  if (!st.ok()) Fail(cmd, st);
  auto scale = fc::MetresPerUnit(a.units);
  if (!scale.ok()) Fail(cmd, scale.status());
  auto csv = fc::ReadCalibrationCsv(a.input, *scale, a.averaging);
  if (!csv.ok()) Fail(cmd, csv.status());
  fc::FitReport report;
  auto fit = fc::FieldCorrection::Fit(csv->points, a.options, &report);
  if (!fit.ok()) Fail(cmd, fit.status().WithContext(a.input));

  std::printf("%d calibration points at %d pole positions (%d rows, %d samples rejected as outliers)\n",
              report.num_points, report.num_positions, csv->num_rows, csv->num_rejected);
  std::printf("raw error RMS: %.3f mm, %.3f deg\n", report.raw_position_rms_m * 1e3,
              report.raw_orientation_rms_rad * 180 / M_PI);
  std::printf("leave-one-position-out RMS per model:\n");
  for (const auto& m : report.models) {
    if (m.ok)
      std::printf("  %-9s %8.3f mm %7.3f deg  score %7.2f  (%s)%s\n", m.name.c_str(), m.lopo_position_rms_m * 1e3,
                  m.lopo_orientation_rms_rad * 180 / M_PI, m.score, m.parameters.c_str(),
                  m.name == report.chosen ? "  <- chosen" : "");
    else
      std::printf("  %-9s not fitted: %s\n", m.name.c_str(), m.failure.c_str());
  }
  st = WriteFileAtomic(a.output, fit->ToJson(&report));
  if (!st.ok()) Fail(cmd, st);
  std::printf("wrote %s\n", a.output.c_str());
  if (!a.svg.empty()) {
    st = WriteFileAtomic(a.svg, fc::RenderQaSvg(csv->points, report));
    if (!st.ok()) Fail(cmd, st);
    std::printf("wrote %s\n", a.svg.c_str());
  }
}

void AddFieldCalibrateCommand(CLI::App& app) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* c = app.add_subcommand(
      "field-calibrate",
      "Fit the magnetic field distortion correction from pole recordings (CSV, one row per averaged pole "
      "sensor: position,sensor,true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz,meas_x,...,meas_qz; "
      "repeated position+sensor rows are averaged robustly)");
  c->add_option("input", args->input, "calibration CSV")->required();
  c->add_option("-o,--output", args->output, "correction JSON to write")->required();
  c->add_option("--svg", args->svg, "QA plot (SVG) to write");
  c->add_option("--model", args->options.model, "auto|linear|rbf|poly (default auto)");
  c->add_option("--units", args->units, "position units of the CSV: m|cm|mm|in (default m)");
  c->add_option("--margin", args->options.extrapolation_margin_m,
                "metres beyond the calibrated box where the model is still evaluated (default 0.05)");
  c->add_option("--outlier-threshold", args->averaging.outlier_threshold,
                "outlier threshold for repeated rows, robust standard deviations (default 4)");
  c->callback([args] { RunCalibrate(*args); });
}

struct CorrectArgs {
  std::string correction, input, output, units = "m";
};

void RunCorrect(const CorrectArgs& a) {
  const char* cmd = "field-correct";
  auto scale = fc::MetresPerUnit(a.units);
  if (!scale.ok()) Fail(cmd, scale.status());
  auto text = ReadFile(a.correction);
  if (!text.ok()) Fail(cmd, text.status());
  auto corr = fc::FieldCorrection::FromJson(*text, a.correction);
  if (!corr.ok()) Fail(cmd, corr.status());
  fc::CorrectCsvStats stats;
  Status st = fc::CorrectTrackerCsvFile(*corr, a.input, a.output, *scale, &stats);
  if (!st.ok()) Fail(cmd, st);
  std::printf("corrected %d samples with model %s (%d outside the calibrated volume, flagged extrapolated)\n",
              stats.rows, corr->model_name().c_str(), stats.extrapolated);
  std::printf("wrote %s\n", a.output.c_str());
}

void AddFieldCorrectCommand(CLI::App& app) {
  auto args = std::make_shared<CorrectArgs>();
  CLI::App* c = app.add_subcommand(
      "field-correct",
      "Apply a field correction to a tracker CSV (frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz); the output "
      "adds an 'extrapolated' column");
  c->add_option("correction", args->correction, "correction JSON from field-calibrate")->required();
  c->add_option("input", args->input, "tracker CSV")->required();
  c->add_option("-o,--output", args->output, "corrected CSV to write")->required();
  c->add_option("--units", args->units, "position units of the CSV: m|cm|mm|in (default m)");
  c->callback([args] { RunCorrect(*args); });
}

}  // namespace
}  // namespace closecap

CLOSECAP_REGISTER_COMMAND(closecap::AddFieldCalibrateCommand);
CLOSECAP_REGISTER_COMMAND(closecap::AddFieldCorrectCommand);
