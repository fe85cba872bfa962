// Global registration (issue 16) against Open3D on the same machine, in the same run: the 6 ordered
// real bunny scan pairs (bun000/045/090, ground truth bun.conf) at a 3 mm voxel (FIELD_NOTES.md:
// Open3D's recipe at that voxel gets 22/22 real pairs in ~0.3 s per pair).
//   BM_ClosecapRansac  AlignTemplate, method auto, no prior (FPFH + RANSAC + ICP + overlap evidence),
//                      one pair per iteration, cycling through the 6.
//   BM_Open3dRansac    bench/template_alignment/open3d_ransac_baseline.py (Debian python3-open3d),
//                      run once in a child process; its per-pair seconds are reported as the
//                      benchmark's manual time. Skipped with a message when Open3D is missing
//                      (scripts/bench.sh installs it).
// Counters: success (within 2 deg / 5 mm), and on BM_ClosecapRansac the ratio of our seconds per
// pair to Open3D's (measured first in this process when both run).
#include <benchmark/benchmark.h>

#include <nlohmann/json.hpp>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

#include "stages/template_alignment/template_alignment.h"
#include "tests/common/registration_truth.h"

namespace closecap {
namespace {

const fs::path kBunny = fs::path(CLOSECAP_SHARED_DATA) / "bunny_scans";
const char* kPairs[6][2] = {{"bun045.ply", "bun000.ply"}, {"bun000.ply", "bun045.ply"}, {"bun090.ply", "bun045.ply"},
                            {"bun045.ply", "bun090.ply"}, {"bun000.ply", "bun090.ply"}, {"bun090.ply", "bun000.ply"}};

double g_open3d_seconds_per_pair = 0.0;

void BM_Open3dRansac(benchmark::State& state) {
  // Debian's python3 (where python3-open3d lives), not whatever python3 comes first on PATH.
  const char* py = std::getenv("CLOSECAP_BENCH_PYTHON");
  const std::string cmd = std::string(py && *py ? py : "/usr/bin/python3") + " " + std::string(CLOSECAP_SOURCE_DIR) +
                          "/bench/template_alignment/open3d_ransac_baseline.py " + kBunny.string() + " 0.003 2>&1";
  for (auto _ : state) {
    FILE* p = popen(cmd.c_str(), "r");
    std::string out;
    std::array<char, 4096> buf;
    while (p && fgets(buf.data(), buf.size(), p)) out += buf.data();
    const int rc = p ? pclose(p) : -1;
    nlohmann::json j = nlohmann::json::parse(out, nullptr, false);
    if (rc != 0 || j.is_discarded()) {
      state.SkipWithError(("Open3D baseline did not run (python3-open3d missing? scripts/bench.sh installs it): " +
                           out.substr(0, 200)).c_str());
      return;
    }
    double secs = 0;
    int right = 0;
    for (const auto& pr : j["pairs"]) {
      secs += pr["seconds"].get<double>();
      right += pr["rot_deg"].get<double>() <= 2.0 && pr["trans_m"].get<double>() <= 0.005;
    }
    const double n = static_cast<double>(j["pairs"].size());
    g_open3d_seconds_per_pair = secs / n;
    state.SetIterationTime(g_open3d_seconds_per_pair);
    state.counters["success"] = right / n;
  }
}
BENCHMARK(BM_Open3dRansac)->UseManualTime()->Iterations(1)->Unit(benchmark::kMillisecond);

void BM_ClosecapRansac(benchmark::State& state) {
  auto conf = testing::ReadBunConf(kBunny);
  std::map<std::string, PointCloudData> scans;
  for (const char* f : {"bun000.ply", "bun045.ply", "bun090.ply"}) scans[f] = ReadPointCloud(kBunny / f).value();
  const TemplateAlignmentOptions o = ScaledToVoxel(TemplateAlignmentOptions(), 0.003);
  int i = 0, right = 0, n = 0;
  double secs = 0;
  for (auto _ : state) {
    const auto& [a, b] = kPairs[i++ % 6];
    const auto t0 = std::chrono::steady_clock::now();
    Result<AlignmentResult> r = AlignTemplate(scans[a], scans[b], {}, o);
    secs += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!r.ok()) {
      state.SkipWithError(r.status().ToString().c_str());
      return;
    }
    Vec3 c = Vec3::Zero();
    for (const auto& p : scans[a].points) c += p.position.cast<double>();
    c /= static_cast<double>(scans[a].points.size());
    const testing::PoseError e = testing::Error(r->scene_from_template, conf[b].inverse() * conf[a], c);
    right += e.rot_deg <= 2.0 && e.trans_m <= 0.005;
    ++n;
  }
  state.counters["success"] = static_cast<double>(right) / n;
  if (g_open3d_seconds_per_pair > 0) state.counters["time_vs_open3d"] = secs / n / g_open3d_seconds_per_pair;
}
BENCHMARK(BM_ClosecapRansac)->Iterations(6)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace closecap

BENCHMARK_MAIN();
