// Point cloud reading (PCL's PCD and PLY readers) into the PCL-free PointCloudData.
#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <exception>

#include "stages/template_alignment/template_alignment.h"

namespace closecap {

namespace {

bool HasField(const pcl::PCLPointCloud2& blob, const std::string& name) {
  return std::any_of(blob.fields.begin(), blob.fields.end(),
                     [&](const pcl::PCLPointField& f) { return f.name == name; });
}

}  // namespace

Result<PointCloudData> ReadPointCloud(const fs::path& path) {
  const std::string where = path.string();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return NotFound(where + ": no such file");
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });

  pcl::PCLPointCloud2 blob;
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  int version = 0;
  int rc = -1;
  try {
    if (ext == ".pcd") {
      pcl::PCDReader reader;
      rc = reader.read(where, blob, origin, orientation, version);
    } else if (ext == ".ply") {
      pcl::PLYReader reader;
      rc = reader.read(where, blob, origin, orientation, version);
    } else {
      return InvalidArgument(where + ": unknown point cloud extension '" + ext +
                             "' (expected .ply or .pcd)");
    }
  } catch (const std::exception& e) {
    return DataLoss(where + ": cannot parse point cloud: " + e.what());
  }
  if (rc < 0) {
    return DataLoss(where + ": cannot parse as " + ext.substr(1) + " (PCL reader error " +
                    std::to_string(rc) + ")");
  }
  if (!HasField(blob, "x") || !HasField(blob, "y") || !HasField(blob, "z")) {
    return DataLoss(where + ": no x/y/z fields");
  }

  PointCloudData out;
  out.viewpoint = origin.head<3>().cast<double>();
  pcl::PointCloud<pcl::PointXYZ> xyz;
  pcl::PointCloud<pcl::Normal> normals;
  pcl::PointCloud<pcl::PointXYZRGB> rgb;
  const bool want_normals =
      HasField(blob, "normal_x") && HasField(blob, "normal_y") && HasField(blob, "normal_z");
  const bool want_colour = HasField(blob, "rgb") || HasField(blob, "rgba");
  try {
    pcl::fromPCLPointCloud2(blob, xyz);
    if (want_normals) pcl::fromPCLPointCloud2(blob, normals);
    if (want_colour) pcl::fromPCLPointCloud2(blob, rgb);
  } catch (const std::exception& e) {
    return DataLoss(where + ": cannot convert fields: " + e.what());
  }

  bool all_normals = want_normals;
  out.points.reserve(xyz.size());
  for (size_t i = 0; i < xyz.size(); ++i) {
    const auto& p = xyz[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    CloudPoint cp;
    cp.position = Eigen::Vector3f(p.x, p.y, p.z);
    if (want_normals) {
      Eigen::Vector3f n(normals[i].normal_x, normals[i].normal_y, normals[i].normal_z);
      if (n.allFinite() && std::abs(n.norm() - 1.0f) < 1e-2f) {
        cp.normal = n.normalized();
      } else {
        all_normals = false;
      }
    }
    if (want_colour) {
      cp.colour = Eigen::Vector3f(rgb[i].r, rgb[i].g, rgb[i].b) / 255.0f;
    }
    out.points.push_back(cp);
  }
  if (out.points.empty()) return DataLoss(where + ": no finite points");
  out.has_normals = all_normals;
  if (!all_normals) {
    for (auto& p : out.points) p.normal.setZero();
  }
  out.has_colour = want_colour;
  return out;
}

PointCloudData TransformPointCloud(const PointCloudData& cloud, const Mat4& b_from_a) {
  PointCloudData out = cloud;
  const Eigen::Matrix3f r = b_from_a.block<3, 3>(0, 0).cast<float>();
  const Eigen::Vector3f t = b_from_a.block<3, 1>(0, 3).cast<float>();
  for (auto& p : out.points) {
    p.position = r * p.position + t;
    p.normal = r * p.normal;
  }
  out.viewpoint = b_from_a.block<3, 3>(0, 0) * cloud.viewpoint + b_from_a.block<3, 1>(0, 3);
  return out;
}

}  // namespace closecap
