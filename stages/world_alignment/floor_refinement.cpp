#include "stages/world_alignment/floor_refinement.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/calib3d.hpp>
#include <set>

namespace closecap::world {

Status FloorRefinementOptions::Check() const {
  if (!(band_m > 0)) return InvalidArgument("floor refinement: band_m must be > 0");
  if (!std::isfinite(region_margin_m)) return InvalidArgument("floor refinement: region_margin_m must be finite");
  if (!region_points_world.empty() && !(region_radius_m > 0))
    return InvalidArgument("floor refinement: region_radius_m must be > 0 when region_points_world is set");
  if (!(min_depth_m > 0) || !(max_depth_m > min_depth_m))
    return InvalidArgument("floor refinement: need 0 < min_depth_m < max_depth_m");
  if (!(depth_edge_ratio > 0)) return InvalidArgument("floor refinement: depth_edge_ratio must be > 0");
  if (!(trim_sigmas >= 1)) return InvalidArgument("floor refinement: trim_sigmas must be >= 1");
  if (trim_iterations < 0) return InvalidArgument("floor refinement: trim_iterations must be >= 0");
  if (min_floor_points < 10) return InvalidArgument("floor refinement: min_floor_points must be >= 10");
  if (!(min_spread_m >= 0)) return InvalidArgument("floor refinement: min_spread_m must be >= 0");
  if (!(min_offset_sigma_m > 0) || !(min_tilt_sigma_rad > 0))
    return InvalidArgument("floor refinement: min_offset_sigma_m and min_tilt_sigma_rad must be > 0");
  if (!(min_corner_sigma_px > 0)) return InvalidArgument("floor refinement: min_corner_sigma_px must be > 0");
  if (!(max_pnp_floor_height_m > 0) || max_pnp_floor_height_m > band_m)
    return InvalidArgument("floor refinement: max_pnp_floor_height_m must be in (0, band_m]");
  if (!(marker_outlier_px > 0)) return InvalidArgument("floor refinement: marker_outlier_px must be > 0");
  if (!(marker_outlier_ratio >= 1)) return InvalidArgument("floor refinement: marker_outlier_ratio must be >= 1");
  if (min_markers_kept < 1) return InvalidArgument("floor refinement: min_markers_kept must be >= 1");
  if (passes < 1) return InvalidArgument("floor refinement: passes must be >= 1");
  if (!(max_correction_m > 0) || !(max_correction_rad > 0) || !(max_corner_rms_increase_px > 0))
    return InvalidArgument(
        "floor refinement: max_correction_m, max_correction_rad, max_corner_rms_increase_px must be > 0");
  return Status::Ok();
}

namespace {

// world_from_camera = (R0 exp(omega), t0 + dt): the parameters are a local perturbation of the PnP pose.
struct CornerCost {
  CornerCost(const Mat3& r0, const Vec3& world_minus_t0, const Eigen::Vector2d& pixel, const CameraIntrinsics& k,
             double sigma)
      : m(r0.transpose()),
        b(r0.transpose() * world_minus_t0),
        obs(pixel),
        fx(k.fx),
        fy(k.fy),
        cx(k.cx),
        cy(k.cy),
        inv_sigma(1.0 / sigma) {}
  template <typename T>
  bool operator()(const T* omega, const T* dt, T* residual) const {
    T y[3];
    for (int i = 0; i < 3; ++i) y[i] = T(b[i]) - (T(m(i, 0)) * dt[0] + T(m(i, 1)) * dt[1] + T(m(i, 2)) * dt[2]);
    const T minus_omega[3] = {-omega[0], -omega[1], -omega[2]};
    T pc[3];
    ceres::AngleAxisRotatePoint(minus_omega, y, pc);
    residual[0] = (T(fx) * pc[0] / pc[2] + T(cx) - T(obs.x())) * T(inv_sigma);
    residual[1] = (T(fy) * pc[1] / pc[2] + T(cy) - T(obs.y())) * T(inv_sigma);
    return true;
  }
  Mat3 m;
  Vec3 b;
  Eigen::Vector2d obs;
  double fx, fy, cx, cy, inv_sigma;
};

// The fitted floor (camera frame: centroid c, principal in-plane axes u1, u2) must be world z = 0:
// the centroid's world height and the predicted normal R^T e_z along u1, u2 are residuals.
struct FloorCost {
  FloorCost(const Mat3& r0, const Vec3& t0, const Vec3& c, const Vec3& u1, const Vec3& u2, double sigma_h,
            double sigma_t1, double sigma_t2)
      : r0z(r0.row(2).transpose()),
        t0z(t0.z()),
        nz(r0.transpose() * Vec3::UnitZ()),
        c(c),
        u1(u1),
        u2(u2),
        inv_h(1.0 / sigma_h),
        inv_t1(1.0 / sigma_t1),
        inv_t2(1.0 / sigma_t2) {}
  template <typename T>
  bool operator()(const T* omega, const T* dt, T* residual) const {
    const T cc[3] = {T(c.x()), T(c.y()), T(c.z())};
    T q[3];
    ceres::AngleAxisRotatePoint(omega, cc, q);
    const T h = T(r0z.x()) * q[0] + T(r0z.y()) * q[1] + T(r0z.z()) * q[2] + T(t0z) + dt[2];
    const T minus_omega[3] = {-omega[0], -omega[1], -omega[2]};
    const T n0[3] = {T(nz.x()), T(nz.y()), T(nz.z())};
    T n[3];
    ceres::AngleAxisRotatePoint(minus_omega, n0, n);
    residual[0] = h * T(inv_h);
    residual[1] = (T(u1.x()) * n[0] + T(u1.y()) * n[1] + T(u1.z()) * n[2]) * T(inv_t1);
    residual[2] = (T(u2.x()) * n[0] + T(u2.y()) * n[1] + T(u2.z()) * n[2]) * T(inv_t2);
    return true;
  }
  Vec3 r0z;
  double t0z;
  Vec3 nz, c, u1, u2;
  double inv_h, inv_t1, inv_t2;
};

struct PlaneFit {
  Vec3 centroid = Vec3::Zero(), normal = Vec3::UnitZ(), u1 = Vec3::UnitX(), u2 = Vec3::UnitY();
  double spread1 = 0, spread2 = 0;  // RMS extent along u1 (the longer axis) and u2, metres
  double rms = 0;
  int points = 0;
};

PlaneFit FitPlane(const std::vector<Vec3>& pts) {
  PlaneFit f;
  f.points = static_cast<int>(pts.size());
  if (pts.size() < 3) return f;
  Vec3 c = Vec3::Zero();
  for (const Vec3& p : pts) c += p;
  c /= static_cast<double>(pts.size());
  Mat3 cov = Mat3::Zero();
  for (const Vec3& p : pts) cov += (p - c) * (p - c).transpose();
  cov /= static_cast<double>(pts.size());
  Eigen::SelfAdjointEigenSolver<Mat3> es(cov);  // ascending eigenvalues
  f.centroid = c;
  f.normal = es.eigenvectors().col(0);
  f.u2 = es.eigenvectors().col(1);
  f.u1 = es.eigenvectors().col(2);
  f.rms = std::sqrt(std::max(0.0, es.eigenvalues()(0)));
  f.spread2 = std::sqrt(std::max(0.0, es.eigenvalues()(1)));
  f.spread1 = std::sqrt(std::max(0.0, es.eigenvalues()(2)));
  return f;
}

// PCA plane, then refits on the points within trim_sigmas robust sigmas (1.4826 MAD).
PlaneFit RobustPlane(std::vector<Vec3> pts, const FloorRefinementOptions& o) {
  PlaneFit f = FitPlane(pts);
  std::vector<double> abs_r;
  for (int it = 0; it < o.trim_iterations && pts.size() >= 3; ++it) {
    abs_r.resize(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) abs_r[i] = std::abs(f.normal.dot(pts[i] - f.centroid));
    std::vector<double> sorted = abs_r;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double mad = sorted[sorted.size() / 2];
    // Floor the threshold at 0.2 mm: exactly planar synthetic data has MAD ~ 0.
    const double thr = std::max(o.trim_sigmas * 1.4826 * mad, 2e-4);
    std::vector<Vec3> kept;
    kept.reserve(pts.size());
    for (size_t i = 0; i < pts.size(); ++i)
      if (abs_r[i] <= thr) kept.push_back(pts[i]);
    if (kept.size() == pts.size() || kept.size() < 3) break;
    pts.swap(kept);
    f = FitPlane(pts);
  }
  return f;
}

double AngleFromUp(const Rigid3& world_from_camera, const Vec3& normal_camera) {
  const double d = std::abs((world_from_camera.rotation * normal_camera).normalized().z());
  return std::acos(std::min(1.0, d));
}

}  // namespace

Result<FloorRefinement> RefineCameraPoseWithFloor(const CameraPose& pnp, const std::vector<MarkerDetection>& detections,
                                                  const MarkerLayout& layout, const CameraIntrinsics& intrinsics,
                                                  const std::vector<float>& depth_m, int width, int height,
                                                  const FloorRefinementOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  CLOSECAP_RETURN_IF_ERROR(intrinsics.Check());
  CLOSECAP_RETURN_IF_ERROR(layout.Check());
  if (width != intrinsics.width || height != intrinsics.height)
    return InvalidArgument("floor refinement: depth is " + std::to_string(width) + "x" + std::to_string(height) +
                           " but the intrinsics are for " + std::to_string(intrinsics.width) + "x" +
                           std::to_string(intrinsics.height));
  if (depth_m.size() != static_cast<size_t>(width) * height)
    return InvalidArgument("floor refinement: depth has " + std::to_string(depth_m.size()) + " values, expected " +
                           std::to_string(static_cast<size_t>(width) * height));

  FloorRefinement out;
  out.pose = pnp;
  out.corner_rms_px_pnp = pnp.rms_px;
  auto fallback = [&](const std::string& why) -> Result<FloorRefinement> {
    out.pose = pnp;
    out.refined = false;
    out.fallback_reason = why;
    out.correction_mm = out.correction_deg = 0;
    out.floor_height_m = out.pnp_floor_height_m;
    out.floor_tilt_rad = out.pnp_floor_tilt_rad;
    return out;
  };

  // --- the corners EstimateCameraPose used, undistorted to pinhole pixels ---
  const std::set<int> used(pnp.marker_ids.begin(), pnp.marker_ids.end());
  std::vector<Vec3> corner_world;
  std::vector<cv::Point2d> corner_raw;
  std::vector<int> corner_marker;  // index into marker_ids
  std::vector<int> marker_ids;
  for (const auto& d : detections) {
    if (!used.count(d.id)) continue;
    auto it = layout.corners_world.find(d.id);
    if (it == layout.corners_world.end()) continue;
    marker_ids.push_back(d.id);
    for (int k = 0; k < 4; ++k) {
      corner_marker.push_back(static_cast<int>(marker_ids.size()) - 1);
      corner_world.push_back(it->second[k]);
      corner_raw.emplace_back(d.corners[k].x(), d.corners[k].y());
    }
  }
  if (corner_world.size() < 8)
    return InvalidArgument("floor refinement: the detections hold " + std::to_string(corner_world.size() / 4) +
                           " of the PnP pose's markers; pass the detections the pose came from");
  const cv::Mat K =
      (cv::Mat_<double>(3, 3) << intrinsics.fx, 0, intrinsics.cx, 0, intrinsics.fy, intrinsics.cy, 0, 0, 1);
  cv::Mat dist = cv::Mat::zeros(1, 5, CV_64F);
  if (!intrinsics.distortion.empty()) {
    dist = cv::Mat(1, static_cast<int>(intrinsics.distortion.size()), CV_64F);
    for (size_t i = 0; i < intrinsics.distortion.size(); ++i)
      dist.at<double>(0, static_cast<int>(i)) = intrinsics.distortion[i];
  }
  std::vector<Eigen::Vector2d> corner_px(corner_raw.size());
  {
    std::vector<cv::Point2d> und = corner_raw;
    if (!intrinsics.distortion.empty()) cv::undistortPoints(corner_raw, und, K, dist, cv::noArray(), K);
    for (size_t i = 0; i < und.size(); ++i) corner_px[i] = Eigen::Vector2d(und[i].x, und[i].y);
  }
  std::vector<bool> kept(marker_ids.size(), true);
  // Reprojection error of marker m's corners under a pose (with distortion, as EstimateCameraPose), pixels.
  auto sq_error = [&](const Rigid3& world_from_camera, size_t i) {
    Eigen::Vector2d p;
    if (!ProjectPoint(intrinsics, world_from_camera, corner_world[i], &p)) return 1e18;
    return (p - Eigen::Vector2d(corner_raw[i].x, corner_raw[i].y)).squaredNorm();
  };
  auto marker_rms = [&](const Rigid3& world_from_camera, int m) {
    double sum = 0;
    int n = 0;
    for (size_t i = 0; i < corner_world.size(); ++i)
      if (corner_marker[i] == m) sum += sq_error(world_from_camera, i), ++n;
    return std::sqrt(sum / std::max(1, n));
  };
  // Corner noise per image coordinate: RMS of the kept corners under a pose, floored; degrees of
  // freedom: 2 per corner + 3 floor residuals - 6 pose parameters.
  auto sigma_of = [&](const Rigid3& world_from_camera) {
    double sum = 0;
    int n = 0;
    for (size_t i = 0; i < corner_world.size(); ++i)
      if (kept[corner_marker[i]]) sum += sq_error(world_from_camera, i), ++n;
    const double n2 = 2.0 * n;
    return std::max(options.min_corner_sigma_px, std::sqrt(sum / std::max(1.0, n2 - 3.0)));
  };

  // --- pixel rays (undistorted), once ---
  std::vector<Eigen::Vector2d> ray(static_cast<size_t>(width) * height);
  if (intrinsics.distortion.empty()) {
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x)
        ray[static_cast<size_t>(y) * width + x] =
            Eigen::Vector2d((x - intrinsics.cx) / intrinsics.fx, (y - intrinsics.cy) / intrinsics.fy);
  } else {
    std::vector<cv::Point2d> px(ray.size()), und;
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) px[static_cast<size_t>(y) * width + x] = cv::Point2d(x, y);
    cv::undistortPoints(px, und, K, dist);
    for (size_t i = 0; i < und.size(); ++i) ray[i] = Eigen::Vector2d(und[i].x, und[i].y);
  }

  // --- region: the markers' circle in x/y ---
  Eigen::Vector2d region_centre = Eigen::Vector2d::Zero();
  double region_radius = 0;
  {
    int n = 0;
    for (const auto& [id, c] : layout.corners_world)
      for (const Vec3& p : c) region_centre += p.head<2>(), ++n;
    region_centre /= n;
    for (const auto& [id, c] : layout.corners_world)
      for (const Vec3& p : c) region_radius = std::max(region_radius, (p.head<2>() - region_centre).norm());
    region_radius += options.region_margin_m;
  }

  auto select_floor = [&](const Rigid3& world_from_camera) {
    std::vector<Vec3> pts;
    const Mat3 r = world_from_camera.rotation.toRotationMatrix();
    const Vec3& t = world_from_camera.translation;
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const size_t i = static_cast<size_t>(y) * width + x;
        const float z = depth_m[i];
        if (!(z >= options.min_depth_m && z <= options.max_depth_m)) continue;
        bool edge = false;
        static const int kNeighbours[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
        for (const auto& nb : kNeighbours) {
          const int xx = x + nb[0], yy = y + nb[1];
          if (xx < 0 || yy < 0 || xx >= width || yy >= height) continue;
          const float zn = depth_m[static_cast<size_t>(yy) * width + xx];
          if (!(zn > 0) || std::abs(zn - z) > options.depth_edge_ratio * z) edge = true;  // holes border edges too
        }
        if (edge) continue;
        const Vec3 pc(ray[i].x() * z, ray[i].y() * z, z);
        const Vec3 pw = r * pc + t;
        if (std::abs(pw.z()) > options.band_m) continue;
        if (options.region_margin_m >= 0 && (pw.head<2>() - region_centre).norm() > region_radius) continue;
        if (!options.region_points_world.empty()) {
          bool near = false;
          for (const Vec3& q : options.region_points_world)
            if ((pw.head<2>() - q.head<2>()).norm() <= options.region_radius_m) {
              near = true;
              break;
            }
          if (!near) continue;
        }
        pts.push_back(pc);
      }
    return pts;
  };

  // RMS and max corner error over the kept markers.
  auto corner_rms = [&](const Rigid3& world_from_camera, double* max_px) {
    double sum = 0, mx = 0;
    int n = 0;
    for (size_t i = 0; i < corner_world.size(); ++i) {
      if (!kept[corner_marker[i]]) continue;
      const double e2 = sq_error(world_from_camera, i);
      sum += e2;
      mx = std::max(mx, std::sqrt(e2));
      ++n;
    }
    if (max_px) *max_px = mx;
    return std::sqrt(sum / std::max(1, n));
  };
  out.corner_rms_px_pnp = corner_rms(pnp.world_from_camera, nullptr);

  Rigid3 current = pnp.world_from_camera;
  char buf[256];
  for (int pass = 0; pass < options.passes; ++pass) {
    const std::vector<Vec3> candidates = select_floor(current);
    out.floor_candidates = static_cast<int>(candidates.size());
    if (static_cast<int>(candidates.size()) < options.min_floor_points) {
      std::snprintf(buf, sizeof(buf), "%zu depth pixels within %.0f mm of the floor in the markers' region, need %d",
                    candidates.size(), options.band_m * 1e3, options.min_floor_points);
      return fallback(buf);
    }
    const PlaneFit plane = RobustPlane(candidates, options);
    out.floor_points = plane.points;
    out.plane_rms_m = plane.rms;
    out.floor_spread_m = plane.spread2;
    if (pass == 0) {
      out.pnp_floor_height_m = (pnp.world_from_camera * plane.centroid).z();
      out.pnp_floor_tilt_rad = AngleFromUp(pnp.world_from_camera, plane.normal);
    }
    if (pass == 0 && std::abs(out.pnp_floor_height_m) > options.max_pnp_floor_height_m) {
      std::snprintf(buf, sizeof(buf),
                    "the floor seen in depth lies %.1f mm from z = 0 under the PnP pose (limit %.1f mm): floor and "
                    "markers disagree",
                    out.pnp_floor_height_m * 1e3, options.max_pnp_floor_height_m * 1e3);
      return fallback(buf);
    }
    if (plane.points < options.min_floor_points) {
      std::snprintf(buf, sizeof(buf), "%d floor points after trimming (of %zu candidates), need %d", plane.points,
                    candidates.size(), options.min_floor_points);
      return fallback(buf);
    }
    if (plane.spread2 < options.min_spread_m) {
      std::snprintf(buf, sizeof(buf), "floor points spread %.3f m along the plane's short axis, need %.3f m",
                    plane.spread2, options.min_spread_m);
      return fallback(buf);
    }
    // Standard errors of the fit (centroid height; slope along each principal axis), floored.
    const double sqrt_n = std::sqrt(static_cast<double>(plane.points));
    const double sigma_h = std::max(options.min_offset_sigma_m, plane.rms / sqrt_n);
    const double sigma_t1 = std::max(options.min_tilt_sigma_rad, plane.rms / (sqrt_n * plane.spread1));
    const double sigma_t2 = std::max(options.min_tilt_sigma_rad, plane.rms / (sqrt_n * plane.spread2));
    out.offset_sigma_m = sigma_h;
    out.tilt_sigma_rad = std::max(sigma_t1, sigma_t2);

    // Joint solve from `current` on the kept markers' corners with per-coordinate corner noise `sigma`.
    auto solve = [&](double sigma, Rigid3* pose) -> Status {
      const Mat3 r0 = pose->rotation.toRotationMatrix();
      const Vec3 t0 = pose->translation;
      double omega[3] = {0, 0, 0}, dt[3] = {0, 0, 0};
      ceres::Problem problem;
      for (size_t i = 0; i < corner_world.size(); ++i) {
        if (!kept[corner_marker[i]]) continue;
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CornerCost, 2, 3, 3>(
                                     new CornerCost(r0, corner_world[i] - t0, corner_px[i], intrinsics, sigma)),
                                 nullptr, omega, dt);
      }
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<FloorCost, 3, 3, 3>(new FloorCost(
                                   r0, t0, plane.centroid, plane.u1, plane.u2, sigma_h, sigma_t1, sigma_t2)),
                               nullptr, omega, dt);
      ceres::Solver::Options so;
      so.linear_solver_type = ceres::DENSE_QR;
      so.max_num_iterations = 100;
      so.function_tolerance = 1e-15;
      so.gradient_tolerance = 1e-15;
      so.parameter_tolerance = 1e-14;
      so.num_threads = 1;
      so.logging_type = ceres::SILENT;
      ceres::Solver::Summary summary;
      ceres::Solve(so, &problem, &summary);
      if (!summary.IsSolutionUsable()) return Internal("joint solve failed: " + summary.message);
      Mat3 dr;
      ceres::AngleAxisToRotationMatrix(omega, ceres::ColumnMajorAdapter3x3(dr.data()));
      *pose = Rigid3(Quat(r0 * dr).normalized(), t0 + Vec3(dt[0], dt[1], dt[2]));
      return Status::Ok();
    };
    // The floor pins height and tilt, so even one marker gives a full pose: a marker whose corners
    // disagree with the others' (partly covered, misdetected) can be dropped, which PnP on two
    // markers cannot do (it cannot tell which one is wrong).
    const Rigid3 start = current;
    out.kept_excess_px = 0;
    Rigid3 sol = start;
    Status st = solve(sigma_of(start), &sol);
    if (!st.ok()) return fallback(st.message());
    // Squared corner errors (pixels^2) summed over the kept markers.
    auto ssr = [&](const Rigid3& pose) {
      double sum = 0;
      for (size_t i = 0; i < corner_world.size(); ++i)
        if (kept[corner_marker[i]]) sum += sq_error(pose, i);
      return sum;
    };
    while (true) {
      int n_kept = 0;
      for (bool k : kept) n_kept += k;
      if (n_kept <= options.min_markers_kept) break;
      const double ssr_all = ssr(sol);
      // Leave each marker out in turn; the candidate is the one whose removal fits the rest best.
      int cand = -1;
      double cand_ssr = 1e18, cand_rest_rms = 0;
      Rigid3 cand_sol;
      for (size_t m = 0; m < marker_ids.size(); ++m) {
        if (!kept[m]) continue;
        kept[m] = false;
        Rigid3 p = start;
        st = solve(sigma_of(start), &p);
        const double rest = st.ok() ? ssr(p) : 1e18;
        if (rest < cand_ssr) {
          cand = static_cast<int>(m);
          cand_ssr = rest;
          cand_rest_rms = corner_rms(p, nullptr);
          cand_sol = p;
        }
        kept[m] = true;
      }
      // Its excess error: how much worse per corner the fit gets by keeping it. Noise alone gives
      // about the rest's RMS; a misdetection gives more than marker_outlier_px and ratio x that.
      const double excess = cand < 0 ? 0.0 : std::sqrt(std::max(0.0, ssr_all - cand_ssr) / 4.0);
      if (cand < 0 || excess <= std::max(options.marker_outlier_px, options.marker_outlier_ratio * cand_rest_rms)) {
        out.kept_excess_px = excess;
        break;
      }
      out.dropped_excess_px = std::max(out.dropped_excess_px, excess);
      kept[cand] = false;
      sol = cand_sol;
    }
    // Corner noise from the kept corners under the joint solution, then one final solve with it.
    current = sol;
    st = solve(sigma_of(sol), &current);
    if (!st.ok()) return fallback(st.message());
    out.floor_height_m = (current * plane.centroid).z();
    out.floor_tilt_rad = AngleFromUp(current, plane.normal);
  }

  const double corr_m = (current.translation - pnp.world_from_camera.translation).norm();
  const double corr_rad = RotationErrorDeg(current.rotation, pnp.world_from_camera.rotation) * M_PI / 180.0;
  double max_px = 0;
  const double rms = corner_rms(current, &max_px);
  if (corr_m > options.max_correction_m || corr_rad > options.max_correction_rad) {
    std::snprintf(
        buf, sizeof(buf),
        "the floor moves the camera by %.1f mm / %.2f deg (limits %.1f mm / %.2f deg): floor and markers disagree",
        corr_m * 1e3, corr_rad * 180 / M_PI, options.max_correction_m * 1e3, options.max_correction_rad * 180 / M_PI);
    return fallback(buf);
  }
  if (rms > out.corner_rms_px_pnp + options.max_corner_rms_increase_px) {
    std::snprintf(
        buf, sizeof(buf),
        "with the floor the marker corner RMS rises from %.2f to %.2f px (limit +%.2f): floor and markers disagree",
        out.corner_rms_px_pnp, rms, options.max_corner_rms_increase_px);
    return fallback(buf);
  }
  out.pose.world_from_camera = current;
  out.pose.rms_px = rms;
  out.pose.max_px = max_px;
  out.pose.marker_ids.clear();
  for (size_t m = 0; m < marker_ids.size(); ++m) {
    if (kept[m]) {
      out.pose.marker_ids.push_back(marker_ids[m]);
    } else {
      out.pose.rejected_ids.push_back(marker_ids[m]);
      out.floor_rejected_ids.push_back(marker_ids[m]);
    }
  }
  std::sort(out.pose.rejected_ids.begin(), out.pose.rejected_ids.end());
  for (size_t m = 0; m < marker_ids.size(); ++m)
    out.marker_rms_px.emplace_back(marker_ids[m], marker_rms(current, static_cast<int>(m)));
  std::sort(out.floor_rejected_ids.begin(), out.floor_rejected_ids.end());
  out.refined = true;
  out.correction_mm = corr_m * 1e3;
  out.correction_deg = corr_rad * 180 / M_PI;
  return out;
}

}  // namespace closecap::world
