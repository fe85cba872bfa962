#include "pipeline/polygon2d.h"

#include <algorithm>
#include <cmath>

namespace closecap {
namespace {

// Signed distance of q to the line of edge a->b (positive on the outside of a counter-clockwise polygon).
double EdgeDistance(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& q, bool* ok) {
  Eigen::Vector2d e = b - a;
  double len = e.norm();
  *ok = len >= 1e-12;
  return *ok ? ((q - a).x() * e.y() - (q - a).y() * e.x()) / len : 0.0;
}

}  // namespace

std::vector<Eigen::Vector2d> ConvexHull2d(std::vector<Eigen::Vector2d> pts) {
  std::sort(pts.begin(), pts.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  if (pts.size() < 3) return pts;
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Eigen::Vector2d> hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && cross(hull[k - 2], hull[k - 1], pts[i]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(hull[k - 2], hull[k - 1], pts[i - 1]) <= 0) --k;
    hull[k++] = pts[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

double OutsideConvex2d(const std::vector<Eigen::Vector2d>& hull, const Eigen::Vector2d& q) {
  double worst = -1e30;
  for (size_t i = 0; i < hull.size(); ++i) {
    bool ok;
    double d = EdgeDistance(hull[i], hull[(i + 1) % hull.size()], q, &ok);
    if (ok) worst = std::max(worst, d);
  }
  return worst;
}

double ConvexWidth2d(const std::vector<Eigen::Vector2d>& hull) {
  double width = 1e30;
  for (size_t i = 0; i < hull.size(); ++i) {
    double far = 0;
    bool ok = false;
    for (const auto& q : hull) far = std::max(far, std::abs(EdgeDistance(hull[i], hull[(i + 1) % hull.size()], q, &ok)));
    if (ok) width = std::min(width, far);
  }
  return width;
}

}  // namespace closecap
