#include "tools/synth/synth.h"

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <functional>
#include <nlohmann/json.hpp>

#include "pipeline/fs.h"
#include "pipeline/liberty/liberty_format.h"
#include "pipeline/session/session.h"
#include "pipeline/skeleton/skeleton.h"
#include "tools/synth/actor_mesh.h"
#include "tools/synth/calibration.h"
#include "tools/synth/distortion.h"
#include "tools/synth/mesh.h"
#include "tools/synth/motion.h"
#include "tools/synth/render.h"
#include "tools/synth/rng.h"
#include "tools/synth/rom_motion.h"

namespace closecap::synth {

namespace fs = std::filesystem;
using nlohmann::json;

Status GenerateOptions::Check() const {
  if (threads < 0) return InvalidArgument("threads must be >= 0");
  return Status::Ok();
}

std::string FieldCalibrationLabel(const Scene& scene, int row, int col) {
  return scene.field_calibration.label_prefix + "_r" + std::to_string(row) + "c" + std::to_string(col);
}

Rigid3 ObjectFromMarkerFor(const Scene& scene, const ObjectOptions& o, const std::string& label) {
  Rng rng(scene.seed, "slip/" + o.id + "/" + label);
  Vec3 dir(rng.Normal(), rng.Normal(), rng.Normal());
  Vec3 axis(rng.Normal(), rng.Normal(), rng.Normal());
  double r = o.slip_position_m * std::cbrt(rng.Uniform());
  double a = o.slip_rotation_deg * M_PI / 180.0 * rng.Uniform(0.3, 1.0);
  Rigid3 slip(Quat(Eigen::AngleAxisd(a, axis.normalized())), dir.normalized() * r);
  return MountFor(scene, o, label) * slip;
}

// ---- Honest truth (helper S) ----
namespace {

// Uniform direction on the unit sphere.
Vec3 RandomAxis(Rng& rng) {
  Vec3 a(rng.Normal(), rng.Normal(), rng.Normal());
  const double n = a.norm();
  return n > 1e-12 ? Vec3(a / n) : Vec3::UnitZ();
}

struct SurfacePoint {
  Vec3 p, n;  // object frame: point on the surface, outward normal
};

// A random point of the object's outer surface where a sensor can be taped (bottle and cup: the side wall, away
// from the cup's handle; pen: the upper half of its body behind the cap; box: top and sides, not the base).
SurfacePoint SampleSurface(const ObjectOptions& o, Rng& rng) {
  const auto& s = o.size_m;
  SurfacePoint sp;
  switch (o.kind) {
    case ObjectKind::kBottle:
    case ObjectKind::kCup: {
      const bool cup = o.kind == ObjectKind::kCup;
      const double a = cup ? rng.Uniform(0.7, 2 * M_PI - 0.7) : rng.Uniform(0, 2 * M_PI);  // cup handle at +x
      const double z = (cup ? rng.Uniform(0.2, 0.8) : rng.Uniform(0.15, 0.55)) * s[1];
      sp.n = Vec3(std::cos(a), std::sin(a), 0);
      sp.p = s[0] * sp.n + Vec3(0, 0, z);
      break;
    }
    case ObjectKind::kPen: {
      const double front = s[1] / 2 - std::max(s[2], 0.12 * s[1]) - 0.005;
      const double x = rng.Uniform(-0.45 * s[1], std::max(-0.45 * s[1], front));
      const double phi = rng.Uniform(0.35, M_PI - 0.35);
      sp.n = Vec3(0, std::cos(phi), std::sin(phi));
      sp.p = Vec3(x, 0, 0) + s[0] * sp.n;
      break;
    }
    case ObjectKind::kBox: {
      const double a = s[0], b = s[1], c = s[2];
      const double area[5] = {a * b, b * c, b * c, a * c, a * c};  // top, +x, -x, +y, -y
      double u = rng.Uniform(0, area[0] + area[1] + area[2] + area[3] + area[4]);
      int f = 0;
      while (f < 4 && u > area[f]) u -= area[f++];
      const double m = 0.8;  // keep 10 % off the edges
      const double ua = rng.Uniform(-0.5, 0.5) * m, ub = rng.Uniform(-0.5, 0.5) * m;
      switch (f) {
        case 0: sp.n = Vec3::UnitZ(), sp.p = Vec3(ua * a, ub * b, c); break;
        case 1: sp.n = Vec3::UnitX(), sp.p = Vec3(a / 2, ua * b, (0.5 + ub) * c); break;
        case 2: sp.n = -Vec3::UnitX(), sp.p = Vec3(-a / 2, ua * b, (0.5 + ub) * c); break;
        case 3: sp.n = Vec3::UnitY(), sp.p = Vec3(ua * a, b / 2, (0.5 + ub) * c); break;
        default: sp.n = -Vec3::UnitY(), sp.p = Vec3(ua * a, -b / 2, (0.5 + ub) * c); break;
      }
      break;
    }
  }
  return sp;
}

// Outward normal of the surface nearest to `q` (object frame) and q's distance above it.
Vec3 NearestNormal(const ObjectOptions& o, const Vec3& q, double* standoff) {
  const auto& s = o.size_m;
  switch (o.kind) {
    case ObjectKind::kBottle:
    case ObjectKind::kCup: {
      Vec3 n(q.x(), q.y(), 0);
      *standoff = n.norm() - s[0];
      return n.norm() > 1e-9 ? Vec3(n.normalized()) : Vec3::UnitX();
    }
    case ObjectKind::kPen: {
      Vec3 n(0, q.y(), q.z());
      *standoff = n.norm() - s[0];
      return n.norm() > 1e-9 ? Vec3(n.normalized()) : Vec3::UnitZ();
    }
    case ObjectKind::kBox: {
      const Vec3 d(std::abs(q.x()) - s[0] / 2, std::abs(q.y()) - s[1] / 2, std::abs(q.z() - s[2] / 2) - s[2] / 2);
      int i = 0;
      for (int k = 1; k < 3; ++k)
        if (d[k] > d[i]) i = k;
      *standoff = d[i];
      Vec3 n = Vec3::Zero();
      n[i] = (i == 2 ? q.z() - s[2] / 2 : q[i]) >= 0 ? 1.0 : -1.0;
      return n;
    }
  }
  *standoff = 0;
  return Vec3::UnitZ();
}

double AngleDeg(const Quat& a, const Quat& b) { return a.angularDistance(b) * 180.0 / M_PI; }

}  // namespace

Rigid3 ReattachedObjectFromMarker(const Scene& scene, const ObjectOptions& o) {
  if (o.reattach_before_take.empty()) return o.object_from_marker;
  const Rigid3& old = o.object_from_marker;
  double standoff = 0;
  const Vec3 n_old = NearestNormal(o, old.translation, &standoff);
  standoff = std::clamp(standoff, 0.0, 0.02);
  Rng rng(scene.seed, "reattach/" + o.id);
  Rigid3 best = old;
  double best_d = -1;
  for (int attempt = 0; attempt < 200; ++attempt) {
    const SurfacePoint sp = SampleSurface(o, rng);
    const double spin = rng.Uniform(-M_PI, M_PI);
    // The sensor keeps its face on the surface: its rotation relative to the local surface normal is the old
    // one, spun about the new normal.
    const Quat q = (Quat(Eigen::AngleAxisd(spin, sp.n)) * Quat::FromTwoVectors(n_old, sp.n) * old.rotation).normalized();
    const Rigid3 cand(q, sp.p + standoff * sp.n);
    const double d = (cand.translation - old.translation).norm();
    if (d >= 0.015 && AngleDeg(cand.rotation, old.rotation) >= 20.0) return cand;
    if (d > best_d) best_d = d, best = cand;
  }
  return best;
}

Rigid3 MountFor(const Scene& scene, const ObjectOptions& o, const std::string& label) {
  if (o.reattach_before_take.empty()) return o.object_from_marker;
  int before = -1, here = -1;
  for (size_t i = 0; i < scene.takes.size(); ++i) {
    if (scene.takes[i].id == o.reattach_before_take) before = static_cast<int>(i);
    if (scene.takes[i].id == label) here = static_cast<int>(i);
  }
  if (before < 0 || here < before) return o.object_from_marker;
  return ReattachedObjectFromMarker(scene, o);
}

Rigid3 TrueWorldFromTransmitter(const Scene& scene) {
  const SurveyError& e = scene.transmitter_survey_error;
  if (!e.Enabled()) return scene.world_from_transmitter;
  Rng rng(scene.seed, "transmitter_survey");
  const Vec3 dp = RandomAxis(rng) * rng.Uniform(0, e.position_m);
  const Vec3 axis = RandomAxis(rng);
  const double a = rng.Uniform(0, e.rotation_deg) * M_PI / 180.0;
  const Rigid3& n = scene.world_from_transmitter;
  return Rigid3((Quat(Eigen::AngleAxisd(a, axis)) * n.rotation).normalized(), n.translation + dp);
}

std::vector<MarkerPlacement> TrueMarkers(const Scene& scene) {
  std::vector<MarkerPlacement> m = scene.floor.markers;
  const double b = scene.floor.layout_error_m;
  if (!(b > 0)) return m;
  for (auto& mk : m) {
    Rng rng(scene.seed, "marker_layout/" + std::to_string(mk.id));
    const double dir = rng.Uniform(0, 2 * M_PI), r = rng.Uniform(0, b);
    const double rot = rng.Uniform(-1, 1) * b / (scene.floor.marker_size_m / 2);  // rad
    mk.center_m += Vec3(r * std::cos(dir), r * std::sin(dir), 0);
    mk.yaw_deg += rot * 180.0 / M_PI;
  }
  return m;
}

FloorOptions TrueFloor(const Scene& scene) {
  FloorOptions f = scene.floor;
  f.markers = TrueMarkers(scene);
  return f;
}

std::array<Vec3, 4> NominalMarkerCorners(const Scene& scene, int index) {
  const MarkerPlacement& m = scene.floor.markers.at(index);
  const double h = scene.floor.marker_size_m / 2;
  const Rigid3 w(Quat(Eigen::AngleAxisd(m.yaw_deg * M_PI / 180.0, Vec3::UnitZ())),
                 Vec3(m.center_m.x(), m.center_m.y(), scene.floor.center_m.z()));
  return {w * Vec3(-h, h, 0), w * Vec3(h, h, 0), w * Vec3(h, -h, 0), w * Vec3(-h, -h, 0)};
}

PolePlacement TruePolePlacement(const Scene& scene, int row, int col) {
  const auto& fc = scene.field_calibration;
  const std::string label = FieldCalibrationLabel(scene, row, col);
  Rng rng(scene.seed, "pole/" + label);
  PolePlacement p;
  p.base_nominal = Vec3(fc.grid_origin_m[0] + col * fc.grid_spacing_m, fc.grid_origin_m[1] + row * fc.grid_spacing_m,
                        scene.floor.center_m.z() + fc.base_height_m);
  p.yaw_deg = rng.Uniform(-1, 1) * fc.pole_yaw_jitter_deg;
  p.base = p.base_nominal;
  if (fc.placement_error_m[1] > 0) {
    Rng r2(scene.seed, "pole_placement/" + label);
    const double a = r2.Uniform(0, 2 * M_PI), m = r2.Uniform(fc.placement_error_m[0], fc.placement_error_m[1]);
    p.base += Vec3(m * std::cos(a), m * std::sin(a), 0);
  }
  return p;
}

Quat PoleMountRotation(const Scene& scene, int station) {
  const auto& r = scene.field_calibration.mount_tilt_deg;
  if (!(r[1] > 0)) return Quat::Identity();
  Rng rng(scene.seed, "pole_mount/" + std::to_string(station));
  const Vec3 axis = RandomAxis(rng);
  return Quat(Eigen::AngleAxisd(rng.Uniform(r[0], r[1]) * M_PI / 180.0, axis));
}

Rigid3 PoleWorldFromSensor(const Scene& scene, const PolePlacement& p, size_t i) {
  const auto& fc = scene.field_calibration;
  Quat q(Eigen::AngleAxisd(p.yaw_deg * M_PI / 180.0, Vec3::UnitZ()));
  if (fc.mount_tilt_deg[1] > 0) q = (q * PoleMountRotation(scene, fc.stations.at(i))).normalized();
  return Rigid3(q, p.base + Vec3::UnitZ() * (fc.pole_spacing_m * i));
}

LandmarkTruth TrueLandmark(const Scene& scene, const LandmarkSensor& s, const Rigid3& world_from_marker,
                           const Vec3& corner_world) {
  const auto& lm = scene.landmarks;
  LandmarkTruth t;
  t.corner_world = corner_world;
  Quat q = world_from_marker.rotation;
  Vec3 c = corner_world;
  if (lm.sensor_turned) {
    Rng rng(scene.seed, "landmark_turn/" + std::to_string(s.station));
    t.turn_deg = rng.Uniform(-180, 180);
    q = (Quat(Eigen::AngleAxisd(t.turn_deg * M_PI / 180.0, Vec3::UnitZ())) * q).normalized();
  }
  if (lm.sensor_height_m[1] > 0) {
    Rng rng(scene.seed, "landmark_height/" + std::to_string(s.station));
    t.height_m = rng.Uniform(lm.sensor_height_m[0], lm.sensor_height_m[1]);
    c += Vec3::UnitZ() * t.height_m;
  }
  t.world_from_sensor = Rigid3(q, c);
  return t;
}

namespace {

constexpr double kUsbBytesPerSecond = 1.0e6;  // effective USB full-speed payload rate
constexpr int kUsbPacket = 64;

std::string Fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof(b), f, v);
  return b;
}
// Full precision (1 um, 1e-7) for static truth; per-frame take truth uses
// 10 um and 1e-5 (the device prints 10 um and 1e-5) to keep gt small.
std::string PoseCsv(const Rigid3& p, bool compact = false) {
  Quat q = p.rotation.normalized();
  if (q.w() < 0) q.coeffs() *= -1;
  const char* fp = compact ? "%.5f" : "%.6f";
  const char* fq = compact ? "%.5f" : "%.7f";
  return Fmt(fp, p.translation.x()) + "," + Fmt(fp, p.translation.y()) + "," + Fmt(fp, p.translation.z()) +
         "," + Fmt(fq, q.w()) + "," + Fmt(fq, q.x()) + "," + Fmt(fq, q.y()) + "," + Fmt(fq, q.z());
}
json PoseJson(const Rigid3& p) {
  Quat q = p.rotation.normalized();
  if (q.w() < 0) q.coeffs() *= -1;
  auto r6 = [](double v) { return std::round(v * 1e9) / 1e9; };
  return json{{"position_m", {r6(p.translation.x()), r6(p.translation.y()), r6(p.translation.z())}},
              {"quaternion_wxyz", {r6(q.w()), r6(q.x()), r6(q.y()), r6(q.z())}}};
}

struct TrackerFrame {
  uint32_t frame_count = 0;
  uint32_t timestamp_ms = 0;
  int64_t sample_host_ns = 0;
};

struct TrackerOut {
  std::string text, idx;
  std::vector<TrackerFrame> frames;
  int64_t stop_host_ns = 0;
};

// Per-frame truth: station -> transmitter_from_sensor (true, undistorted).
using TruthFn = std::function<std::map<int, Rigid3>(int64_t sample_host_ns, size_t frame)>;

class Simulator {
 public:
  Simulator(const Scene& scene, const fs::path& out, const GenerateOptions& options)
      : scene_(scene), out_(out), options_(options), world_from_transmitter_(TrueWorldFromTransmitter(scene)),
        field_(scene.distortion, world_from_transmitter_, scene.seed) {}

  Status Run(GenerateReport* report);

 private:
  int64_t Wall(int64_t host) const { return host + (scene_.wall_start_ns - scene_.host_start_ns); }
  Rigid3 TxFromWorld() const { return world_from_transmitter_.Inverse(); }  // the TRUE transmitter
  // A landmark sensor as it lies on its (true) corner; shared by the landmarks and world-scan recordings.
  LandmarkTruth Landmark(const LandmarkSensor& s) const {
    return TrueLandmark(scene_, s, renderer_->WorldFromMarker(s.marker_index), renderer_->MarkerCorners(s.marker_index)[s.corner]);
  }
  json LandmarkGt(const LandmarkSensor& s) const;

  // Fails (naming the recording, station and time) when a sensor comes closer
  // than liberty.hemisphere_margin_m to the hemisphere plane or crosses it.
  Result<TrackerOut> SimulateTracker(const std::string& label, int64_t start_ns, double duration_s,
                                     const std::vector<int>& stations, const TruthFn& truth);
  std::string StationName(int station) const;
  Status WriteRecording(session::RecordingKind kind, const std::string& label, int64_t start_ns,
                        const std::vector<int>& stations, const TrackerOut& tr, int64_t kinect_offered,
                        const std::vector<session::FrameRow>& rows, int64_t stop_ns);
  // Kinect frames with exposure in [from_ns, to_ns); keeps every `stride`-th.
  struct KinectShot {
    int64_t index = 0, device_us = 0, exposure_ns = 0, host_ns = 0;
  };
  std::vector<KinectShot> KinectSchedule(const std::string& label, int64_t from_ns, int64_t to_ns, int stride,
                                         int64_t* offered);
  Status RenderShots(const std::string& label, const std::vector<KinectShot>& shots,
                     const std::function<Rigid3(const KinectShot&, size_t)>& camera,
                     const std::function<std::vector<RenderItem>(const KinectShot&)>& items,
                     std::vector<session::FrameRow>* rows, std::vector<int>* item0_pixels = nullptr);
  Status WriteGt(const std::string& rel, const std::string& data) {
    gt_bytes_ += static_cast<int64_t>(data.size());
    return WriteFileAtomic(out_ / "gt" / rel, data);
  }
  std::string StaticSensorsCsv(const std::map<int, Rigid3>& truth);
  std::string TrackerFramesCsv(const TrackerOut& tr);

  Status FieldCalibration(int64_t* t);
  Status Landmarks(int64_t* t);
  Status WorldScan(int64_t* t);
  Status CameraCalibration(int64_t* t);  // helper K: ChArUco recording (Kinect only)
  Status ObjectScan(const ObjectScanOptions& s, int64_t* t);
  Status Take(const TakeOptions& take, int64_t* t);
  Status ActorCalibration(int64_t* t);  // the actor's range-of-motion recording (rom_motion.h)
  Status SceneGt();

  const Scene& scene_;
  fs::path out_;
  GenerateOptions options_;
  Rigid3 world_from_transmitter_;  // TRUE (nominal + transmitter.survey_error); before field_, which uses it
  DistortionField field_;
  std::unique_ptr<KinectRenderer> renderer_;
  KinectTruth kinect_truth_;  // the device's true optics (calibration.h)
  std::map<std::string, Mesh> meshes_;
  session::Session session_;
  liberty::Format format_;
  int64_t gt_bytes_ = 0;
  int64_t liberty_bytes_ = 0;
  int kinect_frames_ = 0;
  int64_t kinect_clock0_us_ = 0;  // Kinect device clock at scene.host_start_ns
};

std::string Simulator::StationName(int station) const {
  if (auto it = scene_.actor.rig.find(station); it != scene_.actor.rig.end()) return it->second;
  for (const auto& o : scene_.objects)
    if (o.station == station) return "object " + o.id;
  return "sensor";
}

Result<TrackerOut> Simulator::SimulateTracker(const std::string& label, int64_t start_ns, double duration_s,
                                              const std::vector<int>& stations, const TruthFn& truth) {
  const auto& L = scene_.liberty;
  // The session tracks the +X hemisphere (H*,1,0,0, below).
  const Vec3 hemisphere = Vec3::UnitX();
  Status guard = Status::Ok();
  Rng rng(scene_.seed, "tracker/" + label);
  TrackerOut out;
  out.idx = std::string(session::kIdxHeader);
  const double rate_host = L.rate_hz * (1.0 + L.clock_ppm * 1e-6);  // frames per host second
  // Q0 was sent ~10 ms before C; the device's frame clock has an arbitrary phase.
  const double q0_host_s = start_ns * 1e-9 - 0.010;
  const double phase = rng.Uniform(0.0, 1.0 / L.rate_hz);
  const double stop_s = start_ns * 1e-9 + duration_s;
  struct Packet { double arrival; size_t end; };
  std::vector<Packet> packets;
  auto emit = [&](size_t k, bool final_p) {
    double dev_s = phase + static_cast<double>(k) / L.rate_hz;
    double host_s = q0_host_s + dev_s * L.rate_hz / rate_host;
    TrackerFrame f;
    f.frame_count = static_cast<uint32_t>(k);
    f.timestamp_ms = static_cast<uint32_t>(static_cast<uint64_t>(std::floor(dev_s * 1000.0)) + L.timestamp_start_ms);
    f.sample_host_ns = static_cast<int64_t>(std::llround(host_s * 1e9));
    std::map<int, Rigid3> t = truth(f.sample_host_ns, out.frames.size());
    for (int st : stations) {
      const Vec3& p = t.at(st).translation;
      const double ahead = hemisphere.dot(p);
      if (guard.ok() && ahead < L.hemisphere_margin_m) {
        const Vec3 w = world_from_transmitter_ * p;
        char b[512];
        std::snprintf(b, sizeof(b),
                      "recording '%s', station %d (%s) at t = %.3f s (frame %zu): the sensor is %.1f mm %s the "
                      "LIBERTY hemisphere plane (transmitter x = 0; world [%.3f, %.3f, %.3f] m), closer than "
                      "liberty.hemisphere_margin_m = %.0f mm; the session tracks the +X hemisphere, so the device "
                      "would report it mirrored. Keep every sensor of every recording in front of the transmitter "
                      "(move the scene or the transmitter)",
                      label.c_str(), st, StationName(st).c_str(), (f.sample_host_ns - start_ns) * 1e-9,
                      out.frames.size(), std::abs(ahead) * 1e3, ahead < 0 ? "behind" : "in front of", w.x(), w.y(),
                      w.z(), L.hemisphere_margin_m * 1e3);
        guard = FailedPrecondition(b);
      }
    }
    Rng noise(scene_.seed, "tracker_noise/" + label, k);
    std::vector<liberty::StationState> states;
    for (int st : stations) {
      Rigid3 d = field_.Distort(t.at(st));
      Vec3 p = d.translation + L.position_rms_m * Vec3(noise.Normal(), noise.Normal(), noise.Normal());
      Vec3 w = (L.orientation_rms_deg * M_PI / 180.0) * Vec3(noise.Normal(), noise.Normal(), noise.Normal());
      Quat q = Quat(Eigen::AngleAxisd(w.norm(), w.norm() > 0 ? Vec3(w.normalized()) : Vec3::UnitX())) * d.rotation;
      q.normalize();
      // Hemisphere H*,1,0,0: the device cannot tell p from -p and reports the +X half.
      if (p.x() < 0) p = -p;
      if (q.w() < 0) q.coeffs() *= -1;
      liberty::StationState s;
      s.station = st;
      s.position_m = p;
      s.orientation = q;
      s.timestamp_ms = f.timestamp_ms;
      s.frame_count = f.frame_count;
      states.push_back(s);
    }
    format_.command_letter = final_p ? 'P' : 'C';
    size_t begin = out.text.size();
    liberty::AppendFrame(format_, states, &out.text);
    double avail = host_s + L.latency_s;
    for (size_t b = begin; b < out.text.size(); b += kUsbPacket) {
      size_t e = std::min(out.text.size(), b + kUsbPacket);
      packets.push_back({avail + (e - begin) / kUsbBytesPerSecond, e});
    }
    out.frames.push_back(f);
  };
  size_t k = static_cast<size_t>(std::ceil((start_ns * 1e-9 - q0_host_s - phase) * rate_host));
  for (;; ++k) {
    double host_s = q0_host_s + (phase + static_cast<double>(k) / L.rate_hz) * L.rate_hz / rate_host;
    if (host_s >= stop_s) break;
    emit(k, false);
  }
  emit(k, true);  // the reply to the final P
  // Host reads: a blocking read returns when data is there, then the reader
  // loops after ~usb_poll_s; each read takes what has arrived (<= max chunk).
  size_t done = 0, pi = 0;
  double next = start_ns * 1e-9;
  while (done < out.text.size()) {
    while (pi < packets.size() && packets[pi].end <= done) ++pi;
    double r = std::max(next, packets[pi].arrival) + rng.Uniform(0.0, L.usb_jitter_s);
    size_t end = done;
    while (pi < packets.size() && packets[pi].arrival <= r && packets[pi].end - done <= static_cast<size_t>(L.usb_max_chunk)) {
      end = packets[pi].end;
      ++pi;
    }
    if (end == done) end = packets[pi++].end;  // a packet larger than the budget: take it whole
    int64_t r_ns = static_cast<int64_t>(std::llround(r * 1e9));
    out.idx += session::FormatIdxEntry({done, r_ns, Wall(r_ns)});
    done = end;
    next = r + L.usb_poll_s;
    out.stop_host_ns = r_ns;
  }
  out.stop_host_ns += 2000000;  // the recorder closes a few ms after the last read
  CLOSECAP_RETURN_IF_ERROR(guard);
  return out;
}

std::vector<Simulator::KinectShot> Simulator::KinectSchedule(const std::string& label, int64_t from_ns, int64_t to_ns,
                                                             int stride, int64_t* offered) {
  const auto& K = scene_.kinect;
  Rng rng(scene_.seed, "kinect_clock/" + label);
  const double period_us = 1e6 / K.rate_hz;
  const double scale = 1.0 + K.clock_ppm * 1e-6;  // device us per host us
  auto dev_at = [&](int64_t host) { return kinect_clock0_us_ + (host - scene_.host_start_ns) * 1e-3 * scale; };
  int64_t n0 = static_cast<int64_t>(std::ceil(dev_at(from_ns) / period_us));
  std::vector<KinectShot> shots;
  *offered = 0;
  for (int64_t n = n0;; ++n) {
    double dev_us = n * period_us;
    int64_t exposure = scene_.host_start_ns + static_cast<int64_t>(std::llround((dev_us - kinect_clock0_us_) / scale * 1e3));
    if (exposure >= to_ns) break;
    KinectShot s;
    s.index = *offered;
    s.device_us = static_cast<int64_t>(std::llround(dev_us));
    s.exposure_ns = exposure;
    s.host_ns = exposure + static_cast<int64_t>(std::llround((K.latency_s + rng.Uniform(0.0, K.jitter_s)) * 1e9));
    if (s.index % stride == 0) shots.push_back(s);
    ++*offered;
  }
  return shots;
}

Status Simulator::RenderShots(const std::string& label, const std::vector<KinectShot>& shots,
                              const std::function<Rigid3(const KinectShot&, size_t)>& camera,
                              const std::function<std::vector<RenderItem>(const KinectShot&)>& items,
                              std::vector<session::FrameRow>* rows, std::vector<int>* item0_pixels) {
  const fs::path dir = session::KinectDir(out_, label);
  std::vector<Status> status(shots.size());
  std::vector<Rigid3> poses(shots.size());
  for (size_t i = 0; i < shots.size(); ++i) poses[i] = camera(shots[i], i);
  if (item0_pixels) item0_pixels->assign(shots.size(), 0);
  tbb::parallel_for(size_t(0), shots.size(), [&](size_t i) {
    const KinectShot& s = shots[i];
    KinectFrame f = renderer_->Render(items(s), poses[i], StreamKey(scene_.seed, "kinect_noise/" + label, s.index));
    if (item0_pixels) (*item0_pixels)[i] = static_cast<int>(std::count(f.item.begin(), f.item.end(), int16_t{0}));
    char name[32];
    std::snprintf(name, sizeof(name), "%06lld.png", static_cast<long long>(s.index));
    auto c = EncodeColorPng(f);
    auto d = EncodeDepthPng(f);
    if (!c.ok()) { status[i] = c.status(); return; }
    if (!d.ok()) { status[i] = d.status(); return; }
    Status st = WriteFileAtomic(dir / "color" / name, *c);
    if (st.ok()) st = WriteFileAtomic(dir / "depth" / name, *d);
    status[i] = st;
  });
  for (const auto& st : status) CLOSECAP_RETURN_IF_ERROR(st);
  std::string cam = "index,exposure_host_ns,x,y,z,qw,qx,qy,qz\n";
  for (size_t i = 0; i < shots.size(); ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06lld.png", static_cast<long long>(shots[i].index));
    rows->push_back({shots[i].index, shots[i].device_us, shots[i].host_ns, std::string("color/") + name,
                     std::string("depth/") + name});
    cam += std::to_string(shots[i].index) + "," + std::to_string(shots[i].exposure_ns) + "," + PoseCsv(poses[i]) + "\n";
  }
  kinect_frames_ += static_cast<int>(shots.size());
  CLOSECAP_RETURN_IF_ERROR(session::WriteFramesCsv(dir / "frames.csv", *rows));
  return WriteGt("recordings/" + label + "/camera.csv", cam);
}

Status Simulator::WriteRecording(session::RecordingKind kind, const std::string& label, int64_t start_ns,
                                 const std::vector<int>& stations, const TrackerOut& tr, int64_t kinect_offered,
                                 const std::vector<session::FrameRow>& rows, int64_t stop_ns) {
  CLOSECAP_RETURN_IF_ERROR(session::CheckLabel(label));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(session::LibertyTxtPath(out_, label), tr.text));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(session::LibertyIdxPath(out_, label), tr.idx));
  liberty_bytes_ += static_cast<int64_t>(tr.text.size());
  session::Recording r;
  r.label = label;
  r.kind = kind;
  r.start_host_ns = start_ns;
  r.stop_host_ns = stop_ns;
  r.start_wall_ns = Wall(start_ns);
  r.complete = true;
  r.stop_reason = "duration";
  r.liberty_bytes = static_cast<int64_t>(tr.text.size());
  r.files = {"liberty/" + label + ".txt", "liberty/" + label + ".idx"};
  if (kinect_offered > 0) {
    r.files.push_back("kinect/" + label + "/frames.csv");
    r.kinect_frames_offered = kinect_offered;
    r.kinect_frames_written = static_cast<int64_t>(rows.size());
    r.kinect_frames_dropped = kinect_offered - static_cast<int64_t>(rows.size());
  }
  std::vector<int> sorted = stations;
  std::sort(sorted.begin(), sorted.end());
  if (!session_.liberty->stations.size()) session_.liberty->stations = sorted;
  if (sorted != session_.liberty->stations) r.stations = sorted;
  session_.recordings.push_back(r);
  return WriteGt("recordings/" + label + "/tracker_frames.csv", TrackerFramesCsv(tr));
}

std::string Simulator::TrackerFramesCsv(const TrackerOut& tr) {
  std::string s = "frame,timestamp_ms,sample_host_ns\n";
  for (const auto& f : tr.frames)
    s += std::to_string(f.frame_count) + "," + std::to_string(f.timestamp_ms) + "," + std::to_string(f.sample_host_ns) + "\n";
  return s;
}

std::string Simulator::StaticSensorsCsv(const std::map<int, Rigid3>& truth) {
  std::string s = "station,x,y,z,qw,qx,qy,qz,distorted_x,distorted_y,distorted_z,distorted_qw,distorted_qx,distorted_qy,distorted_qz\n";
  for (const auto& [st, p] : truth) s += std::to_string(st) + "," + PoseCsv(p) + "," + PoseCsv(field_.Distort(p)) + "\n";
  return s;
}

Status Simulator::FieldCalibration(int64_t* t) {
  const auto& fc = scene_.field_calibration;
  json cells = json::array();
  for (int row = 0; row < fc.grid_size; ++row)
    for (int col = 0; col < fc.grid_size; ++col) {
      std::string label = FieldCalibrationLabel(scene_, row, col);
      const PolePlacement pole = TruePolePlacement(scene_, row, col);  // yaw, true base (placement error)
      const Vec3& base = pole.base;
      std::map<int, Rigid3> truth;
      for (size_t i = 0; i < fc.stations.size(); ++i)
        truth[fc.stations[i]] = TxFromWorld() * PoleWorldFromSensor(scene_, pole, i);
      CLOSECAP_ASSIGN_OR_RETURN(TrackerOut tr, SimulateTracker(label, *t, fc.duration_s, fc.stations, [&](int64_t, size_t) { return truth; }));
      CLOSECAP_RETURN_IF_ERROR(WriteRecording(session::RecordingKind::kFieldCalibration, label, *t, fc.stations, tr, 0, {}, tr.stop_host_ns));
      CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + label + "/sensors_static.csv", StaticSensorsCsv(truth)));
      json info = {{"kind", "field_calibration"}, {"cell", {row, col}},
                   {"base_sensor_world_m", {base.x(), base.y(), base.z()}},
                   {"base_sensor_transmitter_m", PoseJson(truth[fc.stations[0]])["position_m"]}};
      json cell = {{"label", label}, {"cell", {row, col}}, {"base_sensor_transmitter_m", info["base_sensor_transmitter_m"]}};
      if (scene_.HonestTruth()) {  // the drawn truth of this placement (world frame unless named)
        const Vec3 d = pole.base - pole.base_nominal;
        json extra = {{"base_sensor_world_nominal_m", {pole.base_nominal.x(), pole.base_nominal.y(), pole.base_nominal.z()}},
                      {"placement_offset_world_m", {d.x(), d.y()}}, {"placement_offset_m", d.norm()},
                      {"pole_yaw_deg", pole.yaw_deg}};
        json sensors = json::array();
        for (size_t i = 0; i < fc.stations.size(); ++i)
          sensors.push_back({{"station", fc.stations[i]}, {"world_from_sensor", PoseJson(PoleWorldFromSensor(scene_, pole, i))},
                             {"transmitter_from_sensor", PoseJson(truth[fc.stations[i]])}});
        extra["sensors"] = sensors;
        for (auto& [k, v] : extra.items()) info[k] = v, cell[k] = v;
        cell["base_sensor_world_m"] = info["base_sensor_world_m"];
        cell.erase("sensors");
      }
      CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + label + "/info.json", info.dump(2) + "\n"));
      cells.push_back(cell);
      *t = tr.stop_host_ns + static_cast<int64_t>(scene_.gap_s * 1e9);
    }
  Vec3 pole_dir_tx = TxFromWorld().rotation * Vec3::UnitZ();
  json j = {{"stations", fc.stations}, {"pole_spacing_m", fc.pole_spacing_m},
            {"pole_direction_transmitter", {pole_dir_tx.x(), pole_dir_tx.y(), pole_dir_tx.z()}},
            {"grid_spacing_m", fc.grid_spacing_m}, {"grid_size", fc.grid_size}, {"cells", cells},
            {"note", "cell (row, col) is at world (grid_origin.x + col * spacing, grid_origin.y + row * spacing)"}};
  if (scene_.HonestTruth()) {
    json mounts = json::array();
    for (int st : fc.stations) {
      const Quat m = PoleMountRotation(scene_, st);
      mounts.push_back({{"station", st}, {"pole_from_sensor_quaternion_wxyz", PoseJson(Rigid3(m, Vec3::Zero()))["quaternion_wxyz"]},
                        {"tilt_deg", Eigen::AngleAxisd(m).angle() * 180.0 / M_PI}});
    }
    j["mount_rotations"] = mounts;
    j["truth_note"] = "true world_from_sensor of pole sensor k at a placement = (Rz(pole_yaw_deg) * pole_from_sensor_k, "
                      "base_sensor_world_m + k * pole_spacing_m * z); the base is off its grid point "
                      "(base_sensor_world_nominal_m) by placement_offset_world_m; transmitter frame = the TRUE transmitter "
                      "(gt/scene.json world_from_transmitter)";
  }
  return WriteGt("field_calibration.json", j.dump(2) + "\n");
}

Status Simulator::Landmarks(int64_t* t) {
  const auto& lm = scene_.landmarks;
  if (lm.sensors.empty()) return Status::Ok();
  std::map<int, Rigid3> truth;
  std::vector<int> stations;
  json list = json::array();
  for (const auto& s : lm.sensors) {
    truth[s.station] = TxFromWorld() * Landmark(s).world_from_sensor;
    stations.push_back(s.station);
    list.push_back(LandmarkGt(s));
  }
  std::sort(stations.begin(), stations.end());
  CLOSECAP_ASSIGN_OR_RETURN(TrackerOut tr, SimulateTracker(lm.label, *t, lm.duration_s, stations, [&](int64_t, size_t) { return truth; }));
  CLOSECAP_RETURN_IF_ERROR(WriteRecording(session::RecordingKind::kLandmarks, lm.label, *t, stations, tr, 0, {}, tr.stop_host_ns));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + lm.label + "/sensors_static.csv", StaticSensorsCsv(truth)));
  json info = {{"kind", "landmarks"}, {"sensors", list},
               {"note", "each sensor lies on its marker corner with its axes along the marker's (x right, y up in the marker image, z out of the floor)"}};
  if (scene_.HonestTruth())
    info["note"] = "each sensor's centre lies height_m above its TRUE marker corner (corner_world_m), turned by turn_deg about "
                   "world z from the marker's axes (x right, y up in the marker image, z out of the floor); world_from_sensor "
                   "is the truth";
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + lm.label + "/info.json", info.dump(2) + "\n"));
  *t = tr.stop_host_ns + static_cast<int64_t>(scene_.gap_s * 1e9);
  return Status::Ok();
}

json Simulator::LandmarkGt(const LandmarkSensor& s) const {
  const int id = scene_.floor.markers[s.marker_index].id;
  const LandmarkTruth lt = Landmark(s);
  json j = {{"station", s.station}, {"name", "marker" + std::to_string(id) + "_corner" + std::to_string(s.corner)},
            {"marker_id", id}, {"corner", s.corner}, {"world_from_sensor", PoseJson(lt.world_from_sensor)}};
  if (scene_.HonestTruth()) {
    // Offset of the sensor centre from its true corner, in the true marker frame (x right, y up in the marker
    // image, z out of the floor) and in world; the sensor's turn about world z from the marker's axes.
    const Rigid3 wm = renderer_->WorldFromMarker(s.marker_index);
    const Vec3 off_w = lt.world_from_sensor.translation - lt.corner_world;
    const Vec3 off_m = wm.rotation.inverse() * off_w;
    j["corner_world_m"] = {lt.corner_world.x(), lt.corner_world.y(), lt.corner_world.z()};
    j["sensor_offset_marker_m"] = {off_m.x(), off_m.y(), off_m.z()};
    j["sensor_offset_world_m"] = {off_w.x(), off_w.y(), off_w.z()};
    j["height_m"] = lt.height_m;
    j["turn_deg"] = lt.turn_deg;
    j["marker_from_sensor"] = PoseJson(wm.Inverse() * lt.world_from_sensor);
  }
  return j;
}

Status Simulator::WorldScan(int64_t* t) {
  const auto& ws = scene_.world_scan;
  if (ws.views.empty()) return Status::Ok();
  // One view every half second: the operator holds the Kinect still; the recorder keeps one frame in 15.
  const int stride = static_cast<int>(std::lround(scene_.kinect.rate_hz / 2));
  const double duration = 0.5 * ws.views.size() + 0.2;
  int64_t offered = 0;
  auto shots = KinectSchedule(ws.label, *t, *t + static_cast<int64_t>(duration * 1e9), stride, &offered);
  shots.resize(std::min(shots.size(), ws.views.size()));
  std::vector<session::FrameRow> rows;
  CLOSECAP_RETURN_IF_ERROR(RenderShots(ws.label, shots,
      [&](const KinectShot&, size_t i) { return LookAt(ws.views[i].eye, ws.views[i].target); },
      [&](const KinectShot&) { return std::vector<RenderItem>{}; }, &rows));
  // The landmark sensors stay on their corners during the scan.
  std::map<int, Rigid3> truth;
  std::vector<int> stations;
  json list = json::array();
  for (const auto& s : scene_.landmarks.sensors) {
    truth[s.station] = TxFromWorld() * Landmark(s).world_from_sensor;
    stations.push_back(s.station);
    list.push_back(LandmarkGt(s));
  }
  if (stations.empty()) return InvalidArgument("world_scan needs landmarks.sensors (they stay on the corners)");
  std::sort(stations.begin(), stations.end());
  CLOSECAP_ASSIGN_OR_RETURN(TrackerOut tr, SimulateTracker(ws.label, *t, duration, stations, [&](int64_t, size_t) { return truth; }));
  int64_t stop = std::max(tr.stop_host_ns, rows.empty() ? 0 : rows.back().host_timestamp + 1000000);
  CLOSECAP_RETURN_IF_ERROR(WriteRecording(session::RecordingKind::kWorldScan, ws.label, *t, stations, tr, offered, rows, stop));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + ws.label + "/sensors_static.csv", StaticSensorsCsv(truth)));
  json ws_info = {{"kind", "world_scan"}, {"views", shots.size()}};
  if (scene_.HonestTruth()) ws_info["landmark_sensors"] = list;  // they stay on their corners
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + ws.label + "/info.json", ws_info.dump(2) + "\n"));
  *t = stop + static_cast<int64_t>(scene_.gap_s * 1e9);
  return Status::Ok();
}

// The operator holds the Kinect over a ChArUco board lying on the floor, one
// view every half second (the recorder keeps one frame in 15); the LIBERTY is
// off (no liberty/ files).
Status Simulator::CameraCalibration(int64_t* t) {
  const auto& cc = scene_.camera_calibration;
  if (cc.frames <= 0) return Status::Ok();
  CLOSECAP_ASSIGN_OR_RETURN(auto board_renderer, KinectRenderer::Create(scene_.kinect, TrueFloor(scene_), kinect_truth_, &cc));
  const Rigid3 world_from_board = board_renderer->WorldFromBoard();
  const std::vector<Rigid3> views = CalibrationViews(cc, scene_.kinect, world_from_board, scene_.seed);
  const int stride = static_cast<int>(std::lround(scene_.kinect.rate_hz / 2));
  const double duration = 0.5 * cc.frames + 0.2;
  int64_t offered = 0;
  auto shots = KinectSchedule(cc.label, *t, *t + static_cast<int64_t>(duration * 1e9), stride, &offered);
  shots.resize(std::min(shots.size(), views.size()));
  std::vector<session::FrameRow> rows;
  std::swap(renderer_, board_renderer);  // RenderShots renders with renderer_
  Status st = RenderShots(cc.label, shots, [&](const KinectShot&, size_t i) { return views[i]; },
                          [&](const KinectShot&) { return std::vector<RenderItem>{}; }, &rows);
  std::swap(renderer_, board_renderer);
  CLOSECAP_RETURN_IF_ERROR(st);
  CLOSECAP_RETURN_IF_ERROR(session::CheckLabel(cc.label));
  session::Recording r;
  r.label = cc.label;
  r.kind = session::RecordingKind::kCameraCalibration;
  r.start_host_ns = *t;
  r.stop_host_ns = std::max(*t + static_cast<int64_t>(duration * 1e9), rows.empty() ? 0 : rows.back().host_timestamp + 1000000);
  r.start_wall_ns = Wall(*t);
  r.complete = true;
  r.stop_reason = "duration";
  r.files = {"kinect/" + cc.label + "/frames.csv"};
  r.kinect_frames_offered = offered;
  r.kinect_frames_written = static_cast<int64_t>(rows.size());
  r.kinect_frames_dropped = offered - static_cast<int64_t>(rows.size());
  session_.recordings.push_back(r);
  json info = {{"kind", "camera_calibration"}, {"views", shots.size()},
               {"board", {{"squares_x", cc.squares_x}, {"squares_y", cc.squares_y}, {"square_length_m", cc.square_length_m},
                          {"marker_length_m", cc.marker_length_m}, {"dictionary", cc.dictionary}}},
               {"world_from_board", PoseJson(world_from_board)},
               {"note", "board frame of cv::aruco::CharucoBoard (objPoints); the board lies face up on the floor; "
                        "camera poses in camera.csv; true optics in gt/scene.json kinect"}};
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + cc.label + "/info.json", info.dump(2) + "\n"));
  *t = r.stop_host_ns + static_cast<int64_t>(scene_.gap_s * 1e9);
  return Status::Ok();
}

Status Simulator::ObjectScan(const ObjectScanOptions& s, int64_t* t) {
  const ObjectOptions& o = *scene_.FindObject(s.object);
  const Mesh& mesh = meshes_.at(o.id);
  const Rigid3 world_from_object = RestPose(mesh, scene_.floor.center_m.z(), s.rest_xy_yaw);
  const Rigid3 object_from_marker = ObjectFromMarkerFor(scene_, o, s.label);
  const int stride = std::max(1, static_cast<int>(std::lround(scene_.kinect.rate_hz / s.view_rate_hz)));
  const double duration = s.views / s.view_rate_hz + 0.3;
  int64_t offered = 0;
  auto shots = KinectSchedule(s.label, *t, *t + static_cast<int64_t>(duration * 1e9), stride, &offered);
  shots.resize(std::min<size_t>(shots.size(), s.views));
  double zmax = -1e9;
  for (const auto& v : mesh.vertices) zmax = std::max(zmax, (world_from_object * v).z());
  const Vec3 target(world_from_object.translation.x(), world_from_object.translation.y(),
                    0.5 * (scene_.floor.center_m.z() + zmax));
  std::vector<session::FrameRow> rows;
  CLOSECAP_RETURN_IF_ERROR(RenderShots(s.label, shots,
      [&](const KinectShot&, size_t i) {
        const int circle = s.views - s.top_views;
        if (static_cast<int>(i) >= circle) {  // replaces the circle's last views (top_views; off by default)
          const int k = static_cast<int>(i) - circle;
          const double a = s.top_azimuth_deg * M_PI / 180.0 + 2.0 * M_PI * k / s.top_views;
          const double el = s.top_elevation_deg * M_PI / 180.0;
          Vec3 eye = target + s.top_distance_m * Vec3(std::cos(el) * std::cos(a), std::cos(el) * std::sin(a), std::sin(el));
          return LookAt(eye, target);
        }
        double a = 2.0 * M_PI * i / s.views;  // the circle's other views stay where they were without top views
        double h = s.height_m * (1.0 + 0.15 * std::sin(3.0 * a));  // the operator's hand is not steady
        Vec3 eye = target + Vec3(s.radius_m * std::cos(a), s.radius_m * std::sin(a), h);
        return LookAt(eye, target);
      },
      [&](const KinectShot&) { return std::vector<RenderItem>{{&mesh, world_from_object}}; }, &rows));
  std::map<int, Rigid3> truth = {{o.station, TxFromWorld() * world_from_object * object_from_marker}};
  CLOSECAP_ASSIGN_OR_RETURN(TrackerOut tr, SimulateTracker(s.label, *t, duration, {o.station}, [&](int64_t, size_t) { return truth; }));
  int64_t stop = std::max(tr.stop_host_ns, rows.empty() ? 0 : rows.back().host_timestamp + 1000000);
  CLOSECAP_RETURN_IF_ERROR(WriteRecording(session::RecordingKind::kObjectScan, s.label, *t, {o.station}, tr, offered, rows, stop));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + s.label + "/sensors_static.csv", StaticSensorsCsv(truth)));
  json info = {{"kind", "object_scan"}, {"object", o.id}, {"station", o.station},
               {"world_from_object", PoseJson(world_from_object)}, {"object_from_marker", PoseJson(object_from_marker)}};
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + s.label + "/info.json", info.dump(2) + "\n"));
  *t = stop + static_cast<int64_t>(scene_.gap_s * 1e9);
  return Status::Ok();
}

Status Simulator::Take(const TakeOptions& take, int64_t* t) {
  std::map<std::string, Rigid3> ofm;
  std::vector<int> stations;
  for (const auto& [st, role] : scene_.actor.rig) stations.push_back(st);
  for (const auto& to : take.objects) {
    const ObjectOptions& o = *scene_.FindObject(to.id);
    ofm[to.id] = ObjectFromMarkerFor(scene_, o, take.id);
    stations.push_back(o.station);
  }
  std::sort(stations.begin(), stations.end());
  CLOSECAP_ASSIGN_OR_RETURN(TakeMotion motion, TakeMotion::Create(scene_, take, meshes_, ofm));
  const int64_t t0 = *t;
  auto at = [&](int64_t host_ns) { return motion.At((host_ns - t0) * 1e-9); };

  std::string sensors = "frame,station,x,y,z,qw,qx,qy,qz\n", objects = "frame,object,x,y,z,qw,qx,qy,qz\n";
  std::vector<std::map<std::string, double>> joint_rows;
  CLOSECAP_ASSIGN_OR_RETURN(TrackerOut tr, SimulateTracker(take.id, t0, take.duration_s, stations, [&](int64_t host_ns, size_t) {
    MotionSample m = at(host_ns);
    std::map<int, Rigid3> truth;
    for (int st : stations) truth[st] = TxFromWorld() * m.world_from_sensor.at(st);
    return truth;
  }));
  for (const auto& f : tr.frames) {
    MotionSample m = at(f.sample_host_ns);
    std::string fc = std::to_string(f.frame_count);
    for (int st : stations) sensors += fc + "," + std::to_string(st) + "," + PoseCsv(TxFromWorld() * m.world_from_sensor.at(st), true) + "\n";
    for (const auto& [id, p] : m.world_from_object) objects += fc + "," + id + "," + PoseCsv(p, true) + "\n";
    if (m.has_root) {  // root pose as joint columns, so FK needs nothing else
      Quat q = m.world_from_root.rotation.normalized();
      if (q.w() < 0) q.coeffs() *= -1;
      const Vec3& t = m.world_from_root.translation;
      m.joints["root_x"] = t.x(), m.joints["root_y"] = t.y(), m.joints["root_z"] = t.z();
      m.joints["root_qw"] = q.w(), m.joints["root_qx"] = q.x(), m.joints["root_qy"] = q.y(), m.joints["root_qz"] = q.z();
    }
    joint_rows.push_back(std::move(m.joints));
  }
  // Joint angles: only the (joint, axis) columns that move; absent columns are 0 all take.
  // The root pose columns are always written (a root facing +y has qw = qx = 0 all take).
  std::vector<std::string> cols;
  if (!joint_rows.empty())
    for (const auto& [name, v0] : joint_rows[0]) {
      bool moves = name.rfind("root_", 0) == 0;
      for (const auto& r : joint_rows) moves |= std::abs(r.at(name)) > 1e-7;
      if (moves) cols.push_back(name);
    }
  std::string joints = "frame";
  for (const auto& c : cols) joints += "," + c;
  joints += "\n";
  for (size_t i = 0; i < joint_rows.size(); ++i) {
    joints += std::to_string(tr.frames[i].frame_count);
    for (const auto& c : cols) joints += "," + Fmt(c.rfind("root_", 0) == 0 ? "%.6f" : "%.4f", joint_rows[i].at(c));
    joints += "\n";
  }
  int64_t offered = 0;
  std::vector<session::FrameRow> rows;
  // The actor is rendered as item 0 of every take frame (its pixels are counted).
  std::vector<int> actor_pixels;
  std::vector<double> penetration;
  ActorMeshOptions amo;
  amo.full_body = motion.FullBody();
  if (take.kinect_s > 0) {
    const int64_t k0 = t0 + static_cast<int64_t>(take.kinect_start_s * 1e9);
    auto shots = KinectSchedule(take.id, k0, k0 + static_cast<int64_t>(take.kinect_s * 1e9), 1, &offered);
    penetration.assign(shots.size(), 0.0);
    std::map<int64_t, size_t> shot_of;
    for (size_t i = 0; i < shots.size(); ++i) shot_of[shots[i].index] = i;
    const Rigid3 cam = LookAt(take.camera.eye, take.camera.target);
    CLOSECAP_RETURN_IF_ERROR(RenderShots(take.id, shots, [&](const KinectShot&, size_t) { return cam; },
        [&](const KinectShot& s) {
          MotionSample m = at(s.exposure_ns);
          std::vector<RenderItem> items;
          if (const skeleton::Skeleton* sk = motion.ActorSkeleton()) {
            ActorMeshReport rep;
            auto body = std::make_shared<const Mesh>(BuildActorMesh(*sk, m.world_from_joint, motion.Obstacles(m), amo, &rep));
            penetration[shot_of.at(s.index)] = rep.max_penetration_m;
            items.push_back({body.get(), Rigid3(), body});
          }
          for (const auto& [id, p] : m.world_from_object) items.push_back({&meshes_.at(id), p});
          return items;
        }, &rows, motion.HasActor() ? &actor_pixels : nullptr));
  }
  CLOSECAP_RETURN_IF_ERROR(WriteRecording(session::RecordingKind::kTake, take.id, t0, stations, tr, offered, rows, tr.stop_host_ns));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + take.id + "/sensors.csv", sensors));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + take.id + "/objects.csv", objects));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + take.id + "/joints.csv", joints));
  json ofm_json = json::object();
  for (const auto& [id, p] : ofm) ofm_json[id] = PoseJson(p);
  json rig = json::object();
  for (const auto& [st, role] : scene_.actor.rig) rig[std::to_string(st)] = role;
  json info = {{"kind", "take"}, {"duration_s", take.duration_s}, {"kinect_s", take.kinect_s}, {"action", take.action},
               {"objects", ofm_json.size()}, {"object_from_marker", ofm_json}, {"rig", rig},
               {"motion", motion.Kind()}, {"camera_world_from_camera", PoseJson(LookAt(take.camera.eye, take.camera.target))},
               {"kinect_start_s", take.kinect_start_s}, {"two_hand", take.two_hand}};
  if (scene_.HonestTruth()) {  // how the objects rest, and whose sensor was re-attached before or at this take
    json faces = json::object(), reattached = json::array();
    for (const auto& to : take.objects) {
      faces[to.id] = to.rest_face;
      const ObjectOptions& o = *scene_.FindObject(to.id);
      if (!o.reattach_before_take.empty() && (MountFor(scene_, o, take.id).translation - o.object_from_marker.translation).norm() > 1e-9)
        reattached.push_back(to.id);
    }
    info["rest_face"] = faces;
    info["reattached_objects"] = reattached;
  }
  if (motion.HasActor()) {
    json grasps = json::array();
    for (const auto& g : motion.Grasps()) {
      json phases = json::array(), contacts = json::array();
      for (const auto& [name, t] : g.phases) phases.push_back({{"phase", name}, {"start_s", t}});
      for (const auto& c : g.contacts)
        contacts.push_back({{"tip", c.tip}, {"closure", c.closure}, {"signed_distance_m", c.signed_distance_m}, {"touching", c.touching}});
      grasps.push_back({{"hand", g.hand}, {"object", g.object}, {"phases", phases}, {"contacts", contacts},
                        {"manipulation_scale", g.manipulation_scale}});
    }
    info["grasps"] = grasps;
    info["actor_rendered"] = !actor_pixels.empty();
    info["actor_pixels"] = actor_pixels;
    double worst = 0;
    for (double p : penetration) worst = std::max(worst, p);
    info["actor_max_penetration_m"] = worst;
  }
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + take.id + "/info.json", info.dump(2) + "\n"));
  *t = tr.stop_host_ns + static_cast<int64_t>(scene_.gap_s * 1e9);
  return Status::Ok();
}

Status Simulator::ActorCalibration(int64_t* t) {
  const ActorCalibrationOptions& ac = scene_.actor_calibration;
  CLOSECAP_ASSIGN_OR_RETURN(TrueActor actor, LoadTrueActor(scene_));
  const bool full_body = scene_.actor.kind == "full_body";
  // Where the actor stands for the takes (facing -x, beyond the table centre), hands held over the table
  // near the field-calibration grid, where the field is calibrated.
  const Vec3 c = scene_.floor.center_m;
  const Rigid3 root = skeleton::StandingRootPose(actor.skeleton, Vec3(c.x() + 0.32, c.y(), c.z() - kTableHeightM),
                                                 -Vec3::UnitX(), Vec3::UnitZ());
  const Vec3 hands_at(c.x() - 0.02, c.y(), c.z() + 0.18);
  auto rom = RomMotion::Create(actor.skeleton, root, hands_at, -Vec3::UnitX(), ac.duration_s, full_body);
  if (!rom.ok()) return rom.status().WithContext("recording " + ac.label);
  std::vector<int> stations;
  for (const auto& s : actor.marker_set.sensors) stations.push_back(s.station);
  std::sort(stations.begin(), stations.end());
  const int64_t t0 = *t;
  auto sensors_at = [&](int64_t host_ns, skeleton::JointAngles* angles) {
    *angles = rom->At((host_ns - t0) * 1e-9);
    const auto fk = skeleton::ForwardKinematics(actor.skeleton, rom->world_from_root(), *angles);
    const auto poses = skeleton::SensorPoses(actor.marker_set, fk);
    std::map<int, Rigid3> world;
    for (size_t k = 0; k < poses.size(); ++k) world[actor.marker_set.sensors[k].station] = poses[k];
    return world;
  };
  CLOSECAP_ASSIGN_OR_RETURN(TrackerOut tr, SimulateTracker(ac.label, t0, ac.duration_s, stations, [&](int64_t host_ns, size_t) {
    skeleton::JointAngles q;
    std::map<int, Rigid3> truth;
    for (const auto& [st, p] : sensors_at(host_ns, &q)) truth[st] = TxFromWorld() * p;
    return truth;
  }));
  // Truth at every 8th tracker frame (30 Hz: the session budget; the motion is smooth): joints.csv in the take
  // format (the (joint, axis) columns that move, then the root columns) and sensors.csv (as a take's). What the
  // calibration is scored on is the true actor (gt/skeleton.yaml, gt/marker_set.yaml).
  const auto& sk = actor.skeleton;
  std::vector<skeleton::JointAngles> rows;
  std::vector<uint64_t> row_frames;
  std::string sensors = "frame,station,x,y,z,qw,qx,qy,qz\n";  // true transmitter frame, like a take's
  for (size_t i = 0; i < tr.frames.size(); i += 8) {
    skeleton::JointAngles q;
    const std::string fc = std::to_string(tr.frames[i].frame_count);
    for (const auto& [st, p] : sensors_at(tr.frames[i].sample_host_ns, &q))
      sensors += fc + "," + std::to_string(st) + "," + PoseCsv(TxFromWorld() * p, true) + "\n";
    rows.push_back(q);
    row_frames.push_back(tr.frames[i].frame_count);
  }
  std::vector<std::pair<int, int>> cols;
  std::string joints = "frame";
  for (size_t j = 0; j < sk.joints.size(); ++j)
    for (int a = 0; a < 3; ++a) {
      bool moves = false;
      for (const auto& q : rows) moves |= std::abs(q[j][a]) > 1e-7;
      if (!sk.joints[j].IsFree(a) || !moves) continue;
      cols.push_back({static_cast<int>(j), a});
      joints += "," + sk.joints[j].name + "_" + "xyz"[a];
    }
  joints += ",root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n";
  Quat rq = rom->world_from_root().rotation.normalized();
  if (rq.w() < 0) rq.coeffs() *= -1;
  const Vec3& rt = rom->world_from_root().translation;
  const std::string root_cols = "," + Fmt("%.6f", rt.x()) + "," + Fmt("%.6f", rt.y()) + "," + Fmt("%.6f", rt.z()) + "," +
                                Fmt("%.6f", rq.w()) + "," + Fmt("%.6f", rq.x()) + "," + Fmt("%.6f", rq.y()) + "," +
                                Fmt("%.6f", rq.z());
  for (size_t i = 0; i < rows.size(); ++i) {
    joints += std::to_string(row_frames[i]);
    for (const auto& [j, a] : cols) joints += "," + Fmt("%.4f", rows[i][j][a]);
    joints += root_cols + "\n";
  }
  CLOSECAP_RETURN_IF_ERROR(WriteRecording(session::RecordingKind::kActorCalibration, ac.label, t0, stations, tr, 0, {}, tr.stop_host_ns));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + ac.label + "/joints.csv", joints));
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + ac.label + "/sensors.csv", sensors));
  json phases = json::array();
  for (const auto& [name, start] : rom->phases()) phases.push_back({{"phase", name}, {"start_s", start}});
  json info = {{"kind", "actor_calibration"}, {"duration_s", ac.duration_s}, {"full_body", full_body}, {"phases", phases}};
  CLOSECAP_RETURN_IF_ERROR(WriteGt("recordings/" + ac.label + "/info.json", info.dump(2) + "\n"));
  *t = tr.stop_host_ns + static_cast<int64_t>(scene_.gap_s * 1e9);
  return Status::Ok();
}

Status Simulator::SceneGt() {
  json markers = json::array();
  for (size_t i = 0; i < scene_.floor.markers.size(); ++i) {
    json corners = json::array();
    for (const auto& c : renderer_->MarkerCorners(static_cast<int>(i))) corners.push_back({c.x(), c.y(), c.z()});
    markers.push_back({{"id", scene_.floor.markers[i].id}, {"world_from_marker", PoseJson(renderer_->WorldFromMarker(static_cast<int>(i)))},
                       {"corners_world_m", corners}});
    if (scene_.HonestTruth()) {  // world_from_marker / corners_world_m are the TRUE (printed and laid) markers
      json nominal = json::array();
      for (const auto& c : NominalMarkerCorners(scene_, static_cast<int>(i))) nominal.push_back({c.x(), c.y(), c.z()});
      const MarkerPlacement& m = scene_.floor.markers[i];
      markers.back()["corners_nominal_m"] = nominal;
      markers.back()["world_from_marker_nominal"] =
          PoseJson(Rigid3(Quat(Eigen::AngleAxisd(m.yaw_deg * M_PI / 180.0, Vec3::UnitZ())),
                          Vec3(m.center_m.x(), m.center_m.y(), scene_.floor.center_m.z())));
    }
  }
  json objects = json::array();
  for (const auto& o : scene_.objects) {
    const char* kinds[] = {"bottle", "cup", "pen", "box"};
    objects.push_back({{"id", o.id}, {"kind", kinds[static_cast<int>(o.kind)]}, {"station", o.station},
                       {"mesh", "objects/" + o.id + ".ply"}, {"size_m", o.size_m},
                       {"object_from_marker_nominal", PoseJson(o.object_from_marker)}});
    if (!o.reattach_before_take.empty())  // the sensor is stuck back elsewhere before that take (before slips)
      objects.back()["reattach"] = {{"before_take", o.reattach_before_take},
                                    {"object_from_marker", PoseJson(ReattachedObjectFromMarker(scene_, o))}};
    CLOSECAP_RETURN_IF_ERROR(WriteGt("objects/" + o.id + ".ply", FormatPly(meshes_.at(o.id))));
  }
  const auto& k = scene_.kinect;
  json j = {{"format", "closecap-synth-gt 1"}, {"session", scene_.session_id}, {"seed", scene_.seed},
            {"world", "z up; the floor is the plane z = floor.center_m.z"},
            {"world_from_transmitter", PoseJson(world_from_transmitter_)},  // TRUE (survey error applied)
            {"floor", {{"center_m", {scene_.floor.center_m.x(), scene_.floor.center_m.y(), scene_.floor.center_m.z()}},
                       {"size_m", scene_.floor.size_m}, {"dictionary", scene_.floor.dictionary},
                       {"marker_size_m", scene_.floor.marker_size_m}}},
            {"markers", markers}, {"objects", objects},
            {"kinect", KinectGtJson(k, kinect_truth_, kinect_clock0_us_)},
            {"liberty", {{"clock_ppm", scene_.liberty.clock_ppm}, {"latency_s", scene_.liberty.latency_s},
                         {"position_rms_m", scene_.liberty.position_rms_m}, {"orientation_rms_deg", scene_.liberty.orientation_rms_deg}}},
            {"actor", {{"kind", scene_.actor.kind}, {"height_m", scene_.actor.height_m}, {"world_from_pelvis_rest", PoseJson(ActorPelvis(scene_))}}}};
  std::optional<TrueActor> actor;
  if (!scene_.actor.skeleton.empty()) {
    CLOSECAP_ASSIGN_OR_RETURN(actor, LoadTrueActor(scene_));
  }
  if (scene_.HonestTruth()) {
    j["world_from_transmitter_nominal"] = PoseJson(scene_.world_from_transmitter);
    const Rigid3 e = world_from_transmitter_ * scene_.world_from_transmitter.Inverse();
    j["transmitter_survey_error"] = {{"position_m", (world_from_transmitter_.translation - scene_.world_from_transmitter.translation).norm()},
                                     {"rotation_deg", Eigen::AngleAxisd(e.rotation).angle() * 180.0 / M_PI}};
    if (actor && scene_.actor.morphology.Enabled()) {
      json sensors = json::array();
      for (const auto& c : actor->sensor_changes)
        sensors.push_back({{"station", c.station}, {"offset_segment_m", {c.offset_m.x(), c.offset_m.y(), c.offset_m.z()}},
                           {"offset_m", c.offset_m.norm()}, {"rotation_deg", c.rotation_deg}});
      j["actor"]["morphology"] = {{"bone_scale", actor->bone_scale}, {"sensors", sensors},
                                  {"note", "gt/skeleton.yaml and gt/marker_set.yaml are the TRUE actor; the configs keep the nominal files"}};
    }
  }
  CLOSECAP_RETURN_IF_ERROR(WriteGt("scene.json", j.dump(2) + "\n"));
  // The actor's dimensions and sensor placements: the TRUE actor (the nominal files verbatim without actor.morphology).
  if (actor) {
    CLOSECAP_RETURN_IF_ERROR(WriteGt("skeleton.yaml", actor->skeleton_yaml));
    CLOSECAP_RETURN_IF_ERROR(WriteGt("marker_set.yaml", actor->marker_set_yaml));
  }
  for (const auto& [key, name] : {std::pair<std::string, std::string>{scene_.actor.skeleton, "skeleton.yaml"},
                                  {scene_.actor.marker_set, "marker_set.yaml"}}) {
    if (key.empty() || actor) continue;
    fs::path p = fs::path(key).is_absolute() ? fs::path(key) : scene_.file.parent_path() / key;
    CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(p));
    CLOSECAP_RETURN_IF_ERROR(WriteGt(name, text));
  }
  // The distortion field on a grid over the work volume (world, 0.15 m).
  std::string csv = "world_x,world_y,world_z,x,y,z,dx,dy,dz,rx,ry,rz,position_error_mm,rotation_error_deg\n";
  const Vec3 c = scene_.floor.center_m;
  for (int ix = 0; ix <= 10; ++ix)
    for (int iy = 0; iy <= 10; ++iy)
      for (int iz = 0; iz <= 7; ++iz) {
        Vec3 w(c.x() - 0.6 + 0.15 * ix, c.y() - 0.75 + 0.15 * iy, c.z() + 0.15 * iz);
        Vec3 p = TxFromWorld() * w;
        Vec3 e = field_.PositionError(p), r = field_.RotationError(p);
        char b[320];
        std::snprintf(b, sizeof(b), "%.3f,%.3f,%.3f,%.6f,%.6f,%.6f,%.7f,%.7f,%.7f,%.7f,%.7f,%.7f,%.3f,%.4f\n", w.x(), w.y(), w.z(),
                      p.x(), p.y(), p.z(), e.x(), e.y(), e.z(), r.x(), r.y(), r.z(), e.norm() * 1e3, r.norm() * 180.0 / M_PI);
        csv += b;
      }
  return WriteGt("distortion_grid.csv", csv);
}

Status Simulator::Run(GenerateReport* report) {
  kinect_truth_ = DrawKinectTruth(scene_.kinect, scene_.seed);
  // The renderer (and so the landmarks and gt) get the TRUE markers (floor.layout_error_m).
  CLOSECAP_ASSIGN_OR_RETURN(renderer_, KinectRenderer::Create(scene_.kinect, TrueFloor(scene_), kinect_truth_));
  for (const auto& o : scene_.objects) meshes_[o.id] = MakeObjectMesh(o);
  format_.items = {2, 7, 8, 9, 1};
  format_.units = liberty::Units::kCentimetres;
  format_.header = liberty::HeaderStyle::kFiveByte;
  CLOSECAP_RETURN_IF_ERROR(format_.Check());
  Rng clock_rng(scene_.seed, "kinect_clock0");
  kinect_clock0_us_ = static_cast<int64_t>(clock_rng.Uniform(5e6, 50e6));

  session_.id = scene_.session_id;
  {
    time_t secs = static_cast<time_t>(scene_.wall_start_ns / 1000000000);
    std::tm tm{};
    gmtime_r(&secs, &tm);
    char b[32];
    std::strftime(b, sizeof(b), "%Y-%m-%dT%H:%M:%SZ", &tm);
    session_.date = b;
  }
  session_.notes = "synthetic session written by closecap-synth from " + scene_.file.filename().string() +
                   " (seed " + std::to_string(scene_.seed) + "); ground truth in gt/";
  session::LibertyDevice ld;
  ld.port = "/dev/ttyUSB0";
  ld.identification = scene_.liberty.identification;
  ld.commands = {"F0", "U1", scene_.liberty.rate_hz == 240.0 ? "R4" : "R3", "O*,2,7,8,9,1", "H*,1,0,0", "Q0", "C"};
  ld.units = "cm";
  ld.items = {2, 7, 8, 9, 1};
  ld.rate_hz = scene_.liberty.rate_hz;
  ld.hemisphere = {1, 0, 0};
  session_.liberty = ld;
  session::KinectDevice kd;
  kd.source = "synthetic";
  kd.serial = "closecap-synth";
  kd.color_width = kd.depth_width = scene_.kinect.width;
  kd.color_height = kd.depth_height = scene_.kinect.height;
  kd.fps = scene_.kinect.rate_hz;
  session_.kinect = kd;

  session::KinectIntrinsics ki;
  ki.fx = scene_.kinect.fx;
  ki.fy = scene_.kinect.fy;
  ki.cx = scene_.kinect.cx;
  ki.cy = scene_.kinect.cy;
  ki.width = scene_.kinect.width;
  ki.height = scene_.kinect.height;
  CLOSECAP_RETURN_IF_ERROR(session::WriteIntrinsicsYaml(session::IntrinsicsPath(out_), ki));

  int64_t t = scene_.host_start_ns;
  CLOSECAP_RETURN_IF_ERROR(CameraCalibration(&t));
  CLOSECAP_RETURN_IF_ERROR(FieldCalibration(&t));
  CLOSECAP_RETURN_IF_ERROR(Landmarks(&t));
  CLOSECAP_RETURN_IF_ERROR(WorldScan(&t));
  for (const auto& s : scene_.object_scans) CLOSECAP_RETURN_IF_ERROR(ObjectScan(s, &t));
  for (const auto& tk : scene_.takes) CLOSECAP_RETURN_IF_ERROR(Take(tk, &t));
  // After the takes, so adding it leaves every earlier recording's times and bytes as they were.
  if (scene_.actor_calibration.duration_s > 0) CLOSECAP_RETURN_IF_ERROR(ActorCalibration(&t));
  CLOSECAP_RETURN_IF_ERROR(SceneGt());
  CLOSECAP_RETURN_IF_ERROR(session::WriteSessionYaml(session::SessionYamlPath(out_), session_));

  report->recordings = static_cast<int>(session_.recordings.size());
  report->kinect_frames = kinect_frames_;
  report->liberty_bytes = liberty_bytes_;
  report->gt_bytes = gt_bytes_;
  int64_t total = 0;
  for (const auto& e : fs::recursive_directory_iterator(out_))
    if (e.is_regular_file()) total += static_cast<int64_t>(e.file_size());
  report->total_bytes = total;
  return Status::Ok();
}

}  // namespace

Result<GenerateReport> GenerateSession(const Scene& scene, const fs::path& out_dir, const GenerateOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  CLOSECAP_RETURN_IF_ERROR(scene.Check());
  std::error_code ec;
  const bool replace = fs::exists(out_dir);
  if (replace) {
    if (!fs::is_directory(out_dir)) return InvalidArgument(out_dir.string() + ": exists and is not a folder");
    if (!fs::is_empty(out_dir)) {
      if (!options.force)
        return FailedPrecondition(out_dir.string() + ": folder is not empty (use --force to replace a session folder)");
      if (!fs::exists(out_dir / "session.yaml"))
        return FailedPrecondition(out_dir.string() + ": refusing to replace a folder that holds no session.yaml");
    }
  }
  // The session is written into a sibling folder and renamed into place once complete: a failed or killed
  // generation leaves the old session (or nothing), never a half-written folder without session.yaml.
  const fs::path target = out_dir.filename().empty() ? out_dir.parent_path() : out_dir;  // "s01/" -> "s01"
  const fs::path partial = target.parent_path() / (target.filename().string() + ".partial");
  fs::remove_all(partial, ec);  // a killed earlier generation's
  if (ec) return IoError(partial.string() + ": cannot remove: " + ec.message());
  fs::create_directories(partial, ec);
  if (ec) return IoError(partial.string() + ": cannot create: " + ec.message());
  std::unique_ptr<tbb::global_control> limit;
  if (options.threads > 0)
    limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, options.threads);
  GenerateReport report;
  {
    Simulator sim(scene, partial, options);
    Status st = sim.Run(&report);
    if (!st.ok()) {
      fs::remove_all(partial, ec);
      return st.WithContext("closecap-synth " + scene.file.string() + " -> " + out_dir.string());
    }
  }
  if (replace) {
    fs::remove_all(out_dir, ec);
    if (ec) return IoError(out_dir.string() + ": cannot remove: " + ec.message());
  }
  fs::rename(partial, target, ec);
  if (ec) return IoError(partial.string() + " -> " + target.string() + ": cannot rename: " + ec.message());
  return report;
}

}  // namespace closecap::synth
