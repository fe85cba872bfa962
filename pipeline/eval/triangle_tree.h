// Nearest-triangle queries over a mesh: an axis-aligned bounding-box tree
// built once (median split on the longest axis), then branch-and-bound
// closest-point search. Exact distances, not approximations.
#pragma once

#include <vector>

#include "pipeline/eval/mesh.h"
#include "pipeline/geometry.h"

namespace closecap::eval {

// Which part of a triangle a closest point lies on.
enum class TriangleFeature { kVertexA, kVertexB, kVertexC, kEdgeAB, kEdgeBC, kEdgeCA, kFace };

// Closest point on triangle (a, b, c) to p (Ericson, Real-Time Collision Detection 5.1.5).
Vec3 ClosestPointOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c,
                            TriangleFeature* feature = nullptr);

struct ClosestHit {
  double distance = 0.0;  // unsigned, metres
  Vec3 point = Vec3::Zero();
  int face = -1;
  TriangleFeature feature = TriangleFeature::kFace;
};

class TriangleTree {
 public:
  explicit TriangleTree(const TriangleMesh& mesh);  // keeps a copy of the mesh
  // Nearest surface point; face = -1 for an empty mesh.
  ClosestHit Closest(const Vec3& p) const;
  const TriangleMesh& mesh() const { return mesh_; }

 private:
  struct Node {
    Eigen::AlignedBox3d box;
    int left = -1, right = -1;  // children, or -1 for a leaf
    int begin = 0, end = 0;     // leaf: range in order_
  };
  int Build(int begin, int end);
  TriangleMesh mesh_;
  std::vector<int> order_;
  std::vector<Node> nodes_;
  std::vector<Vec3> centroid_;
};

}  // namespace closecap::eval
