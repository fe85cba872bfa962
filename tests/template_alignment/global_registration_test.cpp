// Global registration (issue 16): FPFH + RANSAC with geometric checkers, and the
// overlap-aware confidence, on real partial range scans (the Stanford bunny,
// tests/data/bunny_scans, ground truth from bun.conf) and on pairs made from them:
// seeded random rigid motions of any angle, crops that cut the overlap down, and
// added range noise. Success: within 2 deg and 5 mm at the template's centroid
// (the criterion). The figures are printed as [measured] lines.
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "stages/template_alignment/global_registration.h"
#include "stages/template_alignment/template_alignment.h"
#include "tests/common/registration_truth.h"

namespace closecap {
namespace {

using testing::Error;
using testing::PoseError;
using testing::ReadBunConf;

const fs::path kBunny = fs::path(CLOSECAP_SHARED_DATA) / "bunny_scans";

#define REQUIRE_FILE(p) ASSERT_TRUE(fs::exists(p)) << "test data missing: " << (p) << " (see tests/data/SOURCES.md)"

Vec3 Centroid(const PointCloudData& c) {
  Vec3 s = Vec3::Zero();
  for (const auto& p : c.points) s += p.position.cast<double>();
  return s / static_cast<double>(c.points.size());
}

Mat4 RandomMotion(std::mt19937* rng, double max_angle_deg, double max_shift_m) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Vec3 axis(g(*rng), g(*rng), g(*rng));
  axis.normalize();
  Vec3 dir(g(*rng), g(*rng), g(*rng));
  dir.normalize();
  Mat4 m = Mat4::Identity();
  m.block<3, 3>(0, 0) = Eigen::AngleAxisd(u(*rng) * max_angle_deg * M_PI / 180.0, axis).toRotationMatrix();
  m.block<3, 1>(0, 3) = dir * (u(*rng) * max_shift_m);
  return m;
}

// Keeps the points on one side of a random plane through a point of the cloud, so that about
// `keep` of them stay (a scan of part of what the other saw).
PointCloudData Crop(const PointCloudData& c, std::mt19937* rng, double keep) {
  std::normal_distribution<double> g(0.0, 1.0);
  Vec3 n(g(*rng), g(*rng), g(*rng));
  n.normalize();
  std::vector<double> s;
  for (const auto& p : c.points) s.push_back(n.dot(p.position.cast<double>()));
  std::vector<double> sorted = s;
  std::sort(sorted.begin(), sorted.end());
  const double cut = sorted[static_cast<size_t>((1.0 - keep) * (sorted.size() - 1))];
  PointCloudData out = c;
  out.points.clear();
  for (size_t i = 0; i < c.points.size(); ++i)
    if (s[i] >= cut) out.points.push_back(c.points[i]);
  return out;
}

void AddNoise(PointCloudData* c, std::mt19937* rng, double sigma) {
  std::normal_distribution<float> g(0.f, static_cast<float>(sigma));
  for (auto& p : c->points) p.position += Eigen::Vector3f(g(*rng), g(*rng), g(*rng));
}

struct Case {
  std::string name;
  PointCloudData tmpl, scene;
  Mat4 truth;  // scene_from_template
};

const std::map<std::string, PointCloudData>& Scans() {
  static const std::map<std::string, PointCloudData> scans = [] {
    std::map<std::string, PointCloudData> m;
    for (const char* f : {"bun000.ply", "bun045.ply", "bun090.ply"}) m[f] = ReadPointCloud(kBunny / f).value();
    return m;
  }();
  return scans;
}

// The 6 ordered real pairs, then per real pair `per_pair` made ones: the template moved by a random
// motion (any angle, up to 0.3 m), the scene cropped to 60-90 % and both given 0.3 mm noise.
std::vector<Case> MakeCases(int per_pair, uint32_t seed) {
  auto conf = ReadBunConf(kBunny);
  const auto& scans = Scans();
  std::vector<Case> cases;
  const std::vector<std::pair<std::string, std::string>> pairs = {
      {"bun045.ply", "bun000.ply"}, {"bun000.ply", "bun045.ply"}, {"bun090.ply", "bun045.ply"},
      {"bun045.ply", "bun090.ply"}, {"bun000.ply", "bun090.ply"}, {"bun090.ply", "bun000.ply"}};
  for (const auto& [a, b] : pairs) {
    Case c{a + " -> " + b, scans.at(a), scans.at(b), conf[b].inverse() * conf[a]};
    cases.push_back(c);
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> keep(0.6, 0.9);
  for (const auto& [a, b] : pairs) {
    for (int k = 0; k < per_pair; ++k) {
      const Mat4 moved = RandomMotion(&rng, 180.0, 0.3);
      Case c;
      c.name = a + " -> " + b + " made " + std::to_string(k);
      c.tmpl = TransformPointCloud(scans.at(a), moved);
      c.scene = Crop(scans.at(b), &rng, keep(rng));
      AddNoise(&c.tmpl, &rng, 0.0003);
      AddNoise(&c.scene, &rng, 0.0003);
      c.truth = conf[b].inverse() * conf[a] * moved.inverse();
      cases.push_back(c);
    }
  }
  return cases;
}

struct Tally {
  int n = 0, right = 0, confident_right = 0, confident_wrong = 0;
  double seconds = 0;
};

Tally RunCases(const std::vector<Case>& cases, const TemplateAlignmentOptions& o, const char* label) {
  if (std::getenv("CLOSECAP_TEST_VERBOSE")) spdlog::set_level(spdlog::level::debug);
  Tally t;
  for (const Case& c : cases) {
    const auto t0 = std::chrono::steady_clock::now();
    Result<AlignmentResult> r = AlignTemplate(c.tmpl, c.scene, {}, o);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_TRUE(r.ok()) << c.name << ": " << r.status().ToString();
    if (!r.ok()) continue;
    const PoseError e = Error(r->scene_from_template, c.truth, Centroid(c.tmpl));
    const bool right = e.rot_deg <= 2.0 && e.trans_m <= 0.005;
    ++t.n;
    t.seconds += s;
    t.right += right;
    t.confident_right += right && r->confident;
    t.confident_wrong += !right && r->confident;
    std::printf("[measured] %s %s: rot %.2f deg trans %.2f mm fitness %.3f overlap %.2f rmse %.2f mm "
                "%s%s, %.2f s\n",
                label, c.name.c_str(), e.rot_deg, e.trans_m * 1000, r->fitness, r->overlap_ratio,
                r->inlier_rmse * 1000, r->confident ? "confident" : "not confident",
                right ? "" : (r->confident ? " WRONG (confident)" : " wrong"), s);
    if ((!right || std::getenv("CLOSECAP_TEST_ALL")) && std::getenv("CLOSECAP_TEST_VERBOSE"))
      for (const auto& a : r->attempts) std::printf("           %s\n", a.c_str());
  }
  std::printf("[measured] %s: %d of %d within 2 deg / 5 mm (%d of them confident), %d confident wrong, %.2f s per pair\n",
              label, t.right, t.n, t.confident_right, t.confident_wrong, t.seconds / std::max(1, t.n));
  return t;
}

// FeatureRansac alone on a made correspondence problem: 400 source points with random features, the
// target holds 120 of them moved by a known rigid motion (same features) plus 600 points with random
// features, so that most one-way matches are outliers. The pose comes back to numerical precision,
// and the same seed gives the same bytes.
TEST(FeatureRansacTest, RecoversAKnownMotionAmongOutliers) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-0.1f, 0.1f), f(0.f, 100.f);
  auto feature = [&] {
    std::array<float, 33> h;
    for (float& v : h) v = f(rng);
    return h;
  };
  FeatureCloud src, dst;
  for (int i = 0; i < 400; ++i) {
    src.points.emplace_back(u(rng), u(rng), u(rng));
    src.normals.push_back(Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized());
    src.features.push_back(feature());
  }
  Mat4 truth = Mat4::Identity();
  truth.block<3, 3>(0, 0) = Eigen::AngleAxisd(2.0, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  truth.block<3, 1>(0, 3) = Vec3(0.3, -0.2, 0.1);
  const Eigen::Matrix3f r = truth.block<3, 3>(0, 0).cast<float>();
  const Eigen::Vector3f t = truth.block<3, 1>(0, 3).cast<float>();
  for (int i = 0; i < 120; ++i) {
    dst.points.push_back(r * src.points[i] + t);
    dst.normals.push_back(r * src.normals[i]);
    dst.features.push_back(src.features[i]);
  }
  for (int i = 0; i < 600; ++i) {
    dst.points.emplace_back(u(rng), u(rng), u(rng));
    dst.normals.push_back(Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized());
    dst.features.push_back(feature());
  }
  FeatureRansacOptions o;
  o.inlier_distance = 0.002;
  o.min_sample_distance = 0.01;
  Result<FeatureRansacResult> a = FeatureRansac(src, dst, o);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ASSERT_FALSE(a->hypotheses.empty());
  EXPECT_TRUE(a->mutual);
  EXPECT_EQ(a->hypotheses[0].inliers, 120);
  EXPECT_LT((a->hypotheses[0].target_from_source - truth).cwiseAbs().maxCoeff(), 1e-5);
  Result<FeatureRansacResult> b = FeatureRansac(src, dst, o);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(a->iterations, b->iterations);
  EXPECT_TRUE((a->hypotheses[0].target_from_source.array() == b->hypotheses[0].target_from_source.array()).all());
  // Bad options and clouds are errors, not empty results.
  o.edge_similarity = 1.0;
  EXPECT_FALSE(FeatureRansac(src, dst, o).ok());
  FeatureCloud broken = src;
  broken.normals.pop_back();
  EXPECT_FALSE(FeatureRansac(broken, dst, FeatureRansacOptions()).ok());
}

TEST(GlobalRegistrationBunny, ScanPairsAtTheDefaultVoxel) {
  REQUIRE_FILE(kBunny / "bun.conf");
  TemplateAlignmentOptions o;
  o.method = AlignmentMethod::kAuto;
  const Tally t = RunCases(MakeCases(3, 7), o, "default voxel");
  // The target holds at every voxel: no wrong pose is reported as confident.
  EXPECT_EQ(t.confident_wrong, 0);
  // Every right pose is confident (the overlap evidence accepts partial overlap).
  EXPECT_EQ(t.confident_right, t.right);
  // Regression floor, not the target (measured 22 of 24 on 2026-12-20): the default voxel is set for
  // Kinect views of 10-20 cm objects; 10 mm FPFH on the bunny's front scan (bun000 as template)
  // finds no right hypothesis on two made pairs. The target (>= 95 %) is met at the finer voxel below.
  EXPECT_GE(t.right, 22);
}

// The finer setting (Open3D's recipe at a 3 mm voxel): every distance scales with the voxel
// as `closecap align --voxel 0.003` scales them.
TEST(GlobalRegistrationBunny, ScanPairsAtAFinerVoxel) {
  REQUIRE_FILE(kBunny / "bun.conf");
  const TemplateAlignmentOptions o = ScaledToVoxel(TemplateAlignmentOptions(), 0.003);
  const Tally t = RunCases(MakeCases(3, 7), o, "voxel 3 mm");
  EXPECT_GE(t.right, 0.95 * t.n);  // issue 16's target
  EXPECT_EQ(t.confident_wrong, 0);
  EXPECT_EQ(t.confident_right, t.right);
}

}  // namespace
}  // namespace closecap
