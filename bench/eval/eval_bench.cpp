// Nearest-triangle queries: AABB tree vs brute force over every triangle (the
// baseline), on icospheres of growing size; plus the winding-number inside test,
// an IK solve and one generated grasp take. Compare the *_Tree and *_BruteForce
// times for the speed-up ratio.
#include <benchmark/benchmark.h>

#include "pipeline/eval/metrics.h"
#include "pipeline/skeleton/ik.h"
#include "pipeline/skeleton/motion.h"

namespace closecap {
namespace {

eval::TriangleMesh Sphere(int level) { return eval::MakeIcosphere(0.1, level); }

std::vector<Vec3> Queries() { return eval::SampleSurface(eval::MakeBox(Vec3(0.15, 0.12, 0.2)), 256, 7); }

void BM_Closest_Tree(benchmark::State& state) {
  eval::TriangleTree tree(Sphere(static_cast<int>(state.range(0))));
  const auto q = Queries();
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(tree.Closest(q[i++ % q.size()]));
  state.counters["faces"] = static_cast<double>(tree.mesh().faces.size());
}

void BM_Closest_BruteForce(benchmark::State& state) {
  const eval::TriangleMesh m = Sphere(static_cast<int>(state.range(0)));
  const auto q = Queries();
  size_t i = 0;
  for (auto _ : state) {
    const Vec3& p = q[i++ % q.size()];
    double best = 1e30;
    for (int f = 0; f < static_cast<int>(m.faces.size()); ++f)
      best = std::min(best, (eval::ClosestPointOnTriangle(p, m.Corner(f, 0), m.Corner(f, 1), m.Corner(f, 2)) - p)
                                .squaredNorm());
    benchmark::DoNotOptimize(best);
  }
  state.counters["faces"] = static_cast<double>(m.faces.size());
}

void BM_WindingNumber(benchmark::State& state) {
  const eval::TriangleMesh m = Sphere(static_cast<int>(state.range(0)));
  const auto q = Queries();
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(eval::WindingNumber(m, q[i++ % q.size()]));
  state.counters["faces"] = static_cast<double>(m.faces.size());
}

// Signed distance with the pseudo-normal sign (tree) vs the winding-number sign (baseline: BM_WindingNumber).
void BM_SignedDistance(benchmark::State& state) {
  eval::MeshSignedDistance sdf(Sphere(static_cast<int>(state.range(0))));
  const auto q = Queries();
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(sdf(q[i++ % q.size()]));
}

BENCHMARK(BM_SignedDistance)->DenseRange(2, 6, 2);
BENCHMARK(BM_Closest_Tree)->DenseRange(2, 6, 2);
BENCHMARK(BM_Closest_BruteForce)->DenseRange(2, 6, 2);
BENCHMARK(BM_WindingNumber)->DenseRange(2, 6, 2);

skeleton::Skeleton Adult() {
  return *skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR_BENCH) + "/configs/skeletons/adult.yaml");
}

void BM_GraspTake(benchmark::State& state) {
  const auto sk = Adult();
  const Rigid3 root = skeleton::StandingRootPose(sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  skeleton::GraspObject o;
  o.signed_distance = skeleton::CylinderSdf(0.035, 0.08);
  o.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  for (auto _ : state) benchmark::DoNotOptimize(skeleton::GenerateGraspMotion(sk, root, o, {}));
}
BENCHMARK(BM_GraspTake)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace closecap

BENCHMARK_MAIN();
