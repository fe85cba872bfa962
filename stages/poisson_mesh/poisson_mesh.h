// Poisson surface reconstruction of an object scan (CGAL), cleaned for the
// database: normals estimated and oriented when missing, large inputs
// downsampled, the spurious shells CGAL adds removed, optional trimming of
// surface far from the data, decimation to a face budget, colours from the
// nearest input points.
//
// Why these steps (FIELD_NOTES "Poisson surface reconstruction"): CGAL's
// Poisson needs oriented normals and is not robust to outliers; with its
// defaults it is slow and memory hungry on 300k+ points (38 s, 1.1 GB for the
// merged bunny) and adds closed shells away from the object, so the input is
// downsampled to `max_points` and only the component that best covers the data
// is kept. Poisson output is watertight; trimming makes it open, so the
// database keeps the untrimmed mesh by default and the report says whether the
// result is watertight (every edge shared by exactly two faces).
//
// CGAL stays inside poisson_mesh.cpp; this header uses Eigen/std types only.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/ply/ply.h"
#include "pipeline/status.h"

namespace closecap {

struct PoissonMeshOptions {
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
  // Inputs with more points are downsampled (voxel centroids, normals averaged)
  // to about this many points first; 0 = never. Poisson time and memory grow
  // faster than linearly with the point count.
  size_t max_points = 40000;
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
  // Decimate (edge collapse, Lindstrom-Turk) to at most this many faces; 0 = keep all.
  size_t max_faces = 100000;
  // Give every vertex the colour of its nearest input point (when the input has colours).
  bool transfer_colors = true;
  // Close the unseen bottom of an object resting on the horizontal floor z = floor_z (the
  // scanner never sees it, and Poisson alone closes it with a bulge): the input points less
  // than floor_cap_band above the floor outline the object's base; when their convex hull
  // (world x, y) is at least floor_cap_min_width wide, a grid of points floor_cap_spacing apart
  // is added inside it (inset by floor_cap_inset) on the floor with downward normals, for
  // the reconstruction only (not for component selection or colours). Needs input normals.
  // A pen lying on its side touches the floor along a line: too narrow, no cap. Only where the
  // cloud has a point above (within floor_cap_column_radius in x, y): under the open mouth of a
  // cup the scan saw nothing (its inner bottom is out of view), so no cap claims solid there.
  bool floor_cap = false;
  double floor_z = 0.0;                 // metres (world)
  double floor_cap_band = 0.004;        // metres
  double floor_cap_min_width = 0.015;   // metres
  double floor_cap_spacing = 0.003;     // metres
  double floor_cap_inset = 0.002;       // metres
  double floor_cap_column_radius = 0.005;  // metres

  Status Check() const;
};

struct PoissonMeshReport {
  size_t input_points = 0;
  size_t meshed_points = 0;       // after downsampling and dropping unorientable points
  size_t floor_cap_points = 0;    // added on the floor under the object (floor_cap)
  bool normals_estimated = false;
  size_t unoriented_dropped = 0;  // points mst_orient_normals could not orient
  double spacing = 0.0;           // estimated average spacing of the meshed points, metres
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
         time_component = 0, time_decimate = 0, time_trim = 0, time_colors = 0, time_total = 0;

  std::string ToJson() const;
};

// Reconstructs a mesh from `cloud` (metres). Fails with a clear status on too
// few points, degenerate input or a reconstruction that produced nothing.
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

// The floor-cap points of `options` for `cloud` (empty when the base is too narrow or floor_cap
// is off); normals point down.
PointCloud FloorCapPoints(const PointCloud& cloud, const PoissonMeshOptions& options);

// Voxel-grid downsample (centroids of occupied voxels; normals averaged and
// renormalised; colours averaged). Output order: sorted voxel keys.
PointCloud VoxelDownsample(const PointCloud& cloud, double voxel);

}  // namespace closecap
