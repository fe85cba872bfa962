// Evaluation metrics against ground truth, used by the tests of every stage
// and by `closecap evaluate`-style reports:
//  - pose sets: RMS position error, rotation error in degrees;
//  - meshes: Chamfer and Hausdorff distance from surface samples to exact
//    nearest-triangle distances;
//  - point clouds: median / 95th-percentile distance to a mesh, completeness;
//  - topology: watertightness and consistent orientation;
//  - interaction: signed distance (generalised winding number for the sign)
//    and maximum penetration depth of points inside a closed mesh.
// Every random choice is seeded; results do not depend on thread timing.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "pipeline/eval/mesh.h"
#include "pipeline/eval/triangle_tree.h"
#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::eval {

// ---- Pose sets ------------------------------------------------------------

struct PoseErrors {
  int count = 0;
  double rms_position_m = 0.0;
  double max_position_m = 0.0;
  double mean_rotation_deg = 0.0;
  double rms_rotation_deg = 0.0;
  double max_rotation_deg = 0.0;
};

// Element-wise comparison; InvalidArgument when the sizes differ or are zero.
Result<PoseErrors> ComparePoses(const std::vector<Rigid3>& estimate, const std::vector<Rigid3>& truth);
// RMS of |estimate[i] - truth[i]|.
Result<double> RmsPositionError(const std::vector<Vec3>& estimate, const std::vector<Vec3>& truth);

// ---- Distance statistics --------------------------------------------------

struct DistanceStats {
  int count = 0;
  double mean = 0.0;
  double rms = 0.0;
  double median = 0.0;
  double p95 = 0.0;  // 95th percentile (linear interpolation between order statistics)
  double max = 0.0;
};
// Statistics of a list of non-negative distances (empty list -> all zero).
DistanceStats Summarize(std::vector<double> distances);
// Percentile q in [0, 100] with linear interpolation (numpy's default).
double Percentile(std::vector<double> values, double q);

// ---- Mesh to mesh ---------------------------------------------------------

struct MeshDistanceOptions {
  // Surface samples drawn on each mesh.
  int samples = 20000;
  // Seed of the surface sampling.
  uint64_t seed = 1;
  Status Check() const;
};

struct MeshDistance {
  DistanceStats a_to_b;   // samples of a -> nearest point of b
  DistanceStats b_to_a;
  double chamfer = 0.0;    // (mean a->b + mean b->a) / 2, metres
  double hausdorff = 0.0;  // max(max a->b, max b->a), metres (up to sampling density)
};

Result<MeshDistance> CompareMeshes(const TriangleMesh& a, const TriangleMesh& b, const MeshDistanceOptions& options = {});

// ---- Point cloud to mesh --------------------------------------------------

// Distance of every cloud point to the nearest triangle of `mesh`.
Result<DistanceStats> CloudToMesh(const std::vector<Vec3>& cloud, const TriangleMesh& mesh);

struct CompletenessOptions {
  // A true-surface sample counts as covered when a cloud point is within this distance, metres.
  double threshold_m = 0.005;
  // Samples drawn on the true surface.
  int samples = 20000;
  uint64_t seed = 1;
  Status Check() const;
};
// Fraction (0..1) of true-surface samples within threshold of the cloud.
Result<double> Completeness(const TriangleMesh& truth, const std::vector<Vec3>& cloud,
                            const CompletenessOptions& options = {});

// ---- Topology -------------------------------------------------------------

struct WatertightReport {
  int boundary_edges = 0;       // used by exactly one face (holes)
  int nonmanifold_edges = 0;    // used by three or more faces
  int inconsistent_edges = 0;   // shared by two faces traversing it in the same direction
  int degenerate_faces = 0;     // repeated vertex index or out-of-range index
  bool watertight() const { return boundary_edges == 0 && nonmanifold_edges == 0 && degenerate_faces == 0; }
  bool consistently_oriented() const { return inconsistent_edges == 0; }
};
WatertightReport CheckWatertight(const TriangleMesh& mesh);

// ---- Inside / outside -----------------------------------------------------

// Generalised winding number (Jacobson et al. 2013): ~1 inside a closed
// outward-oriented mesh, ~0 outside; robust to small holes.
double WindingNumber(const TriangleMesh& mesh, const Vec3& p);

// Signed distance queries against one mesh (negative inside), with the tree
// built once. For a closed, consistently oriented mesh the sign comes from the
// angle-weighted pseudo-normal of the nearest feature (Baerentzen & Aanaes
// 2005): exact and O(log n). Any other mesh falls back to the generalised
// winding number, O(n) per query.
class MeshSignedDistance {
 public:
  explicit MeshSignedDistance(const TriangleMesh& mesh);
  double operator()(const Vec3& p) const;
  double Unsigned(const Vec3& p) const { return tree_->Closest(p).distance; }
  bool Inside(const Vec3& p) const;
  // True when the fast pseudo-normal sign is in use.
  bool uses_pseudo_normals() const { return normals_ != nullptr; }
  // A copyable callable (shares the tree), e.g. for skeleton::GraspObject::signed_distance.
  std::function<double(const Vec3&)> AsFunction() const;

 private:
  struct PseudoNormals;
  bool InsideFromHit(const Vec3& p, const ClosestHit& hit) const;
  std::shared_ptr<const TriangleTree> tree_;
  std::shared_ptr<const PseudoNormals> normals_;
};

struct PenetrationStats {
  int inside_count = 0;      // points inside the mesh
  double max_depth_m = 0.0;  // deepest point's distance to the surface (0 when none inside)
  int deepest_index = -1;
};
// Requires a watertight mesh (FailedPrecondition otherwise: inside is undefined).
Result<PenetrationStats> MaxPenetration(const TriangleMesh& closed_mesh, const std::vector<Vec3>& points);

}  // namespace closecap::eval
