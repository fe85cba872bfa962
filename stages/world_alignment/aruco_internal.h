// Internal to stages/world_alignment: OpenCV-facing helpers shared by the .cpp
// files. Do not include from public headers.
#pragma once

#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "pipeline/status.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap::world::internal {

// A predefined dictionary by name or a custom one from a readDictionary YAML file.
Result<cv::Ptr<cv::aruco::Dictionary>> LoadDictionary(const std::string& name, const std::string& file);

cv::Ptr<cv::aruco::DetectorParameters> MakeDetectorParameters(const MarkerDetectorOptions& options);

// cornerSubPix on each marker's corners with the per-marker window of
// MarkerDetectorOptions::relative_window (corners from CORNER_REFINE_NONE).
void RefineCornersSubPix(const cv::Mat& grey, int marker_bits, const MarkerDetectorOptions& options,
                         std::vector<std::vector<cv::Point2f>>* corners);

// Edge-line refinement ("lines"): along each side of the marker, the sub-pixel
// position of the strongest dark-to-bright step across the edge (parabolic
// peak of the gradient, bilinear samples every 0.25 px within
// edge_search_modules of the contour), a total-least-squares line through
// those, and each corner as the intersection of its two side lines. Uses only
// the marker's own edges, so a neighbouring marker cannot pull it (as it pulls
// cornerSubPix's window on a tight grid board). false (corners unchanged) when
// a side has too few edge points or a corner would move > edge_max_move_modules.
bool RefineCornersByEdgeLines(const cv::Mat& grey, int marker_bits, const MarkerDetectorOptions& options,
                              std::vector<cv::Point2f>* corners);

// The chessboard corners of a ChArUco board in one image: markers detected
// (CORNER_REFINE_NONE in `params`) and refined by RefineCornersSubPix, corners
// interpolated, and, when at least `min_corners` were found, refined again:
// OpenCV 4.6's interpolated corners sit ~0.5 px off in x and y (measured on
// exact synthetic renders, where cornerSubPix from the same start lands within
// 0.01 px), so cornerSubPix runs once more with a window of a fifth of a
// chessboard square (2-5 px). Returns the number of corners (0: no marker).
// Shared by CalibrateFromCharuco and camera_intrinsics' depth-scale step.
int DetectCharucoCorners(const cv::Mat& grey, const cv::Ptr<cv::aruco::Dictionary>& dict,
                         const cv::Ptr<cv::aruco::DetectorParameters>& params,
                         const cv::Ptr<cv::aruco::CharucoBoard>& board, const CharucoBoardSpec& spec,
                         const MarkerDetectorOptions& detector, int min_corners, cv::Mat* ch_corners,
                         cv::Mat* ch_ids);

inline cv::Mat AsMat(const GrayImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<std::uint8_t*>(image.pixels.data()));
}

}  // namespace closecap::world::internal
