// Stage tracker_import (take scope): liberty/<recording>.txt + .idx ->
// tracker.csv (samples with host times) + qa.json.
#include "pipeline/fs.h"
#include "pipeline/stage.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::tracker {
namespace {

class TrackerImportStage : public Stage {
 public:
  std::string Name() const override { return "tracker_import"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kTake; }
  std::vector<std::string> Outputs() const override { return {"tracker.csv", "qa.json"}; }
  nlohmann::json DefaultOptions() const override {
    ImportOptions d;
    return {{"latency_ms", d.latency_ms}, {"envelope_quantile", d.envelope_quantile}};
  }
  static ImportOptions FromJson(const nlohmann::json& o) {
    ImportOptions r;
    r.latency_ms = o.at("latency_ms");
    r.envelope_quantile = o.at("envelope_quantile");
    return r;
  }
  Status CheckOptions(const nlohmann::json& o) const override { return FromJson(o).Check(); }
  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    const std::string& r = ctx.take->recording;
    return std::vector<std::string>{"session.yaml", "liberty/" + r + ".txt", "liberty/" + r + ".idx"};
  }
  Status Run(const StageContext& ctx) const override {
    std::vector<TrackerSample> samples;
    ImportReport rep;
    CLOSECAP_RETURN_IF_ERROR(ImportRecording(ctx.session->path, ctx.take->recording, FromJson(ctx.options), &samples, &rep));
    for (const auto& w : rep.warnings) ctx.Warn(w);
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "tracker.csv", FormatTrackerCsv(samples)));
    nlohmann::json qa = {{"recording", ctx.take->recording},   {"recording_complete", rep.recording_complete},
                         {"frames", rep.frames},               {"samples", rep.samples},
                         {"stations", rep.stations},           {"rate_hz", rep.rate_hz},
                         {"bad_records", rep.bad_records},     {"gaps", rep.gaps},
                         {"missing_frames", rep.missing_frames}, {"duplicate_frames", rep.duplicates},
                         {"clock_residual_p50_ms", rep.clock_residual_p50_ms},
                         {"clock_residual_p99_ms", rep.clock_residual_p99_ms}, {"events", rep.events}};
    return WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(TrackerImportStage);

}  // namespace
}  // namespace closecap::tracker
