// The parts of the meshing library that need no CGAL (fast to rebuild).
#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "pipeline/polygon2d.h"
#include "stages/poisson_mesh/poisson_mesh.h"

namespace closecap {

Status PoissonMeshOptions::Check() const {
  if (spacing_neighbors < 2) return InvalidArgument("poisson_mesh: spacing_neighbors must be >= 2");
  if (normal_neighbors < 3) return InvalidArgument("poisson_mesh: normal_neighbors must be >= 3");
  if (max_points != 0 && max_points < 1000)
    return InvalidArgument("poisson_mesh: max_points must be 0 (never downsample) or >= 1000");
  if (!(sm_angle > 0.0 && sm_angle <= 30.0))
    return InvalidArgument("poisson_mesh: sm_angle must be in (0, 30] degrees (mesher terminates only below 30)");
  if (!(sm_radius > 0.0)) return InvalidArgument("poisson_mesh: sm_radius must be > 0");
  if (!(sm_distance > 0.0)) return InvalidArgument("poisson_mesh: sm_distance must be > 0");
  if (!(local_iso_radius >= 0.0)) return InvalidArgument("poisson_mesh: local_iso_radius must be >= 0");
  if (!(near_data_distance > 0.0)) return InvalidArgument("poisson_mesh: near_data_distance must be > 0");
  if (max_faces != 0 && max_faces < 100)
    return InvalidArgument("poisson_mesh: max_faces must be 0 (no decimation) or >= 100");
  for (const auto& s : sensor_positions)
    if (!s.allFinite()) return InvalidArgument("poisson_mesh: sensor position is not finite");
  if (floor_cap && !(std::isfinite(floor_z) && floor_cap_band > 0 && floor_cap_min_width >= 0 &&
                     floor_cap_spacing > 0 && floor_cap_inset >= 0 && floor_cap_column_radius > 0))
    return InvalidArgument(
        "poisson_mesh: floor_cap needs a finite floor_z, floor_cap_band > 0, floor_cap_spacing > 0, "
        "floor_cap_min_width >= 0, floor_cap_inset >= 0 and floor_cap_column_radius > 0");
  return Status::Ok();
}

PointCloud FloorCapPoints(const PointCloud& cloud, const PoissonMeshOptions& o) {
  PointCloud cap;
  if (!o.floor_cap) return cap;
  std::vector<Eigen::Vector2d> base;
  for (const auto& p : cloud.points)
    if (p.z() - o.floor_z < o.floor_cap_band) base.emplace_back(p.x(), p.y());
  std::vector<Eigen::Vector2d> hull = ConvexHull2d(base);
  if (hull.size() < 3 || ConvexWidth2d(hull) < o.floor_cap_min_width) return cap;
  Eigen::Vector2d lo = hull[0], hi = hull[0];
  for (const auto& q : hull) {
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  // Columns with data above them (hash grid of the points' x, y, cell = the column radius).
  const double cr = o.floor_cap_column_radius;
  auto key = [cr](double x, double y) {
    return (static_cast<int64_t>(std::floor(x / cr)) << 32) ^ (static_cast<int64_t>(std::floor(y / cr)) & 0xffffffff);
  };
  std::unordered_map<int64_t, std::vector<Eigen::Vector2d>> columns;
  for (const auto& p : cloud.points)
    if (p.z() - o.floor_z >= o.floor_cap_band) columns[key(p.x(), p.y())].emplace_back(p.x(), p.y());
  auto covered = [&](const Eigen::Vector2d& q) {
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        auto it = columns.find(key(q.x() + dx * cr, q.y() + dy * cr));
        if (it == columns.end()) continue;
        for (const auto& c : it->second)
          if ((c - q).squaredNorm() <= cr * cr) return true;
      }
    return false;
  };
  const double s = o.floor_cap_spacing;
  for (double y = std::floor(lo.y() / s) * s; y <= hi.y(); y += s)
    for (double x = std::floor(lo.x() / s) * s; x <= hi.x(); x += s)
      if (OutsideConvex2d(hull, Eigen::Vector2d(x, y)) <= -o.floor_cap_inset && covered(Eigen::Vector2d(x, y))) {
        cap.points.emplace_back(x, y, o.floor_z);
        cap.normals.emplace_back(0, 0, -1);
      }
  return cap;
}

std::string PoissonMeshReport::ToJson() const {
  nlohmann::ordered_json j;
  j["input_points"] = input_points;
  j["meshed_points"] = meshed_points;
  j["floor_cap_points"] = floor_cap_points;
  j["normals_estimated"] = normals_estimated;
  j["unoriented_dropped"] = unoriented_dropped;
  j["spacing_m"] = spacing;
  j["raw_faces"] = raw_faces;
  j["components"] = components;
  j["faces_after_component"] = faces_after_component;
  j["faces_after_decimation"] = faces_after_decimation;
  j["faces_after_trim"] = faces_after_trim;
  j["vertices"] = vertices;
  j["faces"] = faces;
  j["watertight"] = watertight;
  j["far_from_data_area_fraction"] = far_from_data_area_fraction;
  j["far_from_data_max_m"] = far_from_data_max;
  j["seconds"] = {{"downsample", time_downsample}, {"normals", time_normals},
                  {"spacing", time_spacing},       {"poisson", time_poisson},
                  {"component", time_component},   {"decimate", time_decimate},
                  {"trim", time_trim},             {"colors", time_colors},
                  {"total", time_total}};
  return j.dump(2);
}

bool IsWatertight(const TriangleMesh& mesh) {
  if (mesh.faces.empty()) return false;
  // Directed edge (a, b) -> count; watertight iff each directed edge occurs once
  // and its reverse occurs once.
  std::unordered_map<uint64_t, int> directed;
  directed.reserve(mesh.faces.size() * 3);
  auto key = [](int a, int b) { return (static_cast<uint64_t>(a) << 32) | static_cast<uint32_t>(b); };
  for (const auto& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      int a = f[k], b = f[(k + 1) % 3];
      if (a == b) return false;
      if (++directed[key(a, b)] > 1) return false;
    }
  }
  for (const auto& [k, n] : directed) {
    int a = static_cast<int>(k >> 32), b = static_cast<int>(k & 0xffffffffu);
    if (directed.find(key(b, a)) == directed.end()) return false;
  }
  return true;
}

size_t CountComponents(const TriangleMesh& mesh) {
  std::vector<int> parent(mesh.vertices.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  std::vector<char> used(mesh.vertices.size(), 0);
  for (const auto& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) used[f[k]] = 1;
    int a = find(f[0]);
    for (int k = 1; k < 3; ++k) {
      int b = find(f[k]);
      if (a != b) parent[b] = a;
    }
  }
  size_t n = 0;
  for (size_t v = 0; v < parent.size(); ++v)
    if (used[v] && find(static_cast<int>(v)) == static_cast<int>(v)) ++n;
  return n;
}

void CanonicalizeMesh(TriangleMesh* m) {
  const size_t nv = m->vertices.size();
  std::vector<size_t> order(nv);
  std::iota(order.begin(), order.end(), 0);
  auto less = [&](size_t a, size_t b) {
    const auto& p = m->vertices[a];
    const auto& q = m->vertices[b];
    if (p.x() != q.x()) return p.x() < q.x();
    if (p.y() != q.y()) return p.y() < q.y();
    return p.z() < q.z();
  };
  std::stable_sort(order.begin(), order.end(), less);
  std::vector<int> remap(nv);
  for (size_t i = 0; i < nv; ++i) remap[order[i]] = static_cast<int>(i);
  auto permute = [&](auto& v) {
    if (v.size() != nv) return;
    auto copy = v;
    for (size_t i = 0; i < nv; ++i) v[i] = copy[order[i]];
  };
  permute(m->vertices);
  permute(m->normals);
  permute(m->colors);
  for (auto& f : m->faces) {
    Eigen::Vector3i g(remap[f[0]], remap[f[1]], remap[f[2]]);
    int k = 0;
    if (g[1] < g[k]) k = 1;
    if (g[2] < g[k]) k = 2;
    f = Eigen::Vector3i(g[k], g[(k + 1) % 3], g[(k + 2) % 3]);  // keeps the orientation
  }
  std::sort(m->faces.begin(), m->faces.end(), [](const Eigen::Vector3i& a, const Eigen::Vector3i& b) {
    return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
  });
}

PointCloud VoxelDownsample(const PointCloud& cloud, double voxel) {
  const size_t n = cloud.size();
  std::vector<std::array<int64_t, 3>> keys(n);
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) keys[i][k] = static_cast<int64_t>(std::floor(cloud.points[i][k] / voxel));
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return keys[a] < keys[b]; });
  const bool hn = cloud.has_normals(), hc = cloud.has_colors();
  PointCloud out;
  for (size_t i = 0; i < n;) {
    size_t j = i;
    Eigen::Vector3d p = Eigen::Vector3d::Zero(), nn = Eigen::Vector3d::Zero(), c = Eigen::Vector3d::Zero();
    while (j < n && keys[order[j]] == keys[order[i]]) {
      size_t idx = order[j];
      p += cloud.points[idx];
      if (hn) nn += cloud.normals[idx];
      if (hc) c += Eigen::Vector3d(cloud.colors[idx][0], cloud.colors[idx][1], cloud.colors[idx][2]);
      ++j;
    }
    const double m = static_cast<double>(j - i);
    out.points.push_back(p / m);
    if (hn) {
      // Opposite normals in one voxel (thin parts) cancel: keep the first one then.
      out.normals.push_back(nn.norm() > 1e-9 ? Eigen::Vector3d(nn.normalized())
                                             : cloud.normals[order[i]]);
    }
    if (hc) {
      c /= m;
      out.colors.push_back({static_cast<uint8_t>(std::lround(c[0])), static_cast<uint8_t>(std::lround(c[1])),
                            static_cast<uint8_t>(std::lround(c[2]))});
    }
    i = j;
  }
  return out;
}

}  // namespace closecap
