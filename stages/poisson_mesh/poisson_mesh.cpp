// CGAL part of the meshing library (the only file that includes CGAL).
#include "stages/poisson_mesh/poisson_mesh.h"

// Must come before any CGAL header: see deterministic_arena.h for why.
#include "stages/poisson_mesh/deterministic_arena.h"
#define CGAL_ALLOCATOR(T) closecap::internal::ArenaAllocator<T>

#include <chrono>
#include <cstdio>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include <boost/iterator/counting_iterator.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_simplification/Policies/Edge_collapse/Count_stop_predicate.h>
#include <CGAL/Surface_mesh_simplification/edge_collapse.h>
#include <CGAL/compute_average_spacing.h>
#include <CGAL/jet_estimate_normals.h>
#include <CGAL/mst_orient_normals.h>
#include <CGAL/poisson_surface_reconstruction.h>
#include <CGAL/property_map.h>

#include "pipeline/log.h"
#include "stages/poisson_mesh/octree_poisson.h"
#include "stages/poisson_mesh/spatial_grid.h"

namespace closecap {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;
using Vector = K::Vector_3;
using Pwn = std::pair<Point, Vector>;
using Mesh = CGAL::Surface_mesh<Point>;
using PointMap = CGAL::First_of_pair_property_map<Pwn>;
using NormalMap = CGAL::Second_of_pair_property_map<Pwn>;

using TraitsBase = CGAL::Search_traits_3<K>;
using IndexMap = CGAL::Pointer_property_map<Point>::type;
using Traits = CGAL::Search_traits_adapter<std::size_t, IndexMap, TraitsBase>;
using NeighborSearch = CGAL::Orthogonal_k_neighbor_search<Traits>;
using Tree = NeighborSearch::Tree;
using Distance = NeighborSearch::Distance;

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Nearest input point queries.
class Nearest {
 public:
  explicit Nearest(const std::vector<Eigen::Vector3d>& pts) {
    pts_.reserve(pts.size());
    for (const auto& p : pts) pts_.emplace_back(p.x(), p.y(), p.z());
    tree_ = std::make_unique<Tree>(boost::counting_iterator<std::size_t>(0),
                                   boost::counting_iterator<std::size_t>(pts_.size()), Tree::Splitter(),
                                   Traits(CGAL::make_property_map(pts_)));
    map_ = CGAL::make_property_map(pts_);
    tree_->build();
  }
  // (index, distance) of the nearest input point.
  std::pair<size_t, double> Query(const Eigen::Vector3d& q) const {
    Distance dist(map_);
    NeighborSearch search(*tree_, Point(q.x(), q.y(), q.z()), 1, 0, true, dist);
    auto it = search.begin();
    return {it->first, std::sqrt(it->second)};
  }

 private:
  std::vector<Point> pts_;
  IndexMap map_;
  std::unique_ptr<Tree> tree_;
};

void ToArrays(const Mesh& mesh, TriangleMesh* out) {
  out->vertices.clear();
  out->faces.clear();
  out->colors.clear();
  out->normals.clear();
  std::vector<int> index(mesh.number_of_vertices() + mesh.number_of_removed_vertices(), -1);
  for (auto v : mesh.vertices()) {
    index[v.idx()] = static_cast<int>(out->vertices.size());
    const Point& p = mesh.point(v);
    out->vertices.emplace_back(p.x(), p.y(), p.z());
  }
  for (auto f : mesh.faces()) {
    Eigen::Vector3i tri;
    int k = 0;
    for (auto v : CGAL::vertices_around_face(mesh.halfedge(f), mesh)) {
      if (k < 3) tri[k] = index[v.idx()];
      ++k;
    }
    if (k == 3) out->faces.push_back(tri);
  }
}

// Builds a Surface_mesh; faces that would make it non-manifold are dropped (counted).
size_t FromArrays(const TriangleMesh& in, Mesh* mesh) {
  mesh->clear();
  std::vector<Mesh::Vertex_index> vs;
  vs.reserve(in.vertices.size());
  for (const auto& p : in.vertices) vs.push_back(mesh->add_vertex(Point(p.x(), p.y(), p.z())));
  size_t dropped = 0;
  for (const auto& f : in.faces) {
    if (mesh->add_face(vs[f[0]], vs[f[1]], vs[f[2]]) == Mesh::null_face()) ++dropped;
  }
  return dropped;
}

// Drops unreferenced vertices, keeping the order of the rest.
void Compact(TriangleMesh* m) {
  std::vector<int> remap(m->vertices.size(), -1);
  for (const auto& f : m->faces)
    for (int k = 0; k < 3; ++k) remap[f[k]] = 0;
  int next = 0;
  std::vector<Eigen::Vector3d> vs;
  for (size_t v = 0; v < remap.size(); ++v) {
    if (remap[v] < 0) continue;
    remap[v] = next++;
    vs.push_back(m->vertices[v]);
  }
  for (auto& f : m->faces)
    for (int k = 0; k < 3; ++k) f[k] = remap[f[k]];
  m->vertices = std::move(vs);
}

double FaceArea(const TriangleMesh& m, const Eigen::Vector3i& f) {
  return 0.5 * (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm();
}
Eigen::Vector3d Centroid(const TriangleMesh& m, const Eigen::Vector3i& f) {
  return (m.vertices[f[0]] + m.vertices[f[1]] + m.vertices[f[2]]) / 3.0;
}

// Keeps the component with the largest face area near the data; returns the component count.
size_t KeepBestComponent(const Nearest& nearest, double near, TriangleMesh* m) {
  const size_t nv = m->vertices.size();
  std::vector<int> parent(nv);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& f : m->faces) {
    int a = find(f[0]);
    for (int k = 1; k < 3; ++k) {
      int b = find(f[k]);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);  // root = smallest index: deterministic
      a = find(f[0]);
    }
  }
  std::vector<char> is_root(nv, 0);
  for (const auto& f : m->faces) is_root[find(f[0])] = 1;
  const size_t count = static_cast<size_t>(std::count(is_root.begin(), is_root.end(), 1));
  if (count <= 1) return count;  // nothing to choose (and no queries to pay for)
  std::vector<double> score(nv, 0.0);
  for (const auto& f : m->faces)
    if (nearest.Query(Centroid(*m, f)).second <= near) score[find(f[0])] += FaceArea(*m, f);
  int best = -1;
  for (size_t v = 0; v < nv; ++v) {
    if (!is_root[v]) continue;
    if (best < 0 || score[v] > score[best]) best = static_cast<int>(v);
  }
  if (count > 1) {
    std::vector<Eigen::Vector3i> kept;
    for (const auto& f : m->faces)
      if (find(f[0]) == best) kept.push_back(f);
    m->faces = std::move(kept);
    Compact(m);
  }
  return count;
}

// Smallest voxel giving at most `target` points (geometric search).
PointCloud DownsampleTo(const PointCloud& cloud, size_t target) {
  Eigen::Vector3d lo = cloud.points[0], hi = cloud.points[0];
  for (const auto& p : cloud.points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  // A surface filling the box's largest face at `target` samples.
  Eigen::Vector3d ext = (hi - lo).cwiseMax(1e-9);
  double area = std::max({ext.x() * ext.y(), ext.y() * ext.z(), ext.x() * ext.z()}) * 2.0;
  double voxel = std::sqrt(area / static_cast<double>(target));
  PointCloud out = VoxelDownsample(cloud, voxel);
  for (int it = 0; it < 30 && out.size() > target; ++it) {
    voxel *= std::max(1.02, std::sqrt(static_cast<double>(out.size()) / target));
    out = VoxelDownsample(cloud, voxel);
  }
  // Shrink back while we are well below the target (keeps detail).
  for (int it = 0; it < 30 && out.size() < target * 0.85; ++it) {
    double v2 = voxel * std::min(0.98, std::sqrt(static_cast<double>(out.size()) / target) * 1.01);
    PointCloud o2 = VoxelDownsample(cloud, v2);
    if (o2.size() > target) break;
    voxel = v2;
    out = std::move(o2);
  }
  return out;
}

// CGAL::poisson_surface_reconstruction_delaunay, optionally contouring at a local isovalue
// (PoissonMeshOptions::local_iso_radius).
bool Reconstruct(const std::vector<Pwn>& pwn, double spacing, const PoissonMeshOptions& o, Mesh* out) {
  using Function = CGAL::Poisson_reconstruction_function<K>;
  using STr = CGAL::Surface_mesher::Surface_mesh_default_triangulation_3_generator<K>::Type;
  using C2t3 = CGAL::Surface_mesh_complex_2_in_triangulation_3<STr>;
  using Surface = CGAL::Implicit_surface_3<K>;
  Function function(pwn.begin(), pwn.end(), PointMap(), NormalMap());
  if (!function.compute_implicit_function()) return false;
  // The function is 0 at the median of its values at the input points (CGAL). Local isovalue:
  // the weighted mean of the values at the input points within R, weights (1 - d^2/R^2)^3, plus
  // weight `far_weight` on the global 0, so it is continuous and tends to CGAL's far from data.
  const double R = o.local_iso_radius * spacing;
  std::unordered_map<int64_t, std::vector<std::pair<Eigen::Vector3d, double>>> grid;
  auto cell = [R](double x) { return static_cast<int64_t>(std::floor(x / R)); };
  auto key = [](int64_t x, int64_t y, int64_t z) { return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791); };
  if (R > 0) {
    for (auto v = function.tr().finite_vertices_begin(); v != function.tr().finite_vertices_end(); ++v) {
      if (v->type() != 0) continue;  // Reconstruction_triangulation_3::INPUT
      const Point& p = v->point();
      grid[key(cell(p.x()), cell(p.y()), cell(p.z()))].push_back({Eigen::Vector3d(p.x(), p.y(), p.z()), v->f()});
    }
  }
  const double far_weight = 0.5;
  auto value = [&](const Point& p) -> double {
    const double f = function(p);
    if (!(R > 0)) return f;
    const Eigen::Vector3d q(p.x(), p.y(), p.z());
    double sw = far_weight, swf = 0;
    const int64_t cx = cell(q.x()), cy = cell(q.y()), cz = cell(q.z());
    for (int64_t dz = -1; dz <= 1; ++dz)
      for (int64_t dy = -1; dy <= 1; ++dy)
        for (int64_t dx = -1; dx <= 1; ++dx) {
          auto it = grid.find(key(cx + dx, cy + dy, cz + dz));
          if (it == grid.end()) continue;
          for (const auto& [pt, fv] : it->second) {
            const double d2 = (pt - q).squaredNorm() / (R * R);
            if (d2 >= 1) continue;
            const double w = (1 - d2) * (1 - d2) * (1 - d2);
            sw += w;
            swf += w * fv;
          }
        }
    return f - swf / sw;
  };
  const Point inner = function.get_inner_point();
  if (!(value(inner) < 0)) return false;
  const K::Sphere_3 bsphere = function.bounding_sphere();
  const double radius = std::sqrt(bsphere.squared_radius());
  const double sm_sphere_radius = 5.0 * radius;
  const double sm_dichotomy_error = o.sm_distance * spacing / 1000.0;
  Surface surface(value, K::Sphere_3(inner, sm_sphere_radius * sm_sphere_radius),
                  sm_dichotomy_error / sm_sphere_radius);
  CGAL::Surface_mesh_default_criteria_3<STr> criteria(o.sm_angle, o.sm_radius * spacing, o.sm_distance * spacing);
  STr tr;
  C2t3 c2t3(tr);
  CGAL::make_surface_mesh(c2t3, surface, criteria, CGAL::Manifold_with_boundary_tag());
  if (tr.number_of_vertices() == 0) return false;
  CGAL::facets_in_complex_2_to_triangle_mesh(c2t3, *out);
  return true;
}

}  // namespace

size_t KeepComponentNearData(TriangleMesh* mesh, const std::vector<Eigen::Vector3d>& points,
                             double near_distance) {
  if (mesh->faces.empty() || points.empty()) return CountComponents(*mesh);
  Nearest nearest(points);
  return KeepBestComponent(nearest, near_distance, mesh);
}

namespace {

// jet_estimate_normals, then oriented towards the nearest sensor position, or by
// mst_orient_normals (unorientable points are removed from pwn; their count is returned).
size_t EstimateNormalsPwn(std::vector<Pwn>* pwn, int k, const std::vector<Eigen::Vector3d>& sensors) {
  CGAL::jet_estimate_normals<CGAL::Sequential_tag>(*pwn, k,
                                                   CGAL::parameters::point_map(PointMap()).normal_map(NormalMap()));
  if (!sensors.empty()) {
    for (auto& [p, n] : *pwn) {
      Eigen::Vector3d q(p.x(), p.y(), p.z());
      const Eigen::Vector3d* best = &sensors[0];
      for (const auto& s : sensors)
        if ((s - q).squaredNorm() < (*best - q).squaredNorm()) best = &s;
      if ((*best - q).dot(Eigen::Vector3d(n.x(), n.y(), n.z())) < 0) n = -n;
    }
    return 0;
  }
  auto unoriented =
      CGAL::mst_orient_normals(*pwn, k, CGAL::parameters::point_map(PointMap()).normal_map(NormalMap()));
  const size_t dropped = static_cast<size_t>(std::distance(unoriented, pwn->end()));
  pwn->erase(unoriented, pwn->end());
  return dropped;
}

double SignedVolume(const TriangleMesh& m) {
  double v = 0;
  for (const auto& f : m.faces) v += m.vertices[f[0]].dot(m.vertices[f[1]].cross(m.vertices[f[2]]));
  return v / 6.0;
}

std::string Mm(double metres) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.2f mm", metres * 1e3);
  return buf;
}

}  // namespace

Status EstimateNormals(PointCloud* cloud, int k, const std::vector<Eigen::Vector3d>& sensor_positions) {
  if (cloud->size() < static_cast<size_t>(k) + 1 || k < 3)
    return InvalidArgument("EstimateNormals: need k >= 3 and more than k points");
  std::lock_guard<std::mutex> lock(internal::ArenaMutex());
  internal::ArenaReset();
  std::vector<Pwn> pwn(cloud->size());
  for (size_t i = 0; i < cloud->size(); ++i) {
    const auto& p = cloud->points[i];
    pwn[i].first = Point(p.x(), p.y(), p.z());
  }
  const bool keep_colors = cloud->has_colors() && !sensor_positions.empty();  // mst reorders the points
  EstimateNormalsPwn(&pwn, k, sensor_positions);
  if (!keep_colors) cloud->colors.clear();
  cloud->points.resize(pwn.size());
  cloud->normals.resize(pwn.size());
  for (size_t i = 0; i < pwn.size(); ++i) {
    cloud->points[i] = Eigen::Vector3d(pwn[i].first.x(), pwn[i].first.y(), pwn[i].first.z());
    cloud->normals[i] = Eigen::Vector3d(pwn[i].second.x(), pwn[i].second.y(), pwn[i].second.z()).normalized();
  }
  return Status::Ok();
}

Result<TriangleMesh> PoissonMesh(const PointCloud& cloud, const PoissonMeshOptions& options,
                                 PoissonMeshReport* report_out) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  // One reconstruction at a time per process: the arena is shared.
  std::lock_guard<std::mutex> lock(internal::ArenaMutex());
  internal::ArenaReset();
  PoissonMeshReport report;
  const auto t_start = std::chrono::steady_clock::now();
  // Every return after this point hands the report back (QA failures included).
  auto done = [&](Result<TriangleMesh> r) -> Result<TriangleMesh> {
    report.time_total = Seconds(t_start);
    if (report_out) *report_out = report;
    return r;
  };
  const bool octree = options.method == PoissonMethod::kOctree;
  report.method = octree ? "octree" : "delaunay";
  report.input_points = cloud.size();
  if (cloud.size() < 100)
    return done(InvalidArgument("poisson_mesh: need at least 100 points, got " + std::to_string(cloud.size())));
  for (const auto& p : cloud.points)
    if (!p.allFinite()) return done(InvalidArgument("poisson_mesh: input has a non-finite point"));
  const bool use_given_normals = cloud.has_normals() && !options.force_normal_estimation;

  // 0. The input's sampling: every derived default follows from it.
  auto t0 = std::chrono::steady_clock::now();
  const CloudStats stats = MeasureCloud(cloud.points);
  report.spacing = stats.spacing;
  report.noise = stats.noise;
  report.time_spacing = Seconds(t0);
  if (!(stats.spacing > 0.0) || !std::isfinite(stats.spacing))
    return done(InvalidArgument("poisson_mesh: average point spacing is zero (duplicate points?)"));
  const double resolution = std::max(stats.spacing, 2.0 * stats.noise);

  // 1. Downsample (the floor cap, made at its own spacing, after).
  t0 = std::chrono::steady_clock::now();
  const size_t max_points = options.max_points != 0 ? options.max_points : (octree ? 0 : 40000);
  PointCloud work;
  if (max_points != 0 && cloud.size() > max_points) {
    PointCloud src;
    src.points = cloud.points;
    if (use_given_normals) src.normals = cloud.normals;
    work = DownsampleTo(src, max_points);
  } else {
    work.points = cloud.points;
    if (use_given_normals) work.normals = cloud.normals;
  }
  PointCloud cap;
  if (options.floor_cap && use_given_normals) {
    cap = FloorCapPoints(cloud, options, stats);
    report.floor_cap_points = cap.size();
    work.points.insert(work.points.end(), cap.points.begin(), cap.points.end());
    work.normals.insert(work.normals.end(), cap.normals.begin(), cap.normals.end());
  }
  report.time_downsample = Seconds(t0);

  std::vector<Pwn> pwn(work.size());
  for (size_t i = 0; i < work.size(); ++i) {
    const auto& p = work.points[i];
    pwn[i].first = Point(p.x(), p.y(), p.z());
    if (use_given_normals) {
      Eigen::Vector3d n = work.normals[i];
      double len = n.norm();
      if (!(len > 1e-12) || !n.allFinite())
        return done(InvalidArgument("poisson_mesh: input normal #" + std::to_string(i) +
                                    " is zero or not finite (pass force_normal_estimation to recompute)"));
      n /= len;
      pwn[i].second = Vector(n.x(), n.y(), n.z());
    }
  }

  // 2. Normals.
  t0 = std::chrono::steady_clock::now();
  if (!use_given_normals) {
    report.normals_estimated = true;
    report.unoriented_dropped = EstimateNormalsPwn(&pwn, options.normal_neighbors, options.sensor_positions);
  }
  report.time_normals = Seconds(t0);
  report.meshed_points = pwn.size();
  if (pwn.size() < 100)
    return done(FailedPrecondition("poisson_mesh: only " + std::to_string(pwn.size()) +
                                   " points with oriented normals remain"));
  PointCloud oriented;  // what was meshed, with its normals (vertex fitting)
  oriented.points.resize(pwn.size());
  oriented.normals.resize(pwn.size());
  for (size_t i = 0; i < pwn.size(); ++i) {
    oriented.points[i] = Eigen::Vector3d(pwn[i].first.x(), pwn[i].first.y(), pwn[i].first.z());
    oriented.normals[i] = Eigen::Vector3d(pwn[i].second.x(), pwn[i].second.y(), pwn[i].second.z());
  }

  // 3-4. Poisson.
  TriangleMesh mesh;
  double spacing = stats.spacing;  // the unit of near_data_distance
  double derived_leaf = 0.0;       // the leaf of the derived depth (the QA's unit, whatever depth was forced)
  t0 = std::chrono::steady_clock::now();
  if (octree) {
    internal::OctreePoissonParams params;
    const double cube = internal::OctreeCubeWidth(oriented.points, params.scale);
    const int derived =
        std::clamp(static_cast<int>(std::floor(std::log2(cube / (options.resolution_spacings * resolution)))), 4, 10);
    const int depth = options.depth != 0 ? options.depth : derived;
    derived_leaf = cube / static_cast<double>(1 << derived);
    params.depth = depth;
    report.depth = depth;
    report.leaf = cube / static_cast<double>(1 << depth);
    spacing = std::max(spacing, report.leaf);
    auto m = internal::OctreePoisson(oriented.points, oriented.normals, params);
    report.time_poisson = Seconds(t0);
    if (!m.ok()) return done(m.status());
    mesh = std::move(*m);
  } else {
    spacing = CGAL::compute_average_spacing<CGAL::Sequential_tag>(pwn, options.spacing_neighbors,
                                                                  CGAL::parameters::point_map(PointMap()));
    if (!(spacing > 0.0) || !std::isfinite(spacing))
      return done(InvalidArgument("poisson_mesh: average spacing is zero (duplicate points?)"));
    report.leaf = spacing;
    // The surface mesher draws its initial points from CGAL's default generator: reseed it so
    // repeated calls in one process give the same mesh.
    CGAL::get_default_random() = CGAL::Random(0);
    Mesh cgal_mesh;
    const bool ok = Reconstruct(pwn, spacing, options, &cgal_mesh);
    report.time_poisson = Seconds(t0);
    if (!ok || cgal_mesh.number_of_faces() == 0)
      return done(Internal("poisson_mesh: CGAL Poisson reconstruction failed on " + std::to_string(pwn.size()) +
                           " points (solver did not converge or the surface is empty)"));
    ToArrays(cgal_mesh, &mesh);
    cgal_mesh.clear();
  }
  report.raw_faces = mesh.faces.size();

  // 5. Component selection, against the full input; holes closed, orientation outward, vertices
  // fitted to the points (octree).
  t0 = std::chrono::steady_clock::now();
  Nearest nearest(cloud.points);
  const double near = options.near_data_distance * spacing;
  if (options.keep_best_component) {
    report.components = KeepBestComponent(nearest, near, &mesh);
  } else {
    report.components = CountComponents(mesh);
  }
  if (octree) {
    if (!options.trim) report.holes_filled = FillSmallHoles(&mesh, options.max_hole_edges);
    if (SignedVolume(mesh) < 0)
      for (auto& f : mesh.faces) std::swap(f[1], f[2]);
    if (options.fit_vertices) internal::FitVerticesToPoints(&mesh, oriented, report.leaf);
  }
  report.faces_after_component = mesh.faces.size();
  report.vertices_before_decimation = mesh.vertices.size();
  report.time_component = Seconds(t0);
  // QA: a reconstruction that collapsed (far fewer vertices than the data fills leaf cells).
  // Cells of a leaf (octree: about one vertex each), or of 5 spacings for CGAL's adaptive mesher (large
  // faces on flat parts: the s01 bottle's good mesh has 765 vertices for 10.5k points).
  const double qa_cell = octree ? report.leaf : 5 * spacing;
  report.occupied_cells = internal::CountOccupiedCells(cloud.points, qa_cell);
  if (static_cast<double>(mesh.vertices.size()) < options.qa_min_vertex_fraction * report.occupied_cells)
    return done(FailedPrecondition(
        "poisson_mesh: QA failed: the reconstruction collapsed to " + std::to_string(mesh.vertices.size()) +
        " vertices, but the " + std::to_string(cloud.size()) + " input points fill " +
        std::to_string(report.occupied_cells) + " cells of " + Mm(qa_cell) + " (at least " +
        std::to_string(static_cast<size_t>(options.qa_min_vertex_fraction * report.occupied_cells)) +
        " vertices expected)"));

  // 6. Decimation. Count_stop_predicate counts edges; a closed triangle mesh has
  // 3F/2 of them, so aim at 3/2 of the face budget and tighten if a boundary
  // left us above it.
  t0 = std::chrono::steady_clock::now();
  if (options.max_faces != 0 && mesh.faces.size() > options.max_faces) {
    Mesh m;
    size_t dropped = FromArrays(mesh, &m);
    if (dropped > 0) spdlog::warn("poisson_mesh: {} non-manifold faces dropped before decimation", dropped);
    size_t edge_target = options.max_faces * 3 / 2;
    for (int pass = 0; pass < 5; ++pass) {
      namespace SMS = CGAL::Surface_mesh_simplification;
      SMS::Count_stop_predicate<Mesh> stop(edge_target);
      SMS::edge_collapse(m, stop);
      if (m.number_of_faces() <= options.max_faces) break;
      edge_target = edge_target * 9 / 10;
    }
    m.collect_garbage();
    ToArrays(m, &mesh);
  }
  report.faces_after_decimation = mesh.faces.size();
  report.time_decimate = Seconds(t0);

  // 7. Trim.
  t0 = std::chrono::steady_clock::now();
  if (options.trim) {
    std::vector<Eigen::Vector3i> kept;
    for (const auto& f : mesh.faces)
      if (nearest.Query(Centroid(mesh, f)).second <= near) kept.push_back(f);
    mesh.faces = std::move(kept);
    Compact(&mesh);
  }
  report.faces_after_trim = mesh.faces.size();
  report.time_trim = Seconds(t0);
  if (mesh.faces.empty())
    return done(FailedPrecondition("poisson_mesh: no faces left after component selection/trimming"));

  // 8. Colours.
  t0 = std::chrono::steady_clock::now();
  if (options.transfer_colors && cloud.has_colors()) {
    mesh.colors.resize(mesh.vertices.size());
    for (size_t v = 0; v < mesh.vertices.size(); ++v)
      mesh.colors[v] = cloud.colors[nearest.Query(mesh.vertices[v]).first];
  }
  report.time_colors = Seconds(t0);

  // 9. QA. Surface far from the data and the floor cap (made up where the scan saw nothing).
  t0 = std::chrono::steady_clock::now();
  {
    std::vector<Eigen::Vector3d> support = cloud.points;
    support.insert(support.end(), cap.points.begin(), cap.points.end());
    // Near faces by a grid search within `near` (parallel); the distance of the far ones exactly (kd-tree).
    const internal::PointGrid grid(support, std::max(near, 1e-6));
    std::vector<double> dist(mesh.faces.size());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, mesh.faces.size(), 1024), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t i = r.begin(); i != r.end(); ++i) dist[i] = grid.Nearest(Centroid(mesh, mesh.faces[i]), 1).second;
    });
    const internal::KdTree exact(support);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, mesh.faces.size(), 1024), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t i = r.begin(); i != r.end(); ++i)
        if (dist[i] > near) dist[i] = exact.Nearest(Centroid(mesh, mesh.faces[i])).second;
    });
    double total = 0, far = 0;
    for (size_t i = 0; i < mesh.faces.size(); ++i) {
      const double a = FaceArea(mesh, mesh.faces[i]);
      total += a;
      if (dist[i] > near) far += a;
      report.far_from_data_max = std::max(report.far_from_data_max, dist[i]);
    }
    report.far_from_data_area_fraction = total > 0 ? far / total : 0.0;
  }
  // The input points -> the mesh.
  // The QA distance follows the input (its resolution, and the leaf it calls for), not a depth forced
  // coarser: a mesh that cannot follow the points is an error whatever asked for it.
  report.qa_distance = std::max(options.qa_distance_leaves * (octree ? derived_leaf : std::max(resolution, spacing)),
                                options.qa_distance_noise * stats.noise);
  {
    const std::vector<double> d =
        PointToMeshDistances(mesh, cloud.points, std::max(10 * report.qa_distance, 0.01));
    double sum = 0;
    size_t far = 0;
    for (double x : d) {
      sum += x;
      report.points_to_mesh_max = std::max(report.points_to_mesh_max, x);
      if (x > report.qa_distance) ++far;
    }
    report.points_to_mesh_mean = sum / d.size();
    report.points_far_fraction = static_cast<double>(far) / d.size();
  }
  report.vertices = mesh.vertices.size();
  report.faces = mesh.faces.size();
  report.watertight = IsWatertight(mesh);
  report.time_qa = Seconds(t0);
  if (report.points_far_fraction > options.qa_max_far_fraction) {
    char buf[320];
    std::snprintf(buf, sizeof(buf),
                  "poisson_mesh: QA failed: %.1f %% of the %zu input points lie farther than %s from the mesh "
                  "(at most %.1f %% allowed; mean %s, max %s; %zu vertices, %zu faces)%s",
                  100 * report.points_far_fraction, cloud.size(), Mm(report.qa_distance).c_str(),
                  100 * options.qa_max_far_fraction, Mm(report.points_to_mesh_mean).c_str(),
                  Mm(report.points_to_mesh_max).c_str(), report.vertices, report.faces,
                  options.max_faces != 0 && report.faces_after_component > options.max_faces
                      ? ": the face budget may be too small"
                      : "");
    return done(FailedPrecondition(buf));
  }
  if (!options.trim && options.require_watertight && !report.watertight)
    return done(FailedPrecondition("poisson_mesh: QA failed: the untrimmed mesh is not watertight (" +
                                   std::to_string(report.faces) + " faces, " +
                                   std::to_string(report.holes_filled) + " holes closed)"));
  return done(std::move(mesh));
}

}  // namespace closecap
