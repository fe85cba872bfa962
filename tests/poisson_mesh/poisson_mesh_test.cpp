// Meshing accuracy against analytic surfaces, mesh invariants (watertight, one component, face budget,
// determinism), QA failures as errors, the floor cap against a known true surface, and the real merged
// bunny scans.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include <tbb/global_control.h>

#include "pipeline/ply/ply.h"
#include "stages/poisson_mesh/poisson_mesh.h"
#include "tests/poisson_mesh/bunny_scans.h"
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
    o.method = PoissonMethod::kDelaunay;  // the local isovalue is the Delaunay path's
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
  // The small sphere's points (16 % of the input) are dropped on purpose here; at the default QA
  // (at most 5 % of the points off the mesh) that is an error, since the mesh no longer represents them.
  auto refused = PoissonMesh(cloud, PoissonMeshOptions());
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("QA failed: 15.8 % of the 9500 input points"), std::string::npos)
      << refused.status().ToString();
  PoissonMeshOptions options;
  options.qa_max_far_fraction = 0.2;
  PoissonMeshReport report;
  auto one = PoissonMesh(cloud, options, &report);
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

// Same input, same bytes: twice in one process, for both methods, and with one worker thread against
// the default pool (the library's parallel loops compute each element on its own).
TEST(PoissonMesh, OutputBytesAreDeterministic) {
  PointCloud cloud = SampleRoundedBox(6000, kNoise, 8, false);
  cloud.colors.resize(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i)
    cloud.colors[i] = {static_cast<uint8_t>(i % 251), static_cast<uint8_t>(i % 13), 200};
  for (PoissonMethod method : {PoissonMethod::kOctree, PoissonMethod::kDelaunay}) {
    PoissonMeshOptions options;
    options.method = method;
    options.max_faces = 800;
    auto a = PoissonMesh(cloud, options);
    auto b = PoissonMesh(cloud, options);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->colors.size(), a->vertices.size());
    EXPECT_EQ(a->vertices.size(), b->vertices.size());
    EXPECT_EQ(a->faces.size(), b->faces.size());
    EXPECT_TRUE(EncodePlyMesh(*a) == EncodePlyMesh(*b)) << "two runs gave different PLY bytes";
    Result<TriangleMesh> c = InvalidArgument("not run");
    {
      tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
      c = PoissonMesh(cloud, options);
    }
    ASSERT_TRUE(c.ok());
    EXPECT_TRUE(EncodePlyMesh(*a) == EncodePlyMesh(*c)) << "one thread gave different PLY bytes";
  }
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

// --- QA: a reconstruction that does not follow its input is an error --------------------------------

TEST(PoissonMesh, PointToMeshDistancesAreExact) {
  TriangleMesh m;
  AddOctahedron(&m, Vector3d(0, 0, 0), 1.0);
  // Face (+x, +y, +z) has the plane x + y + z = 1: distance of (t, t, t) is |3t - 1| / sqrt(3).
  std::vector<Vector3d> q = {Vector3d(0.5, 0.5, 0.5), Vector3d(0.2, 0.2, 0.2), Vector3d(3, 0, 0), Vector3d(0, 0, 0)};
  auto d = PointToMeshDistances(m, q, 10.0);
  EXPECT_NEAR(d[0], 0.5 / std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(d[1], 0.4 / std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(d[2], 2.0, 1e-12);  // nearest point: the vertex (1, 0, 0)
  EXPECT_NEAR(d[3], 1.0 / std::sqrt(3.0), 1e-12);
  EXPECT_DOUBLE_EQ(PointToMeshDistances(m, {Vector3d(50, 0, 0)}, 5.0)[0], 5.0);  // capped
}

TEST(PoissonMesh, DerivedResolutionFollowsThePointSpacing) {
  // The same sphere sampled at two densities: the leaf follows the spacing, not the object's size.
  PoissonMeshReport sparse, dense;
  ASSERT_TRUE(PoissonMesh(SampleSphere(5000, kNoise, 23, true), PoissonMeshOptions(), &sparse).ok());
  ASSERT_TRUE(PoissonMesh(SampleSphere(80000, kNoise, 24, true), PoissonMeshOptions(), &dense).ok());
  std::cout << "5k points: spacing " << sparse.spacing * 1e3 << " mm, depth " << sparse.depth << ", leaf "
            << sparse.leaf * 1e3 << " mm; 80k: spacing " << dense.spacing * 1e3 << " mm, depth " << dense.depth
            << ", leaf " << dense.leaf * 1e3 << " mm\n";
  for (const auto* r : {&sparse, &dense}) {
    EXPECT_GE(r->leaf, r->spacing);  // not finer than the sampling...
    EXPECT_LT(r->leaf, 2 * r->spacing);  // ... and within one octree level of it
  }
  EXPECT_EQ(dense.depth, sparse.depth + 2);  // 16 x the points: spacing / 4, two levels
  EXPECT_NEAR(sparse.noise, kNoise, 0.5 * kNoise);
}

// --- the floor cap: only where the object meets the floor -------------------------------------------

// A "table animal": a sphere body (radius 30 mm, bottom 15 mm above the floor) on four cylindrical legs
// (radius 9 mm, gaps of 18 mm between them) standing on the floor z = 0. The true surface is known (min of the primitives' exact
// distances: exact outside, which is where a wrong cap lies). The scan sees what a Kinect circling it
// at 30 deg elevation sees (8 views, occlusion by sphere tracing), with 0.3 mm noise: not the feet's
// soles, not the belly's underside.
struct TableAnimal {
  static constexpr double kBody = 0.030, kBodyZ = 0.045, kLeg = 0.009, kLegTop = 0.035;
  std::vector<Vector3d> legs = {{0.018, 0.018, 0}, {-0.018, 0.018, 0}, {0.018, -0.018, 0}, {-0.018, -0.018, 0}};
  double Sphere(const Vector3d& p) const { return (p - Vector3d(0, 0, kBodyZ)).norm() - kBody; }
  double Leg(const Vector3d& p, const Vector3d& c) const {
    const double dr = Eigen::Vector2d(p.x() - c.x(), p.y() - c.y()).norm() - kLeg;
    const double dz = std::max(-p.z(), p.z() - kLegTop);
    return std::min(std::max(dr, dz), 0.0) + Eigen::Vector2d(std::max(dr, 0.0), std::max(dz, 0.0)).norm();
  }
  double Sdf(const Vector3d& p) const {
    double d = Sphere(p);
    for (const auto& c : legs) d = std::min(d, Leg(p, c));
    return d;
  }
  Vector3d Normal(const Vector3d& p) const {
    const double h = 1e-5;
    Vector3d g(Sdf(p + Vector3d(h, 0, 0)) - Sdf(p - Vector3d(h, 0, 0)), Sdf(p + Vector3d(0, h, 0)) - Sdf(p - Vector3d(0, h, 0)),
               Sdf(p + Vector3d(0, 0, h)) - Sdf(p - Vector3d(0, 0, h)));
    return g.normalized();
  }
};

// Surface samples about `spacing` apart (area-weighted over the primitives, kept where they are on the
// union's boundary), optionally only those a sensor sees.
PointCloud SampleTableAnimal(const TableAnimal& t, double spacing, double noise, bool visible_only, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 1);
  std::vector<Vector3d> views;
  for (int k = 0; k < 8; ++k) {
    const double a = 2 * M_PI * (k + 0.5) / 8, el = 30 * M_PI / 180, r = 0.6;
    views.emplace_back(r * std::cos(el) * std::cos(a), r * std::cos(el) * std::sin(a), r * std::sin(el));
  }
  auto seen = [&](const Vector3d& p, const Vector3d& n) {
    for (const auto& v : views) {
      const Vector3d d = (v - p).normalized();
      if (n.dot(d) < 0.1) continue;
      double s = 0.002;
      bool blocked = false;
      while (s < (v - p).norm()) {
        const double h = t.Sdf(p + s * d);
        if (h < 1e-4) {
          blocked = true;
          break;
        }
        s += h;
      }
      if (!blocked) return true;
    }
    return false;
  };
  PointCloud c;
  auto keep = [&](const Vector3d& p) {
    if (std::abs(t.Sdf(p)) > 1e-7 || p.z() < 0) return;  // inside another primitive
    const Vector3d n = t.Normal(p);
    if (visible_only && (p.z() < 1e-6 || !seen(p, n))) return;  // the soles touch the floor
    c.points.push_back(p + n * noise * g(rng));
    c.normals.push_back(n);
  };
  const double per_area = 1.0 / (spacing * spacing);
  const size_t n_sphere = static_cast<size_t>(4 * M_PI * TableAnimal::kBody * TableAnimal::kBody * per_area);
  for (size_t i = 0; i < n_sphere; ++i) {
    Vector3d d(g(rng), g(rng), g(rng));
    keep(Vector3d(0, 0, TableAnimal::kBodyZ) + d.normalized() * TableAnimal::kBody);
  }
  for (const auto& leg : t.legs) {
    const size_t n_side = static_cast<size_t>(2 * M_PI * TableAnimal::kLeg * TableAnimal::kLegTop * per_area);
    for (size_t i = 0; i < n_side; ++i) {
      const double a = 2 * M_PI * u(rng);
      keep(leg + Vector3d(TableAnimal::kLeg * std::cos(a), TableAnimal::kLeg * std::sin(a), TableAnimal::kLegTop * u(rng)));
    }
    const size_t n_disk = static_cast<size_t>(M_PI * TableAnimal::kLeg * TableAnimal::kLeg * per_area);
    for (size_t i = 0; i < n_disk; ++i) {
      const double a = 2 * M_PI * u(rng), r = TableAnimal::kLeg * std::sqrt(u(rng));
      keep(leg + Vector3d(r * std::cos(a), r * std::sin(a), 0));
    }
  }
  return c;
}

struct OffSurface {
  double area_fraction_over_5mm = 0;  // of the mesh area, by 200k area-weighted samples
  double max = 0;
  double floor_cap_area_fraction = 0;  // mesh area within 1 mm of the floor (either side)
};

template <typename Sdf>
OffSurface MeasureOffSurface(const TriangleMesh& mesh, Sdf sdf) {
  std::vector<Vector3d> s = SampleMesh(mesh, 200000, 5);
  s.erase(s.begin(), s.begin() + mesh.vertices.size());  // area-weighted samples only
  OffSurface o;
  size_t far = 0, floor = 0;
  for (const auto& p : s) {
    const double d = std::abs(sdf(p));
    if (d > 0.005) ++far;
    if (std::abs(p.z()) < 0.001) ++floor;
    o.max = std::max(o.max, d);
  }
  o.area_fraction_over_5mm = static_cast<double>(far) / s.size();
  o.floor_cap_area_fraction = static_cast<double>(floor) / s.size();
  return o;
}

PoissonMeshOptions FloorCapOptions() {
  PoissonMeshOptions o;
  o.floor_cap = true;
  o.floor_z = 0;
  return o;
}

// The cap closes the four soles and leaves the belly alone. The "before" is the previous rule, one
// convex hull around every near-floor point (floor_cap_link = 1 m joins all contacts into one), which
// put a 50 mm square on the floor under a belly 15 mm up. Measured: one hull 0.137 of the area > 5 mm
// off, max 15.5 mm; per contact 0.000, max 2.7 mm. Asserted: per contact < 1 % of the area and < 5 mm
// (the band is max(3 spacings, 4 noise) = 4.5 mm, and noise 0.3 mm), and the one-hull rule is worse by
// far (so the test can fail).
TEST(PoissonMeshFloorCap, ClosesOnlyWhereTheObjectMeetsTheFloor) {
  TableAnimal t;
  PointCloud scan = SampleTableAnimal(t, 0.0015, 0.0003, /*visible_only=*/true, 31);
  size_t low = 0;
  for (const auto& p : scan.points) low += p.z() < 0.004;
  ASSERT_GT(low, 50u) << "the simulated scan must see the legs down to the floor";
  PoissonMeshOptions per_contact = FloorCapOptions();
  PoissonMeshOptions one_hull = FloorCapOptions();
  one_hull.floor_cap_link = 1.0;
  PoissonMeshReport r1, r2;
  auto m1 = PoissonMesh(scan, per_contact, &r1);
  auto m2 = PoissonMesh(scan, one_hull, &r2);
  ASSERT_TRUE(m1.ok()) << m1.status().ToString();
  ASSERT_TRUE(m2.ok()) << m2.status().ToString();
  auto sdf = [&](const Vector3d& p) { return t.Sdf(p); };
  OffSurface a = MeasureOffSurface(*m1, sdf), b = MeasureOffSurface(*m2, sdf);
  std::printf("table animal (%zu points, spacing %.2f mm): per contact %zu cap points, %.3f of the area > 5 mm off, "
              "max %.1f mm, %.3f on the floor; one hull %zu cap points, %.3f > 5 mm, max %.1f mm, %.3f on the floor\n",
              scan.size(), r1.spacing * 1e3, r1.floor_cap_points, a.area_fraction_over_5mm, a.max * 1e3,
              a.floor_cap_area_fraction, r2.floor_cap_points, b.area_fraction_over_5mm, b.max * 1e3,
              b.floor_cap_area_fraction);
  EXPECT_TRUE(r1.watertight);
  EXPECT_GT(r1.floor_cap_points, 0u);
  EXPECT_LT(a.area_fraction_over_5mm, 0.01);
  EXPECT_LT(a.max, 0.005);
  EXPECT_GT(b.area_fraction_over_5mm, 5 * a.area_fraction_over_5mm + 0.02);
  // The soles are closed on the floor: 4 discs of 7 mm are 0.034 of the true area; with no cap Poisson
  // rounds them off above the floor.
  EXPECT_GT(a.floor_cap_area_fraction, 0.015);
}

// A solid base (a can, radius 30 mm, 60 mm high) still gets its whole bottom closed on the floor.
TEST(PoissonMeshFloorCap, ClosesTheWholeBaseOfASolidObject) {
  const double R = 0.03, H = 0.06;
  auto sdf = [&](const Vector3d& p) {
    const double dr = Eigen::Vector2d(p.x(), p.y()).norm() - R, dz = std::max(-p.z(), p.z() - H);
    return std::min(std::max(dr, dz), 0.0) + Eigen::Vector2d(std::max(dr, 0.0), std::max(dz, 0.0)).norm();
  };
  std::mt19937 rng(41);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 1);
  PointCloud c;  // side and top seen, the bottom not
  for (int i = 0; i < 8000; ++i) {
    const double a = 2 * M_PI * u(rng);
    const Vector3d n(std::cos(a), std::sin(a), 0);
    c.points.push_back(Vector3d(R * n.x(), R * n.y(), H * u(rng)) + n * 0.0003 * g(rng));
    c.normals.push_back(n);
  }
  for (int i = 0; i < 2800; ++i) {
    const double a = 2 * M_PI * u(rng), r = R * std::sqrt(u(rng));
    c.points.emplace_back(r * std::cos(a), r * std::sin(a), H + 0.0003 * g(rng));
    c.normals.emplace_back(0, 0, 1);
  }
  PoissonMeshReport r;
  auto m = PoissonMesh(c, FloorCapOptions(), &r);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  OffSurface o = MeasureOffSurface(*m, sdf);
  std::printf("can: %zu cap points, %.3f of the area > 5 mm off, max %.1f mm, %.3f on the floor\n", r.floor_cap_points,
              o.area_fraction_over_5mm, o.max * 1e3, o.floor_cap_area_fraction);
  EXPECT_TRUE(r.watertight);
  EXPECT_LT(o.area_fraction_over_5mm, 0.005);
  // The bottom disc is 0.167 of the can's area; it lies on the floor but for the rounded rim (~ a leaf).
  EXPECT_GT(o.floor_cap_area_fraction, 0.12);
}

// A pen on its side touches the floor along a line: no contact is 15 mm wide, no cap.
TEST(PoissonMeshFloorCap, NoCapUnderANarrowContact) {
  PointCloud c;
  std::mt19937 rng(43);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 6000; ++i) {
    const double a = 2 * M_PI * u(rng), x = 0.14 * (u(rng) - 0.5);
    const Vector3d n(0, std::cos(a), std::sin(a));
    c.points.push_back(Vector3d(x, 0, 0.005) + 0.005 * n);
    c.normals.push_back(n);
  }
  EXPECT_TRUE(FloorCapPoints(c, FloorCapOptions()).points.empty());
}

// --- real data: the Stanford bunny scans merged with bun.conf ---------------

// Accuracy against the input points (the truth we have for real scans), at the defaults. Open3D's
// depth-8 screened Poisson + density trim on this very cloud (bench/poisson_mesh, same metric):
// points -> mesh mean 0.0693 mm, max 8.36 mm, not watertight. Ours measured 0.0633 mm, 6.77 mm,
// watertight. Asserted: at least as accurate as Open3D (mean <= 0.0693 mm, max <= 8.36 mm); 99 % of
// the points within the QA distance (two leaves, 1.34 mm); closed, one component.
TEST(PoissonMesh, MergedBunnyScansAtLeastAsAccurateAsOpen3d) {
  const std::string dir = std::string(CLOSECAP_SHARED_DATA) + "/bunny_scans";
  ASSERT_TRUE(std::ifstream(dir + "/bun.conf")) << "test data missing: " << dir << "/bun.conf";
  auto cloud = testing::LoadMergedBunnyScans(dir);
  ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
  PoissonMeshReport report;
  auto mesh = PoissonMesh(*cloud, PoissonMeshOptions(), &report);
  ASSERT_TRUE(mesh.ok()) << mesh.status().ToString();
  std::cout << report.ToJson() << "\n";
  EXPECT_EQ(report.depth, 8);  // leaf 0.67 mm for a 0.59 mm spacing
  EXPECT_TRUE(IsWatertight(*mesh));
  EXPECT_EQ(CountComponents(*mesh), 1u);
  const std::vector<double> d = PointToMeshDistances(*mesh, cloud->points, 0.05);
  double sum = 0, mx = 0;
  for (double x : d) {
    sum += x;
    mx = std::max(mx, x);
  }
  std::printf("bunny: %zu points, points -> mesh mean %.4f mm, max %.2f mm, %zu vertices, %.1f s\n", cloud->size(),
              sum / d.size() * 1e3, mx * 1e3, mesh->vertices.size(), report.time_total);
  EXPECT_LE(sum / d.size(), 0.0693e-3);
  EXPECT_LE(mx, 8.36e-3);
  EXPECT_LT(report.points_far_fraction, 0.01);

  // QA: a face budget far too small for the bunny (200 faces, as `closecap mesh --faces 200`) gives a
  // mesh that no longer follows the points. It is an error naming the cause, not a mesh.
  PoissonMeshOptions tiny;
  tiny.max_faces = 200;
  PoissonMeshReport tiny_report;
  auto r = PoissonMesh(*cloud, tiny, &tiny_report);
  std::printf("bunny at 200 faces: %.3f of the points beyond %.2f mm, max %.2f mm\n", tiny_report.points_far_fraction,
              tiny_report.qa_distance * 1e3, tiny_report.points_to_mesh_max * 1e3);
  ASSERT_FALSE(r.ok()) << "a mesh came back";
  EXPECT_NE(r.status().message().find("QA failed"), std::string::npos) << r.status().ToString();
  EXPECT_NE(r.status().message().find("face budget"), std::string::npos) << r.status().ToString();
}

}  // namespace
}  // namespace closecap
