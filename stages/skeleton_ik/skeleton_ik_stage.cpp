// Stage skeleton_ik (take scope): the take's tracker samples, field-corrected
// and mapped into the world, -> the actor's skeleton pose per tracker frame
// (actor_ik.h). Outputs: joints.csv (angles + root per frame), motion.bvh,
// qa.json (per-sensor residuals after IK), qa.svg (residual over time) and
// skeleton.yaml (the session's skeleton file, verbatim: what the angles mean).
#include <chrono>
#include <ctime>
#include <cmath>

#include "pipeline/fs.h"
#include "pipeline/log.h"
#include "pipeline/stage.h"
#include "stages/skeleton_ik/actor_ik.h"
#include "stages/skeleton_ik/contact.h"  // contact-aware post-pass (issue 15)
#include "stages/skeleton_ik/smoother.h"  // offline sensor smoothing (issue 15)
#include "stages/skeleton_ik/take_frames.h"
#include "stages/skeleton_ik/take_outputs.h"

namespace closecap::actor {
namespace {

struct StageOptions {
  ActorIkOptions ik;
  SmootherOptions smoother;
  TakeInputOptions input;
  std::vector<double> world_from_root;  // empty, or x, y, z, qw, qx, qy, qz
  double warn_residual_m = 0.02;        // warn when a sensor's RMS residual after IK exceeds this
  Status Check() const {
    CLOSECAP_RETURN_IF_ERROR(ik.Check());
    CLOSECAP_RETURN_IF_ERROR(smoother.Check());
    if (!world_from_root.empty() && world_from_root.size() != 7)
      return InvalidArgument("skeleton_ik.world_from_root must be [] or [x, y, z, qw, qx, qy, qz] (got " +
                             std::to_string(world_from_root.size()) + " numbers)");
    if (world_from_root.size() == 7) {
      double n2 = 0;
      for (int k = 3; k < 7; ++k) n2 += world_from_root[k] * world_from_root[k];
      if (!(std::abs(std::sqrt(n2) - 1.0) < 1e-3))
        return InvalidArgument("skeleton_ik.world_from_root: the quaternion (qw, qx, qy, qz) must have unit norm");
    }
    if (!(warn_residual_m > 0)) return InvalidArgument("skeleton_ik.warn_residual_mm must be > 0");
    return Status::Ok();
  }
};

StageOptions FromJson(const nlohmann::json& o) {
  StageOptions s;
  s.ik.max_iterations = o.at("max_iterations").get<int>();
  s.ik.first_frame_iterations = o.at("first_frame_iterations").get<int>();
  s.ik.metres_per_radian = o.at("metres_per_radian").get<double>();
  s.ik.use_orientations = o.at("use_orientations").get<bool>();
  s.ik.body_sensor_weight = o.at("body_sensor_weight").get<double>();
  s.ik.body_prior_m_per_rad = o.at("body_prior_m_per_rad").get<double>();
  s.ik.spine_prior_m_per_rad = o.at("spine_prior_m_per_rad").get<double>();
  s.ik.finger_prior_m_per_rad = o.at("finger_prior_m_per_rad").get<double>();
  s.ik.damping_m_per_rad = o.at("damping_m_per_rad").get<double>();
  s.ik.step_tolerance_rad = o.at("step_tolerance_rad").get<double>();
  s.ik.cost_tolerance = o.at("cost_tolerance").get<double>();
  s.smoother.enabled = o.at("smoother").get<bool>();
  s.smoother.joints = o.at("smoother_joints").get<bool>();
  s.smoother.rate_hz = o.at("smoother_rate_hz").get<double>();
  s.smoother.position_sigma_m = o.at("smoother_position_sigma_mm").get<double>() * 1e-3;
  s.smoother.orientation_sigma_rad = o.at("smoother_orientation_sigma_deg").get<double>() * M_PI / 180.0;
  s.smoother.acceleration_m_s2 = o.at("smoother_acceleration_m_s2").get<double>();
  s.smoother.angular_acceleration_rad_s2 = o.at("smoother_angular_acceleration_rad_s2").get<double>();
  s.ik.temporal_prior_m_per_rad = o.at("temporal_prior_m_per_rad").get<double>();
  s.ik.recovery_residual_m = o.at("recovery_residual_mm").get<double>() * 1e-3;
  s.ik.recovery_gain_m = o.at("recovery_gain_mm").get<double>() * 1e-3;
  s.ik.recovery_retry_frames = o.at("recovery_retry_frames").get<int>();
  s.ik.root_translation_prior = o.at("root_translation_prior").get<double>();
  s.ik.root_rotation_prior_m_per_rad = o.at("root_rotation_prior_m_per_rad").get<double>();
  s.input.correct_orientations = o.at("correct_orientations").get<bool>();
  for (const auto& v : o.at("world_from_root")) s.world_from_root.push_back(v.get<double>());
  s.warn_residual_m = o.at("warn_residual_mm").get<double>() * 1e-3;
  return s;
}


class SkeletonIkStage : public Stage {
 public:
  std::string Name() const override { return "skeleton_ik"; }
  int Version() const override { return 5; }  // 3: contact post-pass, 4: sparse solver + smoother, 5: contact corrections smoothed (issue 15)
  Scope GetScope() const override { return Scope::kTake; }
  bool AppliesTo(const StageContext& ctx) const override {
    return !ctx.session->skeleton.empty() && !ctx.session->marker_set.empty();
  }
  std::vector<InputDecl> Inputs() const override {
    return {{"tracker_import", "tracker.csv", Relation::kSame, false},
            {"field_calibration", "correction.json", Relation::kSession, /*optional=*/true},
            // The session's calibrated actor (range-of-motion recording), used instead of the nominal files.
            {"actor_calibration", "skeleton.yaml", Relation::kSession, /*optional=*/true},
            {"actor_calibration", "marker_set.yaml", Relation::kSession, /*optional=*/true},
            {"world_alignment", "world.json", Relation::kSession, false},
            // Contact post-pass (contact.h): the objects' poses and meshes; no cycle, neither reads skeleton_ik.
            {"object_motion", "objects.csv", Relation::kSame, /*optional=*/true},
            {"poisson_mesh", "mesh.ply", Relation::kObjectsOfTake, /*optional=*/true}};
  }
  std::vector<std::string> Outputs() const override { return {"joints.csv", "motion.bvh", "qa.json", "qa.svg", "skeleton.yaml"}; }
  nlohmann::json DefaultOptions() const override {
    ActorIkOptions d;
    SmootherOptions sm;
    TakeInputOptions t;
    return {{"max_iterations", d.max_iterations},
            {"first_frame_iterations", d.first_frame_iterations},
            {"metres_per_radian", d.metres_per_radian},
            {"use_orientations", d.use_orientations},
            {"body_sensor_weight", d.body_sensor_weight},
            {"body_prior_m_per_rad", d.body_prior_m_per_rad},
            {"spine_prior_m_per_rad", d.spine_prior_m_per_rad},
            {"finger_prior_m_per_rad", d.finger_prior_m_per_rad},
            {"damping_m_per_rad", d.damping_m_per_rad},
            {"step_tolerance_rad", d.step_tolerance_rad},
            {"cost_tolerance", d.cost_tolerance},
            // Offline smoothing of the sensor trajectories before the IK (smoother.h): noise per axis vs
            // the plausible RMS acceleration of a sensor at the tracker rate.
            {"smoother", sm.enabled},
            {"smoother_joints", sm.joints},
            {"smoother_rate_hz", sm.rate_hz},
            {"smoother_position_sigma_mm", sm.position_sigma_m * 1e3},
            {"smoother_orientation_sigma_deg", sm.orientation_sigma_rad * 180.0 / M_PI},
            {"smoother_acceleration_m_s2", sm.acceleration_m_s2},
            {"smoother_angular_acceleration_rad_s2", sm.angular_acceleration_rad_s2},
            {"temporal_prior_m_per_rad", d.temporal_prior_m_per_rad},
            {"recovery_residual_mm", d.recovery_residual_m * 1e3},
            // A cold start must lower the cost by this squared to replace the warm solution (mm); after one
            // that lost, the next waits this many frames.
            {"recovery_gain_mm", d.recovery_gain_m * 1e3},
            {"recovery_retry_frames", d.recovery_retry_frames},
            {"correct_orientations", t.correct_orientations},
            // Hands-only rig: pulls of the solved root towards its nominal placement (m/m, m/rad).
            {"root_translation_prior", d.root_translation_prior},
            {"root_rotation_prior_m_per_rad", d.root_rotation_prior_m_per_rad},
            // Optional override: the actor's pelvis (Hips) pose in the world, [x, y, z, qw, qx, qy, qz];
            // [] = solved (with a body sensor) or estimated from the hand sensors (hands-only rig).
            {"world_from_root", nlohmann::json::array()},
            // A sensor whose RMS residual after IK exceeds this gets a run warning (mm).
            {"warn_residual_mm", 20.0},
            // Contact post-pass: finger capsules vs the objects' meshes (stages/skeleton_ik/contact.h).
            {"contacts", ContactOptionsToJson(ContactOptions{})}};
  }
  Status CheckOptions(const nlohmann::json& o) const override {
    CLOSECAP_RETURN_IF_ERROR(ContactOptionsFromJson(o.at("contacts")).status());  // contact post-pass
    return FromJson(o).Check();
  }

  Status Run(const StageContext& ctx) const override {
    const StageOptions opt = FromJson(ctx.options);
    const std::string where = "session " + ctx.scope.session + ", take " + ctx.scope.take;
    const SessionConfig& s = *ctx.session;
    // The actor: calibrated for this session when actor_calibration ran, else the nominal files.
    std::filesystem::path skeleton_path = s.skeleton, marker_set_path = s.marker_set;
    const auto cal_sk = ctx.Inputs("actor_calibration/skeleton.yaml"), cal_ms = ctx.Inputs("actor_calibration/marker_set.yaml");
    const bool calibrated = !cal_sk.empty() && !cal_ms.empty();
    if (calibrated) skeleton_path = cal_sk[0]->path, marker_set_path = cal_ms[0]->path;
    CLOSECAP_ASSIGN_OR_RETURN(std::string skeleton_text, ReadFile(skeleton_path));
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::ParseSkeleton(skeleton_text, skeleton_path.string()));
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet(marker_set_path.string()));
    CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk, &ms));
    CLOSECAP_ASSIGN_OR_RETURN(auto sensor_of_station, StationsToSensors(s.rig, ms, where));

    CLOSECAP_ASSIGN_OR_RETURN(take_input::TakeSensorInputs inputs, take_input::LoadTakeSensorInputs(ctx));
    const auto& samples = inputs.samples;
    const auto& correction = inputs.correction;
    const Sim3& world_from_magnetic = inputs.world_from_magnetic;

    CLOSECAP_ASSIGN_OR_RETURN(auto frames, BuildTakeFrames(samples, sensor_of_station, ms,
                                                           correction ? &*correction : nullptr, world_from_magnetic,
                                                           opt.input, where));
    std::optional<Rigid3> fixed_root;
    if (!opt.world_from_root.empty()) {
      const auto& r = opt.world_from_root;
      fixed_root = Rigid3(Quat(r[3], r[4], r[5], r[6]).normalized(), Vec3(r[0], r[1], r[2]));
    }
    // Hands-only rig and no override: the root is estimated from the hand sensors (a nominal per-take
    // placement the root priors pull towards); nothing about the actor's pelvis is measured.
    std::optional<Rigid3> nominal_root;
    if (!fixed_root) {
      auto n = NominalRootIfUnobservable(sk, ms, frames);
      if (!n.ok()) return n.status().WithContext(where);
      nominal_root = *n;
    }
    auto solver = ActorSolver::Create(sk, ms, fixed_root, opt.ik, nominal_root);
    if (!solver.ok()) return solver.status().WithContext(where);
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    std::vector<ActorPose> poses = SolveTake(*solver, frames, opt.smoother);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    spdlog::info("skeleton_ik {}: {} frames, {} sensors, solved in {:.2f} s ({:.2f} s CPU)", where, frames.size(),
                 sensor_of_station.size(), secs, static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
    if (ctx.Cancelled()) return Interrupted("skeleton_ik interrupted");
    // Contact post-pass (issue 15): fingers inside an object re-solved onto its surface; qa.json "contacts".
    CLOSECAP_ASSIGN_OR_RETURN(nlohmann::json contacts_qa, ContactPostPass(ctx, *solver, frames, &poses));

    std::map<int, int> station_of_sensor;
    for (const auto& [st, se] : sensor_of_station) station_of_sensor[se] = st;
    const auto qa = TakeQa(*solver, frames, poses, station_of_sensor);
    for (const auto& q : qa)
      if (q.position_rms_m > opt.warn_residual_m)
        ctx.Warn("skeleton_ik " + where + ": sensor " + q.name + " (station " + std::to_string(q.station) +
                 ") fits the skeleton to " + std::to_string(q.position_rms_m * 1e3).substr(0, 5) +
                 " mm RMS only (outside the calibrated volume, a slipped sensor or a wrong rig?)");
    const double rate_hz = TrackerRateHz(frames);
    nlohmann::json qa_json = SolveQaJson(*solver, frames, poses, qa, rate_hz, nominal_root);
    qa_json.update({{"session", ctx.scope.session},
                    {"take", ctx.scope.take},
                    {"root", fixed_root     ? "fixed (option world_from_root)"
                             : nominal_root ? "estimated (hands-only rig: prior towards a nominal placement from the "
                                              "hand sensors)"
                                            : "solved"},
                    {"actor", calibrated ? "calibrated (actor_calibration)" : "nominal skeleton and marker-set files"},
                    {"field_corrected", correction.has_value()},
                    {"orientations_corrected", correction.has_value() && opt.input.correct_orientations},
                    {"contacts", contacts_qa}});
    return WriteSolvedTake(ctx.output_dir, *solver, frames, poses, qa, rate_hz, qa_json, skeleton_text,
                           "skeleton_ik " + where + ": sensor residuals after IK");
  }
};

CLOSECAP_REGISTER_STAGE(SkeletonIkStage);

}  // namespace
}  // namespace closecap::actor
