// Small 2-D convex-polygon helpers shared by stages that reason about an
// object's footprint on the floor (scan fusion's object crop, Poisson meshing's
// floor cap). Eigen only, so any stage can include it cheaply.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace closecap {

// Convex hull (Andrew's monotone chain), counter-clockwise, no repeated end
// point. Fewer than 3 distinct points come back as they are (deduplicated).
std::vector<Eigen::Vector2d> ConvexHull2d(std::vector<Eigen::Vector2d> points);

// Signed distance of q outside a counter-clockwise convex polygon (<= 0 inside):
// the largest signed distance to the edges' lines (exact inside and near the
// edges, which is what footprint tests need).
double OutsideConvex2d(const std::vector<Eigen::Vector2d>& hull, const Eigen::Vector2d& q);

// Width of a convex polygon: the smallest, over its edges, of the farthest
// vertex from that edge's line.
double ConvexWidth2d(const std::vector<Eigen::Vector2d>& hull);

}  // namespace closecap
