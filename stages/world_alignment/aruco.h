// ArUco marker detection (OpenCV 4.6 contrib aruco behind an Eigen/std API).
//
// Corners come back in OpenCV's order: 0 top-left, 1 top-right, 2 bottom-right,
// 3 bottom-left of the marker as printed (clockwise in the image when the marker
// faces the camera), refined to sub-pixel accuracy by fitting a line to each
// side's edge and intersecting them (MarkerDetectorOptions::refinement): OpenCV's
// default refinement (NONE) is off by up to a pixel (3 px on blurred acute
// corners), which at 1.5 m and 525 px focal length is ~3 mm on the floor.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/status.h"

namespace closecap::world {

// An 8-bit grey image, row-major, `width * height` bytes.
struct GrayImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;
};

// Reads any image OpenCV can decode (PNG, JPEG, ...) and converts it to grey.
Result<GrayImage> ReadGrayImage(const std::filesystem::path& path);

struct MarkerDetection {
  int id = -1;
  // Pixel coordinates (OpenCV convention: integer values at pixel centres).
  std::array<Eigen::Vector2d, 4> corners;
};

struct MarkerDetectorOptions {
  // Predefined dictionary by name: DICT_4X4_50 ... DICT_7X7_1000, DICT_ARUCO_ORIGINAL,
  // DICT_APRILTAG_16h5 ... DICT_APRILTAG_36h11. Ignored when dictionary_file is set.
  std::string dictionary = "DICT_6X6_250";
  // Custom dictionary in OpenCV's readDictionary YAML format (nmarkers, markersize,
  // optional maxCorrectionBits [default 0], marker_<i>: bit string). Empty: use `dictionary`.
  std::string dictionary_file;
  // Corner refinement: "lines" (default: sub-pixel edge-line fit per side,
  // corners = line intersections, internal::RefineCornersByEdgeLines),
  // "subpix" (cornerSubPix with a per-marker window), "contour" (OpenCV
  // CORNER_REFINE_CONTOUR, line fits to the contour) or "none" (integer contour
  // corners, OpenCV's default; what the opencv_contrib gold corners of
  // aruco_photos/ were made with). Measured corner error vs truth on synthetic
  // renders (tests/world_alignment, 192 corners, blur 0.6-1.2 px): lines RMS
  // 0.17 / max 0.89 px, subpix 0.37 / 2.05, contour 0.76 / 1.26, none 0.96 /
  // 3.04; flat-board homography RMS on gboriginal.png: lines 0.42 px, contour
  // 0.46, subpix 0.57, none 0.69 (the gold corners themselves 0.72).
  std::string refinement = "lines";
  // Largest half-size of the cornerSubPix window, pixels (OpenCV default 5).
  int subpix_window = 5;
  // Per-marker window = this x the marker's module (bit cell) size in pixels,
  // capped by subpix_window and by half the distance to the nearest corner of
  // another marker. OpenCV 4.6 uses the fixed subpix_window, which on tight
  // boards (gboriginal.png: neighbouring markers 6 px apart) drags corners onto
  // the neighbour by up to 5 px; 4.7 added the same module-relative rule
  // (relativeCornerRefinmentWinSize, default 0.3); 0 = fixed subpix_window. Measured: 0.5 gives 0.22-0.26 px
  // RMS on synthetic renders at 1.2-2 m (1.0: up to 1.5 px, the window reaches
  // past a 1-module quiet zone); on gboriginal.png's flat board the homography
  // RMS is 0.57 px (0.3: 0.75, 1.0: 0.53, unrefined 0.69).
  double relative_window = 0.5;
  // cornerSubPix stops after this many iterations ...
  int subpix_max_iterations = 30;
  // ... or when a corner moves less than this, pixels.
  double subpix_min_accuracy = 0.01;
  // "lines": edge search half-width across each side, in modules (clamped to 1.5-6 px) ...
  double edge_search_modules = 0.7;
  // ... skipping this fraction of the side at each end (the corners' own blur) ...
  double edge_skip_fraction = 0.1;
  // ... and keeping the contour corners when a fitted corner moves further
  // than this many modules from them (at least 1.5 px): the contour corner of a
  // blurred acute corner can be 3 px off on a 10 px module, so not a pixel bound.
  double edge_max_move_modules = 0.5;
  Status Check() const;
};

// Names accepted in MarkerDetectorOptions::dictionary.
std::vector<std::string> PredefinedDictionaryNames();

// Detects markers. Results are sorted by id (then by first corner) so output is
// deterministic. An image without markers gives an empty list, not an error.
Result<std::vector<MarkerDetection>> DetectMarkers(const GrayImage& image,
                                                   const MarkerDetectorOptions& options);

// Same, reading the image first; errors name the file.
Result<std::vector<MarkerDetection>> DetectMarkersInFile(const std::filesystem::path& image,
                                                         const MarkerDetectorOptions& options);

// The CSV written by `closecap markers`: header `image,id,corner,x,y`, one row per
// corner, x/y with 4 decimals.
std::string MarkersToCsv(const std::string& image_name, const std::vector<MarkerDetection>& markers,
                         bool with_header = true);

}  // namespace closecap::world
