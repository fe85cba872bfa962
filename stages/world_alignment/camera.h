// Camera intrinsics, the marker layout that defines the world frame, and the
// camera pose from markers (one PnP over every detected corner).
//
// World frame: see docs/world_frame.md. In short, the layout file gives every
// marker's 4 corners in world coordinates (metres); the recommended layout has
// the markers flat on the floor (z = 0), marker 0's centre at the origin, +x
// towards marker 1's centre and +z up out of the floor.
#pragma once

#include <array>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/world_alignment/aruco.h"

namespace closecap::world {

// Pinhole intrinsics (+ optional OpenCV distortion k1 k2 p1 p2 [k3 ...]).
// kinect/intrinsics.yaml holds `fx, fy, cx, cy, width, height` and optionally
// `distortion: [k1, k2, p1, p2, k3]` (missing = no distortion).
struct CameraIntrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;  // pixels
  int width = 0, height = 0;              // pixels
  std::vector<double> distortion;         // OpenCV order; empty = none
  Status Check() const;
  Mat3 K() const;
};

Result<CameraIntrinsics> ReadIntrinsicsYaml(const std::filesystem::path& path);
std::string IntrinsicsToYaml(const CameraIntrinsics& intrinsics);

// World positions of each marker's corners, in detector corner order
// (0 top-left, 1 top-right, 2 bottom-right, 3 bottom-left of the printed marker).
struct MarkerLayout {
  std::string dictionary;        // optional: dictionary the markers come from
  std::string dictionary_file;   // optional: custom dictionary file (relative to the layout file)
  std::map<int, std::array<Vec3, 4>> corners_world;
  Status Check() const;
};

// Corners of a square marker lying face up on the floor (z = centre.z), its
// printed top edge towards +y rotated by `yaw_rad` about +z. With yaw 0:
// corner 0 = centre + (-h, +h, 0), 1 = (+h, +h, 0), 2 = (+h, -h, 0), 3 = (-h, -h, 0), h = side / 2.
std::array<Vec3, 4> FloorMarkerCorners(const Vec3& centre, double side_m, double yaw_rad);

// Layout YAML:
//   dictionary: DICT_4X4_50        # optional
//   dictionary_file: my_dict.yml   # optional, relative to this file
//   marker_size: 0.20              # metres, default side for `center` entries
//   markers:
//     - {id: 0, center: [0, 0, 0], yaw_deg: 0}          # floor marker (FloorMarkerCorners)
//     - {id: 1, center: [1.2, 0, 0], size: 0.15}
//     - {id: 5, corners: [[x,y,z], [x,y,z], [x,y,z], [x,y,z]]}   # any placement
Result<MarkerLayout> ReadMarkerLayoutYaml(const std::filesystem::path& path);

struct CameraPoseOptions {
  // Fewer layout markers than this in view is an error: one marker alone flips.
  int min_markers = 2;
  // A solution whose RMS reprojection error exceeds this is refused, pixels.
  double max_rms_px = 3.0;
  // Corners within this distance of their best-fit plane count as planar (IPPE), metres.
  double planar_tolerance_m = 1e-3;
  // When the RMS exceeds max_rms_px, drop the marker whose removal lowers it
  // most (repeatedly, while >= 3 markers remain) and report it in rejected_ids:
  // a bumped or mis-measured marker. false: refuse instead.
  bool reject_inconsistent_markers = true;
  Status Check() const;
};

struct CameraPose {
  Rigid3 world_from_camera;   // camera frame: OpenCV (x right, y down, z forward)
  double rms_px = 0;          // RMS reprojection error over all used corners
  double max_px = 0;          // largest corner reprojection error
  std::vector<int> marker_ids;    // layout markers used
  std::vector<int> ignored_ids;   // detected but not in the layout
  std::vector<int> rejected_ids;  // in the layout but inconsistent with the others (moved?)
  bool planar = false;            // IPPE (planar) or SQPnP (non-planar) start
};

// One PnP over all corners of the detected layout markers: IPPE (both solutions
// tried) or SQPnP for the start, then Levenberg-Marquardt refinement.
Result<CameraPose> EstimateCameraPose(const std::vector<MarkerDetection>& detections,
                                      const MarkerLayout& layout, const CameraIntrinsics& intrinsics,
                                      const CameraPoseOptions& options);

// Projects a world point into the image (with distortion); false if behind the camera.
bool ProjectPoint(const CameraIntrinsics& intrinsics, const Rigid3& world_from_camera,
                  const Vec3& world_point, Eigen::Vector2d* pixel);

// --- ChArUco calibration -----------------------------------------------------

struct CharucoBoardSpec {
  int squares_x = 5;                 // chessboard squares along x
  int squares_y = 7;                 // chessboard squares along y
  double square_length_m = 0.04;     // chessboard square side
  double marker_length_m = 0.02;     // marker side (< square side)
  std::string dictionary = "DICT_6X6_250";
  std::string dictionary_file;       // custom dictionary; overrides `dictionary`
  Status Check() const;
};

struct CharucoCalibrationOptions {
  // Frames with fewer interpolated ChArUco corners are skipped.
  int min_corners_per_frame = 8;
  // Fewer usable frames than this is an error.
  int min_frames = 4;
  // Estimate k1, k2 (true) or assume no distortion (false: Kinect colour images
  // are close to pinhole and few frames cannot pin distortion down).
  bool estimate_distortion = false;
  // Sub-pixel refinement of the marker corners before interpolation.
  MarkerDetectorOptions detector;
  Status Check() const;
};

struct CharucoCalibration {
  CameraIntrinsics intrinsics;
  double rms_px = 0;            // calibrateCameraCharuco's RMS reprojection error
  int frames_used = 0;
  std::vector<int> frames_skipped;  // indices into the input
};

Result<CharucoCalibration> CalibrateFromCharuco(const std::vector<GrayImage>& frames,
                                                const CharucoBoardSpec& board,
                                                const CharucoCalibrationOptions& options);

}  // namespace closecap::world
