#include "pipeline/eval/triangle_tree.h"

#include <algorithm>
#include <limits>
#include <numeric>

namespace closecap::eval {

Vec3 ClosestPointOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, TriangleFeature* feature) {
  TriangleFeature dummy;
  TriangleFeature& ft = feature ? *feature : dummy;
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ft = TriangleFeature::kVertexA, a;
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return ft = TriangleFeature::kVertexB, b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return ft = TriangleFeature::kEdgeAB, a + (d1 / (d1 - d3)) * ab;
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return ft = TriangleFeature::kVertexC, c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return ft = TriangleFeature::kEdgeCA, a + (d2 / (d2 - d6)) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return ft = TriangleFeature::kEdgeBC, b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  const double denom = va + vb + vc;
  if (!(std::abs(denom) > 0)) return ft = TriangleFeature::kVertexA, a;  // degenerate triangle
  ft = TriangleFeature::kFace;
  const double v = vb / denom, w = vc / denom;
  return a + v * ab + w * ac;
}

TriangleTree::TriangleTree(const TriangleMesh& mesh) : mesh_(mesh) {
  const int n = static_cast<int>(mesh_.faces.size());
  order_.resize(n);
  std::iota(order_.begin(), order_.end(), 0);
  centroid_.resize(n);
  for (int f = 0; f < n; ++f) centroid_[f] = (mesh_.Corner(f, 0) + mesh_.Corner(f, 1) + mesh_.Corner(f, 2)) / 3.0;
  if (n > 0) {
    nodes_.reserve(2 * n);
    Build(0, n);
  }
}

int TriangleTree::Build(int begin, int end) {
  const int id = static_cast<int>(nodes_.size());
  nodes_.push_back(Node());
  Eigen::AlignedBox3d box;
  for (int i = begin; i < end; ++i)
    for (int k = 0; k < 3; ++k) box.extend(mesh_.Corner(order_[i], k));
  nodes_[id].box = box;
  if (end - begin <= 4) {
    nodes_[id].begin = begin;
    nodes_[id].end = end;
    return id;
  }
  int axis;
  box.sizes().maxCoeff(&axis);
  const int mid = (begin + end) / 2;
  // Ties broken by face index so the tree (and every result) is deterministic.
  std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end, [&](int a, int b) {
    if (centroid_[a][axis] != centroid_[b][axis]) return centroid_[a][axis] < centroid_[b][axis];
    return a < b;
  });
  const int l = Build(begin, mid);
  const int r = Build(mid, end);
  nodes_[id].left = l;
  nodes_[id].right = r;
  return id;
}

ClosestHit TriangleTree::Closest(const Vec3& p) const {
  ClosestHit best;
  if (nodes_.empty()) return best;
  double best_d2 = std::numeric_limits<double>::infinity();
  // Explicit stack; visit the nearer child first.
  std::vector<std::pair<double, int>> stack;
  stack.reserve(64);
  stack.emplace_back(nodes_[0].box.squaredExteriorDistance(p), 0);
  while (!stack.empty()) {
    auto [d2, id] = stack.back();
    stack.pop_back();
    if (d2 >= best_d2) continue;
    const Node& n = nodes_[id];
    if (n.left < 0) {
      for (int i = n.begin; i < n.end; ++i) {
        const int f = order_[i];
        TriangleFeature ft;
        const Vec3 q = ClosestPointOnTriangle(p, mesh_.Corner(f, 0), mesh_.Corner(f, 1), mesh_.Corner(f, 2), &ft);
        const double e = (q - p).squaredNorm();
        if (e < best_d2 || (e == best_d2 && f < best.face)) {
          best_d2 = e;
          best.point = q;
          best.face = f;
          best.feature = ft;
        }
      }
      continue;
    }
    const double dl = nodes_[n.left].box.squaredExteriorDistance(p);
    const double dr = nodes_[n.right].box.squaredExteriorDistance(p);
    if (dl < dr) {
      stack.emplace_back(dr, n.right);
      stack.emplace_back(dl, n.left);
    } else {
      stack.emplace_back(dl, n.left);
      stack.emplace_back(dr, n.right);
    }
  }
  best.distance = std::sqrt(best_d2);
  return best;
}

}  // namespace closecap::eval
