#include "tools/synth/calibration.h"

#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/imgproc.hpp>

#include <map>

#include "tools/synth/rng.h"

namespace closecap::synth {

Eigen::Vector2d KinectTruth::Distort(const Eigen::Vector2d& x) const {
  const double r2 = x.squaredNorm();
  return x * (1.0 + k1 * r2 + k2 * r2 * r2);
}

Eigen::Vector2d KinectTruth::Undistort(const Eigen::Vector2d& xd) const {
  if (k1 == 0.0 && k2 == 0.0) return xd;
  // Newton on f(r) = r (1 + k1 r^2 + k2 r^4) - rd along the ray (radial model).
  const double rd = xd.norm();
  if (rd == 0.0) return xd;
  double r = rd;
  for (int i = 0; i < 50; ++i) {
    const double r2 = r * r;
    const double f = r * (1.0 + k1 * r2 + k2 * r2 * r2) - rd;
    const double df = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2;
    const double step = f / df;
    r -= step;
    if (std::abs(step) < 1e-15) break;
  }
  return xd * (r / rd);
}

bool KinectTruth::ProjectCamera(const Vec3& p, Eigen::Vector2d* pixel) const {
  if (!(p.z() > 0)) return false;
  Eigen::Vector2d d = Distort(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()));
  *pixel = Eigen::Vector2d(fx * d.x() + cx, fy * d.y() + cy);
  return true;
}

KinectTruth NominalTruth(const KinectOptions& k) {
  KinectTruth t;
  t.fx = k.fx;
  t.fy = k.fy;
  t.cx = k.cx;
  t.cy = k.cy;
  return t;
}

bool HasKinectErrors(const KinectOptions& k) {
  return k.true_focal_error != 0 || k.true_principal_error_px != 0 || k.distortion_k1[0] != 0 || k.distortion_k1[1] != 0 ||
         k.distortion_k2[0] != 0 || k.distortion_k2[1] != 0 || k.depth_scale_error[1] != 0 || k.registration_px[1] != 0;
}

KinectTruth DrawKinectTruth(const KinectOptions& k, uint64_t seed) {
  KinectTruth t = NominalTruth(k);
  if (!HasKinectErrors(k)) return t;
  {
    Rng rng(seed, "kinect_truth/intrinsics");
    // One focal error for both axes plus a small aspect error (a tenth of it).
    const double ef = rng.Uniform(-1, 1) * k.true_focal_error;
    const double ea = rng.Uniform(-1, 1) * 0.1 * k.true_focal_error;
    t.fx = k.fx * (1.0 + ef);
    t.fy = k.fy * (1.0 + ef + ea);
    t.cx = k.cx + rng.Uniform(-1, 1) * k.true_principal_error_px;
    t.cy = k.cy + rng.Uniform(-1, 1) * k.true_principal_error_px;
  }
  {
    Rng rng(seed, "kinect_truth/distortion");
    t.k1 = rng.Uniform(k.distortion_k1[0], k.distortion_k1[1]);
    t.k2 = rng.Uniform(k.distortion_k2[0], k.distortion_k2[1]);
  }
  {
    Rng rng(seed, "kinect_truth/depth_scale");
    const double m = rng.Uniform(k.depth_scale_error[0], k.depth_scale_error[1]);
    t.depth_scale_error = rng.Uniform() < 0.5 ? -m : m;
  }
  {
    Rng rng(seed, "kinect_truth/registration");
    const double m = rng.Uniform(k.registration_px[0], k.registration_px[1]);
    const double a = rng.Uniform(0, 2 * M_PI);
    t.registration_px = Eigen::Vector2d(m * std::cos(a), m * std::sin(a));
  }
  return t;
}

nlohmann::json KinectGtJson(const KinectOptions& k, const KinectTruth& t, int64_t clock0_us) {
  nlohmann::json j = {{"fx", t.fx}, {"fy", t.fy}, {"cx", t.cx}, {"cy", t.cy}, {"width", k.width}, {"height", k.height},
                      {"clock_ppm", k.clock_ppm}, {"latency_s", k.latency_s}, {"device_clock_us_at_host_start", clock0_us}};
  if (HasKinectErrors(k)) {
    j["nominal"] = {{"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}};
    j["distortion"] = {t.k1, t.k2, 0.0, 0.0, 0.0};
    j["depth_scale_error"] = t.depth_scale_error;
    j["depth_scale"] = 0.001 * (1.0 + t.depth_scale_error);
    j["registration_px"] = {t.registration_px.x(), t.registration_px.y()};
    j["note"] = "fx fy cx cy distortion (OpenCV k1 k2 p1 p2 k3): the true colour camera; kinect/intrinsics.yaml holds "
                "'nominal'. True z = reported z * (1 + depth_scale_error). Depth pixel (u, v) holds the depth seen by "
                "colour pixel (u - registration_px[0], v - registration_px[1]).";
  }
  return j;
}

Result<CharucoTextureOut> MakeCharucoTexture(const CameraCalibrationOptions& o, double ppm) {
  static const std::map<std::string, cv::aruco::PREDEFINED_DICTIONARY_NAME> kDicts = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},     {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_4X4_250", cv::aruco::DICT_4X4_250},   {"DICT_5X5_50", cv::aruco::DICT_5X5_50},
      {"DICT_5X5_100", cv::aruco::DICT_5X5_100},   {"DICT_5X5_250", cv::aruco::DICT_5X5_250},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},     {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
      {"DICT_6X6_250", cv::aruco::DICT_6X6_250},   {"DICT_7X7_50", cv::aruco::DICT_7X7_50},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}};
  auto it = kDicts.find(o.dictionary);
  if (it == kDicts.end()) return InvalidArgument("camera_calibration.board.dictionary: unknown '" + o.dictionary + "'");
  auto dict = cv::aruco::getPredefinedDictionary(it->second);
  if ((o.squares_x * o.squares_y) / 2 > dict->bytesList.rows)
    return InvalidArgument("camera_calibration.board: more markers than " + o.dictionary + " holds");
  auto board = cv::aruco::CharucoBoard::create(o.squares_x, o.squares_y, static_cast<float>(o.square_length_m),
                                               static_cast<float>(o.marker_length_m), dict);
  // Drawn from the board's own object points (as tests/world_alignment/render.cpp), so the
  // texture does not depend on the library's drawing axes.
  CharucoTextureOut out;
  out.ppm = ppm;
  out.width_m = o.squares_x * o.square_length_m;
  out.height_m = o.squares_y * o.square_length_m;
  const float sq = board->getSquareLength();
  const int w = static_cast<int>(std::lround(out.width_m * ppm)), h = static_cast<int>(std::lround(out.height_m * ppm));
  cv::Mat tex(h, w, CV_8U, cv::Scalar(255));
  std::vector<std::vector<bool>> has_marker(o.squares_y, std::vector<bool>(o.squares_x, false));
  for (const auto& c : board->objPoints) {
    const cv::Point3f m = 0.25f * (c[0] + c[1] + c[2] + c[3]);
    has_marker[std::clamp(static_cast<int>(m.y / sq), 0, o.squares_y - 1)][std::clamp(static_cast<int>(m.x / sq), 0, o.squares_x - 1)] = true;
  }
  for (int y = 0; y < o.squares_y; ++y)
    for (int x = 0; x < o.squares_x; ++x)
      if (!has_marker[y][x]) {
        const int x0 = static_cast<int>(std::lround(x * o.square_length_m * ppm)), x1 = static_cast<int>(std::lround((x + 1) * o.square_length_m * ppm));
        const int y0 = static_cast<int>(std::lround(y * o.square_length_m * ppm)), y1 = static_cast<int>(std::lround((y + 1) * o.square_length_m * ppm));
        tex(cv::Rect(x0, y0, std::min(x1, w) - x0, std::min(y1, h) - y0)).setTo(0);
      }
  const int bits = dict->markerSize + 2;
  for (size_t i = 0; i < board->ids.size(); ++i) {
    cv::Mat marker;
    dict->drawMarker(board->ids[i], bits * 20, marker, 1);
    const float s = static_cast<float>(bits * 20);
    std::vector<cv::Point2f> src = {{-0.5f, -0.5f}, {s - 0.5f, -0.5f}, {s - 0.5f, s - 0.5f}, {-0.5f, s - 0.5f}};
    std::vector<cv::Point2f> dst;
    for (const auto& c : board->objPoints[i]) dst.emplace_back(static_cast<float>(c.x * ppm - 0.5), static_cast<float>(c.y * ppm - 0.5));
    cv::warpPerspective(marker, tex, cv::getPerspectiveTransform(src, dst), tex.size(), cv::INTER_NEAREST,
                        cv::BORDER_TRANSPARENT);
  }
  out.cols = tex.cols;
  out.rows = tex.rows;
  out.texture.assign(tex.data, tex.data + tex.total());
  const auto& c = board->objPoints[0];
  const Vec3 e1(c[1].x - c[0].x, c[1].y - c[0].y, 0), e3(c[3].x - c[0].x, c[3].y - c[0].y, 0);
  out.face = e3.cross(e1).normalized();
  return out;
}

Rigid3 WorldFromBoard(const CameraCalibrationOptions& o, const Vec3& face, double floor_z) {
  // Board x -> Rz(yaw) world x; board `face` -> world +z; board centre -> center_m on the floor.
  const Quat yaw(Eigen::AngleAxisd(o.yaw_deg * M_PI / 180.0, Vec3::UnitZ()));
  Mat3 r;
  r.col(0) = Vec3::UnitX();
  r.col(2) = face.z() < 0 ? Vec3(0, 0, -1) : Vec3::UnitZ();
  r.col(1) = r.col(2).cross(r.col(0));
  const Quat q = yaw * Quat(r);
  const Vec3 centre_board(0.5 * o.squares_x * o.square_length_m, 0.5 * o.squares_y * o.square_length_m, 0);
  const Vec3 c(o.center_m.x(), o.center_m.y(), floor_z);
  return Rigid3(q, c - q * centre_board);
}

std::vector<Rigid3> CalibrationViews(const CameraCalibrationOptions& o, const KinectOptions& k,
                                     const Rigid3& world_from_board, uint64_t seed) {
  Rng rng(seed, "camera_calibration/views");
  const Vec3 centre = world_from_board * Vec3(0.5 * o.squares_x * o.square_length_m, 0.5 * o.squares_y * o.square_length_m, 0);
  std::vector<Rigid3> views;
  for (int i = 0; i < o.frames; ++i) {
    const double tilt = rng.Uniform(o.tilt_deg[0], o.tilt_deg[1]) * M_PI / 180.0;
    const double az = (i + rng.Uniform(-0.3, 0.3)) * 2 * M_PI / std::max(1, o.frames) * 2.618;  // golden-ish spread
    const double d = rng.Uniform(o.distance_m[0], o.distance_m[1]);
    const Vec3 dir(std::sin(tilt) * std::cos(az), std::sin(tilt) * std::sin(az), std::cos(tilt));
    const Rigid3 look = LookAt(centre + d * dir, centre);
    // Put the board centre at an image offset (so corners reach the image edges) and roll the camera.
    const double a = rng.Uniform(0, 2 * M_PI), m = o.spread * std::sqrt(rng.Uniform());
    const double ox = m * std::cos(a) * 0.5 * k.width, oy = m * std::sin(a) * 0.5 * k.height;
    const Vec3 want(ox / k.fx, oy / k.fy, 1.0);
    const Quat to_axis = Quat::FromTwoVectors(want.normalized(), Vec3::UnitZ());
    const Quat roll(Eigen::AngleAxisd(rng.Uniform(-0.5, 0.5), Vec3::UnitZ()));
    views.emplace_back(look.rotation * roll * to_axis, look.translation);
  }
  return views;
}

}  // namespace closecap::synth
