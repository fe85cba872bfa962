// Stage actor_calibration (session scope): the session's range-of-motion
// recording (kind actor_calibration) -> the actor's calibrated skeleton and
// marker set (actor_calibration.h). Outputs: skeleton.yaml and marker_set.yaml
// (the nominal files' format, read by skeleton_ik instead of the nominal ones),
// qa.json (every bone's and sensor's estimate with its posterior sigma and
// whether the data or the prior holds it; residuals before/after) and qa.svg
// (bone length changes with their sigmas).
#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/log.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "stages/actor_calibration/actor_calibration.h"
#include "stages/skeleton_ik/take_frames.h"
#include "stages/take_input/take_input.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::actor {
namespace {

// The complete actor_calibration recordings of the session (the first is used).
std::vector<std::string> RomRecordings(const SessionConfig& s) {
  std::vector<std::string> labels;
  auto session = session::ReadSessionYaml(s.path / "session.yaml");
  if (!session.ok()) return labels;  // the stages that read session.yaml report it
  for (const auto& r : session->recordings)
    if (r.kind == session::RecordingKind::kActorCalibration && r.complete) labels.push_back(r.label);
  return labels;
}

ActorCalibrationOptions FromJson(const nlohmann::json& o) {
  ActorCalibrationOptions c;
  c.max_frames = o.at("max_frames").get<int>();
  c.bone_sigma = o.at("bone_sigma").get<double>();
  c.max_bone_change = o.at("max_bone_change").get<double>();
  c.sensor_position_sigma_m = o.at("sensor_position_sigma_mm").get<double>() * 1e-3;
  c.sensor_rotation_sigma_deg = o.at("sensor_rotation_sigma_deg").get<double>();
  c.position_noise_m = o.at("position_noise_mm").get<double>() * 1e-3;
  c.orientation_noise_deg = o.at("orientation_noise_deg").get<double>();
  c.huber_sigmas = o.at("huber_sigmas").get<double>();
  c.max_iterations = o.at("max_iterations").get<int>();
  c.observed_ratio = o.at("observed_ratio").get<double>();
  return c;
}

// Removes from `frames` the goals whose sample lies outside the field correction's calibrated volume (none
// without a correction); returns how many.
long DropOutsideCalibratedVolume(const std::vector<tracker::TrackerSample>& samples,
                                 const std::map<int, int>& sensor_of_station,
                                 const field_calibration::FieldCorrection* correction, std::vector<TakeFrame>* frames) {
  if (!correction) return 0;
  std::set<std::pair<uint64_t, int>> outside;  // (frame, sensor)
  for (const auto& x : samples) {
    auto it = sensor_of_station.find(x.station);
    if (it != sensor_of_station.end() && !correction->Inside(x.position_m)) outside.insert({x.frame, it->second});
  }
  long n = 0;
  for (TakeFrame& f : *frames) {
    const size_t before = f.goals.size();
    f.goals.erase(std::remove_if(f.goals.begin(), f.goals.end(),
                                 [&](const SensorGoal& g) { return outside.count({f.frame, g.sensor}) > 0; }),
                  f.goals.end());
    n += static_cast<long>(before - f.goals.size());
  }
  return n;
}

class ActorCalibrationStage : public Stage {
 public:
  std::string Name() const override { return "actor_calibration"; }
  int Version() const override { return 5; }
  Scope GetScope() const override { return Scope::kSession; }
  bool AppliesTo(const StageContext& ctx) const override {
    return !ctx.session->skeleton.empty() && !ctx.session->marker_set.empty() && !RomRecordings(*ctx.session).empty();
  }
  std::vector<InputDecl> Inputs() const override {
    return {{"field_calibration", "correction.json", Relation::kSame, /*optional=*/true},
            {"world_alignment", "world.json", Relation::kSame, false}};
  }
  std::vector<std::string> Outputs() const override { return {"skeleton.yaml", "marker_set.yaml", "qa.json", "qa.svg"}; }
  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    std::vector<std::string> raw{"session.yaml"};
    const auto labels = RomRecordings(*ctx.session);
    if (!labels.empty()) raw.insert(raw.end(), {"liberty/" + labels[0] + ".txt", "liberty/" + labels[0] + ".idx"});
    return raw;
  }
  nlohmann::json DefaultOptions() const override {
    ActorCalibrationOptions d;
    return {{"max_frames", d.max_frames},
            {"bone_sigma", d.bone_sigma},
            {"max_bone_change", d.max_bone_change},
            {"sensor_position_sigma_mm", d.sensor_position_sigma_m * 1e3},
            {"sensor_rotation_sigma_deg", d.sensor_rotation_sigma_deg},
            {"position_noise_mm", d.position_noise_m * 1e3},
            {"orientation_noise_deg", d.orientation_noise_deg},
            {"huber_sigmas", d.huber_sigmas},
            {"max_iterations", d.max_iterations},
            {"observed_ratio", d.observed_ratio}};
  }
  Status CheckOptions(const nlohmann::json& o) const override { return FromJson(o).Check(); }

  Status Run(const StageContext& ctx) const override {
    const ActorCalibrationOptions opt = FromJson(ctx.options);
    const SessionConfig& s = *ctx.session;
    const std::string label = RomRecordings(s).at(0);
    const std::string where = "session " + ctx.scope.session + ", recording " + label;
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::LoadSkeleton(s.skeleton.string()));
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet(s.marker_set.string()));
    CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk, &ms));
    CLOSECAP_ASSIGN_OR_RETURN(auto sensor_of_station, StationsToSensors(s.rig, ms, where));

    // Load: the recording's samples, field-corrected and in the world, grouped by frame.
    std::vector<tracker::TrackerSample> samples;
    tracker::ImportReport rep;
    CLOSECAP_RETURN_IF_ERROR(tracker::ImportRecording(s.path, label, tracker::ImportOptions{}, &samples, &rep));
    for (const auto& w : rep.warnings) ctx.Warn(w);
    CLOSECAP_ASSIGN_OR_RETURN(take_input::TakeSensorInputs inputs, take_input::LoadSensorFrameInputs(ctx));
    CLOSECAP_ASSIGN_OR_RETURN(auto frames, BuildTakeFrames(samples, sensor_of_station, ms, inputs.Correction(),
                                                           inputs.world_from_magnetic, TakeInputOptions{}, where));
    // Only what the field correction vouches for: a sample outside the calibrated volume keeps millimetres of
    // smooth, motion-correlated field error that the per-frame poses cannot absorb and the bones would (measured
    // on s02: head and feet outside it bent the neck and shoulder bones 15-19 mm the wrong way).
    const long outside = DropOutsideCalibratedVolume(samples, sensor_of_station, inputs.Correction(), &frames);
    // Solve: a hands-only rig's root gets the same nominal placement as in skeleton_ik.
    auto nominal_root = NominalRootIfUnobservable(sk, ms, frames);
    if (!nominal_root.ok()) return nominal_root.status().WithContext(where);
    auto result = CalibrateActor(sk, ms, frames, ActorIkOptions{}, *nominal_root, opt);
    if (!result.ok()) return result.status().WithContext(where);
    result->goals_outside_calibrated_volume = outside;
    spdlog::info("actor_calibration {}: {} frames, residual {:.2f} -> {:.2f} mm, {:.2f} -> {:.2f} deg ({})", where,
                 result->frames_used, result->position_rms_before_m * 1e3, result->position_rms_after_m * 1e3,
                 result->orientation_rms_before_deg, result->orientation_rms_after_deg, result->solver_report);
    if (ctx.Cancelled()) return Interrupted("actor_calibration interrupted");
    // Write: the calibrated actor and the QA.
    return WriteOutputs(ctx, *result, label, s);
  }

 private:
  Status WriteOutputs(const StageContext& ctx, const ActorCalibrationResult& r, const std::string& label,
                      const SessionConfig& s) const {
    const std::string note = "# Actor of session " + ctx.scope.session + " calibrated by closecap actor_calibration from " +
                             "recording " + label + " (qa.json says which lengths the data pinned).\n";
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "skeleton.yaml",
                                             skeleton::FormatSkeletonYaml(r.skeleton, note + "# nominal: " + s.skeleton.filename().string() + "\n")));
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "marker_set.yaml",
                                             skeleton::FormatMarkerSetYaml(r.marker_set, note + "# nominal: " + s.marker_set.filename().string() + "\n")));
    nlohmann::json qa = ActorCalibrationQa(r);
    qa["session"] = ctx.scope.session;
    qa["recording"] = label;
    if (!r.covariance_ok) ctx.Warn("actor_calibration session " + ctx.scope.session + ": the posterior covariance could not be computed; observability is unknown");
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n"));
    return WriteFileAtomic(ctx.output_dir / "qa.svg",
                           RenderBonesSvg(r, "actor_calibration session " + ctx.scope.session));
  }
};

CLOSECAP_REGISTER_STAGE(ActorCalibrationStage);

}  // namespace
}  // namespace closecap::actor
