// Stage camera_intrinsics through the engine on a camera_calibration recording
// written by the simulator's renderer (tools/synth) with drawn true intrinsics,
// radial distortion, a depth scale error and a depth/colour registration
// shift: intrinsics.yaml holds fx, fy within 0.5 % (refined with the depth),
// k1 within 0.02 and depth_scale within 0.2 % of the truth, and qa.json reports
// the estimate.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "pipeline/config.h"
#include "pipeline/engine.h"
#include "pipeline/fs.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "tools/synth/calibration.h"
#include "tools/synth/render.h"
#include "tools/synth/scene.h"

namespace fs = std::filesystem;
namespace closecap {
namespace {

TEST(CameraIntrinsicsSynthStage, WritesTrueIntrinsicsDistortionAndDepthScale) {
  const fs::path tmp = fs::temp_directory_path() / ("closecap_camintr_synth_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  auto scene_or = synth::LoadScene(std::string(CLOSECAP_SOURCE_DIR) + "/configs/scenes/s01.yaml");
  ASSERT_TRUE(scene_or.ok()) << scene_or.status().message();
  synth::Scene scene = *scene_or;
  scene.kinect.true_focal_error = 0.03;
  scene.kinect.true_principal_error_px = 8;
  scene.kinect.distortion_k1 = {0.1, 0.2};
  scene.kinect.distortion_k2 = {-0.05, 0.05};
  scene.kinect.depth_scale_error = {0.005, 0.01};
  scene.kinect.registration_px = {1, 2};
  auto& cc = scene.camera_calibration;
  cc.label = "calib";
  cc.frames = 16;
  cc.marker_length_m = 0.028;
  const synth::KinectTruth truth = synth::DrawKinectTruth(scene.kinect, scene.seed);
  auto r = synth::KinectRenderer::Create(scene.kinect, scene.floor, truth, &cc);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const auto views = synth::CalibrationViews(cc, scene.kinect, (*r)->WorldFromBoard(), scene.seed);

  // The session: nominal kinect/intrinsics.yaml and one camera_calibration recording.
  const fs::path dir = tmp / "sess";
  session::KinectIntrinsics nominal;
  ASSERT_TRUE(session::WriteIntrinsicsYaml(dir / "kinect/intrinsics.yaml", nominal).ok());
  std::vector<session::FrameRow> rows;
  const int64_t t0 = 9000000000000;
  for (size_t i = 0; i < views.size(); ++i) {
    synth::KinectFrame f = (*r)->Render({}, views[i], 100 + i);
    session::FrameRow row;
    row.index = static_cast<int64_t>(i);
    row.device_timestamp = static_cast<int64_t>(i) * 500000;
    row.host_timestamp = t0 + static_cast<int64_t>(i) * 500000000;
    char name[32];
    std::snprintf(name, sizeof(name), "%06zu.png", i);
    row.color_file = std::string("color/") + name;
    row.depth_file = std::string("depth/") + name;
    auto c = synth::EncodeColorPng(f);
    auto d = synth::EncodeDepthPng(f);
    ASSERT_TRUE(c.ok() && d.ok());
    ASSERT_TRUE(WriteFileAtomic(dir / "kinect/calib" / row.color_file, *c).ok());
    ASSERT_TRUE(WriteFileAtomic(dir / "kinect/calib" / row.depth_file, *d).ok());
    rows.push_back(row);
  }
  ASSERT_TRUE(session::WriteFramesCsv(dir / "kinect/calib/frames.csv", rows).ok());
  session::Session s;
  s.id = "k01";
  s.date = "2026-12-20T01:00:00Z";
  session::Recording rec;
  rec.label = "calib";
  rec.kind = session::RecordingKind::kCameraCalibration;
  rec.start_host_ns = t0;
  rec.stop_host_ns = t0 + static_cast<int64_t>(views.size()) * 500000000;
  rec.complete = true;
  rec.stop_reason = "duration";
  rec.kinect_frames_offered = rec.kinect_frames_written = static_cast<int64_t>(views.size());
  rec.files = {"kinect/calib/frames.csv"};
  s.recordings.push_back(rec);
  ASSERT_TRUE(session::WriteSessionYaml(dir / "session.yaml", s).ok());

  const fs::path cfg = tmp / "db.yaml";
  std::ofstream(cfg) << "database: ktest\noutput: " << (tmp / "out").string()
                     << "\npipeline: [camera_intrinsics]\nsessions:\n  - id: k01\n    path: " << dir.string()
                     << "\n    options: {camera_intrinsics: {squares_x: 5, squares_y: 7, square_length_m: 0.04, "
                        "marker_length_m: 0.028, dictionary: DICT_6X6_250, estimate_distortion: true}}\n";
  auto db = LoadDatabaseConfig(cfg);
  ASSERT_TRUE(db.ok()) << db.status().ToString();
  auto dag = BuildDag(*db, StageRegistry::Global());
  ASSERT_TRUE(dag.ok()) << dag.status().ToString();
  RunOptions ro;
  ro.output = tmp / "out";
  ro.jobs = 2;
  ro.progress = 0;
  ro.quiet = true;
  auto sum = RunDag(*dag, ro);
  ASSERT_TRUE(sum.ok()) << sum.status().ToString();
  ASSERT_EQ(sum->failed, 0) << (sum->failures.empty() ? "" : sum->failures[0]);
  const fs::path node = tmp / "out/database/k01/camera_intrinsics";
  YAML::Node y = YAML::LoadFile((node / "intrinsics.yaml").string());
  const double fx = y["fx"].as<double>(), fy = y["fy"].as<double>(), ds = y["depth_scale"].as<double>();
  const auto dist = y["distortion"].as<std::vector<double>>();
  const auto reg = y["depth_registration_px"].as<std::vector<double>>();
  std::ifstream qf(node / "qa.json");
  std::stringstream ss;
  ss << qf.rdbuf();
  auto qa = nlohmann::json::parse(ss.str());
  const double true_ds = 0.001 * (1 + truth.depth_scale_error);
  std::printf("[ measured ] stage: fx %.2f (true %.2f, %.3f %%), fy %.2f (%.2f, %.3f %%), k1 %.4f (%.4f), "
              "depth_scale %.7f (true %.7f, %.3f %%), registration (%.2f, %.2f) (true %.2f, %.2f), focal factor %.5f, "
              "RMS %.3f px\n",
              fx, truth.fx, 100 * (fx / truth.fx - 1), fy, truth.fy, 100 * (fy / truth.fy - 1), dist.at(0), truth.k1, ds,
              true_ds, 100 * (ds / true_ds - 1), reg[0], reg[1], truth.registration_px.x(), truth.registration_px.y(),
              qa["depth_scale"]["focal_factor"].get<double>(), qa["rms_px"].get<double>());
  EXPECT_LT(std::abs(fx / truth.fx - 1), 0.005);
  EXPECT_LT(std::abs(fy / truth.fy - 1), 0.005);
  EXPECT_LT(std::abs(dist.at(0) - truth.k1), 0.02);
  EXPECT_LT(std::abs(ds / true_ds - 1), 0.002);
  EXPECT_TRUE(qa["depth_scale"]["estimated"].get<bool>());
  EXPECT_LT(std::hypot(reg[0] - truth.registration_px.x(), reg[1] - truth.registration_px.y()), 0.8);
  if (!std::getenv("CLOSECAP_KEEP_TMP")) fs::remove_all(tmp);
}

}  // namespace
}  // namespace closecap
