// Scan fusion on the real Redwood RGB-D frames (Open3D test data) with their
// reference trajectory: overlapping frames must coincide, ICP must not make it
// worse and must undo a known pose perturbation.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <fstream>
#include <set>

#include <Eigen/Geometry>

#include "stages/scan_fusion/scan_fusion.h"
#include "tests/poisson_mesh/grid_nn.h"

namespace closecap {
namespace {

using testing::GridNN;

const std::string kDir = std::string(CLOSECAP_SHARED_DATA) + "/rgbd_redwood";

bool HaveData() { return std::ifstream(kDir + "/trajectory.log").good(); }

struct Loaded {
  std::vector<RgbdImage> images;
  std::vector<Rigid3> poses;
};

Loaded Load() {
  Loaded l;
  auto frames = FindRgbdFrames(kDir);
  EXPECT_TRUE(frames.ok()) << frames.status().ToString();
  if (!frames.ok()) return l;
  auto poses = ReadTrajectoryLog(kDir + "/trajectory.log");
  EXPECT_TRUE(poses.ok()) << poses.status().ToString();
  if (!poses.ok()) return l;
  for (const auto& f : *frames) {
    auto img = LoadRgbdImage(f);
    EXPECT_TRUE(img.ok()) << img.status().ToString();
    if (img.ok()) l.images.push_back(std::move(*img));
  }
  l.poses = *poses;
  return l;
}

// Median distance from frame i's points to frame i-1's, over pairs within 2 cm
// (the overlap), worst over consecutive pairs.
double WorstOverlapMedian(const Loaded& l, const std::vector<Rigid3>& poses, int stride) {
  CameraIntrinsics k;
  ScanFusionOptions o;
  o.pixel_stride = stride;
  double worst = 0;
  for (size_t i = 1; i < l.images.size(); ++i) {
    PointCloud prev = BackProject(l.images[i - 1], k, poses[i - 1], o);
    PointCloud cur = BackProject(l.images[i], k, poses[i], o);
    GridNN nn(prev.points, 0.01);
    std::vector<double> d;
    for (const auto& p : cur.points) {
      double x = nn.Distance(p, 2);
      if (x < 0.02) d.push_back(x);
    }
    EXPECT_GT(d.size(), cur.size() / 2) << "frames " << i - 1 << " and " << i << " barely overlap";
    worst = std::max(worst, testing::Median(d));
  }
  return worst;
}

TEST(ScanFusion, FindsTheRedwoodFramesAndPoses) {
  ASSERT_TRUE(HaveData()) << "test data missing: " << kDir;
  auto frames = FindRgbdFrames(kDir);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  ASSERT_EQ(frames->size(), 5u);
  EXPECT_EQ((*frames)[0].name, "00000");
  EXPECT_EQ((*frames)[4].depth.filename(), "00004.png");
  auto poses = ReadTrajectoryLog(kDir + "/trajectory.log");
  ASSERT_TRUE(poses.ok()) << poses.status().ToString();
  ASSERT_EQ(poses->size(), 5u);
  // First pose of the file, row 0 col 3 and row 2 col 3.
  EXPECT_NEAR((*poses)[0].translation.x(), -0.31057997014702826, 1e-12);
  EXPECT_NEAR((*poses)[0].translation.z(), 2.1264800183565487, 1e-12);
}

TEST(ScanFusion, RedwoodFramesCoincideAndRefinementDoesNotHurt) {
  ASSERT_TRUE(HaveData()) << "test data missing: " << kDir;
  Loaded l = Load();
  ASSERT_EQ(l.images.size(), 5u);
  const double before = WorstOverlapMedian(l, l.poses, 2);
  ScanFusionOptions o;
  o.pixel_stride = 2;
  ScanFusionReport report;
  auto cloud = FuseRgbdFrames(l.images, l.poses, CameraIntrinsics(), o, &report);
  ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
  std::cout << report.ToJson() << "\n";
  std::vector<Rigid3> refined;
  for (const auto& f : report.frames) refined.push_back(f.world_from_camera);
  const double after = WorstOverlapMedian(l, refined, 2);
  std::cout << "worst consecutive-frame overlap median: reference poses " << before * 1e3 << " mm, refined "
            << after * 1e3 << " mm\n";
  // Kinect depth at ~2 m is quantised in ~11 mm steps (FIELD_NOTES): a few mm
  // of median disagreement is the sensor, not the poses.
  EXPECT_LT(before, 0.006);
  EXPECT_LT(after, 0.005);
  EXPECT_LE(after, before * 1.05 + 1e-4);
  for (const auto& f : report.frames) {
    EXPECT_LE(f.correction_translation, o.icp_max_translation);
    if (f.name != "00000") EXPECT_LE(f.residual_after, f.residual_before + 1e-6) << f.name;
  }
  // QA counts: every step can only remove points.
  EXPECT_GT(report.back_projected, 100000u);
  EXPECT_GE(report.back_projected, report.after_floor);
  EXPECT_GE(report.after_floor, report.after_crop);
  EXPECT_GE(report.after_crop, report.after_outliers);
  EXPECT_GT(report.after_outliers, report.after_voxel);
  EXPECT_EQ(cloud->size(), report.after_voxel);
  ASSERT_TRUE(cloud->has_normals() && cloud->has_colors());
  // Normals face the cameras.
  size_t facing = 0;
  for (size_t i = 0; i < cloud->size(); ++i) {
    const Vec3& p = cloud->points[i];
    const Rigid3* best = &refined[0];
    for (const auto& c : refined)
      if ((c.translation - p).squaredNorm() < (best->translation - p).squaredNorm()) best = &c;
    if (cloud->normals[i].dot(best->translation - p) > 0) ++facing;
  }
  EXPECT_GT(facing, cloud->size() * 97 / 100);
  // The voxel grid leaves at most one point per 5 mm cell.
  std::set<std::array<long, 3>> cells;
  for (const auto& p : cloud->points)
    cells.insert({std::lround(std::floor(p.x() / o.voxel)), std::lround(std::floor(p.y() / o.voxel)),
                  std::lround(std::floor(p.z() / o.voxel))});
  EXPECT_GT(cells.size(), cloud->size() * 95 / 100);
}

TEST(ScanFusion, RefinementUndoesAPosePerturbation) {
  ASSERT_TRUE(HaveData()) << "test data missing: " << kDir;
  Loaded l = Load();
  ASSERT_EQ(l.images.size(), 5u);
  // Move frame 2 by 1.5 cm and 1 degree.
  std::vector<Rigid3> poses = l.poses;
  Rigid3 nudge(Quat(Eigen::AngleAxisd(1.0 * M_PI / 180.0, Vec3(0.3, 1, 0.2).normalized())), Vec3(0.012, -0.006, 0.006));
  poses[2] = nudge * poses[2];
  ScanFusionOptions o;
  o.pixel_stride = 4;
  o.remove_outliers = false;
  ScanFusionReport report;
  auto cloud = FuseRgbdFrames(l.images, poses, CameraIntrinsics(), o, &report);
  ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
  const FrameFusionReport& f = report.frames[2];
  std::cout << "perturbed frame: residual " << f.residual_before * 1e3 << " -> " << f.residual_after * 1e3
            << " mm, note '" << f.refine_note << "'\n";
  EXPECT_TRUE(f.refined) << f.refine_note;
  const double t_err_before = (poses[2].translation - l.poses[2].translation).norm();
  const double t_err_after = (f.world_from_camera.translation - l.poses[2].translation).norm();
  std::cout << "frame 2 position error " << t_err_before * 1e3 << " -> " << t_err_after * 1e3 << " mm, rotation "
            << RotationErrorDeg(poses[2].rotation, l.poses[2].rotation) << " -> "
            << RotationErrorDeg(f.world_from_camera.rotation, l.poses[2].rotation) << " deg\n";
  EXPECT_LT(t_err_after, 0.5 * t_err_before);
  EXPECT_LT(RotationErrorDeg(f.world_from_camera.rotation, l.poses[2].rotation), 0.5);
}

// A wall 2 mm thick (thinner than the 3 mm voxel): its outer face at z = 0 seen from below
// (normals -z), its inner face at z = 2 mm seen from above (+z), 0.25 mm grid, no noise. A plain
// centroid per voxel would put points inside the wall (1 mm off both faces); split by side, every
// output point lies on its face with its face's normal, and the voxels
// holding both faces are sampled every 1 mm.
TEST(ScanFusion, VoxelGridKeepsBothFacesOfAThinWall) {
  PointCloud wall;
  for (int face = 0; face < 2; ++face)
    for (int i = 0; i < 80; ++i)
      for (int j = 0; j < 80; ++j) {
        wall.points.emplace_back(0.0001 + 0.00025 * i, 0.0001 + 0.00025 * j, face ? 0.002 : 0.0);
        wall.normals.emplace_back(0, 0, face ? 1 : -1);
      }
  const double voxel = 0.003;  // 2 mm wall: voxels z in [0, 3) mm hold both faces
  auto faces_ok = [](const PointCloud& c, double* worst) {
    *worst = 0;
    for (size_t i = 0; i < c.size(); ++i) {
      const double on = c.normals[i].z() < 0 ? c.points[i].z() : c.points[i].z() - 0.002;
      *worst = std::max(*worst, std::abs(on));
    }
  };
  double worst = 0;
  PointCloud split = VoxelGridSides(wall, voxel, 1);
  faces_ok(split, &worst);
  EXPECT_LT(worst, 1e-6) << "a point off its face";
  // 20 mm square / 3 mm voxels: 7 x 7 voxels (the last one partial), two faces each.
  EXPECT_EQ(split.size(), 2u * 7 * 7);
  PointCloud fine = VoxelGridSides(wall, voxel, 3);
  faces_ok(fine, &worst);
  EXPECT_LT(worst, 1e-6);
  EXPECT_EQ(fine.size(), 2u * 20 * 20);  // 1 mm sub-voxels
}

TEST(ScanFusion, BadInputGivesClearErrors) {
  EXPECT_FALSE(CameraIntrinsics::Parse("525,525,319.5").ok());
  auto bad = CameraIntrinsics::Parse("525,x,319.5,239.5");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("'x'"), std::string::npos) << bad.status().ToString();
  EXPECT_FALSE(CameraIntrinsics::Parse("-1,525,319.5,239.5").ok());
  auto none = FindRgbdFrames("/nonexistent/frames");
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("/nonexistent/frames"), std::string::npos);
  std::string traj = ::testing::TempDir() + "/bad_trajectory.log";
  std::ofstream(traj) << "0 0 1\n1 0 0 0\n0 1 0 0\n";
  auto t = ReadTrajectoryLog(traj);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("truncated"), std::string::npos) << t.status().ToString();
  ScanFusionOptions o;
  o.pixel_stride = 0;
  EXPECT_FALSE(o.Check().ok());
  EXPECT_FALSE(FuseRgbdFrames({}, {}, CameraIntrinsics(), ScanFusionOptions()).ok());
}

}  // namespace
}  // namespace closecap
