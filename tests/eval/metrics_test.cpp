// Every metric on cases whose answer is known in closed form.
#include <gtest/gtest.h>

#include "pipeline/eval/metrics.h"

namespace closecap::eval {
namespace {

constexpr double kDeg = M_PI / 180.0;

TriangleMesh UnitCube() { return MakeBox(Vec3(0.5, 0.5, 0.5)).Transformed(Rigid3(Quat::Identity(), Vec3(0.5, 0.5, 0.5))); }

TEST(Mesh, PrimitivesAreClosedAndOutward) {
  for (const TriangleMesh& m : {UnitCube(), MakeIcosphere(1.0, 3), MakeCylinder(0.5, 1.0, 64)}) {
    WatertightReport w = CheckWatertight(m);
    EXPECT_TRUE(w.watertight());
    EXPECT_TRUE(w.consistently_oriented());
    EXPECT_GT(m.Volume(), 0);
  }
  EXPECT_NEAR(UnitCube().Volume(), 1.0, 1e-12);
  EXPECT_NEAR(UnitCube().SurfaceArea(), 6.0, 1e-12);
  // Icosphere with 5 subdivisions: area within 0.3 % of 4 pi.
  EXPECT_NEAR(MakeIcosphere(1.0, 5).SurfaceArea() / (4 * M_PI), 1.0, 3e-3);
  EXPECT_NEAR(MakeCylinder(0.5, 1.0, 256).Volume() / (M_PI * 0.25 * 2.0), 1.0, 1e-3);
}

TEST(Mesh, SamplingIsUniformAndDeterministic) {
  TriangleMesh cube = UnitCube();
  std::vector<int> face;
  auto a = SampleSurface(cube, 60000, 5, &face);
  auto b = SampleSurface(cube, 60000, 5);
  ASSERT_EQ(a.size(), 60000u);
  for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]);
  // Each of the 12 equal-area triangles gets 1/12 of the samples (5000 +- 4 sigma = +- 270).
  std::vector<int> count(12, 0);
  for (int f : face) ++count[f];
  for (int c : count) EXPECT_NEAR(c, 5000, 270);
  // Samples lie on the surface.
  TriangleTree tree(cube);
  for (size_t i = 0; i < 1000; ++i) EXPECT_LT(tree.Closest(a[i]).distance, 1e-12);
}

TEST(TriangleTree, ClosestPointMatchesBruteForce) {
  TriangleMesh m = MakeIcosphere(0.3, 3);
  TriangleTree tree(m);
  auto pts = SampleSurface(MakeBox(Vec3(0.5, 0.4, 0.6)), 500, 3);
  for (const Vec3& p : pts) {
    double best = 1e9;
    for (int f = 0; f < static_cast<int>(m.faces.size()); ++f)
      best = std::min(best, (ClosestPointOnTriangle(p, m.Corner(f, 0), m.Corner(f, 1), m.Corner(f, 2)) - p).norm());
    EXPECT_NEAR(tree.Closest(p).distance, best, 1e-12);
  }
  // Regions of the triangle: vertex, edge, face.
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
  EXPECT_LT((ClosestPointOnTriangle(Vec3(-1, -1, 0), a, b, c) - a).norm(), 1e-12);
  EXPECT_LT((ClosestPointOnTriangle(Vec3(0.5, -1, 2), a, b, c) - Vec3(0.5, 0, 0)).norm(), 1e-12);
  EXPECT_LT((ClosestPointOnTriangle(Vec3(1, 1, 0), a, b, c) - Vec3(0.5, 0.5, 0)).norm(), 1e-12);
  EXPECT_LT((ClosestPointOnTriangle(Vec3(0.2, 0.3, -4), a, b, c) - Vec3(0.2, 0.3, 0)).norm(), 1e-12);
}

TEST(PoseMetrics, KnownErrors) {
  std::vector<Rigid3> truth, est;
  for (int i = 0; i < 4; ++i) {
    Rigid3 t(Quat(Eigen::AngleAxisd(0.3 * i, Vec3(1, 2, 3).normalized())), Vec3(i, 0, 0));
    truth.push_back(t);
    // Position off by (0.03, 0.04, 0): 5 cm; rotation off by 10 deg about a local axis.
    est.push_back(Rigid3(t.rotation * Quat(Eigen::AngleAxisd(10 * kDeg, Vec3::UnitZ())),
                         t.translation + Vec3(0.03, 0.04, 0)));
  }
  auto e = ComparePoses(est, truth);
  ASSERT_TRUE(e.ok());
  EXPECT_NEAR(e->rms_position_m, 0.05, 1e-12);
  EXPECT_NEAR(e->max_position_m, 0.05, 1e-12);
  EXPECT_NEAR(e->mean_rotation_deg, 10.0, 1e-9);
  EXPECT_NEAR(e->max_rotation_deg, 10.0, 1e-9);
  est[0].rotation = truth[0].rotation;  // errors 0, 10, 10, 10 -> rms sqrt(300/4)
  e = ComparePoses(est, truth);
  EXPECT_NEAR(e->rms_rotation_deg, std::sqrt(75.0), 1e-9);
  EXPECT_NEAR(e->mean_rotation_deg, 7.5, 1e-9);
  EXPECT_FALSE(ComparePoses(est, {}).ok());
  std::vector<Vec3> p = {Vec3(0, 0, 0), Vec3(1, 1, 1)}, q = {Vec3(0, 0, 1), Vec3(1, 1, 4)};  // errors 1 and 3
  EXPECT_NEAR(*RmsPositionError(p, q), std::sqrt(5.0), 1e-12);
}

TEST(Statistics, PercentilesInterpolate) {
  std::vector<double> d;
  for (int i = 0; i < 100; ++i) d.push_back(i * 0.001);  // 0..99 mm
  DistanceStats s = Summarize(d);
  EXPECT_NEAR(s.median, 0.0495, 1e-12);
  EXPECT_NEAR(s.p95, 0.09405, 1e-12);
  EXPECT_NEAR(s.max, 0.099, 1e-12);
  EXPECT_NEAR(s.mean, 0.0495, 1e-12);
}

TEST(MeshMetrics, IdenticalMeshesHaveZeroDistance) {
  auto r = CompareMeshes(UnitCube(), UnitCube());
  ASSERT_TRUE(r.ok());
  EXPECT_LT(r->chamfer, 1e-12);
  EXPECT_LT(r->hausdorff, 1e-12);
}

TEST(MeshMetrics, ShiftedCubeMatchesClosedForm) {
  // Unit cube vs the same cube shifted by s = 0.1 along x. Directed distance
  // from samples of A to B, face by face (each face has area 1):
  //   x = 0 face: exactly s;  x = 1 face (inside B): mean of min(s, distance to
  //   the face border) = (1 - (1 - 2s)^3) / 6;  each of the 4 side faces: the
  //   strip x < s is s - x away, the rest lies on B: s^2 / 2.
  const double s = 0.1;
  const double expect_mean = (s + (1 - std::pow(1 - 2 * s, 3)) / 6 + 4 * s * s / 2) / 6;  // 0.0335556
  TriangleMesh b = UnitCube().Transformed(Rigid3(Quat::Identity(), Vec3(s, 0, 0)));
  MeshDistanceOptions opt;
  opt.samples = 40000;
  auto r = CompareMeshes(UnitCube(), b, opt);
  ASSERT_TRUE(r.ok());
  std::printf("shifted cube: chamfer %.6f (closed form %.6f), hausdorff %.6f\n", r->chamfer, expect_mean,
              r->hausdorff);
  EXPECT_NEAR(r->a_to_b.mean, expect_mean, 0.01 * expect_mean * 2);
  EXPECT_NEAR(r->b_to_a.mean, expect_mean, 0.01 * expect_mean * 2);
  EXPECT_NEAR(r->chamfer, expect_mean, 0.015 * expect_mean);
  EXPECT_LE(r->hausdorff, s + 1e-12);  // never more than the true Hausdorff distance...
  EXPECT_GT(r->hausdorff, s - 1e-9);   // ...and the x = 0 face samples reach it exactly
}

TEST(MeshMetrics, ConcentricSpheres) {
  // Icospheres of radius 1 and 1.05: all distances ~0.05 minus the faceting sag.
  TriangleMesh a = MakeIcosphere(1.0, 5), b = MakeIcosphere(1.05, 5);
  MeshDistanceOptions opt;
  opt.samples = 5000;
  auto r = CompareMeshes(a, b, opt);
  ASSERT_TRUE(r.ok());
  // Faceting: edge ~0.034 rad at 5 subdivisions -> sag < 1.5e-4 relative.
  EXPECT_NEAR(r->chamfer, 0.05, 3e-4);
  EXPECT_NEAR(r->hausdorff, 0.05, 3e-4);
  EXPECT_LT(r->a_to_b.max - r->a_to_b.median, 3e-4);
}

TEST(CloudMetrics, CloudToMeshMedianAndPercentile) {
  // Points 0..99 mm above the cube's top face (x, y in the face): distance = height.
  std::vector<Vec3> cloud;
  for (int i = 0; i < 100; ++i) cloud.emplace_back(0.2 + 0.006 * i, 0.8 - 0.006 * i, 1.0 + 0.001 * i);
  auto s = CloudToMesh(cloud, UnitCube());
  ASSERT_TRUE(s.ok());
  EXPECT_NEAR(s->median, 0.0495, 1e-12);
  EXPECT_NEAR(s->p95, 0.09405, 1e-12);
  EXPECT_FALSE(CloudToMesh({}, UnitCube()).ok());
}

TEST(CloudMetrics, CompletenessOfAHalfScan) {
  // A dense scan (3 mm grid) of the three faces x = 0, y = 0, z = 0 only.
  std::vector<Vec3> cloud;
  const int n = 334;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) {
      const double u = static_cast<double>(i) / n, v = static_cast<double>(j) / n;
      cloud.emplace_back(0, u, v);
      cloud.emplace_back(u, 0, v);
      cloud.emplace_back(u, v, 0);
    }
  CompletenessOptions opt;
  opt.threshold_m = 0.005;
  auto c = Completeness(UnitCube(), cloud, opt);
  ASSERT_TRUE(c.ok());
  // Covered: the 3 scanned faces, plus a 5 mm strip along the 2 scanned edges of
  // each unscanned face (area 2 * 0.005 - 0.005^2 each): (3 + 3 * 0.009975) / 6.
  const double expect = (3 + 3 * (2 * 0.005 - 0.005 * 0.005)) / 6;
  std::printf("completeness %.4f (expected %.4f)\n", *c, expect);
  EXPECT_NEAR(*c, expect, 0.01);
  // A random (Poisson) cloud over the whole surface with density rho leaves a
  // sample uncovered with probability exp(-rho pi t^2): 400000 points on 6 m^2
  // at t = 5 mm -> coverage 0.9945. An empty cloud covers nothing.
  auto full = Completeness(UnitCube(), SampleSurface(UnitCube(), 400000, 9), opt);
  const double poisson = 1 - std::exp(-400000 / 6.0 * M_PI * 0.005 * 0.005);
  EXPECT_NEAR(*full, poisson, 0.002);
  EXPECT_EQ(*Completeness(UnitCube(), {}, opt), 0.0);
  opt.threshold_m = 0;
  EXPECT_FALSE(Completeness(UnitCube(), cloud, opt).ok());
}

TEST(Topology, HolesFlipsAndNonManifoldEdges) {
  TriangleMesh cube = UnitCube();
  TriangleMesh holed = cube;
  holed.faces.erase(holed.faces.begin(), holed.faces.begin() + 2);  // remove one square side
  WatertightReport h = CheckWatertight(holed);
  EXPECT_FALSE(h.watertight());
  EXPECT_EQ(h.boundary_edges, 4);
  EXPECT_TRUE(h.consistently_oriented());

  TriangleMesh flipped = cube;
  std::swap(flipped.faces[0][1], flipped.faces[0][2]);  // one triangle reversed
  WatertightReport f = CheckWatertight(flipped);
  EXPECT_TRUE(f.watertight());
  EXPECT_FALSE(f.consistently_oriented());
  EXPECT_EQ(f.inconsistent_edges, 3);

  TriangleMesh fin = cube;
  fin.vertices.emplace_back(0.5, -1, 0);
  fin.faces.emplace_back(0, 1, static_cast<int>(fin.vertices.size()) - 1);  // a fin on the edge (0, 1)
  WatertightReport n = CheckWatertight(fin);
  EXPECT_EQ(n.nonmanifold_edges, 1);
  EXPECT_FALSE(n.watertight());

  TriangleMesh degenerate = cube;
  degenerate.faces.emplace_back(0, 0, 1);
  EXPECT_EQ(CheckWatertight(degenerate).degenerate_faces, 1);
}

TEST(Penetration, DepthInsideClosedMeshes) {
  TriangleMesh cube = UnitCube();
  std::vector<Vec3> pts = {Vec3(0.5, 0.5, 0.9), Vec3(2, 2, 2), Vec3(0.5, 0.5, 0.5), Vec3(0.5, 0.5, 1.2)};
  auto p = MaxPenetration(cube, pts);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->inside_count, 2);
  EXPECT_NEAR(p->max_depth_m, 0.5, 1e-12);
  EXPECT_EQ(p->deepest_index, 2);
  // Winding number: 1 inside, 0 outside, 1/2 on a face.
  EXPECT_NEAR(WindingNumber(cube, Vec3(0.3, 0.6, 0.2)), 1.0, 1e-9);
  EXPECT_NEAR(WindingNumber(cube, Vec3(1.3, 0.6, 0.2)), 0.0, 1e-9);
  // Sphere approximation: the centre is one radius deep, minus faceting sag.
  TriangleMesh sphere = MakeIcosphere(0.04, 4);
  auto s = MaxPenetration(sphere, {Vec3::Zero(), Vec3(0.03, 0, 0), Vec3(0.05, 0, 0)});
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->inside_count, 2);
  EXPECT_NEAR(s->max_depth_m, 0.04, 0.04 * 2e-3);
  // Signed distance: negative inside.
  MeshSignedDistance sdf(sphere);
  EXPECT_NEAR(sdf(Vec3(0.03, 0, 0)), -0.01, 1e-4);
  EXPECT_NEAR(sdf(Vec3(0.05, 0, 0)), 0.01, 1e-4);
  // A non-convex mesh: two cubes side by side with a gap; the gap is outside.
  TriangleMesh two = cube;
  TriangleMesh other = cube.Transformed(Rigid3(Quat::Identity(), Vec3(2, 0, 0)));
  const int off = static_cast<int>(two.vertices.size());
  two.vertices.insert(two.vertices.end(), other.vertices.begin(), other.vertices.end());
  for (auto f : other.faces) two.faces.push_back(f + Eigen::Vector3i::Constant(off));
  MeshSignedDistance sdf2(two);
  EXPECT_FALSE(sdf2.Inside(Vec3(1.5, 0.5, 0.5)));
  EXPECT_TRUE(sdf2.Inside(Vec3(2.5, 0.5, 0.5)));
  // A mesh with a hole has no defined inside.
  TriangleMesh holed = cube;
  holed.faces.pop_back();
  auto bad = MaxPenetration(holed, pts);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(bad.status().message().find("boundary"), std::string::npos);
}

TEST(Penetration, PseudoNormalSignAgreesWithWindingNumber) {
  TriangleMesh two = UnitCube();
  {
    TriangleMesh other = UnitCube().Transformed(Rigid3(Quat(Eigen::AngleAxisd(0.5, Vec3(1, 1, 0).normalized())),
                                                       Vec3(2.6, 0.2, 0.1)));
    const int off = static_cast<int>(two.vertices.size());
    two.vertices.insert(two.vertices.end(), other.vertices.begin(), other.vertices.end());
    for (auto f : other.faces) two.faces.push_back(f + Eigen::Vector3i::Constant(off));
  }
  TriangleMesh inward = MakeIcosphere(0.5, 2);
  for (auto& f : inward.faces) std::swap(f[1], f[2]);
  int checked = 0, checked_mesh = -1;
  for (const TriangleMesh& m : {UnitCube(), MakeIcosphere(0.5, 3), MakeCylinder(0.3, 0.6, 24), two, inward}) {
    ++checked_mesh;
    MeshSignedDistance sdf(m);
    ASSERT_TRUE(sdf.uses_pseudo_normals());
    // Points near the surface (vertex, edge and face regions) and far away.
    auto pts = SampleSurface(MakeBox(Vec3(1.5, 1.5, 1.5)), 300, 11);
    auto near = SampleSurface(m, 700, 12);
    for (size_t i = 0; i < near.size(); ++i) near[i] += 0.02 * Vec3(std::sin(3.0 * i), std::cos(5.0 * i), std::sin(7.0 * i));
    pts.insert(pts.end(), near.begin(), near.end());
    pts.insert(pts.end(), m.vertices.begin(), m.vertices.end());
    for (Vec3& v : pts) {
      const bool by_winding = std::abs(WindingNumber(m, v)) > 0.5;
      if (std::abs(std::abs(WindingNumber(m, v)) - 0.5) < 0.25) continue;  // on the surface: either answer
      EXPECT_EQ(sdf.Inside(v), by_winding) << "mesh " << checked_mesh << ": " << v.transpose();
      ++checked;
    }
  }
  EXPECT_GT(checked, 3000);
  // Open meshes fall back to the winding number.
  TriangleMesh holed = UnitCube();
  holed.faces.pop_back();
  MeshSignedDistance open(holed);
  EXPECT_FALSE(open.uses_pseudo_normals());
  EXPECT_TRUE(open.Inside(Vec3(0.5, 0.5, 0.5)));
}

}  // namespace
}  // namespace closecap::eval
