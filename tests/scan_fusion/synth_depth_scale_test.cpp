// Scan fusion against the simulator's imperfect Kinect (tools/synth/calibration.h):
// a box scanned from 8 exactly known camera poses by a Kinect whose depth reads
// 1 % off (true z = reported z * (1 + s)) and whose colour lens (the depth is
// registered to it) has radial distortion k1 = 0.15. Fused with the true
// depth_scale and distortion (what camera_intrinsics/intrinsics.yaml gives),
// the cloud lies on the box; with the nominal 0.001 m per unit it does not.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "stages/scan_fusion/scan_fusion.h"
#include "tools/synth/calibration.h"
#include "tools/synth/mesh.h"
#include "tools/synth/render.h"
#include "tools/synth/scene.h"

namespace closecap {
namespace {

struct Scan {
  std::vector<RgbdImage> images;
  std::vector<Rigid3> poses;
  synth::KinectTruth truth;
  Rigid3 object_from_world;
  Vec3 lo, hi;  // box extent, object frame
};

Scan Render(double depth_error, double k1, double registration_px = 0) {
  Scan out;
  auto s = synth::LoadScene(std::string(CLOSECAP_SOURCE_DIR) + "/configs/scenes/s01.yaml");
  EXPECT_TRUE(s.ok()) << s.status().message();
  synth::Scene scene = *s;
  scene.kinect.depth_scale_error = {depth_error, depth_error};
  scene.kinect.distortion_k1 = {k1, k1};
  scene.kinect.registration_px = {registration_px, registration_px};
  out.truth = synth::DrawKinectTruth(scene.kinect, scene.seed);
  auto r = synth::KinectRenderer::Create(scene.kinect, scene.floor, out.truth);
  EXPECT_TRUE(r.ok()) << r.status().message();
  synth::ObjectOptions box;
  box.id = "box";
  box.kind = synth::ObjectKind::kBox;
  box.size_m = {0.08, 0.06, 0.10};
  const synth::Mesh mesh = synth::MakeObjectMesh(box);
  const Rigid3 world_from_object = synth::RestPose(mesh, 0.0, {0.5, 0.0, 20.0});
  out.object_from_world = world_from_object.Inverse();
  out.lo = Vec3::Constant(1e9);
  out.hi = Vec3::Constant(-1e9);
  for (const auto& v : mesh.vertices) out.lo = out.lo.cwiseMin(v), out.hi = out.hi.cwiseMax(v);
  const Vec3 centre = world_from_object * (0.5 * (out.lo + out.hi));
  for (int i = 0; i < 8; ++i) {
    const double a = i * M_PI / 4;
    const Vec3 eye = centre + Vec3(0.6 * std::cos(a), 0.6 * std::sin(a), 0.5);
    // Alternate the box left and right of the image centre, where the distortion is large.
    const Vec3 side = Vec3(-std::sin(a), std::cos(a), 0) * (i % 2 ? 0.26 : -0.26);
    const Rigid3 pose = synth::LookAt(eye, centre + side);
    synth::KinectFrame f = (*r)->Render({{&mesh, world_from_object}}, pose, 700 + i);
    RgbdImage img;
    img.name = std::to_string(i);
    img.width = f.width;
    img.height = f.height;
    img.depth_mm = f.depth_mm;
    img.color.resize(static_cast<size_t>(f.width) * f.height);
    for (size_t p = 0; p < img.color.size(); ++p) img.color[p] = {f.rgb[3 * p], f.rgb[3 * p + 1], f.rgb[3 * p + 2]};
    out.images.push_back(std::move(img));
    out.poses.push_back(pose);
  }
  return out;
}

// RMS and mean signed distance (+ outside) of the cloud to the box surface.
std::pair<double, double> BoxDistance(const Scan& s, const PointCloud& cloud) {
  double ss = 0, sum = 0;
  for (const auto& pw : cloud.points) {
    const Vec3 p = s.object_from_world * pw;
    const Vec3 q = (p - 0.5 * (s.lo + s.hi)).cwiseAbs() - 0.5 * (s.hi - s.lo);
    const double outside = q.cwiseMax(0.0).norm(), inside = std::min(q.maxCoeff(), 0.0);
    const double d = outside + inside;
    ss += d * d;
    sum += d;
  }
  const double n = static_cast<double>(std::max<size_t>(1, cloud.points.size()));
  return {std::sqrt(ss / n), sum / n};
}

TEST(ScanFusionSynth, HonouringDepthScaleAndDistortionPutsTheCloudOnTheBox) {
  const Scan s = Render(0.01, 0.15);
  ASSERT_EQ(s.images.size(), 8u);
  ScanFusionOptions o;
  o.refine_poses = false;  // the poses are exact: the geometry alone is under test
  o.crop_min = Vec3(0.3, -0.2, -0.05);
  o.crop_max = Vec3(0.7, 0.2, 0.3);
  o.max_incidence_deg = 72;
  o.depth_normal_step_px = 2;
  o.voxel = 0.003;
  struct Case {
    const char* name;
    double depth_scale;
    bool distortion;
  };
  const double true_scale = 0.001 * (1 + s.truth.depth_scale_error);
  std::map<std::string, std::pair<double, double>> got;
  for (const Case& c : {Case{"true depth_scale + distortion", true_scale, true},
                        Case{"true depth_scale, pinhole", true_scale, false},
                        Case{"nominal depth_scale + distortion", 0.001, true},
                        Case{"nominal (kinect/intrinsics.yaml)", 0.001, false}}) {
    CameraIntrinsics k;
    k.fx = s.truth.fx;
    k.fy = s.truth.fy;
    k.cx = s.truth.cx;
    k.cy = s.truth.cy;
    k.depth_scale = c.depth_scale;
    if (c.distortion) k.distortion = {s.truth.k1, s.truth.k2, 0, 0, 0};
    auto cloud = FuseRgbdFrames(s.images, s.poses, k, o);
    ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
    ASSERT_GT(cloud->size(), 1000u) << c.name;
    got[c.name] = BoxDistance(s, *cloud);
    std::printf("[ measured ] %-34s: %zu points, RMS to the box %.2f mm, mean signed %.2f mm (s = %+.4f)\n", c.name,
                cloud->size(), got[c.name].first * 1e3, got[c.name].second * 1e3, s.truth.depth_scale_error);
  }
  const auto& best = got["true depth_scale + distortion"];
  EXPECT_LT(best.first, 0.0025);
  EXPECT_LT(std::abs(best.second), 0.001);
  // The 1 % depth error (8-9 mm at 0.85 m) shows when depth_scale is not honoured.
  EXPECT_GT(got["nominal depth_scale + distortion"].first, 2 * best.first);
  EXPECT_GT(std::abs(got["nominal depth_scale + distortion"].second), 0.003);
  EXPECT_GT(got["nominal (kinect/intrinsics.yaml)"].first, 2 * best.first);
  EXPECT_LT(best.first, got["true depth_scale, pinhole"].first);
}

// The depth image shifted 2 px against the colour image: honouring the shift (the camera_intrinsics
// stage's depth_registration_px) puts the cloud back on the box.
TEST(ScanFusionSynth, HonouringTheRegistrationShiftPutsTheCloudOnTheBox) {
  const Scan s = Render(0.01, 0.15, 2.0);
  ASSERT_EQ(s.images.size(), 8u);
  ScanFusionOptions o;
  o.refine_poses = false;
  o.crop_min = Vec3(0.3, -0.2, -0.05);
  o.crop_max = Vec3(0.7, 0.2, 0.3);
  o.max_incidence_deg = 72;
  o.depth_normal_step_px = 2;
  o.voxel = 0.003;
  CameraIntrinsics k;
  k.fx = s.truth.fx;
  k.fy = s.truth.fy;
  k.cx = s.truth.cx;
  k.cy = s.truth.cy;
  k.depth_scale = 0.001 * (1 + s.truth.depth_scale_error);
  k.distortion = {s.truth.k1, s.truth.k2, 0, 0, 0};
  auto ignored = FuseRgbdFrames(s.images, s.poses, k, o);
  k.registration_px = s.truth.registration_px;
  auto honoured = FuseRgbdFrames(s.images, s.poses, k, o);
  ASSERT_TRUE(ignored.ok() && honoured.ok());
  const auto a = BoxDistance(s, *ignored), b = BoxDistance(s, *honoured);
  std::printf("[ measured ] registration (%.2f, %.2f) px: ignored RMS to the box %.2f mm, honoured %.2f mm\n",
              s.truth.registration_px.x(), s.truth.registration_px.y(), a.first * 1e3, b.first * 1e3);
  EXPECT_LT(b.first, 0.0025);
  EXPECT_LT(b.first, 0.8 * a.first);
}

}  // namespace
}  // namespace closecap
