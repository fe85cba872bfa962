#include "stages/skeleton_ik/take_outputs.h"

#include <algorithm>
#include <cmath>

#include "pipeline/fs.h"
#include "pipeline/skeleton/bvh.h"

namespace closecap::actor {

namespace {
nlohmann::json Round(double v, double scale) { return std::round(v * scale) / scale; }
}  // namespace

double TrackerRateHz(const std::vector<TakeFrame>& frames) {
  if (frames.size() > 1 && frames.back().host_time_ns > frames.front().host_time_ns)
    return static_cast<double>(frames.back().frame - frames.front().frame) /
           ((frames.back().host_time_ns - frames.front().host_time_ns) * 1e-9);
  return 240.0;
}

nlohmann::json SolveQaJson(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                           const std::vector<ActorPose>& poses, const std::vector<SensorQa>& qa, double rate_hz,
                           const std::optional<Rigid3>& nominal_root) {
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
    worst_rot = std::max(worst_rot, q.orientation_max_rad);
  }
  long iterations = 0;
  int worst_it = 0;
  double limit_violation = 0;
  for (const auto& p : poses) {
    iterations += p.iterations;
    worst_it = std::max(worst_it, p.iterations);
    limit_violation = std::max(limit_violation, skeleton::MaxLimitViolation(solver.skeleton(), p.angles));
  }
  nlohmann::json j = {
      {"frames", frames.size()},
      {"rate_hz", Round(rate_hz, 1e3)},
      {"skeleton", solver.skeleton().name},
      {"marker_set", solver.marker_set().name},
      {"solved_joints", solver.SolvedJoints()},
      {"mean_iterations", Round(frames.empty() ? 0.0 : static_cast<double>(iterations) / frames.size(), 1e3)},
      {"max_iterations", worst_it},
      {"max_limit_violation_deg", Round(limit_violation * 180 / M_PI, 1e6)},
      {"max_position_residual_mm", Round(worst_pos * 1e3, 1e4)},
      {"max_orientation_residual_deg", Round(worst_rot * 180 / M_PI, 1e4)},
      {"sensors", sensors}};
  if (nominal_root) {
    const Quat q = nominal_root->rotation;
    j["nominal_root"] = {Round(nominal_root->translation.x(), 1e6), Round(nominal_root->translation.y(), 1e6),
                         Round(nominal_root->translation.z(), 1e6), Round(q.w(), 1e7), Round(q.x(), 1e7),
                         Round(q.y(), 1e7), Round(q.z(), 1e7)};
  }
  return j;
}

Status WriteSolvedTake(const std::filesystem::path& dir, const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                       const std::vector<ActorPose>& poses, const std::vector<SensorQa>& qa, double rate_hz,
                       const nlohmann::json& qa_json, const std::string& skeleton_text, const std::string& svg_title) {
  std::vector<skeleton::MotionFrame> motion(frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    motion[i].time_s = (frames[i].host_time_ns - frames.front().host_time_ns) * 1e-9;
    motion[i].world_from_root = poses[i].world_from_root;
    motion[i].angles = poses[i].angles;
  }
  skeleton::BvhOptions bo;
  bo.bvh_from_world = Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitX())), Vec3::Zero());  // z-up -> y-up
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dir / "joints.csv", FormatJointsCsv(solver, frames, poses)));
  CLOSECAP_RETURN_IF_ERROR(skeleton::WriteBvh((dir / "motion.bvh").string(), solver.skeleton(), motion, rate_hz, bo));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dir / "qa.json", qa_json.dump(2) + "\n"));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dir / "skeleton.yaml", skeleton_text));
  return WriteFileAtomic(dir / "qa.svg", RenderResidualSvg(qa, frames, svg_title));
}

}  // namespace closecap::actor
