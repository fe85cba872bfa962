#include "stages/template_alignment/colour_refinement.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "stages/scan_fusion/lens.h"

namespace closecap {

Status ColourRefinementOptions::Check() const {
  if (!(search_m >= 0 && search_deg >= 0)) return InvalidArgument("colour refinement: search_m and search_deg must be >= 0");
  if (!(coarse_step_m > 0 && coarse_step_deg > 0 && fine_step_m > 0 && fine_step_deg > 0))
    return InvalidArgument("colour refinement: grid steps must be > 0");
  if (!(fine_step_m <= coarse_step_m && fine_step_deg <= coarse_step_deg))
    return InvalidArgument("colour refinement: fine steps must not exceed the coarse ones");
  if (!(splat_radius_px > 0)) return InvalidArgument("colour refinement: splat_radius_px must be > 0");
  if (roi_margin_px < 1 || interior_erode_px < 0 || background_gap_px < 1)
    return InvalidArgument("colour refinement: roi_margin_px >= 1, interior_erode_px >= 0, background_gap_px >= 1");
  if (!(mask_radius_px >= 0)) return InvalidArgument("colour refinement: mask_radius_px must be >= 0");
  if (!(min_colour_separation >= 0 && min_relative_gain >= 0))
    return InvalidArgument("colour refinement: min_colour_separation and min_relative_gain must be >= 0");
  if (!(weight > 0 && weight <= 1)) return InvalidArgument("colour refinement: weight must be in (0, 1]");
  if (max_points < 10) return InvalidArgument("colour refinement: max_points must be >= 10");
  return Status::Ok();
}

namespace {

struct Region {
  int x0 = 0, y0 = 0, w = 0, h = 0;
  size_t Index(int x, int y) const { return static_cast<size_t>(y - y0) * w + (x - x0); }
  bool Inside(int x, int y) const { return x >= x0 && y >= y0 && x < x0 + w && y < y0 + h; }
};

// Anti-aliased disks: coverage max(0, min(1, r + 0.5 - d)) of each pixel centre at distance d.
void Splat(const std::vector<Eigen::Vector2d>& uv, const Region& roi, double radius, int close_px,
           std::vector<float>* cover);
void SplatOnly(const std::vector<Eigen::Vector2d>& uv, const Region& roi, double radius, std::vector<float>* cover) {
  std::fill(cover->begin(), cover->end(), 0.0f);
  const int reach = static_cast<int>(std::ceil(radius + 0.5));
  for (const auto& p : uv) {
    const int cx = static_cast<int>(std::lround(p.x())), cy = static_cast<int>(std::lround(p.y()));
    for (int y = cy - reach; y <= cy + reach; ++y)
      for (int x = cx - reach; x <= cx + reach; ++x) {
        if (!roi.Inside(x, y)) continue;
        const double d = std::hypot(x - p.x(), y - p.y());
        const float c = static_cast<float>(std::clamp(radius + 0.5 - d, 0.0, 1.0));
        float& dst = (*cover)[roi.Index(x, y)];
        dst = std::max(dst, c);
      }
  }
}

// Splats, then fills: the pixels at least half covered are closed (close_px) and eroded by one pixel, and
// those count as fully covered; the boundary keeps its anti-aliased ramp. A larger splat would fill the
// gaps between projected points too, but grow the silhouette and flatten the cost across a thin object.
void Splat(const std::vector<Eigen::Vector2d>& uv, const Region& roi, double radius, int close_px,
           std::vector<float>* cover) {
  SplatOnly(uv, roi, radius, cover);
  if (close_px <= 0) return;
  cv::Mat c(roi.h, roi.w, CV_32F, cover->data());
  cv::Mat half = c >= 0.5f, closed, inner;
  const cv::Mat k = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * close_px + 1, 2 * close_px + 1));
  cv::morphologyEx(half, closed, cv::MORPH_CLOSE, k, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::erode(closed, inner, cv::Mat(), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  c.setTo(1.0f, inner);
  cv::Mat holes = closed & ~half;
  cv::max(c, 0.5f, half);  // reuse: c or at least 0.5 ...
  half.copyTo(c, holes);   // ... in the boundary's holes
}

}  // namespace

Result<ColourRefinement> RefineRestingPoseWithColour(const PointCloudData& template_cloud, const std::vector<int>& visible,
                                                     const Rigid3& world_from_object, const Rigid3& world_from_camera,
                                                     const world::CameraIntrinsics& intrinsics, const RgbImageView& image,
                                                     const std::vector<Eigen::Vector3f>& removed_points,
                                                     const ColourRefinementOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  if (image.width <= 0 || image.height <= 0 || !image.rgb) return InvalidArgument("colour refinement: empty image");
  if (intrinsics.width != image.width || intrinsics.height != image.height || !(intrinsics.fx > 0 && intrinsics.fy > 0))
    return InvalidArgument("colour refinement: intrinsics (" + std::to_string(intrinsics.width) + "x" +
                           std::to_string(intrinsics.height) + ") do not match the image (" +
                           std::to_string(image.width) + "x" + std::to_string(image.height) + ")");
  ColourRefinement out;
  out.world_from_object = world_from_object;

  // Visible points in the world at the ICP pose, evenly subsampled.
  std::vector<Vec3> pw;
  const size_t stride = std::max<size_t>(1, (visible.size() + options.max_points - 1) / options.max_points);
  for (size_t k = 0; k < visible.size(); k += stride) {
    const int i = visible[k];
    if (i < 0 || static_cast<size_t>(i) >= template_cloud.points.size())
      return InvalidArgument("colour refinement: visible index " + std::to_string(i) + " outside the template");
    pw.push_back(world_from_object * template_cloud.points[i].position.cast<double>());
  }
  out.points = static_cast<int>(pw.size());
  if (pw.size() < 10) {
    out.reason = "fewer than 10 visible template points";
    return out;
  }
  Vec3 centre = Vec3::Zero();
  for (const auto& p : pw) centre += p;
  centre /= static_cast<double>(pw.size());
  double radius = 0;
  for (const auto& p : pw) radius = std::max(radius, std::hypot(p.x() - centre.x(), p.y() - centre.y()));

  const Rigid3 camera_from_world = world_from_camera.Inverse();
  auto project = [&](const Vec3& p, Eigen::Vector2d* uv) {
    const Vec3 c = camera_from_world * p;
    if (c.z() <= 0.05) return false;
    // With the lens distortion of the intrinsics (none: the pinhole expression, bit for bit).
    *uv = lens::HasDistortion(intrinsics.distortion)
              ? lens::ProjectPoint(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy, intrinsics.distortion,
                                   c.x(), c.y(), c.z())
              : Eigen::Vector2d(intrinsics.fx * c.x() / c.z() + intrinsics.cx, intrinsics.fy * c.y() / c.z() + intrinsics.cy);
    return true;
  };
  auto moved = [&](double yaw, double dx, double dy, std::vector<Eigen::Vector2d>* uv) {
    uv->clear();
    const double c = std::cos(yaw), s = std::sin(yaw);
    for (const auto& p : pw) {
      const double x = p.x() - centre.x(), y = p.y() - centre.y();
      const Vec3 q(centre.x() + c * x - s * y + dx, centre.y() + s * x + c * y + dy, p.z());
      Eigen::Vector2d t;
      if (project(q, &t)) uv->push_back(t);
    }
  };

  // Region: the silhouette's box at the ICP pose, grown by the margin and the search's reach in pixels.
  std::vector<Eigen::Vector2d> uv;
  moved(0, 0, 0, &uv);
  if (uv.size() < 10) {
    out.reason = "template not in front of the camera";
    return out;
  }
  double umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300, zmin = 1e300;
  for (const auto& p : uv) umin = std::min(umin, p.x()), umax = std::max(umax, p.x()), vmin = std::min(vmin, p.y()),
                           vmax = std::max(vmax, p.y());
  for (const auto& p : pw) zmin = std::min(zmin, (camera_from_world * p).z());
  const double yaw_range = options.refine_yaw ? options.search_deg * M_PI / 180.0 : 0.0;
  const double reach_px = (options.search_m + radius * yaw_range) * std::max(intrinsics.fx, intrinsics.fy) / zmin;
  const int grow = options.roi_margin_px + static_cast<int>(std::ceil(reach_px));
  Region roi;
  roi.x0 = std::max(0, static_cast<int>(std::floor(umin)) - grow);
  roi.y0 = std::max(0, static_cast<int>(std::floor(vmin)) - grow);
  const int x1 = std::min(image.width - 1, static_cast<int>(std::ceil(umax)) + grow);
  const int y1 = std::min(image.height - 1, static_cast<int>(std::ceil(vmax)) + grow);
  if (x1 < roi.x0 || y1 < roi.y0) {
    out.reason = "template projects outside the image";
    return out;
  }
  roi.w = x1 - roi.x0 + 1;
  roi.h = y1 - roi.y0 + 1;
  const size_t npix = static_cast<size_t>(roi.w) * roi.h;

  // Masked pixels: near a removed scene point (a hand) that is not behind the template there: a hand
  // seen beside or in front of the object is neither object nor background; a removed point under the
  // template's own pixels and no nearer than it (the hand's capsule swallowing the object's surface, or a
  // hand hovering above it in 3-D but not in front in the image) hides nothing.
  std::vector<uint8_t> masked(npix, 0);
  {
    std::vector<float> template_depth(npix, std::numeric_limits<float>::max());
    const int reach = static_cast<int>(std::ceil(options.splat_radius_px + 0.5));
    for (const auto& p : pw) {
      const Vec3 c = camera_from_world * p;
      if (c.z() <= 0.05) continue;
      Eigen::Vector2d uvp;
      if (!project(p, &uvp)) continue;
      const int u = static_cast<int>(std::lround(uvp.x()));
      const int v = static_cast<int>(std::lround(uvp.y()));
      for (int y = v - reach; y <= v + reach; ++y)
        for (int x = u - reach; x <= u + reach; ++x)
          if (roi.Inside(x, y)) {
            float& d = template_depth[roi.Index(x, y)];
            d = std::min(d, static_cast<float>(c.z()));
          }
    }
    const int r = static_cast<int>(std::ceil(options.mask_radius_px));
    for (const auto& p : removed_points) {
      Eigen::Vector2d t;
      if (!project(p.cast<double>(), &t)) continue;
      const int pu = static_cast<int>(std::lround(t.x())), pv = static_cast<int>(std::lround(t.y()));
      if (roi.Inside(pu, pv) &&
          (camera_from_world * p.cast<double>()).z() > template_depth[roi.Index(pu, pv)] - options.occluder_margin_m)
        continue;
      const int cx = static_cast<int>(std::lround(t.x())), cy = static_cast<int>(std::lround(t.y()));
      for (int y = cy - r; y <= cy + r; ++y)
        for (int x = cx - r; x <= cx + r; ++x)
          if (roi.Inside(x, y) && std::hypot(x - t.x(), y - t.y()) <= options.mask_radius_px)
            masked[roi.Index(x, y)] = 1;
    }
  }

  // Colour samples at the ICP pose.
  std::vector<float> cover(npix), cover0(npix);
  Splat(uv, roi, options.splat_radius_px, options.close_px, &cover0);
  auto colour_at = [&](int x, int y) -> Eigen::Vector3f {
    const uint8_t* c = image.rgb + (static_cast<size_t>(y) * image.width + x) * 3;
    return Eigen::Vector3f(c[0], c[1], c[2]) / 255.0f;
  };
  std::vector<Eigen::Vector3f> obj, bg;
  const int e = options.interior_erode_px, g = options.background_gap_px;
  for (int y = roi.y0; y < roi.y0 + roi.h; ++y)
    for (int x = roi.x0; x < roi.x0 + roi.w; ++x) {
      if (masked[roi.Index(x, y)]) continue;
      bool all_in = cover0[roi.Index(x, y)] >= 0.999f, any_near = false;
      const int k = std::max(e, g);
      for (int yy = y - k; yy <= y + k && (all_in || !any_near); ++yy)
        for (int xx = x - k; xx <= x + k; ++xx) {
          const bool inside = roi.Inside(xx, yy);
          const float c = inside ? cover0[roi.Index(xx, yy)] : 0.0f;
          if (std::abs(xx - x) <= e && std::abs(yy - y) <= e && c < 0.5f) all_in = false;
          if (c > 0.0f) any_near = true;
        }
      if (all_in) obj.push_back(colour_at(x, y));
      else if (!any_near) bg.push_back(colour_at(x, y));
    }
  out.object_samples = static_cast<int>(obj.size());
  out.background_samples = static_cast<int>(bg.size());
  if (obj.size() < 5 || bg.size() < 20) {
    out.reason = "too few object or background colour samples";
    return out;
  }
  auto thin = [](std::vector<Eigen::Vector3f>* v, size_t n) {
    if (v->size() <= n) return;
    std::vector<Eigen::Vector3f> t;
    const double step = static_cast<double>(v->size()) / n;
    for (size_t i = 0; i < n; ++i) t.push_back((*v)[static_cast<size_t>(i * step)]);
    *v = std::move(t);
  };
  thin(&obj, 256);
  thin(&bg, 512);
  auto nearest = [](const std::vector<Eigen::Vector3f>& s, const Eigen::Vector3f& c) {
    float best = std::numeric_limits<float>::max();
    for (const auto& q : s) best = std::min(best, (q - c).squaredNorm());
    return std::sqrt(best);
  };
  auto nearest_index = [](const std::vector<Eigen::Vector3f>& s, const Eigen::Vector3f& c) {
    float best = std::numeric_limits<float>::max();
    size_t bi = 0;
    for (size_t k = 0; k < s.size(); ++k) {
      const float d = (s[k] - c).squaredNorm();
      if (d < best) best = d, bi = k;
    }
    return bi;
  };
  {
    std::vector<float> sep;
    for (const auto& c : obj) sep.push_back(nearest(bg, c));
    std::nth_element(sep.begin(), sep.begin() + sep.size() / 2, sep.end());
    out.colour_separation = sep[sep.size() / 2];
  }
  if (out.colour_separation < options.min_colour_separation) {
    out.reason = "object colour not distinct from its surroundings";
    return out;
  }
  // Object probability per pixel.
  std::vector<float> prob(npix, 0.0f);
  int scored = 0;
  for (int y = roi.y0; y < roi.y0 + roi.h; ++y)
    for (int x = roi.x0; x < roi.x0 + roi.w; ++x) {
      const size_t i = roi.Index(x, y);
      if (masked[i]) continue;
      const Eigen::Vector3f c = colour_at(x, y);
      if (options.alpha_matting) {
        // Edge pixels mix the object's and the background's colours (blur, partial cover): the object
        // fraction is c's position on the segment between the nearest background and object samples.
        const Eigen::Vector3f& o = obj[nearest_index(obj, c)];
        const Eigen::Vector3f& b = bg[nearest_index(bg, c)];
        const float l2 = (o - b).squaredNorm();
        prob[i] = l2 > 1e-8f ? std::clamp((c - b).dot(o - b) / l2, 0.0f, 1.0f) : 0.5f;
      } else {
        const float d_o = nearest(obj, c), d_b = nearest(bg, c);
        prob[i] = d_b / (d_o + d_b + 1e-6f);
      }
      ++scored;
    }
  out.region_pixels = scored;

  auto cost = [&](double yaw, double dx, double dy) {
    moved(yaw, dx, dy, &uv);
    Splat(uv, roi, options.splat_radius_px, options.close_px, &cover);
    double s = 0;
    for (size_t i = 0; i < npix; ++i)
      if (!masked[i]) {
        const double d = cover[i] - prob[i];
        s += d * d;
      }
    return s;
  };
  out.cost_before = cost(0, 0, 0);

  // Coarse grid, then a fine one around its best; strict < keeps the first pose of a tie.
  const double deg = M_PI / 180.0;
  struct Best {
    double c, yaw, dx, dy;
  } best{out.cost_before, 0, 0, 0};
  const int ky = options.refine_yaw ? static_cast<int>(std::floor(options.search_deg / options.coarse_step_deg + 1e-9)) : 0;
  const int ks = static_cast<int>(std::floor(options.search_m / options.coarse_step_m + 1e-9));
  // Shift axes: world x, y; or (lateral_only) the floor direction across the viewing ray and none along it.
  Vec3 ax(1, 0, 0), ay(0, 1, 0);
  const int ks2 = options.lateral_only ? 0 : ks;
  if (options.lateral_only) {
    const Vec3 ray = centre - world_from_camera.translation;
    const double n = std::hypot(ray.x(), ray.y());
    if (n < 1e-6) {
      out.reason = "camera straight above the object";
      return out;
    }
    ax = Vec3(-ray.y() / n, ray.x() / n, 0);
    ay = Vec3::Zero();
  }
  for (int a = -ky; a <= ky; ++a)
    for (int i = -ks; i <= ks; ++i)
      for (int j = -ks2; j <= ks2; ++j) {
        const double yaw = a * options.coarse_step_deg * deg;
        const Vec3 d = i * options.coarse_step_m * ax + j * options.coarse_step_m * ay;
        const double dx = d.x(), dy = d.y();
        const double c = cost(yaw, dx, dy);
        if (c < best.c) best = {c, yaw, dx, dy};
      }
  const Best coarse = best;
  const int fy = options.refine_yaw ? static_cast<int>(std::lround(options.coarse_step_deg / options.fine_step_deg)) : 0;
  const int fs = static_cast<int>(std::lround(options.coarse_step_m / options.fine_step_m));
  const int fs2 = options.lateral_only ? 0 : fs;
  const double ci = coarse.dx * ax.x() + coarse.dy * ax.y(), cj = coarse.dx * ay.x() + coarse.dy * ay.y();
  for (int a = -fy; a <= fy; ++a)
    for (int i = -fs; i <= fs; ++i)
      for (int j = -fs2; j <= fs2; ++j) {
        const double yaw = coarse.yaw + a * options.fine_step_deg * deg;
        const double si = ci + i * options.fine_step_m, sj = cj + j * options.fine_step_m;
        if (std::abs(yaw) > options.search_deg * deg + 1e-12 || std::abs(si) > options.search_m + 1e-12 ||
            std::abs(sj) > options.search_m + 1e-12)
          continue;
        const Vec3 d = si * ax + sj * ay;
        const double dx = d.x(), dy = d.y();
        const double c = cost(yaw, dx, dy);
        if (c < best.c) best = {c, yaw, dx, dy};
      }
  out.cost_after = best.c;
  out.yaw_deg = best.yaw / deg;
  out.shift_x_m = best.dx;
  out.shift_y_m = best.dy;
  out.shift_m = std::hypot(best.dx, best.dy);
  const double lim = 1e-9;
  if ((options.refine_yaw && options.search_deg > 0 && std::abs(best.yaw) >= options.search_deg * deg - lim) ||
      (options.search_m > 0 && (std::abs(best.dx * ax.x() + best.dy * ax.y()) >= options.search_m - lim ||
                                (!options.lateral_only && std::abs(best.dx * ay.x() + best.dy * ay.y()) >= options.search_m - lim)))) {
    out.reason = "best pose at the search limit";
    return out;
  }
  if (!(best.c < out.cost_before * (1.0 - options.min_relative_gain))) {
    out.reason = "cost gain below min_relative_gain";
    return out;
  }
  // world_from_object' = [Rz(yaw) about the centre, then the shift] * world_from_object.
  const double w = options.weight;
  const Quat rz(Eigen::AngleAxisd(w * best.yaw, Vec3::UnitZ()));
  const Vec3 c2(centre.x(), centre.y(), 0.0);
  const Rigid3 delta(rz, c2 + w * Vec3(best.dx, best.dy, 0.0) - (rz * c2));
  out.world_from_object = delta * world_from_object;
  out.applied = true;
  out.reason = "applied";
  return out;
}

}  // namespace closecap
