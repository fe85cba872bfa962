// Engine overhead on a synthetic DAG of 10,000 trivial nodes (100 sessions x
// 99 take nodes + 100 session nodes). Targets on a 2-core machine: `plan`
// (load config, build the DAG, compute every key, check the cache) under 1 s,
// and a fully cached `run` under 2 s. The baseline in the same process is the
// cold run that executes every node, so the ratio shows what the cache saves.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "pipeline/engine.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;

struct Fixture {
  fs::path root, config, output;
  Fixture() {
    root = fs::temp_directory_path() / ("cc_engine_bench_" + std::to_string(::getpid()));
    fs::remove_all(root);
    fs::create_directories(root);
    std::ofstream y(root / "db.yaml");
    y << "database: bench\npipeline: [t_trivial, t_trivial_session]\nsessions:\n";
    for (int s = 0; s < 100; ++s) {
      std::string id = "s" + std::to_string(s);
      fs::create_directories(root / id);
      y << "  - id: " << id << "\n    path: " << id << "\n    takes:\n";
      for (int t = 0; t < 99; ++t) y << "      - {id: t" << t << "}\n";
    }
    config = root / "db.yaml";
    output = root / "out";
  }
  ~Fixture() { fs::remove_all(root); }
};

Fixture& F() {
  static Fixture f;
  return f;
}

RunSummary RunOnce(bool progress_quiet = true) {
  auto cfg = LoadDatabaseConfig(F().config);
  auto dag = BuildDag(*cfg, StageRegistry::Global());
  dag->config = &*cfg;
  RunOptions o;
  o.output = F().output;
  o.progress = 0;
  o.quiet = progress_quiet;
  return *RunDag(*dag, o);
}

void BM_ColdRun10k(benchmark::State& state) {
  for (auto _ : state) {
    state.PauseTiming();
    fs::remove_all(F().output);
    state.ResumeTiming();
    RunSummary s = RunOnce();
    if (s.executed != 10000) state.SkipWithError("expected 10000 executed nodes");
  }
  state.counters["nodes"] = 10000;
}

void BM_CachedRun10k(benchmark::State& state) {
  RunOnce();
  for (auto _ : state) {
    RunSummary s = RunOnce();
    if (s.cached != 10000) state.SkipWithError("expected 10000 cached nodes");
  }
  state.counters["nodes"] = 10000;
}

void BM_Plan10k(benchmark::State& state) {
  RunOnce();
  for (auto _ : state) {
    auto cfg = LoadDatabaseConfig(F().config);
    auto dag = BuildDag(*cfg, StageRegistry::Global());
    dag->config = &*cfg;
    auto st = PlanDag(*dag, F().output);
    int cached = 0;
    for (const auto& n : *st) cached += n.kind == NodeState::kCached;
    if (cached != 10000) state.SkipWithError("expected 10000 cached nodes in the plan");
  }
  state.counters["nodes"] = 10000;
}

void BM_LoadConfigAndBuildDag10k(benchmark::State& state) {
  for (auto _ : state) {
    auto cfg = LoadDatabaseConfig(F().config);
    auto dag = BuildDag(*cfg, StageRegistry::Global());
    benchmark::DoNotOptimize(dag.ok());
  }
}

void BM_LoadConfig10k(benchmark::State& state) {
  for (auto _ : state) {
    auto cfg = LoadDatabaseConfig(F().config);
    benchmark::DoNotOptimize(cfg.ok());
  }
}

BENCHMARK(BM_LoadConfig10k)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_ColdRun10k)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_CachedRun10k)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_Plan10k)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_LoadConfigAndBuildDag10k)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
}  // namespace closecap

BENCHMARK_MAIN();
