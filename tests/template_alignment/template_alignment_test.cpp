// Template alignment on real scans: PCL's Kinect milk scene and the Stanford
// bunny range scans (tests/data, see SOURCES.md there). Errors are measured against
// ground truth: the rotation angle, and the translation error at the template's
// centroid (so a large rotation does not inflate it through a far origin).
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "stages/template_alignment/template_alignment.h"
#include "tests/common/registration_truth.h"

namespace closecap {
namespace {

using testing::Error;
using testing::PoseError;
using testing::ReadBunConf;

const fs::path kData = CLOSECAP_SHARED_DATA;
const fs::path kMilk = kData / "kinect_scans" / "milk.pcd";
const fs::path kScene = kData / "kinect_scans" / "milk_cartoon_all_small_clorox.pcd";
const fs::path kBunny = kData / "bunny_scans";

// The data ships with the repository, so a missing file is a failure, not a skip.
#define REQUIRE_FILE(p) ASSERT_TRUE(fs::exists(p)) << "test data missing: " << (p) << " (see tests/data/SOURCES.md)"

Mat4 Pose(const Vec3& axis, double angle_deg, const Vec3& t) {
  Mat4 m = Mat4::Identity();
  m.block<3, 3>(0, 0) = Eigen::AngleAxisd(angle_deg * M_PI / 180.0, axis.normalized()).toRotationMatrix();
  m.block<3, 1>(0, 3) = t;
  return m;
}

Vec3 Centroid(const PointCloudData& c) {
  Vec3 s = Vec3::Zero();
  for (const auto& p : c.points) s += p.position.cast<double>();
  return s / static_cast<double>(c.points.size());
}

const PointCloudData& Milk() {
  static PointCloudData c = ReadPointCloud(kMilk).value();
  return c;
}
const PointCloudData& Scene() {
  static PointCloudData c = ReadPointCloud(kScene).value();
  return c;
}

// Known motions of the milk model away from its true place (object_moved_from_object).
std::vector<Mat4> MilkMotions() {
  return {Pose({0, 0, 1}, 30, {0.05, 0.0, 0.0}), Pose({1, 0, 0}, 90, {0.0, 0.1, 0.0}),
          Pose({0, 1, 0}, 180, {0.0, 0.0, 0.3}), Pose({1, 1, 1}, 135, {-0.2, 0.1, 0.05})};
}

void ExpectRecovered(const AlignmentResult& r, const Mat4& truth, const Vec3& centre, const std::string& what) {
  const PoseError e = Error(r.scene_from_template, truth, centre);
  std::printf("[measured] %s: %s rot %.3f deg trans %.2f mm fitness %.3f rmse %.2f mm\n", what.c_str(),
              AlignmentSourceName(r.source), e.rot_deg, e.trans_m * 1000, r.fitness, r.inlier_rmse * 1000);
  for (const auto& a : r.attempts) std::printf("           %s\n", a.c_str());
  EXPECT_TRUE(r.confident) << what;
  EXPECT_LT(e.rot_deg, 2.0) << what;
  EXPECT_LT(e.trans_m, 0.005) << what;
}

// Runs `count` of the motions, starting at `first` (each test stays well under 60 s).
void MilkGlobal(AlignmentMethod method, AlignmentSource expected, size_t first, size_t count) {
  TemplateAlignmentOptions o;
  o.method = method;
  auto motions = MilkMotions();
  for (size_t i = first; i < first + count && i < motions.size(); ++i) {
    const Mat4& moved_from_object = motions[i];
    PointCloudData tmpl = TransformPointCloud(Milk(), moved_from_object);
    Result<AlignmentResult> r = AlignTemplate(tmpl, Scene(), {}, o);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ExpectRecovered(*r, moved_from_object.inverse(), Centroid(tmpl),
                    std::string("milk motion ") + std::to_string(i) + " " + AlignmentMethodName(method));
    EXPECT_EQ(r->source, expected);
  }
}

TEST(TemplateAlignmentMilk, PrerejectiveRecoversKnownMotions) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  MilkGlobal(AlignmentMethod::kPrerejective, AlignmentSource::kPrerejective, 0, 3);
}

// The default global search (issue 16): every known motion, the milk carton among clutter.
TEST(TemplateAlignmentMilk, RansacRecoversKnownMotions) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  MilkGlobal(AlignmentMethod::kRansac, AlignmentSource::kRansac, 0, 4);
}

TEST(TemplateAlignmentMilk, SacIaRecoversKnownMotions) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  MilkGlobal(AlignmentMethod::kSacIa, AlignmentSource::kSacIa, 1, 3);
}

// The prior is the truth moved by 10 mm and 8 deg about the template centroid.
Mat4 Perturbed(const Mat4& truth, const Vec3& centre, double deg, const Vec3& offset) {
  Mat4 to = Mat4::Identity(), from = Mat4::Identity();
  to.block<3, 1>(0, 3) = centre;
  from.block<3, 1>(0, 3) = -centre;
  return truth * to * Pose({1, 2, 0.5}, deg, offset) * from;
}

TEST(TemplateAlignmentMilk, PriorSeededIcpConverges) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  for (size_t i : {1u, 3u}) {
    const Mat4 moved_from_object = MilkMotions()[i];
    PointCloudData tmpl = TransformPointCloud(Milk(), moved_from_object);
    const Mat4 truth = moved_from_object.inverse();
    const Vec3 c = Centroid(tmpl);
    AlignmentPriors priors;
    priors.prior_scene_from_template = Perturbed(truth, c, 8.0, {0.006, -0.006, 0.0052});  // 10 mm
    const PoseError start = Error(*priors.prior_scene_from_template, truth, c);
    EXPECT_NEAR(start.rot_deg, 8.0, 1e-6);
    EXPECT_NEAR(start.trans_m, 0.010, 1e-4);
    Result<AlignmentResult> r = AlignTemplate(tmpl, Scene(), priors, {});
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ExpectRecovered(*r, truth, c, "milk prior-seeded ICP, motion " + std::to_string(i));
    EXPECT_EQ(r->source, AlignmentSource::kPriorIcp);
  }
}

TEST(TemplateAlignmentMilk, WrongPriorFallsBackToGlobal) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  const Mat4 moved_from_object = MilkMotions()[1];
  PointCloudData tmpl = TransformPointCloud(Milk(), moved_from_object);
  const Mat4 truth = moved_from_object.inverse();
  const Vec3 c = Centroid(tmpl);
  AlignmentPriors priors;
  priors.prior_scene_from_template = Perturbed(truth, c, 90.0, {0.1, 0.0, 0.05});
  Result<AlignmentResult> r = AlignTemplate(tmpl, Scene(), priors, {});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ExpectRecovered(*r, truth, c, "milk wrong prior");
  EXPECT_NE(r->source, AlignmentSource::kPriorIcp);
  ASSERT_FALSE(r->attempts.empty());
  EXPECT_NE(r->attempts[0].find("prior_icp"), std::string::npos);
  EXPECT_NE(r->attempts[0].find("rejected"), std::string::npos);
}

// The milk carton stands on the table of the Kinect scene. Moved by a turn about the table's normal and a
// shift along the table (a resting motion), it is found again from a prior that is also tilted 5 deg and
// lifted 4 mm (a marker prior), with ICP restricted to resting motions: the result keeps the template's
// height and tilt exactly and recovers the turn and shift.
Vec3 TableNormal() {
  // The table: the scene points below the carton's base, fitted by least squares (smallest PCA axis).
  Vec3 lo = Vec3::Constant(1e9), hi = -lo;
  for (const auto& p : Milk().points) lo = lo.cwiseMin(p.position.cast<double>()), hi = hi.cwiseMax(p.position.cast<double>());
  const Vec3 c = 0.5 * (lo + hi);
  std::vector<Vec3> table;
  for (const auto& p : Scene().points) {
    const Vec3 q = p.position.cast<double>();
    if ((q - c).norm() < 0.25 && (q - c).norm() > 0.12) table.push_back(q);
  }
  Vec3 m = Vec3::Zero();
  for (const Vec3& q : table) m += q;
  m /= static_cast<double>(table.size());
  Mat3 cov = Mat3::Zero();
  for (const Vec3& q : table) cov += (q - m) * (q - m).transpose();
  Vec3 n = Eigen::SelfAdjointEigenSolver<Mat3>(cov).eigenvectors().col(0);
  return n.dot(Scene().viewpoint - m) < 0 ? -n : n;
}

TEST(TemplateAlignmentMilk, PlanarIcpKeepsTheRestingPose) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  const Vec3 n = TableNormal();
  const Vec3 c0 = Centroid(Milk());
  // Resting motion of the template away from its place: 25 deg about the normal through its centre, 30 mm across.
  Mat4 moved_from_object = Mat4::Identity();
  const Mat3 r = Eigen::AngleAxisd(25.0 * M_PI / 180.0, n).toRotationMatrix();
  moved_from_object.block<3, 3>(0, 0) = r;
  moved_from_object.block<3, 1>(0, 3) = c0 - r * c0 + 0.03 * n.unitOrthogonal();
  PointCloudData tmpl = TransformPointCloud(Milk(), moved_from_object);
  const Mat4 truth = moved_from_object.inverse();
  const Vec3 c = Centroid(tmpl);
  // Prior: the truth turned 6 deg about the normal and 5 deg about a horizontal axis, 8 mm across, 4 mm up.
  const Vec3 h = n.unitOrthogonal();
  Mat4 wrong = Mat4::Identity();
  const Mat3 rw = Eigen::AngleAxisd(5.0 * M_PI / 180.0, h).toRotationMatrix() *
                  Eigen::AngleAxisd(6.0 * M_PI / 180.0, n).toRotationMatrix();
  const Vec3 cs = (truth * c.homogeneous()).head<3>();
  wrong.block<3, 3>(0, 0) = rw;
  wrong.block<3, 1>(0, 3) = cs - rw * cs + 0.008 * n.cross(h) + 0.004 * n;
  AlignmentPriors priors;
  priors.prior_scene_from_template = wrong * truth;
  priors.planar_normal = n;
  priors.planar_reference = truth;  // the resting family: M * truth, M a resting motion
  // The projection drops the tilt and the lift exactly.
  const Mat4 projected = ProjectToPlanarMotion(*priors.prior_scene_from_template, truth, n, c);
  const PoseError pe = Error(projected, truth, c);
  EXPECT_NEAR(pe.rot_deg, 6.0, 1e-6);
  EXPECT_NEAR(pe.trans_m, 0.008, 1e-9);
  Result<AlignmentResult> res = AlignTemplate(tmpl, Scene(), priors, {});
  ASSERT_TRUE(res.ok()) << res.status().ToString();
  ExpectRecovered(*res, truth, c, "milk planar ICP");
  EXPECT_EQ(res->source, AlignmentSource::kPriorIcp);
  const PoseError e = Error(res->scene_from_template, truth, c);
  EXPECT_LT(e.rot_deg, 0.5);
  EXPECT_LT(e.trans_m, 0.0015);
  // Still a resting pose: no tilt of the normal, no height change of the centre.
  const Mat4 m = res->scene_from_template * truth.inverse();
  EXPECT_NEAR((m.block<3, 3>(0, 0) * n).dot(n), 1.0, 1e-12);
  EXPECT_NEAR(n.dot((res->scene_from_template * c.homogeneous()).head<3>() - cs), 0.0, 1e-9);
}

TEST(TemplateAlignmentMilk, ManualPoseWins) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  const Mat4 moved_from_object = MilkMotions()[0];
  PointCloudData tmpl = TransformPointCloud(Milk(), moved_from_object);
  const Mat4 truth = moved_from_object.inverse();
  AlignmentPriors priors;
  priors.prior_scene_from_template = truth;  // a perfect prior must not override the manual pose
  priors.manual_scene_from_template = Perturbed(truth, Centroid(tmpl), 20.0, {0.02, 0, 0});
  Result<AlignmentResult> r = AlignTemplate(tmpl, Scene(), priors, {});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->source, AlignmentSource::kManual);
  EXPECT_TRUE(r->confident);
  EXPECT_EQ(r->scene_from_template, *priors.manual_scene_from_template);
  // Scored honestly: a pose 20 deg / 20 mm off does not fit well.
  EXPECT_LT(r->fitness, 0.5);
}

TEST(TemplateAlignmentMilk, SameSeedGivesBitIdenticalPoses) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  PointCloudData tmpl = TransformPointCloud(Milk(), MilkMotions()[3]);
  for (AlignmentMethod m : {AlignmentMethod::kPrerejective, AlignmentMethod::kSacIa}) {
    TemplateAlignmentOptions o;
    o.method = m;
    o.seed = 12345;
    Result<AlignmentResult> a = AlignTemplate(tmpl, Scene(), {}, o);
    Result<AlignmentResult> b = AlignTemplate(tmpl, Scene(), {}, o);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(0, std::memcmp(a->scene_from_template.data(), b->scene_from_template.data(), sizeof(Mat4)))
        << AlignmentMethodName(m);
    EXPECT_EQ(FormatPoseFile(*a), FormatPoseFile(*b)) << AlignmentMethodName(m);
    EXPECT_EQ(a->attempts, b->attempts) << AlignmentMethodName(m);
  }
}

PointCloudData Bunny(const std::string& file) {
  PointCloudData c = ReadPointCloud(kBunny / file).value();
  // Range scans: the scanner looks along the scan's z axis. Any viewpoint on
  // that axis gives consistently oriented normals in every scan.
  c.viewpoint = Vec3(0, 0, 1);
  return c;
}

TEST(TemplateAlignmentBunny, ScanPairsMatchBunConf) {
  REQUIRE_FILE(kBunny / "bun.conf");
  auto conf = ReadBunConf(kBunny);
  ASSERT_EQ(conf.count("bun045.ply"), 1u);
  const std::vector<std::pair<std::string, std::string>> pairs = {
      {"bun045.ply", "bun000.ply"}, {"bun090.ply", "bun045.ply"}, {"bun000.ply", "bun090.ply"}};
  for (const auto& [tmpl_file, scene_file] : pairs) {
    REQUIRE_FILE(kBunny / tmpl_file);
    REQUIRE_FILE(kBunny / scene_file);
    PointCloudData tmpl = Bunny(tmpl_file), scene = Bunny(scene_file);
    const Mat4 truth = conf[scene_file].inverse() * conf[tmpl_file];
    TemplateAlignmentOptions o;
    Result<AlignmentResult> r = AlignTemplate(tmpl, scene, {}, o);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    ExpectRecovered(*r, truth, Centroid(tmpl), tmpl_file + " -> " + scene_file);
  }
}

TEST(TemplateAlignmentIo, ReadErrorsNameTheFile) {
  Result<PointCloudData> missing = ReadPointCloud("/nonexistent/dir/cloud.pcd");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/dir/cloud.pcd"), std::string::npos);

  const fs::path dir = fs::temp_directory_path() / ("closecap_ta_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (const char* name : {"garbage.pcd", "garbage.ply"}) {
    ASSERT_TRUE(WriteFileAtomic(dir / name, "this is not a point cloud\n\x01\x02").ok());
    Result<PointCloudData> bad = ReadPointCloud(dir / name);
    ASSERT_FALSE(bad.ok()) << name;
    EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss) << name;
    EXPECT_NE(bad.status().message().find(name), std::string::npos) << bad.status().message();
  }
  ASSERT_TRUE(WriteFileAtomic(dir / "cloud.xyz", "0 0 0\n").ok());
  Result<PointCloudData> ext = ReadPointCloud(dir / "cloud.xyz");
  ASSERT_FALSE(ext.ok());
  EXPECT_EQ(ext.status().code(), StatusCode::kInvalidArgument);

  // Pose files: exact round trip, and errors with the line number.
  AlignmentResult r;
  r.scene_from_template = Pose({0.3, -1, 2}, 77.7, {0.123456789012345, -2.5, 1e-7});
  r.fitness = 0.875;
  ASSERT_TRUE(WritePoseFile(dir / "pose.txt", r).ok());
  Result<Mat4> back = ReadPoseFile(dir / "pose.txt");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(*back, r.scene_from_template);
  EXPECT_NE(FormatPoseFile(r).find("\nfitness 0.875\n"), std::string::npos);
  ASSERT_TRUE(WriteFileAtomic(dir / "bad.txt", "1 0 0 0\n0 1 0 0\n0 0 1\n0 0 0 1\n").ok());
  Result<Mat4> bad = ReadPoseFile(dir / "bad.txt");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("line 3"), std::string::npos) << bad.status().message();
  ASSERT_TRUE(WriteFileAtomic(dir / "scaled.txt", "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n").ok());
  EXPECT_FALSE(ReadPoseFile(dir / "scaled.txt").ok());
  fs::remove_all(dir);
}

TEST(TemplateAlignmentOptionsTest, CheckRejectsBadValues) {
  TemplateAlignmentOptions o;
  EXPECT_TRUE(o.Check().ok()) << o.Check().ToString();
  o.voxel_size = 0;
  EXPECT_FALSE(o.Check().ok());
  o = {};
  o.icp_max_correspondence_distances = {0.01, 0.02};
  EXPECT_NE(o.Check().message().find("coarse to fine"), std::string::npos);
  o = {};
  o.min_fitness = 1.5;
  EXPECT_FALSE(o.Check().ok());
  o = {};
  o.global_feature_radius = o.global_normal_radius;
  EXPECT_FALSE(o.Check().ok());
  EXPECT_FALSE(ParseAlignmentMethod("ransack").ok());
  EXPECT_EQ(ParseAlignmentMethod("ransac").value(), AlignmentMethod::kRansac);
  // Every distance scales with the voxel; counts and ratios stay.
  const TemplateAlignmentOptions twice = ScaledToVoxel(TemplateAlignmentOptions(), 0.01);
  EXPECT_DOUBLE_EQ(twice.inlier_distance, 2 * TemplateAlignmentOptions().inlier_distance);
  EXPECT_DOUBLE_EQ(twice.ransac_inlier_distance, 2 * TemplateAlignmentOptions().ransac_inlier_distance);
  EXPECT_DOUBLE_EQ(twice.icp_max_correspondence_distances.back(),
                   2 * TemplateAlignmentOptions().icp_max_correspondence_distances.back());
  EXPECT_EQ(twice.ransac_max_iterations, TemplateAlignmentOptions().ransac_max_iterations);
  EXPECT_TRUE(twice.Check().ok());
  o = {};
  o.ransac_confidence = 1.0;
  EXPECT_FALSE(o.Check().ok());
  o = {};
  o.max_plane_rmse_noise_ratio = 0;
  EXPECT_FALSE(o.Check().ok());

  // JSON round trip, unknown keys and bad values.
  TemplateAlignmentOptions custom;
  custom.method = AlignmentMethod::kSacIa;
  custom.icp_max_correspondence_distances = {0.02, 0.01};
  custom.seed = 99;
  Result<TemplateAlignmentOptions> back = TemplateAlignmentOptionsFromJson(TemplateAlignmentOptionsToJson(custom));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->method, AlignmentMethod::kSacIa);
  EXPECT_EQ(back->seed, 99u);
  EXPECT_EQ(back->icp_max_correspondence_distances, custom.icp_max_correspondence_distances);
  EXPECT_EQ(TemplateAlignmentOptionsToJson(*back), TemplateAlignmentOptionsToJson(custom));
  Result<TemplateAlignmentOptions> unknown = TemplateAlignmentOptionsFromJson(R"({"voxel": 0.01})");
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.status().message().find("'voxel'"), std::string::npos);
  EXPECT_FALSE(TemplateAlignmentOptionsFromJson(R"({"voxel_size": "big"})").ok());
  EXPECT_FALSE(TemplateAlignmentOptionsFromJson(R"({"min_fitness": 2.0})").ok());
  EXPECT_TRUE(TemplateAlignmentOptionsFromJson("{}").ok());
  EXPECT_EQ(ParseAlignmentMethod("prerejective").value(), AlignmentMethod::kPrerejective);
}

// closecap align end to end: prior-seeded, and a clear error for an unreadable file.
TEST(TemplateAlignmentCli, AlignWritesPoseFile) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  const fs::path bin = fs::path(CLOSECAP_BIN_DIR) / "closecap";
  ASSERT_TRUE(fs::exists(bin)) << bin;
  const fs::path dir = fs::temp_directory_path() / ("closecap_ta_cli_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  // milk.pcd's true pose in the scene is the identity; start 8 deg / 10 mm off.
  AlignmentResult init;
  init.scene_from_template = Perturbed(Mat4::Identity(), Centroid(Milk()), 8.0, {0.006, -0.006, 0.0052});
  ASSERT_TRUE(WritePoseFile(dir / "init.txt", init).ok());
  const std::string cmd = bin.string() + " align " + kMilk.string() + " " + kScene.string() + " -o " +
                          (dir / "pose.txt").string() + " --init " + (dir / "init.txt").string() +
                          " --method auto 2> " + (dir / "err.txt").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  Result<Mat4> pose = ReadPoseFile(dir / "pose.txt");
  ASSERT_TRUE(pose.ok()) << pose.status().ToString();
  const PoseError e = Error(*pose, Mat4::Identity(), Centroid(Milk()));
  std::printf("[measured] cli prior-seeded: rot %.3f deg trans %.2f mm\n", e.rot_deg, e.trans_m * 1000);
  EXPECT_LT(e.rot_deg, 2.0);
  EXPECT_LT(e.trans_m, 0.005);
  std::string text = ReadFile(dir / "pose.txt").value();
  EXPECT_NE(text.find("\nfitness "), std::string::npos);
  EXPECT_NE(text.find("method prior_icp"), std::string::npos);

  const std::string bad = bin.string() + " align " + (dir / "missing.ply").string() + " " + kScene.string() +
                          " -o " + (dir / "pose2.txt").string() + " 2> " + (dir / "err2.txt").string();
  EXPECT_NE(std::system(bad.c_str()), 0);
  std::string err = ReadFile(dir / "err2.txt").value();
  EXPECT_NE(err.find("missing.ply"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir / "pose2.txt"));
  fs::remove_all(dir);
}

// Resting local search: a prior turned 8 deg and shifted 6 mm along the table from the carton's place, outside
// the (narrowed) basin of prior ICP; one of the search's starts (the prior turned by up to 8 deg and shifted by
// 6 mm) lies in it and is confident, before any global search.
// The planar local search from seeded random resting perturbations of the truth (turn about the table
// normal uniform in +-max, shift in a random direction along the table up to max), none of them on the
// search's grid (4 deg steps, 6 mm along two axes), against plain planar ICP from the same priors.
// The ICP basin is made narrow (2 steps of 4 mm pairs, confident only within ~1.2 mm RMSE: the carton's
// own is 0.82 mm at its place) so that ICP alone misses some. Success: confident and within
// 2 deg / 5 mm (issue 16's criterion). The rates per perturbation size are printed ([measured]).
TEST(TemplateAlignmentMilk, PlanarLocalSearchFromRandomPerturbations) {
  REQUIRE_FILE(kMilk);
  REQUIRE_FILE(kScene);
  const Vec3 n = TableNormal();
  const PointCloudData& tmpl = Milk();
  const Vec3 c = Centroid(tmpl);
  const Mat4 truth = Mat4::Identity();
  const Vec3 e1 = n.unitOrthogonal(), e2 = n.cross(e1);
  TemplateAlignmentOptions o;
  o.icp_max_correspondence_distances = {0.004};
  o.icp_max_iterations_per_level = 2;
  o.max_inlier_rmse = 0.0012;
  TemplateAlignmentOptions icp_only = o;
  icp_only.method = AlignmentMethod::kIcp;  // planar ICP from the prior, no local search, no global fallback
  TemplateAlignmentOptions no_search = o;
  no_search.planar_search_deg = 0;  // auto without the local search: ICP, then the global search
  std::mt19937 rng(20261220);
  std::uniform_real_distribution<double> u(-1.0, 1.0), frac(0.0, 1.0);
  struct Band {
    double max_deg, max_m;
    int n = 0, search_ok = 0, icp_ok = 0, no_search_ok = 0;
  };
  // Inside the search's reach (+-8 deg, 6 mm) and beyond it.
  std::vector<Band> bands = {{4.0, 0.003}, {8.0, 0.006}, {12.0, 0.009}};
  const int per_band = 5;
  for (Band& b : bands) {
    for (int k = 0; k < per_band; ++k) {
      const double deg = u(rng) * b.max_deg;
      const double phi = frac(rng) * 2 * M_PI;
      const Vec3 shift = frac(rng) * b.max_m * (std::cos(phi) * e1 + std::sin(phi) * e2);
      Mat4 prior = Mat4::Identity();
      const Mat3 r = Eigen::AngleAxisd(deg * M_PI / 180.0, n).toRotationMatrix();
      prior.block<3, 3>(0, 0) = r;
      prior.block<3, 1>(0, 3) = c - r * c + shift;
      AlignmentPriors priors;
      priors.prior_scene_from_template = prior;
      priors.planar_normal = n;
      priors.planar_reference = truth;
      auto ok = [&](const TemplateAlignmentOptions& opt) {
        Result<AlignmentResult> res = AlignTemplate(tmpl, Scene(), priors, opt);
        EXPECT_TRUE(res.ok()) << res.status().ToString();
        if (!res.ok()) return false;
        const PoseError e = Error(res->scene_from_template, truth, c);
        if (std::getenv("CLOSECAP_TEST_VERBOSE")) {
          std::printf("  %s: %.2f deg %.2f mm %s\n", AlignmentMethodName(opt.method), e.rot_deg, e.trans_m * 1e3,
                      res->confident ? "confident" : "not confident");
          for (const auto& a : res->attempts) std::printf("     %s\n", a.substr(0, 160).c_str());
        }
        return res->confident && e.rot_deg < 2.0 && e.trans_m < 0.005;
      };
      ++b.n;
      b.search_ok += ok(o);
      b.icp_ok += ok(icp_only);
      b.no_search_ok += ok(no_search);
    }
  }
  for (const Band& b : bands)
    std::printf("[measured] planar perturbations up to %.0f deg / %.0f mm: auto %d of %d, ICP alone %d, auto without "
                "the local search %d\n",
                b.max_deg, b.max_m * 1000, b.search_ok, b.n, b.icp_ok, b.no_search_ok);
  // auto (prior ICP, the local search, then the global search) never does worse than ICP alone, and
  // finds what ICP alone misses beyond its basin. Regression floors, not targets (measured on
  // 2026-12-20: auto 5/5 in every band; ICP alone 5, 5, 2 of 5).
  for (const Band& b : bands) EXPECT_GE(b.search_ok, b.icp_ok) << b.max_deg << " deg";
  EXPECT_GE(bands[0].search_ok, 5);
  EXPECT_GE(bands[1].search_ok, 5);
  EXPECT_GE(bands[2].search_ok, 4);
  EXPECT_GT(bands[2].search_ok, bands[2].icp_ok);
}

// A cylinder wall (radius 40 mm, 4 mm thick like the sample cup: outer and inner face) sampled every 1.5 mm,
// positions with 0.7 mm noise and normals scattered ~26 deg RMS (a fused scan's): re-estimated over 8 mm they
// are within a few degrees of radial, and keep their side (outer faces out, inner faces in).
TEST(TemplateAlignmentNormals, ReestimatedNormalsOfAThinWallAreRadialAndKeepTheirSide) {
  PointCloudData c;
  c.has_normals = true;
  uint32_t state = 12345;
  auto uniform = [&]() { state = state * 1664525u + 1013904223u; return (state >> 8) / 16777216.0 - 0.5; };
  for (double radius : {0.040, 0.036}) {
    const double sign = radius > 0.038 ? 1.0 : -1.0;  // outward on the outer face, inward on the inner
    for (double z = 0.0; z <= 0.06; z += 0.0015)
      for (double a = 0.0; a < 2 * M_PI; a += 0.0015 / radius) {
        const Vec3 radial(std::cos(a), std::sin(a), 0.0);
        CloudPoint p;
        p.position = (radial * radius + Vec3(0, 0, z) + 0.0014 * Vec3(uniform(), uniform(), uniform())).cast<float>();
        const Vec3 noisy = (sign * radial + 1.1 * Vec3(uniform(), uniform(), uniform())).normalized();
        p.normal = noisy.cast<float>();
        c.points.push_back(p);
      }
  }
  auto tangential_rms_deg = [](const PointCloudData& cloud, int* wrong_side) {
    double sum = 0;
    int n = 0;
    *wrong_side = 0;
    for (const auto& p : cloud.points) {
      const Vec3 q = p.position.cast<double>();
      if (q.z() < 0.01 || q.z() > 0.05) continue;  // away from the rims
      const Vec3 radial = Vec3(q.x(), q.y(), 0).normalized();
      const double r = Vec3(q.x(), q.y(), 0).norm();
      const Vec3 expect = r > 0.038 ? radial : -radial;
      const double ang = std::acos(std::clamp(p.normal.cast<double>().dot(expect), -1.0, 1.0));
      if (ang > M_PI / 2) ++*wrong_side;
      sum += ang * ang;
      ++n;
    }
    return std::sqrt(sum / n) * 180.0 / M_PI;
  };
  int wrong_before = 0, wrong_after = 0;
  const double before = tangential_rms_deg(c, &wrong_before);
  ASSERT_TRUE(ReestimateNormals(&c, 0.008).ok());
  const double after = tangential_rms_deg(c, &wrong_after);
  std::printf("[measured] thin wall normals: %.1f deg RMS -> %.1f deg, wrong side %d -> %d of %zu\n", before, after,
              wrong_before, wrong_after, c.points.size());
  EXPECT_GT(before, 20.0);
  EXPECT_LT(after, 6.0);
  EXPECT_EQ(wrong_after, 0);
  EXPECT_FALSE(ReestimateNormals(&c, 0.0).ok());
}

// Scene points removed before alignment (a hand) hide the template next to them: a flat patch whose scene lost
// half of its points scores ~0.5 without them and ~1 with them as removed points.
TEST(TemplateAlignmentOcclusion, RemovedScenePointsAreNotCountedAgainstTheTemplate) {
  PointCloudData tmpl, scene;
  tmpl.has_normals = scene.has_normals = true;
  scene.viewpoint = Vec3(0, 0, 1.0);
  std::vector<Eigen::Vector3f> removed;
  for (double x = -0.05; x <= 0.05; x += 0.002)
    for (double y = -0.05; y <= 0.05; y += 0.002) {
      CloudPoint p;
      p.position = Eigen::Vector3f(x, y, 0.0f);
      p.normal = Eigen::Vector3f::UnitZ();
      tmpl.points.push_back(p);
      if (x < 0) scene.points.push_back(p);
      else removed.push_back(p.position);
    }
  AlignmentPriors priors;
  priors.manual_scene_from_template = Mat4::Identity();  // scored only
  Result<AlignmentResult> without = AlignTemplate(tmpl, scene, priors, {});
  priors.scene_removed_points = removed;
  Result<AlignmentResult> with = AlignTemplate(tmpl, scene, priors, {});
  ASSERT_TRUE(without.ok() && with.ok());
  std::printf("[measured] half-removed patch: fitness %.3f without the removed points, %.3f with\n", without->fitness,
              with->fitness);
  EXPECT_LT(without->fitness, 0.6);
  EXPECT_GT(with->fitness, 0.95);
}

}  // namespace
}  // namespace closecap
