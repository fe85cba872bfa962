// QA contact sheet of the world-scan frames: one tile per frame with the
// detected markers and corners, the layout reprojected with the frame's final
// camera pose and the reprojection error written on it.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "pipeline/status.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap::world {

struct FrameQaInput {
  std::string title;                       // e.g. "frame 3 (color/000003.png)"
  GrayImage image;
  std::vector<MarkerDetection> detections;
  std::optional<CameraPose> pose;          // absent: the frame got no pose
  std::string error;                       // why not, when absent
};

// Per-frame reprojection errors: the layout corners of every used marker
// projected with the final pose against their detections.
struct MarkerReprojection {
  int id = -1;
  double rms_px = 0, max_px = 0;
};
std::vector<MarkerReprojection> ReprojectionPerMarker(const FrameQaInput& frame, const MarkerLayout& layout,
                                                      const CameraIntrinsics& intrinsics);

struct ContactSheetOptions {
  int columns = 2;          // tiles per row
  double tile_scale = 1.0;  // tile size = image size x this (0.25 - 2)
  Status Check() const;
};

// PNG bytes of the contact sheet. Colours: detected outline and corners green
// (corner 0 marked by a ring), detected but not in the layout grey, layout
// markers rejected as inconsistent orange, layout corners reprojected with the
// final pose red crosses; the title line gives markers used, RMS and max
// reprojection error (or the error text in red). Deterministic.
Result<std::string> RenderContactSheetPng(const std::vector<FrameQaInput>& frames, const MarkerLayout& layout,
                                          const CameraIntrinsics& intrinsics, const ContactSheetOptions& options);

}  // namespace closecap::world
