// Frame discovery, trajectory and image reading, back-projection (no PCL here).
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>
#include <opencv2/imgcodecs.hpp>

#include "stages/scan_fusion/scan_fusion.h"
#include "stages/scan_fusion/lens.h"

namespace closecap {

Status CameraIntrinsics::Check() const {
  if (!(fx > 0 && fy > 0)) return InvalidArgument("intrinsics: fx and fy must be > 0");
  if (!(std::isfinite(cx) && std::isfinite(cy))) return InvalidArgument("intrinsics: cx, cy must be finite");
  if (!(depth_scale > 0 && depth_scale < 1)) return InvalidArgument("intrinsics: depth_scale must be in (0, 1) metres per unit");
  if (!registration_px.allFinite() || registration_px.norm() > 20)
    return InvalidArgument("intrinsics: depth registration shift must be finite and < 20 px");
  if (distortion.size() > 5) return InvalidArgument("intrinsics: at most 5 distortion coefficients (k1 k2 p1 p2 k3)");
  for (double c : distortion)
    if (!std::isfinite(c)) return InvalidArgument("intrinsics: distortion coefficients must be finite");
  return Status::Ok();
}

Result<CameraIntrinsics> ReadRgbdIntrinsicsYaml(const fs::path& path) {
  const std::string where = "intrinsics file " + path.string();
  CameraIntrinsics k;
  try {
    YAML::Node root = YAML::LoadFile(path.string());
    for (const char* key : {"fx", "fy", "cx", "cy"})
      if (!root[key]) return InvalidArgument(where + ": missing key `" + key + "`");
    k.fx = root["fx"].as<double>();
    k.fy = root["fy"].as<double>();
    k.cx = root["cx"].as<double>();
    k.cy = root["cy"].as<double>();
    if (root["distortion"]) k.distortion = root["distortion"].as<std::vector<double>>();
    if (root["depth_scale"]) k.depth_scale = root["depth_scale"].as<double>();
    if (root["depth_registration_px"]) {
      const auto r = root["depth_registration_px"].as<std::vector<double>>();
      if (r.size() != 2) return InvalidArgument(where + ": depth_registration_px must be [dx, dy]");
      k.registration_px = Eigen::Vector2d(r[0], r[1]);
    }
  } catch (const YAML::BadFile&) {
    return NotFound(where + " cannot be read");
  } catch (const YAML::Exception& e) {
    return DataLoss(where + ": " + e.what());
  }
  Status st = k.Check();
  if (!st.ok()) return st.WithContext(where);
  return k;
}

Result<CameraIntrinsics> CameraIntrinsics::Parse(const std::string& text) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      return InvalidArgument("intrinsics '" + text + "': '" + item + "' is not a number (expected fx,fy,cx,cy)");
    }
  }
  if (v.size() != 4) return InvalidArgument("intrinsics '" + text + "': expected 4 numbers fx,fy,cx,cy");
  CameraIntrinsics k;
  k.fx = v[0];
  k.fy = v[1];
  k.cx = v[2];
  k.cy = v[3];
  CLOSECAP_RETURN_IF_ERROR(k.Check());
  return k;
}

Status ScanFusionOptions::Check() const {
  if (!(min_depth > 0 && max_depth > min_depth)) return InvalidArgument("scan_fusion: need 0 < min_depth < max_depth");
  if (pixel_stride < 1) return InvalidArgument("scan_fusion: pixel_stride must be >= 1");
  if (!(depth_edge_ratio > 0)) return InvalidArgument("scan_fusion: depth_edge_ratio must be > 0");
  if (!(max_incidence_deg > 0 && max_incidence_deg <= 90))
    return InvalidArgument("scan_fusion: max_incidence_deg must be in (0, 90]");
  if (depth_normal_step_px < 1 || depth_normal_step_px > 8)
    return InvalidArgument("scan_fusion: depth_normal_step_px must be in 1..8");
  if (!(crop_frame_margin >= 0)) return InvalidArgument("scan_fusion: crop_frame_margin must be >= 0");
  if (segment_object) {
    if (!remove_floor) return InvalidArgument("scan_fusion: segment_object needs remove_floor (the floor plane)");
    if (!(object_min_height > 0 && object_cluster_tolerance > 0 && object_footprint_margin >= 0 &&
          object_floor_link > 0))
      return InvalidArgument(
          "scan_fusion: object_min_height > 0, object_cluster_tolerance > 0, object_footprint_margin >= 0, "
          "object_floor_link > 0 required");
    if (!object_centre_xy.allFinite()) return InvalidArgument("scan_fusion: object_centre_xy must be finite");
  }
  if (refine_poses) {
    if (!(icp_voxel > 0)) return InvalidArgument("scan_fusion: icp_voxel must be > 0");
    if (!(icp_max_correspondence > 0)) return InvalidArgument("scan_fusion: icp_max_correspondence must be > 0");
    if (icp_iterations < 1) return InvalidArgument("scan_fusion: icp_iterations must be >= 1");
    if (!(icp_max_translation > 0 && icp_max_rotation_deg > 0))
      return InvalidArgument("scan_fusion: icp_max_translation and icp_max_rotation_deg must be > 0");
  }
  if (!(residual_overlap_distance > 0)) return InvalidArgument("scan_fusion: residual_overlap_distance must be > 0");
  if (remove_floor && !(floor_search_band > 0 && floor_distance >= 0 && ransac_iterations > 0))
    return InvalidArgument("scan_fusion: floor_search_band > 0, floor_distance >= 0, ransac_iterations > 0 required");
  if (remove_outliers && !(sor_neighbors >= 2 && sor_stddev > 0))
    return InvalidArgument("scan_fusion: sor_neighbors >= 2 and sor_stddev > 0 required");
  if (voxel < 0) return InvalidArgument("scan_fusion: voxel must be >= 0");
  if (thin_subdivisions < 1 || thin_subdivisions > 8)
    return InvalidArgument("scan_fusion: thin_subdivisions must be in 1..8");
  if (normal_neighbors < 3) return InvalidArgument("scan_fusion: normal_neighbors must be >= 3");
  return Status::Ok();
}

namespace {

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string item;
  while (std::getline(ss, item, ',')) {
    while (!item.empty() && (item.back() == '\r' || item.back() == ' ')) item.pop_back();
    while (!item.empty() && item.front() == ' ') item.erase(item.begin());
    out.push_back(item);
  }
  return out;
}

bool IsImage(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), ::tolower);
  return e == ".png" || e == ".jpg" || e == ".jpeg";
}

}  // namespace

Result<std::vector<RgbdFramePaths>> FindRgbdFrames(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return NotFound("frames folder " + dir.string() + " does not exist");
  std::vector<RgbdFramePaths> frames;
  if (fs::exists(dir / "frames.csv")) {
    CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(dir / "frames.csv"));
    std::stringstream ss(text);
    std::string line;
    int line_no = 0;
    while (std::getline(ss, line)) {
      ++line_no;
      if (line.empty() || line == "\r") continue;
      auto cols = SplitCsv(line);
      if (line_no == 1 && !cols.empty() && cols[0] == "index") continue;  // header
      if (cols.size() < 5)
        return DataLoss((dir / "frames.csv").string() + " line " + std::to_string(line_no) +
                        ": expected index,device_timestamp,host_timestamp,color_file,depth_file");
      frames.push_back({fs::path(cols[3]).stem().string(), dir / cols[3], dir / cols[4]});
    }
  } else if (fs::exists(dir / "rgbd.match")) {
    std::ifstream in(dir / "rgbd.match");
    std::string depth, color;
    while (in >> depth >> color) frames.push_back({fs::path(color).stem().string(), dir / color, dir / depth});
  } else if (fs::is_directory(dir / "color") && fs::is_directory(dir / "depth")) {
    std::map<std::string, fs::path> colors, depths;
    for (const auto& e : fs::directory_iterator(dir / "color"))
      if (IsImage(e.path())) colors[e.path().stem().string()] = e.path();
    for (const auto& e : fs::directory_iterator(dir / "depth"))
      if (e.path().extension() == ".png") depths[e.path().stem().string()] = e.path();
    for (const auto& [stem, c] : colors) {
      auto d = depths.find(stem);
      if (d == depths.end()) return NotFound("colour frame " + c.string() + " has no depth/" + stem + ".png");
      frames.push_back({stem, c, d->second});
    }
  } else {
    return NotFound("no frames in " + dir.string() + ": expected frames.csv, rgbd.match or color/ and depth/");
  }
  if (frames.empty()) return NotFound("no frames listed in " + dir.string());
  for (const auto& f : frames) {
    if (!fs::exists(f.color)) return NotFound("colour image " + f.color.string() + " is missing");
    if (!fs::exists(f.depth)) return NotFound("depth image " + f.depth.string() + " is missing");
  }
  return frames;
}

Result<std::vector<Rigid3>> ReadTrajectoryLog(const fs::path& path) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  std::stringstream ss(text);
  std::vector<Rigid3> poses;
  std::string line;
  int line_no = 0;
  while (std::getline(ss, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    Mat4 m;
    for (int r = 0; r < 4; ++r) {
      std::string row;
      if (!std::getline(ss, row))
        return DataLoss(path.string() + " line " + std::to_string(line_no) + ": pose matrix truncated");
      ++line_no;
      std::stringstream rs(row);
      for (int c = 0; c < 4; ++c)
        if (!(rs >> m(r, c)))
          return DataLoss(path.string() + " line " + std::to_string(line_no) + ": expected 4 numbers");
    }
    Mat3 rot = m.block<3, 3>(0, 0);
    if (!m.allFinite() || std::abs(rot.determinant() - 1.0) > 1e-3 ||
        (rot * rot.transpose() - Mat3::Identity()).norm() > 1e-3)
      return DataLoss(path.string() + " line " + std::to_string(line_no) + ": pose " +
                      std::to_string(poses.size()) + " is not a rigid transform");
    poses.push_back(Rigid3::FromMatrix(m));
  }
  if (poses.empty()) return DataLoss(path.string() + ": no poses");
  return poses;
}

Result<RgbdImage> LoadRgbdImage(const RgbdFramePaths& paths) {
  cv::Mat color = cv::imread(paths.color.string(), cv::IMREAD_COLOR);
  if (color.empty()) return DataLoss("cannot read colour image " + paths.color.string());
  cv::Mat depth = cv::imread(paths.depth.string(), cv::IMREAD_UNCHANGED);
  if (depth.empty()) return DataLoss("cannot read depth image " + paths.depth.string());
  if (depth.type() != CV_16UC1)
    return DataLoss("depth image " + paths.depth.string() + " is not 16-bit single channel (millimetres)");
  if (color.rows != depth.rows || color.cols != depth.cols)
    return DataLoss("colour " + paths.color.string() + " and depth " + paths.depth.string() +
                    " differ in size (registered frames expected)");
  RgbdImage img;
  img.name = paths.name;
  img.width = depth.cols;
  img.height = depth.rows;
  img.depth_mm.resize(static_cast<size_t>(img.width) * img.height);
  img.color.resize(img.depth_mm.size());
  for (int y = 0; y < img.height; ++y) {
    const uint16_t* d = depth.ptr<uint16_t>(y);
    const cv::Vec3b* c = color.ptr<cv::Vec3b>(y);
    for (int x = 0; x < img.width; ++x) {
      size_t i = static_cast<size_t>(y) * img.width + x;
      img.depth_mm[i] = d[x];
      img.color[i] = {c[x][2], c[x][1], c[x][0]};  // OpenCV is BGR
    }
  }
  return img;
}

PointCloud BackProject(const RgbdImage& img, const CameraIntrinsics& k, const Rigid3& world_from_camera,
                       const ScanFusionOptions& o) {
  PointCloud out;
  const int w = img.width, h = img.height;
  auto z_at = [&](int x, int y) { return img.depth_mm[static_cast<size_t>(y) * w + x] * k.depth_scale; };
  const bool distorted = lens::HasDistortion(k.distortion) || !k.registration_px.isZero();
  const std::vector<Eigen::Vector2d> rays =
      distorted ? lens::RayTable(k.fx, k.fy, k.cx + k.registration_px.x(), k.cy + k.registration_px.y(),
                                 k.distortion, w, h)
                : std::vector<Eigen::Vector2d>();
  auto cam_point = [&](int x, int y, double z) {
    if (distorted) {
      const Eigen::Vector2d& r = rays[static_cast<size_t>(y) * w + x];
      return Vec3(r.x() * z, r.y() * z, z);
    }
    return Vec3((x - k.cx) * z / k.fx, (y - k.cy) * z / k.fy, z);
  };
  const Mat3 r = world_from_camera.rotation.toRotationMatrix();
  const double cos_max_incidence = std::cos(o.max_incidence_deg * M_PI / 180.0);
  const int s = o.depth_normal_step_px;
  for (int y = 1; y + 1 < h; y += o.pixel_stride) {
    for (int x = 1; x + 1 < w; x += o.pixel_stride) {
      double z = z_at(x, y);
      if (z < o.min_depth || z > o.max_depth) continue;
      double zl = z_at(x - 1, y), zr = z_at(x + 1, y), zu = z_at(x, y - 1), zd = z_at(x, y + 1);
      const double tol = o.depth_edge_ratio * z;
      if (zl <= 0 || zr <= 0 || zu <= 0 || zd <= 0 || std::abs(zl - z) > tol || std::abs(zr - z) > tol ||
          std::abs(zu - z) > tol || std::abs(zd - z) > tol)
        continue;  // depth edge or hole: unreliable point (mixed pixels)
      Vec3 p = cam_point(x, y, z);
      // Normal over +-s pixels where those are valid and continuous (the depth is quantised in
      // ~2 mm steps at 1 m, so +-1 px differences are mostly quantisation), else +-1 px.
      int xl = x - 1, xr = x + 1, yu = y - 1, yd = y + 1;
      if (s > 1 && x - s >= 0 && x + s < w && y - s >= 0 && y + s < h) {
        const double ts = tol * s;
        double a = z_at(x - s, y), b = z_at(x + s, y), c = z_at(x, y - s), d = z_at(x, y + s);
        if (a > 0 && b > 0 && c > 0 && d > 0 && std::abs(a - z) <= ts && std::abs(b - z) <= ts &&
            std::abs(c - z) <= ts && std::abs(d - z) <= ts) {
          xl = x - s, xr = x + s, yu = y - s, yd = y + s;
          zl = a, zr = b, zu = c, zd = d;
        }
      }
      Vec3 n = (cam_point(xr, y, zr) - cam_point(xl, y, zl)).cross(cam_point(x, yd, zd) - cam_point(x, yu, zu));
      if (n.norm() < 1e-12) continue;
      n.normalize();
      if (n.dot(p) > 0) n = -n;  // face the camera (at the origin)
      if (-n.dot(p) < cos_max_incidence * p.norm()) continue;  // grazing view: noisy depth
      out.points.push_back(world_from_camera * p);
      out.normals.push_back(r * n);
      out.colors.push_back(img.color[static_cast<size_t>(y) * w + x]);
    }
  }
  return out;
}

std::string ScanFusionReport::ToJson() const {
  nlohmann::ordered_json j;
  j["points"] = {{"back_projected", back_projected}, {"after_floor", after_floor}, {"after_crop", after_crop},
                 {"after_outliers", after_outliers}, {"after_voxel", after_voxel},
                 {"after_segmentation", after_segmentation}};
  j["floor_found"] = floor_found;
  j["object_found"] = object_found;
  j["object_clusters"] = object_clusters;
  j["footprint_xy"] = nlohmann::ordered_json::array();
  for (const auto& q : footprint) j["footprint_xy"].push_back({q.x(), q.y()});
  j["floor_plane"] = {floor_plane[0], floor_plane[1], floor_plane[2], floor_plane[3]};
  auto pose = [](const Rigid3& t) {
    return nlohmann::ordered_json{{"q_wxyz", {t.rotation.w(), t.rotation.x(), t.rotation.y(), t.rotation.z()}},
                                  {"t", {t.translation.x(), t.translation.y(), t.translation.z()}}};
  };
  j["frames"] = nlohmann::ordered_json::array();
  for (const auto& f : frames) {
    j["frames"].push_back({{"name", f.name},
                           {"points", f.points},
                           {"refined", f.refined},
                           {"refine_note", f.refine_note},
                           {"correction_translation_m", f.correction_translation},
                           {"correction_rotation_deg", f.correction_rotation_deg},
                           {"residual_before_m", f.residual_before},
                           {"residual_after_m", f.residual_after},
                           {"overlap_before", f.overlap_before},
                           {"overlap_after", f.overlap_after},
                           {"world_from_camera_input", pose(f.world_from_camera_input)},
                           {"world_from_camera", pose(f.world_from_camera)}});
  }
  j["seconds"] = seconds;
  return j.dump(2);
}

}  // namespace closecap
