// `closecap ik SENSORS.csv --skeleton S --marker-set M [--actor CALIBRATION] -o DIR`
//
// The skeleton_ik stage on plain files: world sensor poses per frame -> the
// actor's skeleton pose per frame, solved by the same code the stage runs
// after BuildTakeFrames (actor_ik.h: EstimateNominalRoot for a hands-only rig,
// SolveTake with the offline smoother of smoother.h unless --raw,
// FormatJointsCsv, TakeQa, RenderResidualSvg; bvh.h WriteBvh), with the
// stage's default options. Not run: the stage's contact post-pass (it needs
// the objects' meshes; object rows are ignored). Writes DIR/joints.csv,
// motion.bvh, qa.json, qa.svg and skeleton.yaml (the skeleton the angles
// refer to), each atomically.
//
// SENSORS.csv: the long CSV `closecap actor-motion --sensors` writes (sensors_csv.h: columns, errors,
// warnings).
//
// --actor takes an actor calibration: a directory holding skeleton.yaml and
// marker_set.yaml (the calibrated actor, as the actor_calibration stage writes
// them), or any file inside such a directory; both files override --skeleton
// and --marker-set.
//
// Bad input is a named error or warning, never a crash:
//   error (exit 2): missing or empty file, a missing required column, a cell
//     that is not a number, a row whose name is no sensor of the marker set
//     (file, line, column, the name and the marker set's sensors), a station
//     that contradicts the marker set, a sensor twice in one frame, a
//     quaternion not of unit norm, time running backwards, no frame left;
//   warning (stderr and qa.json "warnings"): a NaN (or empty) pose value drops
//     that sensor from that frame (counted); a frame with every sensor NaN is
//     skipped; a gap in time (frame numbers jumping, or a time step over 1.5x
//     the median) names the frames and the gap; a marker-set sensor with no
//     sample in the file.
// Exit status: 0 solved, 2 bad arguments or input, 1 the solve or a write failed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "pipeline/skeleton/bvh.h"
#include "stages/skeleton_ik/actor_ik.h"
#include "stages/skeleton_ik/sensors_csv.h"
#include "stages/skeleton_ik/smoother.h"
#include "stages/skeleton_ik/take_outputs.h"

namespace closecap::actor {
namespace {

struct IkArgs {
  std::string sensors_csv;
  std::string skeleton;
  std::string marker_set;
  std::string actor;
  std::string output;
  bool raw = false;  // per-frame IK on the raw samples (no offline smoothing)
};

// --actor: the calibrated actor's skeleton.yaml and marker_set.yaml, from the directory or a file in it.
Status ResolveActor(IkArgs* a) {
  if (a->actor.empty()) {
    if (a->skeleton.empty() || a->marker_set.empty())
      return InvalidArgument("give --skeleton and --marker-set, or --actor (a calibrated actor)");
    return Status::Ok();
  }
  std::error_code ec;
  if (!fs::exists(a->actor, ec))
    return NotFound("--actor " + a->actor + ": no such file or directory (expected an actor calibration)");
  const fs::path dir = fs::is_directory(a->actor, ec) ? fs::path(a->actor) : fs::path(a->actor).parent_path();
  const fs::path sk = dir / "skeleton.yaml", ms = dir / "marker_set.yaml";
  for (const fs::path& p : {sk, ms})
    if (!fs::exists(p, ec))
      return NotFound("--actor " + a->actor + ": no " + p.filename().string() + " in " + dir.string() +
                      " (an actor calibration holds skeleton.yaml and marker_set.yaml)");
  a->skeleton = sk.string();
  a->marker_set = ms.string();
  return Status::Ok();
}


Status RunIk(IkArgs a) {
  CLOSECAP_RETURN_IF_ERROR(ResolveActor(&a));
  if (a.output.empty()) return InvalidArgument("-o DIR is required");
  CLOSECAP_ASSIGN_OR_RETURN(std::string skeleton_text, ReadFile(a.skeleton));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::ParseSkeleton(skeleton_text, a.skeleton));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet(a.marker_set));
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk, &ms));
  CLOSECAP_ASSIGN_OR_RETURN(SensorFile in, ReadSensorsCsv(a.sensors_csv, ms));
  for (const auto& w : in.warnings) std::cerr << "closecap ik: warning: " << a.sensors_csv << ": " << w << "\n";
  const auto& frames = in.frames;

  // As the stage does without world_from_root: a hands-only rig gets a nominal root from the hand sensors.
  auto nominal_root_or = NominalRootIfUnobservable(sk, ms, frames);
  if (!nominal_root_or.ok()) return nominal_root_or.status().WithContext(a.sensors_csv);
  const std::optional<Rigid3> nominal_root = *nominal_root_or;
  const ActorIkOptions options;
  auto solver = ActorSolver::Create(sk, ms, std::nullopt, options, nominal_root);
  if (!solver.ok()) return solver.status().WithContext(a.sensors_csv);
  const double rate_hz = TrackerRateHz(frames);
  // As the stage: the offline smoother (smoother.h) with its defaults, its time unit the file's frame rate.
  SmootherOptions smoother;
  smoother.enabled = !a.raw;
  smoother.rate_hz = rate_hz;
  CLOSECAP_RETURN_IF_ERROR(smoother.Check());
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<ActorPose> poses = SolveTake(*solver, frames, smoother);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::map<int, int> station_of_sensor;
  for (size_t s = 0; s < ms.sensors.size(); ++s) station_of_sensor[static_cast<int>(s)] = ms.sensors[s].station;
  const auto qa = TakeQa(*solver, frames, poses, station_of_sensor);

  nlohmann::json qa_json = SolveQaJson(*solver, frames, poses, qa, rate_hz, nominal_root);
  qa_json.update({{"input", a.sensors_csv},
                  {"actor", a.actor.empty() ? nlohmann::json(nullptr) : nlohmann::json(a.actor)},
                  {"root", nominal_root ? "estimated (hands-only rig: prior towards a nominal placement from the hand "
                                          "sensors)"
                                        : "solved"},
                  {"smoothed", smoother.enabled},
                  {"input_rows", in.rows},
                  {"object_rows_ignored", in.object_rows},
                  {"nan_samples_dropped", in.dropped_nan},
                  {"frames_skipped", in.skipped_frames},
                  {"time_gaps", in.gaps},
                  {"warnings", in.warnings}});
  const fs::path dir(a.output);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return IoError("-o " + a.output + ": cannot create the directory: " + ec.message());
  CLOSECAP_RETURN_IF_ERROR(WriteSolvedTake(dir, *solver, frames, poses, qa, rate_hz, qa_json, skeleton_text,
                                           "closecap ik " + a.sensors_csv + ": sensor residuals"));
  std::printf("closecap ik: %zu frames, %zu sensors (%s on %s), solved in %.2f s; worst residual %.2f mm, %.2f deg -> %s\n",
              frames.size(), ms.sensors.size(), ms.name.c_str(), sk.name.c_str(), secs,
              qa_json["max_position_residual_mm"].get<double>(), qa_json["max_orientation_residual_deg"].get<double>(),
              a.output.c_str());
  return Status::Ok();
}

void AddIkCommand(CLI::App& app) {
  auto args = std::make_shared<IkArgs>();
  CLI::App* cmd = app.add_subcommand(
      "ik", "Solve the actor's skeleton from world sensor poses per frame (CSV of `closecap actor-motion --sensors`)");
  cmd->add_option("sensors", args->sensors_csv, "sensor poses CSV: frame,[time_s,]name,[station,]x,y,z,qw,qx,qy,qz")
      ->required();
  cmd->add_option("--skeleton", args->skeleton, "skeleton YAML (configs/skeletons/)");
  cmd->add_option("--marker-set", args->marker_set, "marker set YAML (configs/marker_sets/)");
  cmd->add_option("--actor", args->actor,
                  "actor calibration: a directory (or a file in it) holding skeleton.yaml and marker_set.yaml; "
                  "overrides --skeleton and --marker-set");
  cmd->add_option("-o,--output", args->output, "output directory (joints.csv, motion.bvh, qa.json, qa.svg)")->required();
  cmd->add_flag("--raw", args->raw, "solve every frame from the raw samples (no offline smoothing, as the stage's "
                                    "smoother: false)");
  cmd->callback([args]() {
    const Status st = RunIk(*args);
    if (st.ok()) return;
    std::cerr << "closecap ik: " << st.ToString() << "\n";
    const bool bad_input = st.code() == StatusCode::kInvalidArgument || st.code() == StatusCode::kNotFound ||
                           st.code() == StatusCode::kDataLoss;
    ExitWith(bad_input ? 2 : 1);
  });
}

}  // namespace
}  // namespace closecap::actor

// The registration macro needs the adder at namespace scope.
void AddIkCommand(CLI::App& app) { closecap::actor::AddIkCommand(app); }
CLOSECAP_REGISTER_COMMAND(AddIkCommand);
