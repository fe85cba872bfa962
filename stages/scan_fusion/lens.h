// Lens distortion of the Kinect colour camera (the depth image is registered
// to it), OpenCV/Brown model with coefficients in OpenCV order
// k1 k2 p1 p2 k3 (missing ones are 0): in normalised coordinates
//   x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2), y_d likewise.
// Header-only (Eigen), shared by scan_fusion, template_alignment and camera_intrinsics.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <vector>

namespace closecap::lens {

inline bool HasDistortion(const std::vector<double>& d) {
  for (double c : d)
    if (c != 0.0) return true;
  return false;
}

inline double Coeff(const std::vector<double>& d, size_t i) { return i < d.size() ? d[i] : 0.0; }

// Undistorted -> distorted normalised coordinates.
inline Eigen::Vector2d Distort(const std::vector<double>& d, const Eigen::Vector2d& p) {
  const double k1 = Coeff(d, 0), k2 = Coeff(d, 1), p1 = Coeff(d, 2), p2 = Coeff(d, 3), k3 = Coeff(d, 4);
  const double x = p.x(), y = p.y(), r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return Eigen::Vector2d(x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                         y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y);
}

// Distorted -> undistorted normalised coordinates: Gauss-Newton on Distort
// (numeric 2x2 Jacobian), converged to < 1e-12 for the moderate distortion of
// a Kinect (|k1| < 0.5 over the image).
inline Eigen::Vector2d Undistort(const std::vector<double>& d, const Eigen::Vector2d& pd) {
  if (!HasDistortion(d)) return pd;
  Eigen::Vector2d x = pd;
  for (int it = 0; it < 30; ++it) {
    const Eigen::Vector2d f = Distort(d, x) - pd;
    if (f.norm() < 1e-13) break;
    const double h = 1e-7;
    Eigen::Matrix2d j;
    j.col(0) = (Distort(d, x + Eigen::Vector2d(h, 0)) - Distort(d, x - Eigen::Vector2d(h, 0))) / (2 * h);
    j.col(1) = (Distort(d, x + Eigen::Vector2d(0, h)) - Distort(d, x - Eigen::Vector2d(0, h))) / (2 * h);
    x -= j.inverse() * f;
  }
  return x;
}

// Pixel -> undistorted normalised ray (x, y, 1 up to scale).
inline Eigen::Vector2d PixelRay(double fx, double fy, double cx, double cy, const std::vector<double>& d, double u,
                                double v) {
  return Undistort(d, Eigen::Vector2d((u - cx) / fx, (v - cy) / fy));
}

// Camera point -> pixel (with distortion).
inline Eigen::Vector2d ProjectPoint(double fx, double fy, double cx, double cy, const std::vector<double>& d,
                                    double X, double Y, double Z) {
  const Eigen::Vector2d q = Distort(d, Eigen::Vector2d(X / Z, Y / Z));
  return Eigen::Vector2d(fx * q.x() + cx, fy * q.y() + cy);
}

// The undistorted normalised ray of every pixel centre of a w x h image, row-major.
inline std::vector<Eigen::Vector2d> RayTable(double fx, double fy, double cx, double cy, const std::vector<double>& d,
                                             int w, int h) {
  std::vector<Eigen::Vector2d> t(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) t[static_cast<size_t>(y) * w + x] = PixelRay(fx, fy, cx, cy, d, x, y);
  return t;
}

}  // namespace closecap::lens
