// Exact nearest-neighbour distances for tests (uniform hash grid, ring search),
// independent of the CGAL/PCL code under test.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

namespace closecap::testing {

class GridNN {
 public:
  GridNN(const std::vector<Eigen::Vector3d>& pts, double cell) : pts_(pts), h_(cell) {
    for (size_t i = 0; i < pts_.size(); ++i) cells_[Key(Cell(pts_[i]))].push_back(static_cast<uint32_t>(i));
  }
  // Distance to the nearest point; +inf if none within max_rings cells.
  double Distance(const Eigen::Vector3d& q, int max_rings = 64) const {
    const Eigen::Vector3i c = Cell(q);
    double best2 = std::numeric_limits<double>::infinity();
    for (int r = 0; r <= max_rings; ++r) {
      for (int dx = -r; dx <= r; ++dx)
        for (int dy = -r; dy <= r; ++dy)
          for (int dz = -r; dz <= r; ++dz) {
            if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != r) continue;
            auto it = cells_.find(Key(c + Eigen::Vector3i(dx, dy, dz)));
            if (it == cells_.end()) continue;
            for (uint32_t i : it->second) best2 = std::min(best2, (pts_[i] - q).squaredNorm());
          }
      // Every point outside the searched cube is farther than r * h.
      if (best2 <= (r * h_) * (r * h_)) break;
    }
    return std::sqrt(best2);
  }

 private:
  Eigen::Vector3i Cell(const Eigen::Vector3d& p) const {
    return Eigen::Vector3i(static_cast<int>(std::floor(p.x() / h_)), static_cast<int>(std::floor(p.y() / h_)),
                           static_cast<int>(std::floor(p.z() / h_)));
  }
  static uint64_t Key(const Eigen::Vector3i& c) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(c.x()) & 0x1fffff) << 42) |
           (static_cast<uint64_t>(static_cast<uint32_t>(c.y()) & 0x1fffff) << 21) |
           (static_cast<uint64_t>(static_cast<uint32_t>(c.z()) & 0x1fffff));
  }
  std::vector<Eigen::Vector3d> pts_;
  double h_;
  std::unordered_map<uint64_t, std::vector<uint32_t>> cells_;
};

inline double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + m, v.end());
  return v[m];
}

}  // namespace closecap::testing
