#include "tools/synth/scene.h"

#include "tools/synth/motion.h"

#include <yaml-cpp/yaml.h>

#include <set>
#include <stdexcept>

namespace closecap::synth {

Quat QuatFromZyxDeg(double az_deg, double el_deg, double roll_deg) {
  const double d = M_PI / 180.0;
  return (Eigen::AngleAxisd(az_deg * d, Vec3::UnitZ()) * Eigen::AngleAxisd(el_deg * d, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll_deg * d, Vec3::UnitX()))
      .normalized();
}

Vec3 ZyxDegFromQuat(const Quat& q) {
  Mat3 r = q.normalized().toRotationMatrix();
  // Columns X = (CA*CE, SA*CE, -SE): see LIBERTY_ASCII.md.
  double el = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  double az = std::atan2(r(1, 0), r(0, 0));
  double roll = std::atan2(r(2, 1), r(2, 2));
  return Vec3(az, el, roll) * (180.0 / M_PI);
}

Rigid3 LookAt(const Vec3& eye, const Vec3& target) {
  Vec3 z = (target - eye).normalized();
  Vec3 up(0, 0, 1);
  Vec3 x = z.cross(up);
  if (x.norm() < 1e-9) x = Vec3::UnitX();
  x.normalize();
  Vec3 y = z.cross(x);
  Mat3 r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  return Rigid3(Quat(r), eye);
}

Status FloorOptions::Check() const {
  if (markers.size() != 4) return InvalidArgument("floor.markers: expected exactly 4 markers, got " + std::to_string(markers.size()));
  if (marker_size_m <= 0.01 || marker_size_m > 0.5) return InvalidArgument("floor.marker_size_m must be in (0.01, 0.5]");
  if (paper_margin_m < 0) return InvalidArgument("floor.paper_margin_m must be >= 0");
  if (size_m[0] <= 0 || size_m[1] <= 0) return InvalidArgument("floor.size_m must be positive");
  if (texel_m <= 0 || texel_m > 0.01) return InvalidArgument("floor.texel_m must be in (0, 0.01]");
  std::set<int> ids;
  for (const auto& m : markers)
    if (!ids.insert(m.id).second) return InvalidArgument("floor.markers: duplicate marker id " + std::to_string(m.id));
  return Status::Ok();
}

Status DistortionOptions::Check() const {
  if (position_near_m < 0 || position_ref_m < 0 || rotation_near_deg < 0 || rotation_ref_deg < 0)
    return InvalidArgument("distortion: magnitudes must be >= 0");
  if (ref_distance_m <= 0 || exponent <= 0 || wavelength_m <= 0 || metal_radius_m <= 0)
    return InvalidArgument("distortion: ref_distance_m, exponent, wavelength_m, metal_radius_m must be > 0");
  return Status::Ok();
}

Status LibertyOptions::Check() const {
  if (stations.empty()) return InvalidArgument("liberty.stations: at least one station");
  std::set<int> s;
  for (int st : stations) {
    if (st < 1 || st > 16) return InvalidArgument("liberty.stations: station must be 1-16, got " + std::to_string(st));
    if (!s.insert(st).second) return InvalidArgument("liberty.stations: duplicate station " + std::to_string(st));
  }
  if (rate_hz != 240.0 && rate_hz != 120.0) return InvalidArgument("liberty.rate_hz must be 240 or 120");
  if (std::abs(clock_ppm) > 1000) return InvalidArgument("liberty.clock_ppm must be within +-1000");
  if (latency_s < 0 || usb_poll_s <= 0 || usb_jitter_s < 0 || usb_max_chunk < 16)
    return InvalidArgument("liberty: latency_s >= 0, usb_poll_s > 0, usb_jitter_s >= 0, usb_max_chunk >= 16");
  if (position_rms_m < 0 || orientation_rms_deg < 0) return InvalidArgument("liberty: noise must be >= 0");
  if (!(hemisphere_margin_m >= 0)) return InvalidArgument("liberty.hemisphere_margin_m must be >= 0");
  return Status::Ok();
}

Status KinectOptions::Check() const {
  if (width <= 0 || height <= 0 || fx <= 0 || fy <= 0) return InvalidArgument("kinect: bad intrinsics");
  if (rate_hz <= 0) return InvalidArgument("kinect.rate_hz must be > 0");
  if (std::abs(clock_ppm) > 1000) return InvalidArgument("kinect.clock_ppm must be within +-1000");
  if (ir_focal_px <= 0 || baseline_m <= 0 || subpixel < 1) return InvalidArgument("kinect: bad disparity model");
  if (supersample < 1 || supersample > 4) return InvalidArgument("kinect.supersample must be 1-4");
  if (min_range_m <= 0 || max_range_m <= min_range_m) return InvalidArgument("kinect: bad range");
  if (!(true_focal_error >= 0 && true_focal_error < 0.2) || !(true_principal_error_px >= 0 && true_principal_error_px < 50))
    return InvalidArgument("kinect.true_intrinsics_error: focal in [0, 0.2), principal_px in [0, 50)");
  for (const auto* r : {&distortion_k1, &distortion_k2})
    if (!((*r)[0] <= (*r)[1]) || std::abs((*r)[0]) > 1 || std::abs((*r)[1]) > 1)
      return InvalidArgument("kinect.distortion: k1, k2 ranges [lo, hi] with lo <= hi, |k| <= 1");
  if (!(depth_scale_error[0] >= 0 && depth_scale_error[0] <= depth_scale_error[1] && depth_scale_error[1] < 0.1))
    return InvalidArgument("kinect.depth_scale_error: [lo, hi] with 0 <= lo <= hi < 0.1");
  if (!(registration_px[0] >= 0 && registration_px[0] <= registration_px[1] && registration_px[1] < 20))
    return InvalidArgument("kinect.registration_px: [lo, hi] with 0 <= lo <= hi < 20");
  return Status::Ok();
}

Status CameraCalibrationOptions::Check() const {
  if (frames < 0 || frames > 200) return InvalidArgument("camera_calibration.frames must be 0-200");
  if (squares_x < 2 || squares_y < 2 || !(square_length_m > 0) || !(marker_length_m > 0) || marker_length_m >= square_length_m)
    return InvalidArgument("camera_calibration.board: squares >= 2, 0 < marker_length_m < square_length_m");
  if (!(distance_m[0] > 0 && distance_m[0] <= distance_m[1]) || !(tilt_deg[0] >= 0 && tilt_deg[0] <= tilt_deg[1] && tilt_deg[1] < 80))
    return InvalidArgument("camera_calibration: distance_m [lo, hi] > 0, tilt_deg [lo, hi] in [0, 80)");
  if (!(spread >= 0 && spread < 1)) return InvalidArgument("camera_calibration.spread must be in [0, 1)");
  if (supersample < 1 || supersample > 4) return InvalidArgument("camera_calibration.supersample must be 1-4");
  return Status::Ok();
}

Status ObjectOptions::Check() const {
  if (id.empty()) return InvalidArgument("objects: missing id");
  for (double s : size_m)
    if (s <= 0 || s > 1.0) return InvalidArgument("objects." + id + ".size_m: values must be in (0, 1] m");
  if (station < 1 || station > 16) return InvalidArgument("objects." + id + ".station must be 1-16");
  return Status::Ok();
}

bool Scene::HonestTruth() const {
  if (transmitter_survey_error.Enabled() || floor.layout_error_m > 0 || actor.morphology.Enabled()) return true;
  if (field_calibration.placement_error_m[1] > 0 || field_calibration.mount_tilt_deg[1] > 0) return true;
  if (landmarks.sensor_height_m[1] > 0 || landmarks.sensor_turned) return true;
  for (const auto& o : objects)
    if (!o.reattach_before_take.empty()) return true;
  for (const auto& t : takes)
    for (const auto& o : t.objects)
      if (o.rest_face != "base") return true;
  return false;
}

const ObjectOptions* Scene::FindObject(const std::string& oid) const {
  for (const auto& o : objects)
    if (o.id == oid) return &o;
  return nullptr;
}

Status Scene::Check() const {
  CLOSECAP_RETURN_IF_ERROR(floor.Check());
  CLOSECAP_RETURN_IF_ERROR(distortion.Check());
  CLOSECAP_RETURN_IF_ERROR(liberty.Check());
  CLOSECAP_RETURN_IF_ERROR(kinect.Check());
  CLOSECAP_RETURN_IF_ERROR(camera_calibration.Check());
  if (actor_calibration.duration_s < 0 || actor_calibration.duration_s > 600)
    return InvalidArgument("actor_calibration.duration_s must be in [0, 600] s");
  if (actor_calibration.duration_s > 0 && actor.skeleton.empty())
    return InvalidArgument("actor_calibration needs an actor with a skeleton and a marker set");
  std::set<int> active(liberty.stations.begin(), liberty.stations.end());
  auto need = [&](int st, const std::string& what) -> Status {
    if (!active.count(st))
      return InvalidArgument(what + ": station " + std::to_string(st) + " is not in liberty.stations");
    return Status::Ok();
  };
  for (const auto& o : objects) {
    CLOSECAP_RETURN_IF_ERROR(o.Check());
    CLOSECAP_RETURN_IF_ERROR(need(o.station, "objects." + o.id));
    if (!o.reattach_before_take.empty()) {
      bool found = false;
      for (const auto& t : takes) found |= t.id == o.reattach_before_take;
      if (!found) return InvalidArgument("objects." + o.id + ".reattach.before_take: no take '" + o.reattach_before_take + "'");
    }
  }
  // Honest-truth ranges (helper S).
  auto range = [](const std::array<double, 2>& r, double max, const std::string& what) -> Status {
    if (!(r[0] >= 0 && r[0] <= r[1] && r[1] <= max))
      return InvalidArgument(what + ": expected [lo, hi] with 0 <= lo <= hi <= " + std::to_string(max));
    return Status::Ok();
  };
  if (!(transmitter_survey_error.position_m >= 0 && transmitter_survey_error.position_m <= 0.1 &&
        transmitter_survey_error.rotation_deg >= 0 && transmitter_survey_error.rotation_deg <= 10))
    return InvalidArgument("transmitter.survey_error: position_m in [0, 0.1], rotation_deg in [0, 10]");
  if (!(floor.layout_error_m >= 0 && floor.layout_error_m <= 0.02))
    return InvalidArgument("floor.layout_error_m must be in [0, 0.02]");
  CLOSECAP_RETURN_IF_ERROR(range(field_calibration.placement_error_m, 0.05, "field_calibration.placement_error_m"));
  CLOSECAP_RETURN_IF_ERROR(range(field_calibration.mount_tilt_deg, 20, "field_calibration.mount_tilt_deg"));
  CLOSECAP_RETURN_IF_ERROR(range(landmarks.sensor_height_m, 0.05, "landmarks.sensor_height_m"));
  CLOSECAP_RETURN_IF_ERROR(range(actor.morphology.bone_scale, 0.5, "actor.morphology.bone_scale"));
  if (!(actor.morphology.sensor_offset_m >= 0 && actor.morphology.sensor_offset_m <= 0.05 &&
        actor.morphology.sensor_rotation_deg >= 0 && actor.morphology.sensor_rotation_deg <= 45))
    return InvalidArgument("actor.morphology: sensor_offset_m in [0, 0.05], sensor_rotation_deg in [0, 45]");
  if (actor.morphology.Enabled() && actor.skeleton.empty())
    return InvalidArgument("actor.morphology needs actor.skeleton and actor.marker_set");
  for (const auto& [st, role] : actor.rig) CLOSECAP_RETURN_IF_ERROR(need(st, "actor.rig." + role));
  for (int st : field_calibration.stations) CLOSECAP_RETURN_IF_ERROR(need(st, "field_calibration.stations"));
  if (field_calibration.stations.size() < 2) return InvalidArgument("field_calibration.stations: at least 2");
  if (field_calibration.grid_size < 1 || field_calibration.grid_spacing_m <= 0)
    return InvalidArgument("field_calibration: grid_size >= 1 and grid_spacing_m > 0");
  for (const auto& l : landmarks.sensors) {
    CLOSECAP_RETURN_IF_ERROR(need(l.station, "landmarks.sensors"));
    if (l.marker_index < 0 || l.marker_index >= static_cast<int>(floor.markers.size()) || l.corner < 0 || l.corner > 3)
      return InvalidArgument("landmarks.sensors: marker index must be 0-3 and corner 0-3");
  }
  for (const auto& s : object_scans) {
    if (!FindObject(s.object)) return InvalidArgument("object_scans." + s.label + ": unknown object '" + s.object + "'");
    if (s.views < 1 || s.view_rate_hz <= 0 || s.view_rate_hz > kinect.rate_hz)
      return InvalidArgument("object_scans." + s.label + ": views >= 1 and 0 < view_rate_hz <= kinect.rate_hz");
    if (s.top_views < 0 || s.top_views >= s.views)
      return InvalidArgument("object_scans." + s.label + ": top_views must be 0 <= top_views < views");
    if (s.top_views > 0 && (s.top_elevation_deg <= 0 || s.top_elevation_deg >= 90 || s.top_distance_m < kinect.min_range_m))
      return InvalidArgument("object_scans." + s.label + ": top_elevation_deg in (0, 90) and top_distance_m >= kinect.min_range_m");
  }
  std::set<std::string> labels;
  for (const auto& t : takes) {
    if (t.duration_s <= 0.5 || t.kinect_s < 0 || t.kinect_start_s < 0 || t.kinect_start_s + t.kinect_s > t.duration_s)
      return InvalidArgument("takes." + t.id + ": duration_s > 0.5, kinect_s >= 0, kinect_start_s >= 0 and kinect_start_s + kinect_s <= duration_s");
    if (t.two_hand) {
      if (t.objects.size() != 2 || t.objects[0].hand == t.objects[1].hand)
        return InvalidArgument("takes." + t.id + ": two_hand needs exactly two objects with different hands");
    }
    for (const auto& o : t.objects)
      if (!FindObject(o.id)) return InvalidArgument("takes." + t.id + ": unknown object '" + o.id + "'");
    if (!labels.insert(t.id).second) return InvalidArgument("takes: duplicate id " + t.id);
  }
  return Status::Ok();
}

namespace {

// Parse errors carry the key path; LoadScene turns them into a Status.
struct ParseError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::string Join(const std::string& p, const std::string& k) { return p.empty() ? k : p + "." + k; }

[[noreturn]] void Fail(const YAML::Node& n, const std::string& path, const std::string& msg) {
  std::string where = path;
  if (n.IsDefined() && n.Mark().line >= 0) where = "line " + std::to_string(n.Mark().line + 1) + ": " + path;
  throw ParseError(where + ": " + msg);
}

void Keys(const YAML::Node& n, const std::string& path, const std::set<std::string>& allowed) {
  if (!n.IsMap()) Fail(n, path, "expected a map");
  for (auto it = n.begin(); it != n.end(); ++it) {
    std::string k = it->first.as<std::string>();
    if (!allowed.count(k)) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      Fail(it->first, Join(path, k), "unknown key '" + k + "' (expected one of: " + list + ")");
    }
  }
}

template <typename T>
T As(const YAML::Node& n, const std::string& path, const char* what) {
  if (!n.IsScalar()) Fail(n, path, std::string("expected ") + what);
  try {
    return n.as<T>();
  } catch (const YAML::Exception&) {
    Fail(n, path, std::string("expected ") + what + ", got '" + n.Scalar() + "'");
  }
}

template <typename T>
void Opt(const YAML::Node& parent, const std::string& key, const std::string& path, T* out) {
  YAML::Node n = parent[key];
  if (!n.IsDefined() || n.IsNull()) return;
  if constexpr (std::is_same_v<T, std::string>) *out = As<std::string>(n, Join(path, key), "a string");
  else if constexpr (std::is_floating_point_v<T>) *out = As<double>(n, Join(path, key), "a number");
  else if constexpr (std::is_same_v<T, bool>) *out = As<bool>(n, Join(path, key), "true or false");
  else *out = As<T>(n, Join(path, key), "an integer");
}

template <typename T>
void Req(const YAML::Node& parent, const std::string& key, const std::string& path, T* out) {
  if (!parent[key].IsDefined()) Fail(parent, Join(path, key), "missing required key '" + key + "'");
  Opt(parent, key, path, out);
}

template <typename T, size_t N>
void Arr(const YAML::Node& parent, const std::string& key, const std::string& path, std::array<T, N>* out) {
  YAML::Node n = parent[key];
  if (!n.IsDefined()) return;
  if (!n.IsSequence() || n.size() != N) Fail(n, Join(path, key), "expected a list of " + std::to_string(N) + " numbers");
  for (size_t i = 0; i < N; ++i) (*out)[i] = As<T>(n[i], Join(path, key) + "[" + std::to_string(i) + "]", "a number");
}

void V3(const YAML::Node& parent, const std::string& key, const std::string& path, Vec3* out) {
  std::array<double, 3> a{(*out)[0], (*out)[1], (*out)[2]};
  Arr(parent, key, path, &a);
  *out = Vec3(a[0], a[1], a[2]);
}

std::vector<int> Ints(const YAML::Node& parent, const std::string& key, const std::string& path) {
  std::vector<int> v;
  YAML::Node n = parent[key];
  if (!n.IsDefined()) return v;
  if (!n.IsSequence()) Fail(n, Join(path, key), "expected a list of integers");
  for (size_t i = 0; i < n.size(); ++i) v.push_back(As<int>(n[i], Join(path, key) + "[" + std::to_string(i) + "]", "an integer"));
  return v;
}

// {position_m: [x,y,z], rotation_zyx_deg: [az, el, roll]}
Rigid3 ReadPose(const YAML::Node& n, const std::string& path, const std::set<std::string>& extra = {}) {
  std::set<std::string> allowed = {"position_m", "rotation_zyx_deg"};
  allowed.insert(extra.begin(), extra.end());
  Keys(n, path, allowed);
  Vec3 p(0, 0, 0), r(0, 0, 0);
  V3(n, "position_m", path, &p);
  V3(n, "rotation_zyx_deg", path, &r);
  return Rigid3(QuatFromZyxDeg(r[0], r[1], r[2]), p);
}

CameraView ReadView(const YAML::Node& n, const std::string& path) {
  Keys(n, path, {"eye_m", "target_m"});
  CameraView v;
  V3(n, "eye_m", path, &v.eye);
  V3(n, "target_m", path, &v.target);
  if ((v.eye - v.target).norm() < 0.1) Fail(n, path, "eye_m and target_m must be at least 0.1 m apart");
  return v;
}

ObjectKind ReadKind(const YAML::Node& n, const std::string& path) {
  std::string k = As<std::string>(n, path, "an object kind");
  if (k == "bottle") return ObjectKind::kBottle;
  if (k == "cup") return ObjectKind::kCup;
  if (k == "pen") return ObjectKind::kPen;
  if (k == "box") return ObjectKind::kBox;
  Fail(n, path, "unknown object kind '" + k + "' (expected bottle, cup, pen, box)");
}

Scene Parse(const YAML::Node& root) {
  Scene s;
  Keys(root, "", {"seed", "session_id", "host_start_ns", "wall_start_ns", "gap_s", "floor", "transmitter", "distortion", "liberty",
                  "kinect", "objects", "actor", "field_calibration", "landmarks", "world_scan", "object_scans",
                  "takes", "camera_calibration", "actor_calibration"});
  Opt(root, "seed", "", &s.seed);
  Req(root, "session_id", "", &s.session_id);
  Opt(root, "host_start_ns", "", &s.host_start_ns);
  Opt(root, "wall_start_ns", "", &s.wall_start_ns);
  Opt(root, "gap_s", "", &s.gap_s);

  if (YAML::Node f = root["floor"]; f.IsDefined()) {
    const std::string p = "floor";
    Keys(f, p, {"center_m", "size_m", "color_rgb", "texel_m", "dictionary", "marker_size_m", "paper_margin_m", "markers",
                "layout_error_m"});
    Opt(f, "layout_error_m", p, &s.floor.layout_error_m);
    V3(f, "center_m", p, &s.floor.center_m);
    Arr(f, "size_m", p, &s.floor.size_m);
    Arr(f, "color_rgb", p, &s.floor.color_rgb);
    Opt(f, "texel_m", p, &s.floor.texel_m);
    Opt(f, "dictionary", p, &s.floor.dictionary);
    Opt(f, "marker_size_m", p, &s.floor.marker_size_m);
    Opt(f, "paper_margin_m", p, &s.floor.paper_margin_m);
    YAML::Node m = f["markers"];
    if (!m.IsSequence()) Fail(f, p + ".markers", "expected a list of 4 markers");
    for (size_t i = 0; i < m.size(); ++i) {
      std::string mp = p + ".markers[" + std::to_string(i) + "]";
      Keys(m[i], mp, {"id", "center_m", "yaw_deg"});
      MarkerPlacement mk;
      Req(m[i], "id", mp, &mk.id);
      V3(m[i], "center_m", mp, &mk.center_m);
      Opt(m[i], "yaw_deg", mp, &mk.yaw_deg);
      s.floor.markers.push_back(mk);
    }
  }
  if (YAML::Node t = root["transmitter"]; t.IsDefined()) {
    s.world_from_transmitter = ReadPose(t, "transmitter", {"survey_error"});
    if (YAML::Node e = t["survey_error"]; e.IsDefined()) {
      Keys(e, "transmitter.survey_error", {"position_m", "rotation_deg"});
      Opt(e, "position_m", "transmitter.survey_error", &s.transmitter_survey_error.position_m);
      Opt(e, "rotation_deg", "transmitter.survey_error", &s.transmitter_survey_error.rotation_deg);
    }
  }
  if (YAML::Node d = root["distortion"]; d.IsDefined()) {
    const std::string p = "distortion";
    Keys(d, p, {"position_near_m", "position_ref_m", "rotation_near_deg", "rotation_ref_deg", "ref_distance_m",
                "exponent", "wavelength_m", "metal_center_m", "metal_radius_m", "metal_position_m",
                "metal_rotation_deg"});
    auto& o = s.distortion;
    Opt(d, "position_near_m", p, &o.position_near_m);
    Opt(d, "position_ref_m", p, &o.position_ref_m);
    Opt(d, "rotation_near_deg", p, &o.rotation_near_deg);
    Opt(d, "rotation_ref_deg", p, &o.rotation_ref_deg);
    Opt(d, "ref_distance_m", p, &o.ref_distance_m);
    Opt(d, "exponent", p, &o.exponent);
    Opt(d, "wavelength_m", p, &o.wavelength_m);
    V3(d, "metal_center_m", p, &o.metal_center_m);
    Opt(d, "metal_radius_m", p, &o.metal_radius_m);
    Opt(d, "metal_position_m", p, &o.metal_position_m);
    Opt(d, "metal_rotation_deg", p, &o.metal_rotation_deg);
  }
  if (YAML::Node l = root["liberty"]; l.IsDefined()) {
    const std::string p = "liberty";
    Keys(l, p, {"identification", "stations", "rate_hz", "clock_ppm", "latency_s", "usb_poll_s", "usb_jitter_s",
                "usb_max_chunk", "timestamp_start_ms", "position_rms_m", "orientation_rms_deg", "hemisphere_margin_m"});
    auto& o = s.liberty;
    Opt(l, "identification", p, &o.identification);
    o.stations = Ints(l, "stations", p);
    Opt(l, "rate_hz", p, &o.rate_hz);
    Opt(l, "clock_ppm", p, &o.clock_ppm);
    Opt(l, "latency_s", p, &o.latency_s);
    Opt(l, "usb_poll_s", p, &o.usb_poll_s);
    Opt(l, "usb_jitter_s", p, &o.usb_jitter_s);
    Opt(l, "usb_max_chunk", p, &o.usb_max_chunk);
    Opt(l, "timestamp_start_ms", p, &o.timestamp_start_ms);
    Opt(l, "position_rms_m", p, &o.position_rms_m);
    Opt(l, "orientation_rms_deg", p, &o.orientation_rms_deg);
    Opt(l, "hemisphere_margin_m", p, &o.hemisphere_margin_m);
  }
  if (YAML::Node k = root["kinect"]; k.IsDefined()) {
    const std::string p = "kinect";
    Keys(k, p, {"width", "height", "fx", "fy", "cx", "cy", "rate_hz", "clock_ppm", "latency_s", "jitter_s",
                "sigma_a_m", "sigma_b", "sigma_z0_m", "sigma_incidence", "ir_focal_px", "baseline_m", "subpixel",
                "max_incidence_deg", "depth_noise_cell_px", "edge_jump_m", "min_range_m", "max_range_m", "color_noise_sigma",
                "blur_sigma_px", "supersample", "light_dir", "ambient", "true_intrinsics_error", "distortion",
                "depth_scale_error", "registration_px"});
    auto& o = s.kinect;
    Opt(k, "width", p, &o.width);
    Opt(k, "height", p, &o.height);
    Opt(k, "fx", p, &o.fx);
    Opt(k, "fy", p, &o.fy);
    Opt(k, "cx", p, &o.cx);
    Opt(k, "cy", p, &o.cy);
    Opt(k, "rate_hz", p, &o.rate_hz);
    Opt(k, "clock_ppm", p, &o.clock_ppm);
    Opt(k, "latency_s", p, &o.latency_s);
    Opt(k, "jitter_s", p, &o.jitter_s);
    Opt(k, "sigma_a_m", p, &o.sigma_a_m);
    Opt(k, "sigma_b", p, &o.sigma_b);
    Opt(k, "sigma_z0_m", p, &o.sigma_z0_m);
    Opt(k, "sigma_incidence", p, &o.sigma_incidence);
    Opt(k, "ir_focal_px", p, &o.ir_focal_px);
    Opt(k, "baseline_m", p, &o.baseline_m);
    Opt(k, "subpixel", p, &o.subpixel);
    Opt(k, "max_incidence_deg", p, &o.max_incidence_deg);
    Opt(k, "depth_noise_cell_px", p, &o.depth_noise_cell_px);
    Opt(k, "edge_jump_m", p, &o.edge_jump_m);
    Opt(k, "min_range_m", p, &o.min_range_m);
    Opt(k, "max_range_m", p, &o.max_range_m);
    Opt(k, "color_noise_sigma", p, &o.color_noise_sigma);
    Opt(k, "blur_sigma_px", p, &o.blur_sigma_px);
    Opt(k, "supersample", p, &o.supersample);
    V3(k, "light_dir", p, &o.light_dir);
    Opt(k, "ambient", p, &o.ambient);
    if (YAML::Node e = k["true_intrinsics_error"]; e.IsDefined()) {
      Keys(e, p + ".true_intrinsics_error", {"focal", "principal_px"});
      Opt(e, "focal", p + ".true_intrinsics_error", &o.true_focal_error);
      Opt(e, "principal_px", p + ".true_intrinsics_error", &o.true_principal_error_px);
    }
    if (YAML::Node d = k["distortion"]; d.IsDefined()) {
      Keys(d, p + ".distortion", {"k1", "k2"});
      Arr(d, "k1", p + ".distortion", &o.distortion_k1);
      Arr(d, "k2", p + ".distortion", &o.distortion_k2);
    }
    Arr(k, "depth_scale_error", p, &o.depth_scale_error);
    Arr(k, "registration_px", p, &o.registration_px);
  }
  if (YAML::Node c = root["camera_calibration"]; c.IsDefined()) {
    const std::string p = "camera_calibration";
    Keys(c, p, {"label", "frames", "board", "center_m", "yaw_deg", "distance_m", "tilt_deg", "spread", "supersample"});
    auto& o = s.camera_calibration;
    Opt(c, "label", p, &o.label);
    Opt(c, "frames", p, &o.frames);
    if (YAML::Node b = c["board"]; b.IsDefined()) {
      Keys(b, p + ".board", {"squares_x", "squares_y", "square_length_m", "marker_length_m", "dictionary"});
      Opt(b, "squares_x", p + ".board", &o.squares_x);
      Opt(b, "squares_y", p + ".board", &o.squares_y);
      Opt(b, "square_length_m", p + ".board", &o.square_length_m);
      Opt(b, "marker_length_m", p + ".board", &o.marker_length_m);
      Opt(b, "dictionary", p + ".board", &o.dictionary);
    }
    V3(c, "center_m", p, &o.center_m);
    Opt(c, "yaw_deg", p, &o.yaw_deg);
    Arr(c, "distance_m", p, &o.distance_m);
    Arr(c, "tilt_deg", p, &o.tilt_deg);
    Opt(c, "spread", p, &o.spread);
    Opt(c, "supersample", p, &o.supersample);
  }
  if (YAML::Node a = root["actor_calibration"]; a.IsDefined()) {
    const std::string p = "actor_calibration";
    Keys(a, p, {"label", "duration_s"});
    Opt(a, "label", p, &s.actor_calibration.label);
    Opt(a, "duration_s", p, &s.actor_calibration.duration_s);
  }
  if (YAML::Node ob = root["objects"]; ob.IsDefined()) {
    if (!ob.IsSequence()) Fail(ob, "objects", "expected a list of objects");
    for (size_t i = 0; i < ob.size(); ++i) {
      std::string p = "objects[" + std::to_string(i) + "]";
      Keys(ob[i], p, {"id", "kind", "size_m", "color_rgb", "cap_color_rgb", "station", "object_from_marker",
                      "slip_position_m", "slip_rotation_deg", "reattach"});
      ObjectOptions o;
      Req(ob[i], "id", p, &o.id);
      if (!ob[i]["kind"].IsDefined()) Fail(ob[i], p + ".kind", "missing required key 'kind'");
      o.kind = ReadKind(ob[i]["kind"], p + ".kind");
      Arr(ob[i], "size_m", p, &o.size_m);
      Arr(ob[i], "color_rgb", p, &o.color_rgb);
      Arr(ob[i], "cap_color_rgb", p, &o.cap_color_rgb);
      Req(ob[i], "station", p, &o.station);
      if (ob[i]["object_from_marker"].IsDefined())
        o.object_from_marker = ReadPose(ob[i]["object_from_marker"], p + ".object_from_marker");
      Opt(ob[i], "slip_position_m", p, &o.slip_position_m);
      Opt(ob[i], "slip_rotation_deg", p, &o.slip_rotation_deg);
      if (YAML::Node ra = ob[i]["reattach"]; ra.IsDefined()) {
        Keys(ra, p + ".reattach", {"before_take"});
        Req(ra, "before_take", p + ".reattach", &o.reattach_before_take);
      }
      if (s.FindObject(o.id)) Fail(ob[i], p + ".id", "duplicate object id '" + o.id + "'");
      s.objects.push_back(o);
    }
  }
  if (YAML::Node a = root["actor"]; a.IsDefined()) {
    const std::string p = "actor";
    Keys(a, p, {"kind", "rig", "height_m", "skeleton", "marker_set", "morphology"});
    if (YAML::Node mo = a["morphology"]; mo.IsDefined()) {
      const std::string mp = p + ".morphology";
      Keys(mo, mp, {"bone_scale", "sensor_offset_m", "sensor_rotation_deg"});
      Arr(mo, "bone_scale", mp, &s.actor.morphology.bone_scale);
      Opt(mo, "sensor_offset_m", mp, &s.actor.morphology.sensor_offset_m);
      Opt(mo, "sensor_rotation_deg", mp, &s.actor.morphology.sensor_rotation_deg);
    }
    Opt(a, "kind", p, &s.actor.kind);
    if (s.actor.kind != "hands" && s.actor.kind != "full_body") Fail(a["kind"], p + ".kind", "expected hands or full_body");
    Opt(a, "height_m", p, &s.actor.height_m);
    Opt(a, "skeleton", p, &s.actor.skeleton);
    Opt(a, "marker_set", p, &s.actor.marker_set);
    if (YAML::Node r = a["rig"]; r.IsDefined()) {
      if (!r.IsMap()) Fail(r, p + ".rig", "expected a map station -> role");
      for (auto it = r.begin(); it != r.end(); ++it)
        s.actor.rig[As<int>(it->first, p + ".rig", "a station number")] = As<std::string>(it->second, p + ".rig", "a role");
    }
  }
  if (YAML::Node f = root["field_calibration"]; f.IsDefined()) {
    const std::string p = "field_calibration";
    Keys(f, p, {"label_prefix", "stations", "pole_spacing_m", "base_height_m", "grid_origin_m", "grid_spacing_m",
                "grid_size", "duration_s", "pole_yaw_jitter_deg", "placement_error_m", "mount_tilt_deg"});
    auto& o = s.field_calibration;
    Opt(f, "label_prefix", p, &o.label_prefix);
    o.stations = Ints(f, "stations", p);
    Opt(f, "pole_spacing_m", p, &o.pole_spacing_m);
    Opt(f, "base_height_m", p, &o.base_height_m);
    Arr(f, "grid_origin_m", p, &o.grid_origin_m);
    Opt(f, "grid_spacing_m", p, &o.grid_spacing_m);
    Opt(f, "grid_size", p, &o.grid_size);
    Opt(f, "duration_s", p, &o.duration_s);
    Opt(f, "pole_yaw_jitter_deg", p, &o.pole_yaw_jitter_deg);
    Arr(f, "placement_error_m", p, &o.placement_error_m);
    Arr(f, "mount_tilt_deg", p, &o.mount_tilt_deg);
  }
  if (YAML::Node l = root["landmarks"]; l.IsDefined()) {
    const std::string p = "landmarks";
    Keys(l, p, {"label", "duration_s", "sensors", "sensor_height_m", "sensor_turned"});
    Arr(l, "sensor_height_m", p, &s.landmarks.sensor_height_m);
    Opt(l, "sensor_turned", p, &s.landmarks.sensor_turned);
    Opt(l, "label", p, &s.landmarks.label);
    Opt(l, "duration_s", p, &s.landmarks.duration_s);
    YAML::Node ss = l["sensors"];
    for (size_t i = 0; ss.IsSequence() && i < ss.size(); ++i) {
      std::string sp = p + ".sensors[" + std::to_string(i) + "]";
      Keys(ss[i], sp, {"station", "marker", "corner"});
      LandmarkSensor ls;
      Req(ss[i], "station", sp, &ls.station);
      Req(ss[i], "marker", sp, &ls.marker_index);
      Req(ss[i], "corner", sp, &ls.corner);
      s.landmarks.sensors.push_back(ls);
    }
  }
  if (YAML::Node w = root["world_scan"]; w.IsDefined()) {
    Keys(w, "world_scan", {"label", "views"});
    Opt(w, "label", "world_scan", &s.world_scan.label);
    YAML::Node v = w["views"];
    for (size_t i = 0; v.IsSequence() && i < v.size(); ++i)
      s.world_scan.views.push_back(ReadView(v[i], "world_scan.views[" + std::to_string(i) + "]"));
  }
  if (YAML::Node os = root["object_scans"]; os.IsDefined()) {
    for (size_t i = 0; os.IsSequence() && i < os.size(); ++i) {
      std::string p = "object_scans[" + std::to_string(i) + "]";
      Keys(os[i], p, {"label", "object", "views", "radius_m", "height_m", "view_rate_hz", "rest_xy_yaw",
                             "top_views", "top_elevation_deg", "top_distance_m", "top_azimuth_deg"});
      ObjectScanOptions o;
      Req(os[i], "object", p, &o.object);
      o.label = "scan_" + o.object;
      Opt(os[i], "label", p, &o.label);
      Opt(os[i], "views", p, &o.views);
      Opt(os[i], "radius_m", p, &o.radius_m);
      Opt(os[i], "height_m", p, &o.height_m);
      Opt(os[i], "view_rate_hz", p, &o.view_rate_hz);
      Arr(os[i], "rest_xy_yaw", p, &o.rest_xy_yaw);
      Opt(os[i], "top_views", p, &o.top_views);
      Opt(os[i], "top_elevation_deg", p, &o.top_elevation_deg);
      Opt(os[i], "top_distance_m", p, &o.top_distance_m);
      Opt(os[i], "top_azimuth_deg", p, &o.top_azimuth_deg);
      s.object_scans.push_back(o);
    }
  }
  if (YAML::Node ts = root["takes"]; ts.IsDefined()) {
    for (size_t i = 0; ts.IsSequence() && i < ts.size(); ++i) {
      std::string p = "takes[" + std::to_string(i) + "]";
      Keys(ts[i], p, {"id", "duration_s", "kinect_s", "kinect_start_s", "two_hand", "camera", "objects", "action"});
      TakeOptions t;
      Req(ts[i], "id", p, &t.id);
      Opt(ts[i], "duration_s", p, &t.duration_s);
      Opt(ts[i], "kinect_s", p, &t.kinect_s);
      Opt(ts[i], "kinect_start_s", p, &t.kinect_start_s);
      Opt(ts[i], "two_hand", p, &t.two_hand);
      Opt(ts[i], "action", p, &t.action);
      if (ts[i]["camera"].IsDefined()) t.camera = ReadView(ts[i]["camera"], p + ".camera");
      YAML::Node ob = ts[i]["objects"];
      for (size_t k = 0; ob.IsSequence() && k < ob.size(); ++k) {
        std::string op = p + ".objects[" + std::to_string(k) + "]";
        Keys(ob[k], op, {"id", "rest_xy_yaw", "hand", "rest_face"});
        TakeObject to;
        Req(ob[k], "id", op, &to.id);
        Arr(ob[k], "rest_xy_yaw", op, &to.rest_xy_yaw);
        Opt(ob[k], "hand", op, &to.hand);
        if (to.hand != "left" && to.hand != "right") Fail(ob[k]["hand"], op + ".hand", "expected left or right");
        Opt(ob[k], "rest_face", op, &to.rest_face);
        if (to.rest_face != "base" && to.rest_face != "side") Fail(ob[k]["rest_face"], op + ".rest_face", "expected base or side");
        t.objects.push_back(to);
      }
      s.takes.push_back(t);
    }
  }
  return s;
}

}  // namespace

Result<Scene> LoadScene(const std::filesystem::path& file) {
  if (!std::filesystem::exists(file)) return NotFound("scene file not found: " + file.string());
  YAML::Node root;
  try {
    root = YAML::LoadFile(file.string());
  } catch (const YAML::ParserException& e) {
    return InvalidArgument(file.string() + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(file.string() + ": cannot read: " + e.what());
  }
  Scene s;
  try {
    s = Parse(root);
  } catch (const ParseError& e) {
    return InvalidArgument(file.string() + ": " + e.what());
  }
  s.file = file;
  if (Status a = ResolveActor(&s); !a.ok()) return InvalidArgument(file.string() + ": " + a.message());
  Status st = s.Check();
  if (!st.ok()) return InvalidArgument(file.string() + ": " + st.message());
  return s;
}

}  // namespace closecap::synth
