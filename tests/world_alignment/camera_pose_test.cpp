// Camera pose from synthetic renders of floor markers with a known camera, and
// ChArUco calibration from synthetic board renders with known intrinsics.
#include <gtest/gtest.h>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "pipeline/fs.h"
#include "gt_camera.h"
#include "render.h"

namespace fs = std::filesystem;
using namespace closecap;
using namespace closecap::world;
using closecap::world::test::Finish;
using closecap::world::test::LookAt;

namespace {

CameraIntrinsics Kinect() { return closecap::world::test::KinectV1(); }

// 4 floor markers (DICT_4X4_50 ids 0-3), 0.15 m, on a 0.6 m x 0.5 m rectangle,
// world frame as docs/world_frame.md: marker 0 at the origin, marker 1 on +x.
MarkerLayout FloorLayout(double size = 0.15) {
  MarkerLayout l;
  l.dictionary = "DICT_4X4_50";
  const Vec3 c[4] = {{0, 0, 0}, {0.6, 0, 0}, {0, 0.5, 0}, {0.6, 0.5, 0}};
  const double yaw_deg[4] = {0, 90, -30, 180};  // mixed orientations exercise the corner order
  for (int i = 0; i < 4; ++i) l.corners_world[i] = FloorMarkerCorners(c[i], size, yaw_deg[i] * M_PI / 180);
  return l;
}

struct Render {
  GrayImage image;
  Rigid3 world_from_camera;
};

Render RenderFloor(const MarkerLayout& layout, const std::vector<int>& ids, const Rigid3& world_from_camera,
                   uint32_t seed) {
  std::mt19937 rng(seed);
  const CameraIntrinsics k = Kinect();
  cv::Mat img = test::Background(k, rng);
  auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  for (int id : ids) test::RenderMarker(*dict, id, layout.corners_world.at(id), k, world_from_camera, &img);
  return {Finish(img, /*blur_sigma=*/0.6, /*noise_sigma=*/2.0, rng), world_from_camera};
}

// Camera `distance` from the layout centre, `elevation_deg` above the floor, azimuth around +z.
Rigid3 CameraAt(double distance, double elevation_deg, double azimuth_deg) {
  const Vec3 centre(0.3, 0.25, 0);
  const double el = elevation_deg * M_PI / 180, az = azimuth_deg * M_PI / 180;
  const Vec3 eye = centre + distance * Vec3(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  return LookAt(eye, centre);
}

struct PoseError {
  double mm, deg, rms_px;
  int markers;
  double corner_rms_px = 0;  // detected corners vs the true projections
};

PoseError Solve(const Render& r, const MarkerLayout& layout) {
  MarkerDetectorOptions det;
  det.dictionary = "DICT_4X4_50";
  auto markers = DetectMarkers(r.image, det);
  EXPECT_TRUE(markers.ok()) << markers.status().ToString();
  if (!markers.ok()) return {1e9, 1e9, 1e9, 0};
  double sum = 0;
  int n = 0;
  for (const auto& m : *markers) {
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d p;
      EXPECT_TRUE(ProjectPoint(Kinect(), r.world_from_camera, layout.corners_world.at(m.id)[k], &p));
      sum += (m.corners[k] - p).squaredNorm();
      ++n;
    }
  }
  const double corner_rms = n ? std::sqrt(sum / n) : 0;
  auto pose = EstimateCameraPose(*markers, layout, Kinect(), CameraPoseOptions{});
  EXPECT_TRUE(pose.ok()) << pose.status().ToString();
  if (!pose.ok()) return {1e9, 1e9, 1e9, 0};
  return {(pose->world_from_camera.translation - r.world_from_camera.translation).norm() * 1e3,
          RotationErrorDeg(pose->world_from_camera.rotation, r.world_from_camera.rotation), pose->rms_px,
          static_cast<int>(pose->marker_ids.size()), corner_rms};
}

TEST(CameraPose, SyntheticFloorMarkersWithin3mmAndHalfDegree) {
  const MarkerLayout layout = FloorLayout();
  std::printf("[ measured ] distance  elevation  azimuth  markers  corner_err_px  pos_err_mm  rot_err_deg  reproj_px\n");
  uint32_t seed = 1;
  double worst_mm = 0, worst_deg = 0;
  for (double distance : {1.2, 1.6, 2.0}) {
    for (double azimuth : {-110.0, -60.0, 200.0}) {
      const double elevation = 55;
      const Render r = RenderFloor(layout, {0, 1, 2, 3}, CameraAt(distance, elevation, azimuth), seed++);
      const PoseError e = Solve(r, layout);
      std::printf("[ measured ] %8.1f  %9.0f  %7.0f  %7d  %13.3f  %10.2f  %11.3f  %9.3f\n", distance, elevation,
                  azimuth, e.markers, e.corner_rms_px, e.mm, e.deg, e.rms_px);
      EXPECT_EQ(e.markers, 4);
      EXPECT_LT(e.corner_rms_px, 0.4);
      EXPECT_LT(e.mm, 3.0) << "distance " << distance << " azimuth " << azimuth;
      EXPECT_LT(e.deg, 0.5) << "distance " << distance << " azimuth " << azimuth;
      EXPECT_LT(e.rms_px, 0.5);
      worst_mm = std::max(worst_mm, e.mm);
      worst_deg = std::max(worst_deg, e.deg);
    }
  }
  std::printf("[ measured ] worst: %.2f mm, %.3f deg\n", worst_mm, worst_deg);
}

// Every corner against its exact projection, per refinement, over 12 renders
// (1.2-2 m, elevations 35-70 deg: markers 25-70 px, blur 0.6-1.2 px, noise 2).
// This is the "within 1 px" check with true corners: the photos' gold corners
// are integer, unrefined and themselves ~0.7 px RMS off (aruco_photos_test).
TEST(CameraPose, EveryRefinedCornerWithin1pxOfTruth) {
  const MarkerLayout layout = FloorLayout();
  std::map<std::string, double> worst, sum;
  int n = 0;
  uint32_t seed = 500;
  for (double distance : {1.2, 2.0}) {
    for (double elevation : {35.0, 70.0}) {
      for (double azimuth : {-100.0, 20.0, 150.0}) {
        std::mt19937 rng(seed++);
        const CameraIntrinsics k = Kinect();
        const Rigid3 world_from_camera = CameraAt(distance, elevation, azimuth);
        cv::Mat img = test::Background(k, rng);
        auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
        for (int id = 0; id < 4; ++id)
          test::RenderMarker(*dict, id, layout.corners_world.at(id), k, world_from_camera, &img);
        const double blur = distance < 1.5 ? 1.2 : 0.6;
        const GrayImage g = Finish(img, blur, 2.0, rng);
        for (const std::string refine : {"none", "subpix", "lines", "contour"}) {
          MarkerDetectorOptions det;
          det.dictionary = "DICT_4X4_50";
          det.refinement = refine;
          auto markers = DetectMarkers(g, det);
          ASSERT_TRUE(markers.ok()) << markers.status().ToString();
          EXPECT_EQ(markers->size(), 4u) << refine;
          for (const auto& m : *markers) {
            for (int c = 0; c < 4; ++c) {
              Eigen::Vector2d p;
              ASSERT_TRUE(ProjectPoint(k, world_from_camera, layout.corners_world.at(m.id)[c], &p));
              const double e = (m.corners[c] - p).norm();
              worst[refine] = std::max(worst[refine], e);
              sum[refine] += e * e;
              if (refine == "lines") ++n;
            }
          }
        }
      }
    }
  }
  for (const auto& [refine, w] : worst)
    std::printf("[ measured ] refine %-7s: corner error vs truth RMS %.3f px, max %.3f px (%d corners)\n",
                refine.c_str(), std::sqrt(sum[refine] / n), w, n);
  EXPECT_EQ(n, 12 * 16);
  // Measured: lines RMS 0.174 / max 0.892 px; subpix 0.370 / 2.05 px (its
  // window is capped at 0.5 module, too few edge pixels under 1.2 px blur);
  // contour 0.761 / 1.26 px; none 0.961 / 3.04 px (contour corners are the
  // outermost dark pixels, and approxPolyDP cuts blurred acute corners).
  EXPECT_LT(worst["lines"], 1.0);
  EXPECT_LT(std::sqrt(sum["lines"] / n), 0.25);
  EXPECT_LT(std::sqrt(sum["lines"] / n), std::sqrt(sum["subpix"] / n));
  EXPECT_LT(worst["lines"], worst["subpix"]);
  EXPECT_LT(worst["lines"], worst["contour"]);
}

TEST(CameraPose, ErrorVersusMarkersSeen) {
  const MarkerLayout layout = FloorLayout();
  std::printf("[ measured ] markers_seen  pos_err_mm(mean of 3)  rot_err_deg(mean of 3)\n");
  const std::vector<std::vector<int>> subsets = {{0, 3}, {0, 1, 2}, {0, 1, 2, 3}};
  for (const auto& ids : subsets) {
    double mm = 0, deg = 0;
    for (int trial = 0; trial < 3; ++trial) {
      const Render r = RenderFloor(layout, ids, CameraAt(1.5, 50, -80 + 40 * trial), 100 + trial);
      const PoseError e = Solve(r, layout);
      EXPECT_EQ(e.markers, static_cast<int>(ids.size()));
      mm += e.mm / 3;
      deg += e.deg / 3;
      // Fewer corners, weaker depth: measured 2 markers ~8 mm, 3 ~2 mm, 4 < 1 mm at 1.5 m.
      const double max_mm = ids.size() == 2 ? 15.0 : ids.size() == 3 ? 5.0 : 3.0;
      const double max_deg = ids.size() == 2 ? 0.6 : ids.size() == 3 ? 0.3 : 0.2;
      EXPECT_LT(e.mm, max_mm) << ids.size() << " markers, trial " << trial;
      EXPECT_LT(e.deg, max_deg) << ids.size() << " markers, trial " << trial;
    }
    std::printf("[ measured ] %12zu  %21.2f  %22.3f\n", ids.size(), mm, deg);
  }
}

TEST(CameraPose, ErrorVersusElevation) {
  const MarkerLayout layout = FloorLayout();
  std::printf("[ measured ] elevation_deg  distance  corner_err_px  pos_err_mm  rot_err_deg\n");
  for (double elevation : {30.0, 45.0, 70.0, 85.0}) {
    const Render r = RenderFloor(layout, {0, 1, 2, 3}, CameraAt(1.6, elevation, -75), 200 + elevation);
    const PoseError e = Solve(r, layout);
    std::printf("[ measured ] %13.0f  %8.1f  %13.3f  %10.2f  %11.3f\n", elevation, 1.6, e.corner_rms_px, e.mm, e.deg);
    EXPECT_EQ(e.markers, 4);
    EXPECT_LT(e.mm, 3.0) << "elevation " << elevation;
    EXPECT_LT(e.deg, 0.5) << "elevation " << elevation;
  }
}

// One marker raised on a 0.25 m box: the corners are not coplanar, so the start
// is SQPnP instead of IPPE.
TEST(CameraPose, NonPlanarLayoutUsesSqpnp) {
  MarkerLayout layout = FloorLayout();
  layout.corners_world[3] = FloorMarkerCorners(Vec3(0.6, 0.5, 0.25), 0.15, M_PI);
  const Render r = RenderFloor(layout, {0, 1, 2, 3}, CameraAt(1.6, 60, -80), 31);
  MarkerDetectorOptions det;
  det.dictionary = "DICT_4X4_50";
  auto markers = DetectMarkers(r.image, det);
  ASSERT_TRUE(markers.ok());
  auto pose = EstimateCameraPose(*markers, layout, Kinect(), CameraPoseOptions{});
  ASSERT_TRUE(pose.ok()) << pose.status().ToString();
  EXPECT_FALSE(pose->planar);
  const double mm = (pose->world_from_camera.translation - r.world_from_camera.translation).norm() * 1e3;
  const double deg = RotationErrorDeg(pose->world_from_camera.rotation, r.world_from_camera.rotation);
  std::printf("[ measured ] non-planar layout (SQPnP start): %.2f mm, %.3f deg, reprojection %.3f px\n", mm, deg,
              pose->rms_px);
  EXPECT_LT(mm, 3.0);
  EXPECT_LT(deg, 0.5);
}

// Distortion is applied in PnP: corners projected through a distorted camera
// (no image) give the pose back exactly without noise. With independent
// Gaussian corner noise (0.15 px per coordinate, 20 seeds) the error is larger
// than on the renders, whose corner errors are correlated within a marker: a
// more honest figure for real images.
TEST(CameraPose, UsesLensDistortion) {
  const MarkerLayout layout = FloorLayout();
  CameraIntrinsics k = Kinect();
  k.distortion = {0.25, -0.35, 0.001, -0.0015, 0.1};
  const Rigid3 truth = CameraAt(1.6, 50, -70);
  double mean_mm = 0, max_mm = 0, mean_deg = 0, max_deg = 0;
  const int seeds = 20;
  for (int seed = 0; seed <= seeds; ++seed) {
    const double sigma = seed == 0 ? 0.0 : 0.15;
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0, 1);
    std::vector<MarkerDetection> detections;
    for (const auto& [id, corners] : layout.corners_world) {
      MarkerDetection d;
      d.id = id;
      for (int c = 0; c < 4; ++c) {
        ASSERT_TRUE(ProjectPoint(k, truth, corners[c], &d.corners[c]));
        d.corners[c] += sigma * Eigen::Vector2d(noise(rng), noise(rng));
      }
      detections.push_back(d);
    }
    auto pose = EstimateCameraPose(detections, layout, k, CameraPoseOptions{});
    ASSERT_TRUE(pose.ok()) << pose.status().ToString();
    const double mm = (pose->world_from_camera.translation - truth.translation).norm() * 1e3;
    const double deg = RotationErrorDeg(pose->world_from_camera.rotation, truth.rotation);
    if (seed == 0) {
      EXPECT_LT(mm, 0.01);
      EXPECT_LT(deg, 0.001);
      EXPECT_LT(pose->rms_px, 1e-3);
      // Ignoring the distortion leaves a visible reprojection error.
      CameraIntrinsics pinhole = k;
      pinhole.distortion.clear();
      auto wrong = EstimateCameraPose(detections, layout, pinhole, CameraPoseOptions{});
      ASSERT_TRUE(wrong.ok());
      EXPECT_GT(wrong->rms_px, 0.1);
      continue;
    }
    mean_mm += mm / seeds;
    mean_deg += deg / seeds;
    max_mm = std::max(max_mm, mm);
    max_deg = std::max(max_deg, deg);
  }
  std::printf("[ measured ] distorted camera, 1.6 m, 4 markers, iid corner noise 0.15 px: mean %.2f mm %.3f deg, "
              "max %.2f mm %.3f deg\n", mean_mm, mean_deg, max_mm, max_deg);
  EXPECT_LT(mean_mm, 3.0);
  EXPECT_LT(max_mm, 6.0);
  EXPECT_LT(max_deg, 0.5);
}

TEST(CameraPose, OneMarkerIsAClearError) {
  const MarkerLayout layout = FloorLayout();
  const Render r = RenderFloor(layout, {2}, CameraAt(1.2, 60, -90), 7);
  MarkerDetectorOptions det;
  det.dictionary = "DICT_4X4_50";
  auto markers = DetectMarkers(r.image, det);
  ASSERT_TRUE(markers.ok());
  ASSERT_EQ(markers->size(), 1u);
  auto pose = EstimateCameraPose(*markers, layout, Kinect(), CameraPoseOptions{});
  ASSERT_FALSE(pose.ok());
  EXPECT_NE(pose.status().message().find("1 layout marker(s) in view (ids: 2), need at least 2"), std::string::npos)
      << pose.status().message();
}

TEST(CameraPose, MarkersOutsideTheLayoutAreIgnored) {
  MarkerLayout layout = FloorLayout();
  const Render r = RenderFloor(layout, {0, 1, 2, 3}, CameraAt(1.5, 55, -70), 9);
  layout.corners_world.erase(3);
  MarkerDetectorOptions det;
  det.dictionary = "DICT_4X4_50";
  auto markers = DetectMarkers(r.image, det);
  ASSERT_TRUE(markers.ok());
  auto pose = EstimateCameraPose(*markers, layout, Kinect(), CameraPoseOptions{});
  ASSERT_TRUE(pose.ok()) << pose.status().ToString();
  EXPECT_EQ(pose->ignored_ids, std::vector<int>{3});
  EXPECT_LT((pose->world_from_camera.translation - r.world_from_camera.translation).norm(), 4e-3);
}

TEST(CameraPose, InconsistentMarkerIsRejectedOrRefused) {
  const MarkerLayout layout = FloorLayout();
  const Render r = RenderFloor(layout, {0, 1, 2, 3}, CameraAt(1.5, 55, -70), 11);
  MarkerLayout wrong = layout;
  wrong.corners_world[1] = FloorMarkerCorners(Vec3(0.8, 0.1, 0), 0.15, M_PI / 2);  // mis-measured by 22 cm
  MarkerDetectorOptions det;
  det.dictionary = "DICT_4X4_50";
  auto markers = DetectMarkers(r.image, det);
  ASSERT_TRUE(markers.ok());
  CameraPoseOptions strict;
  strict.reject_inconsistent_markers = false;
  auto pose = EstimateCameraPose(*markers, wrong, Kinect(), strict);
  ASSERT_FALSE(pose.ok());
  EXPECT_NE(pose.status().message().find("RMS reprojection error"), std::string::npos) << pose.status().message();

  // By default the one inconsistent marker is left out and reported.
  pose = EstimateCameraPose(*markers, wrong, Kinect(), CameraPoseOptions{});
  ASSERT_TRUE(pose.ok()) << pose.status().ToString();
  EXPECT_EQ(pose->rejected_ids, std::vector<int>{1});
  EXPECT_EQ(pose->marker_ids, (std::vector<int>{0, 2, 3}));
  EXPECT_LT((pose->world_from_camera.translation - r.world_from_camera.translation).norm(), 5e-3);

  // With only 3 markers, one wrong cannot be singled out (2 left): refused.
  std::vector<MarkerDetection> three;
  for (const auto& m : *markers)
    if (m.id != 3) three.push_back(m);
  pose = EstimateCameraPose(three, wrong, Kinect(), CameraPoseOptions{});
  ASSERT_FALSE(pose.ok());
  EXPECT_NE(pose.status().message().find("RMS reprojection error"), std::string::npos) << pose.status().message();
}

// The `closecap camera-pose` command end to end: files in, 4x4 out.
TEST(CameraPose, CommandWritesWorldFromCamera) {
  const MarkerLayout layout = FloorLayout();
  const Rigid3 truth = CameraAt(1.5, 55, -100);
  const Render r = RenderFloor(layout, {0, 1, 2, 3}, truth, 13);
  const fs::path dir = fs::temp_directory_path() / ("closecap_world_pose_cmd_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  cv::Mat img(r.image.height, r.image.width, CV_8U, const_cast<uint8_t*>(r.image.pixels.data()));
  ASSERT_TRUE(cv::imwrite((dir / "frame.png").string(), img));
  ASSERT_TRUE(WriteFileAtomic(dir / "intrinsics.yaml", IntrinsicsToYaml(Kinect())).ok());
  ASSERT_TRUE(WriteFileAtomic(dir / "layout.yaml",
                              "dictionary: DICT_4X4_50\nmarker_size: 0.15\nmarkers:\n"
                              "  - {id: 0, center: [0, 0, 0]}\n  - {id: 1, center: [0.6, 0, 0], yaw_deg: 90}\n"
                              "  - {id: 2, center: [0, 0.5, 0], yaw_deg: -30}\n"
                              "  - {id: 3, center: [0.6, 0.5, 0], yaw_deg: 180}\n")
                  .ok());
  const std::string cmd = std::string(CLOSECAP_BIN_DIR) + "/closecap camera-pose " + (dir / "frame.png").string() +
                          " --layout " + (dir / "layout.yaml").string() + " --intrinsics " +
                          (dir / "intrinsics.yaml").string() + " -o " + (dir / "pose.txt").string() + " > " +
                          (dir / "stdout.txt").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream in(dir / "pose.txt");
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line.rfind("# world_from_camera", 0), 0u) << line;
  Mat4 m;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) in >> m(i, j);
  ASSERT_TRUE(in.good());
  const Rigid3 est = Rigid3::FromMatrix(m);
  EXPECT_LT((est.translation - truth.translation).norm(), 3e-3);
  EXPECT_LT(RotationErrorDeg(est.rotation, truth.rotation), 0.5);
  auto text = ReadFile(dir / "pose.txt");
  ASSERT_TRUE(text.ok());
  EXPECT_NE(text->find("# rms_reprojection_px: "), std::string::npos);
  EXPECT_NE(text->find("# markers_used: 0 1 2 3"), std::string::npos) << *text;

  // A missing layout names the file and fails.
  const std::string bad = std::string(CLOSECAP_BIN_DIR) + "/closecap camera-pose " + (dir / "frame.png").string() +
                          " --layout " + (dir / "nope.yaml").string() + " --intrinsics " +
                          (dir / "intrinsics.yaml").string() + " -o " + (dir / "pose2.txt").string() + " 2> " +
                          (dir / "stderr.txt").string();
  EXPECT_NE(std::system(bad.c_str()), 0);
  auto err = ReadFile(dir / "stderr.txt");
  EXPECT_NE(err->find("nope.yaml does not exist"), std::string::npos) << *err;
  EXPECT_FALSE(fs::exists(dir / "pose2.txt"));
  fs::remove_all(dir);
}

TEST(Layout, YamlErrorsNameTheFileAndEntry) {
  const fs::path dir = fs::temp_directory_path() / ("closecap_world_layout_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  ASSERT_TRUE(WriteFileAtomic(dir / "a.yaml", "markers:\n  - {id: 0, center: [0, 0, 0]}\n").ok());
  auto r = ReadMarkerLayoutYaml(dir / "a.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("a.yaml: markers[0]: needs `size`"), std::string::npos) << r.status().message();
  ASSERT_TRUE(WriteFileAtomic(dir / "b.yaml", "markers:\n  - {id: 4, corners: [[0,0,0],[0.1,0,0],[0.1,0.3,0],[0,0.1,0]]}\n").ok());
  r = ReadMarkerLayoutYaml(dir / "b.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("marker 4 is not square"), std::string::npos) << r.status().message();
  ASSERT_TRUE(WriteFileAtomic(dir / "c.yaml", "intrinsics: [1,2]\n").ok());
  auto k = ReadIntrinsicsYaml(dir / "c.yaml");
  ASSERT_FALSE(k.ok());
  EXPECT_NE(k.status().message().find("c.yaml: missing key `fx`"), std::string::npos) << k.status().message();
  fs::remove_all(dir);
}

TEST(Intrinsics, YamlRoundTrip) {
  CameraIntrinsics k = Kinect();
  k.distortion = {0.1, -0.2, 0.001, 0.002, 0.05};
  const fs::path p = fs::temp_directory_path() / ("closecap_world_intrinsics_" + std::to_string(::getpid()) + ".yaml");
  ASSERT_TRUE(WriteFileAtomic(p, IntrinsicsToYaml(k)).ok());
  auto r = ReadIntrinsicsYaml(p);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_DOUBLE_EQ(r->fx, 525);
  EXPECT_DOUBLE_EQ(r->cy, 239.5);
  EXPECT_EQ(r->distortion, k.distortion);
  fs::remove(p);
}

// --- ChArUco calibration on synthetic renders with known intrinsics -------------

TEST(Charuco, CalibrationRecoversFocalLengthWithin1Percent) {
  CharucoBoardSpec spec;  // 5 x 7 squares, 40 mm squares, 20 mm markers, DICT_6X6_250
  spec.square_length_m = 0.04;
  spec.marker_length_m = 0.028;
  CameraIntrinsics truth = Kinect();
  truth.fx = 531.0;
  truth.fy = 528.0;
  truth.cx = 322.0;
  truth.cy = 236.0;
  const std::vector<GrayImage> frames = test::CharucoFrames(spec, truth, 42);
  CharucoCalibrationOptions opt;
  auto cal = CalibrateFromCharuco(frames, spec, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().ToString();
  const auto& k = cal->intrinsics;
  std::printf("[ measured ] charuco: %d frames, rms %.3f px, fx %.2f (true %.1f, %.3f %%), fy %.2f (%.3f %%), "
              "cx %.2f (%.1f), cy %.2f (%.1f)\n",
              cal->frames_used, cal->rms_px, k.fx, truth.fx, 100 * std::abs(k.fx / truth.fx - 1), k.fy,
              100 * std::abs(k.fy / truth.fy - 1), k.cx, truth.cx, k.cy, truth.cy);
  EXPECT_EQ(cal->frames_used, 12);
  EXPECT_LT(std::abs(k.fx / truth.fx - 1), 0.01);
  EXPECT_LT(std::abs(k.fy / truth.fy - 1), 0.01);
  EXPECT_LT(std::abs(k.cx - truth.cx), 1.5);
  EXPECT_LT(std::abs(k.cy - truth.cy), 1.5);
  // Measured 0.085 px; with OpenCV 4.6's interpolated corners unrefined it was
  // 1.06 px (a ~0.5 px offset) and cx/cy were 1-3 px off.
  EXPECT_LT(cal->rms_px, 0.3);

  // The command on the same frames as PNG files.
  const fs::path dir = fs::temp_directory_path() / ("closecap_world_charuco_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::string cmd = std::string(CLOSECAP_BIN_DIR) + "/closecap calibrate-charuco";
  for (size_t i = 0; i < frames.size(); ++i) {
    const fs::path f = dir / ("frame" + std::to_string(i) + ".png");
    cv::Mat m(frames[i].height, frames[i].width, CV_8U, const_cast<uint8_t*>(frames[i].pixels.data()));
    ASSERT_TRUE(cv::imwrite(f.string(), m));
    cmd += " " + f.string();
  }
  cmd += " --squares-x 5 --squares-y 7 --square 0.04 --marker 0.028 --dict DICT_6X6_250 -o " +
         (dir / "intrinsics.yaml").string() + " > " + (dir / "stdout.txt").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto from_cmd = ReadIntrinsicsYaml(dir / "intrinsics.yaml");
  ASSERT_TRUE(from_cmd.ok()) << from_cmd.status().ToString();
  EXPECT_NEAR(from_cmd->fx, k.fx, 1e-3);  // same frames (PNG is lossless), same result
  EXPECT_NEAR(from_cmd->cy, k.cy, 1e-3);
  fs::remove_all(dir);

  // Too few frames is a clear error.
  std::vector<GrayImage> two(frames.begin(), frames.begin() + 2);
  auto few = CalibrateFromCharuco(two, spec, opt);
  ASSERT_FALSE(few.ok());
  EXPECT_NE(few.status().message().find("only 2 of 2 frames"), std::string::npos) << few.status().message();
}

}  // namespace
