// Kinect v1 simulator: z-buffer rasterisation of triangle meshes into a
// registered colour + depth pair.
//
// Colour: the floor with its ArUco markers (cv::aruco::drawMarker bit images,
// sampled in each marker's own frame), shaded objects, anti-aliased by
// supersampling, then a slight optical blur and sensor noise.
// Depth (millimetres, 0 = no reading): the exact z of the nearest surface,
// plus axial noise sigma_z = a + b (z - z0)^2 + incidence term (Nguyen et al.
// 2012), then quantised as the device does (disparity f*b/z in 1/8 px steps);
// no reading at grazing angles, on the far side of depth edges and out of range.
// The camera follows OpenCV: x right, y down, z forward; poses are world_from_camera.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "tools/synth/calibration.h"
#include "tools/synth/mesh.h"
#include "tools/synth/scene.h"

namespace closecap::synth {

struct RenderItem {
  const Mesh* mesh = nullptr;
  Rigid3 world_from_mesh;
  std::shared_ptr<const Mesh> owned;  // keeps a per-frame mesh (the actor) alive; `mesh` points into it
};

struct KinectFrame {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;         // row-major, 3 bytes per pixel
  std::vector<uint16_t> depth_mm;   // row-major, 0 = no reading
  std::vector<float> true_depth_m;  // noise-free z of the visible surface (0 = none), for tests
  std::vector<int16_t> item;        // index of the RenderItem seen at the pixel centre (-1 = floor or nothing)
};

class KinectRenderer {
 public:
  // Builds the marker bit images; fails on an unknown dictionary or a marker id
  // outside it.
  static Result<std::unique_ptr<KinectRenderer>> Create(const KinectOptions& kinect, const FloorOptions& floor);
  // Renders with the device's true optics `truth` (calibration.h: intrinsics,
  // radial distortion of the colour image, depth scale error, depth/colour
  // registration shift) and, when `board` is given, that ChArUco board lying
  // face up on the floor (a camera_calibration recording).
  static Result<std::unique_ptr<KinectRenderer>> Create(const KinectOptions& kinect, const FloorOptions& floor,
                                                        const KinectTruth& truth,
                                                        const CameraCalibrationOptions* board = nullptr);
  ~KinectRenderer();

  // Renders one frame; `noise_key` seeds the frame's noise (see rng.h).
  KinectFrame Render(const std::vector<RenderItem>& items, const Rigid3& world_from_camera, uint64_t noise_key) const;

  // World positions of marker `index`'s corners in the ArUco order (top-left,
  // top-right, bottom-right, bottom-left of the marker image).
  std::array<Vec3, 4> MarkerCorners(int index) const;
  // world_from_marker of marker `index` (x right, y up in the marker image, z out of the floor).
  Rigid3 WorldFromMarker(int index) const;

  // Pixel position of a world point (OpenCV pinhole, no distortion).
  static Eigen::Vector2d Project(const KinectOptions& k, const Rigid3& world_from_camera, const Vec3& world);
  // Pixel position of a world point with the true optics (distortion included).
  static Eigen::Vector2d Project(const KinectTruth& t, const Rigid3& world_from_camera, const Vec3& world);
  const KinectTruth& Truth() const;
  // world_from_board of the ChArUco board (Create with a board), board frame of cv::aruco::CharucoBoard.
  Rigid3 WorldFromBoard() const;

  struct Impl;

 private:
  explicit KinectRenderer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// PNG encodings used in sessions (8-bit RGB, 16-bit grey), maximum compression.
Result<std::string> EncodeColorPng(const KinectFrame& frame);
Result<std::string> EncodeDepthPng(const KinectFrame& frame);

}  // namespace closecap::synth
