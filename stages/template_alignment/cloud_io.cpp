// Point cloud reading into the PCL-free PointCloudData: PLY through the
// project's reader (pipeline/ply, closecap_ply), PCD through PCL's (the only
// PCD reader at hand; its header is checked here first).
#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <exception>
#include <map>
#include <sstream>

#include "pipeline/ply/ply.h"
#include "stages/template_alignment/template_alignment.h"

namespace closecap {

namespace {

bool HasField(const pcl::PCLPointCloud2& blob, const std::string& name) {
  return std::any_of(blob.fields.begin(), blob.fields.end(),
                     [&](const pcl::PCLPointField& f) { return f.name == name; });
}

// PCL's PCD reader trusts the header (a garbage or truncated file crashes it),
// so the header and the payload size are checked here first.
Status CheckPcdFile(const fs::path& path) {
  const std::string where = path.string();
  CLOSECAP_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path));
  size_t pos = 0;
  std::map<std::string, std::vector<std::string>> header;
  std::string data_kind;
  int line_no = 0;
  while (pos < bytes.size() && data_kind.empty()) {
    size_t end = bytes.find('\n', pos);
    if (end == std::string::npos) end = bytes.size();
    std::string line = bytes.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    std::vector<std::string> values;
    for (std::string v; ls >> v;) values.push_back(v);
    static const char* kKeys[] = {"VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
                                  "POINTS", "DATA"};
    if (std::find(std::begin(kKeys), std::end(kKeys), key) == std::end(kKeys)) {
      return DataLoss(where + ": line " + std::to_string(line_no) + ": not a PCD header line ('" +
                      line.substr(0, 40) + "')");
    }
    if (key == "DATA") data_kind = values.empty() ? "?" : values[0];
    header[key] = values;
  }
  for (const char* k : {"FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "POINTS", "DATA"}) {
    if (!header.count(k)) return DataLoss(where + ": PCD header has no " + std::string(k) + " line");
  }
  const size_t nfields = header["FIELDS"].size();
  std::vector<std::string> counts = header.count("COUNT") ? header["COUNT"] : std::vector<std::string>(nfields, "1");
  if (nfields == 0 || header["SIZE"].size() != nfields || header["TYPE"].size() != nfields ||
      counts.size() != nfields) {
    return DataLoss(where + ": PCD header FIELDS/SIZE/TYPE/COUNT disagree in length");
  }
  uint64_t point_size = 0;
  try {
    for (size_t i = 0; i < nfields; ++i) point_size += std::stoull(header["SIZE"][i]) * std::stoull(counts[i]);
  } catch (const std::exception&) {
    return DataLoss(where + ": PCD header SIZE/COUNT are not numbers");
  }
  uint64_t points = 0;
  try {
    points = header["POINTS"].empty() ? 0 : std::stoull(header["POINTS"][0]);
  } catch (const std::exception&) {
    return DataLoss(where + ": PCD header POINTS is not a number");
  }
  if (points == 0) return DataLoss(where + ": PCD file has no points");
  const uint64_t payload = pos <= bytes.size() ? bytes.size() - pos : 0;
  if (data_kind == "binary") {
    if (payload < points * point_size) {
      return DataLoss(where + ": truncated binary PCD: " + std::to_string(payload) + " bytes of data, expected " +
                      std::to_string(points * point_size));
    }
  } else if (data_kind == "binary_compressed") {
    if (payload < 8) return DataLoss(where + ": truncated binary_compressed PCD (no size words)");
    uint32_t sizes[2];
    std::memcpy(sizes, bytes.data() + pos, 8);
    if (payload < 8 + static_cast<uint64_t>(sizes[0]) || sizes[1] != points * point_size) {
      return DataLoss(where + ": truncated or inconsistent binary_compressed PCD (compressed " +
                      std::to_string(sizes[0]) + " bytes, " + std::to_string(payload - 8) + " present)");
    }
  } else if (data_kind != "ascii") {
    return DataLoss(where + ": unknown PCD DATA kind '" + data_kind + "'");
  }
  return Status::Ok();
}

// PLY files carry no viewpoint: the origin, marked unknown (see PointCloudData::viewpoint_known).
Result<PointCloudData> ReadPlyAsPointCloudData(const fs::path& path) {
  CLOSECAP_ASSIGN_OR_RETURN(PointCloud ply, ReadPlyPointCloud(path));
  PointCloudData out;
  out.viewpoint_known = false;
  bool all_normals = ply.has_normals();
  out.points.reserve(ply.size());
  for (size_t i = 0; i < ply.size(); ++i) {
    const Eigen::Vector3d& p = ply.points[i];
    if (!p.allFinite()) continue;
    CloudPoint cp;
    cp.position = p.cast<float>();
    if (all_normals) {
      const Eigen::Vector3d& n = ply.normals[i];
      if (n.allFinite() && std::abs(n.norm() - 1.0) < 1e-2) {
        cp.normal = n.normalized().cast<float>();
      } else {
        all_normals = false;
      }
    }
    if (ply.has_colors()) {
      cp.colour = Eigen::Vector3f(ply.colors[i][0], ply.colors[i][1], ply.colors[i][2]) / 255.0f;
    }
    out.points.push_back(cp);
  }
  if (out.points.empty()) return DataLoss(path.string() + ": no finite points");
  out.has_normals = all_normals;
  if (!all_normals) {
    for (auto& p : out.points) p.normal.setZero();
  }
  out.has_colour = ply.has_colors();
  return out;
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
      CLOSECAP_RETURN_IF_ERROR(CheckPcdFile(path));
      pcl::PCDReader reader;
      rc = reader.read(where, blob, origin, orientation, version);
    } else if (ext == ".ply") {
      return ReadPlyAsPointCloudData(path);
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
