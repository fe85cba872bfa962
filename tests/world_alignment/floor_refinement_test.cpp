// RefineCameraPoseWithFloor on synthetic data with a known camera: marker corners
// projected with noise, a depth image of the floor with Kinect v1 noise and disparity
// quantisation (median of 12 frames, as the stages fuse them), clutter on the floor
// (a resting hand, a flat book inside the band, the table's edge), and a PnP pose
// pushed along the viewing direction (the direction PnP on small markers is weak in).
#include "stages/world_alignment/floor_refinement.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "gt_camera.h"
#include "render.h"
#include "stages/world_alignment/camera.h"

using namespace closecap;
using namespace closecap::world;

namespace {

// Portable standard normal from mt19937 (std::normal_distribution differs between libraries).
double Gauss(std::mt19937& rng) {
  const double u1 = (rng() + 1.0) / 4294967297.0, u2 = (rng() + 1.0) / 4294967297.0;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

using world::test::LookAt;  // render.h: OpenCV camera (x right, y down), world up +z

// The s02 layout (4 markers of 0.12 m on the table, z = 0).
MarkerLayout Layout() {
  MarkerLayout l;
  l.dictionary = "DICT_4X4_50";
  l.corners_world[4] = FloorMarkerCorners(Vec3(0.2, -0.3, 0), 0.12, M_PI / 12);
  l.corners_world[5] = FloorMarkerCorners(Vec3(0.8, -0.3, 0), 0.12, 0);
  l.corners_world[6] = FloorMarkerCorners(Vec3(0.8, 0.3, 0), 0.12, -M_PI / 6);
  l.corners_world[7] = FloorMarkerCorners(Vec3(0.2, 0.3, 0), 0.12, M_PI);
  return l;
}

// The s02 camera: 1.3-1.4 m from the markers, ~27 deg above the table.
Rigid3 TrueCamera() { return LookAt(Vec3(-0.75, -0.3, 0.65), Vec3(0.5, 0.0, 0.0)); }

std::vector<MarkerDetection> Corners(const MarkerLayout& layout, const std::vector<int>& ids, const Rigid3& truth,
                                     double noise_px, std::mt19937& rng) {
  std::vector<MarkerDetection> out;
  for (int id : ids) {
    MarkerDetection d;
    d.id = id;
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d p;
      EXPECT_TRUE(ProjectPoint(test::KinectV1(), truth, layout.corners_world.at(id)[k], &p));
      d.corners[k] = p + noise_px * Eigen::Vector2d(Gauss(rng), Gauss(rng));
    }
    out.push_back(d);
  }
  return out;
}

// Kinect v1 depth of the scene, fused as the median of 12 frames: each frame adds axial noise
// sigma_z = 1.2 mm + 1.9 mm/m^2 (z - 0.4)^2 and quantises disparity to 1/8 px (f 580 px, b 7.5 cm).
std::vector<float> Depth(const Rigid3& truth, std::mt19937& rng, bool clutter) {
  const CameraIntrinsics k = test::KinectV1();
  const Mat3 r = truth.rotation.toRotationMatrix();
  const Vec3 c = truth.translation;
  std::vector<float> depth(static_cast<size_t>(k.width) * k.height, 0.0f);
  std::vector<double> frames(12);
  const double fb8 = 8.0 * 580.0 * 0.075;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const Vec3 ray_c((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);  // z = 1: depth = scale
      const Vec3 ray_w = r * ray_c;
      auto depth_to_plane = [&](double h) { return ray_w.z() < -1e-9 ? (h - c.z()) / ray_w.z() : -1.0; };
      double z = depth_to_plane(0.0);
      if (z <= 0) continue;
      const Vec3 pw = c + z * ray_w;
      if (clutter) {
        if (pw.x() > 1.05) {
          z = depth_to_plane(-0.75);  // beyond the table's edge: the room floor
          if (z <= 0) continue;
        } else if ((pw.head<2>() - Eigen::Vector2d(0.45, -0.12)).norm() < 0.07) {
          z = depth_to_plane(0.03);  // a hand resting on the table, 3 cm thick
        } else if (std::abs(pw.x() - 0.55) < 0.06 && std::abs(pw.y() - 0.1) < 0.08) {
          z = depth_to_plane(0.012);  // a flat book: inside the +-20 mm band, must be trimmed
        }
      }
      if (rng() % 20 == 0) continue;  // dropouts
      for (double& f : frames) {
        const double sigma = 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4);
        const double noisy = z + sigma * Gauss(rng);
        f = fb8 / std::round(fb8 / noisy);
      }
      std::nth_element(frames.begin(), frames.begin() + 6, frames.end());
      depth[static_cast<size_t>(y) * k.width + x] = static_cast<float>(std::round(frames[6] * 1e3) * 1e-3);  // mm PNG
    }
  return depth;
}

// Scene shift at the objects' area: max |(est * truth^-1) p - p| over a few table points.
double ShiftMm(const Rigid3& est, const Rigid3& truth) {
  const Rigid3 d = est * truth.Inverse();
  double m = 0;
  for (const Vec3& p : {Vec3(0.45, -0.25, 0), Vec3(0.55, -0.1, 0), Vec3(0.5, -0.2, 0.05)})
    m = std::max(m, (d * p - p).norm() * 1e3);
  return m;
}

struct Case {
  CameraPose pnp;
  std::vector<MarkerDetection> detections;
  std::vector<float> depth;
};

// PnP on two markers, then pushed `push_m` along the view direction to the markers.
Case MakeCase(uint32_t seed, double push_m, bool clutter) {
  std::mt19937 rng(seed);
  const Rigid3 truth = TrueCamera();
  const MarkerLayout layout = Layout();
  Case c;
  c.detections = Corners(layout, {6, 7}, truth, 0.15, rng);
  auto pnp = EstimateCameraPose(c.detections, layout, test::KinectV1(), CameraPoseOptions{});
  EXPECT_TRUE(pnp.ok()) << pnp.status().ToString();
  if (!pnp.ok()) return c;
  c.pnp = *pnp;
  const Vec3 view = (Vec3(0.5, 0.0, 0.0) - truth.translation).normalized();
  c.pnp.world_from_camera.translation -= push_m * view;  // farther away along the view
  c.depth = Depth(truth, rng, clutter);
  return c;
}

}  // namespace

TEST(FloorRefinement, RecoversARangeErrorAlongTheView) {
  const MarkerLayout layout = Layout();
  const Rigid3 truth = TrueCamera();
  const CameraIntrinsics k = test::KinectV1();
  double worst_mm = 0, worst_shift = 0, worst_range = 0;
  for (uint32_t seed : {1u, 2u, 3u}) {
    Case c = MakeCase(seed, 0.008, /*clutter=*/true);
    auto r =
        RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, c.depth, k.width, k.height, FloorRefinementOptions{});
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ASSERT_TRUE(r->refined) << r->fallback_reason;
    const double before_mm = (c.pnp.world_from_camera.translation - truth.translation).norm() * 1e3;
    const double after_mm = (r->pose.world_from_camera.translation - truth.translation).norm() * 1e3;
    const double after_deg = RotationErrorDeg(r->pose.world_from_camera.rotation, truth.rotation);
    const Vec3 view = (Vec3(0.5, 0.0, 0.0) - truth.translation).normalized();
    const double before_range = (c.pnp.world_from_camera.translation - truth.translation).dot(view) * 1e3;
    const double after_range = (r->pose.world_from_camera.translation - truth.translation).dot(view) * 1e3;
    const double before_shift = ShiftMm(c.pnp.world_from_camera, truth);
    const double after_shift = ShiftMm(r->pose.world_from_camera, truth);
    std::printf(
        "[ measured ] seed %u  camera %.2f -> %.2f mm (%.3f deg)  range %.2f -> %.2f mm  shift %.2f -> %.2f mm  floor "
        "pts %d of %d  plane rms "
        "%.2f mm  pnp floor height %.2f mm  corners %.3f -> %.3f px  outlier excess kept %.2f px\n",
        seed, before_mm, after_mm, after_deg, before_range, after_range, before_shift, after_shift, r->floor_points,
        r->floor_candidates, r->plane_rms_m * 1e3, r->pnp_floor_height_m * 1e3, r->corner_rms_px_pnp, r->pose.rms_px,
        r->kept_excess_px);
    EXPECT_GT(before_shift, 6.0);  // the perturbation is real
    worst_mm = std::max(worst_mm, after_mm);
    worst_shift = std::max(worst_shift, after_shift);
    EXPECT_LT(after_deg, 0.1);
    worst_range = std::max(worst_range, std::abs(after_range));
    EXPECT_TRUE(r->floor_rejected_ids.empty());
    // The book (12 mm, inside the band) and the hand must be trimmed: the plane RMS stays at the depth noise.
    EXPECT_LT(r->plane_rms_m, 0.004);
    EXPECT_LT(std::abs(r->floor_height_m), 0.0005);
  }
  // What is left is the in-plane error of two small markers with 0.15 px corner noise (x, y, yaw;
  // measured up to 1.7 mm / 0.07 deg at the camera); the range error and the shift at the objects,
  // which PnP gets wrong by 8-12 mm here, are measured <= 0.7 mm.
  EXPECT_LT(worst_mm, 2.5);
  EXPECT_LT(worst_range, 1.0);
  EXPECT_LT(worst_shift, 1.0);
}

TEST(FloorRefinement, DropsAMisdetectedMarker) {
  const MarkerLayout layout = Layout();
  const Rigid3 truth = TrueCamera();
  const CameraIntrinsics k = test::KinectV1();
  Case c = MakeCase(7, 0.0, /*clutter=*/false);
  // Marker 6 detected 2 px too small along x on one side (as on s02 t01): the PnP of both markers is pulled.
  for (auto& d : c.detections)
    if (d.id == 6) {
      d.corners[1].x() -= 2.0;
      d.corners[2].x() -= 1.5;
    }
  auto pnp = EstimateCameraPose(c.detections, layout, k, CameraPoseOptions{});
  ASSERT_TRUE(pnp.ok()) << pnp.status().ToString();
  auto r =
      RefineCameraPoseWithFloor(*pnp, c.detections, layout, k, c.depth, k.width, k.height, FloorRefinementOptions{});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_TRUE(r->refined) << r->fallback_reason;
  const double before = ShiftMm(pnp->world_from_camera, truth), after = ShiftMm(r->pose.world_from_camera, truth);
  std::printf(
      "[ measured ] misdetected marker 6: PnP rms %.2f px shift %.2f mm -> floor shift %.2f mm, rms %.3f px, excess "
      "%.2f px\n",
      pnp->rms_px, before, after, r->pose.rms_px, r->dropped_excess_px);
  EXPECT_EQ(r->floor_rejected_ids, std::vector<int>{6});
  EXPECT_EQ(r->pose.marker_ids, std::vector<int>{7});
  EXPECT_LT(r->pose.rms_px, 0.4);
  // One 0.12 m marker + the floor: measured 1.25 mm (PnP with the bad marker: 10.6 mm).
  EXPECT_LT(after, 2.0);
  EXPECT_LT(after, 0.25 * before);
}

TEST(FloorRefinement, FallsBackWithoutFloorPoints) {
  const MarkerLayout layout = Layout();
  const CameraIntrinsics k = test::KinectV1();
  Case c = MakeCase(3, 0.0, false);
  std::vector<float> empty(c.depth.size(), 0.0f);
  auto r =
      RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, empty, k.width, k.height, FloorRefinementOptions{});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->refined);
  EXPECT_NE(r->fallback_reason.find("depth pixels"), std::string::npos) << r->fallback_reason;
  EXPECT_EQ(r->pose.world_from_camera.translation, c.pnp.world_from_camera.translation);
  // Only a strip of the floor: too narrow to fix the tilt.
  std::vector<float> strip(c.depth.size(), 0.0f);
  for (int y = 300; y < 306; ++y)
    for (int x = 0; x < k.width; ++x) strip[y * k.width + x] = c.depth[y * k.width + x];
  r = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, strip, k.width, k.height, FloorRefinementOptions{});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->refined);
  EXPECT_FALSE(r->fallback_reason.empty());
}

TEST(FloorRefinement, FloorAndMarkersThatDisagreeFallBack) {
  // The depth sees a surface 3 cm above the markers' plane (markers on the room floor, depth of a
  // table?): the camera would have to move 3 cm+ against the markers; the corner RMS gives it away.
  const MarkerLayout layout = Layout();
  const CameraIntrinsics k = test::KinectV1();
  Case c = MakeCase(4, 0.0, false);
  Rigid3 lifted = TrueCamera();
  lifted.translation.z() -= 0.015;  // the floor seen 15 mm higher relative to the camera
  std::mt19937 rng(9);
  const std::vector<float> depth = Depth(lifted, rng, false);
  auto r =
      RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, depth, k.width, k.height, FloorRefinementOptions{});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  std::printf("[ measured ] floor 15 mm off: refined %d (%s), pnp floor height %.1f mm\n", r->refined,
              r->fallback_reason.c_str(), r->pnp_floor_height_m * 1e3);
  EXPECT_FALSE(r->refined);
  EXPECT_NE(r->fallback_reason.find("disagree"), std::string::npos) << r->fallback_reason;
}

TEST(FloorRefinement, RegionPointsRestrictTheFloor) {
  const MarkerLayout layout = Layout();
  const Rigid3 truth = TrueCamera();
  const CameraIntrinsics k = test::KinectV1();
  Case c = MakeCase(6, 0.008, true);
  auto all = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, c.depth, k.width, k.height, {});
  FloorRefinementOptions near;
  near.region_points_world = {Vec3(0.5, -0.2, 0)};
  near.region_radius_m = 0.2;
  auto disc = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, c.depth, k.width, k.height, near);
  ASSERT_TRUE(all.ok() && disc.ok());
  ASSERT_TRUE(all->refined && disc->refined) << all->fallback_reason << " / " << disc->fallback_reason;
  std::printf("[ measured ] floor points: markers' region %d, 0.2 m disc %d; shift %.2f / %.2f mm\n", all->floor_points,
              disc->floor_points, ShiftMm(all->pose.world_from_camera, truth),
              ShiftMm(disc->pose.world_from_camera, truth));
  // A 0.2 m disc of the 1.3 m-wide table region: a small fraction of the points, still enough.
  EXPECT_LT(disc->floor_points, all->floor_points / 4);
  EXPECT_GT(disc->floor_points, 5000);
  EXPECT_LT(ShiftMm(disc->pose.world_from_camera, truth), 1.0);
}

// A depth scale error (a real Kinect's is a few 0.1 %) moves the refined camera with it: the floor
// fixes the camera's height over the floor as the depth sees it. The depth scene at the objects,
// est * (scaled depth point), which is what the stages back-project, then lands closer to the
// truth than even with the true camera pose (which leaves the full scale error, ~1.5 mm per 0.1 %).
// Measured (seed 1; depth scene at the objects: PnP / true camera / floor-refined, mm):
//   0 %: 3.85 / 0 / 0.76   0.1 %: 2.77 / 1.47 / 0.86   0.2 %: 2.06 / 2.93 / 1.32   0.5 %: 4.27 / 7.34 / 3.09
//   1 %: 11.4 / 14.7 / 6.1   (the refined camera itself: 0.76, 1.86, 2.94, 6.2, 12.2 mm shift)
TEST(FloorRefinement, DepthScaleErrorKeepsTheDepthSceneOnTheFloor) {
  const MarkerLayout layout = Layout();
  const Rigid3 truth = TrueCamera();
  const CameraIntrinsics k = test::KinectV1();
  for (double scale : {0.0, 0.001, 0.002, 0.005, 0.01}) {
    Case c = MakeCase(1, 0.0, true);
    for (float& d : c.depth) d *= static_cast<float>(1 + scale);
    auto r = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, c.depth, k.width, k.height, {});
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ASSERT_TRUE(r->refined) << r->fallback_reason;
    auto depth_scene_mm = [&](const Rigid3& est) {
      double m = 0;
      for (const Vec3& p : {Vec3(0.45, -0.25, 0), Vec3(0.55, -0.1, 0), Vec3(0.5, -0.2, 0.05)})
        m = std::max(m, (est * ((1 + scale) * (truth.Inverse() * p)) - p).norm() * 1e3);
      return m;
    };
    const double pnp_mm = depth_scene_mm(c.pnp.world_from_camera), true_mm = depth_scene_mm(truth),
                 floor_mm = depth_scene_mm(r->pose.world_from_camera);
    std::printf(
        "[ measured ] depth scale %+.1f %%: depth scene at the objects PnP %.2f, true camera %.2f, floor %.2f mm; "
        "camera shift %.2f mm\n",
        scale * 100, pnp_mm, true_mm, floor_mm, ShiftMm(r->pose.world_from_camera, truth));
    // Within about half the raw scale error at the objects, + the 0.8 mm the markers leave at scale 0.
    EXPECT_LT(floor_mm, 1.0 + 0.5 * true_mm);
  }
}

TEST(FloorRefinement, DeterministicAndBadInputIsAnError) {
  const MarkerLayout layout = Layout();
  const CameraIntrinsics k = test::KinectV1();
  Case c = MakeCase(5, 0.005, true);
  auto a = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, c.depth, k.width, k.height, {});
  auto b = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, c.depth, k.width, k.height, {});
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->pose.world_from_camera.translation, b->pose.world_from_camera.translation);
  EXPECT_EQ(a->pose.world_from_camera.rotation.coeffs(), b->pose.world_from_camera.rotation.coeffs());

  std::vector<float> small(100, 1.0f);
  auto e = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, small, k.width, k.height, {});
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("values"), std::string::npos) << e.status().ToString();
  FloorRefinementOptions bad;
  bad.band_m = 0;
  e = RefineCameraPoseWithFloor(c.pnp, c.detections, layout, k, c.depth, k.width, k.height, bad);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("band_m"), std::string::npos);
  // Detections that do not hold the pose's markers.
  e = RefineCameraPoseWithFloor(c.pnp, {}, layout, k, c.depth, k.width, k.height, {});
  ASSERT_FALSE(e.ok());
}
