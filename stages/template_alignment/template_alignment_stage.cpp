// Stage template_alignment (take scope): the pose of every object of the take
// at its start, and the offset of the object's magnetic sensor in the object.
//
// Object frame = the coordinates of the object's template (scan_fusion's
// cloud.ply, which is in the WORLD frame of the object's scan). So at scan
// time world_from_object is the identity and the scan gives object_from_marker
// without any alignment: the sensor's averaged scan pose, field-corrected and
// mapped by world_from_magnetic.
//
// Per take:
//   1. world_from_camera: ArUco floor markers in the take's initial colour
//      frames (one PnP per frame, the lowest RMS wins; the camera is static),
//      refined with the floor seen in depth (world::RefineCameraPoseWithFloor).
//   2. scene: per pixel, the mean depth of the initial frames near their median
//      (the median drops a hand passing through in a minority of them),
//      back-projected into the world, floor (z < floor_distance_m) and hands
//      removed, viewpoint = camera centre.
//   3. per object: world_from_marker at the frames' host time (tracker
//      samples of the take, averaged over marker_window_ms, else interpolated),
//      prior world_from_object = world_from_marker * inverse(object_from_marker)
//      with object_from_marker from the previous take that had the object
//      (Relation::kPreviousTake, confident results only) else the scan;
//      scene cropped to a ball around the predicted centre; AlignTemplate
//      (manual > prior ICP > prerejective > SAC-IA, see template_alignment.h);
//      an object standing on the floor as in its scan is aligned with resting
//      (3-DOF) motions only (planar_resting).
//   4. poses.json, qa.png (template projected onto the first colour frame,
//      coloured by distance to the scene), qa.json.
// Determinism: AlignTemplate seeds PCL's rand() itself; the engine runs nodes
// on several threads, so alignments are serialised by a process-wide mutex.
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <array>
#include <cstdlib>
#include <optional>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <set>
#include <unordered_map>

#include "pipeline/fs.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "stages/take_input/take_input.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/scan_fusion/lens.h"
#include "stages/scan_fusion/scan_fusion.h"
#include "stages/template_alignment/prior_decision.h"
#include "stages/template_alignment/template_alignment.h"
#include "stages/tracker_import/tracker_import.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"
#include "stages/world_alignment/floor_refinement.h"
#include "stages/template_alignment/colour_refinement.h"

namespace closecap {
namespace {

using json = nlohmann::json;

// Serialises PCL's SAC-IA and prerejective searches: they draw from the process-wide rand().
std::mutex g_align_mutex;

json PoseJson(const Rigid3& p) {
  Quat q = p.rotation.normalized();
  if (q.w() < 0) q.coeffs() *= -1.0;
  return {{"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}},
          {"translation_m", {p.translation.x(), p.translation.y(), p.translation.z()}}};
}

Result<Rigid3> PoseFromJson(const json& j, const std::string& where) {
  try {
    const auto& q = j.at("quaternion_wxyz");
    const auto& t = j.at("translation_m");
    Quat quat(q.at(0).get<double>(), q.at(1).get<double>(), q.at(2).get<double>(), q.at(3).get<double>());
    if (!(quat.norm() > 0.5)) return DataLoss(where + ": quaternion_wxyz is not a unit quaternion");
    return Rigid3(quat.normalized(), Vec3(t.at(0).get<double>(), t.at(1).get<double>(), t.at(2).get<double>()));
  } catch (const std::exception& e) {
    return DataLoss(where + ": expected {quaternion_wxyz: [w,x,y,z], translation_m: [x,y,z]} (" + e.what() + ")");
  }
}

// Options of the stage itself; every other key is a TemplateAlignmentOptions field.
struct StageOptions {
  // Initial Kinect frames considered for the scene (at most; 15 = 0.5 s at 30 Hz). Per object only the
  // leading frames before its sensor moves are fused (see motion_distance_m), at least one.
  int frames = 15;
  int camera_frames = 3;              // of them, frames searched for the floor markers (the camera is static)
  double min_depth_m = 0.3;           // depth range kept
  double max_depth_m = 3.5;
  double depth_edge_ratio = 0.03;     // drop pixels whose neighbours differ by more (flying pixels)
  // Per-pixel fusion of the frames: the mean of the depths within this fraction of their median (the
  // median alone drops a hand passing through a minority of the frames but keeps the disparity
  // quantisation, ~4 mm steps at 1.2 m; the mean of independent frames averages noise and steps down).
  // 0 = the median.
  double fusion_band_ratio = 0.01;
  double floor_distance_m = 0.008;    // scene points below this height are floor
  double scene_crop_margin_m = 0.10;  // scene ball radius = template radius + this (room for the global search)
  double marker_window_ms = 100.0;    // tracker samples averaged over the frames' span widened by this
  // An object has moved once its sensor is this far from its median position over the first 100 ms
  // (sensor noise ~0.7 mm); frames later than motion_margin_ms before that are not fused for it.
  double motion_distance_m = 0.003;
  double motion_margin_ms = 30.0;
  // Hands out of the scene: scene points within hand_radius_m of a *_hand_back sensor, within
  // finger_radius_m of the segment from it to each of the same hand's *_tip sensors, or within
  // forearm_radius_m of the segment from it through the *_forearm sensor (extended by forearm_extension_m
  // towards the elbow), at any fused frame's time (rig roles from the session config). The actor's
  // fingers are 7-11 mm capsules, its palm a box below the back-of-hand sensor.
  bool remove_hands = true;
  double hand_radius_m = 0.03;
  double finger_radius_m = 0.012;
  double forearm_radius_m = 0.04;
  double forearm_extension_m = 0.15;
  double latency_ms = 3.5;            // LIBERTY latency for the scan recordings' import
  // Field-correct sensor orientations too. On the sample takes the object sensors' orientation error falls
  // from 0.83-1.39 deg to 0.04-0.11 deg (positions alone are corrected otherwise).
  bool correct_orientations = true;
  // ArUco corner refinement: edge lines (world_alignment's default): take camera poses 0.3-0.6 mm / 0.03 deg
  // from the truth on the samples against 0.7-3.1 mm / 0.11 deg with contour.
  std::string refinement = "lines";
  int min_markers = 2;
  double max_rms_px = 3.0;
  // A template whose two smaller (or two larger) principal variances are within
  // this ratio is taken as symmetric about the third axis: geometry cannot fix
  // its turn about that axis (ICP drifts along it: 50 deg on the sample bottle),
  // so the turn (twist) comes from the prior; 0 = never.
  double symmetry_eigen_ratio = 0.8;
  // An elongated symmetric template (bottle) also takes the position of its centre along the axis
  // from the prior. Off: on the sample bottle it was mixed (t01 2.3 -> 1.4 mm, t02 2.7 -> 3.3 mm).
  bool axial_from_prior = false;
  // Drop the template points that lie below floor_distance_m at the prior (or manual) pose before ICP, as
  // the scene's floor cut dropped the scene's: without it the template's lowest band pulls it upwards.
  bool cut_template_at_floor = true;
  // A template whose revolution constraint (see FindRevolutionAxis) is below this is taken as symmetric
  // about its revolution axis too: the turn about it comes from the prior. Measured on the sample
  // templates (normals re-estimated, template_normal_radius_m): bottle 0.0006, pen 0.0007, cup 0.003 (the
  // fit drops its handle), box 0.074. The cup's handle is a small part of a partial view: ICP turned it
  // 3.7-9.8 deg about its axis while the prior's turn was within 0.3-1.4 deg. 0 = never.
  double revolution_constraint = 0.05;
  double revolution_keep_fraction = 0.9;  // the axis fit keeps the points that best fit a revolution
  // A template thinner than this along its smallest principal axis (the sample pen's fused cloud: a
  // ~7 mm strip above the scan's floor cut, of which ~2 mm stand above the take's floor cut) cannot be
  // told from the floor band and depth noise (sigma ~2.4 mm at 1.2 m): its prior is used as is.
  // The sample pen measures 16 mm (its fused strip with noise), every other sample object >= 70 mm.
  // A resting template (planar_resting) is aligned anyway: the floor holds its height and tilt, which
  // were what went wrong. 0 = always align.
  double min_thickness_m = 0.02;
  // A non-manual result farther than this from the prior (template centre,
  // metres / rotation, degrees) is implausible: the marker prior is good to a
  // few mm and degrees, and on the sample takes every such jump was a global
  // search's wrong pick (a cup upside down, a box 12 cm off). Then the prior-ICP
  // result is used if within the gate, else the prior itself (method "prior"),
  // both not confident. 10 mm / 9 deg: the marker prior (scan offset or the
  // previous take's) was at most 6 mm / 6.6 deg from the right pose on the
  // sample takes, while ICP pulled by a hand (s02/t02 box, 14 mm) or sliding
  // along the thin pen (10.5 deg) went beyond; 20 mm / 15 deg let both through.
  double max_prior_deviation_m = 0.010;
  double max_prior_deviation_deg = 9.0;
  // Resting objects: an object standing on the floor at the start of a take, as it stood on the floor in
  // its scan (the template frame is the scan's world), differs from its template by a turn about the
  // vertical and a shift along the floor. Then ICP solves only those 3 parameters: the floor fixes height
  // and tilt, which a partial view of a low object (a lying pen) or a camera pose error (it tilts the
  // scene) otherwise get wrong. Resting: the prior tilts the template's up by at most planar_max_tilt_deg
  // and puts its lowest point within planar_max_floor_gap_m of the floor, and the template's own lowest
  // point is within planar_max_floor_gap_m of its frame's floor (z = 0). false = always 6-DOF.
  bool planar_resting = true;
  double planar_max_tilt_deg = 10.0;
  double planar_max_floor_gap_m = 0.015;
  // A near-revolution template (below revolution_constraint) keeps ICP's turn about its axis in a take
  // that sees what breaks its symmetry (a cup's handle): the constraint over all the template points
  // visible at the found pose reaches this (sample cup: t01 0.037, t02 0.010, t03 0.045; bottle ~0) and
  // ICP's turn is within max_twist_deviation_deg of the prior's. Otherwise the turn comes from the prior.
  // 0 = always from the prior.
  double visible_revolution_constraint = 0.02;
  // The template's normals are re-estimated over this radius (PCA, orientation kept) before anything
  // uses them: the fused cloud's own come from 16 neighbours and scatter by 29 deg (RMS, tangential) on
  // the sample cup's thin wall, 8 deg on the bottle. 0 = keep them.
  double template_normal_radius_m = 0.008;
  // ... and ICP's turn about the axis is kept only within this of the prior's, degrees.
  double max_twist_deviation_deg = 5.0;
  // Refine the take camera's marker pose with the floor seen in depth (world::RefineCameraPoseWithFloor,
  // its default options): s02 t01 5.5 -> 0.6 mm, t03 3.6 -> 0.5 mm from the truth.
  bool floor_refinement = true;
  // Resting objects (planar, not manual, not the prior as is): refine the turn about the vertical and the
  // shift along the floor against the silhouette in the first colour frame (colour_refinement.h). A thin
  // object's visible strip fixes its place across the view poorly in depth; its outline in colour does.
  // Sample pens (translation / offset mm, off -> on): t01 1.77 / 1.98 -> 2.55 / 2.23, t02 0.95 / 0.92 ->
  // 0.50 / 0.54, t03 (a hand above it) 3.55 / 4.40 -> 0.87 / 0.76.
  bool colour_refinement = true;
  // ... only for templates thinner than this (metres): thicker ones are fixed by depth to <= 1 mm on the
  // samples, and colour moved them by 0.5-3 mm (their scans' silhouettes are off by about that much).
  double colour_refinement_max_thickness_m = 0.02;
  TemplateAlignmentOptions align;
};

const char* kStageKeys[] = {"frames", "camera_frames", "min_depth_m", "max_depth_m", "depth_edge_ratio",
                            "fusion_band_ratio", "floor_distance_m", "scene_crop_margin_m", "marker_window_ms",
                            "motion_distance_m", "motion_margin_ms", "remove_hands", "hand_radius_m",
                            "finger_radius_m", "forearm_radius_m", "forearm_extension_m", "latency_ms",
                            "correct_orientations", "refinement", "min_markers", "max_rms_px",
                            "symmetry_eigen_ratio", "axial_from_prior", "cut_template_at_floor", "revolution_constraint", "revolution_keep_fraction", "min_thickness_m", "max_prior_deviation_m", "max_prior_deviation_deg", "planar_resting", "planar_max_tilt_deg",
                            "planar_max_floor_gap_m", "visible_revolution_constraint", "template_normal_radius_m", "max_twist_deviation_deg", "floor_refinement",
                            "colour_refinement", "colour_refinement_max_thickness_m"};

Result<StageOptions> ParseOptions(const json& o) {
  StageOptions s;
  json rest = o;
  try {
    s.frames = o.at("frames").get<int>();
    s.camera_frames = o.at("camera_frames").get<int>();
    s.min_depth_m = o.at("min_depth_m").get<double>();
    s.max_depth_m = o.at("max_depth_m").get<double>();
    s.depth_edge_ratio = o.at("depth_edge_ratio").get<double>();
    s.fusion_band_ratio = o.at("fusion_band_ratio").get<double>();
    s.floor_distance_m = o.at("floor_distance_m").get<double>();
    s.scene_crop_margin_m = o.at("scene_crop_margin_m").get<double>();
    s.marker_window_ms = o.at("marker_window_ms").get<double>();
    s.motion_distance_m = o.at("motion_distance_m").get<double>();
    s.motion_margin_ms = o.at("motion_margin_ms").get<double>();
    s.remove_hands = o.at("remove_hands").get<bool>();
    s.hand_radius_m = o.at("hand_radius_m").get<double>();
    s.finger_radius_m = o.at("finger_radius_m").get<double>();
    s.forearm_radius_m = o.at("forearm_radius_m").get<double>();
    s.forearm_extension_m = o.at("forearm_extension_m").get<double>();
    s.latency_ms = o.at("latency_ms").get<double>();
    s.correct_orientations = o.at("correct_orientations").get<bool>();
    s.refinement = o.at("refinement").get<std::string>();
    s.min_markers = o.at("min_markers").get<int>();
    s.max_rms_px = o.at("max_rms_px").get<double>();
    s.symmetry_eigen_ratio = o.at("symmetry_eigen_ratio").get<double>();
    s.axial_from_prior = o.at("axial_from_prior").get<bool>();
    s.cut_template_at_floor = o.at("cut_template_at_floor").get<bool>();
    s.revolution_constraint = o.at("revolution_constraint").get<double>();
    s.revolution_keep_fraction = o.at("revolution_keep_fraction").get<double>();
    s.min_thickness_m = o.at("min_thickness_m").get<double>();
    s.max_prior_deviation_m = o.at("max_prior_deviation_m").get<double>();
    s.max_prior_deviation_deg = o.at("max_prior_deviation_deg").get<double>();
    s.planar_resting = o.at("planar_resting").get<bool>();
    s.planar_max_tilt_deg = o.at("planar_max_tilt_deg").get<double>();
    s.planar_max_floor_gap_m = o.at("planar_max_floor_gap_m").get<double>();
    s.visible_revolution_constraint = o.at("visible_revolution_constraint").get<double>();
    s.template_normal_radius_m = o.at("template_normal_radius_m").get<double>();
    s.max_twist_deviation_deg = o.at("max_twist_deviation_deg").get<double>();
    s.floor_refinement = o.at("floor_refinement").get<bool>();
    s.colour_refinement = o.at("colour_refinement").get<bool>();
    s.colour_refinement_max_thickness_m = o.at("colour_refinement_max_thickness_m").get<double>();
  } catch (const std::exception& e) {
    return InvalidArgument(std::string("template_alignment options: ") + e.what());
  }
  for (const char* k : kStageKeys) rest.erase(k);
  auto a = TemplateAlignmentOptionsFromJson(rest.dump());
  if (!a.ok()) return a.status();
  s.align = *a;
  if (!(s.symmetry_eigen_ratio >= 0 && s.symmetry_eigen_ratio <= 1))
    return InvalidArgument("template_alignment.symmetry_eigen_ratio must be in [0, 1]");
  if (!(s.max_prior_deviation_m > 0) || !(s.max_prior_deviation_deg > 0))
    return InvalidArgument("template_alignment.max_prior_deviation_m and _deg must be > 0");
  if (s.frames < 1) return InvalidArgument("template_alignment.frames must be >= 1");
  if (!(s.revolution_keep_fraction > 0 && s.revolution_keep_fraction <= 1))
    return InvalidArgument("template_alignment.revolution_keep_fraction must be in (0, 1]");
  if (!(s.revolution_constraint >= 0)) return InvalidArgument("template_alignment.revolution_constraint must be >= 0");
  if (s.camera_frames < 1) return InvalidArgument("template_alignment.camera_frames must be >= 1");
  if (!(s.planar_max_tilt_deg >= 0 && s.planar_max_floor_gap_m >= 0))
    return InvalidArgument("template_alignment: planar_max_tilt_deg and planar_max_floor_gap_m must be >= 0");
  if (!(s.max_twist_deviation_deg >= 0))
    return InvalidArgument("template_alignment.max_twist_deviation_deg must be >= 0");
  if (!(s.template_normal_radius_m >= 0))
    return InvalidArgument("template_alignment.template_normal_radius_m must be >= 0");
  if (!(s.visible_revolution_constraint >= 0))
    return InvalidArgument("template_alignment.visible_revolution_constraint must be >= 0");
  if (!(s.min_depth_m > 0 && s.max_depth_m > s.min_depth_m))
    return InvalidArgument("template_alignment: need 0 < min_depth_m < max_depth_m");
  if (!(s.depth_edge_ratio > 0)) return InvalidArgument("template_alignment.depth_edge_ratio must be > 0");
  if (!(s.fusion_band_ratio >= 0)) return InvalidArgument("template_alignment.fusion_band_ratio must be >= 0");
  if (!(s.scene_crop_margin_m > 0)) return InvalidArgument("template_alignment.scene_crop_margin_m must be > 0");
  if (!(s.marker_window_ms >= 0)) return InvalidArgument("template_alignment.marker_window_ms must be >= 0");
  if (!(s.motion_distance_m > 0)) return InvalidArgument("template_alignment.motion_distance_m must be > 0");
  if (!(s.motion_margin_ms >= 0)) return InvalidArgument("template_alignment.motion_margin_ms must be >= 0");
  if (!(s.hand_radius_m >= 0 && s.finger_radius_m >= 0 && s.forearm_radius_m >= 0 && s.forearm_extension_m >= 0))
    return InvalidArgument("template_alignment: hand_radius_m, finger_radius_m, forearm_radius_m and "
                           "forearm_extension_m must be >= 0");
  if (!(s.latency_ms >= 0)) return InvalidArgument("template_alignment.latency_ms must be >= 0");
  world::MarkerDetectorOptions d;
  d.refinement = s.refinement;
  CLOSECAP_RETURN_IF_ERROR(d.Check());
  world::CameraPoseOptions p;
  p.min_markers = s.min_markers;
  p.max_rms_px = s.max_rms_px;
  CLOSECAP_RETURN_IF_ERROR(p.Check());
  return s;
}

// The sensor pose in the world from transmitter-frame samples: field correction
// (positions; orientations only when asked), then world_from_magnetic (Sim3:
// positions scale, orientations only rotate).
Rigid3 ToWorld(const Rigid3& measured, const field_calibration::FieldCorrection* correction, bool correct_rot,
               const Sim3& world_from_magnetic) {
  return take_input::ToWorld(world_from_magnetic, take_input::CorrectedPose(measured, correction, correct_rot));
}

// A capsule (segment a-b, radius r; a sphere when a == b) of the hands.
struct Capsule {
  Eigen::Vector3f a, b;
  float r;
  bool Contains(const Eigen::Vector3f& p) const {
    const Eigen::Vector3f ab = b - a;
    const float l2 = ab.squaredNorm();
    const float u = l2 > 0 ? std::clamp((p - a).dot(ab) / l2, 0.f, 1.f) : 0.f;
    return (p - (a + u * ab)).squaredNorm() <= r * r;
  }
};

// The hands of the rig (roles <side>_hand_back, <side>_*_tip, <side>_forearm)
// at each of the host times, in the world, as capsules (StageOptions::remove_hands).
std::vector<Capsule> HandShapes(const std::map<int, std::string>& rig, const std::vector<tracker::TrackerSample>& samples,
                                const field_calibration::FieldCorrection* corr, const Sim3& world_from_magnetic,
                                const std::vector<int64_t>& times, const StageOptions& opt) {
  std::vector<Capsule> out;
  auto at = [&](int station, int64_t t) -> std::optional<Eigen::Vector3f> {
    std::string how;
    auto m = take_input::SensorPoseAt(samples, station, t, 0, 0, &how);
    if (!m.ok()) return std::nullopt;
    return ToWorld(*m, corr, false, world_from_magnetic).translation.cast<float>();
  };
  for (const std::string side : {"left", "right"}) {
    std::optional<int> back, forearm;
    std::vector<int> tips;
    for (const auto& [station, role] : rig) {
      if (role.rfind(side + "_", 0) != 0) continue;
      if (role == side + "_hand_back") back = station;
      else if (role == side + "_forearm") forearm = station;
      else if (role.size() > 4 && role.compare(role.size() - 4, 4, "_tip") == 0) tips.push_back(station);
    }
    for (int64_t t : times) {
      const auto hb = back ? at(*back, t) : std::nullopt;
      const auto fa = forearm ? at(*forearm, t) : std::nullopt;
      if (hb) out.push_back({*hb, *hb, static_cast<float>(opt.hand_radius_m)});
      for (int tip : tips) {
        const auto p = at(tip, t);
        if (p) out.push_back({hb ? *hb : *p, *p, static_cast<float>(opt.finger_radius_m)});
      }
      if (fa) {
        const Eigen::Vector3f from = hb ? *hb : *fa;
        const Eigen::Vector3f dir = hb && (*fa - *hb).norm() > 1e-3f ? Eigen::Vector3f((*fa - *hb).normalized())
                                                                     : Eigen::Vector3f::Zero();
        out.push_back({from, *fa + dir * static_cast<float>(opt.forearm_extension_m),
                       static_cast<float>(opt.forearm_radius_m)});
      }
    }
  }
  return out;
}

// The template's centroid and the eigen decomposition of its point covariance (eigenvalues ascending).
struct Principal {
  Vec3 centroid;
  Eigen::SelfAdjointEigenSolver<Mat3> axes;
};
Principal PrincipalAxes(const PointCloudData& t) {
  Vec3 c = Vec3::Zero();
  for (const auto& p : t.points) c += p.position.cast<double>();
  c /= static_cast<double>(t.points.size());
  Mat3 cov = Mat3::Zero();
  for (const auto& p : t.points) {
    const Vec3 d = p.position.cast<double>() - c;
    cov += d * d.transpose();
  }
  return {c, Eigen::SelfAdjointEigenSolver<Mat3>(cov)};
}

// The symmetry axis (object frame, unit) of a template whose principal
// variances show one: two smaller ones within `ratio` (elongated: bottle, pen)
// -> the largest axis; two larger ones (flat: plate, disc) -> the smallest.
struct Symmetry {
  Vec3 axis;
  bool elongated;  // the axis is the largest principal axis (bottle, pen), else the smallest (plate)
  std::optional<Vec3> point;  // a point on the axis (object frame); unset: the template centre
};
std::optional<Symmetry> SymmetryAxis(const PointCloudData& t, double ratio) {
  if (ratio <= 0 || t.points.size() < 10) return std::nullopt;
  const Principal pa = PrincipalAxes(t);
  const auto& es = pa.axes;
  const Vec3 l = es.eigenvalues();  // ascending
  if (l(0) > 0 && l(0) / l(1) >= ratio && l(1) / l(2) < ratio) return Symmetry{Vec3(es.eigenvectors().col(2)), true};
  if (l(1) > 0 && l(1) / l(2) >= ratio && l(0) / l(1) < ratio) return Symmetry{Vec3(es.eigenvectors().col(0)), false};
  return std::nullopt;
}

// The axis of near-rotational symmetry of a template with normals, through its
// centre c: for a surface of revolution every normal meets the axis, so the
// torque (p - c) x n has no component along it. The axis is the eigenvector of
// the smallest eigenvalue of mean(tau tau^T) / mean|p - c|^2 (tau the torque),
// and that eigenvalue says how well the surface fixes a turn about it (0 for a
// bottle; a cup's handle adds a little; a box's faces a lot).
struct RevolutionAxis {
  Vec3 axis = Vec3::UnitZ();
  Vec3 point = Vec3::Zero();  // on the axis
  double constraint = 1.0;
};

// The revolution constraint (as in FindRevolutionAxis) of the given points about a fixed axis.
double RevolutionConstraint(const PointCloudData& t, const std::vector<int>& subset, const RevolutionAxis& ra) {
  double tau2 = 0, r2 = 0;
  int n = 0;
  for (int i : subset) {
    const auto& p = t.points[static_cast<size_t>(i)];
    if (p.normal.squaredNorm() < 0.5) continue;
    const Vec3 arm = p.position.cast<double>() - ra.point;
    const double tau = arm.cross(p.normal.cast<double>().normalized()).dot(ra.axis);
    tau2 += tau * tau;
    r2 += arm.squaredNorm();
    ++n;
  }
  return n >= 10 && r2 > 0 ? tau2 / r2 : 1.0;
}
RevolutionAxis FindRevolutionAxis(const PointCloudData& t, const Vec3& centre, double keep_fraction) {
  std::vector<std::pair<Vec3, Vec3>> pn;  // position, unit normal
  for (const auto& p : t.points)
    if (p.normal.squaredNorm() > 0.5) pn.emplace_back(p.position.cast<double>(), p.normal.cast<double>().normalized());
  RevolutionAxis out;
  if (pn.size() < 10) return out;
  std::vector<char> keep(pn.size(), 1);
  Vec3 c = centre;
  for (int iter = 0; iter < 4; ++iter) {
    // Axis direction: least torque about c over the kept points.
    Mat3 m = Mat3::Zero();
    double r2 = 0;
    for (size_t i = 0; i < pn.size(); ++i) {
      if (!keep[i]) continue;
      const Vec3 arm = pn[i].first - c;
      const Vec3 tau = arm.cross(pn[i].second);
      m += tau * tau.transpose();
      r2 += arm.squaredNorm();
    }
    if (!(r2 > 0)) return out;
    Eigen::SelfAdjointEigenSolver<Mat3> es(m / r2);
    const Vec3 a = es.eigenvectors().col(0);
    out.axis = a;
    out.constraint = es.eigenvalues()(0);
    // The point on the axis: ((p - c) x n) . a = (p x n) . a - c . (n x a) = 0 in least squares.
    Mat3 ata = Mat3::Zero();
    Vec3 atb = Vec3::Zero();
    for (size_t i = 0; i < pn.size(); ++i) {
      if (!keep[i]) continue;
      const Vec3 row = pn[i].second.cross(a);
      ata += row * row.transpose();
      atb += row * pn[i].first.cross(pn[i].second).dot(a);
    }
    // Rank 2 (any point along the axis fits): regularise towards the centre.
    const Vec3 c_new = (ata + 1e-6 * Mat3::Identity()).ldlt().solve(atb + 1e-6 * centre);
    if (c_new.allFinite()) c = c_new;
    out.point = c;
    // Drop the points that least fit a surface of revolution (a cup's handle) for the next round.
    std::vector<double> res(pn.size());
    for (size_t i = 0; i < pn.size(); ++i) res[i] = std::abs((pn[i].first - c).cross(pn[i].second).dot(a));
    std::vector<double> sorted = res;
    const size_t k = std::min(sorted.size() - 1, static_cast<size_t>(keep_fraction * sorted.size()));
    std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
    for (size_t i = 0; i < pn.size(); ++i) keep[i] = res[i] <= sorted[k];
  }
  return out;
}

// Full extent (metres) of the template along its smallest principal axis.
double ThinnestExtent(const PointCloudData& t) {
  if (t.points.size() < 3) return 0.0;
  const Principal pa = PrincipalAxes(t);
  const Vec3& c = pa.centroid;
  const Vec3 a = pa.axes.eigenvectors().col(0);
  double lo = 1e300, hi = -1e300;
  for (const auto& p : t.points) {
    const double v = a.dot(p.position.cast<double>() - c);
    lo = std::min(lo, v), hi = std::max(hi, v);
  }
  return hi - lo;
}

std::string Fmt2(const char* fmt, double a, double b) {
  char buf[200];
  std::snprintf(buf, sizeof buf, fmt, a, b);
  return buf;
}

// Replaces the turn of `found` about the object-frame `axis` relative to
// `prior` by the prior's (swing-twist split of prior^-1 * found), keeping where
// `found` puts the template centre `c`.
// With `axial`, the template centre's position along the (posed) axis comes
// from the prior too (elongated templates slide along their axis).
Rigid3 TwistFromPrior(const Rigid3& found, const Rigid3& prior, const Vec3& axis, const Vec3& c, bool axial,
                      double* twist_deg) {
  Quat delta = (prior.rotation.inverse() * found.rotation).normalized();
  const Vec3 v = delta.vec().dot(axis) * axis;
  Quat twist(delta.w(), v.x(), v.y(), v.z());
  if (twist.norm() < 1e-12) twist = Quat::Identity();
  twist.normalize();
  *twist_deg = RotationErrorDeg(twist, Quat::Identity());
  const Quat swing = (delta * twist.inverse()).normalized();
  Rigid3 out;
  out.rotation = (prior.rotation * swing).normalized();
  out.translation = found * c - out.rotation * c;
  if (axial) {
    const Vec3 a = out.rotation * axis;
    out.translation += a * (prior * c - found * c).dot(a);
  }
  return out;
}

// Nearest-neighbour distances on a hash grid (qa colouring only).
class PointGrid {
 public:
  PointGrid(const std::vector<Eigen::Vector3f>& pts, float cell) : cell_(cell) {
    for (size_t i = 0; i < pts.size(); ++i) cells_[Key(pts[i])].push_back(pts[i]);
  }
  // Distance to the nearest point, capped at `cap` (searched within one cell ring).
  float Nearest(const Eigen::Vector3f& p, float cap) const {
    float best = cap * cap;
    const auto c = Cell(p);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = cells_.find(Pack(c[0] + dx, c[1] + dy, c[2] + dz));
          if (it == cells_.end()) continue;
          for (const auto& q : it->second) best = std::min(best, (q - p).squaredNorm());
        }
    return std::sqrt(best);
  }

 private:
  std::array<int64_t, 3> Cell(const Eigen::Vector3f& p) const {
    return {static_cast<int64_t>(std::floor(p.x() / cell_)), static_cast<int64_t>(std::floor(p.y() / cell_)),
            static_cast<int64_t>(std::floor(p.z() / cell_))};
  }
  static int64_t Pack(int64_t x, int64_t y, int64_t z) {
    return ((x & 0x1FFFFF) << 42) | ((y & 0x1FFFFF) << 21) | (z & 0x1FFFFF);
  }
  int64_t Key(const Eigen::Vector3f& p) const {
    auto c = Cell(p);
    return Pack(c[0], c[1], c[2]);
  }
  float cell_;
  std::unordered_map<int64_t, std::vector<Eigen::Vector3f>> cells_;
};

struct ObjectResult {
  std::string id;
  Rigid3 world_from_object, object_from_marker, prior_world_from_object;
  bool has_prior = false;
  std::string prior = "none";
  std::string prior_from_take;
  AlignmentResult align;
  int scene_points = 0;
  int template_points_below_floor = 0;  // cut from the template before ICP (cut_template_at_floor)
  std::string marker_how;
  size_t frames = 0;  // leading Kinect frames fused for this object
  std::vector<int64_t> kinect_frames;
  int64_t kinect_host_ns = 0;
  int hand_points_removed = 0;
  bool unrefined_prior = false;  // the gate fell back to the prior itself
  bool marker_moved = false;     // the data contradicted the prior: the marker was re-attached
  bool planar = false;           // resting: 3-DOF alignment on the floor (planar_resting)
  Rigid3 marker_prior_world_from_object;  // the prior before its projection onto resting poses
  const char* Method() const { return unrefined_prior ? "prior" : AlignmentSourceName(align.source); }
};

class TemplateAlignmentStage : public Stage {
 public:
  std::string Name() const override { return "template_alignment"; }
  int Version() const override { return 18; }
  Scope GetScope() const override { return Scope::kTake; }
  bool AppliesTo(const StageContext& ctx) const override { return ctx.take && !ctx.take->objects.empty(); }
  std::vector<InputDecl> Inputs() const override {
    return {{"tracker_import", "tracker.csv", Relation::kSame, false},
            {"field_calibration", "correction.json", Relation::kSession, /*optional=*/true},
            {"world_alignment", "world.json", Relation::kSession, false},
            {"scan_fusion", "cloud.ply", Relation::kObjectsOfTake, false},
            {"template_alignment", "poses.json", Relation::kPreviousTake, /*optional=*/true},
            {"camera_intrinsics", "intrinsics.yaml", Relation::kSession, /*optional=*/true}};
  }
  std::vector<std::string> Outputs() const override { return {"poses.json", "qa.png", "qa.json"}; }

  json DefaultOptions() const override {
    StageOptions s;
    json j = json::parse(TemplateAlignmentOptionsToJson(s.align));
    j.erase("seed");  // from the node key (ctx.seed)
    j["frames"] = s.frames;
    j["camera_frames"] = s.camera_frames;
    j["fusion_band_ratio"] = s.fusion_band_ratio;
    j["motion_distance_m"] = s.motion_distance_m;
    j["motion_margin_ms"] = s.motion_margin_ms;
    j["remove_hands"] = s.remove_hands;
    j["hand_radius_m"] = s.hand_radius_m;
    j["finger_radius_m"] = s.finger_radius_m;
    j["forearm_radius_m"] = s.forearm_radius_m;
    j["forearm_extension_m"] = s.forearm_extension_m;
    j["min_depth_m"] = s.min_depth_m;
    j["max_depth_m"] = s.max_depth_m;
    j["depth_edge_ratio"] = s.depth_edge_ratio;
    j["floor_distance_m"] = s.floor_distance_m;
    j["scene_crop_margin_m"] = s.scene_crop_margin_m;
    j["marker_window_ms"] = s.marker_window_ms;
    j["latency_ms"] = s.latency_ms;
    j["correct_orientations"] = s.correct_orientations;
    j["refinement"] = s.refinement;
    j["min_markers"] = s.min_markers;
    j["max_rms_px"] = s.max_rms_px;
    j["symmetry_eigen_ratio"] = s.symmetry_eigen_ratio;
    j["axial_from_prior"] = s.axial_from_prior;
    j["cut_template_at_floor"] = s.cut_template_at_floor;
    j["revolution_constraint"] = s.revolution_constraint;
    j["revolution_keep_fraction"] = s.revolution_keep_fraction;
    j["min_thickness_m"] = s.min_thickness_m;
    j["max_prior_deviation_m"] = s.max_prior_deviation_m;
    j["max_prior_deviation_deg"] = s.max_prior_deviation_deg;
    j["planar_resting"] = s.planar_resting;
    j["planar_max_tilt_deg"] = s.planar_max_tilt_deg;
    j["planar_max_floor_gap_m"] = s.planar_max_floor_gap_m;
    j["visible_revolution_constraint"] = s.visible_revolution_constraint;
    j["template_normal_radius_m"] = s.template_normal_radius_m;
    j["max_twist_deviation_deg"] = s.max_twist_deviation_deg;
    j["floor_refinement"] = s.floor_refinement;
    j["colour_refinement"] = s.colour_refinement;
    j["colour_refinement_max_thickness_m"] = s.colour_refinement_max_thickness_m;
    return j;
  }
  Status CheckOptions(const json& o) const override { return ParseOptions(o).status(); }

  static std::string Where(const StageContext& ctx) {
    return "session " + ctx.session->id + ", take " + ctx.take->id + ", template_alignment";
  }

  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    const std::string where = Where(ctx);
    CLOSECAP_ASSIGN_OR_RETURN(StageOptions opt, ParseOptions(ctx.options));
    const std::string dir = "kinect/" + ctx.take->recording;
    std::vector<std::string> raw{"session.yaml", "kinect/intrinsics.yaml", dir + "/frames.csv"};
    auto rows = session::ReadFramesCsv(ctx.session->path / dir / "frames.csv");
    if (!rows.ok()) return rows.status().WithContext(where);
    if (rows->empty()) return FailedPrecondition(where + ": " + dir + "/frames.csv lists no frames");
    for (size_t i = 0; i < rows->size() && i < static_cast<size_t>(opt.frames); ++i) {
      for (const std::string& f : {(*rows)[i].color_file, (*rows)[i].depth_file}) {
        const std::string rel = dir + "/" + f;
        std::error_code ec;
        if (!fs::is_regular_file(ctx.session->path / rel, ec))
          return NotFound(where + ": Kinect frame " + std::to_string((*rows)[i].index) + ": " +
                          (ctx.session->path / rel).string() + " (listed in " + dir +
                          "/frames.csv) does not exist");
        raw.push_back(rel);
      }
    }
    std::set<std::string> scans;
    for (const auto& id : ctx.take->objects) {
      const ObjectConfig* o = ctx.session->FindObject(id);
      if (o && !o->scan.empty()) scans.insert(o->scan);
    }
    for (const auto& s : scans) {
      raw.push_back("liberty/" + s + ".txt");
      raw.push_back("liberty/" + s + ".idx");
    }
    return raw;
  }

  Status Run(const StageContext& ctx) const override;
};

// ---------------------------------------------------------------------------------------------------------
// The steps of Run(), in the order it takes them: the take's inputs, its Kinect view and camera pose, the
// scenes; then per object (AlignObject) the marker, the prior, the search, the symmetry, the gate, the
// colour refinement and its QA; then the outputs. Each step is one function that says why it exists.

// The confident object_from_marker offset an earlier take of the session left for an object.
struct Offset {
  Rigid3 object_from_marker;
  std::string from_take;
};
using PreviousOffsets = std::map<std::string, Offset>;  // object -> latest confident offset

// Step: the previous take's offsets. A marker can be re-taped between the scan and a take, so the offset a
// previous take confirmed is a better prior than the scan's. Only confident results count: a take that was
// not sure carries the older offset on (poses.json "carried").
Result<PreviousOffsets> ReadPreviousOffsets(const StageContext& ctx, const std::string& where) {
  PreviousOffsets previous;
  for (const InputFile* in : ctx.Inputs("template_alignment/poses.json")) {
    CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(in->path));
    json p = json::parse(text, nullptr, false);
    const std::string pw = where + ", previous take " + in->from.take + " " + in->path.string();
    if (!p.is_object()) return DataLoss(pw + ": not JSON");
    if (p.contains("carried"))
      for (const auto& [id, c] : p["carried"].items()) {
        auto r = PoseFromJson(c.value("object_from_marker", json()), pw + ", carried." + id);
        if (!r.ok()) return r.status();
        previous[id] = {*r, c.value("from_take", in->from.take)};
      }
    if (p.contains("objects"))
      for (const auto& [id, o] : p["objects"].items()) {
        if (!o.value("confident", false)) continue;  // keep the older carried offset
        auto r = PoseFromJson(o.value("object_from_marker", json()), pw + ", objects." + id);
        if (!r.ok()) return r.status();
        previous[id] = {*r, p.value("take", in->from.take)};
      }
  }
  return previous;
}

// The take's Kinect view: the camera's intrinsics and the leading frames of the take's recording.
struct KinectView {
  fs::path intr_path;
  world::CameraIntrinsics intr;
  double depth_scale = 0.0;  // metres per depth unit (ReadRgbdIntrinsicsYaml)
  bool lens_distorted = false;
  std::vector<Eigen::Vector2d> pixel_rays;  // per pixel (lens_distorted only): the normalised ray
  std::string kdir;                         // kinect/<recording>
  std::vector<session::FrameRow> rows;      // frames.csv
  size_t nframes = 0;                       // leading frames considered (<= StageOptions::frames)
  std::vector<RgbdImage> images;
  std::vector<int64_t> frame_indices, frame_host_ns;
};

// Step: the Kinect view's intrinsics and frame list. The session's ChArUco calibration (camera_intrinsics)
// wins over the nominal kinect/intrinsics.yaml; its distortion is undone in the back-projection, its
// depth_scale honoured. Everything that can be wrong with the recording is said here, before any work.
Result<KinectView> OpenKinectView(const StageContext& ctx, const StageOptions& opt, const std::string& where) {
  const SessionConfig& sess = *ctx.session;
  KinectView view;
  view.intr_path = sess.path / "kinect" / "intrinsics.yaml";
  for (const InputFile* in : ctx.Inputs("camera_intrinsics/intrinsics.yaml")) view.intr_path = in->path;
  auto intr = world::ReadIntrinsicsYaml(view.intr_path);
  if (!intr.ok()) return intr.status().WithContext(where);
  view.intr = *intr;
  auto rgbd_intr = ReadRgbdIntrinsicsYaml(view.intr_path);
  if (!rgbd_intr.ok()) return rgbd_intr.status().WithContext(where);
  view.depth_scale = rgbd_intr->depth_scale;
  // Depth pixel (u, v) is seen along colour pixel (u - dx, v - dy)'s ray (depth_registration_px).
  const Eigen::Vector2d reg = rgbd_intr->registration_px;
  view.lens_distorted = lens::HasDistortion(intr->distortion) || !reg.isZero();
  if (view.lens_distorted)
    view.pixel_rays = lens::RayTable(intr->fx, intr->fy, intr->cx + reg.x(), intr->cy + reg.y(), intr->distortion,
                                     intr->width, intr->height);
  view.kdir = "kinect/" + ctx.take->recording;
  std::vector<std::string> kinect_warnings;
  CLOSECAP_RETURN_IF_ERROR(session::CheckRecordingFiles(sess.path, ctx.take->recording, session::kCheckKinect,
                                                        &kinect_warnings).WithContext(where));
  for (const auto& w : kinect_warnings) ctx.Warn(where + ": " + w);
  auto rows = session::ReadFramesCsv(sess.path / view.kdir / "frames.csv");
  if (!rows.ok()) return rows.status().WithContext(where);
  view.rows = std::move(*rows);
  view.nframes = std::min(view.rows.size(), static_cast<size_t>(opt.frames));
  if (view.nframes == 0) return FailedPrecondition(where + ": " + view.kdir + "/frames.csv lists no frames");
  return view;
}

// The camera pose of the take and how it was found (qa.json "camera").
struct CameraFix {
  world::MarkerLayout layout;
  std::optional<world::CameraPose> camera;  // the lowest-RMS PnP, then refined with the floor
  std::vector<world::MarkerDetection> detections;  // of the frame that gave `camera`
  int64_t frame = -1;
  json tries = json::array();  // one per frame searched for markers
  json floor_qa;               // RefineCameraWithFloor's report (null when off)
};

// One frame's try at the camera pose from the floor markers; keeps it in `fix` if its RMS is the lowest.
Status TryCameraPose(const RgbdImage& img, const session::FrameRow& r, const world::MarkerDetectorOptions& det_opt,
                     const world::CameraPoseOptions& pose_opt, const KinectView& view, const std::string& fw,
                     CameraFix* fix) {
  world::GrayImage gray;
  gray.width = img.width;
  gray.height = img.height;
  gray.pixels.resize(img.color.size());
  for (size_t k = 0; k < img.color.size(); ++k) {
    const auto& c = img.color[k];
    gray.pixels[k] = static_cast<uint8_t>(std::lround(0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]));
  }
  auto det = world::DetectMarkers(gray, det_opt);
  if (!det.ok()) return det.status().WithContext(fw);
  auto pose = world::EstimateCameraPose(*det, fix->layout, view.intr, pose_opt);
  json t = {{"frame", r.index}, {"markers_detected", det->size()}};
  if (pose.ok()) {
    t["rms_px"] = pose->rms_px;
    t["marker_ids"] = pose->marker_ids;
    if (!pose->rejected_ids.empty()) t["rejected_ids"] = pose->rejected_ids;
    if (!fix->camera || pose->rms_px < fix->camera->rms_px) {
      fix->camera = *pose;
      fix->detections = *det;
      fix->frame = r.index;
    }
  } else {
    t["error"] = pose.status().message();
  }
  fix->tries.push_back(t);
  return Status::Ok();
}

// Step: load the leading frames and find the camera in them. The camera is static, so the floor markers
// are searched in the first camera_frames frames only (one PnP per frame, the lowest RMS wins); the
// frames are checked against the intrinsics as they are read.
Result<CameraFix> LoadFramesAndFindCamera(const StageContext& ctx, const StageOptions& opt,
                                          const std::string& where, KinectView* view) {
  const SessionConfig& sess = *ctx.session;
  const std::string& kdir = view->kdir;
  CameraFix fix;
  if (sess.marker_layout.empty()) return FailedPrecondition(where + ": the session has no marker_layout");
  auto layout = world::ReadMarkerLayoutYaml(sess.marker_layout);
  if (!layout.ok()) return layout.status().WithContext(where);
  fix.layout = std::move(*layout);
  world::MarkerDetectorOptions det_opt;
  det_opt.dictionary = !fix.layout.dictionary.empty() ? fix.layout.dictionary : "DICT_6X6_250";
  det_opt.dictionary_file = fix.layout.dictionary_file;
  det_opt.refinement = opt.refinement;
  world::CameraPoseOptions pose_opt;
  pose_opt.min_markers = opt.min_markers;
  pose_opt.max_rms_px = opt.max_rms_px;
  for (size_t i = 0; i < view->nframes; ++i) {
    if (ctx.Cancelled()) return Interrupted("cancelled");
    const auto& r = view->rows[i];
    const std::string fw = where + ", Kinect frame " + std::to_string(r.index) + " (" + kdir + "/" + r.color_file + ")";
    RgbdFramePaths paths{std::to_string(r.index), sess.path / kdir / r.color_file, sess.path / kdir / r.depth_file};
    auto img = LoadRgbdImage(paths);
    if (!img.ok()) return img.status().WithContext(fw);
    if (img->width != view->intr.width || img->height != view->intr.height)
      return InvalidArgument(fw + ": image is " + std::to_string(img->width) + "x" + std::to_string(img->height) +
                             " but " + view->intr_path.string() + " is for " + std::to_string(view->intr.width) + "x" +
                             std::to_string(view->intr.height));
    if (i < static_cast<size_t>(opt.camera_frames))  // the camera is static: markers in the first frames only
      CLOSECAP_RETURN_IF_ERROR(TryCameraPose(*img, r, det_opt, pose_opt, *view, fw, &fix));
    view->images.push_back(std::move(*img));
    view->frame_indices.push_back(r.index);
    view->frame_host_ns.push_back(r.host_timestamp);
  }
  if (!fix.camera)
    return FailedPrecondition(where + ": no camera pose from the floor markers in the first " +
                              std::to_string(std::min<size_t>(view->nframes, opt.camera_frames)) + " frames of " + kdir +
                              " (first: " + fix.tries[0].value("error", std::string("?")) + "); layout " +
                              sess.marker_layout.string());
  return fix;
}

// Per-pixel fusion of the first n frames (metres, 0 = invalid): the mean of the valid depths near their
// median, valid in more than half of the frames. Kept per n: the floor refinement and the scene of all
// frames use the same one.
class DepthFusion {
 public:
  DepthFusion(const KinectView& view, const StageOptions& opt) : view_(view), opt_(opt) {}
  int Width() const { return view_.images[0].width; }
  int Height() const { return view_.images[0].height; }

  const std::vector<float>& Fused(size_t n) {
    if (auto it = fused_.find(n); it != fused_.end()) return it->second;
    const std::vector<RgbdImage>& images = view_.images;
    std::vector<float>& depth = fused_[n];
    depth.assign(static_cast<size_t>(Width()) * Height(), 0.0f);
    std::vector<uint16_t> vals;
    for (size_t p = 0; p < depth.size(); ++p) {
      vals.clear();
      for (size_t k = 0; k < n; ++k)
        if (images[k].depth_mm[p] > 0) vals.push_back(images[k].depth_mm[p]);
      if (vals.size() * 2 <= n && n > 1) continue;  // valid in too few frames
      if (vals.empty()) continue;
      std::sort(vals.begin(), vals.end());
      const double med = vals[vals.size() / 2];
      double z = med;
      if (opt_.fusion_band_ratio > 0) {
        // The mean of the depths near the median: a hand passing through a minority of the frames stays out.
        double sum = 0;
        int cnt = 0;
        for (uint16_t v : vals)
          if (std::abs(v - med) <= opt_.fusion_band_ratio * med) sum += v, ++cnt;
        z = sum / cnt;  // cnt >= 1: the median itself
      }
      depth[p] = static_cast<float>(z * view_.depth_scale);
    }
    return depth;
  }

 private:
  const KinectView& view_;
  const StageOptions& opt_;
  std::map<size_t, std::vector<float>> fused_;
};

// Step: refine the camera with the floor. The markers fix the camera's bearings well but its range poorly
// (two or three small markers 1.3 m away); the floor in depth pins its height and tilt, and with them the
// range (world_alignment's RefineCameraPoseWithFloor). The resting alignment relies on the floor being at
// z = 0 in the scene.
Status RefineCameraWithFloor(const StageContext& ctx, const StageOptions& opt, const std::string& where,
                             const KinectView& view, DepthFusion* fusion, CameraFix* fix) {
  if (!opt.floor_refinement) return Status::Ok();
  auto fr = world::RefineCameraPoseWithFloor(*fix->camera, fix->detections, fix->layout, view.intr,
                                             fusion->Fused(view.images.size()), fusion->Width(), fusion->Height(),
                                             world::FloorRefinementOptions());
  if (!fr.ok()) return fr.status().WithContext(where + ", camera floor refinement");
  fix->floor_qa = {{"refined", fr->refined},
                   {"floor_points", fr->floor_points},
                   {"plane_rms_mm", fr->plane_rms_m * 1e3},
                   {"pnp_floor_height_mm", fr->pnp_floor_height_m * 1e3},
                   {"pnp_floor_tilt_deg", fr->pnp_floor_tilt_rad * 180.0 / M_PI},
                   {"correction_mm", fr->correction_mm},
                   {"correction_deg", fr->correction_deg},
                   {"floor_rejected_ids", fr->floor_rejected_ids}};
  if (fr->refined) {
    fix->floor_qa["world_from_camera_pnp"] = PoseJson(fix->camera->world_from_camera);
    fix->camera = fr->pose;
  } else {
    fix->floor_qa["fallback_reason"] = fr->fallback_reason;
    ctx.Warn("camera pose not refined with the floor: " + fr->fallback_reason);
  }
  return Status::Ok();
}

// A scene: the first n frames fused per pixel, back-projected into the world, floor and hands removed.
struct Scene {
  PointCloudData cloud;
  int hand_points_removed = 0;
  int hand_shapes = 0;
  std::vector<Eigen::Vector3f> hand_points;  // the removed ones (the template is not expected there)
};

// The scenes of the take, one per distinct n (objects that start moving early use fewer frames), each
// built on first use.
class SceneCache {
 public:
  SceneCache(const StageContext& ctx, const StageOptions& opt, const KinectView& view,
             const take_input::TakeSensorInputs& sensors, const Rigid3& world_from_camera, DepthFusion* fusion)
      : ctx_(ctx), opt_(opt), view_(view), sensors_(sensors), world_from_camera_(world_from_camera),
        fusion_(fusion) {}

  const Scene& Of(size_t n) {
    auto it = scenes_.find(n);
    if (it != scenes_.end()) return it->second;
    const StageOptions& opt = opt_;
    const world::CameraIntrinsics* intr = &view_.intr;
    const Rigid3& world_from_camera = world_from_camera_;
    Scene& sc = scenes_[n];
    PointCloudData& cloud = sc.cloud;
    cloud.viewpoint = world_from_camera.translation;
    const int w = fusion_->Width(), h = fusion_->Height();
    const std::vector<float>& depth = fusion_->Fused(n);
    std::vector<Capsule> hands;
    if (opt.remove_hands) {
      std::vector<int64_t> times(view_.frame_host_ns.begin(), view_.frame_host_ns.begin() + n);
      hands = HandShapes(ctx_.session->rig, sensors_.samples, sensors_.Correction(), sensors_.world_from_magnetic,
                         times, opt);
    }
    sc.hand_shapes = static_cast<int>(hands.size());
    const Mat3 r = world_from_camera.rotation.toRotationMatrix();
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float z = depth[static_cast<size_t>(y) * w + x];
        if (!(z >= opt.min_depth_m && z <= opt.max_depth_m)) continue;
        bool edge = false;
        static const int kNeighbours[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
        for (const auto& nb : kNeighbours) {
          const int xx = x + nb[0], yy = y + nb[1];
          if (xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
          const float zn = depth[static_cast<size_t>(yy) * w + xx];
          if (zn > 0 && std::abs(zn - z) > opt.depth_edge_ratio * z) edge = true;
        }
        if (edge) continue;
        const Vec3 pc = view_.lens_distorted ? Vec3(view_.pixel_rays[static_cast<size_t>(y) * w + x].x() * z,
                                                    view_.pixel_rays[static_cast<size_t>(y) * w + x].y() * z, z)
                                             : Vec3((x - intr->cx) * z / intr->fx, (y - intr->cy) * z / intr->fy, z);
        const Vec3 pw = r * pc + world_from_camera.translation;
        if (pw.z() < opt.floor_distance_m) continue;
        CloudPoint cp;
        cp.position = pw.cast<float>();
        bool hand = false;
        for (const Capsule& c : hands)
          if (c.Contains(cp.position)) {
            hand = true;
            break;
          }
        if (hand) {
          ++sc.hand_points_removed;
          sc.hand_points.push_back(cp.position);
          continue;
        }
        const auto& c = view_.images[0].color[static_cast<size_t>(y) * w + x];
        cp.colour = Eigen::Vector3f(c[0], c[1], c[2]) / 255.0f;
        cloud.points.push_back(cp);
      }
    cloud.has_colour = true;
    return sc;
  }

 private:
  const StageContext& ctx_;
  const StageOptions& opt_;
  const KinectView& view_;
  const take_input::TakeSensorInputs& sensors_;
  const Rigid3 world_from_camera_;
  DepthFusion* fusion_;
  std::map<size_t, Scene> scenes_;
};

// What every object of the take shares: the take's inputs, its view, its camera and its scenes.
struct TakeView {
  const StageContext& ctx;
  const StageOptions& opt;
  const std::string& where;
  const take_input::TakeSensorInputs& sensors;
  const InputFile* tracker_in;
  const PreviousOffsets& previous;
  const KinectView& view;
  const Rigid3& world_from_camera;
  SceneCache* scenes;
};

// Everything the per-object steps find out about one object, in the order they find it.
struct ObjectWork {
  std::string ow;  // where, for messages
  const ObjectConfig* oc = nullptr;
  // LoadTemplate
  const InputFile* tmpl_in = nullptr;
  PointCloudData tmpl;
  // MarkerAtSceneTime
  std::optional<int64_t> moves;  // host time the object's sensor starts moving
  const Scene* sc = nullptr;     // the scene of the frames before it moves
  Rigid3 world_from_marker;
  // PriorOffset
  std::optional<Rigid3> object_from_marker_prior;
  // PriorPose
  Vec3 centre_obj = Vec3::Zero();  // template centre (object frame)
  double radius = 0.0;             // template radius about it
  AlignmentPriors priors;
  // CropScene
  PointCloudData scene;
  PointCloudData tmpl_cut;
  bool use_cut = false;  // ICP aligns tmpl_cut (the template above the floor at the guess), else tmpl
  const PointCloudData& IcpTemplate() const { return use_cut ? tmpl_cut : tmpl; }
  // Search
  double thickness = 0.0;
  bool too_thin = false;
  AlignmentResult found;
  // DecideSymmetry
  std::optional<Symmetry> axis;  // the turn about it comes from the prior
  RevolutionAxis revolution;
  std::optional<double> visible_constraint;
  std::optional<Vec3> symmetry_axis_scan;  // the axis before the resting pose decided on it
  // DecideGate
  double twist_deg = 0;
  std::string gate;
  // RefineWithColour
  json colour_qa;
  // the result and its qa.json entry
  ObjectResult res;
  json qa;
};

// One AlignTemplate call on the object's (cut) template and cropped scene.
Result<AlignmentResult> RunAlignment(const ObjectWork& w, const StageOptions& opt, const AlignmentPriors& pr,
                                     AlignmentMethod method) {
  TemplateAlignmentOptions o = opt.align;
  o.method = method;
  // PCL's SAC-IA and prerejective draw from the process-wide rand(): one at a time. The rest
  // (ICP, RANSAC with its own generator) is thread-safe.
  std::unique_lock<std::mutex> lock(g_align_mutex, std::defer_lock);
  if (method == AlignmentMethod::kSacIa || method == AlignmentMethod::kPrerejective) lock.lock();
  return AlignTemplate(w.IcpTemplate(), w.scene, pr, o);
}

// Step: the object's template (scan_fusion's cloud), its normals re-estimated: the fused cloud's own
// scatter too much on thin walls for the revolution and facing tests (template_normal_radius_m).
Status LoadTemplate(const TakeView& tv, const std::string& id, ObjectWork* w) {
  w->ow = tv.where + ", object " + id;
  w->oc = tv.ctx.session->FindObject(id);
  if (!w->oc) return InvalidArgument(w->ow + ": not an object of the session");
  for (const InputFile* in : tv.ctx.Inputs("scan_fusion/cloud.ply"))
    if (in->from.object == id) w->tmpl_in = in;
  if (!w->tmpl_in) return FailedPrecondition(w->ow + ": no scan_fusion/cloud.ply (the object has no scan)");
  auto tmpl = ReadPointCloud(w->tmpl_in->path);
  if (!tmpl.ok()) return tmpl.status().WithContext(w->ow + ", template");
  if (!tmpl->has_normals)
    return FailedPrecondition(w->ow + ": template " + w->tmpl_in->path.string() + " has no unit normals");
  if (tv.opt.template_normal_radius_m > 0) {
    Status st = ReestimateNormals(&*tmpl, tv.opt.template_normal_radius_m);
    if (!st.ok()) return st.WithContext(w->ow + ", template " + w->tmpl_in->path.string());
  }
  w->tmpl = std::move(*tmpl);
  w->res.id = id;
  return Status::Ok();
}

// Step: the frames before the object's sensor moves (at least the first) and world_from_marker over
// their time span. A frame after the object started moving would smear it in the fused scene, and the
// marker must be where the object was when those frames saw it.
Status MarkerAtSceneTime(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  const KinectView& view = tv.view;
  ObjectResult& res = w->res;
  size_t n_frames = view.images.size();
  w->moves = take_input::MotionStartNs(tv.sensors.samples, w->oc->station, view.frame_host_ns[0],
                                       static_cast<int64_t>(100e6), opt.motion_distance_m);
  const auto& moves = w->moves;
  if (moves) {
    const int64_t limit = *moves - static_cast<int64_t>(opt.motion_margin_ms * 1e6);
    n_frames = 1;
    while (n_frames < view.images.size() && view.frame_host_ns[n_frames] < limit) ++n_frames;
  }
  res.frames = n_frames;
  std::vector<int64_t> used_indices(view.frame_indices.begin(), view.frame_indices.begin() + n_frames);
  int64_t host_sum = 0;
  for (size_t k = 0; k < n_frames; ++k) host_sum += view.frame_host_ns[k];
  res.kinect_host_ns = host_sum / static_cast<int64_t>(n_frames);
  res.kinect_frames = used_indices;
  const int64_t half_window = static_cast<int64_t>(opt.marker_window_ms * 0.5e6);
  int64_t before = res.kinect_host_ns - view.frame_host_ns[0] + half_window;
  int64_t after = view.frame_host_ns[n_frames - 1] - res.kinect_host_ns + half_window;
  if (moves) after = std::max<int64_t>(0, std::min(after, *moves - res.kinect_host_ns));
  w->sc = &tv.scenes->Of(n_frames);
  res.hand_points_removed = w->sc->hand_points_removed;
  auto measured =
      take_input::SensorPoseAt(tv.sensors.samples, w->oc->station, res.kinect_host_ns, before, after, &res.marker_how);
  if (!measured.ok())
    return measured.status().WithContext(w->ow + ", " + tv.tracker_in->path.string() + " (station " +
                                         std::to_string(w->oc->station) + ")");
  w->world_from_marker = ToWorld(*measured, tv.sensors.Correction(), opt.correct_orientations,
                                 tv.sensors.world_from_magnetic);
  return Status::Ok();
}

// Step: the prior offset object_from_marker: the previous take's confident one, else the scan's (object
// frame = the scan's world frame, so at scan time object_from_marker = world_from_marker).
Status PriorOffset(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  const ObjectConfig* oc = w->oc;
  ObjectResult& res = w->res;
  if (auto it = tv.previous.find(res.id); it != tv.previous.end()) {
    w->object_from_marker_prior = it->second.object_from_marker;
    res.prior = "previous_take";
    res.prior_from_take = it->second.from_take;
  } else if (!oc->scan.empty()) {
    std::vector<tracker::TrackerSample> scan_samples;
    tracker::ImportReport rep;
    tracker::ImportOptions iopt;
    iopt.latency_ms = opt.latency_ms;
    const std::string sw = w->ow + ", scan recording " + oc->scan;
    CLOSECAP_RETURN_IF_ERROR(
        tracker::ImportRecording(tv.ctx.session->path, oc->scan, iopt, &scan_samples, &rep).WithContext(sw));
    for (const auto& wn : rep.warnings) tv.ctx.Warn(sw + ": " + wn);
    std::vector<Rigid3> poses;
    for (const auto& s : scan_samples)
      if (s.station == oc->station) poses.push_back(Rigid3(s.orientation, s.position_m));
    if (!poses.empty()) {
      auto avg = field_calibration::AveragePoses(poses);
      if (!avg.ok()) return avg.status().WithContext(sw + ", station " + std::to_string(oc->station));
      // Object frame = the scan's world frame: object_from_marker = world_from_marker at scan time.
      w->object_from_marker_prior =
          ToWorld(avg->pose, tv.sensors.Correction(), opt.correct_orientations, tv.sensors.world_from_magnetic);
      res.prior = "scan";
    }
  }
  return Status::Ok();
}

// Step: the prior pose and what constrains the search. prior world_from_object = world_from_marker *
// inverse(object_from_marker); an object resting on the floor as in its scan gets its prior projected onto
// resting poses (height and tilt from the floor, 3-DOF ICP); a manual pose (config) overrides everything.
Status PriorPose(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  ObjectResult& res = w->res;
  AlignmentPriors& priors = w->priors;
  const PointCloudData& tmpl = w->tmpl;
  Vec3& centre_obj = w->centre_obj;
  double& radius = w->radius;
  for (const auto& p : tmpl.points) centre_obj += p.position.cast<double>();
  centre_obj /= static_cast<double>(tmpl.points.size());
  for (const auto& p : tmpl.points) radius = std::max(radius, (p.position.cast<double>() - centre_obj).norm());
  if (w->object_from_marker_prior) {
    res.prior_world_from_object = w->world_from_marker * w->object_from_marker_prior->Inverse();
    res.has_prior = true;
    priors.prior_scene_from_template = res.prior_world_from_object.ToMatrix();
  }
  // Resting: the template stood on its frame's floor, and the prior puts it upright on the take's floor.
  // Then the prior itself becomes its nearest resting pose (height and tilt from the floor).
  double template_min_z = 1e300, prior_min_z = 1e300;
  for (const auto& p : tmpl.points) {
    template_min_z = std::min(template_min_z, static_cast<double>(p.position.z()));
    prior_min_z = std::min(prior_min_z, (res.prior_world_from_object * p.position.cast<double>()).z());
  }
  const double prior_tilt_deg =
      std::acos(std::clamp((res.prior_world_from_object.rotation * Vec3::UnitZ()).z(), -1.0, 1.0)) * 180.0 / M_PI;
  res.planar = opt.planar_resting && res.has_prior && prior_tilt_deg <= opt.planar_max_tilt_deg &&
               std::abs(template_min_z) <= opt.planar_max_floor_gap_m &&
               std::abs(prior_min_z) <= opt.planar_max_floor_gap_m;
  res.marker_prior_world_from_object = res.prior_world_from_object;
  if (res.planar) {
    res.prior_world_from_object = Rigid3::FromMatrix(ProjectToPlanarMotion(
        res.prior_world_from_object.ToMatrix(), Mat4::Identity(), Vec3::UnitZ(), centre_obj));
    priors.prior_scene_from_template = res.prior_world_from_object.ToMatrix();
    priors.planar_normal = Vec3::UnitZ();
    priors.planar_reference = Mat4::Identity();
  }
  const TakeConfig& take = *tv.ctx.take;
  if (auto it = take.manual_pose.find(res.id); it != take.manual_pose.end()) {
    Mat4 m;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m(r, c) = it->second[r * 4 + c];
    const Mat3 rot = m.block<3, 3>(0, 0);
    if ((rot.transpose() * rot - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-3 || rot.determinant() < 0)
      return InvalidArgument(w->ow + ": manual_pose (" + take.where.ToString() + ") is not a rigid transform");
    priors.manual_scene_from_template = m;
  }
  return Status::Ok();
}

// Step: what the search sees. The scene is cropped to a ball around the predicted centre (the whole scene
// without a prior), so that the rest of the room cannot attract it; the template is cut at the floor at the
// predicted pose, as the scene was.
Status CropScene(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  ObjectResult& res = w->res;
  AlignmentPriors& priors = w->priors;
  const PointCloudData& tmpl = w->tmpl;
  const PointCloudData& object_scene = w->sc->cloud;
  PointCloudData& scene = w->scene;
  scene.viewpoint = object_scene.viewpoint;
  scene.has_colour = true;
  if (res.has_prior || priors.manual_scene_from_template) {
    const Rigid3 guess = priors.manual_scene_from_template
                             ? Rigid3::FromMatrix(*priors.manual_scene_from_template)
                             : res.prior_world_from_object;
    const Eigen::Vector3f c = (guess * w->centre_obj).cast<float>();
    const float r2 = static_cast<float>(std::pow(w->radius + opt.scene_crop_margin_m, 2));
    for (const auto& p : object_scene.points)
      if ((p.position - c).squaredNorm() <= r2) scene.points.push_back(p);
    for (const auto& p : w->sc->hand_points)
      if ((p - c).squaredNorm() <= r2) priors.scene_removed_points.push_back(p);
  } else {
    scene.points = object_scene.points;
  }
  res.scene_points = static_cast<int>(scene.points.size());
  // The scene lost everything below floor_distance_m; cut the template the same way at the predicted pose,
  // or its lowest band (kept by the scan's own floor cut) finds its neighbours above the cut and lifts the
  // object: +2.5 mm on every sample bottle before this.
  PointCloudData& tmpl_cut = w->tmpl_cut;
  if (opt.cut_template_at_floor && (res.has_prior || priors.manual_scene_from_template)) {
    const Rigid3 guess = priors.manual_scene_from_template
                             ? Rigid3::FromMatrix(*priors.manual_scene_from_template)
                             : res.prior_world_from_object;
    tmpl_cut.has_normals = tmpl.has_normals;
    tmpl_cut.has_colour = tmpl.has_colour;
    tmpl_cut.viewpoint = tmpl.viewpoint;
    for (const auto& p : tmpl.points)
      if ((guess * p.position.cast<double>()).z() >= opt.floor_distance_m) tmpl_cut.points.push_back(p);
    if (tmpl_cut.points.size() >= 10) w->use_cut = true;
  }
  res.template_points_below_floor = static_cast<int>(tmpl.points.size() - w->IcpTemplate().points.size());
  if (scene.points.size() < 10)
    return FailedPrecondition(w->ow + ": only " + std::to_string(scene.points.size()) +
                              " scene points near the predicted pose (object out of view or occluded?)");
  return Status::Ok();
}

// Step: the search (AlignTemplate: manual > prior ICP > prerejective > SAC-IA, template_alignment.h). A
// template thinner than min_thickness_m cannot be told from the floor band and the depth noise: with a
// prior, the prior is used as is (scored as ICP would score it, not confident) and no alignment runs.
Status Search(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  const ObjectResult& res = w->res;
  const AlignmentPriors& priors = w->priors;
  w->thickness = ThinnestExtent(w->tmpl);
  // Resting on the floor, a thin template keeps its height and tilt: only its yaw and place are aligned.
  w->too_thin = w->thickness < opt.min_thickness_m && res.has_prior && !priors.manual_scene_from_template &&
                !res.planar;
  if (w->too_thin) {
    AlignmentPriors score_only = priors;  // scored as ICP would score it (hands, resting)
    score_only.manual_scene_from_template = priors.prior_scene_from_template;
    auto al = RunAlignment(*w, opt, score_only, AlignmentMethod::kAuto);
    if (!al.ok()) return al.status().WithContext(w->ow);
    al->attempts = {Fmt2("template %.1f mm thin (< min_thickness_m %.1f mm): the prior as is",
                         w->thickness * 1e3, opt.min_thickness_m * 1e3)};
    al->confident = false;
    w->found = std::move(*al);
  } else {
    auto al = RunAlignment(*w, opt, priors, opt.align.method);
    if (!al.ok()) return al.status().WithContext(w->ow);
    w->found = std::move(*al);
  }
  return Status::Ok();
}

// Step: the symmetry axis, if any, about which the turn comes from the prior: geometry cannot fix a turn
// about an axis of symmetry (ICP drifts along it: 50 deg on the sample bottle).
void DecideSymmetry(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  const ObjectResult& res = w->res;
  const AlignmentResult* al = &w->found;
  std::optional<Symmetry>& axis = w->axis;
  axis = SymmetryAxis(w->tmpl, opt.symmetry_eigen_ratio);
  w->revolution = FindRevolutionAxis(w->tmpl, w->centre_obj, opt.revolution_keep_fraction);
  const RevolutionAxis& revolution = w->revolution;
  // The principal axes only say where the mass is: a cup with its handle has two near-equal variances
  // about a horizontal axis. Where the normals give a revolution axis, a principal symmetry axis must
  // agree with it (within ~10 deg), or the template is not symmetric about it.
  if (axis && revolution.constraint < 1.0 && std::abs(axis->axis.dot(revolution.axis)) < std::cos(10.0 * M_PI / 180))
    axis.reset();
  // A near-revolution template (the fit drops the 10 % of points that least fit: a cup's handle) is
  // symmetric in a take only when the template points visible at the found pose, all of them, do not
  // constrain the turn about the axis: a cup seen with its handle keeps ICP's turn.
  if (!axis && revolution.constraint < opt.revolution_constraint) {
    axis = Symmetry{revolution.axis, false, revolution.point};
    if (opt.visible_revolution_constraint > 0 && al->source != AlignmentSource::kManual && !w->too_thin) {
      const std::vector<int> visible = VisibleTemplatePoints(w->tmpl, w->scene, al->scene_from_template, opt.align,
                                                             w->priors.scene_removed_points);
      w->visible_constraint = RevolutionConstraint(w->tmpl, visible, revolution);
      // Seen, the handle is still a small part of the view: a turn far from the prior's is ICP sliding
      // (s01 t01 cup: 9.8 deg, the marker's slip was 0.6 deg), not the marker slipping.
      double tw = 0;
      TwistFromPrior(Rigid3::FromMatrix(al->scene_from_template), res.prior_world_from_object, revolution.axis,
                     revolution.point, false, &tw);
      if (*w->visible_constraint >= opt.visible_revolution_constraint && tw <= opt.max_twist_deviation_deg)
        axis.reset();
    }
  }
  // Resting, the only free turn is about the vertical: a symmetry axis near it makes that turn the
  // twist (from the prior); any other axis (a lying pen) leaves the turn to the geometry, the resting
  // pose having fixed the roll about it.
  if (axis) w->symmetry_axis_scan = axis->axis;
  if (axis && res.planar) {
    if (std::abs(axis->axis.z()) >= std::cos(20.0 * M_PI / 180.0))
      axis->axis = Vec3::UnitZ();
    else
      axis.reset();
  }
}

// The pose of a result: symmetric templates take their twist from the prior.
Rigid3 Posed(const ObjectWork& w, const StageOptions& opt, const AlignmentResult& a, double* twist) {
  Rigid3 p = Rigid3::FromMatrix(a.scene_from_template);
  if (w.axis && w.res.has_prior && a.source != AlignmentSource::kManual)
    p = TwistFromPrior(p, w.res.prior_world_from_object, w.axis->axis, w.axis->point.value_or(w.centre_obj),
                       opt.axial_from_prior && w.axis->elongated, twist);
  return p;
}

// Whether a pose lies within the prior gate (max_prior_deviation_m / _deg of the prior; always without one).
bool WithinPriorGate(const ObjectWork& w, const StageOptions& opt, const Rigid3& p) {
  if (!w.res.has_prior) return true;
  const double d = (p * w.centre_obj - w.res.prior_world_from_object * w.centre_obj).norm();
  const double a = RotationErrorDeg(p.rotation, w.res.prior_world_from_object.rotation);
  return d <= opt.max_prior_deviation_m && a <= opt.max_prior_deviation_deg;
}

// Step: the pose the take keeps. The marker prior is good to a few mm and degrees, so a result beyond the
// prior gate is suspect; then the evidence decides (DecideBeyondGate, prior_decision.h) between prior
// ICP's pose, the global result (the marker moved on the object) and the prior itself.
Status DecideGate(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  ObjectResult& res = w->res;
  const AlignmentResult* al = &w->found;
  std::string& gate = w->gate;
  res.align = *al;
  res.world_from_object = w->too_thin ? res.prior_world_from_object : Posed(*w, opt, *al, &w->twist_deg);
  res.unrefined_prior = w->too_thin;
  if (w->too_thin || al->source == AlignmentSource::kManual || WithinPriorGate(*w, opt, res.world_from_object))
    return Status::Ok();
  gate = std::string(AlignmentSourceName(al->source)) + " result beyond the prior gate";
  AlignmentPriors only_prior = w->priors;
  only_prior.manual_scene_from_template.reset();
  auto icp = al->source == AlignmentSource::kPriorIcp ? Result<AlignmentResult>(*al)
                                                      : RunAlignment(*w, opt, only_prior, AlignmentMethod::kIcp);
  if (!icp.ok()) return icp.status().WithContext(w->ow);
  double tw = 0;
  const Rigid3 p = Posed(*w, opt, *icp, &tw);
  // Beyond the gate the evidence decides, not the distance (prior_decision.h).
  GateEvidence ev;
  ev.result_is_global = al->source != AlignmentSource::kPriorIcp;
  ev.result_confident = al->confident;
  ev.result_fitness = al->fitness;
  ev.icp_within_gate = icp->source == AlignmentSource::kPriorIcp && WithinPriorGate(*w, opt, p);
  ev.icp_confident = icp->confident;
  ev.icp_fitness = icp->fitness;
  const BeyondGate decision = DecideBeyondGate(ev);
  if (decision == BeyondGate::kPriorIcp) {
    gate += "; prior_icp kept";
    res.align = *icp;
    res.world_from_object = p;
    w->twist_deg = tw;
  } else if (decision == BeyondGate::kMarkerMoved) {
    char why[240];
    std::snprintf(why, sizeof(why),
                  "; the scene confirms it (fitness %.3f) and not the prior (prior_icp fitness %.3f): "
                  "the marker moved on the object, %s result kept",
                  al->fitness, icp->fitness, AlignmentSourceName(al->source));
    gate += why;
    res.marker_moved = true;
  } else {
    gate += "; prior_icp beyond it too: the prior as is";
    AlignmentPriors score_only = w->priors;
    score_only.manual_scene_from_template = w->priors.prior_scene_from_template;
    auto scored = RunAlignment(*w, opt, score_only, AlignmentMethod::kAuto);
    if (!scored.ok()) return scored.status().WithContext(w->ow);
    res.align = *scored;
    res.world_from_object = res.prior_world_from_object;
    w->twist_deg = 0;
    res.unrefined_prior = true;
  }
  if (!res.marker_moved) res.align.confident = false;
  res.align.attempts.insert(res.align.attempts.begin(), al->attempts.begin(), al->attempts.end());
  res.align.attempts.push_back(gate);
  if (res.marker_moved) tv.ctx.Warn(w->ow + ": " + gate);
  return Status::Ok();
}

// Step: a thin resting object's turn about the vertical and shift along the floor against its silhouette
// in the first colour frame (colour_refinement.h): its visible strip fixes its place across the view
// poorly in depth, its outline in colour does.
Status RefineWithColour(const TakeView& tv, ObjectWork* w) {
  const StageOptions& opt = tv.opt;
  ObjectResult& res = w->res;
  if (!(opt.colour_refinement && res.planar && !res.unrefined_prior && res.align.source != AlignmentSource::kManual &&
        w->thickness < opt.colour_refinement_max_thickness_m))
    return Status::Ok();
  const std::vector<RgbdImage>& images = tv.view.images;
  TemplateAlignmentOptions vis_opt = opt.align;
  vis_opt.max_incidence_deg = 89.0;  // the whole silhouette, not only what depth keeps
  // Hands hide what lies behind them in the view (occluders in the scene), not what is near them.
  PointCloudData occluders = w->scene;
  for (const auto& p : w->priors.scene_removed_points) occluders.points.push_back(CloudPoint{p, {}, {}});
  const std::vector<int> visible = VisibleTemplatePoints(w->tmpl, occluders, res.world_from_object.ToMatrix(), vis_opt);
  ColourRefinementOptions copt;
  copt.refine_yaw = !w->axis;
  const RgbImageView view{images[0].width, images[0].height, reinterpret_cast<const uint8_t*>(images[0].color.data())};
  auto cr = RefineRestingPoseWithColour(w->tmpl, visible, res.world_from_object, tv.world_from_camera, tv.view.intr,
                                        view, w->priors.scene_removed_points, copt);
  if (!cr.ok()) return cr.status().WithContext(w->ow + ", colour refinement");
  w->colour_qa = {{"applied", cr->applied}, {"reason", cr->reason}, {"cost_before", cr->cost_before},
                  {"cost_after", cr->cost_after}, {"shift_mm", cr->shift_m * 1e3},
                  {"shift_xy_mm", {cr->shift_x_m * 1e3, cr->shift_y_m * 1e3}}, {"yaw_deg", cr->yaw_deg},
                  {"points", cr->points}, {"region_pixels", cr->region_pixels},
                  {"object_samples", cr->object_samples}, {"background_samples", cr->background_samples},
                  {"colour_separation", cr->colour_separation}};
  if (cr->applied) res.world_from_object = cr->world_from_object;
  return Status::Ok();
}

// Step: the object's qa.json entry: the evidence of every step above, so a reviewer can tell which one
// decided the pose.
json ObjectQa(const TakeView& tv, const ObjectWork& w) {
  const StageOptions& opt = tv.opt;
  const ObjectResult& res = w.res;
  const AlignmentResult* al = &w.found;
  const std::optional<Symmetry>& axis = w.axis;
  const Vec3& centre_obj = w.centre_obj;
  json q = {{"template", w.tmpl_in->path.filename().string()},
            {"template_points", al->template_points},
            {"scene_points_cropped", res.scene_points},
            {"template_points_below_floor", res.template_points_below_floor},
            {"kinect_frames_fused", res.frames},
            {"motion_start_host_ns", w.moves ? json(*w.moves) : json(nullptr)},
            {"hand_points_removed", res.hand_points_removed},
            {"template_thickness_mm", w.thickness * 1e3},
            {"attempts", al->attempts},
            {"marker_pose", res.marker_how},
            {"world_from_marker", PoseJson(w.world_from_marker)},
            {"prior", res.prior}};
  if (!w.gate.empty()) q["gate"] = w.gate;
  if (res.marker_moved) q["marker_moved"] = true;
  q["revolution_axis_object"] = {w.revolution.axis.x(), w.revolution.axis.y(), w.revolution.axis.z()};
  q["revolution_constraint"] = w.revolution.constraint;
  if (w.visible_constraint) q["visible_revolution_constraint"] = *w.visible_constraint;
  q["planar"] = res.planar;
  if (!w.colour_qa.is_null()) q["colour_refinement"] = w.colour_qa;
  if (res.has_prior) q["marker_prior_world_from_object"] = PoseJson(res.marker_prior_world_from_object);
  if (w.symmetry_axis_scan && !axis) q["symmetry_axis_resting"] = "roll fixed by the resting pose";
  if (axis) {
    q["symmetry_axis_object"] = {axis->axis.x(), axis->axis.y(), axis->axis.z()};
    q["axial_position_from_prior"] = opt.axial_from_prior && axis->elongated;
    q["twist_replaced_by_prior_deg"] = w.twist_deg;
  }
  if (!res.prior_from_take.empty()) q["prior_from_take"] = res.prior_from_take;
  if (res.has_prior) {
    const Rigid3 d = res.prior_world_from_object.Inverse() * res.world_from_object;
    q["prior_world_from_object"] = PoseJson(res.prior_world_from_object);
    q["prior_to_result_mm"] = (res.world_from_object * centre_obj - res.prior_world_from_object * centre_obj).norm() * 1e3;
    q["prior_to_result_deg"] = RotationErrorDeg(d.rotation, Quat::Identity());
  }
  return q;
}

// Step, per object: its template and marker, the prior, the search, the symmetry, the gate, the colour
// refinement, then object_from_marker at the pose kept and the object's QA.
Result<ObjectWork> AlignObject(const TakeView& tv, const std::string& id) {
  ObjectWork w;
  CLOSECAP_RETURN_IF_ERROR(LoadTemplate(tv, id, &w));
  CLOSECAP_RETURN_IF_ERROR(MarkerAtSceneTime(tv, &w));
  CLOSECAP_RETURN_IF_ERROR(PriorOffset(tv, &w));
  CLOSECAP_RETURN_IF_ERROR(PriorPose(tv, &w));
  CLOSECAP_RETURN_IF_ERROR(CropScene(tv, &w));
  CLOSECAP_RETURN_IF_ERROR(Search(tv, &w));
  DecideSymmetry(tv, &w);
  CLOSECAP_RETURN_IF_ERROR(DecideGate(tv, &w));
  CLOSECAP_RETURN_IF_ERROR(RefineWithColour(tv, &w));
  w.res.object_from_marker = w.res.world_from_object.Inverse() * w.world_from_marker;
  w.qa = ObjectQa(tv, w);
  return w;
}

// Step: poses.json, the stage's product; and the warnings for low-confidence results. A low-confidence
// offset is not carried to the next take: the last confident one (if any) goes on, as does every offset
// of an object this take did not see.
json PosesJson(const StageContext& ctx, const std::vector<ObjectResult>& results, const PreviousOffsets& previous,
               std::vector<std::string>* warnings) {
  json poses = {{"session", ctx.session->id}, {"take", ctx.take->id}, {"objects", json::object()},
                {"carried", json::object()}};
  for (const auto& r : results) {
    json o = {{"world_from_object", PoseJson(r.world_from_object)},
              {"object_from_marker", PoseJson(r.object_from_marker)},
              {"kinect_frames", r.kinect_frames},
              {"kinect_host_ns", r.kinect_host_ns},
              {"fitness", r.align.fitness},
              {"inlier_rmse_mm", r.align.inlier_rmse * 1e3},
              {"method", r.Method()},
              {"prior", r.prior},
              {"confident", r.align.confident}};
    poses["objects"][r.id] = o;
    if (!r.align.confident) {
      char buf[256];
      std::snprintf(buf, sizeof buf, "low confidence: %s fitness %.3f rmse %.2f mm (method %s)", r.id.c_str(),
                    r.align.fitness, r.align.inlier_rmse * 1e3, r.Method());
      warnings->push_back(buf);
      // A low-confidence offset is not carried: the last confident one (if any) goes on.
      if (auto it = previous.find(r.id); it != previous.end())
        poses["carried"][r.id] = {{"object_from_marker", PoseJson(it->second.object_from_marker)},
                                  {"from_take", it->second.from_take}};
    }
  }
  for (const auto& [id, off] : previous) {
    if (poses["objects"].contains(id)) continue;
    poses["carried"][id] = {{"object_from_marker", PoseJson(off.object_from_marker)}, {"from_take", off.from_take}};
  }
  return poses;
}

// Step: qa.png, for a reviewer's eye: the templates at the found poses over the first colour frame,
// coloured by distance to the scene (green 0 mm -> yellow 5 mm -> red >= 10 mm); low confidence crossed out.
Status WriteQaImage(const StageContext& ctx, const std::string& where, const KinectView& view,
                    const Rigid3& world_from_camera, const PointCloudData& scene_all,
                    const std::vector<ObjectResult>& results, const std::vector<PointCloudData>& templates) {
  const world::CameraIntrinsics* intr = &view.intr;
  const auto& im = view.images[0];
  cv::Mat canvas(im.height, im.width, CV_8UC3);
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      const auto& c = im.color[static_cast<size_t>(y) * im.width + x];
      canvas.at<cv::Vec3b>(y, x) = cv::Vec3b(c[2] / 2, c[1] / 2, c[0] / 2);  // dimmed, BGR
    }
  std::vector<Eigen::Vector3f> scene_pts;
  scene_pts.reserve(scene_all.points.size());
  for (const auto& p : scene_all.points) scene_pts.push_back(p.position);
  PointGrid grid(scene_pts, 0.01f);
  const Rigid3 camera_from_world = world_from_camera.Inverse();
  for (size_t i = 0; i < results.size(); ++i) {
    const auto& r = results[i];
    const auto& t = templates[i];
    const size_t step = std::max<size_t>(1, t.points.size() / 4000);
    int x0 = im.width, y0 = im.height, x1 = -1, y1 = -1;
    for (size_t k = 0; k < t.points.size(); k += step) {
      const Vec3 pw = r.world_from_object * t.points[k].position.cast<double>();
      const Vec3 nw = r.world_from_object.rotation * t.points[k].normal.cast<double>();
      if (nw.dot(world_from_camera.translation - pw) < 0) continue;  // back side
      const Vec3 pc = camera_from_world * pw;
      if (pc.z() <= 0.05) continue;
      const int u = static_cast<int>(std::lround(intr->fx * pc.x() / pc.z() + intr->cx));
      const int v = static_cast<int>(std::lround(intr->fy * pc.y() / pc.z() + intr->cy));
      if (u < 0 || v < 0 || u >= im.width || v >= im.height) continue;
      x0 = std::min(x0, u), y0 = std::min(y0, v), x1 = std::max(x1, u), y1 = std::max(y1, v);
      // Distance to the scene: green 0 mm -> yellow 5 mm -> red >= 10 mm.
      const float d = grid.Nearest(pw.cast<float>(), 0.01f) * 1e3f;
      const float a = std::min(d / 10.0f, 1.0f);
      const cv::Scalar col(0, a < 0.5f ? 255 : 255 * (1 - a) * 2, a < 0.5f ? 510 * a : 255);
      cv::circle(canvas, cv::Point(u, v), 1, col, cv::FILLED);
    }
    if (x1 < 0) continue;
    char label[128];
    std::snprintf(label, sizeof label, "%s %s f%.2f %.1fmm", r.id.c_str(), r.Method(), r.align.fitness,
                  r.align.inlier_rmse * 1e3);
    const cv::Scalar c = r.align.confident ? cv::Scalar(80, 255, 80) : cv::Scalar(0, 0, 255);
    if (!r.align.confident) {
      cv::rectangle(canvas, cv::Point(x0 - 6, y0 - 6), cv::Point(x1 + 6, y1 + 6), c, 3);
      cv::line(canvas, cv::Point(x0 - 6, y0 - 6), cv::Point(x1 + 6, y1 + 6), c, 2);
      cv::line(canvas, cv::Point(x0 - 6, y1 + 6), cv::Point(x1 + 6, y0 - 6), c, 2);
      std::snprintf(label, sizeof label, "LOW CONFIDENCE %s f%.2f %.1fmm", r.id.c_str(), r.align.fitness,
                    r.align.inlier_rmse * 1e3);
    }
    cv::putText(canvas, label, cv::Point(std::max(0, x0), std::max(12, y0 - 10)), cv::FONT_HERSHEY_SIMPLEX, 0.45, c,
                1, cv::LINE_AA);
  }
  std::vector<uchar> png;
  if (!cv::imencode(".png", canvas, png)) return Internal(where + ": cannot encode qa.png");
  return WriteFileAtomic(ctx.output_dir / "qa.png", std::string(png.begin(), png.end()));
}

// Step: qa.json: the take-level evidence (frames, camera and how it was found, scene size) and every
// object's entry (ObjectQa).
json QaJson(const StageContext& ctx, const KinectView& view, const CameraFix& camera, const PointCloudData& scene_all,
            bool field_corrected, const json& qa_objects, const std::vector<std::string>& warnings) {
  return {{"session", ctx.session->id},
          {"take", ctx.take->id},
          {"kinect_frames", view.frame_indices},
          {"camera", {{"frame", camera.frame},
                      {"world_from_camera", PoseJson(camera.camera->world_from_camera)},
                      {"rms_px", camera.camera->rms_px},
                      {"marker_ids", camera.camera->marker_ids},
                      {"floor_refinement", camera.floor_qa},
                      {"tries", camera.tries}}},
          {"scene_points", scene_all.points.size()},
          {"field_corrected", field_corrected},
          {"objects", qa_objects},
          {"warnings", warnings}};
}

// The stage, as the list of its steps (the file's header says what each does; each step's function says
// why).
Status TemplateAlignmentStage::Run(const StageContext& ctx) const {
  const std::string where = Where(ctx);
  CLOSECAP_ASSIGN_OR_RETURN(StageOptions opt, ParseOptions(ctx.options));
  opt.align.seed = static_cast<uint32_t>(ctx.seed ^ (ctx.seed >> 32));

  // 1. Inputs: the take's tracker samples, field correction and world_from_magnetic (the shared take
  //    loader), and the offsets the previous takes confirmed.
  auto sensors = take_input::LoadTakeSensorInputs(ctx);
  if (!sensors.ok()) return sensors.status().WithContext(where);
  CLOSECAP_ASSIGN_OR_RETURN(const InputFile* tracker_in, ctx.Input("tracker_import/tracker.csv"));
  CLOSECAP_ASSIGN_OR_RETURN(const PreviousOffsets previous, ReadPreviousOffsets(ctx, where));

  // 2. The Kinect view and world_from_camera: floor markers, then the floor in depth.
  CLOSECAP_ASSIGN_OR_RETURN(KinectView view, OpenKinectView(ctx, opt, where));
  CLOSECAP_ASSIGN_OR_RETURN(CameraFix camera, LoadFramesAndFindCamera(ctx, opt, where, &view));
  DepthFusion fusion(view, opt);
  CLOSECAP_RETURN_IF_ERROR(RefineCameraWithFloor(ctx, opt, where, view, &fusion, &camera));
  const Rigid3 world_from_camera = camera.camera->world_from_camera;

  // 3. The scene of all the leading frames (each object may use fewer: SceneCache).
  SceneCache scenes(ctx, opt, view, *sensors, world_from_camera, &fusion);
  const PointCloudData& scene_all = scenes.Of(view.images.size()).cloud;
  if (scene_all.points.empty())
    return FailedPrecondition(where + ": no scene points above the floor in the first frames of " + view.kdir);

  // 4. Per object: prior, search, gate, refinement (AlignObject).
  const TakeView tv{ctx, opt, where, *sensors, tracker_in, previous, view, world_from_camera, &scenes};
  std::vector<ObjectResult> results;
  std::vector<PointCloudData> templates;
  json qa_objects = json::object();
  for (const std::string& id : ctx.take->objects) {
    if (ctx.Cancelled()) return Interrupted("cancelled");
    CLOSECAP_ASSIGN_OR_RETURN(ObjectWork w, AlignObject(tv, id));
    qa_objects[id] = std::move(w.qa);
    results.push_back(w.res);
    templates.push_back(std::move(w.tmpl));
  }

  // 5. Outputs: poses.json, qa.png, qa.json.
  std::vector<std::string> warnings;
  const json poses = PosesJson(ctx, results, previous, &warnings);
  for (const auto& w : warnings) ctx.Warn(w);
  CLOSECAP_RETURN_IF_ERROR(WriteQaImage(ctx, where, view, world_from_camera, scene_all, results, templates));
  const json qa = QaJson(ctx, view, camera, scene_all, sensors->Correction() != nullptr, qa_objects, warnings);
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n"));
  return WriteFileAtomic(ctx.output_dir / "poses.json", poses.dump(2) + "\n");
}

CLOSECAP_REGISTER_STAGE(TemplateAlignmentStage);

}  // namespace
}  // namespace closecap
