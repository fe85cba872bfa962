// PCL part of the meshing library (the only file that includes PCL).
#include "stages/poisson_mesh/octree_poisson.h"

#include <algorithm>
#include <string>

#include <pcl/point_types.h>
#include <pcl/surface/poisson.h>
// The poisson4 headers, in the order pcl/surface/impl/poisson.hpp includes them (they need it).
#include <pcl/surface/3rdparty/poisson4/octree_poisson.h>
#include <pcl/surface/3rdparty/poisson4/sparse_matrix.h>
#include <pcl/surface/3rdparty/poisson4/function_data.h>
#include <pcl/surface/3rdparty/poisson4/ppolynomial.h>
#include <pcl/surface/3rdparty/poisson4/multi_grid_octree_data.h>
#include <pcl/surface/3rdparty/poisson4/geometry.h>

namespace closecap::internal {

double OctreeCubeWidth(const std::vector<Eigen::Vector3d>& points, float scale) {
  if (points.empty()) return 0.0;
  Eigen::Vector3d lo = points[0], hi = points[0];
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return (hi - lo).maxCoeff() * scale;
}

Result<TriangleMesh> OctreePoisson(const std::vector<Eigen::Vector3d>& points,
                                   const std::vector<Eigen::Vector3d>& normals, const OctreePoissonParams& p) {
  using namespace pcl::poisson;
  if (points.size() != normals.size() || points.empty())
    return InvalidArgument("octree Poisson: need as many normals as points");
  if (p.depth < 2 || p.depth > 12) return InvalidArgument("octree Poisson: depth must be in [2, 12]");
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  cloud->resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    auto& q = (*cloud)[i];
    q.x = static_cast<float>(points[i].x());
    q.y = static_cast<float>(points[i].y());
    q.z = static_cast<float>(points[i].z());
    q.normal_x = static_cast<float>(normals[i].x());
    q.normal_y = static_cast<float>(normals[i].y());
    q.normal_z = static_cast<float>(normals[i].z());
  }
  // As pcl::Poisson<PointNormal>::execute<2> with its defaults (degree 2, min depth 5, kernel depth
  // depth - 2, solver and iso divide = depth, barycentre triangulation), one thread.
  const int min_depth = std::min(5, p.depth);
  CoredVectorMeshData out;
  Point3D<float> center;
  center.coords[0] = center.coords[1] = center.coords[2] = 0;
  float scale = 1.0f;
  {
    TreeNodeData::UseIndex = 1;
    TreeOctNode::SetAllocator(1 << 12);
    Octree<2> tree;
    tree.threads = 1;
    tree.setBSplineData(p.depth, Real(1.0 / (1 << p.depth)), true);
    tree.maxMemoryUsage = 0;
    tree.setTree<pcl::PointNormal>(cloud, p.depth, min_depth, std::max(p.depth - 2, min_depth), p.samples_per_node,
                                   p.scale, center, scale, /*useConfidence=*/false, p.point_weight,
                                   /*adaptiveWeights=*/true);
    tree.ClipTree();
    tree.finalize();
    tree.RefineBoundary(p.depth);
    tree.SetLaplacianConstraints();
    tree.LaplacianMatrixIteration(p.depth, /*showResidual=*/false, p.min_iterations, p.solver_accuracy);
    const Real iso = tree.GetIsoValue();
    tree.GetMCIsoTriangles(iso, p.depth, &out, 0, 1, /*addBarycenter=*/true, /*polygonMesh=*/false);
  }
  TreeOctNode::SetAllocator(1 << 12);  // frees the nodes of the tree above

  TriangleMesh mesh;
  const int in_core = static_cast<int>(out.inCorePoints.size());
  const int total = in_core + out.outOfCorePointCount();
  mesh.vertices.reserve(total);
  auto add = [&](const Point3D<float>& q) {
    mesh.vertices.emplace_back(double(q.coords[0]) * scale + center.coords[0],
                               double(q.coords[1]) * scale + center.coords[1],
                               double(q.coords[2]) * scale + center.coords[2]);
  };
  for (int i = 0; i < in_core; ++i) add(out.inCorePoints[i]);
  Point3D<float> q;
  for (int i = in_core; i < total; ++i) {
    out.nextOutOfCorePoint(q);
    add(q);
  }
  std::vector<CoredVertexIndex> poly;
  const int polygons = out.polygonCount();
  mesh.faces.reserve(polygons);
  for (int i = 0; i < polygons; ++i) {
    out.nextPolygon(poly);
    if (poly.size() != 3) continue;  // triangles only (polygonMesh = false)
    int idx[3];
    for (int k = 0; k < 3; ++k) idx[k] = poly[k].inCore ? poly[k].idx : poly[k].idx + in_core;
    if (idx[0] == idx[1] || idx[1] == idx[2] || idx[0] == idx[2]) continue;
    if (std::max({idx[0], idx[1], idx[2]}) >= total || std::min({idx[0], idx[1], idx[2]}) < 0) continue;
    mesh.faces.emplace_back(idx[0], idx[1], idx[2]);
  }
  if (mesh.faces.empty())
    return Internal("octree Poisson at depth " + std::to_string(p.depth) + " on " + std::to_string(points.size()) +
                    " points produced no surface");
  return mesh;
}

}  // namespace closecap::internal
