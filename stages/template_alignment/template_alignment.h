// Template alignment: finds the rigid pose of an object template (a scan or
// mesh samples of the object, in object coordinates) inside a scene cloud (one
// Kinect view, in camera coordinates).
//
// Why several methods: the seed paper aligns with PCL's SAC-IA on FPFH features.
// That is slow and seed-dependent, and every FPFH method fails on symmetric
// objects and on partial views of a full model (FIELD_NOTES.md, "Global
// registration"). In closecap a pose prior is usually available (the object's
// magnetic sensor and the previous take's marker-to-object offset), so the
// default path (`kAuto`) is:
//   1. a manual pose, when given, wins over everything (it is only scored);
//   2. point-to-plane ICP from the prior, coarse-to-fine; accepted when its
//      fitness and inlier RMSE pass the thresholds below;
//   3. otherwise global: FPFH correspondences + RANSAC with geometric checkers
//      (global_registration.h; Open3D's recipe, issue 16); each of its distinct
//      hypotheses is refined with the same ICP and scored, the best confident one
//      (by fitness) is returned. SAC-IA (the seed paper) and PCL's
//      SampleConsensusPrerejective stay as explicit methods for comparison.
// A resting object (AlignmentPriors::planar_normal: it stands on the scene's
// support plane as it stood in its template frame) moves only by a turn about the
// plane's normal and a shift along the plane: every ICP then solves those 3
// parameters, and before going global a local search of planar ICPs around the
// prior runs (planar_search_*); the global searches run only when it finds no
// pose with min_fitness.
// Confidence is overlap-aware: a pose is accepted when its fitness (inlier
// fraction of the template points the scene could see) passes min_fitness, or,
// when no visibility test says what the scene could see (a scene without a
// known viewpoint, or fitness_facing_only off), when the overlap evidence does: among the template points that the scene saw
// surface near (nearest scene point not on the scene's boundary), the inlier
// ratio passes min_overlap_ratio, and these inliers are at least min_support of
// the template. Template points beyond the edge of a partial scan pair with the
// scan's boundary and count neither way, so a right pose on 30 % overlap is
// confident; a wrong pose leaves template points off surface the scene did see.
// Determinism: RANSAC draws from its own seeded std::mt19937 (thread-safe). The
// PCL methods sample with the C library's rand(); AlignTemplate calls
// srand(options.seed) right before each of their rounds and runs single-threaded,
// so the same inputs and seed give bit-identical poses. rand() is process
// global: do not call AlignTemplate from two threads at once with method
// sac_ia or prerejective.
//
// PCL stays inside the .cpp files; this header uses Eigen/std types only.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/fs.h"
#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap {

// One point. Normals are unit vectors, or zero when unknown.
struct CloudPoint {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();  // metres
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  Eigen::Vector3f colour = Eigen::Vector3f::Zero();    // RGB in [0, 1]
};

struct PointCloudData {
  std::vector<CloudPoint> points;  // finite positions only
  bool has_normals = false;        // every point has a unit normal
  bool has_colour = false;
  // Sensor position in the cloud's own frame; estimated normals are oriented
  // towards it. PCD files carry it (VIEWPOINT); PLY files give the origin.
  Vec3 viewpoint = Vec3::Zero();
  // False when nobody said where the sensor was (a PLY file without --scene-viewpoint): the
  // visibility tests (facing, occlusion) that need it are then off for this cloud as a scene,
  // and confidence rests on the overlap evidence alone (see TemplateAlignmentOptions).
  bool viewpoint_known = true;
};

// Reads a .ply (through closecap_ply, the project's PLY reader) or .pcd (PCL)
// file, ASCII or binary, with or without normals/colour.
// Points with non-finite coordinates (Kinect holes) are dropped; normals that are
// missing or not unit length make has_normals false. Errors name the file.
Result<PointCloudData> ReadPointCloud(const fs::path& path);

// b_from_a applied to every point, normal and the viewpoint.
PointCloudData TransformPointCloud(const PointCloudData& cloud, const Mat4& b_from_a);

enum class AlignmentMethod {
  kAuto,          // manual > prior ICP > RANSAC (see top of file)
  kRansac,        // global FPFH + RANSAC with geometric checkers only (global_registration.h), then ICP
  kSacIa,         // global SAC-IA only (the seed paper), then ICP refinement
  kPrerejective,  // global SampleConsensusPrerejective only, then ICP refinement
  kIcp,           // ICP from the prior (identity when there is none), no fallback
};
const char* AlignmentMethodName(AlignmentMethod m);  // "auto", "sac_ia", ...
Result<AlignmentMethod> ParseAlignmentMethod(const std::string& name);

// Which step produced the returned pose.
enum class AlignmentSource { kNone, kManual, kPriorIcp, kSacIa, kPrerejective, kRansac };
const char* AlignmentSourceName(AlignmentSource s);  // "none", "manual", "prior_icp", ...

struct TemplateAlignmentOptions {
  AlignmentMethod method = AlignmentMethod::kAuto;
  // Seed for srand() before each global search (the stage derives it from the node key).
  uint32_t seed = 1;

  // --- fine resolution: ICP refinement and scoring (template and scene alike) ---
  // Voxel grid leaf for ICP and scoring.
  double voxel_size = 0.005;
  // Radius for normal estimation (PCA over the full-resolution points around each voxel).
  double normal_radius = 0.01;
  // Re-estimate normals even when the input has them (orientation: towards the viewpoint).
  bool reestimate_normals = false;

  // --- coarse resolution: global search (FPFH), Open3D's recipe: radii 2x and 5x the voxel ---
  // Coarser than the ICP voxel: a Kinect frame at 5 mm has ~60k points and made
  // prerejective take minutes; at 10 mm FPFH and the search are several times cheaper.
  double global_voxel_size = 0.01;
  double global_normal_radius = 0.02;
  double global_feature_radius = 0.05;

  // --- scoring ---
  // A template point is an inlier when a full-resolution scene point lies within this.
  double inlier_distance = 0.0075;
  // Fitness counts only template points whose posed normal faces the scene's
  // viewpoint (a single view never sees the back of the object), so a correct
  // pose of a full model in one Kinect view still scores near 1.
  bool fitness_facing_only = true;
  // ... but never fewer than this fraction of the template is counted, so a
  // pose that turns most of the template away cannot score on a few points.
  double min_facing_fraction = 0.0;
  // Accept a pose when fitness (inlier fraction of the downsampled template) >= this ...
  // Measured: correct poses 0.91-1.0 with RMSE 0.8-1.5 mm (milk in clutter, bunny
  // scan pairs); wrong ones 0.45/3.1 mm (milk ICP from a wrong prior) and
  // 0.76/3.1 mm (a 166 deg bunny flip). Retune on real closecap takes (Kinect
  // noise grows with depth: ~2 mm at 1 m, 6 mm at 2 m).
  double min_fitness = 0.8;
  // ... and the inlier RMSE (metres) <= this.
  double max_inlier_rmse = 0.003;

  // --- global searches run in rounds: after each round the best hypothesis is
  // refined and scored, and the search stops at the first confident pose (PCL's
  // own loops never stop early). Round k is seeded with srand(seed + k).
  // --- SAC-IA (pcl::SampleConsensusInitialAlignment) ---
  int sac_ia_max_iterations = 1000;          // bounds the time (each scores the whole template)
  int sac_ia_iterations_per_round = 250;
  int sac_ia_samples = 3;                    // correspondences per hypothesis
  double sac_ia_min_sample_distance = 0.03;  // metres between samples
  int sac_ia_correspondence_randomness = 10; // pick among this many nearest features
  double sac_ia_inlier_distance = 0.015;     // truncated error distance (squared for PCL)

  // --- FPFH + RANSAC (global_registration.h; Open3D's recipe at the global voxel v) ---
  int ransac_max_iterations = 100000;       // hypotheses drawn at most (Open3D's default)
  double ransac_confidence = 0.999;         // stop once the best would have been drawn with this probability
  double ransac_inlier_distance = 0.015;    // 1.5 x global voxel: a correspondence within this is an inlier
  double ransac_edge_similarity = 0.9;      // sample edge lengths agree to this ratio (a rigid motion keeps them)
  double ransac_normal_angle_deg = 60.0;    // sample normals turned onto their partners within this; 180 = off
  bool ransac_mutual_filter = true;         // only mutual nearest features (falls back to one-way below 30)
  double ransac_ratio = 1.0;                // Lowe's ratio test on feature distances; 1 = off
  int ransac_hypotheses = 5;                // distinct hypotheses refined with ICP and judged

  // --- overlap-aware confidence (see the top of the file) ---
  // Accept on overlap evidence when the inlier ratio over the template points in the overlap is >=
  // min_overlap_ratio and those inliers are >= min_support of the counted template points. A
  // scene point is on the boundary (its nearest template points count neither way) when its
  // neighbours within boundary_radius_voxels x voxel_size leave an angular gap > 90 deg about it in
  // its tangent plane (PCL's BoundaryEstimation rule).
  double min_overlap_ratio = 0.8;
  double min_support = 0.2;
  // ... and when the inliers' RMS distance along the template's normals is <= this x the scene's
  // noise (the median plane-fit RMS of its points within normal_radius). At the right pose that RMS
  // is the scene's noise (the template's own is averaged away by the voxel grid), within
  // 1/sqrt(2N) for N inliers; 2x leaves room for model error. Measured on the bunny pairs: right
  // poses 0.4-1.3x, wrong ones (flips that stay within inlier_distance of the surface) 2.3-3.3x.
  double max_plane_rmse_noise_ratio = 2.0;
  double boundary_radius_voxels = 2.5;

  // --- SampleConsensusPrerejective ---
  int prerejective_max_iterations = 20000;   // bounds the time
  int prerejective_iterations_per_round = 2000;
  int prerejective_samples = 3;
  int prerejective_correspondence_randomness = 2;
  double prerejective_similarity = 0.6;       // edge-length ratio for prerejection
  double prerejective_inlier_distance = 0.015;  // 1.5 x global voxel
  double prerejective_inlier_fraction = 0.25;

  // --- ICP refinement (point-to-plane, pcl::IterativeClosestPointWithNormals) ---
  // Max correspondence distance per level, coarse to fine; the first level must
  // cover the prior's error (10 mm + 8 deg on a 15 cm object is ~25 mm).
  std::vector<double> icp_max_correspondence_distances = {0.03, 0.015, 0.0075};
  int icp_max_iterations_per_level = 30;
  // Each ICP level uses only the template points facing the scene's viewpoint at
  // the current pose (a full model against one view is otherwise pulled towards
  // the camera by its own back and sides; see RefineIcp).
  bool icp_facing_only = true;
  // Occlusion: a template point counts as hidden (left out of ICP and of the
  // fitness, like a point facing away) when the scene has a point in the same
  // viewing direction (angular bin of occlusion_bin_rad seen from the scene's
  // viewpoint) nearer the sensor by more than occlusion_tolerance: a hand in
  // front of the object, or the object's own near side (a cup's rim hides most
  // of its inner far wall). Such points otherwise pair with whatever is in
  // front and pull the pose. 0 = off.
  double occlusion_bin_rad = 0.003;  // ~1.5 Kinect v1 pixels
  double occlusion_tolerance = 0.015;
  // After ICP: a 1-D search of the turn about each principal axis of the
  // template (through its centre), +-twist_search_deg in twist_search_step_deg
  // steps, one axis after the other, scored by the mean of max(0, 1 - (d/s)^2)
  // over the facing, unhidden template points (d: distance to the nearest
  // scene point, s = twist_score_distance). A nearly symmetric object (a cup,
  // whose handle is a small part of a partial view) leaves ICP's summed
  // residual flat about its axis; the tight score follows the small part. 0 = off.
  // Off by default: on the sample cup (axis from the principal axes) it made the turn worse (3.7 -> 4.8 deg).
  double twist_search_deg = 0.0;
  double twist_search_step_deg = 0.5;
  double twist_score_distance = 0.004;
  // ICP drops correspondences farther than this x their median distance (PCL's
  // CorrespondenceRejectorMedianDistance); 0 = keep all.
  double icp_median_rejection_factor = 3.0;
  // ICP only uses scene points within template radius + this + the first ICP
  // distance of where the start pose puts the template centre (keeps a full
  // frame cheap: the prior path never preprocesses the whole scene).
  double prior_crop_margin = 0.05;
  // Resting objects (AlignmentPriors::planar_normal), method auto: when prior ICP is not confident, planar
  // ICP from the prior turned by -planar_search_deg..+planar_search_deg (planar_search_step_deg steps)
  // and shifted by +-planar_search_m along each floor axis (5 places x 5 turns = 25 starts by default);
  // the best is kept. The global searches run only when none of them reaches min_fitness: the stage's
  // prior gate (10 mm / 9 deg) refuses anything global outside this region, and on the sample takes the
  // global searches cost 5-15 s per such object. 0 = no local search.
  double planar_search_deg = 8.0;
  double planar_search_step_deg = 4.0;
  double planar_search_m = 0.006;
  // Weight of the in-plane point-to-point residuals against the point-to-plane ones in resting ICP
  // (see RefineIcpPlanar); 0 = point-to-plane only.
  double planar_point_weight = 0.3;
  // Template points within this of a removed scene point (AlignmentPriors::scene_removed_points) count
  // as hidden: neither matched nor scored. Metres.
  double removed_point_radius = 0.01;
  // Template points count as facing the sensor (ICP, fitness, visibility) only below this incidence
  // angle, degrees: a Kinect loses surfaces beyond ~80 deg, so a template point there has no partner
  // and pairs with what the sensor saw next to it (the sample pen's far top: 2-4 mm towards the camera).
  double max_incidence_deg = 75.0;

  Status Check() const;
};

// The options at another ICP voxel: every distance scales with voxel / voxel_size, as the defaults
// (5 mm) are set (what `closecap align --voxel` does). Counts, ratios and angles stay.
TemplateAlignmentOptions ScaledToVoxel(const TemplateAlignmentOptions& options, double voxel);

// Options as a JSON object text (all fields, "method" by name) and back; unknown
// keys, wrong types and Check() failures are errors naming the key.
std::string TemplateAlignmentOptionsToJson(const TemplateAlignmentOptions& options);
Result<TemplateAlignmentOptions> TemplateAlignmentOptionsFromJson(const std::string& json_text);

struct AlignmentPriors {
  // A user-entered pose (config takes[].manual_pose): returned as is, only scored.
  std::optional<Mat4> manual_scene_from_template;
  // Prior from the magnetic sensor and the previous take's offset: ICP starts here.
  std::optional<Mat4> prior_scene_from_template;
  // Resting (planar) motion: the template rests on a support plane of the scene as it rested in its own
  // frame, so every pose is M * planar_reference with M a turn about `planar_normal` (scene frame, unit)
  // and a shift across it. ICP then solves 3 parameters instead of 6, and every start (prior, global
  // hypothesis) is first projected onto such poses. Unset: free 6-DOF ICP.
  std::optional<Vec3> planar_normal;
  Mat4 planar_reference = Mat4::Identity();
  // Scene points removed before alignment (the stage's hands): the template is not expected to be seen
  // within options.removed_point_radius of them (it is neither matched nor scored there), as if hidden.
  std::vector<Eigen::Vector3f> scene_removed_points;
};

// The pose of the resting family (M * reference, M a turn about `normal` and a shift across it) nearest
// to `pose` at the template point `centre` (template frame): the turn of pose * reference^-1 about the
// normal (swing-twist split), and where pose puts the centre less its shift along the normal.
Mat4 ProjectToPlanarMotion(const Mat4& pose, const Mat4& reference, const Vec3& normal, const Vec3& centre);

// Re-estimates every normal of `cloud` by PCA over the points within `radius` (at least 3), each flipped
// to agree with the point's previous normal (so a full model keeps its outward orientation; points
// without a previous normal are oriented towards cloud.viewpoint). A fused scan's normals come from
// few neighbours (a thin wall: 16 points within ~3 mm) and scatter by ~30 deg on the sample cup; the
// revolution test and the facing test need them to ~10 deg.
Status ReestimateNormals(PointCloudData* cloud, double radius);

// Template points (indices into template_cloud) that a single view of `scene` can see at the pose: the
// posed normal faces the scene's viewpoint and no scene point lies in front of it by more than the
// occlusion tolerance (the same test as ICP and the fitness; options.occlusion_bin_rad 0 = facing only).
std::vector<int> VisibleTemplatePoints(const PointCloudData& template_cloud, const PointCloudData& scene,
                                       const Mat4& scene_from_template, const TemplateAlignmentOptions& options,
                                       const std::vector<Eigen::Vector3f>& scene_removed_points = {});

struct AlignmentResult {
  Mat4 scene_from_template = Mat4::Identity();
  double fitness = 0.0;  // inlier fraction of the downsampled (facing) template points, [0, 1]
  double inlier_rmse = 0.0;  // metres, over the inliers
  // Overlap evidence (see the top of the file), when it was computed (no visibility test; else 0):
  // inliers / (inliers + template points off surface the scene saw).
  double overlap_ratio = 0.0;
  AlignmentSource source = AlignmentSource::kNone;
  bool confident = false;  // fitness and RMSE pass the thresholds (always true for manual)
  // One line per attempt, e.g. "prior_icp: fitness 0.912 rmse 1.31 mm accepted".
  std::vector<std::string> attempts;
  int template_points = 0;  // after downsampling
  int scene_points = 0;     // after downsampling (0 when only the prior crop was used)
};

// Aligns the template into the scene. Errors (bad options, empty or degenerate
// clouds) come back as a Status; a search that finds no acceptable pose is not
// an error: the best pose found comes back with confident == false.
Result<AlignmentResult> AlignTemplate(const PointCloudData& template_cloud,
                                      const PointCloudData& scene,
                                      const AlignmentPriors& priors,
                                      const TemplateAlignmentOptions& options);

// Pose files: 4 lines of 4 numbers (scene_from_template, row-major), then
// "fitness <value>", "inlier_rmse <metres>", "method <name>", "confident 0|1".
std::string FormatPoseFile(const AlignmentResult& result);
Status WritePoseFile(const fs::path& path, const AlignmentResult& result);
// Reads the 4x4 matrix of a pose file (extra key-value lines are ignored). The
// rotation must be orthonormal (within 1e-3) and the last row 0 0 0 1.
Result<Mat4> ReadPoseFile(const fs::path& path);

}  // namespace closecap
