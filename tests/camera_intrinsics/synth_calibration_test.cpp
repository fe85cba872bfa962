// The simulator's imperfect Kinect (tools/synth/calibration.h) against the
// pipeline's lens model and the camera_intrinsics estimators:
//  - the renderer's distortion and the pipeline's undistortion (stages/scan_fusion/lens.h)
//    are inverse to each other (a distorted projection maps back within 0.05 px);
//  - ChArUco frames of a camera_calibration recording rendered with drawn true
//    intrinsics, radial distortion, depth scale error and registration shift:
//    CalibrateFromCharuco recovers fx, fy within 0.5 %, k1 within 0.02, and
//    EstimateDepthScale the depth scale within 0.2 % (and the registration shift).
// Experiments (not for CI): CLOSECAP_SYNTH_CALIB_SEED / _FRAMES / _TILT / _TILT0 / _K1 / _K2 / _SPREAD change the
// scene, _NOCOLOUR / _CORR the focal search (docs/world_frame.md lists the measured spread over seeds).
#include <gtest/gtest.h>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "stages/camera_intrinsics/depth_scale.h"
#include "stages/scan_fusion/lens.h"
#include "stages/world_alignment/camera.h"
#include "tools/synth/calibration.h"
#include "tools/synth/render.h"
#include "tools/synth/scene.h"

namespace closecap {
namespace {

synth::Scene Scene() {
  auto s = synth::LoadScene(std::string(CLOSECAP_SOURCE_DIR) + "/configs/scenes/s01.yaml");
  EXPECT_TRUE(s.ok()) << s.status().message();
  synth::Scene scene = *s;
  // The spec's bounds (docs/synth_scene.md).
  scene.kinect.true_focal_error = 0.03;
  scene.kinect.true_principal_error_px = 8;
  scene.kinect.distortion_k1 = {0.1, 0.2};
  scene.kinect.distortion_k2 = {-0.1, 0.1};
  scene.kinect.depth_scale_error = {0.005, 0.01};
  scene.kinect.registration_px = {1, 2};
  auto& cc = scene.camera_calibration;
  cc.frames = 16;
  cc.squares_x = 5;
  cc.squares_y = 7;
  cc.square_length_m = 0.04;
  cc.marker_length_m = 0.028;
  cc.dictionary = "DICT_6X6_250";
  cc.center_m = Vec3(0.5, 0.0, 0.0);
  return scene;
}

TEST(SynthKinectLens, UndistortionInvertsTheRenderersDistortion) {
  synth::Scene scene = Scene();
  for (uint64_t seed : {1, 2, 3, 101}) {
    const synth::KinectTruth t = synth::DrawKinectTruth(scene.kinect, seed);
    ASSERT_FALSE(t.Pinhole());
    const std::vector<double> d = {t.k1, t.k2, 0, 0, 0};
    double worst = 0;
    // Camera points over the whole image (and a little beyond).
    for (double u = -20; u <= 660; u += 20)
      for (double v = -20; v <= 500; v += 20) {
        const Eigen::Vector2d x((u - t.cx) / t.fx, (v - t.cy) / t.fy);  // undistorted normalised
        Eigen::Vector2d px;
        ASSERT_TRUE(t.ProjectCamera(Vec3(x.x(), x.y(), 1.0), &px));
        // Pipeline: distorted pixel -> undistorted ray -> pinhole pixel.
        const Eigen::Vector2d ray = lens::PixelRay(t.fx, t.fy, t.cx, t.cy, d, px.x(), px.y());
        const Eigen::Vector2d back(t.fx * ray.x() + t.cx, t.fy * ray.y() + t.cy);
        worst = std::max(worst, (back - Eigen::Vector2d(u, v)).norm());
        // And the pipeline's forward model equals the simulator's.
        const Eigen::Vector2d fwd = lens::ProjectPoint(t.fx, t.fy, t.cx, t.cy, d, x.x(), x.y(), 1.0);
        EXPECT_LT((fwd - px).norm(), 1e-9);
        // The simulator's own inverse.
        const Eigen::Vector2d xs = t.Undistort(Eigen::Vector2d((px.x() - t.cx) / t.fx, (px.y() - t.cy) / t.fy));
        EXPECT_LT((xs - x).norm() * t.fx, 1e-6);
      }
    std::printf("[ measured ] seed %llu: k1 %.4f k2 %.4f, worst undistortion error %.2e px\n",
                static_cast<unsigned long long>(seed), t.k1, t.k2, worst);
    EXPECT_LT(worst, 0.05);
  }
}

TEST(SynthKinectLens, NoErrorKeysMeanTheNominalPinhole) {
  auto s = synth::LoadScene(std::string(CLOSECAP_SOURCE_DIR) + "/configs/scenes/s01.yaml");
  ASSERT_TRUE(s.ok());
  EXPECT_FALSE(synth::HasKinectErrors(s->kinect));
  const synth::KinectTruth t = synth::DrawKinectTruth(s->kinect, s->seed);
  EXPECT_TRUE(t.Pinhole());
  EXPECT_EQ(t.fx, s->kinect.fx);
  EXPECT_EQ(t.cy, s->kinect.cy);
  EXPECT_EQ(t.depth_scale_error, 0.0);
  EXPECT_EQ(s->camera_calibration.frames, 0);
}

struct Rendered {
  std::vector<world::GrayImage> grey;
  std::vector<std::vector<uint16_t>> depth;
  std::vector<Rigid3> poses;
};

Rendered RenderCalibration(const synth::Scene& scene, const synth::KinectTruth& truth) {
  Rendered out;
  auto r = synth::KinectRenderer::Create(scene.kinect, scene.floor, truth, &scene.camera_calibration);
  EXPECT_TRUE(r.ok()) << r.status().message();
  if (!r.ok()) return out;
  out.poses = synth::CalibrationViews(scene.camera_calibration, scene.kinect, (*r)->WorldFromBoard(), scene.seed);
  for (size_t i = 0; i < out.poses.size(); ++i) {
    synth::KinectFrame f = (*r)->Render({}, out.poses[i], 5000 + i);
    cv::Mat rgb(f.height, f.width, CV_8UC3, f.rgb.data()), grey;
    cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
    world::GrayImage g;
    g.width = f.width;
    g.height = f.height;
    g.pixels.assign(grey.data, grey.data + grey.total());
    out.grey.push_back(std::move(g));
    out.depth.push_back(f.depth_mm);
  }
  return out;
}

world::CharucoBoardSpec Board(const synth::CameraCalibrationOptions& cc) {
  world::CharucoBoardSpec b;
  b.squares_x = cc.squares_x;
  b.squares_y = cc.squares_y;
  b.square_length_m = cc.square_length_m;
  b.marker_length_m = cc.marker_length_m;
  b.dictionary = cc.dictionary;
  return b;
}

TEST(SynthKinectCalibration, RecoversTrueIntrinsicsDistortionAndDepthScale) {
  synth::Scene scene = Scene();
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_SEED")) scene.seed = std::strtoull(e, nullptr, 10);
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_TILT")) scene.camera_calibration.tilt_deg[1] = std::atof(e);
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_TILT0")) scene.camera_calibration.tilt_deg[0] = std::atof(e);
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_FRAMES")) scene.camera_calibration.frames = std::atoi(e);
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_K2")) scene.kinect.distortion_k2 = {-std::atof(e), std::atof(e)};
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_SS")) scene.kinect.supersample = std::atoi(e);
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_K1")) scene.kinect.distortion_k1 = {std::atof(e), std::atof(e)};
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_SPREAD")) scene.camera_calibration.spread = std::atof(e);
  const synth::KinectTruth truth = synth::DrawKinectTruth(scene.kinect, scene.seed);
  Rendered r = RenderCalibration(scene, truth);
  ASSERT_EQ(r.grey.size(), static_cast<size_t>(scene.camera_calibration.frames));

  // The rendered board corners are where the true (distorted) camera projects them.
  {
    auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_6X6_250);
    auto board = cv::aruco::CharucoBoard::create(5, 7, 0.04f, 0.028f, dict);
    auto rr = synth::KinectRenderer::Create(scene.kinect, scene.floor, truth, &scene.camera_calibration);
    ASSERT_TRUE(rr.ok());
    const Rigid3 wb = (*rr)->WorldFromBoard();
    double sum = 0, worst = 0;
    int n = 0;
    for (size_t f = 0; f < r.grey.size(); ++f) {
      cv::Mat img(r.grey[f].height, r.grey[f].width, CV_8U, r.grey[f].pixels.data());
      std::vector<std::vector<cv::Point2f>> corners;
      std::vector<int> ids;
      cv::aruco::detectMarkers(img, dict, corners, ids);
      if (ids.empty()) continue;
      cv::Mat cc, ci;
      if (cv::aruco::interpolateCornersCharuco(corners, ids, img, board, cc, ci) < 4) continue;
      cv::cornerSubPix(img, cc, cv::Size(4, 4), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::MAX_ITER | cv::TermCriteria::EPS, 100, 0.001));
      for (int i = 0; i < cc.rows; ++i) {
        const cv::Point3f& bp = board->chessboardCorners[ci.at<int>(i)];
        const Eigen::Vector2d p = synth::KinectRenderer::Project(truth, r.poses[f], wb * Vec3(bp.x, bp.y, bp.z));
        const cv::Point2f d = cc.at<cv::Point2f>(i);
        const double e = std::hypot(p.x() - d.x, p.y() - d.y);
        sum += e;
        worst = std::max(worst, e);
        ++n;
      }
    }
    std::printf("[ measured ] rendered ChArUco corners vs true projection: %d corners, mean %.3f px, worst %.3f px\n",
                n, sum / std::max(1, n), worst);
    ASSERT_GT(n, 200);
    EXPECT_LT(sum / n, 0.05);  // supersampled board frames (camera_calibration.supersample 2)
    EXPECT_LT(worst, 0.6);
  }

  world::CharucoCalibrationOptions copt;
  copt.estimate_distortion = true;
  auto cal = world::CalibrateFromCharuco(r.grey, Board(scene.camera_calibration), copt);
  ASSERT_TRUE(cal.ok()) << cal.status().ToString();
  const auto& k = cal->intrinsics;
  ASSERT_GE(k.distortion.size(), 2u);
  std::printf("[ measured ] calibration: %d frames, RMS %.3f px; fx %.2f (true %.2f, nominal %.1f), fy %.2f (%.2f), "
              "cx %.2f (%.2f), cy %.2f (%.2f), k1 %.4f (%.4f), k2 %.4f (%.4f)\n",
              cal->frames_used, cal->rms_px, k.fx, truth.fx, scene.kinect.fx, k.fy, truth.fy, k.cx, truth.cx, k.cy,
              truth.cy, k.distortion[0], truth.k1, k.distortion[1], truth.k2);
  EXPECT_LT(std::abs(k.fx / truth.fx - 1), 0.005);
  EXPECT_LT(std::abs(k.fy / truth.fy - 1), 0.005);
  EXPECT_LT(std::abs(k.cx - truth.cx), 2.0);
  EXPECT_LT(std::abs(k.cy - truth.cy), 2.0);
  EXPECT_LT(std::abs(k.distortion[0] - truth.k1), 0.02);

  world::DepthScaleOptions dopt;
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_NOCOLOUR")) dopt.focal_colour_term = false;
  if (const char* e = std::getenv("CLOSECAP_SYNTH_CALIB_CORR")) dopt.depth_correlation_px = std::atof(e);
  if (std::getenv("CLOSECAP_SYNTH_CALIB_NOREFINE")) dopt.refine_focal = false;
  world::CameraIntrinsics kd = k;
  if (std::getenv("CLOSECAP_SYNTH_CALIB_TRUEK")) {  // experiment: the depth side alone, with the true intrinsics
    kd.fx = truth.fx, kd.fy = truth.fy, kd.cx = truth.cx, kd.cy = truth.cy;
    kd.distortion = {truth.k1, truth.k2, 0, 0, 0};
  }
  auto est = world::EstimateDepthScale(r.grey, r.depth, kd, Board(scene.camera_calibration), copt.detector, dopt);
  ASSERT_TRUE(est.ok()) << est.status().ToString();
  const double true_scale = 1.0 + truth.depth_scale_error;
  std::printf("[ measured ] depth scale: %.5f +- %.5f (true %.5f, error %.3f %%), registration (%.2f, %.2f) px "
              "(true %.2f, %.2f), %d frames, %d pixels, residual %.2f mm; focal factor %.5f: fx %.2f (error %.3f %%, "
              "colour calibration %.3f %%)\n",
              est->scale, est->scale_sigma, true_scale, 100 * (est->scale / true_scale - 1), est->registration_px.x(),
              est->registration_px.y(), truth.registration_px.x(), truth.registration_px.y(), est->frames_used,
              est->pixels_used, est->residual_rms_mm, est->focal_factor, k.fx * est->focal_factor,
              100 * (k.fx * est->focal_factor / truth.fx - 1), 100 * (k.fx / truth.fx - 1));
  EXPECT_LT(std::abs(est->scale / true_scale - 1), 0.002);
  EXPECT_NEAR(est->depth_scale, 0.001 * true_scale, 2e-6);
  EXPECT_LT((est->registration_px - truth.registration_px).norm(), 0.8);
  EXPECT_EQ(est->focal_factor, 1.0);  // refine_focal is off by default (depth_scale.h)
}

}  // namespace
}  // namespace closecap
