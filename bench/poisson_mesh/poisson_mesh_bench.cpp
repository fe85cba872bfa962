// Time and peak memory of PoissonMesh: our options against CGAL's defaults
// (sm_angle 20, sm_radius 30, sm_distance 0.375, no downsampling, no component
// selection, no decimation), on a sampled sphere (50k, 200k points) and the
// merged Stanford bunny scans (all points); and ours with the poisson_mesh stage's local isovalue
// (local_iso_radius 10) against ours, the cost of contouring at a local isovalue.
//
// Every run happens in a forked child so that peak memory is that run's alone:
// the child resets its high-water mark (/proc/self/clear_refs) after building
// the input and reports VmHWM - VmRSS(before) and the wall time through a pipe.
#include <benchmark/benchmark.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <sstream>

#include <Eigen/Geometry>

#include "stages/poisson_mesh/poisson_mesh.h"

namespace closecap {
namespace {

PointCloud Sphere(size_t n) {
  std::mt19937 rng(42);
  std::normal_distribution<double> g(0.0, 1.0);
  PointCloud c;
  while (c.size() < n) {
    Eigen::Vector3d d(g(rng), g(rng), g(rng));
    if (d.norm() < 1e-6) continue;
    d.normalize();
    c.points.push_back(d * (0.05 + 0.0001 * g(rng)));
    c.normals.push_back(d);
  }
  return c;
}

PointCloud Bunny() {
  const std::string dir = std::string(CLOSECAP_SHARED_DATA) + "/bunny_scans";
  std::ifstream conf(dir + "/bun.conf");
  PointCloud merged;
  std::string line;
  while (std::getline(conf, line)) {
    std::istringstream ls(line);
    std::string kw, file;
    double tx, ty, tz, qx, qy, qz, qw;
    if (!(ls >> kw) || kw != "bmesh") continue;
    ls >> file >> tx >> ty >> tz >> qx >> qy >> qz >> qw;
    if (!std::ifstream(dir + "/" + file)) continue;
    auto scan = ReadPlyPointCloud(dir + "/" + file);
    if (!scan.ok()) continue;
    Eigen::Matrix3d rt = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix().transpose();
    for (const auto& p : scan->points) merged.points.push_back(rt * p + Eigen::Vector3d(tx, ty, tz));
  }
  return merged;
}

long StatusKb(const char* key) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(key, 0) == 0) return std::atol(line.c_str() + std::strlen(key));
  return -1;
}

struct Outcome {
  double seconds = -1;
  double peak_mb = -1;
  double faces = 0;
  double watertight = 0;
  double points = 0;
};

// mode: 0 = CGAL's defaults, 1 = ours, 2 = ours with the stage's local isovalue.
Outcome RunInChild(const std::string& data, size_t n, int mode) {
  const bool ours = mode != 0;
  int fds[2];
  if (pipe(fds) != 0) return {};
  pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    PointCloud cloud = data == "bunny" ? Bunny() : Sphere(n);
    PoissonMeshOptions o;
    if (!ours) {
      o.max_points = 0;
      o.keep_best_component = false;
      o.max_faces = 0;
      o.sm_angle = 20;
      o.sm_radius = 30;
      o.sm_distance = 0.375;
    }
    if (mode == 2) o.local_iso_radius = 10.0;
    long rss_before = StatusKb("VmRSS:");
    { std::ofstream("/proc/self/clear_refs") << "5"; }  // reset VmHWM
    auto t0 = std::chrono::steady_clock::now();
    PoissonMeshReport report;
    auto mesh = PoissonMesh(cloud, o, &report);
    Outcome out;
    out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    out.peak_mb = (StatusKb("VmHWM:") - rss_before) / 1024.0;
    out.faces = mesh.ok() ? static_cast<double>(mesh->faces.size()) : -1;
    out.watertight = report.watertight ? 1 : 0;
    out.points = static_cast<double>(cloud.size());
    if (write(fds[1], &out, sizeof(out)) != sizeof(out)) _exit(2);
    _exit(mesh.ok() ? 0 : 1);
  }
  close(fds[1]);
  Outcome out;
  if (read(fds[0], &out, sizeof(out)) != sizeof(out)) out = Outcome();
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return out;
}

std::map<std::string, Outcome>& Results() {
  static std::map<std::string, Outcome> r;
  return r;
}

const char* kModeName[] = {"/cgal_defaults", "/ours", "/ours_local_iso"};

void BM_Poisson(benchmark::State& state, std::string data, size_t n, int mode) {
  for (auto _ : state) {
    Outcome o = RunInChild(data, n, mode);
    if (o.seconds < 0) {
      state.SkipWithError("child failed");
      return;
    }
    state.SetIterationTime(o.seconds);
    state.counters["peak_MB"] = o.peak_mb;
    state.counters["faces"] = o.faces;
    state.counters["watertight"] = o.watertight;
    state.counters["points"] = o.points;
    Results()[data + "/" + std::to_string(n) + kModeName[mode]] = o;
  }
}

void Register() {
  for (size_t n : {size_t(50000), size_t(200000)}) {
    for (int mode : {1, 0, 2}) {
      std::string name = "Poisson/sphere/" + std::to_string(n) + kModeName[mode];
      benchmark::RegisterBenchmark(name.c_str(), BM_Poisson, "sphere", n, mode)
          ->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);
    }
  }
  if (std::ifstream(std::string(CLOSECAP_SHARED_DATA) + "/bunny_scans/bun.conf")) {
    for (int mode : {1, 0, 2}) {
      std::string name = std::string("Poisson/bunny/all") + kModeName[mode];
      benchmark::RegisterBenchmark(name.c_str(), BM_Poisson, "bunny", 0, mode)
          ->UseManualTime()->Iterations(1)->Unit(benchmark::kSecond);
    }
  } else {
    std::cerr << "bunny scans missing: bunny benchmark skipped\n";
  }
}

}  // namespace
}  // namespace closecap

int main(int argc, char** argv) {
  closecap::Register();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  std::printf("\nratio cgal_defaults / ours (time, peak memory):\n");
  for (const auto& [key, o] : closecap::Results()) {
    const std::string suffix = "/ours";
    if (key.size() < suffix.size() || key.compare(key.size() - suffix.size(), suffix.size(), suffix) != 0) continue;
    std::string base = key.substr(0, key.size() - suffix.size());
    auto local = closecap::Results().find(base + "/ours_local_iso");
    if (local != closecap::Results().end())
      std::printf("  %-16s local isovalue / ours: time %6.2f s vs %6.2f s = x%.2f   peak %7.1f MB vs %7.1f MB = x%.2f\n",
                  base.c_str(), local->second.seconds, o.seconds, local->second.seconds / o.seconds,
                  local->second.peak_mb, o.peak_mb, local->second.peak_mb / std::max(o.peak_mb, 1e-3));
    auto it = closecap::Results().find(base + "/cgal_defaults");
    if (it == closecap::Results().end()) continue;
    std::printf("  %-16s time %6.2f s vs %6.2f s = x%.2f   peak %7.1f MB vs %7.1f MB = x%.2f   faces %.0f vs %.0f\n",
                base.c_str(), o.seconds, it->second.seconds, it->second.seconds / o.seconds, o.peak_mb,
                it->second.peak_mb, it->second.peak_mb / std::max(o.peak_mb, 1e-3), o.faces, it->second.faces);
  }
  benchmark::Shutdown();
  return 0;
}
