// Uniform hash grids for the meshing library's neighbour and point-to-mesh queries (no CGAL/PCL, so
// this compiles fast). Internal: used by mesh_utils.cpp and poisson_mesh.cpp.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

namespace closecap::internal {

inline uint64_t GridKey(int64_t x, int64_t y, int64_t z) {
  return (static_cast<uint64_t>(x & 0x1fffff) << 42) | (static_cast<uint64_t>(y & 0x1fffff) << 21) |
         static_cast<uint64_t>(z & 0x1fffff);
}

// Points bucketed in cubes of side `cell`; radius and nearest queries visit cells in a fixed order, so
// results (and sums over them) do not depend on hash-table layout.
class PointGrid {
 public:
  PointGrid(const std::vector<Eigen::Vector3d>& pts, double cell) : pts_(&pts), h_(cell) {
    cells_.reserve(pts.size() / 4 + 16);
    for (size_t i = 0; i < pts.size(); ++i) cells_[Key(Cell(pts[i]))].push_back(static_cast<uint32_t>(i));
  }
  double cell() const { return h_; }
  // fn(index, squared distance) for every point within r of q, cells in x-y-z order, points by index.
  template <typename Fn>
  void ForEachWithin(const Eigen::Vector3d& q, double r, Fn&& fn) const {
    const Eigen::Array3i lo = Cell(q - Eigen::Vector3d::Constant(r)), hi = Cell(q + Eigen::Vector3d::Constant(r));
    const double r2 = r * r;
    for (int x = lo.x(); x <= hi.x(); ++x)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int z = lo.z(); z <= hi.z(); ++z) {
          auto it = cells_.find(GridKey(x, y, z));
          if (it == cells_.end()) continue;
          for (uint32_t i : it->second) {
            const double d2 = ((*pts_)[i] - q).squaredNorm();
            if (d2 <= r2) fn(i, d2);
          }
        }
  }
  // (index, distance) of the nearest point within max_rings cells; index -1 when none.
  std::pair<int64_t, double> Nearest(const Eigen::Vector3d& q, int max_rings = 64) const {
    const Eigen::Array3i c = Cell(q);
    double best2 = std::numeric_limits<double>::infinity();
    int64_t best = -1;
    for (int r = 0; r <= max_rings; ++r) {
      for (int dx = -r; dx <= r; ++dx)
        for (int dy = -r; dy <= r; ++dy)
          for (int dz = -r; dz <= r; ++dz) {
            if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != r) continue;
            auto it = cells_.find(GridKey(c.x() + dx, c.y() + dy, c.z() + dz));
            if (it == cells_.end()) continue;
            for (uint32_t i : it->second) {
              const double d2 = ((*pts_)[i] - q).squaredNorm();
              if (d2 < best2 || (d2 == best2 && i < best)) {
                best2 = d2;
                best = i;
              }
            }
          }
      if (best >= 0 && best2 <= (r * h_) * (r * h_)) break;  // all unvisited points are farther than r * h
    }
    return {best, std::sqrt(best2)};
  }

 private:
  Eigen::Array3i Cell(const Eigen::Vector3d& p) const {
    return Eigen::Array3i(static_cast<int>(std::floor(p.x() / h_)), static_cast<int>(std::floor(p.y() / h_)),
                          static_cast<int>(std::floor(p.z() / h_)));
  }
  static uint64_t Key(const Eigen::Array3i& c) { return GridKey(c.x(), c.y(), c.z()); }
  const std::vector<Eigen::Vector3d>* pts_;
  double h_;
  std::unordered_map<uint64_t, std::vector<uint32_t>> cells_;
};

// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5).
inline Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                         const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + ab * (d1 / (d1 - d3));
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + ac * (d2 / (d2 - d6));
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// Static 3-d tree for exact nearest-point queries from many threads (read-only after construction;
// median splits on the widest axis, ties by index, so the tree and every answer are deterministic).
class KdTree {
 public:
  explicit KdTree(const std::vector<Eigen::Vector3d>& pts)
      : pts_(&pts), idx_(pts.size()), axis_(pts.size(), 0), split_(pts.size(), 0.0) {
    for (size_t i = 0; i < idx_.size(); ++i) idx_[i] = static_cast<uint32_t>(i);
    if (!idx_.empty()) Build(0, idx_.size());
  }
  // (index, distance) of the nearest point; index -1 for an empty tree.
  std::pair<int64_t, double> Nearest(const Eigen::Vector3d& q) const {
    if (idx_.empty()) return {-1, std::numeric_limits<double>::infinity()};
    double best2 = std::numeric_limits<double>::infinity();
    int64_t best = -1;
    Search(0, idx_.size(), q, &best, &best2);
    return {best, std::sqrt(best2)};
  }

 private:
  static constexpr size_t kLeaf = 8;
  void Build(size_t lo, size_t hi) {
    if (hi - lo <= kLeaf) return;
    Eigen::Vector3d a = (*pts_)[idx_[lo]], b = a;
    for (size_t i = lo; i < hi; ++i) {
      a = a.cwiseMin((*pts_)[idx_[i]]);
      b = b.cwiseMax((*pts_)[idx_[i]]);
    }
    int axis;
    (b - a).maxCoeff(&axis);
    const size_t mid = (lo + hi) / 2;
    std::nth_element(idx_.begin() + lo, idx_.begin() + mid, idx_.begin() + hi, [&](uint32_t x, uint32_t y) {
      const double px = (*pts_)[x][axis], py = (*pts_)[y][axis];
      return px < py || (px == py && x < y);
    });
    axis_[mid] = static_cast<uint8_t>(axis);  // every inner node has its own mid
    split_[mid] = (*pts_)[idx_[mid]][axis];
    Build(lo, mid);
    Build(mid, hi);
  }
  void Search(size_t lo, size_t hi, const Eigen::Vector3d& q, int64_t* best, double* best2) const {
    if (hi - lo <= kLeaf) {
      for (size_t i = lo; i < hi; ++i) {
        const uint32_t k = idx_[i];
        const double d2 = ((*pts_)[k] - q).squaredNorm();
        if (d2 < *best2 || (d2 == *best2 && k < *best)) {
          *best2 = d2;
          *best = k;
        }
      }
      return;
    }
    const size_t mid = (lo + hi) / 2;
    const double diff = q[axis_[mid]] - split_[mid];
    if (diff < 0) {
      Search(lo, mid, q, best, best2);
      if (diff * diff <= *best2) Search(mid, hi, q, best, best2);
    } else {
      Search(mid, hi, q, best, best2);
      if (diff * diff <= *best2) Search(lo, mid, q, best, best2);
    }
  }
  const std::vector<Eigen::Vector3d>* pts_;
  std::vector<uint32_t> idx_;
  std::vector<uint8_t> axis_;
  std::vector<double> split_;
};

}  // namespace closecap::internal

#include "pipeline/ply/ply.h"

namespace closecap::internal {

// Moves every vertex with at least 3 input points within `radius` onto their plane: the weighted
// centroid (weights (1 - d^2/r^2)^2) and the weighted mean of their normals, when those agree (the
// mean's length is at least half the weight: not across a thin wall seen from both sides). The
// move is along that normal and at most radius / 2. Returns how many vertices moved.
size_t FitVerticesToPoints(TriangleMesh* mesh, const PointCloud& cloud, double radius);

// Number of distinct cubes of side `cell` that contain a point.
size_t CountOccupiedCells(const std::vector<Eigen::Vector3d>& points, double cell);

}  // namespace closecap::internal
