// `closecap actor-calibrate SENSORS.csv --skeleton S --marker-set M -o DIR`
//
// The actor_calibration stage on plain files: a range-of-motion recording as world sensor poses per frame (the
// CSV of `closecap actor-motion --sensors`, stages/skeleton_ik/sensors_csv.h) -> the actor's calibrated
// skeleton and marker set (actor_calibration.h), with the stage's default options. Writes DIR/skeleton.yaml,
// marker_set.yaml, qa.json and qa.svg atomically; `closecap ik ... --actor DIR` then solves with that actor.
// No field correction here: the poses are taken as measured (the stage also drops samples outside the field
// calibration's volume; a plain file says nothing about it).
// Exit status: 0 calibrated, 2 bad arguments or input, 1 the solve or a write failed.
#include <cstdio>
#include <iostream>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "stages/actor_calibration/actor_calibration.h"
#include "stages/skeleton_ik/sensors_csv.h"

namespace closecap::actor {
namespace {

struct CalibrateArgs {
  std::string sensors_csv, skeleton, marker_set, output;
  int max_frames = ActorCalibrationOptions{}.max_frames;
};

Status RunCalibrate(const CalibrateArgs& a) {
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::LoadSkeleton(a.skeleton));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet(a.marker_set));
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk, &ms));
  CLOSECAP_ASSIGN_OR_RETURN(SensorFile in, ReadSensorsCsv(a.sensors_csv, ms));
  for (const auto& w : in.warnings) std::fprintf(stderr, "closecap actor-calibrate: warning: %s\n", w.c_str());
  CLOSECAP_ASSIGN_OR_RETURN(std::optional<Rigid3> nominal_root, NominalRootIfUnobservable(sk, ms, in.frames));
  ActorCalibrationOptions options;
  options.max_frames = a.max_frames;
  auto result = CalibrateActor(sk, ms, in.frames, ActorIkOptions{}, nominal_root, options);
  if (!result.ok()) return result.status().WithContext(a.sensors_csv);
  const fs::path dir(a.output);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return IoError("-o " + a.output + ": cannot create the directory: " + ec.message());
  const std::string note = "# Actor calibrated by closecap actor-calibrate from " + a.sensors_csv + "\n";
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dir / "skeleton.yaml",
                                           skeleton::FormatSkeletonYaml(result->skeleton, note + "# nominal: " + a.skeleton + "\n")));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(
      dir / "marker_set.yaml", skeleton::FormatMarkerSetYaml(result->marker_set, note + "# nominal: " + a.marker_set + "\n")));
  nlohmann::json qa = ActorCalibrationQa(*result);
  qa["input"] = a.sensors_csv;
  qa["warnings"] = in.warnings;
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dir / "qa.json", qa.dump(2) + "\n"));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dir / "qa.svg", RenderBonesSvg(*result, "closecap actor-calibrate " + a.sensors_csv)));
  std::printf("closecap actor-calibrate: %d frames used, residual %.2f -> %.2f mm, %.2f -> %.2f deg; %d bones observed -> %s\n",
              result->frames_used, result->position_rms_before_m * 1e3, result->position_rms_after_m * 1e3,
              result->orientation_rms_before_deg, result->orientation_rms_after_deg, qa["bones_observed"].get<int>(),
              a.output.c_str());
  return Status::Ok();
}

void AddCalibrateCommand(CLI::App& app) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand("actor-calibrate",
                                     "Estimate the actor's bone lengths and sensor placements from a range-of-motion "
                                     "recording (CSV of world sensor poses, as `closecap actor-motion --sensors`)");
  cmd->add_option("sensors", args->sensors_csv, "sensor poses CSV: frame,[time_s,]name,[station,]x,y,z,qw,qx,qy,qz")
      ->required();
  cmd->add_option("--skeleton", args->skeleton, "nominal skeleton YAML (configs/skeletons/)")->required();
  cmd->add_option("--marker-set", args->marker_set, "nominal marker set YAML (configs/marker_sets/)")->required();
  cmd->add_option("-o,--output", args->output, "output directory (skeleton.yaml, marker_set.yaml, qa.json, qa.svg)")
      ->required();
  cmd->add_option("--max-frames", args->max_frames, "frames used, spread over the recording (default 160)");
  cmd->callback([args]() {
    const Status st = RunCalibrate(*args);
    if (st.ok()) return;
    std::cerr << "closecap actor-calibrate: " << st.ToString() << "\n";
    const bool bad_input = st.code() == StatusCode::kInvalidArgument || st.code() == StatusCode::kNotFound ||
                           st.code() == StatusCode::kDataLoss || st.code() == StatusCode::kFailedPrecondition;
    ExitWith(bad_input ? 2 : 1);
  });
}

}  // namespace
}  // namespace closecap::actor

// The registration macro needs the adder at namespace scope.
void AddActorCalibrateCommand(CLI::App& app) { closecap::actor::AddCalibrateCommand(app); }
CLOSECAP_REGISTER_COMMAND(AddActorCalibrateCommand);
