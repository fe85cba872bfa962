// Procedural triangle meshes of the scene's objects (object frame, metres).
//
// Object frames: z up; bottle, cup and box have their origin at the centre of
// the base; the pen lies along x with its origin on its axis at mid-length.
// Every vertex carries a colour (the cap of the bottle and of the pen has its
// own), which the renderer shades and the PLY export keeps.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "tools/synth/scene.h"

namespace closecap::synth {

struct Mesh {
  std::vector<Vec3> vertices;
  std::vector<std::array<uint8_t, 3>> colors;  // per vertex
  std::vector<std::array<int, 3>> faces;       // counter-clockwise seen from outside
  void Append(const Mesh& other);
  double MinZ() const;
};

Mesh MakeObjectMesh(const ObjectOptions& object);

// A mesh moved by a rigid transform (vertices only).
Mesh Transformed(const Mesh& mesh, const Rigid3& a_from_b);

// The object's pose lying at rest on the floor plane z = floor_z at (x, y) with yaw (deg).
Rigid3 RestPose(const Mesh& object_mesh, double floor_z, const std::array<double, 3>& xy_yaw);

// ASCII PLY with per-vertex colour (x y z red green blue) and faces.
std::string FormatPly(const Mesh& mesh);

}  // namespace closecap::synth
