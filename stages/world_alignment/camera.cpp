#include "stages/world_alignment/camera.h"

#include <yaml-cpp/yaml.h>

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/SVD>

#include <cmath>
#include <cstdio>
#include <algorithm>
#include <set>
#include <sstream>

#include "stages/world_alignment/aruco_internal.h"

namespace closecap::world {
namespace {

cv::Mat CameraMatrix(const CameraIntrinsics& in) {
  return (cv::Mat_<double>(3, 3) << in.fx, 0, in.cx, 0, in.fy, in.cy, 0, 0, 1);
}
cv::Mat DistCoeffs(const CameraIntrinsics& in) {
  if (in.distortion.empty()) return cv::Mat::zeros(1, 5, CV_64F);
  cv::Mat d(1, static_cast<int>(in.distortion.size()), CV_64F);
  for (size_t i = 0; i < in.distortion.size(); ++i) d.at<double>(0, static_cast<int>(i)) = in.distortion[i];
  return d;
}

Result<Vec3> ReadVec3(const YAML::Node& n, const std::string& what) {
  if (!n || !n.IsSequence() || n.size() != 3) return InvalidArgument(what + " must be a list of 3 numbers");
  try {
    return Vec3(n[0].as<double>(), n[1].as<double>(), n[2].as<double>());
  } catch (const YAML::Exception&) {
    return InvalidArgument(what + " must be a list of 3 numbers");
  }
}

Rigid3 RigidFromRvecTvec(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Mat3 r;
  cv::cv2eigen(R, r);
  Vec3 t(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  return Rigid3(Quat(r), t);
}

}  // namespace

// --- intrinsics ---------------------------------------------------------------

Status CameraIntrinsics::Check() const {
  if (!(fx > 0) || !(fy > 0)) return InvalidArgument("intrinsics: fx and fy must be > 0");
  if (width <= 0 || height <= 0) return InvalidArgument("intrinsics: width and height must be > 0");
  if (!(cx > 0 && cx < width && cy > 0 && cy < height)) {
    return InvalidArgument("intrinsics: principal point (" + std::to_string(cx) + ", " + std::to_string(cy) +
                           ") is outside the " + std::to_string(width) + "x" + std::to_string(height) + " image");
  }
  const size_t n = distortion.size();
  if (!(n == 0 || n == 4 || n == 5 || n == 8 || n == 12 || n == 14)) {
    return InvalidArgument("intrinsics: distortion must have 0, 4, 5, 8, 12 or 14 coefficients (OpenCV order), got " +
                           std::to_string(n));
  }
  for (double d : distortion) {
    if (!std::isfinite(d)) return InvalidArgument("intrinsics: distortion coefficient is not finite");
  }
  return Status::Ok();
}

Mat3 CameraIntrinsics::K() const {
  Mat3 k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

Result<CameraIntrinsics> ReadIntrinsicsYaml(const std::filesystem::path& path) {
  const std::string where = "intrinsics file " + path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return NotFound(where + " does not exist");
  CameraIntrinsics in;
  try {
    YAML::Node root = YAML::LoadFile(path.string());
    for (const char* key : {"fx", "fy", "cx", "cy", "width", "height"}) {
      if (!root[key]) return InvalidArgument(where + ": missing key `" + key + "`");
    }
    in.fx = root["fx"].as<double>();
    in.fy = root["fy"].as<double>();
    in.cx = root["cx"].as<double>();
    in.cy = root["cy"].as<double>();
    in.width = root["width"].as<int>();
    in.height = root["height"].as<int>();
    if (root["distortion"]) in.distortion = root["distortion"].as<std::vector<double>>();
  } catch (const YAML::Exception& e) {
    return DataLoss(where + ": " + e.what());
  }
  Status st = in.Check();
  if (!st.ok()) return st.WithContext(where);
  return in;
}

std::string IntrinsicsToYaml(const CameraIntrinsics& in) {
  char buf[512];
  std::snprintf(buf, sizeof(buf), "fx: %.6f\nfy: %.6f\ncx: %.6f\ncy: %.6f\nwidth: %d\nheight: %d\n", in.fx, in.fy,
                in.cx, in.cy, in.width, in.height);
  std::string out = buf;
  out += "distortion: [";
  for (size_t i = 0; i < in.distortion.size(); ++i) {
    std::snprintf(buf, sizeof(buf), "%s%.9g", i ? ", " : "", in.distortion[i]);
    out += buf;
  }
  out += "]\n";
  return out;
}

// --- layout -------------------------------------------------------------------

Status MarkerLayout::Check() const {
  if (corners_world.empty()) return InvalidArgument("marker layout: no markers");
  for (const auto& [id, c] : corners_world) {
    const double side = (c[1] - c[0]).norm();
    for (int k = 0; k < 4; ++k) {
      const double e = (c[(k + 1) % 4] - c[k]).norm();
      if (!(e > 1e-3)) {
        return InvalidArgument("marker layout: marker " + std::to_string(id) + " has coincident corners " +
                               std::to_string(k) + " and " + std::to_string((k + 1) % 4));
      }
      // A typo in a hand-written layout shows up as a non-square marker.
      if (std::abs(e - side) > 0.02 * side) {
        return InvalidArgument("marker layout: marker " + std::to_string(id) +
                               " is not square (edge lengths differ by more than 2 %)");
      }
    }
  }
  return Status::Ok();
}

std::array<Vec3, 4> FloorMarkerCorners(const Vec3& centre, double side_m, double yaw_rad) {
  const double h = 0.5 * side_m;
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  auto at = [&](double x, double y) -> Vec3 { return centre + Vec3(c * x - s * y, s * x + c * y, 0.0); };
  return {at(-h, h), at(h, h), at(h, -h), at(-h, -h)};
}

Result<MarkerLayout> ReadMarkerLayoutYaml(const std::filesystem::path& path) {
  const std::string where = "layout file " + path.string();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return NotFound(where + " does not exist");
  MarkerLayout layout;
  try {
    YAML::Node root = YAML::LoadFile(path.string());
    if (root["dictionary"]) layout.dictionary = root["dictionary"].as<std::string>();
    if (root["dictionary_file"]) {
      std::filesystem::path f = root["dictionary_file"].as<std::string>();
      if (f.is_relative()) f = path.parent_path() / f;
      layout.dictionary_file = f.string();
    }
    double default_size = 0;
    if (root["marker_size"]) default_size = root["marker_size"].as<double>();
    const YAML::Node markers = root["markers"];
    if (!markers || !markers.IsSequence() || markers.size() == 0) {
      return InvalidArgument(where + ": `markers` must be a non-empty list");
    }
    for (size_t i = 0; i < markers.size(); ++i) {
      const YAML::Node m = markers[i];
      const std::string entry = where + ": markers[" + std::to_string(i) + "]";
      if (!m["id"]) return InvalidArgument(entry + " has no `id`");
      const int id = m["id"].as<int>();
      if (layout.corners_world.count(id)) return InvalidArgument(entry + ": marker id " + std::to_string(id) + " listed twice");
      if (m["corners"]) {
        const YAML::Node cs = m["corners"];
        if (!cs.IsSequence() || cs.size() != 4) return InvalidArgument(entry + ": `corners` must list 4 points");
        std::array<Vec3, 4> c;
        for (int k = 0; k < 4; ++k) {
          CLOSECAP_ASSIGN_OR_RETURN(c[k], ReadVec3(cs[k], entry + " corner " + std::to_string(k)));
        }
        layout.corners_world[id] = c;
      } else if (m["center"]) {
        CLOSECAP_ASSIGN_OR_RETURN(Vec3 centre, ReadVec3(m["center"], entry + " `center`"));
        const double size = m["size"] ? m["size"].as<double>() : default_size;
        if (!(size > 0)) return InvalidArgument(entry + ": needs `size` or a top-level `marker_size` > 0 (metres)");
        const double yaw_deg = m["yaw_deg"] ? m["yaw_deg"].as<double>() : 0.0;
        layout.corners_world[id] = FloorMarkerCorners(centre, size, yaw_deg * M_PI / 180.0);
      } else {
        return InvalidArgument(entry + ": needs `center` (floor marker) or `corners`");
      }
    }
  } catch (const YAML::Exception& e) {
    return DataLoss(where + ": " + e.what());
  }
  Status st = layout.Check();
  if (!st.ok()) return st.WithContext(where);
  return layout;
}

// --- camera pose --------------------------------------------------------------

Status CameraPoseOptions::Check() const {
  if (min_markers < 2) {
    return InvalidArgument("camera pose: min_markers must be >= 2 (a single marker's pose is ambiguous)");
  }
  if (!(max_rms_px > 0)) return InvalidArgument("camera pose: max_rms_px must be > 0");
  if (!(planar_tolerance_m > 0)) return InvalidArgument("camera pose: planar_tolerance_m must be > 0");
  return Status::Ok();
}

bool ProjectPoint(const CameraIntrinsics& intrinsics, const Rigid3& world_from_camera, const Vec3& world_point,
                  Eigen::Vector2d* pixel) {
  const Vec3 pc = world_from_camera.Inverse() * world_point;
  if (pc.z() <= 1e-9) return false;
  std::vector<cv::Point3d> obj{cv::Point3d(pc.x(), pc.y(), pc.z())};
  std::vector<cv::Point2d> img;
  cv::projectPoints(obj, cv::Mat::zeros(3, 1, CV_64F), cv::Mat::zeros(3, 1, CV_64F), CameraMatrix(intrinsics),
                    DistCoeffs(intrinsics), img);
  *pixel = Eigen::Vector2d(img[0].x, img[0].y);
  return true;
}

namespace {

// One PnP over the given corners (4 per marker): IPPE or SQPnP start, LM refinement.
Result<CameraPose> SolveMarkersPnP(const std::vector<cv::Point3d>& obj, const std::vector<cv::Point2d>& img,
                                   const CameraIntrinsics& intrinsics, const CameraPoseOptions& options) {
  CameraPose pose;
  // Planarity of the used corners decides the start: IPPE needs a plane.
  Eigen::MatrixXd P(3, obj.size());
  for (size_t i = 0; i < obj.size(); ++i) P.col(i) = Vec3(obj[i].x, obj[i].y, obj[i].z);
  const Vec3 centroid = P.rowwise().mean();
  Eigen::MatrixXd Pc = P.colwise() - centroid;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(Pc, Eigen::ComputeThinU);
  const Vec3 normal = svd.matrixU().col(2);
  pose.planar = (normal.transpose() * Pc).cwiseAbs().maxCoeff() < options.planar_tolerance_m;

  const cv::Mat K = CameraMatrix(intrinsics), dist = DistCoeffs(intrinsics);
  cv::Mat rvec, tvec;
  try {
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat errs;
    cv::solvePnPGeneric(obj, img, K, dist, rvecs, tvecs, false, pose.planar ? cv::SOLVEPNP_IPPE : cv::SOLVEPNP_SQPNP,
                        cv::noArray(), cv::noArray(), errs);
    if (rvecs.empty()) return FailedPrecondition("camera pose: PnP found no solution");
    int best = 0;
    for (int i = 1; i < static_cast<int>(rvecs.size()); ++i) {
      if (errs.at<double>(i) < errs.at<double>(best)) best = i;
    }
    rvec = rvecs[best].clone();
    tvec = tvecs[best].clone();
    rvec.convertTo(rvec, CV_64F);
    tvec.convertTo(tvec, CV_64F);
    cv::solvePnPRefineLM(obj, img, K, dist, rvec, tvec,
                         cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 100, 1e-12));
  } catch (const cv::Exception& e) {
    return Internal(std::string("camera pose: OpenCV PnP failed: ") + e.what());
  }
  const Rigid3 camera_from_world = RigidFromRvecTvec(rvec, tvec);
  for (const auto& p : obj) {
    if ((camera_from_world * Vec3(p.x, p.y, p.z)).z() <= 0) {
      return FailedPrecondition("camera pose: solution puts layout corners behind the camera");
    }
  }
  std::vector<cv::Point2d> proj;
  cv::projectPoints(obj, rvec, tvec, K, dist, proj);
  double sum = 0;
  for (size_t i = 0; i < proj.size(); ++i) {
    const double e = std::hypot(proj[i].x - img[i].x, proj[i].y - img[i].y);
    sum += e * e;
    pose.max_px = std::max(pose.max_px, e);
  }
  pose.rms_px = std::sqrt(sum / proj.size());
  pose.world_from_camera = camera_from_world.Inverse();
  return pose;
}

}  // namespace

Result<CameraPose> EstimateCameraPose(const std::vector<MarkerDetection>& detections, const MarkerLayout& layout,
                                      const CameraIntrinsics& intrinsics, const CameraPoseOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  CLOSECAP_RETURN_IF_ERROR(intrinsics.Check());
  CLOSECAP_RETURN_IF_ERROR(layout.Check());
  std::vector<int> used, ignored;
  std::vector<std::array<cv::Point3d, 4>> obj4;
  std::vector<std::array<cv::Point2d, 4>> img4;
  std::set<int> seen;
  for (const auto& d : detections) {
    auto it = layout.corners_world.find(d.id);
    if (it == layout.corners_world.end()) {
      ignored.push_back(d.id);
      continue;
    }
    if (!seen.insert(d.id).second) {
      // Two detections with one id: one of them is a false positive or a
      // duplicate print; we cannot tell which, so refuse rather than guess.
      return FailedPrecondition("camera pose: marker " + std::to_string(d.id) +
                                " detected twice; each layout marker must appear once");
    }
    used.push_back(d.id);
    std::array<cv::Point3d, 4> o;
    std::array<cv::Point2d, 4> i;
    for (int k = 0; k < 4; ++k) {
      const Vec3& p = it->second[k];
      o[k] = cv::Point3d(p.x(), p.y(), p.z());
      i[k] = cv::Point2d(d.corners[k].x(), d.corners[k].y());
    }
    obj4.push_back(o);
    img4.push_back(i);
  }
  const int n_markers = static_cast<int>(used.size());
  if (n_markers < options.min_markers) {
    std::string ids;
    for (int id : used) ids += " " + std::to_string(id);
    return FailedPrecondition("camera pose: " + std::to_string(n_markers) + " layout marker(s) in view (ids:" +
                              (ids.empty() ? std::string(" none") : ids) + "), need at least " +
                              std::to_string(options.min_markers) +
                              ": a single marker gives an ambiguous (flipping) pose");
  }
  // Solve on all markers except those in `drop`.
  auto solve = [&](const std::set<size_t>& drop) -> Result<CameraPose> {
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    std::vector<int> ids;
    for (size_t m = 0; m < used.size(); ++m) {
      if (drop.count(m)) continue;
      obj.insert(obj.end(), obj4[m].begin(), obj4[m].end());
      img.insert(img.end(), img4[m].begin(), img4[m].end());
      ids.push_back(used[m]);
    }
    CLOSECAP_ASSIGN_OR_RETURN(CameraPose p, SolveMarkersPnP(obj, img, intrinsics, options));
    p.marker_ids = ids;
    p.ignored_ids = ignored;
    for (size_t m : drop) p.rejected_ids.push_back(used[m]);
    std::sort(p.rejected_ids.begin(), p.rejected_ids.end());
    return p;
  };
  std::set<size_t> drop;
  Result<CameraPose> pose = solve(drop);
  // A bumped or mis-measured marker: drop the one whose removal lowers the
  // error most, while >= 3 consistent markers remain (with 2 we could not tell
  // which one moved).
  while (options.reject_inconsistent_markers && (!pose.ok() || pose->rms_px > options.max_rms_px) &&
         n_markers - static_cast<int>(drop.size()) - 1 >= std::max(3, options.min_markers)) {
    Result<CameraPose> best = pose;
    size_t best_m = used.size();
    for (size_t m = 0; m < used.size(); ++m) {
      if (drop.count(m)) continue;
      std::set<size_t> d = drop;
      d.insert(m);
      Result<CameraPose> p = solve(d);
      if (p.ok() && (!best.ok() || p->rms_px < best->rms_px)) {
        best = p;
        best_m = m;
      }
    }
    if (best_m == used.size()) break;
    drop.insert(best_m);
    pose = best;
  }
  if (!pose.ok()) return pose;
  if (pose->rms_px > options.max_rms_px) {
    char buf[200];
    std::snprintf(buf, sizeof(buf),
                  "camera pose: RMS reprojection error %.2f px exceeds %.2f px (wrong layout, intrinsics or a "
                  "misdetected marker?)",
                  pose->rms_px, options.max_rms_px);
    return FailedPrecondition(buf);
  }
  return pose;
}

// --- ChArUco --------------------------------------------------------------------

Status CharucoBoardSpec::Check() const {
  if (squares_x < 2 || squares_y < 2) return InvalidArgument("charuco board: needs at least 2x2 squares");
  if (!(square_length_m > 0) || !(marker_length_m > 0) || marker_length_m >= square_length_m) {
    return InvalidArgument("charuco board: need 0 < marker_length_m < square_length_m");
  }
  if (dictionary.empty() && dictionary_file.empty()) return InvalidArgument("charuco board: no dictionary");
  return Status::Ok();
}

namespace internal {

int DetectCharucoCorners(const cv::Mat& grey, const cv::Ptr<cv::aruco::Dictionary>& dict,
                         const cv::Ptr<cv::aruco::DetectorParameters>& params,
                         const cv::Ptr<cv::aruco::CharucoBoard>& board, const CharucoBoardSpec& spec,
                         const MarkerDetectorOptions& detector, int min_corners, cv::Mat* ch_corners,
                         cv::Mat* ch_ids) {
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(grey, dict, corners, ids, params);
  if (ids.empty()) return 0;
  RefineCornersSubPix(grey, dict->markerSize, detector, &corners);
  const int n = cv::aruco::interpolateCornersCharuco(corners, ids, grey, board, *ch_corners, *ch_ids);
  if (n < min_corners) return n;
  double side_px = 0;
  for (const auto& c : corners) side_px += cv::arcLength(c, true) / 4.0 / corners.size();
  const double square_px = side_px * spec.square_length_m / spec.marker_length_m;
  const int win = std::clamp(static_cast<int>(0.2 * square_px), 2, 5);
  cv::cornerSubPix(grey, *ch_corners, cv::Size(win, win), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::MAX_ITER | cv::TermCriteria::EPS, 100, 0.001));
  return n;
}

}  // namespace internal

Status CharucoCalibrationOptions::Check() const {
  if (min_corners_per_frame < 6) return InvalidArgument("charuco calibration: min_corners_per_frame must be >= 6");
  if (min_frames < 3) return InvalidArgument("charuco calibration: min_frames must be >= 3");
  return detector.Check();
}

Result<CharucoCalibration> CalibrateFromCharuco(const std::vector<GrayImage>& frames, const CharucoBoardSpec& board,
                                                const CharucoCalibrationOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(board.Check());
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  if (frames.empty()) return InvalidArgument("charuco calibration: no frames");
  CLOSECAP_ASSIGN_OR_RETURN(auto dict, internal::LoadDictionary(board.dictionary, board.dictionary_file));
  auto cboard = cv::aruco::CharucoBoard::create(board.squares_x, board.squares_y,
                                                static_cast<float>(board.square_length_m),
                                                static_cast<float>(board.marker_length_m), dict);
  auto params = internal::MakeDetectorParameters(options.detector);
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;  // RefineCornersSubPix below
  const int width = frames[0].width, height = frames[0].height;
  CharucoCalibration out;
  std::vector<cv::Mat> all_corners, all_ids;
  try {
    for (size_t f = 0; f < frames.size(); ++f) {
      const GrayImage& g = frames[f];
      if (g.width != width || g.height != height || g.pixels.size() != static_cast<size_t>(width) * height) {
        return InvalidArgument("charuco calibration: frame " + std::to_string(f) + " is " + std::to_string(g.width) +
                               "x" + std::to_string(g.height) + ", frame 0 is " + std::to_string(width) + "x" +
                               std::to_string(height));
      }
      cv::Mat ch_corners, ch_ids;
      const int n = internal::DetectCharucoCorners(internal::AsMat(g), dict, params, cboard, board, options.detector,
                                                   options.min_corners_per_frame, &ch_corners, &ch_ids);
      if (n < options.min_corners_per_frame) {
        out.frames_skipped.push_back(static_cast<int>(f));
        continue;
      }
      all_corners.push_back(ch_corners);
      all_ids.push_back(ch_ids);
    }
    out.frames_used = static_cast<int>(all_corners.size());
    if (out.frames_used < options.min_frames) {
      return FailedPrecondition("charuco calibration: only " + std::to_string(out.frames_used) + " of " +
                                std::to_string(frames.size()) + " frames show >= " +
                                std::to_string(options.min_corners_per_frame) + " board corners, need " +
                                std::to_string(options.min_frames));
    }
    cv::Mat K = (cv::Mat_<double>(3, 3) << width, 0, 0.5 * (width - 1), 0, width, 0.5 * (height - 1), 0, 0, 1);
    cv::Mat dist = cv::Mat::zeros(1, 5, CV_64F);
    int flags = cv::CALIB_ZERO_TANGENT_DIST | cv::CALIB_FIX_K3;
    if (!options.estimate_distortion) flags |= cv::CALIB_FIX_K1 | cv::CALIB_FIX_K2;
    out.rms_px = cv::aruco::calibrateCameraCharuco(all_corners, all_ids, cboard, cv::Size(width, height), K, dist,
                                                   cv::noArray(), cv::noArray(), flags);
    out.intrinsics.fx = K.at<double>(0, 0);
    out.intrinsics.fy = K.at<double>(1, 1);
    out.intrinsics.cx = K.at<double>(0, 2);
    out.intrinsics.cy = K.at<double>(1, 2);
    out.intrinsics.width = width;
    out.intrinsics.height = height;
    if (options.estimate_distortion) {
      for (int i = 0; i < 5; ++i) out.intrinsics.distortion.push_back(dist.at<double>(0, i));
    }
  } catch (const cv::Exception& e) {
    return Internal(std::string("charuco calibration: OpenCV failed: ") + e.what());
  }
  Status st = out.intrinsics.Check();
  if (!st.ok()) return st.WithContext("charuco calibration produced bad intrinsics");
  return out;
}

}  // namespace closecap::world
