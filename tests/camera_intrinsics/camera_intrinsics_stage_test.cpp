// Stage camera_intrinsics end to end: a session with a camera_calibration
// recording (synthetic ChArUco frames rendered with known intrinsics, blur and
// noise) is calibrated through the engine; then world_alignment on sample
// session s01, whose nominal kinect/intrinsics.yaml is replaced by a wrong one,
// must use the calibrated intrinsics and get the camera poses right again.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <opencv2/imgcodecs.hpp>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>

#include "pipeline/config.h"
#include "pipeline/engine.h"
#include "pipeline/fs.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "gt_camera.h"
#include "render.h"

namespace fs = std::filesystem;
using namespace closecap;
using closecap::world::CameraIntrinsics;
using closecap::world::CharucoBoardSpec;
using closecap::world::GrayImage;

namespace {

const fs::path kSource = CLOSECAP_SOURCE_DIR;
const fs::path kS01 = kSource / "sample_sessions/s01";

std::string Slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// The simulator's Kinect (docs/synth_scene.md) with a slightly different
// camera: what a real unit's calibration differs by from the nominal 525.
CameraIntrinsics Truth() { return world::test::KinectV1(); }

class CameraIntrinsicsStageTest : public ::testing::Test {
 protected:
  fs::path tmp_;
  void SetUp() override {
    tmp_ = fs::temp_directory_path() / ("closecap_camintr_" + std::to_string(::getpid()));
    fs::remove_all(tmp_);
    fs::create_directories(tmp_);
  }
  void TearDown() override {
    if (!std::getenv("CLOSECAP_KEEP_TMP")) fs::remove_all(tmp_);
  }

  // Adds recording `label` (kind camera_calibration) with `frames` to the session folder.
  static void AddCalibrationRecording(const fs::path& dir, session::Session* s, const std::string& label,
                                      const std::vector<GrayImage>& frames) {
    fs::create_directories(dir / "kinect" / label / "color");
    fs::create_directories(dir / "kinect" / label / "depth");
    // The recorder writes depth with every frame; no reading (0) here.
    const cv::Mat no_depth = cv::Mat::zeros(frames.at(0).height, frames.at(0).width, CV_16U);
    std::vector<session::FrameRow> rows;
    const int64_t t0 = 9000000000000;
    for (size_t i = 0; i < frames.size(); ++i) {
      session::FrameRow r;
      r.index = static_cast<int64_t>(i);
      r.device_timestamp = static_cast<int64_t>(i) * 1000;
      r.host_timestamp = t0 + static_cast<int64_t>(i) * 33333333;
      char name[32];
      std::snprintf(name, sizeof(name), "color/%06zu.png", i);
      r.color_file = name;
      std::snprintf(name, sizeof(name), "depth/%06zu.png", i);
      r.depth_file = name;
      ASSERT_TRUE(cv::imwrite((dir / "kinect" / label / r.depth_file).string(), no_depth));
      cv::Mat m(frames[i].height, frames[i].width, CV_8U, const_cast<uint8_t*>(frames[i].pixels.data()));
      ASSERT_TRUE(cv::imwrite((dir / "kinect" / label / r.color_file).string(), m));
      rows.push_back(r);
    }
    ASSERT_TRUE(session::WriteFramesCsv(dir / "kinect" / label / "frames.csv", rows).ok());
    session::Recording rec;
    rec.label = label;
    rec.kind = session::RecordingKind::kCameraCalibration;
    rec.start_host_ns = t0;
    rec.stop_host_ns = t0 + static_cast<int64_t>(frames.size()) * 33333333;
    rec.complete = true;
    rec.stop_reason = "duration";
    rec.kinect_frames_offered = rec.kinect_frames_written = static_cast<int64_t>(frames.size());
    rec.files = {"kinect/" + label + "/frames.csv"};
    s->recordings.push_back(rec);
  }

  RunSummary Run(const fs::path& cfg) {
    auto db = LoadDatabaseConfig(cfg);
    EXPECT_TRUE(db.ok()) << db.status().ToString();
    if (!db.ok()) return {};
    db_ = std::make_unique<DatabaseConfig>(std::move(*db));
    auto dag = BuildDag(*db_, StageRegistry::Global());
    EXPECT_TRUE(dag.ok()) << dag.status().ToString();
    if (!dag.ok()) return {};
    RunOptions ro;
    ro.output = tmp_ / "out";
    ro.jobs = 2;
    ro.progress = 0;
    ro.quiet = true;
    auto sum = RunDag(*dag, ro);
    EXPECT_TRUE(sum.ok()) << sum.status().ToString();
    return sum.ok() ? *sum : RunSummary{};
  }
  static std::string Failures(const RunSummary& s) {
    std::string f;
    for (const auto& x : s.failures) f += x + "\n";
    return f;
  }
  std::unique_ptr<DatabaseConfig> db_;
};

CharucoBoardSpec Board() {
  CharucoBoardSpec spec;  // 5 x 7 squares of 40 mm, 28 mm DICT_6X6_250 markers
  spec.square_length_m = 0.04;
  spec.marker_length_m = 0.028;
  return spec;
}
const char* kBoardOptions =
    "camera_intrinsics: {squares_x: 5, squares_y: 7, square_length_m: 0.04, marker_length_m: 0.028, "
    "dictionary: DICT_6X6_250}";

TEST_F(CameraIntrinsicsStageTest, CalibratesFromTheSessionsChArUcoRecording) {
  // A session with only a calibration recording and a nominal intrinsics file.
  const fs::path dir = tmp_ / "sess";
  fs::create_directories(dir / "kinect");
  ASSERT_TRUE(WriteFileAtomic(dir / "kinect/intrinsics.yaml",
                              "fx: 525\nfy: 525\ncx: 319.5\ncy: 239.5\nwidth: 640\nheight: 480\ndepth_scale: 0.001\n")
                  .ok());
  session::Session s;
  s.id = "c01";
  s.date = "2026-12-13T03:00:00Z";
  CameraIntrinsics truth = Truth();
  truth.fx = 531.0;
  truth.fy = 528.0;
  truth.cx = 322.0;
  truth.cy = 236.0;
  AddCalibrationRecording(dir, &s, "charuco", world::test::CharucoFrames(Board(), truth, 7));
  ASSERT_TRUE(session::WriteSessionYaml(dir / "session.yaml", s).ok());
  auto back = session::ReadSessionYaml(dir / "session.yaml");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(session::RecordingKindName(back->recordings.at(0).kind), std::string("camera_calibration"));

  const fs::path cfg = tmp_ / "db.yaml";
  std::ofstream(cfg) << "database: ctest\noutput: " << (tmp_ / "out").string()
                     << "\npipeline: [camera_intrinsics]\nsessions:\n  - id: c01\n    path: " << dir.string()
                     << "\n    options: {" << kBoardOptions << "}\n";
  auto sum = Run(cfg);
  ASSERT_EQ(sum.failed, 0) << Failures(sum);
  ASSERT_EQ(sum.executed, 1);
  const fs::path node = tmp_ / "out/database/c01/camera_intrinsics";
  auto k = world::ReadIntrinsicsYaml(node / "intrinsics.yaml");
  ASSERT_TRUE(k.ok()) << k.status().ToString();
  auto qa = nlohmann::json::parse(Slurp(node / "qa.json"));
  std::printf("[ measured ] camera_intrinsics: %d frames, RMS %.3f px, fx %.2f (true %.1f), fy %.2f (%.1f), "
              "cx %.2f (%.1f), cy %.2f (%.1f)\n",
              qa["frames_used"].get<int>(), qa["rms_px"].get<double>(), k->fx, truth.fx, k->fy, truth.fy, k->cx,
              truth.cx, k->cy, truth.cy);
  EXPECT_EQ(qa["frames_used"].get<int>(), 12);
  // 0.5 % of 530 px = 2.7 px: at 1.5 m a focal error that size moves a floor
  // point at the image edge by ~2 mm. Principal point within 1.5 px.
  EXPECT_LT(std::abs(k->fx / truth.fx - 1), 0.005);
  EXPECT_LT(std::abs(k->fy / truth.fy - 1), 0.005);
  EXPECT_LT(std::abs(k->cx - truth.cx), 1.5);
  EXPECT_LT(std::abs(k->cy - truth.cy), 1.5);
  EXPECT_LT(qa["rms_px"].get<double>(), 0.3);
  EXPECT_EQ(qa["nominal"]["fx"].get<double>(), 525.0);
  // The nominal file's other keys survive (scan fusion reads depth_scale).
  EXPECT_NE(Slurp(node / "intrinsics.yaml").find("depth_scale: 0.001"), std::string::npos);

  // A wrong board (another dictionary: no board corners found) and a too
  // large RMS (the threshold set below the measured 0.09 px) are clear errors.
  // (A wrong square size alone only scales the board: intrinsics unaffected.)
  for (const auto& [opts, expected] :
       std::vector<std::pair<std::string, std::string>>{
           {"dictionary: DICT_4X4_50", "only 0 of 12 frames show >= 8 board corners"},
           {"square_length_m: 0.04, marker_length_m: 0.028, max_rms_px: 0.01", "exceeds max_rms_px 0.010"}}) {
    fs::remove_all(tmp_ / "out");
    std::ofstream(cfg) << "database: ctest\noutput: " << (tmp_ / "out").string()
                       << "\npipeline: [camera_intrinsics]\nsessions:\n  - id: c01\n    path: " << dir.string()
                       << "\n    options: {camera_intrinsics: {" << opts << "}}\n";
    auto bad = Run(cfg);
    ASSERT_EQ(bad.failed, 1) << opts;
    EXPECT_NE(Failures(bad).find(expected), std::string::npos) << Failures(bad);
    EXPECT_NE(Failures(bad).find("session c01, camera_intrinsics"), std::string::npos) << Failures(bad);
  }
}

// s01 with a wrong nominal kinect/intrinsics.yaml (fx 560, cx 330) plus a
// ChArUco recording of the true camera: world_alignment must take the
// calibrated intrinsics and meet the camera-pose target (3 mm, 0.5 deg) again.
TEST_F(CameraIntrinsicsStageTest, WorldAlignmentUsesTheCalibration) {
  ASSERT_TRUE(fs::exists(kS01 / "session.yaml")) << "sample session missing: " << kS01;
  const fs::path dir = tmp_ / "s01";
  fs::create_directories(dir / "kinect");
  for (const auto& e : fs::directory_iterator(kS01))
    if (e.path().filename() != "kinect" && e.path().filename() != "session.yaml")
      fs::create_directory_symlink(e.path(), dir / e.path().filename());
  for (const auto& e : fs::directory_iterator(kS01 / "kinect"))
    if (e.is_directory()) fs::create_directory_symlink(e.path(), dir / "kinect" / e.path().filename());
  ASSERT_TRUE(WriteFileAtomic(dir / "kinect/intrinsics.yaml",
                              "fx: 560\nfy: 560\ncx: 330\ncy: 239.5\nwidth: 640\nheight: 480\ndepth_scale: 0.001\n")
                  .ok());
  auto s = session::ReadSessionYaml(kS01 / "session.yaml");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  AddCalibrationRecording(dir, &*s, "charuco", world::test::CharucoFrames(Board(), Truth(), 11));
  ASSERT_TRUE(session::WriteSessionYaml(dir / "session.yaml", *s).ok());

  auto write_cfg = [&](const std::string& pipeline) {
    const fs::path cfg = tmp_ / "db.yaml";
    std::ofstream(cfg) << "database: ctest\noutput: " << (tmp_ / "out").string() << "\npipeline: [" << pipeline
                       << "]\nsessions:\n  - id: s01\n    path: " << dir.string()
                       << "\n    marker_layout: " << (kSource / "configs/layouts/s01.yaml").string()
                       << "\n    landmarks:\n      recording: landmarks\n      stations: {1: marker0_corner0, 2: "
                          "marker0_corner2, 3: marker1_corner0, 4: marker1_corner2}\n    world_scan: world_scan\n"
                       << "    options: {" << kBoardOptions << "}\n";
    return cfg;
  };
  // Camera poses against gt camera.csv: worst position (mm) and rotation (deg) error.
  auto camera_errors = [&](const nlohmann::json& w, double* mm, double* deg) {
    const auto truth = world::test::ParseGtCameraCsv(Slurp(kS01 / "gt/recordings/world_scan/camera.csv"));
    *mm = *deg = 0;
    int n = 0;
    for (const auto& f : w["world_scan"]["frames"]) {
      if (!f.contains("world_from_camera") || !truth.count(f["index"].get<long>())) {
        *mm = *deg = 1e9;
        continue;
      }
      const auto& gt = truth.at(f["index"].get<long>());
      const auto& p = f["world_from_camera"]["position_m"];
      const auto& q = f["world_from_camera"]["quaternion_wxyz"];
      const Quat qq = Quat(q[0], q[1], q[2], q[3]).normalized();
      *mm = std::max(*mm, (Vec3(p[0], p[1], p[2]) - gt.translation).norm() * 1e3);
      *deg = std::max(*deg, 2 * std::asin(std::min(1.0, (qq.conjugate() * gt.rotation).vec().norm())) * 180 / M_PI);
      ++n;
    }
    EXPECT_GE(n, 4);
  };

  // Without the calibration stage: the wrong nominal intrinsics.
  auto sum = Run(write_cfg("world_alignment"));
  ASSERT_EQ(sum.failed, 0) << Failures(sum);
  auto w0 = nlohmann::json::parse(Slurp(tmp_ / "out/database/s01/world_alignment/world.json"));
  EXPECT_EQ(w0["intrinsics"]["source"], "kinect/intrinsics.yaml");
  double mm0, deg0;
  camera_errors(w0, &mm0, &deg0);

  auto sum2 = Run(write_cfg("camera_intrinsics, world_alignment"));
  ASSERT_EQ(sum2.failed, 0) << Failures(sum2);
  auto w1 = nlohmann::json::parse(Slurp(tmp_ / "out/database/s01/world_alignment/world.json"));
  EXPECT_EQ(w1["intrinsics"]["source"], "camera_intrinsics/intrinsics.yaml");
  auto qa = nlohmann::json::parse(Slurp(tmp_ / "out/database/s01/camera_intrinsics/qa.json"));
  double mm1, deg1;
  camera_errors(w1, &mm1, &deg1);
  std::printf("[ measured ] s01 world-scan camera poses: nominal fx 560 -> worst %.2f mm, %.3f deg; calibrated "
              "(fx %.2f, fy %.2f, cx %.2f, cy %.2f, RMS %.3f px) -> worst %.2f mm, %.3f deg\n",
              mm0, deg0, w1["intrinsics"]["fx"].get<double>(), w1["intrinsics"]["fy"].get<double>(),
              w1["intrinsics"]["cx"].get<double>(), w1["intrinsics"]["cy"].get<double>(), qa["rms_px"].get<double>(),
              mm1, deg1);
  EXPECT_GT(mm0, 10.0);  // the wrong focal length is visible ...
  EXPECT_LT(mm1, 3.0);   // ... and the calibration removes it
  EXPECT_LT(deg1, 0.5);
  // The QA outputs of world_alignment exist: a PNG and per-frame errors.
  const fs::path wa = tmp_ / "out/database/s01/world_alignment";
  EXPECT_EQ(Slurp(wa / "qa.png").substr(1, 3), "PNG");
  auto wqa = nlohmann::json::parse(Slurp(wa / "qa.json"));
  EXPECT_EQ(wqa["frames"].size(), w1["world_scan"]["frames"].size());
  EXPECT_EQ(wqa["intrinsics_source"], "camera_intrinsics/intrinsics.yaml");
}

}  // namespace
