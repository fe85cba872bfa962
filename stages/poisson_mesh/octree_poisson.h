// Kazhdan's octree (screened) Poisson reconstruction as PCL ships it (pcl/surface/poisson.h, the
// "poisson4" code). Internal to the meshing library; PCL stays inside octree_poisson.cpp.
//
// Why this and not CGAL's Delaunay-refinement Poisson: on the merged real bunny scans it is as accurate
// as Open3D's depth-8 screened Poisson and runs in the same time single-threaded (docs/poisson_mesh.md),
// where CGAL took ~8x longer and added spurious shells. Single-threaded on purpose: PCL's
// parallel solver partitions sums by thread and gave different bytes from run to run at 2 threads.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "pipeline/ply/ply.h"
#include "pipeline/status.h"

namespace closecap::internal {

struct OctreePoissonParams {
  int depth = 8;                  // finest octree depth: leaf = cube width / 2^depth
  float scale = 1.1f;             // cube width / the points' bounding-cube width (Kazhdan's default)
  float samples_per_node = 1.0f;  // minimum points per leaf before the tree stops refining
  float point_weight = 4.0f;      // screening weight (interpolation of the points)
  int min_iterations = 8;         // conjugate-gradient iterations per depth, at least
  float solver_accuracy = 1e-3f;  // relative residual at which a depth's solve stops
};

// The cube the octree spans for these points: its width (metres). Leaf size = width / 2^depth.
double OctreeCubeWidth(const std::vector<Eigen::Vector3d>& points, float scale);

// Reconstructs the iso-surface (vertices and triangles, in the points' frame). Points and unit normals
// pairwise. Fails when the solver produced no surface.
Result<TriangleMesh> OctreePoisson(const std::vector<Eigen::Vector3d>& points,
                                   const std::vector<Eigen::Vector3d>& normals, const OctreePoissonParams& params);

}  // namespace closecap::internal
