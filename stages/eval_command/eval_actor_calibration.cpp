#include "stages/eval_command/eval_actor_calibration.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <map>

#include "pipeline/fs.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "stages/eval_command/eval_io.h"

namespace closecap::evalreport {

namespace fs = std::filesystem;

Result<ActorCalibrationEval> EvalActorCalibration(const fs::path& stage_dir, const fs::path& gt_dir) {
  ActorCalibrationEval out;
  if (!Exists(stage_dir / "qa.json") || !Exists(gt_dir / "skeleton.yaml") || !Exists(gt_dir / "marker_set.yaml"))
    return out;
  CLOSECAP_ASSIGN_OR_RETURN(std::string qa_text, ReadFile(stage_dir / "qa.json"));
  const nlohmann::json qa = nlohmann::json::parse(qa_text, nullptr, false);
  if (qa.is_discarded() || !qa.contains("bones")) return DataLoss((stage_dir / "qa.json").string() + ": not the stage's qa.json");
  CLOSECAP_ASSIGN_OR_RETURN(auto est, skeleton::LoadSkeleton((stage_dir / "skeleton.yaml").string()));
  CLOSECAP_ASSIGN_OR_RETURN(auto truth, skeleton::LoadSkeleton((gt_dir / "skeleton.yaml").string()));
  double s = 0, sn = 0, o = 0, on = 0;
  for (const auto& b : qa["bones"]) {
    if (b.contains("why")) continue;  // structurally not estimable: the nominal length, nothing to score
    const std::string name = b.at("joint").get<std::string>();
    const int je = est.Find(name), jt = truth.Find(name);
    if (je < 0 || jt < 0) return DataLoss((stage_dir / "qa.json").string() + ": bone " + name + " is not in both skeletons");
    const double t = truth.joints[jt].offset.norm();
    const double e = est.joints[je].offset.norm() - t, n = b.at("nominal_mm").get<double>() * 1e-3 - t;
    s += e * e, sn += n * n, ++out.bones;
    if (b.value("status", "") == "observed") o += e * e, on += n * n, ++out.observed_bones;
  }
  if (out.bones) out.bone_rms_mm = std::sqrt(s / out.bones) * 1e3, out.bone_rms_mm_nominal = std::sqrt(sn / out.bones) * 1e3;
  if (out.observed_bones)
    out.observed_bone_rms_mm = std::sqrt(o / out.observed_bones) * 1e3,
    out.observed_bone_rms_mm_nominal = std::sqrt(on / out.observed_bones) * 1e3;

  CLOSECAP_ASSIGN_OR_RETURN(auto ms_est, skeleton::LoadMarkerSet((stage_dir / "marker_set.yaml").string()));
  CLOSECAP_ASSIGN_OR_RETURN(auto ms_truth, skeleton::LoadMarkerSet((gt_dir / "marker_set.yaml").string()));
  std::map<std::string, const skeleton::SensorPlacement*> by_name_est;
  for (const auto& p : ms_est.sensors) by_name_est[p.name] = &p;
  std::map<std::string, Rigid3> by_name_nom;
  for (const auto& q : qa.value("sensors", nlohmann::json::array())) {
    if (!q.contains("nominal_segment_from_sensor")) continue;
    const auto& j = q["nominal_segment_from_sensor"];
    const auto& t = j.at("translation_m");
    const auto& r = j.at("quaternion_wxyz");
    by_name_nom[q.at("name").get<std::string>()] =
        Rigid3(Quat(r[0].get<double>(), r[1].get<double>(), r[2].get<double>(), r[3].get<double>()).normalized(),
               Vec3(t[0].get<double>(), t[1].get<double>(), t[2].get<double>()));
  }
  double sp = 0, spn = 0, sr = 0, srn = 0;
  int n = 0;
  for (const auto& p : ms_truth.sensors) {
    const auto e = by_name_est.find(p.name);
    const auto m = by_name_nom.find(p.name);
    if (e == by_name_est.end() || m == by_name_nom.end()) continue;
    const Rigid3& t = p.segment_from_sensor;
    sp += (e->second->segment_from_sensor.translation - t.translation).squaredNorm();
    spn += (m->second.translation - t.translation).squaredNorm();
    const double ae = e->second->segment_from_sensor.rotation.angularDistance(t.rotation) * 180.0 / M_PI;
    const double an = m->second.rotation.angularDistance(t.rotation) * 180.0 / M_PI;
    sr += ae * ae, srn += an * an, ++n;
  }
  if (n) {
    out.sensor_position_rms_mm = std::sqrt(sp / n) * 1e3, out.sensor_position_rms_mm_nominal = std::sqrt(spn / n) * 1e3;
    out.sensor_rotation_rms_deg = std::sqrt(sr / n), out.sensor_rotation_rms_deg_nominal = std::sqrt(srn / n);
  }
  return out;
}

}  // namespace closecap::evalreport
