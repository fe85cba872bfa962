// Test helpers: synthetic camera images of ArUco markers and ChArUco boards,
// rendered by exact homographies with 4x supersampling, blur and noise.
#pragma once

#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>

#include <array>
#include <random>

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

}  // namespace closecap::world::test
