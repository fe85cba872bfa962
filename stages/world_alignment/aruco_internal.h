// Internal to stages/world_alignment: OpenCV-facing helpers shared by the .cpp
// files. Do not include from public headers.
#pragma once

#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "pipeline/status.h"
#include "stages/world_alignment/aruco.h"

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

inline cv::Mat AsMat(const GrayImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<std::uint8_t*>(image.pixels.data()));
}

}  // namespace closecap::world::internal
