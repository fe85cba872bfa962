// Poisson surface reconstruction of an object scan, cleaned for the database: normals estimated and
// oriented when missing, the resolution derived from the input's point spacing and noise, the
// component that covers the data kept, small holes closed, vertices fitted to the points, optional
// decimation to a face budget and trimming, colours from the nearest input points, and a QA check whose
// failure is an error (never a silently wrong mesh).
//
// Two reconstructions (FIELD_NOTES "Poisson surface reconstruction"):
// - kOctree (default): Kazhdan's octree Poisson as PCL ships it (octree_poisson.h). Its depth is chosen
//   so that a leaf is about one average point spacing (or twice the noise, if larger): the merged real
//   bunny scans get depth 8, a 9 cm Kinect cup depth 6. As accurate as Open3D's depth-8 screened Poisson
//   on the merged bunny and about as fast (docs/poisson_mesh.md, bench/poisson_mesh).
// - kDelaunay: CGAL's Delaunay-refinement Poisson (the previous default): slow and memory hungry on
//   300k+ points (38 s, 1.1 GB for the merged bunny), adds closed shells away from the object; inputs are
//   downsampled to `max_points` first. Kept for its local isovalue (local_iso_radius).
//
// Poisson output is watertight in principle; trimming makes it open, so the database keeps the untrimmed
// mesh and the QA requires it closed (require_watertight).
//
// CGAL stays inside poisson_mesh.cpp and PCL inside octree_poisson.cpp; this header uses Eigen/std only.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/ply/ply.h"
#include "pipeline/status.h"

namespace closecap {

enum class PoissonMethod {
  kOctree,    // Kazhdan's octree Poisson (PCL): fast, depth from the input's spacing and noise
  kDelaunay,  // CGAL's Delaunay-refinement Poisson: the stage's, for its local isovalue on thin walls
};

// The input's sampling, measured on (a deterministic subsample of) the points.
struct CloudStats {
  double spacing = 0.0;  // mean distance to the 6 nearest neighbours, averaged over points (metres)
  double noise = 0.0;    // median RMS distance of 20-point neighbourhoods to their best-fit plane (metres)
};
CloudStats MeasureCloud(const std::vector<Eigen::Vector3d>& points);

struct PoissonMeshOptions {
  PoissonMethod method = PoissonMethod::kOctree;
  // Octree depth; 0 = derived: the largest depth whose leaf (cube width / 2^depth) is at least
  // resolution_spacings x max(spacing, 2 x noise). Finer leaves than the sampling fit the noise.
  int depth = 0;
  double resolution_spacings = 1.0;
  // Move each vertex of the octree mesh onto the plane of the input points within one leaf of it
  // (weighted centroid, averaged normals): Kazhdan's marching cubes places vertices by linear
  // interpolation in the leaf, ~0.1 leaf off the points.
  bool fit_vertices = true;
  // Neighbours used by compute_average_spacing (CGAL's examples use 6).
  int spacing_neighbors = 6;
  // Neighbours for jet_estimate_normals and mst_orient_normals (FIELD_NOTES: k ~ 18).
  int normal_neighbors = 18;
  // Recompute normals even when the input has them.
  bool force_normal_estimation = false;
  // When normals are estimated: orient them towards the nearest of these
  // positions (the sensors that saw the points); empty = minimum spanning tree
  // orientation (mst_orient_normals).
  std::vector<Eigen::Vector3d> sensor_positions;
  // Inputs with more points are downsampled (voxel centroids, normals averaged) to about this many
  // points first; 0 = the method's default: never for kOctree (its time hardly depends on the point
  // count), 40000 for kDelaunay (its time and memory grow faster than linearly with it).
  size_t max_points = 0;
  // Surface mesher criteria (CGAL's meaning): minimum facet angle in degrees,
  // maximum Delaunay ball radius and centre-centre distance as multiples of the
  // estimated average spacing. CGAL's defaults are 20, 30 and 0.375.
  double sm_angle = 20.0;
  double sm_radius = 30.0;
  double sm_distance = 0.375;
  // Contour the implicit function at a local isovalue: the mean of its values at the input points
  // within local_iso_radius average spacings (smooth weights), instead of CGAL's one global
  // median. Thin parts (a cup handle, a wall seen at a grazing angle) have shallower values than
  // thick ones, so a global isovalue shrinks them or opens holes; 0 = CGAL's global median.
  double local_iso_radius = 0.0;
  // Keep only the connected component that covers the data best (largest area
  // within `near_data_distance` of an input point).
  bool keep_best_component = true;
  // Remove faces whose centroid lies farther than `near_data_distance` from
  // every input point. Makes the mesh open; off for the database.
  bool trim = false;
  // "Near the data", in multiples of the average spacing (used by component
  // selection and trimming).
  double near_data_distance = 4.0;
  // Decimate (edge collapse, Lindstrom-Turk) to at most this many faces; 0 = keep all (the
  // resolution already follows the point spacing).
  size_t max_faces = 0;
  // Close the holes of the octree mesh (boundary loops of at most this many edges, 0 = any) with a fan,
  // so that an untrimmed mesh is watertight: its marching cubes drops a polygon now and then, and
  // where the scan left a side unseen the surface Poisson extrapolates can reach the octree's cube
  // and be cut there (the 3 merged bunny scans: one loop of 224 edges, far from the data).
  size_t max_hole_edges = 0;

  // QA; a mesh that fails it is an error naming the cause.
  // Untrimmed meshes must be watertight.
  bool require_watertight = true;
  // At most this fraction of the input points may lie farther than max(qa_distance_leaves leaves of
  // the derived depth, qa_distance_noise x noise) from the mesh. A good mesh is within the noise plus a
  // fraction of a leaf of the points: the merged bunny 99 % within 0.39 mm (leaf 0.67 mm, noise
  // 0.07 mm); the s01 Kinect cup 90 % within 1.6 mm (leaf 1.6 mm, measured noise 0.69 mm, the
  // distances' own spread ~1 mm: the plane-fit median under-reads fused multi-view noise, hence 5).
  // One that does not follow the data is not: a face budget or a forced depth too coarse for the
  // shape, a collapsed or wrong reconstruction, a part of the data left out...
  double qa_max_far_fraction = 0.05;
  double qa_distance_leaves = 2.0;
  double qa_distance_noise = 5.0;
  // ... and, before decimation, the mesh needs at least this fraction as many vertices as the input
  // occupies cells of a leaf (delaunay: of 5 spacings, its mesher is adaptive): a collapsed
  // reconstruction, the 16-vertex bunny of issue 16.
  double qa_min_vertex_fraction = 0.2;
  // Give every vertex the colour of its nearest input point (when the input has colours).
  bool transfer_colors = true;
  // Close the unseen bottom of an object resting on the horizontal floor z = floor_z, only where the
  // object meets the floor (the scanner never sees its base, and Poisson alone closes it with a bulge):
  // the input points less than floor_cap_band above the floor are where the object reaches the floor.
  // They are grouped into contacts (points within floor_cap_link of each other, in x, y); each contact
  // at least floor_cap_min_width wide gets a grid of points floor_cap_spacing apart inside its own
  // convex hull (inset by floor_cap_inset), on the floor with downward normals, for the
  // reconstruction only (not for component selection or colours). One hull per contact, not one
  // around all of them: between a bunny's feet its belly rises from the floor, and a cap there would
  // invent a flat bottom. A grid point is also skipped where the data says the surface above it is
  // not on the floor: no point above it within floor_cap_column_radius (under a cup's open mouth the
  // scan saw nothing), or the lowest point above it faces down (a seen underside, higher up).
  // A pen lying on its side touches the floor along a line: too narrow, no cap. Needs input normals.
  // Lengths 0 = derived from the input: band max(3 spacings, 4 noise), link 4 spacings + band,
  // grid spacing 1 spacing, inset 1 spacing, column radius 4 spacings.
  bool floor_cap = false;
  double floor_z = 0.0;                   // metres (world)
  double floor_cap_band = 0.0;            // metres; 0 = derived
  double floor_cap_min_width = 0.015;     // metres (a physical size: a pen's diameter)
  double floor_cap_spacing = 0.0;         // metres; 0 = derived
  double floor_cap_inset = 0.0;           // metres; 0 = derived
  double floor_cap_column_radius = 0.0;   // metres; 0 = derived
  double floor_cap_link = 0.0;            // metres; 0 = derived

  Status Check() const;
};

struct PoissonMeshReport {
  size_t input_points = 0;
  size_t meshed_points = 0;       // after downsampling and dropping unorientable points
  size_t floor_cap_points = 0;    // added on the floor under the object (floor_cap)
  bool normals_estimated = false;
  std::string method;             // "octree" or "delaunay"
  double noise = 0.0;             // CloudStats::noise of the input, metres
  int depth = 0;                  // octree depth used
  double leaf = 0.0;              // octree leaf size, metres
  size_t holes_filled = 0;        // boundary loops closed (octree)
  size_t occupied_cells = 0;      // leaf cells the input points occupy (QA: expected vertex count)
  size_t vertices_before_decimation = 0;
  // Input points -> final mesh (exact point-to-triangle distances): mean, max, and the fraction
  // farther than the QA distance (qa_distance_m).
  double points_to_mesh_mean = 0.0, points_to_mesh_max = 0.0, points_far_fraction = 0.0, qa_distance = 0.0;
  size_t unoriented_dropped = 0;  // points mst_orient_normals could not orient
  double spacing = 0.0;           // average spacing of the input points (CloudStats), metres
  size_t raw_faces = 0;           // Poisson output
  size_t components = 0;          // connected components in the Poisson output
  size_t faces_after_component = 0;
  size_t faces_after_decimation = 0;
  size_t faces_after_trim = 0;
  size_t vertices = 0;            // final
  size_t faces = 0;               // final
  bool watertight = false;        // final mesh: every edge shared by exactly two faces
  // Final mesh area whose face centroids lie farther than near_data_distance from every input
  // point and floor-cap point: surface Poisson made up where the scan saw nothing (e.g. the lid it puts over the
  // unseen bottom of a cup's cavity), as a fraction of the total, and the largest such distance.
  double far_from_data_area_fraction = 0.0;
  double far_from_data_max = 0.0;  // metres
  // Seconds per step.
  double time_downsample = 0, time_normals = 0, time_spacing = 0, time_poisson = 0,
         time_component = 0, time_decimate = 0, time_trim = 0, time_colors = 0, time_qa = 0, time_total = 0;

  std::string ToJson() const;
};

// Reconstructs a mesh from `cloud` (metres). Fails with a clear status on too few points, degenerate
// input, a reconstruction that produced nothing, or a result that fails the QA of `options` (the
// report is filled in either way, when given).
// Deterministic: same input and options give the same mesh, also when called
// repeatedly in one process (calls are serialised by a process-wide mutex;
// see deterministic_arena.h).
Result<TriangleMesh> PoissonMesh(const PointCloud& cloud, const PoissonMeshOptions& options,
                                 PoissonMeshReport* report = nullptr);

// True when every undirected edge is used by exactly two faces with opposite
// orientations (closed, edge-manifold, consistently oriented).
bool IsWatertight(const TriangleMesh& mesh);

// Keeps the connected component with the largest face area whose centroids lie
// within `near_distance` of `points` (the data), not simply the largest one:
// CGAL's spurious shells can be larger than the object. Returns the number of
// components found before the selection.
size_t KeepComponentNearData(TriangleMesh* mesh, const std::vector<Eigen::Vector3d>& points,
                             double near_distance);

// Number of connected components (faces sharing a vertex are connected).
size_t CountComponents(const TriangleMesh& mesh);

// Puts the mesh in a canonical order: vertices sorted by (x, y, z), each face
// rotated to start at its smallest index, faces sorted. Makes the output
// independent of the order CGAL's internal containers happened to produce.
void CanonicalizeMesh(TriangleMesh* mesh);

// The floor-cap points of `options` for `cloud` (empty when no contact is wide enough or floor_cap
// is off); normals point down. `stats` resolves the derived lengths (MeasureCloud(cloud.points)).
PointCloud FloorCapPoints(const PointCloud& cloud, const PoissonMeshOptions& options, const CloudStats& stats);
PointCloud FloorCapPoints(const PointCloud& cloud, const PoissonMeshOptions& options);

// Distance from each query point to the nearest point of the mesh's triangles (exact), capped at
// max_distance (farther points get max_distance).
std::vector<double> PointToMeshDistances(const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& queries,
                                         double max_distance);

// Closes boundary loops of at most max_edges edges with a fan around their centroid; returns how many.
size_t FillSmallHoles(TriangleMesh* mesh, size_t max_edges);

// Estimates unit normals (jet fit over k neighbours, CGAL) oriented towards the nearest of
// `sensor_positions` (minimum spanning tree orientation when empty; points it cannot orient are
// dropped). For building oriented inputs, e.g. from range scans.
Status EstimateNormals(PointCloud* cloud, int k, const std::vector<Eigen::Vector3d>& sensor_positions);

// Voxel-grid downsample (centroids of occupied voxels; normals averaged and
// renormalised; colours averaged). Output order: sorted voxel keys.
PointCloud VoxelDownsample(const PointCloud& cloud, double voxel);

}  // namespace closecap
