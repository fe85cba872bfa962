// A minimal indexed triangle mesh for evaluation, plus primitive shapes
// (box, icosphere, cylinder) used as ground truth in tests and simulations.
#pragma once

#include <cstdint>
#include <vector>

#include "pipeline/geometry.h"

namespace closecap::eval {

struct TriangleMesh {
  std::vector<Vec3> vertices;
  std::vector<Eigen::Vector3i> faces;  // counter-clockwise seen from outside = outward normal

  Vec3 Corner(int face, int k) const { return vertices[faces[face][k]]; }
  double FaceArea(int face) const;
  double SurfaceArea() const;
  // Enclosed volume by the divergence theorem (meaningful for closed, outward-oriented meshes).
  double Volume() const;
  // New mesh with every vertex mapped through `a_from_b` (mesh given in frame b).
  TriangleMesh Transformed(const Rigid3& a_from_b) const;
};

// Axis-aligned box centred on the origin (12 triangles, outward normals).
TriangleMesh MakeBox(const Vec3& half_extents);
// Sphere approximation: an icosahedron subdivided `subdivisions` times, vertices on the sphere.
TriangleMesh MakeIcosphere(double radius, int subdivisions);
// Closed cylinder along z from -half_height to +half_height with `segments` sides.
TriangleMesh MakeCylinder(double radius, double half_height, int segments);

// `count` points uniformly distributed over the surface (area-weighted),
// deterministic for a seed. Optional: index of the face each point lies on.
std::vector<Vec3> SampleSurface(const TriangleMesh& mesh, int count, uint64_t seed,
                                std::vector<int>* face_of_point = nullptr);

}  // namespace closecap::eval
