#include "stages/eval_command/eval_report.h"

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>

#include "pipeline/eval/metrics.h"
#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "stages/eval_command/eval_actor.h"
#include "stages/eval_command/eval_io.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::evalreport {

using field_calibration::CalibrationPoint;
using field_calibration::FieldCorrection;
using nlohmann::json;
using ojson = nlohmann::ordered_json;

namespace {

Vec3 RotationVector(const Quat& q_in) {
  Quat q = q_in.normalized();
  if (q.w() < 0) q.coeffs() *= -1.0;
  Eigen::AngleAxisd aa(q);
  return aa.axis() * aa.angle();
}

double Rms(double sum_sq, int n) { return n > 0 ? std::sqrt(sum_sq / n) : 0.0; }

eval::TriangleMesh ToEvalMesh(const TriangleMesh& m, const Rigid3& world_from_mesh) {
  eval::TriangleMesh out;
  out.vertices.reserve(m.vertices.size());
  for (const auto& v : m.vertices) out.vertices.push_back(world_from_mesh.rotation * v + world_from_mesh.translation);
  out.faces = m.faces;
  return out;
}


// Field calibration of one session.
Result<FieldCalibrationEval> EvalFieldCalibration(const fs::path& stage_dir, const fs::path& gt_dir) {
  FieldCalibrationEval out;
  const fs::path corr_path = stage_dir / "correction.json";
  if (!Exists(corr_path)) return out;  // stage output missing: every figure null
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(corr_path));
  CLOSECAP_ASSIGN_OR_RETURN(FieldCorrection corr, FieldCorrection::FromJson(text, corr_path.string()));
  out.model = corr.model_name();
  CLOSECAP_ASSIGN_OR_RETURN(auto samples, ReadDistortionGrid(gt_dir / "distortion_grid.csv"));
  CLOSECAP_ASSIGN_OR_RETURN(FieldErrors e, MeasureCorrection(corr, samples));
  out.num_points = e.count;
  out.num_outside = e.outside;
  out.position_rms_mm_raw = e.position_rms_m_raw * 1e3;
  out.position_rms_mm_corrected = e.position_rms_m_corrected * 1e3;
  out.orientation_rms_deg_raw = e.orientation_rms_deg_raw;
  out.orientation_rms_deg_corrected = e.orientation_rms_deg_corrected;
  if (e.corrected_gauge_free && e.raw_gauge_free) {
    const auto& c = *e.corrected_gauge_free;
    const auto& r = *e.raw_gauge_free;
    out.true_from_corrected = c.gauge;
    out.gauge_translation_mm = c.gauge.translation.norm() * 1e3;
    out.gauge_rotation_deg = RotationErrorDeg(c.gauge.rotation, Quat::Identity());
    out.position_rms_mm_corrected_gauge_free = c.position_rms_m * 1e3;
    out.orientation_rms_deg_corrected_gauge_free = c.orientation_rms_deg;
    out.raw_gauge_translation_mm = r.gauge.translation.norm() * 1e3;
    out.raw_gauge_rotation_deg = RotationErrorDeg(r.gauge.rotation, Quat::Identity());
    out.position_rms_mm_raw_gauge_free = r.position_rms_m * 1e3;
    out.orientation_rms_deg_raw_gauge_free = r.orientation_rms_deg;
  }

  // The LOPO figure of the stage's own linear fit, for the table.
  if (Exists(stage_dir / "qa.json")) {
    auto qa = ReadJson(stage_dir / "qa.json");
    if (qa.ok() && qa->contains("models"))
      for (const auto& m : (*qa)["models"])
        if (m.value("name", "") == "linear" && m.value("ok", false) && m.contains("lopo_position_rms_mm"))
          out.linear_lopo_position_rms_mm = m["lopo_position_rms_mm"].get<double>();
  }

  // Linear baseline: refit on the same calibration points, measure on the same grid points.
  auto points = RebuildCalibrationPoints(gt_dir);
  if (points.ok()) {
    field_calibration::FieldCorrectionOptions o;
    o.model = "linear";
    auto lin = FieldCorrection::Fit(*points, o);
    if (lin.ok()) {
      CLOSECAP_ASSIGN_OR_RETURN(FieldErrors le, MeasureCorrection(*lin, samples, &corr));
      out.linear_baseline_position_rms_mm = le.position_rms_m_corrected * 1e3;
      out.baseline_source = "linear model refitted on the rebuilt calibration points, same grid points";
    } else {
      out.baseline_source = "linear refit failed: " + lin.status().ToString();
    }
  } else {
    out.baseline_source = "calibration points not rebuilt: " + points.status().ToString();
  }
  if (!out.linear_baseline_position_rms_mm && out.linear_lopo_position_rms_mm) {
    out.linear_baseline_position_rms_mm = out.linear_lopo_position_rms_mm;
    out.baseline_source += "; using qa.json's LOPO figure of the linear model instead";
  }
  return out;
}

Result<WorldAlignmentEval> EvalWorldAlignment(const fs::path& stage_dir, const fs::path& gt_dir,
                                              const std::optional<Rigid3>& true_from_corrected) {
  WorldAlignmentEval out;
  const fs::path path = stage_dir / "world.json";
  if (!Exists(path)) return out;
  CLOSECAP_ASSIGN_OR_RETURN(json j, ReadJson(path));
  CLOSECAP_ASSIGN_OR_RETURN(json scene, ReadJson(gt_dir / "scene.json"));
  if (!scene.contains("world_from_transmitter"))
    return DataLoss((gt_dir / "scene.json").string() + ": no world_from_transmitter");
  CLOSECAP_ASSIGN_OR_RETURN(Rigid3 truth, GtPose(scene["world_from_transmitter"], (gt_dir / "scene.json").string()));
  // world_alignment maps the frame its landmarks were measured in: the corrected
  // one when the session has a field correction (world.json says so per landmark).
  bool corrected = false;
  if (j.contains("landmarks") && j["landmarks"].is_array())
    for (const auto& l : j["landmarks"]) corrected = corrected || l.value("field_corrected", false);
  if (corrected && true_from_corrected) {
    truth = truth * *true_from_corrected;
    out.against_corrected_frame = true;
  }
  Quat q;
  Vec3 t;
  try {
    const json& w = j.at("world_from_magnetic");
    // The world_alignment stage writes quaternion_wxyz / translation_m.
    const json& r = w.contains("quaternion_wxyz") ? w.at("quaternion_wxyz")
                    : w.contains("rotation")      ? w.at("rotation")
                                                  : w.at("rotation_wxyz");
    q = Quat(r.at(0).get<double>(), r.at(1).get<double>(), r.at(2).get<double>(), r.at(3).get<double>());
    const json& tr = w.contains("translation_m") ? w.at("translation_m") : w.at("translation");
    t = Vec3(tr.at(0).get<double>(), tr.at(1).get<double>(), tr.at(2).get<double>());
  } catch (const std::exception& e) {
    return DataLoss(path.string() + ": expected world_from_magnetic {scale, rotation [w,x,y,z], translation}: " +
                    e.what());
  }
  out.translation_error_mm = (t - truth.translation).norm() * 1e3;
  out.rotation_error_deg = RotationErrorDeg(q, truth.rotation);
  return out;
}

// Missing stage output or a truth without the Kinect's true parameters: every figure null.
Result<CameraIntrinsicsEval> EvalCameraIntrinsics(const fs::path& stage_dir, const fs::path& gt_dir) {
  CameraIntrinsicsEval out;
  const fs::path path = stage_dir / "intrinsics.yaml";
  if (!Exists(path)) return out;
  CLOSECAP_ASSIGN_OR_RETURN(json scene, ReadJson(gt_dir / "scene.json"));
  if (!scene.contains("kinect") || !scene["kinect"].contains("fx")) return out;
  const json& k = scene["kinect"];
  try {
    const YAML::Node y = YAML::LoadFile(path.string());
    auto num = [&](const char* key, double def) { return y[key] ? y[key].as<double>() : def; };
    const json nominal = k.contains("nominal") ? k["nominal"] : k;
    const double fx = k["fx"], fy = k["fy"], cx = k["cx"], cy = k["cy"];
    auto focal = [&](double efx, double efy) {
      return 100.0 * std::max(std::abs(efx / fx - 1.0), std::abs(efy / fy - 1.0));
    };
    out.focal_error_percent = focal(num("fx", 0), num("fy", 0));
    out.principal_point_error_px = std::hypot(num("cx", 0) - cx, num("cy", 0) - cy);
    out.focal_error_percent_nominal = focal(nominal.value("fx", fx), nominal.value("fy", fy));
    out.principal_point_error_px_nominal = std::hypot(nominal.value("cx", cx) - cx, nominal.value("cy", cy) - cy);
    const double k1_true = k.contains("distortion") ? k["distortion"][0].get<double>() : 0.0;
    const double k1 = y["distortion"] && y["distortion"].size() > 0 ? y["distortion"][0].as<double>() : 0.0;
    out.k1_error = std::abs(k1 - k1_true);
    out.k1_error_nominal = std::abs(k1_true);
    const double ds_true = k.value("depth_scale", 0.001);
    out.depth_scale_error_percent = 100.0 * std::abs(num("depth_scale", 0.001) / ds_true - 1.0);
    out.depth_scale_error_percent_nominal = 100.0 * std::abs(0.001 / ds_true - 1.0);
    Vec3 reg_true = Vec3::Zero(), reg = Vec3::Zero();
    if (k.contains("registration_px")) reg_true = Vec3(k["registration_px"][0], k["registration_px"][1], 0);
    if (y["depth_registration_px"] && y["depth_registration_px"].size() == 2)
      reg = Vec3(y["depth_registration_px"][0].as<double>(), y["depth_registration_px"][1].as<double>(), 0);
    out.registration_error_px = (reg - reg_true).norm();
    out.registration_error_px_nominal = reg_true.norm();
  } catch (const std::exception& e) {
    return DataLoss(path.string() + ": cannot read the calibrated intrinsics: " + e.what());
  }
  return out;
}

Result<ObjectEval> EvalObject(const fs::path& object_dir, const fs::path& gt_dir, const std::string& id,
                              const json& scene) {
  ObjectEval out;
  const fs::path cloud_path = object_dir / "scan_fusion" / "cloud.ply";
  const fs::path mesh_path = object_dir / "poisson_mesh" / "mesh.ply";
  const bool have_cloud = Exists(cloud_path), have_mesh = Exists(mesh_path);
  if (!have_cloud && !have_mesh) return out;
  // The true mesh placed where it stood during its scan (the clouds are in the world frame).
  CLOSECAP_ASSIGN_OR_RETURN(Rigid3 world_from_object, GtScanWorldFromObject(gt_dir, id));
  CLOSECAP_ASSIGN_OR_RETURN(TriangleMesh truth_ply, ReadPlyMesh(GtObjectMeshPath(gt_dir, scene, id)));
  eval::TriangleMesh truth = ToEvalMesh(truth_ply, world_from_object);
  if (have_cloud) {
    CLOSECAP_ASSIGN_OR_RETURN(PointCloud cloud, ReadPlyPointCloud(cloud_path));
    if (cloud.points.empty()) return DataLoss(cloud_path.string() + ": empty point cloud");
    CLOSECAP_ASSIGN_OR_RETURN(eval::DistanceStats d, eval::CloudToMesh(cloud.points, truth));
    out.cloud_median_mm = d.median * 1e3;
    out.cloud_p95_mm = d.p95 * 1e3;
    CLOSECAP_ASSIGN_OR_RETURN(double c, eval::Completeness(truth, cloud.points));
    out.cloud_completeness = c;
  }
  if (have_mesh) {
    CLOSECAP_ASSIGN_OR_RETURN(TriangleMesh mesh_ply, ReadPlyMesh(mesh_path));
    if (mesh_ply.faces.empty()) return DataLoss(mesh_path.string() + ": mesh without faces");
    eval::TriangleMesh mesh = ToEvalMesh(mesh_ply, Rigid3());
    // Against the truth's outer surface (its hidden inner faces excluded; eval_report.h).
    CLOSECAP_ASSIGN_OR_RETURN(eval::MeshDistance md, CompareWithOuterSurface(mesh, truth));
    out.mesh_chamfer_mm = md.chamfer * 1e3;
    out.mesh_hausdorff_mm = md.hausdorff * 1e3;
    out.watertight = eval::CheckWatertight(mesh).watertight();
  }
  return out;
}

ojson Fig(const Figure& f) { return f ? ojson(*f) : ojson(nullptr); }

std::string Cell(const Figure& f, int decimals) {
  if (!f) return "missing";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, *f);
  return buf;
}

}  // namespace

namespace {

// Moller-Trumbore: does the ray o + t d (t > tmin) hit triangle (a, b, c)?
bool RayHits(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, const Vec3& c, double tmin) {
  const Vec3 e1 = b - a, e2 = c - a;
  const Vec3 pv = d.cross(e2);
  const double det = e1.dot(pv);
  if (std::abs(det) < 1e-18) return false;
  const double inv = 1.0 / det;
  const Vec3 tv = o - a;
  const double u = tv.dot(pv) * inv;
  if (u < 0 || u > 1) return false;
  const Vec3 qv = tv.cross(e1);
  const double v = d.dot(qv) * inv;
  if (v < 0 || u + v > 1) return false;
  return e2.dot(qv) * inv > tmin;
}

}  // namespace

Status OuterSurfaceOptions::Check() const {
  if (samples < 1) return InvalidArgument("OuterSurfaceOptions.samples must be >= 1");
  if (rays < 1) return InvalidArgument("OuterSurfaceOptions.rays must be >= 1");
  return Status::Ok();
}

std::vector<Vec3> OuterSurfaceSamples(const eval::TriangleMesh& truth, const OuterSurfaceOptions& o, int* hidden) {
  std::vector<int> face_of;
  std::vector<Vec3> samples = eval::SampleSurface(truth, o.samples, o.seed + 1, &face_of);
  // Fixed directions: a Fibonacci sphere (deterministic, even).
  std::vector<Vec3> dirs;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < o.rays; ++i) {
    double z = 1.0 - 2.0 * (i + 0.5) / o.rays, r = std::sqrt(std::max(0.0, 1.0 - z * z));
    dirs.emplace_back(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  double scale = 0;
  for (const auto& v : truth.vertices) scale = std::max(scale, v.cwiseAbs().maxCoeff());
  const double eps = 1e-7 * std::max(1.0, scale);
  std::vector<Vec3> out;
  int dropped = 0;
  for (size_t s = 0; s < samples.size(); ++s) {
    const int f = face_of[s];
    Vec3 n = (truth.Corner(f, 1) - truth.Corner(f, 0)).cross(truth.Corner(f, 2) - truth.Corner(f, 0));
    n = n.norm() > 0 ? Vec3(n.normalized()) : Vec3::UnitZ();
    auto escapes = [&](const Vec3& d) {
      const Vec3 origin = samples[s] + d * eps;
      for (size_t g = 0; g < truth.faces.size(); ++g) {
        if (static_cast<int>(g) == f) continue;
        const auto& t = truth.faces[g];
        if (RayHits(origin, d, truth.vertices[t[0]], truth.vertices[t[1]], truth.vertices[t[2]], 0.0)) return false;
      }
      return true;
    };
    bool outer = escapes(n) || escapes(-n);
    for (size_t k = 0; k < dirs.size() && !outer; ++k) outer = escapes(dirs[k]);
    if (outer) out.push_back(samples[s]);
    else ++dropped;
  }
  if (hidden) *hidden = dropped;
  return out;
}

Result<eval::MeshDistance> CompareWithOuterSurface(const eval::TriangleMesh& mesh, const eval::TriangleMesh& truth,
                                                   const OuterSurfaceOptions& o) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  if (mesh.faces.empty() || truth.faces.empty()) return InvalidArgument("CompareWithOuterSurface: empty mesh");
  eval::TriangleTree mesh_tree(mesh), truth_tree(truth);
  std::vector<double> a, b;
  for (const auto& p : eval::SampleSurface(mesh, o.samples, o.seed)) a.push_back(truth_tree.Closest(p).distance);
  for (const auto& p : OuterSurfaceSamples(truth, o)) b.push_back(mesh_tree.Closest(p).distance);
  if (b.empty()) return FailedPrecondition("CompareWithOuterSurface: the truth has no outer surface samples");
  eval::MeshDistance r;
  r.a_to_b = eval::Summarize(a);
  r.b_to_a = eval::Summarize(b);
  r.chamfer = 0.5 * (r.a_to_b.mean + r.b_to_a.mean);
  r.hausdorff = std::max(r.a_to_b.max, r.b_to_a.max);
  return r;
}

Result<std::vector<FieldTruthSample>> ReadDistortionGrid(const fs::path& csv) {
  CLOSECAP_ASSIGN_OR_RETURN(auto rows, ReadNumericCsv(csv, {"x", "y", "z", "dx", "dy", "dz", "rx", "ry", "rz"}));
  if (rows.empty()) return DataLoss(csv.string() + ": no grid points");
  std::vector<FieldTruthSample> out;
  out.reserve(rows.size());
  for (const auto& r : rows) {
    Vec3 p(r.at("x"), r.at("y"), r.at("z"));
    Vec3 d(r.at("dx"), r.at("dy"), r.at("dz"));
    Vec3 w(r.at("rx"), r.at("ry"), r.at("rz"));
    Quat err = w.norm() > 0 ? Quat(Eigen::AngleAxisd(w.norm(), w.normalized())) : Quat::Identity();
    FieldTruthSample s;
    s.true_pose = Rigid3(Quat::Identity(), p);
    s.distorted_pose = Rigid3(err, p + d);  // reported = exp(r) * true
    out.push_back(s);
  }
  return out;
}

Result<FieldErrors> MeasureCorrection(const FieldCorrection& correction, const std::vector<FieldTruthSample>& samples,
                                      const FieldCorrection* volume_of) {
  if (!correction.valid()) return InvalidArgument("MeasureCorrection: empty correction");
  const FieldCorrection& vol = volume_of ? *volume_of : correction;
  FieldErrors e;
  double sp_raw = 0, sp_cor = 0, so_raw = 0, so_cor = 0;
  std::vector<Rigid3> raw_in, cor_in, true_in;
  for (const auto& s : samples) {
    if (!vol.Inside(s.distorted_pose.translation)) {
      ++e.outside;
      continue;
    }
    Rigid3 c = correction.Apply(s.distorted_pose).pose;
    raw_in.push_back(s.distorted_pose);
    cor_in.push_back(c);
    true_in.push_back(s.true_pose);
    ++e.count;
    sp_raw += (s.distorted_pose.translation - s.true_pose.translation).squaredNorm();
    sp_cor += (c.translation - s.true_pose.translation).squaredNorm();
    so_raw += std::pow(RotationErrorDeg(s.distorted_pose.rotation, s.true_pose.rotation), 2);
    so_cor += std::pow(RotationErrorDeg(c.rotation, s.true_pose.rotation), 2);
  }
  if (e.count == 0)
    return FailedPrecondition("no ground-truth sample lies inside the calibrated volume (" +
                              std::to_string(e.outside) + " outside)");
  e.position_rms_m_raw = Rms(sp_raw, e.count);
  e.position_rms_m_corrected = Rms(sp_cor, e.count);
  e.orientation_rms_deg_raw = Rms(so_raw, e.count);
  e.orientation_rms_deg_corrected = Rms(so_cor, e.count);
  if (e.count >= 3) {
    auto r = FitGaugeAndMeasure(raw_in, true_in);
    auto c = FitGaugeAndMeasure(cor_in, true_in);
    if (r.ok()) e.raw_gauge_free = *r;
    if (c.ok()) e.corrected_gauge_free = *c;
  }
  return e;
}

Result<GaugeFreeErrors> FitGaugeAndMeasure(const std::vector<Rigid3>& estimate, const std::vector<Rigid3>& truth) {
  if (estimate.size() != truth.size()) return InvalidArgument("FitGaugeAndMeasure: sizes differ");
  if (estimate.size() < 3) return InvalidArgument("FitGaugeAndMeasure: fewer than 3 points");
  const int n = static_cast<int>(estimate.size());
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (int i = 0; i < n; ++i) src.col(i) = estimate[i].translation, dst.col(i) = truth[i].translation;
  const Eigen::Matrix4d m = Eigen::umeyama(src, dst, /*with_scaling=*/false);
  GaugeFreeErrors g;
  g.gauge = Rigid3(Quat(Eigen::Matrix3d(m.topLeftCorner<3, 3>())).normalized(), Vec3(m.topRightCorner<3, 1>()));
  double sp = 0, so = 0;
  for (int i = 0; i < n; ++i) {
    const Rigid3 a = g.gauge * estimate[i];
    sp += (a.translation - truth[i].translation).squaredNorm();
    so += std::pow(RotationErrorDeg(a.rotation, truth[i].rotation), 2);
  }
  g.position_rms_m = Rms(sp, n);
  g.orientation_rms_deg = Rms(so, n);
  return g;
}

Result<std::vector<CalibrationPoint>> RebuildCalibrationPoints(const fs::path& gt_dir) {
  const fs::path session_dir = gt_dir.parent_path();
  std::vector<std::string> labels;
  std::error_code ec;
  for (const auto& d : fs::directory_iterator(gt_dir / "recordings", ec)) {
    std::string name = d.path().filename().string();
    if (name.rfind("fieldcal_", 0) == 0 && Exists(d.path() / "sensors_static.csv")) labels.push_back(name);
  }
  if (ec) return IoError((gt_dir / "recordings").string() + ": " + ec.message());
  if (labels.empty()) return NotFound((gt_dir / "recordings").string() + ": no fieldcal_* recordings");
  std::sort(labels.begin(), labels.end());
  std::vector<CalibrationPoint> points;
  for (const auto& label : labels) {
    const fs::path truth_csv = gt_dir / "recordings" / label / "sensors_static.csv";
    CLOSECAP_ASSIGN_OR_RETURN(auto rows, ReadNumericCsv(truth_csv, {"station", "x", "y", "z", "qw", "qx", "qy", "qz"}));
    std::vector<tracker::TrackerSample> samples;
    tracker::ImportReport rep;
    CLOSECAP_RETURN_IF_ERROR(tracker::ImportRecording(session_dir, label, tracker::ImportOptions{}, &samples, &rep)
                                 .WithContext("rebuilding calibration points, recording " + label));
    std::sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.at("station") < b.at("station"); });
    int k = 0;
    for (const auto& r : rows) {
      const int st = static_cast<int>(r.at("station"));
      std::vector<Rigid3> poses;
      for (const auto& s : samples)
        if (s.station == st) poses.push_back(Rigid3(s.orientation, s.position_m));
      auto avg = field_calibration::AveragePoses(poses);
      if (!avg.ok()) return avg.status().WithContext("recording " + label + ", station " + std::to_string(st));
      CalibrationPoint cp;
      cp.position = label;
      cp.sensor = k++;
      cp.true_pose = Rigid3(Quat(r.at("qw"), r.at("qx"), r.at("qy"), r.at("qz")), Vec3(r.at("x"), r.at("y"), r.at("z")));
      cp.measured_pose = avg->pose;
      points.push_back(cp);
    }
  }
  return points;
}

// The skeleton_ik figures of every take and the field correction along the takes (eval_actor.h).
static Status FillActorFigures(const fs::path& db, const fs::path& gt_dir, SessionEval* s) {
  for (auto& [take, t] : s->takes) {
    auto a = EvalTakeActor(db / "takes" / take, gt_dir, take);
    if (!a.ok()) return a.status().WithContext("session " + s->id + ", take " + take);
    t.fingertip_rms_mm = a->fingertip_rms_mm;
    t.joint_position_rms_mm = a->joint_position_rms_mm;
    t.joint_angle_rms_deg = a->joint_angle_rms_deg;
    t.max_penetration_mm = a->max_penetration_mm;
    t.jitter_mm = a->jitter_mm;
    t.gt_jitter_mm = a->gt_jitter_mm;
    t.jitter_ratio = a->jitter_ratio;
    t.fast_fingertip_rms_mm = a->fast_fingertip_rms_mm;
  }
  auto f = EvalFieldAlongTakes(db, gt_dir);
  if (!f.ok()) return f.status().WithContext("session " + s->id + ", field calibration along the takes");
  auto& fc = s->field_calibration;
  fc.position_rms_mm_raw_takes = f->position_rms_mm_raw;
  fc.position_rms_mm_corrected_takes = f->position_rms_mm_corrected;
  fc.orientation_rms_deg_raw_takes = f->orientation_rms_deg_raw;
  fc.orientation_rms_deg_corrected_takes = f->orientation_rms_deg_corrected;
  fc.takes_samples_inside = f->inside;
  fc.takes_samples_outside = f->outside;
  return Status::Ok();
}

Status EvalTemplateAlignment(const fs::path& take_dir, const fs::path& gt_dir, const std::string& take,
                             TakeEval* out, std::map<std::string, TakeObjectPoseEval>* objects) {
  const fs::path poses_path = take_dir / "template_alignment" / "poses.json";
  if (!Exists(poses_path)) return Status::Ok();  // stage not run: figures stay missing
  CLOSECAP_ASSIGN_OR_RETURN(json poses, ReadJson(poses_path));
  const fs::path rec = gt_dir / "recordings" / take;
  CLOSECAP_ASSIGN_OR_RETURN(json info, ReadJson(rec / "info.json"));
  CLOSECAP_ASSIGN_OR_RETURN(auto cam_rows, ReadNumericCsv(rec / "camera.csv", {"index", "exposure_host_ns"}));
  CLOSECAP_ASSIGN_OR_RETURN(auto tf_rows, ReadNumericCsv(rec / "tracker_frames.csv", {"frame", "sample_host_ns"}));
  if (tf_rows.empty()) return DataLoss((rec / "tracker_frames.csv").string() + ": no rows");
  CLOSECAP_ASSIGN_OR_RETURN(
      Table gt_objects,
      ReadTable(rec / "objects.csv", {"object"}, {"frame", "object", "x", "y", "z", "qw", "qx", "qy", "qz"}));
  std::map<std::string, std::map<int64_t, Rigid3>> truth;  // object -> frame -> world_from_object
  {
    std::map<std::string, int> c;
    for (const char* n : {"frame", "x", "y", "z", "qw", "qx", "qy", "qz"}) c[n] = gt_objects.Col(n);
    for (size_t r = 0; r < gt_objects.rows.size(); ++r) {
      const auto& v = gt_objects.rows[r];
      truth[gt_objects.words[r].at(0)][static_cast<int64_t>(v[c["frame"]])] =
          Rigid3(Quat(v[c["qw"]], v[c["qx"]], v[c["qy"]], v[c["qz"]]), Vec3(v[c["x"]], v[c["y"]], v[c["z"]]));
    }
  }
  if (!poses.contains("objects") || !poses["objects"].is_object())
    return DataLoss(poses_path.string() + ": no \"objects\"");
  auto pose_of = [&](const json& j, const std::string& where) -> Result<Rigid3> {
    try {
      const auto& q = j.at("quaternion_wxyz");
      const auto& t = j.at("translation_m");
      return Rigid3(Quat(q.at(0).get<double>(), q.at(1).get<double>(), q.at(2).get<double>(), q.at(3).get<double>()),
                    Vec3(t.at(0).get<double>(), t.at(1).get<double>(), t.at(2).get<double>()));
    } catch (const std::exception& e) {
      return DataLoss(poses_path.string() + ": " + where + ": bad pose: " + e.what());
    }
  };
  auto worst = [](Figure& f, double v) { f = f ? std::max(*f, v) : v; };
  for (const auto& [id, o] : poses["objects"].items()) {
    // Truth time: the mean exposure of the Kinect frames used -> nearest tracker frame.
    double t_sum = 0;
    int n = 0;
    for (const auto& k : o.value("kinect_frames", json::array()))
      for (const auto& r : cam_rows)
        if (static_cast<int64_t>(r.at("index")) == k.get<int64_t>()) t_sum += r.at("exposure_host_ns"), ++n;
    if (n == 0) return DataLoss(poses_path.string() + ": object " + id + ": kinect_frames not in " +
                                (rec / "camera.csv").string());
    const double t = t_sum / n;
    int64_t frame = static_cast<int64_t>(tf_rows[0].at("frame"));
    double best = 1e300;
    for (const auto& r : tf_rows)
      if (std::abs(r.at("sample_host_ns") - t) < best) best = std::abs(r.at("sample_host_ns") - t), frame = r.at("frame");
    auto ti = truth.find(id);
    if (ti == truth.end() || ti->second.empty())
      return DataLoss((rec / "objects.csv").string() + ": no rows for object " + id);
    auto fi = ti->second.lower_bound(frame);
    if (fi == ti->second.end()) fi = std::prev(ti->second.end());
    const Rigid3 world_from_gt_take = fi->second;
    // The object's scan recording: the one whose info.json names the object.
    CLOSECAP_ASSIGN_OR_RETURN(Rigid3 world_from_gt_scan, GtScanWorldFromObject(gt_dir, id));
    CLOSECAP_ASSIGN_OR_RETURN(Rigid3 est_world_from_template, pose_of(o.value("world_from_object", json()), id));
    CLOSECAP_ASSIGN_OR_RETURN(Rigid3 est_template_from_marker, pose_of(o.value("object_from_marker", json()), id));
    const Rigid3 truth_world_from_template = world_from_gt_take * world_from_gt_scan.Inverse();
    TakeObjectPoseEval e;
    const Vec3 origin = world_from_gt_scan.translation;  // gt object origin in template coordinates
    e.translation_error_mm = (est_world_from_template * origin - truth_world_from_template * origin).norm() * 1e3;
    e.rotation_error_deg = RotationErrorDeg(est_world_from_template.rotation, truth_world_from_template.rotation);
    if (info.contains("object_from_marker") && info["object_from_marker"].contains(id)) {
      CLOSECAP_ASSIGN_OR_RETURN(Rigid3 gt_ofm, GtPose(info["object_from_marker"][id], (rec / "info.json").string()));
      const Rigid3 truth_template_from_marker = world_from_gt_scan * gt_ofm;
      e.offset_error_mm = (est_template_from_marker.translation - truth_template_from_marker.translation).norm() * 1e3;
      e.offset_rotation_error_deg =
          RotationErrorDeg(est_template_from_marker.rotation, truth_template_from_marker.rotation);
      worst(out->offset_error_mm, *e.offset_error_mm);
    }
    e.estimated_marker_in_template = est_template_from_marker.translation;
    e.method = o.value("method", "");
    e.prior = o.value("prior", "");
    e.confident = o.value("confident", false);
    worst(out->object_translation_error_mm, *e.translation_error_mm);
    worst(out->object_rotation_error_deg, *e.rotation_error_deg);
    (*objects)[id] = e;
  }
  return Status::Ok();
}

// The objects a take's gt "reattached" names (docs/eval.md): a list of ids, one id, {id: {...}} or true (then
// every object whose true marker moved >= 10 mm or 10 deg from the previous take). Per object, the gt's own
// previous pose when it gives one ("previous_object_from_marker"), else null.
static Result<std::vector<std::pair<std::string, json>>> ReattachedObjects(const json& r, const json& info,
                                                                         const json* previous_info,
                                                                         const std::string& where) {
  std::vector<std::pair<std::string, json>> out;
  if (r.is_string()) {
    out.push_back({r.get<std::string>(), json()});
  } else if (r.is_array()) {
    for (const auto& o : r) {
      if (o.is_string()) out.push_back({o.get<std::string>(), json()});
      else if (o.is_object() && o.contains("object")) out.push_back({o["object"].get<std::string>(), o});
      else return DataLoss(where + ": \"reattached\": expected object ids, got " + o.dump());
    }
  } else if (r.is_object()) {
    for (const auto& [id, v] : r.items()) out.push_back({id, v});
  } else if (r.is_boolean()) {
    if (r.get<bool>() && previous_info && info.contains("object_from_marker"))
      for (const auto& [id, p] : info["object_from_marker"].items()) {
        if (!(*previous_info).contains("object_from_marker") || !(*previous_info)["object_from_marker"].contains(id))
          continue;
        CLOSECAP_ASSIGN_OR_RETURN(Rigid3 now, GtPose(p, where));
        CLOSECAP_ASSIGN_OR_RETURN(Rigid3 before, GtPose((*previous_info)["object_from_marker"][id], where));
        if ((now.translation - before.translation).norm() >= 0.010 ||
            RotationErrorDeg(now.rotation, before.rotation) >= 10.0)
          out.push_back({id, json()});
      }
  } else if (!r.is_null()) {
    return DataLoss(where + ": \"reattached\": unexpected " + r.dump());
  }
  return out;
}

static Status FillTakesSummary(const fs::path& gt_dir, SessionEval* s) {
  TakesSummary& sum = s->takes_summary;
  for (const auto& [take, objects] : s->take_object_poses)
    for (const auto& [id, e] : objects) {
      if (!e.translation_error_mm || !e.rotation_error_deg) continue;
      ++sum.pairs;
      if (*e.translation_error_mm <= kPairPositionMm && *e.rotation_error_deg <= kPairRotationDeg) ++sum.pairs_within;
      if (e.offset_error_mm && (!sum.worst_offset_error_mm || *e.offset_error_mm > *sum.worst_offset_error_mm)) {
        sum.worst_offset_error_mm = *e.offset_error_mm;
        sum.worst_offset_at = take + " " + id;
      }
    }
  if (sum.pairs > 0) sum.fraction_within = static_cast<double>(sum.pairs_within) / sum.pairs;
  // Re-attached sensors: takes in name order (t01, t02, ...). The previous mounting of an object is the one
  // of the latest earlier take that holds it, else the one of its object scan.
  std::map<std::string, std::pair<std::string, json>> last_mount;  // object -> (take, object_from_marker)
  std::set<std::string> already;  // objects tools/synth's cumulative reattached_objects listed before
  for (const auto& [take, t] : s->takes) {
    const fs::path info_path = gt_dir / "recordings" / take / "info.json";
    CLOSECAP_ASSIGN_OR_RETURN(json info, ReadJson(info_path));
    std::vector<std::pair<std::string, json>> objects;
    if (info.contains("reattached")) {
      json previous_info = json::object();
      previous_info["object_from_marker"] = json::object();
      for (const auto& [id, m] : last_mount) previous_info["object_from_marker"][id] = m.second;
      CLOSECAP_ASSIGN_OR_RETURN(objects,
                                ReattachedObjects(info["reattached"], info, &previous_info, info_path.string()));
    }
    // tools/synth writes reattached_objects: every object whose sensor was re-attached before or at this take
    // (cumulative): the re-attachment is at the first take that lists it.
    if (info.contains("reattached_objects")) {
      if (!info["reattached_objects"].is_array())
        return DataLoss(info_path.string() + ": \"reattached_objects\" is not a list");
      for (const auto& o : info["reattached_objects"]) {
        if (!o.is_string()) return DataLoss(info_path.string() + ": \"reattached_objects\": not an object id: " + o.dump());
        const std::string id = o.get<std::string>();
        if (already.insert(id).second) {
          bool listed = false;
          for (const auto& [known, d] : objects) listed |= known == id;
          if (!listed) objects.push_back({id, json()});
        }
      }
    }
    for (const auto& [id, detail] : objects) {
      ReattachEval r;
      r.take = take;
      r.object = id;
      if (!info.contains("object_from_marker") || !info["object_from_marker"].contains(id))
        return DataLoss(info_path.string() + ": re-attached object " + id + " has no object_from_marker");
      CLOSECAP_ASSIGN_OR_RETURN(Rigid3 now, GtPose(info["object_from_marker"][id], info_path.string()));
      std::optional<Rigid3> before;
      if (detail.is_object() && detail.contains("previous_object_from_marker")) {
        CLOSECAP_ASSIGN_OR_RETURN(Rigid3 b, GtPose(detail["previous_object_from_marker"], info_path.string()));
        before = b;
        r.previous_take = detail.value("previous_take", std::string("(gt previous_object_from_marker)"));
      } else if (auto m = last_mount.find(id); m != last_mount.end()) {
        CLOSECAP_ASSIGN_OR_RETURN(Rigid3 b, GtPose(m->second.second, info_path.string()));
        before = b;
        r.previous_take = m->second.first;
      } else {
        // No earlier take: the mounting during the object's scan.
        std::error_code ec;
        std::vector<fs::path> dirs;
        for (const auto& d : fs::directory_iterator(gt_dir / "recordings", ec)) dirs.push_back(d.path());
        std::sort(dirs.begin(), dirs.end());
        for (const auto& d : dirs) {
          if (before || !Exists(d / "info.json")) continue;
          CLOSECAP_ASSIGN_OR_RETURN(json si, ReadJson(d / "info.json"));
          if (si.value("kind", "") == "object_scan" && si.value("object", "") == id && si.contains("object_from_marker")) {
            CLOSECAP_ASSIGN_OR_RETURN(Rigid3 b, GtPose(si["object_from_marker"], (d / "info.json").string()));
            before = b;
            r.previous_take = d.filename().string();
          }
        }
      }
      if (!before)
        return DataLoss(info_path.string() + ": re-attached object " + id +
                        ": no earlier take, object scan or previous_object_from_marker gives its previous mounting");
      auto ti = s->take_object_poses.find(take);
      if (ti != s->take_object_poses.end()) {
        auto oi = ti->second.find(id);
        if (oi != ti->second.end() && oi->second.estimated_marker_in_template) {
          CLOSECAP_ASSIGN_OR_RETURN(Rigid3 scan, GtScanWorldFromObject(gt_dir, id));
          const Vec3 est = *oi->second.estimated_marker_in_template;
          r.distance_to_new_mm = (est - scan * now.translation).norm() * 1e3;
          r.distance_to_previous_mm = (est - scan * before->translation).norm() * 1e3;
          r.found = *r.distance_to_new_mm < *r.distance_to_previous_mm;
        }
      }
      sum.reattached.push_back(r);
    }
    if (info.contains("object_from_marker") && info["object_from_marker"].is_object())
      for (const auto& [id, m] : info["object_from_marker"].items()) last_mount[id] = {take, m};
  }
  return Status::Ok();
}

Result<SessionEval> EvaluateSession(const fs::path& output_dir, const fs::path& gt_dir, const std::string& session) {
  SessionEval s;
  s.id = session;
  const fs::path db = output_dir / "database" / session;
  CLOSECAP_ASSIGN_OR_RETURN(s.field_calibration, EvalFieldCalibration(db / "field_calibration", gt_dir));
  CLOSECAP_ASSIGN_OR_RETURN(s.world_alignment,
                            EvalWorldAlignment(db / "world_alignment", gt_dir, s.field_calibration.true_from_corrected));
  CLOSECAP_ASSIGN_OR_RETURN(s.camera_intrinsics, EvalCameraIntrinsics(db / "camera_intrinsics", gt_dir));
  CLOSECAP_ASSIGN_OR_RETURN(s.actor_calibration, EvalActorCalibration(db / "actor_calibration", gt_dir));
  CLOSECAP_ASSIGN_OR_RETURN(json scene, ReadJson(gt_dir / "scene.json"));
  std::set<std::string> objects;
  if (scene.contains("objects"))
    for (const auto& o : scene["objects"]) objects.insert(o.value("id", ""));
  std::error_code ec;
  for (const auto& d : fs::directory_iterator(db / "objects", ec)) objects.insert(d.path().filename().string());
  objects.erase("");
  for (const auto& o : objects) {
    auto r = EvalObject(db / "objects" / o, gt_dir, o, scene);
    if (!r.ok()) return r.status().WithContext("session " + session + ", object " + o);
    s.objects[o] = *r;
  }
  // Takes: every take of gt/; figures from the take stages that ran (missing otherwise).
  for (const auto& d : fs::directory_iterator(gt_dir / "recordings", ec)) {
    if (!Exists(d.path() / "info.json")) continue;
    auto info = ReadJson(d.path() / "info.json");
    if (!info.ok()) return info.status();
    if (info->value("kind", "") == "take") s.takes[d.path().filename().string()] = TakeEval{};
  }
  for (auto& [id, t] : s.takes) {
    Status st = EvalTemplateAlignment(db / "takes" / id, gt_dir, id, &t, &s.take_object_poses[id]);
    if (!st.ok()) return st.WithContext("session " + session + ", take " + id);
    if (s.take_object_poses[id].empty()) s.take_object_poses.erase(id);
  }
  CLOSECAP_RETURN_IF_ERROR(FillActorFigures(db, gt_dir, &s));
  CLOSECAP_RETURN_IF_ERROR(FillTakesSummary(gt_dir, &s).WithContext("session " + session + ", takes summary"));
  return s;
}

namespace {

std::string Num(double v, int decimals = 3) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

TargetCheck AtMost(const std::string& item, const std::string& metric, const Figure& v, double bound,
                   const std::string& note = "") {
  TargetCheck c{item, metric, v, "<= " + Num(bound, bound == std::floor(bound) ? 0 : 3) + note, std::nullopt};
  if (v) c.ok = *v <= bound;
  return c;
}

std::string Key(const std::string& item, const std::string& metric) { return item + "\x1f" + metric; }

}  // namespace

std::vector<TargetCheck> Checks(const SessionEval& s) {
  std::vector<TargetCheck> out;
  const auto& f = s.field_calibration;
  {
    // corrected <= raw/5 and <= 2 mm, both gauge-free (like with like).
    TargetCheck c{"field_calibration", "position_rms_mm_corrected_gauge_free", f.position_rms_mm_corrected_gauge_free,
                  "<= 2 and <= raw_gauge_free/5", std::nullopt};
    if (f.position_rms_mm_raw_gauge_free) {
      const double bound = std::min(kFieldPositionMm, *f.position_rms_mm_raw_gauge_free / kFieldImprovement);
      c.target = "<= " + Num(bound) + " (min(2, raw_gauge_free/5))";
      if (c.value) c.ok = *c.value <= bound;
    }
    out.push_back(c);
    TargetCheck o{"field_calibration", "orientation_rms_deg_corrected_gauge_free",
                  f.orientation_rms_deg_corrected_gauge_free, "<= raw_gauge_free", std::nullopt};
    if (f.orientation_rms_deg_raw_gauge_free) {
      o.target = "<= " + Num(*f.orientation_rms_deg_raw_gauge_free) + " (raw_gauge_free)";
      if (o.value) o.ok = *o.value <= *f.orientation_rms_deg_raw_gauge_free;
    }
    out.push_back(o);
  }
  out.push_back(AtMost("world_alignment", "translation_error_mm", s.world_alignment.translation_error_mm, kWorldMm));
  out.push_back(AtMost("world_alignment", "rotation_error_deg", s.world_alignment.rotation_error_deg, kWorldDeg));
  for (const auto& [take, objects] : s.take_object_poses)
    for (const auto& [id, e] : objects) {
      const std::string item = "take " + take + " " + id;
      out.push_back(AtMost(item, "translation_error_mm", e.translation_error_mm, kPairPositionMm));
      out.push_back(AtMost(item, "rotation_error_deg", e.rotation_error_deg, kPairRotationDeg));
      out.push_back(AtMost(item, "offset_error_mm", e.offset_error_mm, kOffsetMm));
    }
  const auto& sum = s.takes_summary;
  {
    TargetCheck c{"takes", "fraction_within_5mm_3deg", sum.fraction_within, ">= 0.95", std::nullopt};
    if (c.value) c.ok = *c.value >= kPairFraction;
    out.push_back(c);
  }
  out.push_back(AtMost("takes", "worst_offset_error_mm", sum.worst_offset_error_mm, kOffsetMm));
  for (const auto& r : sum.reattached) {
    TargetCheck c{"take " + r.take + " " + r.object, "reattached_sensor_found",
                  r.found ? Figure(*r.found ? 1.0 : 0.0) : Figure(), "found", r.found};
    out.push_back(c);
  }
  return out;
}

std::string ToJson(const std::vector<SessionEval>& sessions) {
  ojson root;
  root["sessions"] = ojson::object();
  for (const auto& s : sessions) {
    ojson j;
    const auto& f = s.field_calibration;
    j["field_calibration"] = {{"position_rms_mm_raw", Fig(f.position_rms_mm_raw)},
                              {"position_rms_mm_corrected", Fig(f.position_rms_mm_corrected)},
                              {"linear_baseline_position_rms_mm", Fig(f.linear_baseline_position_rms_mm)},
                              {"orientation_rms_deg_raw", Fig(f.orientation_rms_deg_raw)},
                              {"orientation_rms_deg_corrected", Fig(f.orientation_rms_deg_corrected)},
                              {"gauge_translation_mm", Fig(f.gauge_translation_mm)},
                              {"gauge_rotation_deg", Fig(f.gauge_rotation_deg)},
                              {"position_rms_mm_corrected_gauge_free", Fig(f.position_rms_mm_corrected_gauge_free)},
                              {"orientation_rms_deg_corrected_gauge_free",
                               Fig(f.orientation_rms_deg_corrected_gauge_free)},
                              {"raw_gauge_translation_mm", Fig(f.raw_gauge_translation_mm)},
                              {"raw_gauge_rotation_deg", Fig(f.raw_gauge_rotation_deg)},
                              {"position_rms_mm_raw_gauge_free", Fig(f.position_rms_mm_raw_gauge_free)},
                              {"orientation_rms_deg_raw_gauge_free", Fig(f.orientation_rms_deg_raw_gauge_free)},
                              {"position_rms_mm_raw_takes", Fig(f.position_rms_mm_raw_takes)},
                              {"position_rms_mm_corrected_takes", Fig(f.position_rms_mm_corrected_takes)},
                              {"orientation_rms_deg_raw_takes", Fig(f.orientation_rms_deg_raw_takes)},
                              {"orientation_rms_deg_corrected_takes", Fig(f.orientation_rms_deg_corrected_takes)}};
    {
      const auto& a = s.actor_calibration;
      j["actor_calibration"] = {{"bones", a.bones},
                                {"bone_rms_mm", Fig(a.bone_rms_mm)},
                                {"bone_rms_mm_nominal", Fig(a.bone_rms_mm_nominal)},
                                {"observed_bones", a.observed_bones},
                                {"observed_bone_rms_mm", Fig(a.observed_bone_rms_mm)},
                                {"observed_bone_rms_mm_nominal", Fig(a.observed_bone_rms_mm_nominal)},
                                {"sensor_position_rms_mm", Fig(a.sensor_position_rms_mm)},
                                {"sensor_position_rms_mm_nominal", Fig(a.sensor_position_rms_mm_nominal)},
                                {"sensor_rotation_rms_deg", Fig(a.sensor_rotation_rms_deg)},
                                {"sensor_rotation_rms_deg_nominal", Fig(a.sensor_rotation_rms_deg_nominal)}};
    }
    {
      const auto& c = s.camera_intrinsics;
      j["camera_intrinsics"] = {
          {"focal_error_percent", Fig(c.focal_error_percent)},
          {"focal_error_percent_nominal", Fig(c.focal_error_percent_nominal)},
          {"principal_point_error_px", Fig(c.principal_point_error_px)},
          {"principal_point_error_px_nominal", Fig(c.principal_point_error_px_nominal)},
          {"k1_error", Fig(c.k1_error)},
          {"k1_error_nominal", Fig(c.k1_error_nominal)},
          {"depth_scale_error_percent", Fig(c.depth_scale_error_percent)},
          {"depth_scale_error_percent_nominal", Fig(c.depth_scale_error_percent_nominal)},
          {"registration_error_px", Fig(c.registration_error_px)},
          {"registration_error_px_nominal", Fig(c.registration_error_px_nominal)}};
    }
    j["world_alignment"] = {{"translation_error_mm", Fig(s.world_alignment.translation_error_mm)},
                            {"rotation_error_deg", Fig(s.world_alignment.rotation_error_deg)}};
    j["objects"] = ojson::object();
    for (const auto& [id, o] : s.objects)
      j["objects"][id] = {{"cloud_median_mm", Fig(o.cloud_median_mm)},
                          {"cloud_p95_mm", Fig(o.cloud_p95_mm)},
                          {"cloud_completeness", Fig(o.cloud_completeness)},
                          {"mesh_chamfer_mm", Fig(o.mesh_chamfer_mm)},
                          {"mesh_hausdorff_mm", Fig(o.mesh_hausdorff_mm)},
                          {"watertight", o.watertight ? ojson(*o.watertight) : ojson(nullptr)}};
    j["takes"] = ojson::object();
    for (const auto& [id, t] : s.takes)
      j["takes"][id] = {{"object_translation_error_mm", Fig(t.object_translation_error_mm)},
                        {"object_rotation_error_deg", Fig(t.object_rotation_error_deg)},
                        {"offset_error_mm", Fig(t.offset_error_mm)},
                        {"fingertip_rms_mm", Fig(t.fingertip_rms_mm)},
                        {"joint_position_rms_mm", Fig(t.joint_position_rms_mm)},
                        {"joint_angle_rms_deg", Fig(t.joint_angle_rms_deg)},
                        {"max_penetration_mm", Fig(t.max_penetration_mm)},
                        {"jitter_mm", Fig(t.jitter_mm)},
                        {"gt_jitter_mm", Fig(t.gt_jitter_mm)},
                        {"jitter_ratio", Fig(t.jitter_ratio)},
                        {"fast_fingertip_rms_mm", Fig(t.fast_fingertip_rms_mm)}};
    const auto& sum = s.takes_summary;
    ojson reattached = ojson::array();
    for (const auto& r : sum.reattached)
      reattached.push_back({{"take", r.take},
                            {"object", r.object},
                            {"previous_take", r.previous_take},
                            {"distance_to_new_mm", Fig(r.distance_to_new_mm)},
                            {"distance_to_previous_mm", Fig(r.distance_to_previous_mm)},
                            {"found", r.found ? ojson(*r.found) : ojson(nullptr)}});
    j["takes_summary"] = {{"pairs", sum.pairs},
                          {"pairs_within_5mm_3deg", sum.pairs_within},
                          {"fraction_within_5mm_3deg", Fig(sum.fraction_within)},
                          {"worst_offset_error_mm", Fig(sum.worst_offset_error_mm)},
                          {"worst_offset_at", sum.worst_offset_at.empty() ? ojson(nullptr) : ojson(sum.worst_offset_at)},
                          {"reattached", reattached}};
    // Every figure that has a target: value, target, ok (true / false; null when the figure is missing).
    ojson targets = ojson::array();
    for (const auto& c : Checks(s))
      targets.push_back({{"item", c.item},
                         {"metric", c.metric},
                         {"value", c.metric == "reattached_sensor_found"
                                       ? (c.ok ? ojson(*c.ok) : ojson(nullptr))
                                       : Fig(c.value)},
                         {"target", c.target},
                         {"ok", c.ok ? ojson(*c.ok) : ojson(nullptr)}});
    j["targets"] = targets;
    root["sessions"][s.id] = std::move(j);
  }
  return root.dump(2) + "\n";
}

std::string FormatTable(const std::vector<SessionEval>& sessions) {
  std::ostringstream os;
  char line[512];
  std::map<std::string, TargetCheck> checks;
  auto print = [&](const std::string& sess, const std::string& item, const std::string& metric, const std::string& v,
                   const std::string& target, const std::string& ok) {
    std::snprintf(line, sizeof line, "%-8s %-26s %-40s %12s  %-36s %s\n", sess.c_str(), item.c_str(), metric.c_str(),
                  v.c_str(), target.c_str(), ok.c_str());
    os << line;
  };
  // key_item: the check's item when the shown item differs (the take/object rows show the method).
  auto row = [&](const std::string& sess, const std::string& item, const std::string& metric, const std::string& v,
                 const std::string& key_item = "") {
    auto it = checks.find(Key(key_item.empty() ? item : key_item, metric));
    if (it == checks.end()) return print(sess, item, metric, v, "-", "-");
    const auto& c = it->second;
    print(sess, item, metric, v, c.target, c.ok ? (*c.ok ? "ok" : "MISS") : "n/a");
  };
  print("session", "item", "metric", "value", "target", "ok");
  for (const auto& s : sessions) {
    checks.clear();
    for (const auto& c : Checks(s)) checks[Key(c.item, c.metric)] = c;
    const auto& f = s.field_calibration;
    std::string fc = "field_calibration";
    if (!f.model.empty()) fc += " (" + f.model + ")";
    const std::string fk = "field_calibration";
    row(s.id, fc, "position_rms_mm_raw", Cell(f.position_rms_mm_raw, 3), fk);
    row(s.id, fc, "position_rms_mm_corrected", Cell(f.position_rms_mm_corrected, 3), fk);
    row(s.id, fc, "linear_baseline_position_rms_mm", Cell(f.linear_baseline_position_rms_mm, 3), fk);
    row(s.id, fc, "linear_lopo_position_rms_mm", Cell(f.linear_lopo_position_rms_mm, 3), fk);
    row(s.id, fc, "orientation_rms_deg_raw", Cell(f.orientation_rms_deg_raw, 3), fk);
    row(s.id, fc, "orientation_rms_deg_corrected", Cell(f.orientation_rms_deg_corrected, 3), fk);
    if (f.position_rms_mm_raw)
      os << "         (" << f.num_points << " grid points inside the calibrated volume, " << f.num_outside
         << " outside; baseline: " << f.baseline_source << ")\n";
    row(s.id, fc, "gauge_translation_mm", Cell(f.gauge_translation_mm, 3), fk);
    row(s.id, fc, "gauge_rotation_deg", Cell(f.gauge_rotation_deg, 3), fk);
    row(s.id, fc, "position_rms_mm_corrected_gauge_free", Cell(f.position_rms_mm_corrected_gauge_free, 3), fk);
    row(s.id, fc, "orientation_rms_deg_corrected_gauge_free", Cell(f.orientation_rms_deg_corrected_gauge_free, 3),
        fk);
    row(s.id, fc, "raw_gauge_translation_mm", Cell(f.raw_gauge_translation_mm, 3), fk);
    row(s.id, fc, "raw_gauge_rotation_deg", Cell(f.raw_gauge_rotation_deg, 3), fk);
    row(s.id, fc, "position_rms_mm_raw_gauge_free", Cell(f.position_rms_mm_raw_gauge_free, 3), fk);
    row(s.id, fc, "orientation_rms_deg_raw_gauge_free", Cell(f.orientation_rms_deg_raw_gauge_free, 3), fk);
    if (f.position_rms_mm_corrected_gauge_free)
      os << "         (gauge-free: errors after the rigid fit true <- corrected on the same inside grid points "
            "(gauge_*: the surveyed transmitter frame's offset); raw: after its own rigid fit true <- raw "
            "(raw_gauge_*), so corrected vs raw compares like with like; the plain raw/corrected rows: no fit)\n";
    row(s.id, fc, "position_rms_mm_raw_takes", Cell(f.position_rms_mm_raw_takes, 3), fk);
    row(s.id, fc, "position_rms_mm_corrected_takes", Cell(f.position_rms_mm_corrected_takes, 3), fk);
    row(s.id, fc, "orientation_rms_deg_raw_takes", Cell(f.orientation_rms_deg_raw_takes, 3), fk);
    row(s.id, fc, "orientation_rms_deg_corrected_takes", Cell(f.orientation_rms_deg_corrected_takes, 3), fk);
    if (f.position_rms_mm_raw_takes)
      os << "         (take samples: " << f.takes_samples_inside << " inside the calibrated volume, "
         << f.takes_samples_outside << " outside)\n";
    row(s.id, "world_alignment", "translation_error_mm", Cell(s.world_alignment.translation_error_mm, 3));
    row(s.id, "world_alignment", "rotation_error_deg", Cell(s.world_alignment.rotation_error_deg, 3));
    if (s.world_alignment.against_corrected_frame)
      os << "         (world_from_magnetic against the frame it maps: the field-corrected frame, truth * the field's "
            "gauge; world positions err by this plus the field's gauge-free residual)\n";
    if (const auto& c = s.camera_intrinsics; c.focal_error_percent) {
      const std::string ci = "camera_intrinsics";
      row(s.id, ci, "focal_error_percent", Cell(c.focal_error_percent, 3));
      row(s.id, ci, "focal_error_percent_nominal", Cell(c.focal_error_percent_nominal, 3));
      row(s.id, ci, "principal_point_error_px", Cell(c.principal_point_error_px, 3));
      row(s.id, ci, "principal_point_error_px_nominal", Cell(c.principal_point_error_px_nominal, 3));
      row(s.id, ci, "k1_error", Cell(c.k1_error, 4));
      row(s.id, ci, "k1_error_nominal", Cell(c.k1_error_nominal, 4));
      row(s.id, ci, "depth_scale_error_percent", Cell(c.depth_scale_error_percent, 3));
      row(s.id, ci, "depth_scale_error_percent_nominal", Cell(c.depth_scale_error_percent_nominal, 3));
      row(s.id, ci, "registration_error_px", Cell(c.registration_error_px, 3));
      row(s.id, ci, "registration_error_px_nominal", Cell(c.registration_error_px_nominal, 3));
      os << "         (calibrated: camera_intrinsics/intrinsics.yaml; nominal: the device's kinect/intrinsics.yaml, "
            "what the stages use without a calibration recording)\n";
    }
    if (const auto& a = s.actor_calibration; a.bone_rms_mm) {
      const std::string ac = "actor_calibration";
      row(s.id, ac, "bone_rms_mm (" + std::to_string(a.bones) + " bones)", Cell(a.bone_rms_mm, 3));
      row(s.id, ac, "bone_rms_mm_nominal", Cell(a.bone_rms_mm_nominal, 3));
      row(s.id, ac, "observed_bone_rms_mm (" + std::to_string(a.observed_bones) + ")", Cell(a.observed_bone_rms_mm, 3));
      row(s.id, ac, "observed_bone_rms_mm_nominal", Cell(a.observed_bone_rms_mm_nominal, 3));
      row(s.id, ac, "sensor_position_rms_mm", Cell(a.sensor_position_rms_mm, 3));
      row(s.id, ac, "sensor_position_rms_mm_nominal", Cell(a.sensor_position_rms_mm_nominal, 3));
      row(s.id, ac, "sensor_rotation_rms_deg", Cell(a.sensor_rotation_rms_deg, 3));
      row(s.id, ac, "sensor_rotation_rms_deg_nominal", Cell(a.sensor_rotation_rms_deg_nominal, 3));
      os << "         (calibrated: actor_calibration/skeleton.yaml and marker_set.yaml; nominal: the session's "
            "skeleton and marker-set files; bones: those the calibration could estimate, end sites and bones above "
            "every sensor excluded)\n";
    }
    for (const auto& [id, o] : s.objects) {
      std::string item = "object " + id;
      row(s.id, item, "cloud_median_mm", Cell(o.cloud_median_mm, 3));
      row(s.id, item, "cloud_p95_mm", Cell(o.cloud_p95_mm, 3));
      row(s.id, item, "cloud_completeness", Cell(o.cloud_completeness, 3));
      row(s.id, item, "mesh_chamfer_mm", Cell(o.mesh_chamfer_mm, 3));
      row(s.id, item, "mesh_hausdorff_mm", Cell(o.mesh_hausdorff_mm, 3));
      row(s.id, item, "watertight", o.watertight ? (*o.watertight ? "yes" : "no") : "missing");
    }
    for (const auto& [id, t] : s.takes) {
      std::string item = "take " + id;
      // The take rows hold the worst object (no target of their own: the object rows below carry them).
      row(s.id, item, "object_translation_error_mm", Cell(t.object_translation_error_mm, 3), "-");
      row(s.id, item, "object_rotation_error_deg", Cell(t.object_rotation_error_deg, 3), "-");
      row(s.id, item, "offset_error_mm", Cell(t.offset_error_mm, 3), "-");
      if (auto it = s.take_object_poses.find(id); it != s.take_object_poses.end())
        for (const auto& [oid, e] : it->second) {
          const std::string oi = item + " " + oid + " (" + e.method + (e.confident ? "" : ", LOW") + ")";
          const std::string key = item + " " + oid;
          row(s.id, oi, "translation_error_mm", Cell(e.translation_error_mm, 3), key);
          row(s.id, oi, "rotation_error_deg", Cell(e.rotation_error_deg, 3), key);
          row(s.id, oi, "offset_error_mm", Cell(e.offset_error_mm, 3), key);
        }
      for (const auto& r : s.takes_summary.reattached)
        if (r.take == id) {
          const std::string key = item + " " + r.object;
          row(s.id, key, "reattached_sensor_found", r.found ? (*r.found ? "yes" : "no") : "missing", key);
          os << "         (re-attached before " << id << ": estimated marker " << Cell(r.distance_to_new_mm, 3)
             << " mm from the new true position, " << Cell(r.distance_to_previous_mm, 3) << " mm from the previous ("
             << r.previous_take << "))\n";
        }
      row(s.id, item, "fingertip_rms_mm", Cell(t.fingertip_rms_mm, 3));
      row(s.id, item, "joint_position_rms_mm", Cell(t.joint_position_rms_mm, 3));
      row(s.id, item, "joint_angle_rms_deg", Cell(t.joint_angle_rms_deg, 3));
      row(s.id, item, "max_penetration_mm", Cell(t.max_penetration_mm, 3));
      row(s.id, item, "jitter_mm", Cell(t.jitter_mm, 4));
      row(s.id, item, "gt_jitter_mm", Cell(t.gt_jitter_mm, 4));
      row(s.id, item, "jitter_ratio", Cell(t.jitter_ratio, 3));
      row(s.id, item, "fast_fingertip_rms_mm", Cell(t.fast_fingertip_rms_mm, 3));
    }
    const auto& sum = s.takes_summary;
    {
      std::string frac = Cell(sum.fraction_within, 3);
      row(s.id, "takes", "fraction_within_5mm_3deg", frac);
      if (sum.pairs > 0)
        os << "         (" << sum.pairs_within << " of " << sum.pairs
           << " take/object pairs within 5 mm and 3 deg)\n";
      row(s.id, "takes", "worst_offset_error_mm", Cell(sum.worst_offset_error_mm, 3));
      if (!sum.worst_offset_at.empty()) os << "         (worst marker offset: " << sum.worst_offset_at << ")\n";
    }
    int misses = 0, checked = 0;
    for (const auto& [k, c] : checks)
      if (c.ok) ++checked, misses += *c.ok ? 0 : 1;
    os << s.id << ": " << misses << " MISS of " << checked << " figures with a target (" << checks.size() - checked
       << " not measured); eval reports, it does not gate\n";
  }
  return os.str();
}

}  // namespace closecap::evalreport
