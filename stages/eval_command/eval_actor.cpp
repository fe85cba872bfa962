#include "stages/eval_command/eval_actor.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "pipeline/eval/mesh.h"
#include "pipeline/eval/metrics.h"
#include "pipeline/fs.h"
#include "pipeline/geometry.h"
#include "pipeline/ply/ply.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "stages/eval_command/eval_io.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::evalreport {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct PoseRow {
  Rigid3 world_from_root;
  skeleton::JointAngles angles;
};

// joints.csv (gt or skeleton_ik): frame -> root + angles for `sk`. Columns <Joint>_<axis> of unknown joints are
// an error; absent columns are 0 (the gt convention).
Result<std::map<uint64_t, PoseRow>> ReadJoints(const fs::path& path, const skeleton::Skeleton& sk) {
  CLOSECAP_ASSIGN_OR_RETURN(Table t, ReadTable(path));
  const int cf = t.Col("frame");
  std::vector<int> root(7);
  const char* root_names[] = {"root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz"};
  for (int k = 0; k < 7; ++k) {
    root[k] = t.Col(root_names[k]);
    if (root[k] < 0) return DataLoss(path.string() + ": header lacks column " + root_names[k]);
  }
  if (cf < 0) return DataLoss(path.string() + ": header lacks column frame");
  std::vector<std::pair<int, std::pair<int, int>>> cols;  // column -> joint, axis
  for (size_t i = 0; i < t.header.size(); ++i) {
    const std::string& h = t.header[i];
    if (h == "frame" || h == "host_time_ns" || h.rfind("root_", 0) == 0) continue;
    const size_t us = h.rfind('_');
    if (us == std::string::npos || us + 2 != h.size() || h[us + 1] < 'x' || h[us + 1] > 'z')
      return DataLoss(path.string() + ": unexpected column " + h + " (expected <Joint>_<x|y|z>)");
    const int j = sk.Find(h.substr(0, us));
    if (j < 0) return DataLoss(path.string() + ": column " + h + " names no joint of skeleton " + sk.name);
    cols.push_back({static_cast<int>(i), {j, h[us + 1] - 'x'}});
  }
  std::map<uint64_t, PoseRow> out;
  for (const auto& r : t.rows) {
    PoseRow p;
    p.angles = sk.ZeroAngles();
    for (const auto& [c, ja] : cols) p.angles[ja.first][ja.second] = r[c];
    p.world_from_root = Rigid3(Quat(r[root[3]], r[root[4]], r[root[5]], r[root[6]]).normalized(),
                               Vec3(r[root[0]], r[root[1]], r[root[2]]));
    out[static_cast<uint64_t>(r[cf])] = std::move(p);
  }
  return out;
}

bool IsFinger(const std::string& n) {
  for (const char* f : {"HandThumb", "HandIndex", "HandMiddle", "HandRing", "HandPinky"})
    if (n.find(f) != std::string::npos) return true;
  return false;
}

// gt mesh of an object in the frame object_motion reports it in (the object scan's world).
Result<eval::TriangleMesh> ObjectMeshInTemplateFrame(const fs::path& gt_dir, const std::string& id) {
  CLOSECAP_ASSIGN_OR_RETURN(json scene, ReadJson(gt_dir / "scene.json"));
  CLOSECAP_ASSIGN_OR_RETURN(Rigid3 scan_world_from_object, GtScanWorldFromObject(gt_dir, id));
  CLOSECAP_ASSIGN_OR_RETURN(TriangleMesh m, ReadPlyMesh(GtObjectMeshPath(gt_dir, scene, id)));
  eval::TriangleMesh out;
  for (const auto& v : m.vertices) out.vertices.push_back(scan_world_from_object * Vec3(v));
  out.faces = m.faces;
  return out;
}

}  // namespace

Result<ActorTakeFigures> EvalTakeActor(const fs::path& take_dir, const fs::path& gt_dir, const std::string& take) {
  ActorTakeFigures out;
  const fs::path ik_dir = take_dir / "skeleton_ik";
  if (!Exists(ik_dir / "joints.csv")) return out;
  const fs::path gt_joints = gt_dir / "recordings" / take / "joints.csv";
  if (!Exists(gt_joints)) return out;
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk_est, skeleton::LoadSkeleton((ik_dir / "skeleton.yaml").string()));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk_gt, skeleton::LoadSkeleton((gt_dir / "skeleton.yaml").string()));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet((gt_dir / "marker_set.yaml").string()));
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk_gt, &ms));
  CLOSECAP_ASSIGN_OR_RETURN(auto est, ReadJoints(ik_dir / "joints.csv", sk_est));
  CLOSECAP_ASSIGN_OR_RETURN(auto truth, ReadJoints(gt_joints, sk_gt));

  // Fingertips with a sensor on their distal phalanx; the finger joints those sensors constrain.
  std::vector<std::pair<int, int>> tips;     // gt index, est index
  std::vector<std::pair<int, int>> fingers;  // gt index, est index
  std::set<int> finger_seen;
  for (const auto& s : ms.sensors) {
    if (!IsFinger(sk_gt.joints[s.joint].name)) continue;
    for (size_t j = 0; j < sk_gt.joints.size(); ++j)
      if (sk_gt.joints[j].end_site && sk_gt.joints[j].parent == s.joint) {
        const int e = sk_est.Find(sk_gt.joints[j].name);
        if (e >= 0) tips.push_back({static_cast<int>(j), e});
      }
    for (int j = s.joint; j >= 0 && IsFinger(sk_gt.joints[j].name); j = sk_gt.joints[j].parent) {
      const int e = sk_est.Find(sk_gt.joints[j].name);
      if (e >= 0 && finger_seen.insert(j).second) fingers.push_back({j, e});
    }
  }
  // The joints the rig observes: all of them when a sensor sits outside the arms (full body); for a
  // hands-only rig (every sensor below a shoulder) only both hands, wrist and finger joints: the arms, spine and
  // pelvis are not measured there, skeleton_ik only places them plausibly.
  bool hands_only = true;
  for (const auto& s : ms.sensors) {
    bool in_arm = false;
    for (int j = s.joint; j >= 0; j = sk_gt.joints[j].parent)
      if (sk_gt.joints[j].name.find("Shoulder") != std::string::npos) in_arm = true;
    hands_only = hands_only && in_arm;
  }
  auto observed = [&](int j) {
    if (!hands_only) return true;
    for (; j >= 0; j = sk_gt.joints[j].parent)
      if (sk_gt.joints[j].name == "LeftHand" || sk_gt.joints[j].name == "RightHand") return true;
    return false;
  };
  std::vector<std::pair<int, int>> all;
  for (size_t j = 0; j < sk_gt.joints.size(); ++j) {
    if (sk_gt.joints[j].end_site || !observed(static_cast<int>(j))) continue;
    const int e = sk_est.Find(sk_gt.joints[j].name);
    if (e >= 0) all.push_back({static_cast<int>(j), e});
  }

  // Objects at their estimated poses, for penetration.
  struct ObjectAt {
    std::string id;
    std::shared_ptr<eval::MeshSignedDistance> sdf;
    Vec3 centre;
    double radius = 0;
    std::map<uint64_t, Rigid3> world_from_object;
  };
  std::vector<ObjectAt> objects;
  const fs::path objects_csv = take_dir / "object_motion" / "objects.csv";
  if (Exists(objects_csv)) {
    // object_motion v2 adds the offset's method and flag as text columns.
    CLOSECAP_ASSIGN_OR_RETURN(Table t, ReadTable(objects_csv, {"object", "offset_method", "flag"}));
    const int cf = t.Col("frame"), co = t.Col("object"), cx = t.Col("x"), cqw = t.Col("qw");
    if (cf < 0 || co < 0 || cx < 0 || cqw < 0) return DataLoss(objects_csv.string() + ": missing columns");
    // `words` holds the text columns in header order: the object id first.
    std::map<std::string, size_t> index;
    for (size_t r = 0; r < t.rows.size(); ++r) {
      const std::string& id = t.words[r].at(0);
      if (!index.count(id)) {
        CLOSECAP_ASSIGN_OR_RETURN(eval::TriangleMesh mesh, ObjectMeshInTemplateFrame(gt_dir, id));
        ObjectAt o;
        o.id = id;
        Vec3 lo = mesh.vertices.front(), hi = lo;
        for (const auto& v : mesh.vertices) {
          lo = lo.cwiseMin(v);
          hi = hi.cwiseMax(v);
        }
        o.centre = 0.5 * (lo + hi);
        o.radius = 0.5 * (hi - lo).norm();
        o.sdf = std::make_shared<eval::MeshSignedDistance>(mesh);
        index[id] = objects.size();
        objects.push_back(std::move(o));
      }
      const auto& row = t.rows[r];
      objects[index[id]].world_from_object[static_cast<uint64_t>(row[cf])] =
          Rigid3(Quat(row[cqw], row[cqw + 1], row[cqw + 2], row[cqw + 3]).normalized(),
                 Vec3(row[cx], row[cx + 1], row[cx + 2]));
    }
  }

  double s_tip = 0, s_all = 0, s_ang = 0, depth = 0;
  long n_tip = 0, n_all = 0, n_ang = 0;
  // Jitter: the observed joints' positions of the last two frames (est, truth), to take second differences
  // over runs of consecutive frame numbers.
  std::vector<Vec3> est_prev[2], gt_prev[2];
  uint64_t prev_frame[2] = {0, 0};
  int run = 0;  // consecutive frames seen so far (saturates at 2)
  double s_jit_est = 0, s_jit_gt = 0;
  long n_jit = 0;
  std::vector<Vec3> gt_tip_prev;
  std::vector<std::pair<double, double>> tip_by_speed;  // true fastest-fingertip speed, sum of squared tip errors
  bool penetration_measured = false;
  for (const auto& [frame, e] : est) {
    auto it = truth.find(frame);
    if (it == truth.end()) continue;
    ++out.frames;
    const auto fe = skeleton::ForwardKinematics(sk_est, e.world_from_root, e.angles);
    const auto ft = skeleton::ForwardKinematics(sk_gt, it->second.world_from_root, it->second.angles);
    for (const auto& [g, x] : tips) {
      s_tip += (fe[x].translation - ft[g].translation).squaredNorm();
      ++n_tip;
    }
    for (const auto& [g, x] : all) {
      s_all += (fe[x].translation - ft[g].translation).squaredNorm();
      ++n_all;
    }
    std::vector<Vec3> est_now, gt_now;
    for (const auto& [g, x] : all) {
      est_now.push_back(fe[x].translation);
      gt_now.push_back(ft[g].translation);
    }
    {
      // Fingertip error and true fingertip speed per frame, for the error in the fastest frames.
      double e2 = 0, speed = 0;
      for (size_t k = 0; k < tips.size(); ++k) {
        e2 += (fe[tips[k].second].translation - ft[tips[k].first].translation).squaredNorm();
        if (run > 0 && frame == prev_frame[0] + 1 && k < gt_tip_prev.size())
          speed = std::max(speed, (ft[tips[k].first].translation - gt_tip_prev[k]).norm());
      }
      gt_tip_prev.clear();
      for (const auto& tp : tips) gt_tip_prev.push_back(ft[tp.first].translation);
      if (!tips.empty()) tip_by_speed.push_back({speed, e2});
    }
    run = (run > 0 && frame == prev_frame[0] + 1) ? std::min(run + 1, 3) : 1;
    if (run == 3)
      for (size_t k = 0; k < all.size(); ++k) {
        s_jit_est += (est_prev[1][k] - 2.0 * est_prev[0][k] + est_now[k]).squaredNorm();
        s_jit_gt += (gt_prev[1][k] - 2.0 * gt_prev[0][k] + gt_now[k]).squaredNorm();
        ++n_jit;
      }
    est_prev[1] = std::move(est_prev[0]);
    est_prev[0] = std::move(est_now);
    gt_prev[1] = std::move(gt_prev[0]);
    gt_prev[0] = std::move(gt_now);
    prev_frame[1] = prev_frame[0];
    prev_frame[0] = frame;
    for (const auto& [g, x] : fingers)
      for (int a = 0; a < 3; ++a) {
        if (!sk_gt.joints[g].IsFree(a)) continue;
        const double d = (e.angles[x][a] - it->second.angles[g][a]) * 180.0 / M_PI;
        s_ang += d * d;
        ++n_ang;
      }
    for (const ObjectAt& o : objects) {
      auto op = o.world_from_object.find(frame);
      if (op == o.world_from_object.end()) continue;
      penetration_measured = true;
      const Rigid3 object_from_world = op->second.Inverse();
      for (size_t j = 0; j < sk_est.joints.size(); ++j) {
        const auto& jt = sk_est.joints[j];
        if (jt.parent < 0 || !IsFinger(sk_est.joints[jt.parent].name)) continue;
        // Bone from the parent finger joint to this joint (or tip).
        const Vec3 a = object_from_world * fe[jt.parent].translation, b = object_from_world * fe[j].translation;
        if ((a - o.centre).norm() > o.radius + 0.05 && (b - o.centre).norm() > o.radius + 0.05) continue;
        for (int k = 0; k <= 4; ++k) {
          const Vec3 p = a + (b - a) * (k / 4.0);
          depth = std::max(depth, -(*o.sdf)(p));
        }
      }
    }
  }
  if (n_tip > 0) out.fingertip_rms_mm = std::sqrt(s_tip / n_tip) * 1e3;
  if (n_all > 0) out.joint_position_rms_mm = std::sqrt(s_all / n_all) * 1e3;
  if (n_ang > 0) out.joint_angle_rms_deg = std::sqrt(s_ang / n_ang);
  if (penetration_measured) out.max_penetration_mm = depth * 1e3;
  if (n_jit > 0) {
    out.jitter_mm = std::sqrt(s_jit_est / n_jit) * 1e3;
    out.gt_jitter_mm = std::sqrt(s_jit_gt / n_jit) * 1e3;
    if (*out.gt_jitter_mm > 0) out.jitter_ratio = *out.jitter_mm / *out.gt_jitter_mm;
  }
  if (tip_by_speed.size() >= 10 && !tips.empty()) {
    std::sort(tip_by_speed.begin(), tip_by_speed.end(),
              [](const auto& a, const auto& b) { return a.first > b.first; });
    double s = 0;
    const size_t n = tip_by_speed.size() / 10;
    for (size_t i = 0; i < n; ++i) s += tip_by_speed[i].second;
    out.fast_fingertip_rms_mm = std::sqrt(s / (n * tips.size())) * 1e3;
  }
  return out;
}

Result<TakeFieldFigures> EvalFieldAlongTakes(const fs::path& db, const fs::path& gt_dir) {
  TakeFieldFigures out;
  const fs::path corr_path = db / "field_calibration" / "correction.json";
  if (!Exists(corr_path)) return out;
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(corr_path));
  CLOSECAP_ASSIGN_OR_RETURN(auto corr, field_calibration::FieldCorrection::FromJson(text, corr_path.string()));
  double sp_raw = 0, sp_cor = 0, so_raw = 0, so_cor = 0;
  std::error_code ec;
  std::vector<fs::path> dirs;
  for (const auto& d : fs::directory_iterator(gt_dir / "recordings", ec)) dirs.push_back(d.path());
  std::sort(dirs.begin(), dirs.end());
  bool any = false;
  for (const auto& d : dirs) {
    const std::string take = d.filename().string();
    const fs::path tracker_csv = db / "takes" / take / "tracker_import" / "tracker.csv";
    if (!Exists(d / "sensors.csv") || !Exists(tracker_csv)) continue;
    CLOSECAP_ASSIGN_OR_RETURN(Table truth, ReadTable(d / "sensors.csv"));
    const int cf = truth.Col("frame"), cs = truth.Col("station"), cx = truth.Col("x"), cq = truth.Col("qw");
    if (cf < 0 || cs < 0 || cx < 0 || cq < 0) return DataLoss((d / "sensors.csv").string() + ": missing columns");
    std::map<std::pair<uint64_t, int>, Rigid3> true_pose;
    for (const auto& r : truth.rows)
      true_pose[{static_cast<uint64_t>(r[cf]), static_cast<int>(r[cs])}] =
          Rigid3(Quat(r[cq], r[cq + 1], r[cq + 2], r[cq + 3]).normalized(), Vec3(r[cx], r[cx + 1], r[cx + 2]));
    CLOSECAP_ASSIGN_OR_RETURN(std::string ttext, ReadFile(tracker_csv));
    CLOSECAP_ASSIGN_OR_RETURN(auto samples, tracker::ParseTrackerCsv(ttext, tracker_csv.string()));
    any = true;
    for (const auto& s : samples) {
      auto it = true_pose.find({s.frame, s.station});
      if (it == true_pose.end()) continue;
      if (!corr.Inside(s.position_m)) {
        ++out.outside;
        continue;
      }
      ++out.inside;
      const Rigid3 measured(s.orientation, s.position_m);
      const Rigid3 c = corr.Apply(measured).pose;
      sp_raw += (measured.translation - it->second.translation).squaredNorm();
      sp_cor += (c.translation - it->second.translation).squaredNorm();
      so_raw += std::pow(RotationErrorDeg(measured.rotation, it->second.rotation), 2);
      so_cor += std::pow(RotationErrorDeg(c.rotation, it->second.rotation), 2);
    }
  }
  if (!any || out.inside == 0) return out;
  const double n = static_cast<double>(out.inside);
  out.position_rms_mm_raw = std::sqrt(sp_raw / n) * 1e3;
  out.position_rms_mm_corrected = std::sqrt(sp_cor / n) * 1e3;
  out.orientation_rms_deg_raw = std::sqrt(so_raw / n);
  out.orientation_rms_deg_corrected = std::sqrt(so_cor / n);
  return out;
}

}  // namespace closecap::evalreport
