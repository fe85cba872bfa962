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
#include "pipeline/skeleton/bvh.h"
#include "pipeline/stage.h"
#include "stages/skeleton_ik/actor_ik.h"
#include "stages/skeleton_ik/take_frames.h"

namespace closecap::actor {
namespace {

struct StageOptions {
  ActorIkOptions ik;
  TakeInputOptions input;
  std::vector<double> world_from_root;  // empty, or x, y, z, qw, qx, qy, qz
  double warn_residual_m = 0.02;        // warn when a sensor's RMS residual after IK exceeds this
  Status Check() const {
    CLOSECAP_RETURN_IF_ERROR(ik.Check());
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
  s.ik.temporal_prior_m_per_rad = o.at("temporal_prior_m_per_rad").get<double>();
  s.ik.recovery_residual_m = o.at("recovery_residual_mm").get<double>() * 1e-3;
  s.ik.root_translation_prior = o.at("root_translation_prior").get<double>();
  s.ik.root_rotation_prior_m_per_rad = o.at("root_rotation_prior_m_per_rad").get<double>();
  s.input.correct_orientations = o.at("correct_orientations").get<bool>();
  for (const auto& v : o.at("world_from_root")) s.world_from_root.push_back(v.get<double>());
  s.warn_residual_m = o.at("warn_residual_mm").get<double>() * 1e-3;
  return s;
}

nlohmann::json Round(double v, double scale) { return std::round(v * scale) / scale; }

class SkeletonIkStage : public Stage {
 public:
  std::string Name() const override { return "skeleton_ik"; }
  int Version() const override { return 2; }
  Scope GetScope() const override { return Scope::kTake; }
  bool AppliesTo(const StageContext& ctx) const override {
    return !ctx.session->skeleton.empty() && !ctx.session->marker_set.empty();
  }
  std::vector<InputDecl> Inputs() const override {
    return {{"tracker_import", "tracker.csv", Relation::kSame, false},
            {"field_calibration", "correction.json", Relation::kSession, /*optional=*/true},
            {"world_alignment", "world.json", Relation::kSession, false}};
  }
  std::vector<std::string> Outputs() const override { return {"joints.csv", "motion.bvh", "qa.json", "qa.svg", "skeleton.yaml"}; }
  nlohmann::json DefaultOptions() const override {
    ActorIkOptions d;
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
            {"temporal_prior_m_per_rad", d.temporal_prior_m_per_rad},
            {"recovery_residual_mm", d.recovery_residual_m * 1e3},
            {"correct_orientations", t.correct_orientations},
            // Hands-only rig: pulls of the solved root towards its nominal placement (m/m, m/rad).
            {"root_translation_prior", d.root_translation_prior},
            {"root_rotation_prior_m_per_rad", d.root_rotation_prior_m_per_rad},
            // Optional override: the actor's pelvis (Hips) pose in the world, [x, y, z, qw, qx, qy, qz];
            // [] = solved (with a body sensor) or estimated from the hand sensors (hands-only rig).
            {"world_from_root", nlohmann::json::array()},
            // A sensor whose RMS residual after IK exceeds this gets a run warning (mm).
            {"warn_residual_mm", 20.0}};
  }
  Status CheckOptions(const nlohmann::json& o) const override { return FromJson(o).Check(); }

  Status Run(const StageContext& ctx) const override {
    const StageOptions opt = FromJson(ctx.options);
    const std::string where = "session " + ctx.scope.session + ", take " + ctx.scope.take;
    const SessionConfig& s = *ctx.session;
    CLOSECAP_ASSIGN_OR_RETURN(std::string skeleton_text, ReadFile(s.skeleton));
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::ParseSkeleton(skeleton_text, s.skeleton.string()));
    CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet(s.marker_set.string()));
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
    if (!fixed_root && ActorSolver::RootUnobservable(sk, ms)) {
      auto n = EstimateNominalRoot(sk, ms, frames);
      if (!n.ok()) return n.status().WithContext(where);
      nominal_root = *n;
    }
    auto solver = ActorSolver::Create(sk, ms, fixed_root, opt.ik, nominal_root);
    if (!solver.ok()) return solver.status().WithContext(where);
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    std::vector<ActorPose> poses = SolveTake(*solver, frames);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    spdlog::info("skeleton_ik {}: {} frames, {} sensors, solved in {:.2f} s ({:.2f} s CPU)", where, frames.size(),
                 sensor_of_station.size(), secs, static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
    if (ctx.Cancelled()) return Interrupted("skeleton_ik interrupted");

    std::map<int, int> station_of_sensor;
    for (const auto& [st, se] : sensor_of_station) station_of_sensor[se] = st;
    const auto qa = TakeQa(*solver, frames, poses, station_of_sensor);

    // BVH at the tracker rate (from the frame counter and host times).
    double rate_hz = 240.0;
    if (frames.size() > 1 && frames.back().host_time_ns > frames.front().host_time_ns)
      rate_hz = static_cast<double>(frames.back().frame - frames.front().frame) /
                ((frames.back().host_time_ns - frames.front().host_time_ns) * 1e-9);
    std::vector<skeleton::MotionFrame> motion(frames.size());
    for (size_t i = 0; i < frames.size(); ++i) {
      motion[i].time_s = (frames[i].host_time_ns - frames.front().host_time_ns) * 1e-9;
      motion[i].world_from_root = poses[i].world_from_root;
      motion[i].angles = poses[i].angles;
    }
    skeleton::BvhOptions bo;
    bo.bvh_from_world = Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitX())), Vec3::Zero());  // z-up -> y-up

    nlohmann::json sensors = nlohmann::json::array();
    double worst_pos = 0, worst_rot = 0;
    for (const auto& q : qa) {
      sensors.push_back({{"station", q.station},
                         {"name", q.name},
                         {"samples", q.samples},
                         {"position_rms_mm", Round(q.position_rms_m * 1e3, 1e4)},
                         {"position_max_mm", Round(q.position_max_m * 1e3, 1e4)},
                         {"orientation_rms_deg", Round(q.orientation_rms_rad * 180 / M_PI, 1e4)},
                         {"orientation_max_deg", Round(q.orientation_max_rad * 180 / M_PI, 1e4)}});
      worst_pos = std::max(worst_pos, q.position_max_m);
      if (q.position_rms_m > opt.warn_residual_m)
        ctx.Warn("skeleton_ik " + where + ": sensor " + q.name + " (station " + std::to_string(q.station) +
                 ") fits the skeleton to " + std::to_string(q.position_rms_m * 1e3).substr(0, 5) +
                 " mm RMS only (outside the calibrated volume, a slipped sensor or a wrong rig?)");
      worst_rot = std::max(worst_rot, q.orientation_max_rad);
    }
    long iterations = 0;
    int worst_it = 0;
    double limit_violation = 0;
    for (const auto& p : poses) {
      iterations += p.iterations;
      worst_it = std::max(worst_it, p.iterations);
      limit_violation = std::max(limit_violation, skeleton::MaxLimitViolation(sk, p.angles));
    }
    nlohmann::json qa_json = {
        {"session", ctx.scope.session},
        {"take", ctx.scope.take},
        {"frames", frames.size()},
        {"rate_hz", Round(rate_hz, 1e3)},
        {"skeleton", sk.name},
        {"marker_set", ms.name},
        {"root", fixed_root     ? "fixed (option world_from_root)"
                 : nominal_root ? "estimated (hands-only rig: prior towards a nominal placement from the hand sensors)"
                                : "solved"},
        {"field_corrected", correction.has_value()},
        {"orientations_corrected", correction.has_value() && opt.input.correct_orientations},
        {"solved_joints", solver->SolvedJoints()},
        {"mean_iterations", Round(frames.empty() ? 0.0 : static_cast<double>(iterations) / frames.size(), 1e3)},
        {"max_iterations", worst_it},
        {"max_limit_violation_deg", Round(limit_violation * 180 / M_PI, 1e6)},
        {"max_position_residual_mm", Round(worst_pos * 1e3, 1e4)},
        {"max_orientation_residual_deg", Round(worst_rot * 180 / M_PI, 1e4)},
        {"sensors", sensors}};
    if (nominal_root) {
      const Quat q = nominal_root->rotation;
      qa_json["nominal_root"] = {Round(nominal_root->translation.x(), 1e6), Round(nominal_root->translation.y(), 1e6),
                                 Round(nominal_root->translation.z(), 1e6), Round(q.w(), 1e7), Round(q.x(), 1e7),
                                 Round(q.y(), 1e7), Round(q.z(), 1e7)};
    }
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "joints.csv", FormatJointsCsv(*solver, frames, poses)));
    CLOSECAP_RETURN_IF_ERROR(skeleton::WriteBvh((ctx.output_dir / "motion.bvh").string(), sk, motion, rate_hz, bo));
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "qa.json", qa_json.dump(2) + "\n"));
    // The skeleton the angles refer to (bone lengths, limits), so the database is self-contained.
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "skeleton.yaml", skeleton_text));
    return WriteFileAtomic(ctx.output_dir / "qa.svg",
                           RenderResidualSvg(qa, frames, "skeleton_ik " + where + ": sensor residuals after IK"));
  }
};

CLOSECAP_REGISTER_STAGE(SkeletonIkStage);

}  // namespace
}  // namespace closecap::actor
