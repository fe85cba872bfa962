// Kinect renderer against physics: OpenCV finds the drawn ArUco markers where
// the camera model projects them; depth noise on a flat floor matches the
// axial model; grazing angles give no reading.
#include <gtest/gtest.h>

#include <opencv2/aruco.hpp>
#include <opencv2/imgproc.hpp>

#include "tools/synth/render.h"
#include "tools/synth/scene.h"

namespace closecap::synth {
namespace {

Scene LoadSample() {
  auto s = LoadScene(std::string(CLOSECAP_SOURCE_DIR) + "/configs/scenes/s01.yaml");
  EXPECT_TRUE(s.ok()) << s.status().message();
  return *s;
}

TEST(KinectRenderer, ArucoDetectorFindsAllMarkersWithinOnePixelOfTruth) {
  Scene scene = LoadSample();
  auto r = KinectRenderer::Create(scene.kinect, scene.floor);
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  params->cornerRefinementWinSize = 3;  // markers are 25-80 px: a 5 px window reaches the inner bits
  double worst = 0.0;
  int checked = 0;
  for (size_t v = 0; v < scene.world_scan.views.size(); ++v) {
    Rigid3 pose = LookAt(scene.world_scan.views[v].eye, scene.world_scan.views[v].target);
    KinectFrame f = (*r)->Render({}, pose, 1000 + v);
    cv::Mat rgb(f.height, f.width, CV_8UC3, f.rgb.data()), grey;
    cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::aruco::detectMarkers(grey, dict, corners, ids, params);
    ASSERT_EQ(ids.size(), 4u) << "view " << v;
    for (size_t i = 0; i < ids.size(); ++i) {
      int index = -1;
      for (size_t m = 0; m < scene.floor.markers.size(); ++m)
        if (scene.floor.markers[m].id == ids[i]) index = static_cast<int>(m);
      ASSERT_GE(index, 0) << "unexpected id " << ids[i];
      auto truth = (*r)->MarkerCorners(index);
      for (int c = 0; c < 4; ++c) {
        Eigen::Vector2d p = KinectRenderer::Project(scene.kinect, pose, truth[c]);
        double e = std::hypot(p.x() - corners[i][c].x, p.y() - corners[i][c].y);
        worst = std::max(worst, e);
        ++checked;
        EXPECT_LT(e, 1.0) << "view " << v << " marker " << ids[i] << " corner " << c << " truth " << p.transpose()
                          << " detected " << corners[i][c].x << " " << corners[i][c].y;
      }
    }
  }
  EXPECT_EQ(checked, 4 * 4 * static_cast<int>(scene.world_scan.views.size()));
  std::printf("worst corner error %.3f px over %d corners\n", worst, checked);
}

// Floor seen straight down from `height`: every pixel has incidence ~0 and
// true depth = height, so the spread of (measured - true) is the model's.
void CheckFlatFloorNoise(double height) {
  Scene scene = LoadSample();
  // No markers in view: they are far away from this patch of floor.
  auto r = KinectRenderer::Create(scene.kinect, scene.floor);
  ASSERT_TRUE(r.ok());
  const Vec3 target(0.5, 0.0, 0.0);  // the markers lie flat in the same plane
  Rigid3 pose = LookAt(target + Vec3(0.0001, 0, height), target);
  const auto& k = scene.kinect;
  double sum = 0, sum2 = 0;
  int n = 0, missing = 0;
  for (int frame = 0; frame < 3; ++frame) {
    KinectFrame f = (*r)->Render({}, pose, 77 + frame);
    for (int y = 140; y < 340; ++y)
      for (int x = 220; x < 420; ++x) {
        size_t i = static_cast<size_t>(y) * f.width + x;
        ASSERT_NEAR(f.true_depth_m[i], height, 2e-3);
        if (f.depth_mm[i] == 0) { ++missing; continue; }
        double e = f.depth_mm[i] * 1e-3 - f.true_depth_m[i];
        sum += e;
        sum2 += e * e;
        ++n;
      }
  }
  double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  double sigma = k.sigma_a_m + k.sigma_b * (height - k.sigma_z0_m) * (height - k.sigma_z0_m);
  double step = height * height / (k.subpixel * k.ir_focal_px * k.baseline_m);  // disparity quantisation
  double expected = std::sqrt(sigma * sigma + step * step / 12.0);
  std::printf("z %.2f m: measured sd %.2f mm, model sigma_z %.2f mm (with quantisation %.2f mm), bias %.2f mm\n",
              height, sd * 1e3, sigma * 1e3, expected * 1e3, mean * 1e3);
  EXPECT_EQ(missing, 0);
  EXPECT_NEAR(sd, expected, 0.2 * expected);
  EXPECT_NEAR(sd, sigma, 0.2 * sigma);  // quantisation adds < 20 % at these ranges
  EXPECT_LT(std::abs(mean), 0.3 * sigma + 0.5e-3);
}

TEST(KinectRenderer, DepthNoiseOnFlatFloorMatchesAxialModelAt1m) { CheckFlatFloorNoise(1.0); }
TEST(KinectRenderer, DepthNoiseOnFlatFloorMatchesAxialModelAt2m) { CheckFlatFloorNoise(2.0); }

TEST(KinectRenderer, NoDepthAtGrazingAnglesOrBeyondTheFloor) {
  Scene scene = LoadSample();
  auto r = KinectRenderer::Create(scene.kinect, scene.floor);
  ASSERT_TRUE(r.ok());
  // Camera 0.3 m above the floor looking almost horizontally.
  Rigid3 pose = LookAt(Vec3(-0.6, 0, 0.3), Vec3(1.5, 0, 0.15));
  KinectFrame f = (*r)->Render({}, pose, 5);
  int grazing = 0, grazing_valid = 0, steep_valid = 0, steep = 0;
  const double max_theta = scene.kinect.max_incidence_deg * M_PI / 180.0;
  for (int y = 0; y < f.height; ++y)
    for (int x = 0; x < f.width; ++x) {
      size_t i = static_cast<size_t>(y) * f.width + x;
      double z = f.true_depth_m[i];
      if (z <= 0 || z > scene.kinect.max_range_m || z < scene.kinect.min_range_m) continue;
      Vec3 ray((x - scene.kinect.cx) / scene.kinect.fx, (y - scene.kinect.cy) / scene.kinect.fy, 1.0);
      Vec3 n_cam = pose.rotation.conjugate() * Vec3::UnitZ();
      double theta = std::acos(std::abs(n_cam.dot(ray.normalized())));
      if (theta > max_theta + 0.01) {
        ++grazing;
        grazing_valid += f.depth_mm[i] != 0;
      } else if (theta < max_theta - 0.05) {
        ++steep;
        steep_valid += f.depth_mm[i] != 0;
      }
    }
  ASSERT_GT(grazing, 1000);
  ASSERT_GT(steep, 1000);
  EXPECT_EQ(grazing_valid, 0);
  EXPECT_GT(steep_valid, 0.95 * steep);
}

}  // namespace
}  // namespace closecap::synth
