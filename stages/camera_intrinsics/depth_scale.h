// Depth scale of the Kinect from the ChArUco calibration frames: the board's
// pose from the colour image (PnP with the calibrated intrinsics and lens
// distortion) predicts the depth of every pixel inside the board; the depth
// image reports it in device units. One least-squares fit over all frames
//   z_board(u, v) = a * z_reported(u, v) + g(u, v) . (dx, dy)
// (g: the predicted depth's image gradient) gives the depth scale
// depth_unit_m * a (metres per unit: true z = reported * a) and the depth/colour
// registration shift (dx, dy) px (depth pixel (u, v) holds the depth of colour
// pixel (u - dx, v - dy)). The uncertainty is the spread of the per-frame scales.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/status.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap::world {

struct DepthScaleOptions {
  double depth_unit_m = 0.001;    // the nominal metres per unit (kinect/intrinsics.yaml depth_scale)
  int min_corners = 8;            // ChArUco corners a frame needs for its board pose
  int min_pixels_per_frame = 500; // valid depth pixels inside the board a frame needs
  int min_frames = 3;             // frames with a board pose and depth
  double outlier_mm = 8.0;        // residuals beyond this (after a first fit) are dropped
  bool estimate_registration = true;
  // Also search the focal length factor (fx, fy x phi, phi in 1 +- focal_search) under which the
  // board planes from the colour image agree best with the depth images; the depth scale is
  // given for it (a focal error moves the PnP board distance, and the scale, by about as much).
  // Off by default: measured on simulated recordings the depth holds little information on the
  // focal length (phi stays within 0.2 % of 1 and does not beat the colour calibration).
  bool refine_focal = false;
  double focal_search = 0.02;
  // The search minimises depth residuals^2 / (rms^2 * depth_correlation_px^2) (the depth noise is
  // correlated over about that many pixels per side) + with focal_colour_term the corners'
  // reprojection^2 / (their RMS^2) under each focal factor.
  double depth_correlation_px = 6.0;
  bool focal_colour_term = true;
  Status Check() const;
};

struct DepthScaleEstimate {
  double scale = 1.0;             // a: true z = reported z * a
  double scale_sigma = 0.0;       // standard error of a (per-frame spread / sqrt(frames))
  double depth_scale = 0.001;     // depth_unit_m * a, metres per unit
  double depth_scale_sigma = 0.0;
  Eigen::Vector2d registration_px{0, 0};
  double focal_factor = 1.0;      // phi (1 without refine_focal): the depth's focal length is fx * phi
  int frames_used = 0;
  int pixels_used = 0;
  double residual_rms_mm = 0.0;
  std::vector<double> frame_scales;  // per used frame (global registration)
  std::vector<int> frames;           // indices into the input of the used frames
};

// `depth[i]` is frame i's depth image (row-major, the colour image's size, 0 = no reading).
Result<DepthScaleEstimate> EstimateDepthScale(const std::vector<GrayImage>& colour,
                                              const std::vector<std::vector<uint16_t>>& depth,
                                              const CameraIntrinsics& intrinsics, const CharucoBoardSpec& board,
                                              const MarkerDetectorOptions& detector, const DepthScaleOptions& options);

}  // namespace closecap::world
