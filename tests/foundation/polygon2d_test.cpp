// Known answers for the 2-D convex-polygon helpers (pipeline/polygon2d.h).
#include <gtest/gtest.h>

#include "pipeline/polygon2d.h"

namespace closecap {
namespace {

using V = Eigen::Vector2d;

TEST(Polygon2d, HullOfASquareWithInteriorAndDuplicatePointsIsItsCornersCounterClockwise) {
  std::vector<V> pts{{0, 0}, {2, 0}, {2, 1}, {0, 1}, {1, 0.5}, {2, 0}, {1, 0}, {0.5, 0.9}};
  auto h = ConvexHull2d(pts);
  ASSERT_EQ(h.size(), 4u);  // the collinear (1, 0) and the interior points are dropped
  EXPECT_EQ(h[0], V(0, 0));
  EXPECT_EQ(h[1], V(2, 0));
  EXPECT_EQ(h[2], V(2, 1));
  EXPECT_EQ(h[3], V(0, 1));
  EXPECT_EQ(ConvexHull2d({{1, 1}, {1, 1}, {3, 2}}).size(), 2u);  // degenerate input stays as it is
}

TEST(Polygon2d, SignedDistanceOutsideAndWidth) {
  auto h = ConvexHull2d({{0, 0}, {2, 0}, {2, 1}, {0, 1}});
  EXPECT_NEAR(OutsideConvex2d(h, V(1, 0.5)), -0.5, 1e-12);  // centre: half the short side inside
  EXPECT_NEAR(OutsideConvex2d(h, V(3, 0.5)), 1.0, 1e-12);   // 1 to the right of the x = 2 edge
  EXPECT_NEAR(OutsideConvex2d(h, V(1, -0.25)), 0.25, 1e-12);
  EXPECT_NEAR(OutsideConvex2d(h, V(0, 0.3)), 0.0, 1e-12);   // on an edge
  EXPECT_NEAR(ConvexWidth2d(h), 1.0, 1e-12);
  // A right triangle with legs 3 and 4: its width is the height onto the hypotenuse, 12 / 5.
  EXPECT_NEAR(ConvexWidth2d(ConvexHull2d({{0, 0}, {4, 0}, {0, 3}})), 2.4, 1e-12);
}

}  // namespace
}  // namespace closecap
