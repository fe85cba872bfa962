#include "tools/synth/render.h"

#include <opencv2/aruco.hpp>
#include <png.h>

#include <limits>

#include "tools/synth/rng.h"

namespace closecap::synth {

namespace {

constexpr int kTexelsPerCell = 16;

// One triangle in camera coordinates, with what shading needs.
struct Tri {
  Vec3 p[3];          // camera frame
  Vec3 normal_cam;    // unit
  Vec3 color;         // 0..255, base colour
  bool floor = false; // colour from the floor texture
  int item = -1;      // RenderItem index (-1 = floor)
};

struct RasterOut {
  int w = 0, h = 0;
  std::vector<float> inv_z;  // 1/z of the nearest surface, 0 = none
  std::vector<int> tri;      // -1 = none
};

// Clips a polygon against z >= near (Sutherland-Hodgman).
void ClipNear(const std::vector<Vec3>& in, double near, std::vector<Vec3>* out) {
  out->clear();
  const size_t n = in.size();
  for (size_t i = 0; i < n; ++i) {
    const Vec3& a = in[i];
    const Vec3& b = in[(i + 1) % n];
    bool ain = a.z() >= near, bin = b.z() >= near;
    if (ain) out->push_back(a);
    if (ain != bin) {
      double t = (near - a.z()) / (b.z() - a.z());
      out->push_back(a + t * (b - a));
    }
  }
}

void Rasterise(const std::vector<Tri>& tris, double fx, double fy, double cx, double cy, int w, int h,
               RasterOut* out) {
  out->w = w;
  out->h = h;
  out->inv_z.assign(static_cast<size_t>(w) * h, 0.0f);
  out->tri.assign(static_cast<size_t>(w) * h, -1);
  std::vector<Vec3> poly, clipped;
  for (size_t ti = 0; ti < tris.size(); ++ti) {
    const Tri& t = tris[ti];
    poly.assign(t.p, t.p + 3);
    ClipNear(poly, 0.02, &clipped);
    if (clipped.size() < 3) continue;
    std::vector<Eigen::Vector3d> s;  // screen x, y, 1/z
    for (const Vec3& p : clipped) s.emplace_back(fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy, 1.0 / p.z());
    for (size_t k = 1; k + 1 < s.size(); ++k) {
      const Eigen::Vector3d &a = s[0], &b = s[k], &c = s[k + 1];
      double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
      if (std::abs(area) < 1e-12) continue;
      int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
      int x1 = std::min(w - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
      int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
      int y1 = std::min(h - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
      double inv_area = 1.0 / area;
      for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
          double px = x, py = y;
          double w0 = ((b.x() - px) * (c.y() - py) - (b.y() - py) * (c.x() - px)) * inv_area;
          double w1 = ((c.x() - px) * (a.y() - py) - (c.y() - py) * (a.x() - px)) * inv_area;
          double w2 = 1.0 - w0 - w1;
          if (w0 < 0 || w1 < 0 || w2 < 0) continue;
          double iz = w0 * a.z() + w1 * b.z() + w2 * c.z();
          size_t idx = static_cast<size_t>(y) * w + x;
          if (iz > out->inv_z[idx]) {
            out->inv_z[idx] = static_cast<float>(iz);
            out->tri[idx] = static_cast<int>(ti);
          }
        }
      }
    }
  }
}

// Exact intersection of the pixel ray with the triangle's plane (camera frame).
Vec3 RayPoint(const Tri& t, double u, double v, double fx, double fy, double cx, double cy) {
  Vec3 d((u - cx) / fx, (v - cy) / fy, 1.0);
  double denom = t.normal_cam.dot(d);
  if (std::abs(denom) < 1e-12) return Vec3(0, 0, -1);  // ray parallel to the plane: no hit
  return d * (t.normal_cam.dot(t.p[0]) / denom);
}

std::vector<float> GaussianKernel(double sigma) {
  if (sigma <= 0) return {1.0f};
  int r = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
  std::vector<float> k(2 * r + 1);
  double sum = 0;
  for (int i = -r; i <= r; ++i) sum += (k[i + r] = static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma))));
  for (auto& x : k) x = static_cast<float>(x / sum);
  return k;
}

}  // namespace

struct KinectRenderer::Impl {
  KinectOptions k;  // fx fy cx cy: the TRUE pinhole part
  FloorOptions floor;
  std::vector<cv::Mat> marker_bits;  // (n+2)^2 cells, 0 or 255
  std::vector<Rigid3> world_from_marker;
  std::vector<Rigid3> marker_from_world;
  // True optics (calibration.h). Not a pinhole: the scene is rasterised with the
  // true pinhole part on a canvas padded by pad_* px, and each output pixel
  // looks up its undistorted (and, for depth, registration-shifted) ray.
  KinectTruth truth;
  bool pinhole = true;
  int pad_l = 0, pad_t = 0, pad_r = 0, pad_b = 0;
  std::vector<Eigen::Vector2d> depth_src;  // true-pinhole pixel of each depth pixel's ray
  // ChArUco board on the floor (camera_calibration recordings).
  bool has_board = false;
  CharucoTextureOut board;
  Rigid3 world_from_board, board_from_world;
  double board_margin_m = 0.02;

  // True-pinhole pixel (unpadded) of the ray through distorted image position (u, v).
  Eigen::Vector2d PinholeOf(double u, double v) const {
    Eigen::Vector2d x = truth.Undistort(Eigen::Vector2d((u - truth.cx) / truth.fx, (v - truth.cy) / truth.fy));
    return Eigen::Vector2d(truth.fx * x.x() + truth.cx, truth.fy * x.y() + truth.cy);
  }

  Vec3 BoardColor(const Vec3& l, bool* hit) const {
    *hit = false;
    const double m = board_margin_m;
    if (l.x() < -m || l.y() < -m || l.x() > board.width_m + m || l.y() > board.height_m + m) return Vec3::Zero();
    *hit = true;
    if (l.x() < 0 || l.y() < 0 || l.x() >= board.width_m || l.y() >= board.height_m) return Vec3(235, 235, 232);
    double u = l.x() * board.ppm - 0.5, v = l.y() * board.ppm - 0.5;
    int u0 = static_cast<int>(std::floor(u)), v0 = static_cast<int>(std::floor(v));
    double au = u - u0, av = v - v0;
    auto at = [&](int vv, int uu) {
      return board.texture[static_cast<size_t>(std::clamp(vv, 0, board.rows - 1)) * board.cols +
                           std::clamp(uu, 0, board.cols - 1)] / 255.0;
    };
    double x = (1 - av) * ((1 - au) * at(v0, u0) + au * at(v0, u0 + 1)) + av * ((1 - au) * at(v0 + 1, u0) + au * at(v0 + 1, u0 + 1));
    return Vec3(22, 22, 24) + x * Vec3(213, 213, 208);
  }

  Vec3 FloorColor(const Vec3& pw) const {
    if (has_board) {
      bool hit = false;
      Vec3 c = BoardColor(board_from_world * pw, &hit);
      if (hit) return c;
    }
    const double half = floor.marker_size_m / 2, paper = half + floor.paper_margin_m;
    for (size_t i = 0; i < world_from_marker.size(); ++i) {
      if ((pw - world_from_marker[i].translation).squaredNorm() > 2.0 * paper * paper) continue;
      Vec3 l = marker_from_world[i] * pw;
      if (std::abs(l.x()) > paper || std::abs(l.y()) > paper) continue;
      if (std::abs(l.x()) >= half || std::abs(l.y()) >= half) return Vec3(235, 235, 232);
      // Bilinear lookup in the marker's bit image (kTexelsPerCell texels per
      // bit): a linear ramp across one texel anti-aliases the bit edges.
      const cv::Mat& m = marker_bits[i];
      const int n = m.cols;
      double u = (l.x() + half) / (2 * half) * n - 0.5, v = (half - l.y()) / (2 * half) * n - 0.5;
      int u0 = static_cast<int>(std::floor(u)), v0 = static_cast<int>(std::floor(v));
      double au = u - u0, av = v - v0;
      auto at = [&](int vv, int uu) { return m.at<uint8_t>(std::clamp(vv, 0, n - 1), std::clamp(uu, 0, n - 1)) / 255.0; };
      double t = (1 - av) * ((1 - au) * at(v0, u0) + au * at(v0, u0 + 1)) + av * ((1 - au) * at(v0 + 1, u0) + au * at(v0 + 1, u0 + 1));
      return Vec3(22, 22, 24) + t * Vec3(213, 213, 208);
    }
    return Vec3(floor.color_rgb[0], floor.color_rgb[1], floor.color_rgb[2]);
  }
};

KinectRenderer::KinectRenderer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
KinectRenderer::~KinectRenderer() = default;

Result<std::unique_ptr<KinectRenderer>> KinectRenderer::Create(const KinectOptions& kinect, const FloorOptions& floor) {
  return Create(kinect, floor, NominalTruth(kinect));
}

Result<std::unique_ptr<KinectRenderer>> KinectRenderer::Create(const KinectOptions& kinect, const FloorOptions& floor,
                                                               const KinectTruth& truth,
                                                               const CameraCalibrationOptions* board) {
  CLOSECAP_RETURN_IF_ERROR(kinect.Check());
  CLOSECAP_RETURN_IF_ERROR(floor.Check());
  if (!(truth.fx > 0 && truth.fy > 0)) return InvalidArgument("kinect truth: fx, fy must be > 0");
  auto impl = std::make_unique<Impl>();
  impl->k = kinect;
  impl->k.fx = truth.fx;
  impl->k.fy = truth.fy;
  impl->k.cx = truth.cx;
  impl->k.cy = truth.cy;
  impl->floor = floor;
  impl->truth = truth;
  impl->pinhole = truth.Pinhole();
  if (!impl->pinhole) {
    const int w = kinect.width, h = kinect.height;
    impl->depth_src.resize(static_cast<size_t>(w) * h);
    double minx = 0, miny = 0, maxx = w - 1, maxy = h - 1;
    auto extend = [&](const Eigen::Vector2d& q) {
      minx = std::min(minx, q.x());
      maxx = std::max(maxx, q.x());
      miny = std::min(miny, q.y());
      maxy = std::max(maxy, q.y());
    };
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const Eigen::Vector2d q = impl->PinholeOf(x - truth.registration_px.x(), y - truth.registration_px.y());
        impl->depth_src[static_cast<size_t>(y) * w + x] = q;
        extend(q);
      }
    for (int x = 0; x < w; ++x) extend(impl->PinholeOf(x, -0.5)), extend(impl->PinholeOf(x, h - 0.5));
    for (int y = 0; y < h; ++y) extend(impl->PinholeOf(-0.5, y)), extend(impl->PinholeOf(w - 0.5, y));
    const double limit = 2.0 * std::max(w, h);  // a wild distortion must not blow the canvas up
    impl->pad_l = static_cast<int>(std::ceil(std::min(limit, -minx))) + 2;
    impl->pad_t = static_cast<int>(std::ceil(std::min(limit, -miny))) + 2;
    impl->pad_r = static_cast<int>(std::ceil(std::min(limit, maxx - (w - 1)))) + 2;
    impl->pad_b = static_cast<int>(std::ceil(std::min(limit, maxy - (h - 1)))) + 2;
  }
  if (board) {
    CLOSECAP_RETURN_IF_ERROR(board->Check());
    CLOSECAP_ASSIGN_OR_RETURN(impl->board, MakeCharucoTexture(*board, 40.0 / board->square_length_m));
    impl->has_board = true;
    impl->k.supersample = std::max(impl->k.supersample, board->supersample);
    impl->world_from_board = synth::WorldFromBoard(*board, impl->board.face, floor.center_m.z());
    impl->board_from_world = impl->world_from_board.Inverse();
  }
  static const std::map<std::string, cv::aruco::PREDEFINED_DICTIONARY_NAME> kDicts = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},     {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_4X4_250", cv::aruco::DICT_4X4_250},   {"DICT_5X5_50", cv::aruco::DICT_5X5_50},
      {"DICT_5X5_100", cv::aruco::DICT_5X5_100},   {"DICT_5X5_250", cv::aruco::DICT_5X5_250},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},     {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
      {"DICT_6X6_250", cv::aruco::DICT_6X6_250},   {"DICT_7X7_50", cv::aruco::DICT_7X7_50},
      {"DICT_ARUCO_ORIGINAL", cv::aruco::DICT_ARUCO_ORIGINAL}};
  auto it = kDicts.find(floor.dictionary);
  if (it == kDicts.end()) return InvalidArgument("floor.dictionary: unknown ArUco dictionary '" + floor.dictionary + "'");
  cv::Ptr<cv::aruco::Dictionary> dict = cv::aruco::getPredefinedDictionary(it->second);
  for (const auto& m : floor.markers) {
    if (m.id < 0 || m.id >= dict->bytesList.rows)
      return InvalidArgument("floor.markers: id " + std::to_string(m.id) + " is not in " + floor.dictionary);
    cv::Mat bits;
    cv::aruco::drawMarker(dict, m.id, (dict->markerSize + 2) * kTexelsPerCell, bits, 1);
    impl->marker_bits.push_back(bits);
    Vec3 c = m.center_m;
    c.z() = floor.center_m.z();
    impl->world_from_marker.emplace_back(Quat(Eigen::AngleAxisd(m.yaw_deg * M_PI / 180.0, Vec3::UnitZ())), c);
    impl->marker_from_world.push_back(impl->world_from_marker.back().Inverse());
  }
  return std::unique_ptr<KinectRenderer>(new KinectRenderer(std::move(impl)));
}

Rigid3 KinectRenderer::WorldFromMarker(int index) const { return impl_->world_from_marker.at(index); }

std::array<Vec3, 4> KinectRenderer::MarkerCorners(int index) const {
  const double h = impl_->floor.marker_size_m / 2;
  const Rigid3& w = impl_->world_from_marker.at(index);
  return {w * Vec3(-h, h, 0), w * Vec3(h, h, 0), w * Vec3(h, -h, 0), w * Vec3(-h, -h, 0)};
}

Eigen::Vector2d KinectRenderer::Project(const KinectOptions& k, const Rigid3& world_from_camera, const Vec3& world) {
  Vec3 p = world_from_camera.Inverse() * world;
  return Eigen::Vector2d(k.fx * p.x() / p.z() + k.cx, k.fy * p.y() / p.z() + k.cy);
}

Eigen::Vector2d KinectRenderer::Project(const KinectTruth& t, const Rigid3& world_from_camera, const Vec3& world) {
  Eigen::Vector2d px(-1, -1);
  t.ProjectCamera(world_from_camera.Inverse() * world, &px);
  return px;
}

const KinectTruth& KinectRenderer::Truth() const { return impl_->truth; }
Rigid3 KinectRenderer::WorldFromBoard() const { return impl_->world_from_board; }

KinectFrame KinectRenderer::Render(const std::vector<RenderItem>& items, const Rigid3& world_from_camera,
                                   uint64_t noise_key) const {
  const KinectOptions& k = impl_->k;
  const Rigid3 camera_from_world = world_from_camera.Inverse();
  std::vector<Tri> tris;
  {  // Floor: one quad, two triangles.
    const auto& f = impl_->floor;
    Vec3 c = f.center_m;
    double hx = f.size_m[0] / 2, hy = f.size_m[1] / 2;
    Vec3 q[4] = {c + Vec3(-hx, -hy, 0), c + Vec3(hx, -hy, 0), c + Vec3(hx, hy, 0), c + Vec3(-hx, hy, 0)};
    for (int t = 0; t < 2; ++t) {
      Tri tri;
      tri.p[0] = camera_from_world * q[0];
      tri.p[1] = camera_from_world * q[1 + t];
      tri.p[2] = camera_from_world * q[2 + t];
      tri.normal_cam = camera_from_world.rotation * Vec3::UnitZ();
      tri.floor = true;
      tris.push_back(tri);
    }
  }
  for (size_t item = 0; item < items.size(); ++item) {
    const RenderItem& it = items[item];
    const Mesh& m = *it.mesh;
    const Rigid3 camera_from_mesh = camera_from_world * it.world_from_mesh;
    std::vector<Vec3> cam(m.vertices.size());
    for (size_t i = 0; i < cam.size(); ++i) cam[i] = camera_from_mesh * m.vertices[i];
    for (const auto& f : m.faces) {
      Tri tri;
      for (int j = 0; j < 3; ++j) tri.p[j] = cam[f[j]];
      Vec3 n = (tri.p[1] - tri.p[0]).cross(tri.p[2] - tri.p[0]);
      if (n.norm() < 1e-14) continue;
      tri.normal_cam = n.normalized();
      tri.item = static_cast<int>(item);
      tri.color = Vec3::Zero();
      for (int j = 0; j < 3; ++j)
        tri.color += Vec3(m.colors[f[j]][0], m.colors[f[j]][1], m.colors[f[j]][2]) / 3.0;
      tris.push_back(tri);
    }
  }

  const int w = k.width, h = k.height;
  KinectFrame out;
  out.width = w;
  out.height = h;
  Rng rng(noise_key);

  // ---- depth at pixel centres ----
  const bool pinhole = impl_->pinhole;
  const int pl = impl_->pad_l, pt = impl_->pad_t;
  const int W = w + pl + impl_->pad_r, H = h + pt + impl_->pad_b;  // padded canvas (not a pinhole)
  RasterOut r1;
  if (pinhole) Rasterise(tris, k.fx, k.fy, k.cx, k.cy, w, h, &r1);
  else Rasterise(tris, k.fx, k.fy, k.cx + pl, k.cy + pt, W, H, &r1);
  // Triangle seen along the ray through true-pinhole pixel q (not a pinhole: nearest canvas pixel).
  auto canvas_tri = [&](const RasterOut& r, const Eigen::Vector2d& q, int scale) -> int {
    const double cu = (q.x() + pl + 0.5) * scale - 0.5, cv_ = (q.y() + pt + 0.5) * scale - 0.5;
    const long iu = std::lround(cu), iv = std::lround(cv_);
    if (iu < 0 || iv < 0 || iu >= r.w || iv >= r.h) return -1;
    return r.tri[static_cast<size_t>(iv) * r.w + iu];
  };
  std::vector<double> z(static_cast<size_t>(w) * h, 0.0), theta(z.size(), 0.0);
  out.item.assign(z.size(), -1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      size_t i = static_cast<size_t>(y) * w + x;
      const int ti = pinhole ? r1.tri[i] : canvas_tri(r1, impl_->depth_src[i], 1);
      if (ti < 0) continue;
      const Tri& t = tris[ti];
      const double ru = pinhole ? x : impl_->depth_src[i].x(), rv = pinhole ? y : impl_->depth_src[i].y();
      Vec3 p = RayPoint(t, ru, rv, k.fx, k.fy, k.cx, k.cy);
      if (!(p.z() > 0)) continue;
      z[i] = p.z();
      out.item[i] = static_cast<int16_t>(t.item);
      theta[i] = std::acos(std::min(1.0, std::abs(t.normal_cam.dot(p.normalized()))));
    }
  out.true_depth_m.assign(z.begin(), z.end());
  out.depth_mm.assign(z.size(), 0);
  const double max_theta = k.max_incidence_deg * M_PI / 180.0;
  const double fb = k.ir_focal_px * k.baseline_m;
  // Depth noise is spatially correlated (the device matches 9x9 windows): unit
  // normals on a coarse grid, interpolated bilinearly and renormalised so every
  // pixel has unit variance. Drawn for every pixel, so the stream does not
  // depend on which pixels are dropped.
  const int cell = std::max(1, k.depth_noise_cell_px);
  const int gw = w / cell + 2, gh = h / cell + 2;
  std::vector<double> grid(static_cast<size_t>(gw) * gh);
  for (auto& g : grid) g = rng.Normal();
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      size_t i = static_cast<size_t>(y) * w + x;
      double fxg = (x + 0.5) / cell, fyg = (y + 0.5) / cell;
      int gx = static_cast<int>(fxg), gy = static_cast<int>(fyg);
      double ax = fxg - gx, ay = fyg - gy;
      double w00 = (1 - ax) * (1 - ay), w10 = ax * (1 - ay), w01 = (1 - ax) * ay, w11 = ax * ay;
      double g = (w00 * grid[gy * gw + gx] + w10 * grid[gy * gw + gx + 1] + w01 * grid[(gy + 1) * gw + gx] +
                  w11 * grid[(gy + 1) * gw + gx + 1]) /
                 std::sqrt(w00 * w00 + w10 * w10 + w01 * w01 + w11 * w11);
      double zi = z[i];
      if (zi <= 0 || zi < k.min_range_m || zi > k.max_range_m || theta[i] > max_theta) continue;
      bool edge = false;  // far side of a depth discontinuity (within 2 px): the projector's shadow
      for (int dy = -2; dy <= 2 && !edge; ++dy)
        for (int dx = -2; dx <= 2; ++dx) {
          int xx = x + dx, yy = y + dy;
          if (xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
          double zn = z[static_cast<size_t>(yy) * w + xx];
          if (zn <= 0 ? (std::abs(dx) <= 1 && std::abs(dy) <= 1) : (zi - zn > k.edge_jump_m)) {
            edge = true;
            break;
          }
        }
      if (edge) continue;
      double th = std::min(theta[i], 1.5);
      double sigma = k.sigma_a_m + k.sigma_b * (zi - k.sigma_z0_m) * (zi - k.sigma_z0_m) +
                     k.sigma_incidence / std::sqrt(zi) * th * th / ((M_PI / 2 - th) * (M_PI / 2 - th));
      // The device reports z / (1 + s): true z = reported z * (1 + s).
      double zn = (zi + sigma * g) / (1.0 + impl_->truth.depth_scale_error);
      double disparity = std::round(fb / zn * k.subpixel) / k.subpixel;
      if (disparity <= 0) continue;
      double mm = std::round(fb / disparity * 1000.0);
      if (mm < 1 || mm > 65535) continue;
      out.depth_mm[i] = static_cast<uint16_t>(mm);
    }

  // ---- colour, supersampled ----
  const int s = k.supersample;
  const double sfx = k.fx * s, sfy = k.fy * s, scx = (k.cx + 0.5) * s - 0.5, scy = (k.cy + 0.5) * s - 0.5;
  RasterOut rs_own;
  if (s > 1 && pinhole) Rasterise(tris, sfx, sfy, scx, scy, w * s, h * s, &rs_own);
  if (s > 1 && !pinhole) Rasterise(tris, sfx, sfy, (k.cx + pl + 0.5) * s - 0.5, (k.cy + pt + 0.5) * s - 0.5, W * s, H * s, &rs_own);
  const RasterOut& rs = s > 1 ? rs_own : r1;
  const Vec3 light_cam = (camera_from_world.rotation * k.light_dir.normalized()).normalized();
  std::vector<float> acc(static_cast<size_t>(w) * h * 3, 0.0f);
  const Vec3 background(60, 62, 66);
  for (int y = 0; y < h * s; ++y)
    for (int x = 0; x < w * s; ++x) {
      size_t si = static_cast<size_t>(y) * w * s + x;
      Vec3 c = background;
      int ti = -1;
      Eigen::Vector2d q;  // not a pinhole: true-pinhole pixel of the sample's ray
      if (pinhole) {
        ti = rs.tri[si];
      } else {
        q = impl_->PinholeOf((x + 0.5) / s - 0.5, (y + 0.5) / s - 0.5);
        ti = canvas_tri(rs, q, s);
      }
      if (ti >= 0) {
        const Tri& t = tris[ti];
        Vec3 p = pinhole ? RayPoint(t, x, y, sfx, sfy, scx, scy) : RayPoint(t, q.x(), q.y(), k.fx, k.fy, k.cx, k.cy);
        Vec3 n = t.normal_cam;
        if (n.dot(p) > 0) n = -n;  // two-sided: face the camera
        double lambert = std::max(0.0, n.dot(light_cam));
        double shade = k.ambient + (1.0 - k.ambient) * lambert;
        Vec3 base = t.floor ? impl_->FloorColor(world_from_camera * p) : t.color;
        c = base * shade;
      }
      size_t oi = (static_cast<size_t>(y / s) * w + x / s) * 3;
      acc[oi] += static_cast<float>(c.x());
      acc[oi + 1] += static_cast<float>(c.y());
      acc[oi + 2] += static_cast<float>(c.z());
    }
  const float inv = 1.0f / (s * s);
  for (auto& v : acc) v *= inv;
  // Separable Gaussian blur (optics), clamped borders.
  std::vector<float> kern = GaussianKernel(k.blur_sigma_px);
  const int kr = static_cast<int>(kern.size() / 2);
  std::vector<float> tmp(acc.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int ch = 0; ch < 3; ++ch) {
        float sum = 0;
        for (int j = -kr; j <= kr; ++j) sum += kern[j + kr] * acc[(static_cast<size_t>(y) * w + std::clamp(x + j, 0, w - 1)) * 3 + ch];
        tmp[(static_cast<size_t>(y) * w + x) * 3 + ch] = sum;
      }
  out.rgb.assign(acc.size(), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int ch = 0; ch < 3; ++ch) {
        float sum = 0;
        for (int j = -kr; j <= kr; ++j) sum += kern[j + kr] * tmp[(static_cast<size_t>(std::clamp(y + j, 0, h - 1)) * w + x) * 3 + ch];
        // Quantise the clean image first, then add integer noise: noise around a
        // value near x.5 would otherwise flip every pixel between two levels.
        double v = std::round(sum) + std::round(k.color_noise_sigma * rng.Normal());
        out.rgb[(static_cast<size_t>(y) * w + x) * 3 + ch] = static_cast<uint8_t>(std::clamp(std::round(v), 0.0, 255.0));
      }
  return out;
}

namespace {

void PngWrite(png_structp png, png_bytep data, png_size_t n) {
  static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<const char*>(data), n);
}
void PngFlush(png_structp) {}

// libpng directly (not cv::imencode) to choose the row filter: measured on
// rendered frames, noisy colour compresses best unfiltered (-35 % against
// adaptive filtering), smooth depth best with adaptive filtering.
Result<std::string> EncodePng(int w, int h, int channels, int bit_depth, const uint8_t* rows_be, int filter) {
  std::string out;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  if (!png) return Internal("png_create_write_struct failed");
  png_infop info = png_create_info_struct(png);
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return Internal("PNG encoding failed");
  }
  png_set_write_fn(png, &out, PngWrite, PngFlush);
  png_set_IHDR(png, info, w, h, bit_depth, channels == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 6);
  png_set_filter(png, PNG_FILTER_TYPE_BASE, filter);
  png_write_info(png, info);
  const size_t stride = static_cast<size_t>(w) * channels * (bit_depth / 8);
  for (int y = 0; y < h; ++y) png_write_row(png, const_cast<png_bytep>(rows_be + y * stride));
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  return out;
}

}  // namespace

Result<std::string> EncodeColorPng(const KinectFrame& f) {
  return EncodePng(f.width, f.height, 3, 8, f.rgb.data(), PNG_FILTER_NONE);
}

Result<std::string> EncodeDepthPng(const KinectFrame& f) {
  std::vector<uint8_t> be(f.depth_mm.size() * 2);  // PNG stores 16-bit samples big-endian
  for (size_t i = 0; i < f.depth_mm.size(); ++i) {
    be[2 * i] = static_cast<uint8_t>(f.depth_mm[i] >> 8);
    be[2 * i + 1] = static_cast<uint8_t>(f.depth_mm[i] & 0xff);
  }
  return EncodePng(f.width, f.height, 1, 16, be.data(), PNG_ALL_FILTERS);
}

}  // namespace closecap::synth
