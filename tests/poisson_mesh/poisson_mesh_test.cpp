// Meshing accuracy against analytic surfaces, mesh invariants (watertight, one
// component, face budget, determinism) and the real merged bunny scans.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include "pipeline/ply/ply.h"
#include "stages/poisson_mesh/poisson_mesh.h"
#include "tests/poisson_mesh/grid_nn.h"

namespace closecap {
namespace {

using Eigen::Vector3d;
using testing::GridNN;

constexpr double kSphereRadius = 0.05;
const Vector3d kBoxHalf(0.03, 0.02, 0.015);  // inner box; the surface is offset by kBoxRound
constexpr double kBoxRound = 0.008;
constexpr double kNoise = 0.0001;  // 0.1 mm along the normal

double SphereSdf(const Vector3d& p) { return p.norm() - kSphereRadius; }

// Closest point on the inner box (clamp) and the signed distance of the offset surface.
double RoundedBoxSdf(const Vector3d& p) {
  Vector3d q = p.cwiseAbs() - kBoxHalf;
  double outside = q.cwiseMax(0.0).norm();
  double inside = std::min(q.maxCoeff(), 0.0);
  return outside + inside - kBoxRound;
}

PointCloud SampleSphere(size_t n, double noise, uint32_t seed, bool with_normals) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  PointCloud c;
  while (c.size() < n) {
    Vector3d d(g(rng), g(rng), g(rng));
    if (d.norm() < 1e-6) continue;
    d.normalize();
    c.points.push_back(d * (kSphereRadius + noise * g(rng)));
    if (with_normals) c.normals.push_back(d);
  }
  return c;
}

PointCloud SampleRoundedBox(size_t n, double noise, uint32_t seed, bool with_normals) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Vector3d outer = kBoxHalf + Vector3d::Constant(kBoxRound);
  std::uniform_real_distribution<double> ux(-outer.x(), outer.x()), uy(-outer.y(), outer.y()),
      uz(-outer.z(), outer.z());
  PointCloud c;
  while (c.size() < n) {
    Vector3d q(ux(rng), uy(rng), uz(rng));
    Vector3d cl = q.cwiseMax(-kBoxHalf).cwiseMin(kBoxHalf);
    Vector3d d = q - cl;
    if (d.norm() < 1e-5) continue;  // inside the inner box
    d.normalize();
    c.points.push_back(cl + d * (kBoxRound + noise * g(rng)));
    if (with_normals) c.normals.push_back(d);
  }
  return c;
}

// Vertices plus area-weighted random points on the faces.
std::vector<Vector3d> SampleMesh(const TriangleMesh& m, size_t n, uint32_t seed) {
  std::vector<double> cum;
  double total = 0;
  for (const auto& f : m.faces) {
    total += 0.5 * (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]).norm();
    cum.push_back(total);
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Vector3d> out = m.vertices;
  for (size_t i = 0; i < n; ++i) {
    size_t fi = std::lower_bound(cum.begin(), cum.end(), u(rng) * total) - cum.begin();
    fi = std::min(fi, m.faces.size() - 1);
    const auto& f = m.faces[fi];
    double a = u(rng), b = u(rng);
    if (a + b > 1) {
      a = 1 - a;
      b = 1 - b;
    }
    out.push_back(m.vertices[f[0]] + a * (m.vertices[f[1]] - m.vertices[f[0]]) +
                  b * (m.vertices[f[2]] - m.vertices[f[0]]));
  }
  return out;
}

struct SurfaceError {
  double chamfer = 0;    // mean of the two directed mean distances
  double hausdorff = 0;  // max of the two directed max distances
};

// Mesh -> surface through the analytic distance; surface -> mesh through dense
// mesh samples (0.3 mm apart, so it overestimates by ~0.1 mm at most on average).
template <typename Sdf>
SurfaceError MeasureError(const TriangleMesh& mesh, Sdf sdf, const PointCloud& clean_surface) {
  std::vector<Vector3d> samples = SampleMesh(mesh, 400000, 7);
  SurfaceError e;
  double sum_a = 0, max_a = 0;
  for (const auto& s : samples) {
    double d = std::abs(sdf(s));
    sum_a += d;
    max_a = std::max(max_a, d);
  }
  GridNN nn(samples, 0.001);
  double sum_b = 0, max_b = 0;
  for (const auto& p : clean_surface.points) {
    double d = nn.Distance(p);
    sum_b += d;
    max_b = std::max(max_b, d);
  }
  e.chamfer = 0.5 * (sum_a / samples.size() + sum_b / clean_surface.size());
  e.hausdorff = std::max(max_a, max_b);
  return e;
}

TEST(PoissonMesh, SphereWithEstimatedNormalsIsAccurateAndWatertight) {
  PointCloud cloud = SampleSphere(20000, kNoise, 1, /*with_normals=*/false);
  PoissonMeshOptions options;
  PoissonMeshReport report;
  auto mesh = PoissonMesh(cloud, options, &report);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  std::cout << report.ToJson() << "\n";
  EXPECT_TRUE(report.normals_estimated);
  EXPECT_TRUE(report.watertight);
  EXPECT_TRUE(IsWatertight(*mesh));
  EXPECT_EQ(CountComponents(*mesh), 1u);
  SurfaceError e = MeasureError(*mesh, SphereSdf, SampleSphere(20000, 0.0, 99, false));
  std::cout << "sphere: chamfer " << e.chamfer * 1e3 << " mm, hausdorff " << e.hausdorff * 1e3 << " mm, "
            << mesh->faces.size() << " faces\n";
  EXPECT_LT(e.chamfer, 0.0015);
  EXPECT_LT(e.hausdorff, 0.006);
}

TEST(PoissonMesh, RoundedBoxWithGivenNormalsIsAccurateAndWatertight) {
  PointCloud cloud = SampleRoundedBox(20000, kNoise, 2, /*with_normals=*/true);
  PoissonMeshReport report;
  auto mesh = PoissonMesh(cloud, PoissonMeshOptions(), &report);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  std::cout << report.ToJson() << "\n";
  EXPECT_FALSE(report.normals_estimated);
  EXPECT_TRUE(IsWatertight(*mesh));
  EXPECT_EQ(CountComponents(*mesh), 1u);
  SurfaceError e = MeasureError(*mesh, RoundedBoxSdf, SampleRoundedBox(20000, 0.0, 98, false));
  std::cout << "rounded box: chamfer " << e.chamfer * 1e3 << " mm, hausdorff " << e.hausdorff * 1e3 << " mm, "
            << mesh->faces.size() << " faces\n";
  EXPECT_LT(e.chamfer, 0.0015);
  EXPECT_LT(e.hausdorff, 0.006);
}

// The local isovalue (local_iso_radius, the poisson_mesh stage's setting) on a uniformly thin plate:
// 4 mm thick (a 1 mm inner box rounded by 1.5 mm), sampled about every 1.5 mm like a scan cloud. A
// uniform part gains nothing (its local isovalue is the global one; the gain is on a thin part of a
// thick object, the s01 cup's handle: tests/object_stages), but must lose nothing either: measured
// Chamfer 0.171 / 0.170 mm, Hausdorff 2.00 / 2.00 mm (global / local); asserted within 5 %.
TEST(PoissonMesh, LocalIsovalueLosesNothingOnAUniformThinPlate) {
  const Vector3d half(0.03, 0.02, 0.0005);
  const double round = 0.0015;
  auto sdf = [&](const Vector3d& p) {
    Vector3d q = p.cwiseAbs() - half;
    return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - round;
  };
  auto sample = [&](size_t n, double noise, uint32_t seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    Vector3d outer = half + Vector3d::Constant(round);
    std::uniform_real_distribution<double> ux(-outer.x(), outer.x()), uy(-outer.y(), outer.y()),
        uz(-outer.z(), outer.z());
    PointCloud c;
    while (c.size() < n) {
      Vector3d q(ux(rng), uy(rng), uz(rng));
      Vector3d cl = q.cwiseMax(-half).cwiseMin(half);
      Vector3d d = q - cl;
      if (d.norm() < 1e-5) continue;
      d.normalize();
      c.points.push_back(cl + d * (round + noise * g(rng)));
      c.normals.push_back(d);
    }
    return c;
  };
  PointCloud cloud = sample(1400, kNoise, 5);
  SurfaceError err[2];
  for (int local = 0; local < 2; ++local) {
    PoissonMeshOptions o;
    o.local_iso_radius = local ? 10.0 : 0.0;
    PoissonMeshReport report;
    auto mesh = PoissonMesh(cloud, o, &report);
    ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
    EXPECT_TRUE(report.watertight);
    err[local] = MeasureError(*mesh, sdf, sample(20000, 0.0, 97));
    std::cout << (local ? "local" : "global") << " isovalue: thin plate chamfer " << err[local].chamfer * 1e3
              << " mm, hausdorff " << err[local].hausdorff * 1e3 << " mm, " << mesh->faces.size() << " faces\n";
  }
  EXPECT_LT(err[1].chamfer, 1.05 * err[0].chamfer);
  EXPECT_LT(err[1].hausdorff, 1.05 * err[0].hausdorff);
  EXPECT_LT(err[1].hausdorff, 0.0025);
}

TEST(PoissonMesh, NormalsOrientedTowardsSensorPositions) {
  PointCloud cloud = SampleSphere(12000, kNoise, 11, /*with_normals=*/false);
  PoissonMeshOptions options;
  for (int i = 0; i < 6; ++i) {  // sensors around the object, as in a scan
    Vector3d s = Vector3d::Zero();
    s[i / 2] = (i % 2 ? -0.3 : 0.3);
    options.sensor_positions.push_back(s);
  }
  PoissonMeshReport report;
  auto mesh = PoissonMesh(cloud, options, &report);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  EXPECT_TRUE(report.normals_estimated);
  EXPECT_EQ(report.unoriented_dropped, 0u);
  EXPECT_TRUE(IsWatertight(*mesh));
  SurfaceError e = MeasureError(*mesh, SphereSdf, SampleSphere(20000, 0.0, 96, false));
  std::cout << "sphere, sensor-oriented normals: chamfer " << e.chamfer * 1e3 << " mm, hausdorff "
            << e.hausdorff * 1e3 << " mm\n";
  EXPECT_LT(e.chamfer, 0.0015);
  EXPECT_LT(e.hausdorff, 0.006);
}

TEST(PoissonMesh, FaceBudgetIsRespectedAndMeshStaysWatertight) {
  PointCloud cloud = SampleSphere(20000, kNoise, 3, true);
  PoissonMeshOptions options;
  options.max_faces = 600;
  PoissonMeshReport report;
  auto mesh = PoissonMesh(cloud, options, &report);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  EXPECT_GT(report.faces_after_component, 1000u);  // otherwise the test proves nothing
  EXPECT_LE(mesh->faces.size(), 600u);
  EXPECT_GE(mesh->faces.size(), 500u);
  EXPECT_TRUE(IsWatertight(*mesh));
  SurfaceError e = MeasureError(*mesh, SphereSdf, SampleSphere(20000, 0.0, 97, false));
  std::cout << "decimated sphere: " << mesh->faces.size() << " faces, chamfer " << e.chamfer * 1e3
            << " mm, hausdorff " << e.hausdorff * 1e3 << " mm\n";
  EXPECT_LT(e.chamfer, 0.0015);
}

// An octahedron (closed, 8 faces) of the given radius and centre.
void AddOctahedron(TriangleMesh* m, const Vector3d& c, double r) {
  int b = static_cast<int>(m->vertices.size());
  for (int k = 0; k < 3; ++k)
    for (double s : {r, -r}) {
      Vector3d v = c;
      v[k] += s;
      m->vertices.push_back(v);
    }
  // Vertices: 0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z.
  const int f[8][3] = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  for (const auto& t : f) m->faces.emplace_back(b + t[0], b + t[1], b + t[2]);
}

TEST(PoissonMesh, KeepsTheComponentCoveringTheDataNotTheLargest) {
  TriangleMesh mesh;
  AddOctahedron(&mesh, Vector3d(0, 0, 0), 0.05);    // the object
  AddOctahedron(&mesh, Vector3d(0, 0, 0), 0.20);    // a spurious shell around it, larger
  AddOctahedron(&mesh, Vector3d(0.5, 0, 0), 0.01);  // a small blob elsewhere
  ASSERT_TRUE(IsWatertight(mesh));
  ASSERT_EQ(CountComponents(mesh), 3u);
  // Data: the inner octahedron's face centroids and vertices.
  std::vector<Vector3d> data(mesh.vertices.begin(), mesh.vertices.begin() + 6);
  for (int i = 0; i < 8; ++i) {
    const auto& f = mesh.faces[i];
    data.push_back((mesh.vertices[f[0]] + mesh.vertices[f[1]] + mesh.vertices[f[2]]) / 3.0);
  }
  EXPECT_EQ(KeepComponentNearData(&mesh, data, 0.005), 3u);
  EXPECT_EQ(CountComponents(mesh), 1u);
  ASSERT_EQ(mesh.vertices.size(), 6u);
  for (const auto& v : mesh.vertices) EXPECT_NEAR(v.norm(), 0.05, 1e-12);
  EXPECT_TRUE(IsWatertight(mesh));
}

TEST(PoissonMesh, PipelineOutputHasOneComponent) {
  // Two separate spheres: whatever CGAL finds, only the data's best component stays.
  PointCloud big = SampleSphere(8000, kNoise, 4, true);
  PointCloud small = SampleSphere(1500, kNoise, 5, true);
  PointCloud cloud = big;
  for (size_t i = 0; i < small.size(); ++i) {
    cloud.points.push_back(small.points[i] * 0.3 + Vector3d(0.15, 0, 0));
    cloud.normals.push_back(small.normals[i]);
  }
  PoissonMeshReport report;
  auto one = PoissonMesh(cloud, PoissonMeshOptions(), &report);
  ASSERT_TRUE(one.ok()) << one.status().ToString();
  EXPECT_GE(report.components, 1u);
  EXPECT_EQ(CountComponents(*one), 1u);
  EXPECT_TRUE(IsWatertight(*one));
  double worst = 0;
  for (const auto& v : one->vertices) worst = std::max(worst, std::abs(SphereSdf(v)));
  EXPECT_LT(worst, 0.003) << "the kept component is not the big sphere";
}

TEST(PoissonMesh, TrimmingOpensTheSurfaceWhereThereIsNoData) {
  // Upper hemisphere only: Poisson closes the bottom; trimming removes it.
  PointCloud full = SampleSphere(16000, kNoise, 6, true);
  PointCloud half;
  for (size_t i = 0; i < full.size(); ++i) {
    if (full.points[i].z() < 0) continue;
    half.points.push_back(full.points[i]);
    half.normals.push_back(full.normals[i]);
  }
  PoissonMeshOptions options;
  PoissonMeshReport closed_report, trimmed_report;
  auto closed = PoissonMesh(half, options, &closed_report);
  ASSERT_TRUE(closed.ok()) << closed.status().ToString();
  EXPECT_TRUE(closed_report.watertight);
  options.trim = true;
  auto trimmed = PoissonMesh(half, options, &trimmed_report);
  ASSERT_TRUE(trimmed.ok()) << trimmed.status().ToString();
  EXPECT_FALSE(trimmed_report.watertight);
  EXPECT_FALSE(IsWatertight(*trimmed));
  EXPECT_LT(trimmed->faces.size(), closed->faces.size());
  double lowest = 1;
  for (const auto& v : trimmed->vertices) lowest = std::min(lowest, v.z());
  // Faces are kept when their centroid is within 4 spacings of the data.
  EXPECT_GT(lowest, -5 * trimmed_report.spacing - 0.002);
}

TEST(PoissonMesh, OutputBytesAreDeterministic) {
  PointCloud cloud = SampleRoundedBox(6000, kNoise, 8, false);
  cloud.colors.resize(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i)
    cloud.colors[i] = {static_cast<uint8_t>(i % 251), static_cast<uint8_t>(i % 13), 200};
  PoissonMeshOptions options;
  options.max_faces = 800;
  auto a = PoissonMesh(cloud, options);
  auto b = PoissonMesh(cloud, options);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->colors.size(), a->vertices.size());
  EXPECT_EQ(a->vertices.size(), b->vertices.size());
  EXPECT_EQ(a->faces.size(), b->faces.size());
  EXPECT_TRUE(EncodePlyMesh(*a) == EncodePlyMesh(*b)) << "two runs gave different PLY bytes";

}

TEST(PoissonMesh, RejectsBadInputAndOptions) {
  PointCloud few = SampleSphere(50, 0.0, 9, false);
  auto r = PoissonMesh(few, PoissonMeshOptions());
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("at least 100"), std::string::npos) << r.status().ToString();
  PoissonMeshOptions bad;
  bad.sm_angle = 45;
  EXPECT_FALSE(bad.Check().ok());
  bad = PoissonMeshOptions();
  bad.max_faces = 10;
  EXPECT_FALSE(bad.Check().ok());
}

TEST(PoissonMesh, PlyRoundTrip) {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.faces = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  m.colors = {{{1, 2, 3}}, {{4, 5, 6}}, {{7, 8, 9}}, {{10, 11, 12}}};
  EXPECT_TRUE(IsWatertight(m));
  std::string path = ::testing::TempDir() + "/tetra.ply";
  ASSERT_TRUE(WritePlyMesh(path, m).ok());
  auto back = ReadPlyMesh(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->faces.size(), 4u);
  EXPECT_EQ(back->colors[3], m.colors[3]);
  EXPECT_TRUE(EncodePlyMesh(*back) == EncodePlyMesh(m));
  m.faces.pop_back();
  EXPECT_FALSE(IsWatertight(m));
}

// --- real data: the Stanford bunny scans merged with bun.conf ---------------

Result<PointCloud> LoadMergedBunny(const std::string& dir) {
  std::ifstream conf(dir + "/bun.conf");
  if (!conf) return NotFound(dir + "/bun.conf missing");
  PointCloud merged;
  std::string line;
  int loaded = 0;
  while (std::getline(conf, line)) {
    std::istringstream ls(line);
    std::string kw, file;
    double tx, ty, tz, qx, qy, qz, qw;
    if (!(ls >> kw) || kw != "bmesh") continue;
    ls >> file >> tx >> ty >> tz >> qx >> qy >> qz >> qw;
    if (!std::ifstream(dir + "/" + file)) continue;  // only some scans are shipped
    auto scan = ReadPlyPointCloud(dir + "/" + file);
    if (!scan.ok()) return scan.status();
    // CONF_CONVENTION.txt: p_common = R(q)^T * p_scan + t.
    Eigen::Matrix3d rt = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix().transpose();
    for (const auto& p : scan->points) merged.points.push_back(rt * p + Vector3d(tx, ty, tz));
    ++loaded;
  }
  // tests/data ships bun000, bun045 and bun090 of the scans bun.conf lists.
  if (loaded < 3) return NotFound("fewer than the three shipped bunny scans in " + dir);
  return merged;
}

TEST(PoissonMesh, MergedBunnyScansGiveAWatertightMeshCloseToThePoints) {
  const std::string dir = std::string(CLOSECAP_SHARED_DATA) + "/bunny_scans";
  ASSERT_TRUE(std::ifstream(dir + "/bun.conf")) << "test data missing: " << dir << "/bun.conf";
  auto cloud = LoadMergedBunny(dir);
  ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
  PoissonMeshOptions options;
  options.max_points = 40000;  // keeps the test well under a minute on a loaded 2-core machine
  PoissonMeshReport report;
  auto mesh = PoissonMesh(*cloud, options, &report);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  std::cout << report.ToJson() << "\n";
  EXPECT_TRUE(report.normals_estimated);
  EXPECT_LT(report.meshed_points, cloud->size());  // downsampled
  EXPECT_TRUE(IsWatertight(*mesh));
  EXPECT_EQ(CountComponents(*mesh), 1u);
  GridNN nn(cloud->points, 0.002);
  std::vector<double> d;
  for (const auto& s : SampleMesh(*mesh, 100000, 3)) d.push_back(nn.Distance(s));
  double median = testing::Median(d);
  std::cout << "bunny: " << cloud->size() << " points, mesh-to-points median " << median * 1e3 << " mm\n";
  EXPECT_LT(median, 0.001);
}

}  // namespace
}  // namespace closecap
