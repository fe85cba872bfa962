// Fusion of posed RGB-D frames into one coloured, oriented point cloud of a
// scanned object or scene (the seed paper's object/world scan step).
//
// Steps, each counted in the QA report: back-projection of every valid depth
// pixel with its colour (normals from the depth image, facing the camera);
// pose refinement (point-to-plane ICP of each frame against the model grown
// from the frames before it; only small corrections are accepted, so a bad
// match never moves a frame far from its measured pose); floor removal (the
// world plane z = 0, refined by RANSAC near it); workspace crop; statistical
// outlier removal; voxel-grid downsampling (centroids); normals re-estimated
// and oriented towards the cameras.
//
// Poses are world_from_camera (camera: x right, y down, z forward, metres),
// from an Open3D/Redwood trajectory.log, the caller, or (later) ArUco markers.
// PCL and OpenCV stay inside the .cpp files; this header uses Eigen/std types.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/fs.h"
#include "pipeline/geometry.h"
#include "pipeline/ply/ply.h"
#include "pipeline/status.h"

namespace closecap {

struct CameraIntrinsics {
  // Pinhole parameters of the depth-registered colour camera, pixels.
  // Defaults: the values commonly used for Kinect v1 / PrimeSense 640x480 (FIELD_NOTES).
  double fx = 525.0;
  double fy = 525.0;
  double cx = 319.5;
  double cy = 239.5;
  // Lens distortion of the colour camera (OpenCV order k1 k2 p1 p2 k3; empty = none): depth
  // pixels are undistorted before back-projection (stages/scan_fusion/lens.h).
  std::vector<double> distortion;
  // Metres per depth-image unit (kinect/intrinsics.yaml depth_scale; the camera_intrinsics
  // stage's estimate when it has one).
  double depth_scale = 0.001;
  // Depth/colour registration shift (the camera_intrinsics stage's depth_registration_px): depth
  // pixel (u, v) holds the depth seen along colour pixel (u - dx, v - dy)'s ray.
  Eigen::Vector2d registration_px = Eigen::Vector2d::Zero();

  Status Check() const;
  // "fx,fy,cx,cy".
  static Result<CameraIntrinsics> Parse(const std::string& text);
};

// One colour/depth pair on disk.
struct RgbdFramePaths {
  std::string name;  // e.g. "00003"
  fs::path color;
  fs::path depth;
};

// Finds the frames of FRAMES_DIR, in this order of preference:
//  1. FRAMES_DIR/frames.csv (closecap session format: index,device_timestamp,
//     host_timestamp,color_file,depth_file; paths relative to FRAMES_DIR);
//  2. FRAMES_DIR/rgbd.match (Open3D/Redwood: "depth/X.png color/X.jpg" per line);
//  3. FRAMES_DIR/color/* and FRAMES_DIR/depth/* paired by file stem, sorted by name.
// Frame i of the result corresponds to pose i of the trajectory.
Result<std::vector<RgbdFramePaths>> FindRgbdFrames(const fs::path& frames_dir);

// Reads an Open3D/Redwood trajectory.log: per frame a line "id id frame" and
// a 4x4 world_from_camera matrix (4 lines). Returned in file order.
Result<std::vector<Rigid3>> ReadTrajectoryLog(const fs::path& path);

// One frame in memory: depth in millimetres (0 = no measurement), colour RGB.
struct RgbdImage {
  std::string name;
  int width = 0;
  int height = 0;
  std::vector<uint16_t> depth_mm;  // row-major
  std::vector<Rgb8> color;         // row-major, same size
};

// Loads a colour image (8-bit, any format OpenCV reads) and a 16-bit depth PNG
// of the same size.
Result<RgbdImage> LoadRgbdImage(const RgbdFramePaths& paths);

struct ScanFusionOptions {
  // Depth range kept, metres (Kinect v1 is unreliable outside ~0.4-4 m).
  double min_depth = 0.3;
  double max_depth = 3.5;
  // Use every n-th pixel in x and y (1 = all).
  int pixel_stride = 1;
  // Skip pixels at depth edges: neighbours differing by more than this fraction of the depth.
  double depth_edge_ratio = 0.03;
  // Skip pixels seen at a grazing angle: the angle between the viewing ray and the surface
  // normal (from the depth image, over +-depth_normal_step_px pixels) above this, degrees.
  // Kinect v1 axial noise grows as theta^2 / (pi/2 - theta)^2 (FIELD_NOTES): ~1.4 mm extra at
  // 70 deg, ~7 mm at 80 deg; a scan around the object sees those surfaces head-on from another
  // view, so dropping them costs coverage at the silhouette only. 90 = keep all (the default, for
  // scenes seen once; the scan_fusion stage uses 72 and a +-2 px normal).
  double max_incidence_deg = 90.0;
  int depth_normal_step_px = 1;

  // Pose refinement: point-to-plane ICP of each frame against the model.
  bool refine_poses = true;
  double icp_voxel = 0.01;                    // ICP works on clouds downsampled to this, metres
  double icp_max_correspondence = 0.03;       // metres
  int icp_iterations = 30;
  double icp_max_translation = 0.05;          // larger corrections are rejected, metres
  double icp_max_rotation_deg = 5.0;          // larger corrections are rejected, degrees
  double residual_overlap_distance = 0.02;    // pairs farther apart are "not overlapping", metres

  // Floor: the plane near world z = 0, refined by RANSAC among points within
  // floor_search_band of it; points closer than floor_distance above it (and all below) removed.
  bool remove_floor = true;
  double floor_search_band = 0.05;            // metres
  double floor_distance = 0.01;               // metres
  double floor_max_tilt_deg = 10.0;           // refined plane must stay this close to horizontal
  size_t floor_min_inliers = 1000;            // fewer: no floor found, nothing removed
  int ransac_iterations = 300;
  uint32_t seed = 1;                          // RANSAC sampling

  // Workspace crop (world frame); disabled when crop_min >= crop_max in any axis. Each frame is
  // cropped right after back-projection to the box grown by crop_frame_margin (with its measured
  // pose; ICP corrections are at most a few cm), which keeps ICP local and the merged cloud small,
  // then the merged cloud to the box itself.
  Eigen::Vector3d crop_min = Eigen::Vector3d::Zero();
  Eigen::Vector3d crop_max = Eigen::Vector3d::Zero();
  double crop_frame_margin = 0.15;            // metres

  // Object segmentation (for object scans on the floor; needs the floor; off for scenes).
  // After the voxel grid: the points higher than object_min_height above the floor are
  // clustered (Euclidean, object_cluster_tolerance); the cluster nearest object_centre_xy is
  // the object. Its footprint is the convex hull of its points projected on the floor; lower
  // points are kept only inside the footprint grown by object_footprint_margin (the floor
  // around the object, the other clusters and everything outside the footprint go). Floor that
  // the footprint covers without being under the object (below a cup's handle) goes too: the low
  // points facing up (within 30 deg) that connect, object_floor_link apart, to such points outside
  // the footprint.
  bool segment_object = false;
  Eigen::Vector2d object_centre_xy = Eigen::Vector2d::Zero();  // world x, y; the scan's centre
  double object_min_height = 0.006;           // metres above the floor plane
  double object_cluster_tolerance = 0.012;    // metres
  size_t object_min_points = 30;              // smaller clusters are never the object
  double object_footprint_margin = 0.002;     // metres
  double object_floor_link = 0.005;           // metres

  // Statistical outlier removal (PCL): mean distance to k neighbours beyond
  // mean + sor_stddev * sigma is an outlier.
  bool remove_outliers = true;
  int sor_neighbors = 16;
  double sor_stddev = 2.0;

  // Voxel-grid downsampling (centroids), metres; 0 = none.
  double voxel = 0.005;
  // Within a voxel, average the points seen from opposite sides (camera-facing normals on
  // either side of the voxel's principal normal axis) separately, so both faces of a wall
  // thinner than a voxel or two survive as two sheets (the cup's 4 mm wall). Off: one centroid
  // per voxel (PCL VoxelGrid).
  bool voxel_split_sides = false;
  // With voxel_split_sides: a voxel that holds both sides of a surface (a wall thinner than about
  // a voxel) is averaged over sub-voxels voxel / thin_subdivisions apart instead, so thin parts
  // keep more samples (1 = no subdivision).
  int thin_subdivisions = 1;
  // Neighbours for the final normal estimation.
  int normal_neighbors = 16;

  bool crop_enabled() const { return (crop_min.array() < crop_max.array()).all(); }
  Status Check() const;
};

struct FrameFusionReport {
  std::string name;
  size_t points = 0;                    // back-projected
  Rigid3 world_from_camera_input;
  Rigid3 world_from_camera;             // after refinement
  bool refined = false;                 // ICP correction accepted
  std::string refine_note;              // why not, when not
  double correction_translation = 0;    // metres
  double correction_rotation_deg = 0;
  // Median distance of the frame's (ICP-sampled) points to the model of the
  // earlier frames, over pairs closer than residual_overlap_distance, and the
  // fraction of points that overlap; before and after refinement.
  double residual_before = 0, residual_after = 0;
  double overlap_before = 0, overlap_after = 0;
};

struct ScanFusionReport {
  size_t back_projected = 0;
  size_t after_floor = 0;
  size_t after_crop = 0;
  size_t after_outliers = 0;
  size_t after_voxel = 0;
  size_t after_segmentation = 0;
  bool object_found = false;                  // segmentation ran and found the object cluster
  size_t object_clusters = 0;                 // clusters of high points considered
  std::vector<Eigen::Vector2d> footprint;     // object footprint (convex hull, world x, y)
  bool floor_found = false;
  Eigen::Vector4d floor_plane = Eigen::Vector4d(0, 0, 1, 0);  // n.x, n.y, n.z, d with n.p + d = 0
  std::vector<FrameFusionReport> frames;
  double seconds = 0;
  std::string ToJson() const;
};

// Back-projects one frame into world coordinates with colours and normals
// (facing the camera).
PointCloud BackProject(const RgbdImage& image, const CameraIntrinsics& intrinsics,
                       const Rigid3& world_from_camera, const ScanFusionOptions& options);

// The final voxel grid with voxel_split_sides (ScanFusionOptions): centroids per voxel and side
// of the surface (camera-facing normals), sub-voxels of voxel / thin_subdivisions where a voxel
// holds both sides. `cloud` needs normals; colours are averaged when present.
PointCloud VoxelGridSides(const PointCloud& cloud, double voxel, int thin_subdivisions);

// The intrinsics of a kinect/intrinsics.yaml-format file (the nominal one, or the
// camera_intrinsics stage's): fx fy cx cy, distortion when present, depth_scale
// (metres per depth unit; 0.001 when the file has none).
Result<CameraIntrinsics> ReadRgbdIntrinsicsYaml(const fs::path& path);

// Fuses frames (images[i] seen from world_from_camera[i]).
Result<PointCloud> FuseRgbdFrames(const std::vector<RgbdImage>& images, const std::vector<Rigid3>& world_from_camera,
                                  const CameraIntrinsics& intrinsics, const ScanFusionOptions& options,
                                  ScanFusionReport* report = nullptr);

}  // namespace closecap
