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

inline cv::Mat AsMat(const GrayImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC1, const_cast<std::uint8_t*>(image.pixels.data()));
}

}  // namespace closecap::world::internal
