// The simulated Kinect's true optics (drawn per session around the nominal
// intrinsics of the scene) and the ChArUco board of a camera_calibration
// recording.
//
// Truth: fx, fy, cx, cy; radial distortion k1, k2 of the colour camera
// (Brown/OpenCV: x_d = x (1 + k1 r^2 + k2 r^4) in normalised coordinates); a
// depth scale error s (true z = reported z * (1 + s)); a registration shift
// (the registered depth image is shifted by (dx, dy) px against the colour
// image: depth pixel (u, v) holds the depth seen by colour pixel (u - dx, v - dy)).
// kinect/intrinsics.yaml holds the nominal values only, gt/scene.json the truth.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <vector>

#include "pipeline/geometry.h"
#include "tools/synth/scene.h"

namespace closecap::synth {

struct KinectTruth {
  double fx = 525.0, fy = 525.0, cx = 319.5, cy = 239.5;
  double k1 = 0.0, k2 = 0.0;
  double depth_scale_error = 0.0;       // s: true z = reported z * (1 + s)
  Eigen::Vector2d registration_px{0, 0};  // (dx, dy)

  // True when the colour camera is an exact pinhole and depth is registered exactly.
  bool Pinhole() const { return k1 == 0.0 && k2 == 0.0 && registration_px.x() == 0.0 && registration_px.y() == 0.0; }
  // Normalised undistorted <-> distorted (image) coordinates.
  Eigen::Vector2d Distort(const Eigen::Vector2d& x) const;
  Eigen::Vector2d Undistort(const Eigen::Vector2d& xd) const;  // fixed-point iteration, < 1e-12
  // Pixel of a camera-frame point (with distortion); false behind the camera.
  bool ProjectCamera(const Vec3& p_cam, Eigen::Vector2d* pixel) const;
};

// The nominal values (no error) of `k`.
KinectTruth NominalTruth(const KinectOptions& k);
// Draws the session's truth from the scene's error keys; streams
// Rng(seed, "kinect_truth/intrinsics" | "kinect_truth/distortion" |
// "kinect_truth/depth_scale" | "kinect_truth/registration"). All error keys
// zero => NominalTruth(k).
KinectTruth DrawKinectTruth(const KinectOptions& k, uint64_t seed);
// True when any of the error keys is on.
bool HasKinectErrors(const KinectOptions& k);

// gt/scene.json's "kinect" object: fx fy cx cy are the TRUE values; with any
// error key on, also "nominal" {fx fy cx cy}, "distortion" [k1 k2 0 0 0]
// (OpenCV order), "depth_scale_error", "depth_scale" (true metres per
// reported unit of the mm PNG = 0.001 (1 + s)) and "registration_px" [dx, dy].
nlohmann::json KinectGtJson(const KinectOptions& k, const KinectTruth& t, int64_t device_clock_us_at_host_start);

// A ChArUco board texture (8 bit, 255 white, 0 black): texel (u, v) is the
// board point ((u + 0.5) / ppm, (v + 0.5) / ppm, 0) in the board frame of
// cv::aruco::CharucoBoard (objPoints), printed side facing `face` (board frame).
struct CharucoTextureOut {
  int cols = 0, rows = 0;
  std::vector<uint8_t> texture;  // row-major, cols x rows
  double ppm = 0;
  double width_m = 0, height_m = 0;  // squares_x * square, squares_y * square
  Vec3 face{0, 0, -1};
};
Result<CharucoTextureOut> MakeCharucoTexture(const CameraCalibrationOptions& board, double ppm);

// world_from_board of the board lying face up on the floor (board centre at
// center_m, z = floor_z, board x along Rz(yaw) * world x).
Rigid3 WorldFromBoard(const CameraCalibrationOptions& o, const Vec3& face, double floor_z);

// The views of the camera_calibration recording: world_from_camera for each
// frame (deterministic from Rng(seed, "camera_calibration/views")).
std::vector<Rigid3> CalibrationViews(const CameraCalibrationOptions& o, const KinectOptions& k,
                                     const Rigid3& world_from_board, uint64_t seed);

}  // namespace closecap::synth
