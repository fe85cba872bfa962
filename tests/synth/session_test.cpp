// A small generated session, checked as the pipeline will read it: session
// files parse with closecap_session; the LIBERTY bytes parse with the liberty
// parser and reproduce the distorted truth within printed precision + noise
// (and differ from the undistorted truth by the distortion); host times of
// tracker records and Kinect frames follow the latency model; two runs with
// different thread counts give the same bytes.
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/hash.h"
#include "pipeline/liberty/liberty_parser.h"
#include "pipeline/session/session.h"
#include "tools/synth/distortion.h"
#include "tools/synth/synth.h"

namespace closecap::synth {
namespace {

namespace fs = std::filesystem;

const char* kScene = R"(
seed: 7
session_id: tiny
floor:
  markers:
    - {id: 0, center_m: [0.22, -0.28, 0.0]}
    - {id: 1, center_m: [0.78, -0.28, 0.0], yaw_deg: 30}
    - {id: 2, center_m: [0.78, 0.28, 0.0], yaw_deg: 90}
    - {id: 3, center_m: [0.22, 0.28, 0.0]}
transmitter: {position_m: [-0.15, 0.0, 0.05], rotation_zyx_deg: [0, 0, 180]}
liberty: {stations: [1, 2, 3, 4, 5, 6]}
objects:
  - {id: cup, kind: cup, size_m: [0.04, 0.09, 0.004], station: 6,
     object_from_marker: {position_m: [0.0, -0.044, 0.045]}}
actor:
  rig: {1: right_wrist, 2: right_thumb_tip, 3: right_index_tip, 4: left_wrist}
field_calibration: {stations: [1, 2, 3, 4, 5], grid_size: 2, duration_s: 0.2}
landmarks:
  duration_s: 0.3
  sensors: [{station: 1, marker: 0, corner: 0}, {station: 2, marker: 2, corner: 3}]
world_scan:
  views: [{eye_m: [-0.2, -0.5, 0.9], target_m: [0.5, 0.0, 0.0]}]
object_scans:
  - {object: cup, views: 3}
takes:
  - id: t01
    duration_s: 2.0
    kinect_s: 0.2
    camera: {eye_m: [-0.3, 0.35, 0.8], target_m: [0.55, 0.0, 0.05]}
    objects: [{id: cup, rest_xy_yaw: [0.5, 0.0, 0.0], hand: right}]
)";

class SynthSession : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("cc_synth_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    std::ofstream(dir_ / "scene.yaml") << kScene;
    auto scene = LoadScene(dir_ / "scene.yaml");
    ASSERT_TRUE(scene.ok()) << scene.status().message();
    scene_ = new Scene(*scene);
    GenerateOptions one;
    one.threads = 1;
    auto r = GenerateSession(*scene_, dir_ / "a", one);
    ASSERT_TRUE(r.ok()) << r.status().message();
    GenerateOptions two;
    two.threads = 2;
    auto r2 = GenerateSession(*scene_, dir_ / "b", two);
    ASSERT_TRUE(r2.ok()) << r2.status().message();
  }
  static void TearDownTestSuite() {
    fs::remove_all(dir_);
    delete scene_;
  }
  static fs::path dir_;
  static Scene* scene_;
};
fs::path SynthSession::dir_;
Scene* SynthSession::scene_ = nullptr;

std::map<std::string, std::string> Digests(const fs::path& root) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) out[fs::relative(e.path(), root).string()] = Sha256Hex(*ReadFile(e.path()));
  return out;
}

TEST_F(SynthSession, SameSceneSameBytesWhateverTheThreadCount) {
  auto a = Digests(dir_ / "a"), b = Digests(dir_ / "b");
  EXPECT_GT(a.size(), 30u);
  EXPECT_EQ(a, b);
}

TEST_F(SynthSession, RefusesToOverwriteAFolderThatIsNotASession) {
  fs::create_directories(dir_ / "other");
  std::ofstream(dir_ / "other" / "keep.txt") << "x";
  GenerateOptions o;
  o.force = true;
  auto r = GenerateSession(*scene_, dir_ / "other", o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("no session.yaml"), std::string::npos) << r.status().message();
  EXPECT_TRUE(fs::exists(dir_ / "other" / "keep.txt"));
}

TEST_F(SynthSession, SessionFilesParseWithTheSessionLibrary) {
  auto s = session::OpenSession(dir_ / "a");  // also checks every listed file exists
  ASSERT_TRUE(s.ok()) << s.status().message();
  // 4 field-calibration cells, landmarks, world scan, object scan, take.
  ASSERT_EQ(s->recordings.size(), 8u);
  EXPECT_EQ(s->recordings[0].label, "fieldcal_r0c0");
  EXPECT_EQ(session::RecordingKindName(s->recordings.back().kind), std::string("take"));
  for (const auto& rec : s->recordings) {
    EXPECT_TRUE(rec.complete);
    auto idx = session::ReadIdx(session::LibertyIdxPath(dir_ / "a", rec.label));
    ASSERT_TRUE(idx.ok()) << idx.status().message();
    EXPECT_FALSE(idx->truncated_tail);
    if (rec.kinect_frames_written > 0) {
      auto rows = session::ReadFramesCsv(session::KinectDir(dir_ / "a", rec.label) / "frames.csv");
      ASSERT_TRUE(rows.ok()) << rows.status().message();
      EXPECT_EQ(static_cast<int64_t>(rows->size()), rec.kinect_frames_written);
    }
  }
  EXPECT_TRUE(session::ReadIntrinsicsYaml(session::IntrinsicsPath(dir_ / "a")).ok());
}

struct Collect : liberty::Sink {
  std::vector<liberty::Sample> samples;
  std::vector<liberty::Event> events;
  void OnSample(const liberty::Sample& s) override { samples.push_back(s); }
  void OnEvent(const liberty::Event& e) override { events.push_back(e); }
};

// gt/recordings/t01/sensors.csv: frame,station,x,y,z,qw,qx,qy,qz
std::map<std::pair<uint64_t, int>, Rigid3> ReadTruth(const fs::path& p) {
  std::map<std::pair<uint64_t, int>, Rigid3> out;
  std::istringstream in(*ReadFile(p));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    double v[9];
    std::istringstream ls(line);
    for (auto& x : v) {
      std::string f;
      std::getline(ls, f, ',');
      x = std::stod(f);
    }
    out[{static_cast<uint64_t>(v[0]), static_cast<int>(v[1])}] = Rigid3(Quat(v[5], v[6], v[7], v[8]), Vec3(v[2], v[3], v[4]));
  }
  return out;
}

TEST_F(SynthSession, TrackerBytesReproduceDistortedTruthWithinPrecisionAndNoise) {
  const fs::path a = dir_ / "a";
  liberty::ParserOptions po;
  po.items = {2, 7, 8, 9, 1};
  po.units = liberty::Units::kCentimetres;
  Collect sink;
  auto stats = liberty::ParseFile(session::LibertyTxtPath(a, "t01"), po, &sink);
  ASSERT_TRUE(stats.ok()) << stats.status().message();
  EXPECT_EQ(stats->bad_records, 0u);
  EXPECT_EQ(stats->gaps, 0u);
  auto truth = ReadTruth(a / "gt/recordings/t01/sensors.csv");
  DistortionField field(scene_->distortion, scene_->world_from_transmitter, scene_->seed);
  ASSERT_EQ(sink.samples.size(), truth.size());
  double sum2 = 0, rot2 = 0, undistorted_sum = 0;
  size_t n = 0;
  for (const auto& s : sink.samples) {
    const Rigid3& t = truth.at({s.frame, s.station});
    Rigid3 d = field.Distort(t);
    Vec3 e = s.position_m - d.translation;
    // Noise 0.71 mm per axis + 0.005 mm printing + 0.005 mm gt rounding: 5 sigma bound.
    EXPECT_LT(e.cwiseAbs().maxCoeff(), 5 * 0.00071 + 2e-5) << "frame " << s.frame << " station " << s.station;
    sum2 += e.squaredNorm();
    rot2 += std::pow(RotationErrorDeg(s.orientation, d.rotation), 2);
    undistorted_sum += (s.position_m - t.translation).norm();
    ++n;
  }
  double rms_axis = std::sqrt(sum2 / (3.0 * n)) * 1e3;
  double rot_rms = std::sqrt(rot2 / n);
  double undist_mean = undistorted_sum / n * 1e3;
  std::printf("position noise RMS per axis %.3f mm (spec 0.71), rotation noise RMS %.3f deg (0.15 per axis -> %.3f), "
              "mean |reported - undistorted| %.1f mm\n", rms_axis, rot_rms, 0.15 * std::sqrt(3.0), undist_mean);
  EXPECT_NEAR(rms_axis, 0.71, 0.71 * 0.1);
  EXPECT_NEAR(rot_rms, 0.15 * std::sqrt(3.0), 0.15 * std::sqrt(3.0) * 0.15);  // printed at 1e-5: +- 0.002 deg
  EXPECT_GT(undist_mean, 3.0) << "the distortion must be visible against the undistorted truth";
}

TEST_F(SynthSession, HostTimesFollowTheLatencyModel) {
  const fs::path a = dir_ / "a";
  // Tracker: the chunk holding a record's last byte was read 3.5 ms + transfer + poll after the sample.
  liberty::ParserOptions po;
  po.items = {2, 7, 8, 9, 1};
  po.units = liberty::Units::kCentimetres;
  Collect sink;
  ASSERT_TRUE(liberty::ParseFile(session::LibertyTxtPath(a, "t01"), po, &sink).ok());
  auto idx = session::ReadIdx(session::LibertyIdxPath(a, "t01"));
  ASSERT_TRUE(idx.ok());
  std::map<uint64_t, int64_t> sample_host;  // frame -> gt sample time
  std::istringstream in(*ReadFile(a / "gt/recordings/t01/tracker_frames.csv"));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    uint64_t f = std::stoull(line.substr(0, line.find(',')));
    sample_host[f] = std::stoll(line.substr(line.rfind(',') + 1));
  }
  std::string text = *ReadFile(session::LibertyTxtPath(a, "t01"));
  double min_lag = 1e9, max_lag = 0;
  for (const auto& s : sink.samples) {
    size_t end = text.find('\n', s.byte_offset);
    int64_t chunk = session::ChunkOfByte(idx->entries, end);
    ASSERT_GE(chunk, 0);
    double lag = (idx->entries[chunk].host_monotonic_ns - sample_host.at(s.frame)) * 1e-6;
    min_lag = std::min(min_lag, lag);
    max_lag = std::max(max_lag, lag);
  }
  std::printf("tracker host lag %.2f-%.2f ms\n", min_lag, max_lag);
  EXPECT_GE(min_lag, 3.5);
  EXPECT_LT(max_lag, 3.5 + 4.0);
  // Kinect: host timestamp = exposure + 30 ms + up to 3 ms jitter.
  auto rows = session::ReadFramesCsv(session::KinectDir(a, "t01") / "frames.csv");
  ASSERT_TRUE(rows.ok());
  std::istringstream cam(*ReadFile(a / "gt/recordings/t01/camera.csv"));
  std::getline(cam, line);
  size_t i = 0;
  while (std::getline(cam, line)) {
    std::istringstream ls(line);
    std::string idx_s, exp_s;
    std::getline(ls, idx_s, ',');
    std::getline(ls, exp_s, ',');
    ASSERT_LT(i, rows->size());
    double lag = ((*rows)[i].host_timestamp - std::stoll(exp_s)) * 1e-6;
    EXPECT_GE(lag, 30.0);
    EXPECT_LE(lag, 33.0);
    if (i > 0) {  // device clock: 30 Hz, -60 ppm (microseconds)
      double dt = ((*rows)[i].device_timestamp - (*rows)[i - 1].device_timestamp) * 1e-6;
      EXPECT_NEAR(dt, 1.0 / 30.0, 2e-6);
    }
    ++i;
  }
  EXPECT_EQ(i, rows->size());
  EXPECT_GE(i, 5u);
}

// The hemisphere guard: a scene that puts any sensor of any recording behind
// the LIBERTY hemisphere plane (transmitter x = 0; the session tracks +X, so
// the device would report it mirrored), or closer to it than
// liberty.hemisphere_margin_m, is refused with an error naming the recording,
// the station and the time; no session is left half-valid by accident.
std::string GenerateError(const std::string& scene_text, const std::string& tag) {
  const fs::path dir = fs::temp_directory_path() / ("cc_synth_hemi_" + tag + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "scene.yaml") << scene_text;
  auto scene = LoadScene(dir / "scene.yaml");
  EXPECT_TRUE(scene.ok()) << scene.status().message();
  if (!scene.ok()) return "";
  auto r = GenerateSession(*scene, dir / "out");
  // Written into out.partial and renamed once complete: a refused scene leaves nothing behind.
  EXPECT_FALSE(fs::exists(dir / "out")) << tag;
  EXPECT_FALSE(fs::exists(dir / "out.partial")) << tag;
  fs::remove_all(dir);
  EXPECT_FALSE(r.ok()) << tag << ": generated although a sensor is behind or near the hemisphere plane";
  return r.ok() ? "" : r.status().message();
}

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

TEST(SynthScene, SensorBehindTheHemispherePlaneIsRefused) {
  // The transmitter moved into the work volume: the first field-calibration
  // pole (cell (0, 0) at world x = 0.2) is 0.1 m behind it.
  const std::string fc = GenerateError(
      Replace(kScene, "position_m: [-0.15, 0.0, 0.05]", "position_m: [0.3, 0.0, 0.05]"), "fieldcal");
  EXPECT_NE(fc.find("recording 'fieldcal_r0c0', station 1 ("), std::string::npos) << fc;
  EXPECT_NE(fc.find("at t = 0.0"), std::string::npos) << fc;
  EXPECT_NE(fc.find("100.0 mm behind the LIBERTY hemisphere plane"), std::string::npos) << fc;
  EXPECT_NE(fc.find("mirrored"), std::string::npos) << fc;

  // Only the take crosses the plane: its cup rests at world x = -0.3, 0.15 m
  // behind the transmitter (field calibration, landmarks and scans are in front).
  const std::string take = GenerateError(
      Replace(kScene, "rest_xy_yaw: [0.5, 0.0, 0.0], hand: right", "rest_xy_yaw: [-0.3, 0.0, 0.0], hand: right"),
      "take");
  EXPECT_NE(take.find("recording 't01', station "), std::string::npos) << take;
  EXPECT_NE(take.find("behind the LIBERTY hemisphere plane"), std::string::npos) << take;
  EXPECT_EQ(take.find("fieldcal"), std::string::npos) << take;
}

TEST(SynthScene, SensorWithinTheHemisphereMarginIsRefused) {
  // kScene's nearest sensors (landmark corners at world x ~0.16) are ~0.31 m in
  // front of the transmitter (x = -0.15): it generates with the default margin
  // (SynthSession above), and is refused with a 0.4 m margin, at the first
  // recording, the field calibration pole at x = 0.2 (0.35 m in front).
  const std::string m = GenerateError(
      Replace(kScene, "liberty: {stations: [1, 2, 3, 4, 5, 6]}",
              "liberty: {stations: [1, 2, 3, 4, 5, 6], hemisphere_margin_m: 0.4}"),
      "margin");
  EXPECT_NE(m.find("recording 'fieldcal_r0c0', station 1 ("), std::string::npos) << m;
  EXPECT_NE(m.find("350.0 mm in front of the LIBERTY hemisphere plane"), std::string::npos) << m;
  EXPECT_NE(m.find("hemisphere_margin_m = 400 mm"), std::string::npos) << m;
}

TEST(SynthScene, BadSceneNamesFileAndKey) {
  fs::path p = fs::temp_directory_path() / ("cc_bad_scene_" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(p) << "session_id: x\nkinect: {fx: 525, colour_noise: 3}\n";
  auto s = LoadScene(p);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find(p.string()), std::string::npos) << s.status().message();
  EXPECT_NE(s.status().message().find("kinect.colour_noise"), std::string::npos) << s.status().message();
  fs::remove(p);
}

}  // namespace
}  // namespace closecap::synth
