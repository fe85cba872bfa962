// The parts of the meshing library that need no CGAL (fast to rebuild).
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "pipeline/polygon2d.h"
#include "stages/poisson_mesh/poisson_mesh.h"
#include "stages/poisson_mesh/spatial_grid.h"

namespace closecap {

Status PoissonMeshOptions::Check() const {
  if (spacing_neighbors < 2) return InvalidArgument("poisson_mesh: spacing_neighbors must be >= 2");
  if (normal_neighbors < 3) return InvalidArgument("poisson_mesh: normal_neighbors must be >= 3");
  if (max_points != 0 && max_points < 1000)
    return InvalidArgument("poisson_mesh: max_points must be 0 (never downsample) or >= 1000");
  if (!(sm_angle > 0.0 && sm_angle <= 30.0))
    return InvalidArgument("poisson_mesh: sm_angle must be in (0, 30] degrees (mesher terminates only below 30)");
  if (depth != 0 && (depth < 4 || depth > 11))
    return InvalidArgument("poisson_mesh: depth must be 0 (derived from the point spacing) or in [4, 11]");
  if (!(resolution_spacings > 0.0)) return InvalidArgument("poisson_mesh: resolution_spacings must be > 0");
  if (!(qa_max_far_fraction >= 0.0 && qa_max_far_fraction <= 1.0))
    return InvalidArgument("poisson_mesh: qa_max_far_fraction must be in [0, 1]");
  if (!(qa_distance_leaves > 0.0) || !(qa_distance_noise >= 0.0))
    return InvalidArgument("poisson_mesh: qa_distance_leaves must be > 0 and qa_distance_noise >= 0");
  if (!(qa_min_vertex_fraction >= 0.0)) return InvalidArgument("poisson_mesh: qa_min_vertex_fraction must be >= 0");
  if (!(sm_radius > 0.0)) return InvalidArgument("poisson_mesh: sm_radius must be > 0");
  if (!(sm_distance > 0.0)) return InvalidArgument("poisson_mesh: sm_distance must be > 0");
  if (!(local_iso_radius >= 0.0)) return InvalidArgument("poisson_mesh: local_iso_radius must be >= 0");
  if (!(near_data_distance > 0.0)) return InvalidArgument("poisson_mesh: near_data_distance must be > 0");
  if (max_faces != 0 && max_faces < 100)
    return InvalidArgument("poisson_mesh: max_faces must be 0 (no decimation) or >= 100");
  for (const auto& s : sensor_positions)
    if (!s.allFinite()) return InvalidArgument("poisson_mesh: sensor position is not finite");
  if (floor_cap && !(std::isfinite(floor_z) && floor_cap_band >= 0 && floor_cap_min_width >= 0 &&
                     floor_cap_spacing >= 0 && floor_cap_inset >= 0 && floor_cap_column_radius >= 0 &&
                     floor_cap_link >= 0))
    return InvalidArgument(
        "poisson_mesh: floor_cap needs a finite floor_z and floor_cap_band, floor_cap_spacing, floor_cap_min_width, "
        "floor_cap_inset, floor_cap_column_radius, floor_cap_link >= 0 (0 = derived from the input)");
  return Status::Ok();
}

namespace {

struct FloorCapLengths {
  double band, spacing, inset, column, link;
};

FloorCapLengths ResolveFloorCap(const PoissonMeshOptions& o, const CloudStats& st) {
  const double s = st.spacing > 0 ? st.spacing : 0.002;
  FloorCapLengths l;
  l.band = o.floor_cap_band > 0 ? o.floor_cap_band : std::max(3 * s, 4 * st.noise);
  l.spacing = o.floor_cap_spacing > 0 ? o.floor_cap_spacing : s;
  l.inset = o.floor_cap_inset > 0 ? o.floor_cap_inset : s;
  l.column = o.floor_cap_column_radius > 0 ? o.floor_cap_column_radius : 4 * s;
  l.link = o.floor_cap_link > 0 ? o.floor_cap_link : 4 * s + l.band;
  return l;
}

int64_t Cell2(double v, double h) { return static_cast<int64_t>(std::floor(v / h)); }
uint64_t Key2(int64_t x, int64_t y) { return (static_cast<uint64_t>(x) << 32) ^ (static_cast<uint64_t>(y) & 0xffffffffu); }

}  // namespace

PointCloud FloorCapPoints(const PointCloud& cloud, const PoissonMeshOptions& o) {
  return FloorCapPoints(cloud, o, MeasureCloud(cloud.points));
}

PointCloud FloorCapPoints(const PointCloud& cloud, const PoissonMeshOptions& o, const CloudStats& stats) {
  PointCloud cap;
  if (!o.floor_cap) return cap;
  const FloorCapLengths len = ResolveFloorCap(o, stats);
  // Contact points (within the band above the floor), grouped by 2-D links of at most len.link.
  std::vector<Eigen::Vector2d> base;
  for (const auto& p : cloud.points)
    if (p.z() - o.floor_z < len.band) base.emplace_back(p.x(), p.y());
  if (base.size() < 3) return cap;
  std::vector<int> parent(base.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  std::unordered_map<uint64_t, std::vector<int>> link_grid;
  for (size_t i = 0; i < base.size(); ++i)
    link_grid[Key2(Cell2(base[i].x(), len.link), Cell2(base[i].y(), len.link))].push_back(static_cast<int>(i));
  for (size_t i = 0; i < base.size(); ++i) {
    const int64_t cx = Cell2(base[i].x(), len.link), cy = Cell2(base[i].y(), len.link);
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        auto it = link_grid.find(Key2(cx + dx, cy + dy));
        if (it == link_grid.end()) continue;
        for (int j : it->second) {
          if (j <= static_cast<int>(i) || (base[j] - base[i]).squaredNorm() > len.link * len.link) continue;
          int a = find(static_cast<int>(i)), b = find(j);
          if (a != b) parent[std::max(a, b)] = std::min(a, b);
        }
      }
  }
  std::vector<std::vector<Eigen::Vector2d>> contacts;  // ordered by their first point
  std::unordered_map<int, size_t> contact_of_root;
  for (size_t i = 0; i < base.size(); ++i) {
    const int r = find(static_cast<int>(i));
    auto it = contact_of_root.find(r);
    if (it == contact_of_root.end()) {
      it = contact_of_root.emplace(r, contacts.size()).first;
      contacts.emplace_back();
    }
    contacts[it->second].push_back(base[i]);
  }
  // Columns above the band: the lowest point within len.column of a grid point (x, y) says what the
  // surface above it is.
  const double cr = len.column;
  std::unordered_map<uint64_t, std::vector<size_t>> columns;
  for (size_t i = 0; i < cloud.size(); ++i) {
    const auto& p = cloud.points[i];
    if (p.z() - o.floor_z >= len.band) columns[Key2(Cell2(p.x(), cr), Cell2(p.y(), cr))].push_back(i);
  }
  const bool has_normals = cloud.has_normals();
  auto supported = [&](const Eigen::Vector2d& q) {
    const int64_t cx = Cell2(q.x(), cr), cy = Cell2(q.y(), cr);
    double lowest = std::numeric_limits<double>::infinity();
    size_t lowest_i = 0;
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        auto it = columns.find(Key2(cx + dx, cy + dy));
        if (it == columns.end()) continue;
        for (size_t i : it->second) {
          const auto& p = cloud.points[i];
          if ((Eigen::Vector2d(p.x(), p.y()) - q).squaredNorm() > cr * cr) continue;
          if (p.z() < lowest || (p.z() == lowest && i < lowest_i)) {
            lowest = p.z();
            lowest_i = i;
          }
        }
      }
    if (!std::isfinite(lowest)) return false;                                 // nothing seen above
    if (has_normals && cloud.normals[lowest_i].z() < -0.5) return false;  // a seen underside, off the floor
    return true;
  };
  // Grid points (global lattice, so overlapping contacts give each point once), sorted.
  const double s = len.spacing;
  std::vector<std::pair<int64_t, int64_t>> cells;
  for (const auto& contact : contacts) {
    std::vector<Eigen::Vector2d> hull = ConvexHull2d(contact);
    if (hull.size() < 3 || ConvexWidth2d(hull) < o.floor_cap_min_width) continue;
    Eigen::Vector2d lo = hull[0], hi = hull[0];
    for (const auto& q : hull) {
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
    for (int64_t iy = Cell2(lo.y(), s); iy * s <= hi.y(); ++iy)
      for (int64_t ix = Cell2(lo.x(), s); ix * s <= hi.x(); ++ix) {
        const Eigen::Vector2d q(ix * s, iy * s);
        if (OutsideConvex2d(hull, q) <= -len.inset && supported(q)) cells.emplace_back(iy, ix);
      }
  }
  std::sort(cells.begin(), cells.end());
  cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  for (const auto& [iy, ix] : cells) {
    cap.points.emplace_back(ix * s, iy * s, o.floor_z);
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
  j["method"] = method;
  j["noise_m"] = noise;
  j["depth"] = depth;
  j["leaf_m"] = leaf;
  j["holes_filled"] = holes_filled;
  j["occupied_cells"] = occupied_cells;
  j["vertices_before_decimation"] = vertices_before_decimation;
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
  j["points_to_mesh_mean_m"] = points_to_mesh_mean;
  j["points_to_mesh_max_m"] = points_to_mesh_max;
  j["points_far_fraction"] = points_far_fraction;
  j["qa_distance_m"] = qa_distance;
  j["seconds"] = {{"downsample", time_downsample}, {"normals", time_normals},
                  {"spacing", time_spacing},       {"poisson", time_poisson},
                  {"component", time_component},   {"decimate", time_decimate},
                  {"trim", time_trim},             {"colors", time_colors},
                  {"qa", time_qa},                 {"total", time_total}};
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


namespace {

// Calls fn(dx, dy, dz) for the cells on the surface of the cube of half-width r (r = 0: the centre).
template <typename Fn>
void ForEachShellCell(int r, Fn&& fn) {
  for (int dz = -r; dz <= r; ++dz)
    for (int dy = -r; dy <= r; ++dy) {
      const bool face = std::abs(dz) == r || std::abs(dy) == r;
      if (face) {
        for (int dx = -r; dx <= r; ++dx) fn(dx, dy, dz);
      } else {
        fn(-r, dy, dz);
        if (r != 0) fn(r, dy, dz);
      }
    }
}

// The k nearest distances (excluding index `self`) by growing radius searches.
void NearestK(const internal::PointGrid& grid, const std::vector<Eigen::Vector3d>& pts, size_t self, size_t k,
              std::vector<std::pair<double, uint32_t>>* out) {
  double r = grid.cell();
  for (int it = 0; it < 12; ++it, r *= 2) {
    out->clear();
    grid.ForEachWithin(pts[self], r, [&](uint32_t i, double d2) {
      if (i != self) out->emplace_back(d2, i);
    });
    if (out->size() >= k) break;
  }
  const size_t m = std::min(k, out->size());
  std::partial_sort(out->begin(), out->begin() + m, out->end());
  out->resize(m);
}

}  // namespace

CloudStats MeasureCloud(const std::vector<Eigen::Vector3d>& pts) {
  CloudStats st;
  const size_t n = pts.size();
  if (n < 8) return st;
  Eigen::Vector3d lo = pts[0], hi = pts[0];
  for (const auto& p : pts) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  // Cell: the spacing of n points spread over the bounding box's surface (a few true spacings).
  const Eigen::Vector3d e = (hi - lo).cwiseMax(1e-6);
  const double area = 2 * (e.x() * e.y() + e.y() * e.z() + e.x() * e.z());
  internal::PointGrid grid(pts, std::max(std::sqrt(area / n), 1e-6));
  const size_t stride = std::max<size_t>(1, n / 5000);
  double spacing_sum = 0;
  size_t spacing_n = 0;
  std::vector<double> residuals;
  std::vector<std::pair<double, uint32_t>> nn;
  for (size_t i = 0; i < n; i += stride) {
    NearestK(grid, pts, i, 19, &nn);
    if (nn.size() < 6) continue;
    double s = 0;
    for (size_t k = 0; k < 6; ++k) s += std::sqrt(nn[k].first);
    spacing_sum += s / 6;
    ++spacing_n;
    if (nn.size() < 19) continue;
    Eigen::Vector3d c = pts[i];
    for (const auto& [d2, j] : nn) c += pts[j];
    c /= static_cast<double>(nn.size() + 1);
    Eigen::Matrix3d cov = (pts[i] - c) * (pts[i] - c).transpose();
    for (const auto& [d2, j] : nn) cov += (pts[j] - c) * (pts[j] - c).transpose();
    cov /= static_cast<double>(nn.size() + 1);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov, Eigen::EigenvaluesOnly);
    residuals.push_back(std::sqrt(std::max(eig.eigenvalues()[0], 0.0)));
  }
  if (spacing_n) st.spacing = spacing_sum / spacing_n;
  if (!residuals.empty()) {
    const size_t m = residuals.size() / 2;
    std::nth_element(residuals.begin(), residuals.begin() + m, residuals.end());
    st.noise = residuals[m];
  }
  return st;
}

std::vector<double> PointToMeshDistances(const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& queries,
                                         double max_distance) {
  std::vector<double> out(queries.size(), max_distance);
  if (mesh.faces.empty() || queries.empty()) return out;
  double edge = 0;
  for (const auto& f : mesh.faces) edge += (mesh.vertices[f[1]] - mesh.vertices[f[0]]).norm();
  edge /= mesh.faces.size();
  // Two levels: triangles in the cells of side h their boxes overlap; triangles spanning more than
  // 8^3 such cells (a hole's fan, a decimated mesh's large faces) in a grid 16 times coarser, and the
  // few spanning more than 8^3 of those in a list every query checks.
  struct Level {
    double h;
    std::unordered_map<uint64_t, std::vector<uint32_t>> cells;
    int64_t Cell(double v) const { return static_cast<int64_t>(std::floor(v / h)); }
  };
  Level levels[2];
  levels[0].h = std::max(edge, max_distance / 64);
  levels[1].h = 16 * levels[0].h;
  std::vector<uint32_t> huge;
  for (size_t t = 0; t < mesh.faces.size(); ++t) {
    const auto& f = mesh.faces[t];
    const Eigen::Vector3d lo = mesh.vertices[f[0]].cwiseMin(mesh.vertices[f[1]]).cwiseMin(mesh.vertices[f[2]]);
    const Eigen::Vector3d hi = mesh.vertices[f[0]].cwiseMax(mesh.vertices[f[1]]).cwiseMax(mesh.vertices[f[2]]);
    bool placed = false;
    for (Level& l : levels) {
      const double n = double(l.Cell(hi.x()) - l.Cell(lo.x()) + 1) * double(l.Cell(hi.y()) - l.Cell(lo.y()) + 1) *
                       double(l.Cell(hi.z()) - l.Cell(lo.z()) + 1);
      if (n > 512) continue;
      for (int64_t x = l.Cell(lo.x()); x <= l.Cell(hi.x()); ++x)
        for (int64_t y = l.Cell(lo.y()); y <= l.Cell(hi.y()); ++y)
          for (int64_t z = l.Cell(lo.z()); z <= l.Cell(hi.z()); ++z)
            l.cells[internal::GridKey(x, y, z)].push_back(static_cast<uint32_t>(t));
      placed = true;
      break;
    }
    if (!placed) huge.push_back(static_cast<uint32_t>(t));
  }
  auto dist2 = [&](const Eigen::Vector3d& q, uint32_t t) {
    const auto& f = mesh.faces[t];
    return (internal::ClosestOnTriangle(q, mesh.vertices[f[0]], mesh.vertices[f[1]], mesh.vertices[f[2]]) - q)
        .squaredNorm();
  };
  tbb::parallel_for(tbb::blocked_range<size_t>(0, queries.size(), 256), [&](const tbb::blocked_range<size_t>& rg) {
    for (size_t i = rg.begin(); i != rg.end(); ++i) {
      const Eigen::Vector3d& q = queries[i];
      double best2 = max_distance * max_distance;
      for (uint32_t t : huge) best2 = std::min(best2, dist2(q, t));
      for (const Level& l : levels) {
        if (l.cells.empty()) continue;
        const int64_t cx = l.Cell(q.x()), cy = l.Cell(q.y()), cz = l.Cell(q.z());
        const int max_rings = static_cast<int>(std::ceil(max_distance / l.h)) + 1;
        for (int r = 0; r <= max_rings; ++r) {
          ForEachShellCell(r, [&](int dx, int dy, int dz) {
            auto it = l.cells.find(internal::GridKey(cx + dx, cy + dy, cz + dz));
            if (it == l.cells.end()) return;
            for (uint32_t t : it->second) best2 = std::min(best2, dist2(q, t));
          });
          // A triangle in no visited cell is farther than q's distance to the visited cube's boundary
          // (its box misses the cube).
          const double bound = std::min({q.x() - (cx - r) * l.h, (cx + r + 1) * l.h - q.x(), q.y() - (cy - r) * l.h,
                                         (cy + r + 1) * l.h - q.y(), q.z() - (cz - r) * l.h, (cz + r + 1) * l.h - q.z()});
          if (best2 <= bound * bound) break;
        }
      }
      out[i] = std::min(std::sqrt(best2), max_distance);
    }
  });
  return out;
}

size_t FillSmallHoles(TriangleMesh* mesh, size_t max_edges) {
  auto key = [](int a, int b) { return (static_cast<uint64_t>(a) << 32) | static_cast<uint32_t>(b); };
  std::unordered_map<uint64_t, int> directed;
  directed.reserve(mesh->faces.size() * 3);
  for (const auto& f : mesh->faces)
    for (int k = 0; k < 3; ++k) ++directed[key(f[k], f[(k + 1) % 3])];
  // Boundary half-edges a -> b (no b -> a), in face order; a vertex with two of them is ambiguous.
  std::vector<std::pair<int, int>> boundary;
  for (const auto& f : mesh->faces)
    for (int k = 0; k < 3; ++k) {
      const int a = f[k], b = f[(k + 1) % 3];
      if (directed.find(key(b, a)) == directed.end()) boundary.emplace_back(a, b);
    }
  std::unordered_map<int, int> next;
  std::unordered_map<int, int> starts;
  for (const auto& [a, b] : boundary) {
    next[a] = b;
    ++starts[a];
  }
  std::unordered_map<int, char> used;
  size_t filled = 0;
  for (const auto& [a0, b0] : boundary) {
    if (used.count(a0)) continue;
    std::vector<int> loop;
    int v = a0;
    bool ok = true;
    while (true) {
      if (starts[v] != 1 || used.count(v)) {
        ok = false;
        break;
      }
      loop.push_back(v);
      used[v] = 1;
      auto it = next.find(v);
      if (it == next.end()) {
        ok = false;
        break;
      }
      v = it->second;
      if (v == a0) break;
      if (max_edges != 0 && loop.size() > max_edges) {
        ok = false;
        break;
      }
    }
    if (!ok || loop.size() < 3) continue;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int u : loop) c += mesh->vertices[u];
    c /= static_cast<double>(loop.size());
    const int ci = static_cast<int>(mesh->vertices.size());
    mesh->vertices.push_back(c);
    if (!mesh->colors.empty()) mesh->colors.push_back(mesh->colors[loop[0]]);
    if (!mesh->normals.empty()) mesh->normals.push_back(mesh->normals[loop[0]]);
    for (size_t i = 0; i < loop.size(); ++i) mesh->faces.emplace_back(loop[(i + 1) % loop.size()], loop[i], ci);
    ++filled;
  }
  return filled;
}

namespace internal {

size_t FitVerticesToPoints(TriangleMesh* mesh, const PointCloud& cloud, double radius) {
  if (!cloud.has_normals() || !(radius > 0)) return 0;
  PointGrid grid(cloud.points, radius);
  std::vector<Eigen::Vector3d> moved = mesh->vertices;
  std::vector<char> did(mesh->vertices.size(), 0);
  const double r2 = radius * radius;
  tbb::parallel_for(tbb::blocked_range<size_t>(0, mesh->vertices.size(), 512), [&](const tbb::blocked_range<size_t>& rg) {
    for (size_t v = rg.begin(); v != rg.end(); ++v) {
      const Eigen::Vector3d& q = mesh->vertices[v];
      double sw = 0;
      int count = 0;
      Eigen::Vector3d c = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero();
      grid.ForEachWithin(q, radius, [&](uint32_t i, double d2) {
        const double w = (1 - d2 / r2) * (1 - d2 / r2);
        sw += w;
        c += w * cloud.points[i];
        n += w * cloud.normals[i];
        ++count;
      });
      if (count < 3 || !(sw > 0) || n.norm() < 0.5 * sw) continue;
      c /= sw;
      n.normalize();
      double step = (q - c).dot(n);
      step = std::clamp(step, -0.5 * radius, 0.5 * radius);
      moved[v] = q - step * n;
      did[v] = 1;
    }
  });
  mesh->vertices = std::move(moved);
  return static_cast<size_t>(std::count(did.begin(), did.end(), 1));
}

size_t CountOccupiedCells(const std::vector<Eigen::Vector3d>& points, double cell) {
  std::vector<uint64_t> keys;
  keys.reserve(points.size());
  for (const auto& p : points)
    keys.push_back(GridKey(static_cast<int64_t>(std::floor(p.x() / cell)), static_cast<int64_t>(std::floor(p.y() / cell)),
                           static_cast<int64_t>(std::floor(p.z() / cell))));
  std::sort(keys.begin(), keys.end());
  return static_cast<size_t>(std::unique(keys.begin(), keys.end()) - keys.begin());
}

}  // namespace internal

}  // namespace closecap
