// Test helpers: synthetic camera images of ArUco markers and ChArUco boards,
// rendered by exact homographies with 4x supersampling, blur and noise.
#pragma once

#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/core.hpp>

#include <array>
#include <random>
#include <vector>

#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap::world::test {

// world_from_camera for a camera at `eye` looking at `target`, world up +z.
Rigid3 LookAt(const Vec3& eye, const Vec3& target, const Vec3& up = Vec3::UnitZ());

// A grey background with texture and noise, the size of the intrinsics.
cv::Mat Background(const CameraIntrinsics& k, std::mt19937& rng);

// Draws the CV_32F `texture` into the CV_32F `image`: texel (u, v) covers the
// plane patch origin + [u, u+1] * ex + [v, v+1] * ey (ex, ey: world step per texel).
// Nearest-texel sampling at ss x ss samples per image pixel, area-averaged, so
// edges are exact and anti-aliased. Pinhole, no distortion.
void RenderPlanarTexture(const cv::Mat& texture, const Vec3& origin, const Vec3& ex, const Vec3& ey,
                         const CameraIntrinsics& k, const Rigid3& world_from_camera, cv::Mat* image, int ss = 4);

// Draws marker `id` (with a white quiet zone of one module each side) so that its
// 4 corners land on `corners_world` (detector order).
void RenderMarker(const cv::aruco::Dictionary& dict, int id, const std::array<Vec3, 4>& corners_world,
                  const CameraIntrinsics& k, const Rigid3& world_from_camera, cv::Mat* image);

// Blur (Gaussian sigma) + Gaussian noise (sigma, grey levels), then to GrayImage.
GrayImage Finish(const cv::Mat& image, double blur_sigma, double noise_sigma, std::mt19937& rng);

// Texture of a ChArUco board (CV_8U, 255 white / 0 black), `ppm` texels per
// metre, drawn from the board's own object points; texel (u, v) is the board
// point ((u + 0.5) / ppm, (v + 0.5) / ppm, 0).
cv::Mat CharucoTexture(const cv::aruco::CharucoBoard& board, double ppm);

// 12 renders of a ChArUco board (spec: CharucoBoardSpec fields) seen by a
// camera with intrinsics `truth` from 0.45-0.51 m at 25-37 deg tilt, blur 0.6
// px, noise 2 grey levels: the frames of the calibration tests.
std::vector<GrayImage> CharucoFrames(const CharucoBoardSpec& spec, const CameraIntrinsics& truth, uint32_t seed,
                                     int count = 12);

}  // namespace closecap::world::test
