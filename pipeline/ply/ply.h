// Point clouds and triangle meshes, and their PLY files.
//
// The reader accepts ascii, binary_little_endian and binary_big_endian files
// with any scalar property types; it takes x/y/z, nx/ny/nz, red/green/blue
// (or r/g/b, diffuse_*) from the "vertex" element and vertex_indices (or
// vertex_index) lists from the "face" element, and skips every other element
// (e.g. the Stanford scans' range_grid). The writer always writes
// binary_little_endian float32 / uint8 / int32, so equal data gives equal bytes.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/fs.h"
#include "pipeline/status.h"

namespace closecap {

using Rgb8 = std::array<uint8_t, 3>;

// Points in metres; normals and colours are either empty or one per point.
struct PointCloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> normals;
  std::vector<Rgb8> colors;

  size_t size() const { return points.size(); }
  bool has_normals() const { return !points.empty() && normals.size() == points.size(); }
  bool has_colors() const { return !points.empty() && colors.size() == points.size(); }
};

// Triangle mesh; vertex colours and normals are either empty or one per vertex.
struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> faces;
  std::vector<Eigen::Vector3d> normals;
  std::vector<Rgb8> colors;
};

// The header's comment lines are written after "format"; keep them free of
// timestamps so outputs stay deterministic.
struct PlyWriteOptions {
  std::vector<std::string> comments;  // default: none
};

Result<PointCloud> ReadPlyPointCloud(const fs::path& path);
// Faces are required to be triangles or convex polygons (fan-triangulated).
Result<TriangleMesh> ReadPlyMesh(const fs::path& path);

Status WritePlyPointCloud(const fs::path& path, const PointCloud& cloud,
                          const PlyWriteOptions& options = {});
Status WritePlyMesh(const fs::path& path, const TriangleMesh& mesh,
                    const PlyWriteOptions& options = {});

// The same bytes WritePly* would write (for hashing and tests).
std::string EncodePlyPointCloud(const PointCloud& cloud, const PlyWriteOptions& options = {});
std::string EncodePlyMesh(const TriangleMesh& mesh, const PlyWriteOptions& options = {});

}  // namespace closecap
