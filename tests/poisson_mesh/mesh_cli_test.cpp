// `closecap mesh` end to end: a point cloud without normals in, a watertight
// mesh within the face budget out; bad input, and a result that fails its own QA, give a non-zero exit
// naming the file and the cause, and no mesh.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "stages/poisson_mesh/poisson_mesh.h"

namespace closecap {
namespace {

int RunCloseCap(const std::string& args, const std::string& stderr_path) {
  std::string cmd = std::string(CLOSECAP_BIN_DIR) + "/closecap " + args + " 2>" + stderr_path;
  int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(MeshCli, MeshesACloudWithoutNormals) {
  const std::string dir = ::testing::TempDir() + "/mesh_cli";
  fs::create_directories(dir);
  PointCloud c;
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1);
  while (c.size() < 6000) {
    Eigen::Vector3d d(g(rng), g(rng), g(rng));
    if (d.norm() < 1e-6) continue;
    c.points.push_back(d.normalized() * 0.04);
  }
  ASSERT_TRUE(WritePlyPointCloud(dir + "/points.ply", c).ok());
  int rc = RunCloseCap("mesh " + dir + "/points.ply -o " + dir + "/mesh.ply --faces 500 --no-trim --report " + dir +
                   "/report.json",
               dir + "/err.txt");
  ASSERT_EQ(rc, 0) << ReadFile(dir + "/err.txt").value();
  auto mesh = ReadPlyMesh(dir + "/mesh.ply");
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  EXPECT_LE(mesh->faces.size(), 500u);
  EXPECT_GT(mesh->faces.size(), 100u);
  EXPECT_TRUE(IsWatertight(*mesh));
  for (const auto& v : mesh->vertices) EXPECT_NEAR(v.norm(), 0.04, 0.002);
  auto report = ReadFile(dir + "/report.json");
  ASSERT_TRUE(report.ok());
  EXPECT_NE(report->find("\"normals_estimated\": true"), std::string::npos) << *report;
}

// A bumpy ball (radius 40 mm +- 10 mm, 6 x 6 bumps) asked for 100 faces: no such mesh follows the points
// within the QA distance (two leaves, ~5 mm), so the command must refuse rather than write it (issue 16:
// a 16-vertex bunny came back with exit 0). The same cloud at the default budget passes.
TEST(MeshCli, AMeshThatFailsItsQaIsAnErrorNamingFileAndCause) {
  const std::string dir = ::testing::TempDir() + "/mesh_cli_qa";
  fs::create_directories(dir);
  PointCloud c;
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0, 1);
  while (c.size() < 8000) {
    Eigen::Vector3d d(g(rng), g(rng), g(rng));
    if (d.norm() < 1e-6) continue;
    d.normalize();
    const double theta = std::acos(d.z()), phi = std::atan2(d.y(), d.x());
    c.points.push_back(d * 0.04 * (1 + 0.25 * std::sin(6 * theta) * std::sin(6 * phi)));
  }
  ASSERT_TRUE(WritePlyPointCloud(dir + "/bumpy.ply", c).ok());
  int rc = RunCloseCap("mesh " + dir + "/bumpy.ply -o " + dir + "/ok.ply --no-trim", dir + "/err_ok.txt");
  ASSERT_EQ(rc, 0) << ReadFile(dir + "/err_ok.txt").value();
  rc = RunCloseCap("mesh " + dir + "/bumpy.ply -o " + dir + "/tiny.ply --no-trim --faces 100 --report " + dir +
                       "/tiny.json",
                   dir + "/err.txt");
  std::string err = ReadFile(dir + "/err.txt").value();
  EXPECT_EQ(rc, 1) << err;
  EXPECT_NE(err.find("bumpy.ply"), std::string::npos) << err;
  EXPECT_NE(err.find("QA failed"), std::string::npos) << err;
  EXPECT_NE(err.find("face budget"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir + "/tiny.ply"));
  auto report = ReadFile(dir + "/tiny.json");  // written anyway: it says why
  ASSERT_TRUE(report.ok());
  EXPECT_NE(report->find("points_far_fraction"), std::string::npos);
}

TEST(MeshCli, MissingInputFailsWithTheFileName) {
  const std::string dir = ::testing::TempDir() + "/mesh_cli_bad";
  fs::create_directories(dir);
  int rc = RunCloseCap("mesh " + dir + "/does_not_exist.ply -o " + dir + "/m.ply", dir + "/err.txt");
  EXPECT_NE(rc, 0);
  std::string err = ReadFile(dir + "/err.txt").value();
  EXPECT_NE(err.find("does_not_exist.ply"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir + "/m.ply"));
}

}  // namespace
}  // namespace closecap
