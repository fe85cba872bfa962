// RefineRestingPoseWithColour on a rendered scene: a blue cylinder ("pen", 12 mm x 140 mm) lying on a grey
// floor, seen from 1.35 m by a 640x480 camera (fx = fy = 525), rendered with 4x4 supersampling. The
// refinement starts from the true pose moved by a known shift and turn and must come back to it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "stages/template_alignment/colour_refinement.h"
#include "tests/world_alignment/render.h"

namespace closecap {
namespace {

constexpr double kRadius = 0.006, kLength = 0.14;

world::CameraIntrinsics Intrinsics() {
  world::CameraIntrinsics k;
  k.fx = k.fy = 525.0;
  k.cx = 319.5;
  k.cy = 239.5;
  k.width = 640;
  k.height = 480;
  return k;
}

// Camera at `eye` looking at the origin (OpenCV axes, world up +z).
Rigid3 WorldFromCamera(const Vec3& eye) { return world::test::LookAt(eye, Vec3::Zero()); }

Rigid3 Resting(double yaw_deg, double x, double y) {
  return Rigid3(Quat(Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Vec3::UnitZ())), Vec3(x, y, 0));
}

// Cylinder along the object's x axis, resting on z = 0; surface samples every ~1.5 mm, outward normals.
PointCloudData Template(const Eigen::Vector3f& colour) {
  PointCloudData c;
  for (int i = 0; i <= 93; ++i)
    for (int a = 0; a < 36; ++a) {
      const double x = -kLength / 2 + kLength * i / 93.0, t = a * 10.0 * M_PI / 180.0;
      CloudPoint p;
      p.normal = Eigen::Vector3f(0, static_cast<float>(std::cos(t)), static_cast<float>(std::sin(t)));
      p.position = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(kRadius * std::cos(t)),
                                   static_cast<float>(kRadius + kRadius * std::sin(t)));
      p.colour = colour;
      c.points.push_back(p);
    }
  c.has_normals = c.has_colour = true;
  return c;
}

// Ray (object frame) against the cylinder's side; true when it hits within the length.
bool Hits(const Vec3& o, const Vec3& d) {
  const double a = d.y() * d.y() + d.z() * d.z();
  const double b = 2 * (o.y() * d.y() + (o.z() - kRadius) * d.z());
  const double c = o.y() * o.y() + (o.z() - kRadius) * (o.z() - kRadius) - kRadius * kRadius;
  const double disc = b * b - 4 * a * c;
  if (a <= 0 || disc < 0) return false;
  const double t = (-b - std::sqrt(disc)) / (2 * a);
  return t > 0 && std::abs(o.x() + t * d.x()) <= kLength / 2;
}

std::vector<uint8_t> Render(const Rigid3& world_from_object, const Rigid3& world_from_camera,
                            const world::CameraIntrinsics& k, const uint8_t object_rgb[3]) {
  std::vector<uint8_t> img(static_cast<size_t>(k.width) * k.height * 3);
  const Rigid3 object_from_world = world_from_object.Inverse();
  const Vec3 o = object_from_world * world_from_camera.translation;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      int hits = 0;
      for (int sy = 0; sy < 4; ++sy)
        for (int sx = 0; sx < 4; ++sx) {
          const Vec3 ray_c((u - 0.375 + 0.25 * sx - k.cx) / k.fx, (v - 0.375 + 0.25 * sy - k.cy) / k.fy, 1.0);
          const Vec3 d = object_from_world.rotation * (world_from_camera.rotation * ray_c);
          hits += Hits(o, d);
        }
      // Grey floor with a deterministic +-6 texture.
      const int grey = 128 + static_cast<int>((static_cast<uint32_t>(u * 73856093u) ^ static_cast<uint32_t>(v * 19349663u)) % 13) - 6;
      for (int ch = 0; ch < 3; ++ch) {
        const double f = hits / 16.0;
        img[(static_cast<size_t>(v) * k.width + u) * 3 + ch] =
            static_cast<uint8_t>(std::lround(f * object_rgb[ch] + (1 - f) * grey));
      }
    }
  return img;
}

std::vector<int> Visible(const PointCloudData& t, const Rigid3& world_from_object, const Vec3& eye) {
  std::vector<int> vis;
  for (size_t i = 0; i < t.points.size(); ++i) {
    const Vec3 p = world_from_object * t.points[i].position.cast<double>();
    const Vec3 n = world_from_object.rotation * t.points[i].normal.cast<double>();
    if (n.dot((eye - p).normalized()) > std::cos(89.0 * M_PI / 180.0)) vis.push_back(static_cast<int>(i));
  }
  return vis;
}

double YawDeg(const Rigid3& a, const Rigid3& b) {
  const Quat d = a.rotation * b.rotation.conjugate();
  return 2 * std::atan2(d.vec().z(), d.w()) * 180.0 / M_PI;
}

TEST(ColourRefinement, RecoversKnownShiftAndTurnOfAPen) {
  const auto k = Intrinsics();
  const Vec3 eye(0.0, -0.9, 1.0);  // 1.35 m away, 48 deg down: 1 px = ~2.6 mm on the floor
  const Rigid3 world_from_camera = WorldFromCamera(eye);
  const uint8_t blue[3] = {40, 60, 170};
  const Rigid3 truth = Resting(20.0, 0.02, 0.01);
  const auto img = Render(truth, world_from_camera, k, blue);
  const PointCloudData tmpl = Template(Eigen::Vector3f(40, 60, 170) / 255.0f);
  // Start: 2.5 mm across the viewing ray (the only shift searched: depth keeps the range), 1.5 deg turned
  // (ICP's typical error on the samples).
  const Vec3 ray = truth.translation - eye;
  const Vec3 lateral = Vec3(-ray.y(), ray.x(), 0).normalized(), range = Vec3(ray.x(), ray.y(), 0).normalized();
  Rigid3 start = Resting(21.5, 0, 0);
  start.translation = truth.translation + 0.0025 * lateral;
  const auto vis = Visible(tmpl, start, eye);
  ASSERT_GT(vis.size(), 500u);
  ColourRefinementOptions opt;
  auto r = RefineRestingPoseWithColour(tmpl, vis, start, world_from_camera, k, {k.width, k.height, img.data()}, {}, opt);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->applied) << r->reason;
  const Vec3 centre = truth * Vec3(0, 0, kRadius);
  const Vec3 err = r->world_from_object * Vec3(0, 0, kRadius) - centre;
  const Vec3 err0 = start * Vec3(0, 0, kRadius) - centre;
  // Across the ray: 2.5 mm -> within 0.5 mm (a fifth of a pixel); along it nothing moves (the turn about
  // the visible points' centroid, near the pen's centre, moves the centre by < 0.1 mm).
  EXPECT_LT(std::abs(err.dot(lateral)), 0.0005) << "start " << err0.dot(lateral) * 1e3 << " mm";
  EXPECT_LT(std::abs(err.dot(range)), 0.0001);
  EXPECT_NEAR(err.z(), 0.0, 1e-9);  // resting: height unchanged
  EXPECT_LT(std::abs(YawDeg(r->world_from_object, truth)), 0.5);
  EXPECT_LT(r->cost_after, r->cost_before);

  // Deterministic: the same inputs give the same pose.
  auto again = RefineRestingPoseWithColour(tmpl, vis, start, world_from_camera, k, {k.width, k.height, img.data()}, {}, opt);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->world_from_object.translation, r->world_from_object.translation);
  EXPECT_EQ(again->world_from_object.rotation.coeffs(), r->world_from_object.rotation.coeffs());

  // From the true pose it stays within a fifth of a pixel.
  const auto vis_t = Visible(tmpl, truth, eye);
  auto still = RefineRestingPoseWithColour(tmpl, vis_t, truth, world_from_camera, k, {k.width, k.height, img.data()}, {}, opt);
  ASSERT_TRUE(still.ok());
  EXPECT_LT((still->world_from_object * Vec3(0, 0, kRadius) - centre).norm(), 0.0005);
}

TEST(ColourRefinement, KeepsThePoseWhenTheObjectHasTheFloorsColour) {
  const auto k = Intrinsics();
  const Vec3 eye(0.0, -0.9, 1.0);
  const Rigid3 world_from_camera = WorldFromCamera(eye);
  const uint8_t grey[3] = {128, 128, 128};
  const Rigid3 truth = Resting(20.0, 0.02, 0.01);
  const auto img = Render(truth, world_from_camera, k, grey);
  const PointCloudData tmpl = Template(Eigen::Vector3f(0.5f, 0.5f, 0.5f));
  Rigid3 start = truth;
  start.translation += Vec3(0.002, -0.002, 0);
  auto r = RefineRestingPoseWithColour(tmpl, Visible(tmpl, start, eye), start, world_from_camera, k,
                                       {k.width, k.height, img.data()}, {}, ColourRefinementOptions());
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->applied);
  EXPECT_EQ(r->reason, "object colour not distinct from its surroundings");
  EXPECT_EQ(r->world_from_object.translation, start.translation);
}

TEST(ColourRefinement, RejectsBadOptionsAndMismatchedIntrinsics) {
  ColourRefinementOptions bad;
  bad.fine_step_m = 0.01;  // coarser than the coarse step
  EXPECT_FALSE(bad.Check().ok());
  const auto k = Intrinsics();
  std::vector<uint8_t> img(320 * 240 * 3, 100);
  const PointCloudData tmpl = Template(Eigen::Vector3f(0.2f, 0.2f, 0.7f));
  auto r = RefineRestingPoseWithColour(tmpl, {0, 1, 2}, Rigid3(), WorldFromCamera(Vec3(0, -0.9, 1.0)), k,
                                       {320, 240, img.data()}, {}, ColourRefinementOptions());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("do not match the image"), std::string::npos);
}

}  // namespace
}  // namespace closecap
