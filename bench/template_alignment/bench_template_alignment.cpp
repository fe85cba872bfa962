// Template alignment: time per alignment and success rate per method, side by
// side, on PCL's real Kinect scene (640x480, milk carton among clutter).
// Baseline: SAC-IA (the seed paper's method); ratios are against it.
// Trials: the milk model moved by seeded random rigid motions (any rotation
// angle up to 180 deg, up to 0.3 m), a different seed per trial for the global
// searches; the prior-seeded path starts 10 mm / 8 deg off the truth in a
// seeded random direction. Success: within 2 deg and 5 mm (at the centroid).
#include <benchmark/benchmark.h>

#include <chrono>
#include <fstream>
#include <sstream>
#include <ctime>
#include <cstdio>
#include <map>
#include <random>

#include "stages/template_alignment/template_alignment.h"

namespace closecap {
namespace {

const fs::path kData = CLOSECAP_SHARED_DATA;

struct Trial {
  PointCloudData tmpl;
  Mat4 truth;  // scene_from_template
  Mat4 prior;  // truth, 10 mm / 8 deg off
  Vec3 centre;
};

struct Tally {
  int runs = 0, successes = 0;
  double seconds = 0.0, worst_seconds = 0.0, cpu_seconds = 0.0, sum_rot = 0.0, sum_trans = 0.0;
};
std::map<std::string, Tally>& Tallies() {
  static std::map<std::string, Tally> t;
  return t;
}

// CPU time of this process: the benchmark machine is shared, so wall time
// overstates the cost; everything here is single-threaded.
double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

const PointCloudData* Scene() {
  static Result<PointCloudData> scene = ReadPointCloud(kData / "kinect_scans" / "milk_cartoon_all_small_clorox.pcd");
  return scene.ok() ? &*scene : nullptr;
}

const std::vector<Trial>& Trials() {
  static std::vector<Trial> trials = [] {
    std::vector<Trial> out;
    Result<PointCloudData> milk = ReadPointCloud(kData / "kinect_scans" / "milk.pcd");
    if (!milk.ok()) return out;
    std::mt19937 rng(20121115);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    auto unit = [&] { Vec3 v(u(rng), u(rng), u(rng)); return Vec3(v.norm() > 1e-6 ? v.normalized() : Vec3::UnitX()); };
    for (int i = 0; i < 8; ++i) {
      Mat4 moved_from_object = Mat4::Identity();
      const double angle = M_PI * (i + 0.5) / 8.0;  // spread over (0, 180) deg
      moved_from_object.block<3, 3>(0, 0) = Eigen::AngleAxisd(angle, unit()).toRotationMatrix();
      moved_from_object.block<3, 1>(0, 3) = 0.3 * std::abs(u(rng)) * unit();
      Trial t;
      t.tmpl = TransformPointCloud(*milk, moved_from_object);
      t.truth = moved_from_object.inverse();
      t.centre = Vec3::Zero();
      for (const auto& p : t.tmpl.points) t.centre += p.position.cast<double>();
      t.centre /= static_cast<double>(t.tmpl.points.size());
      // Prior: rotate 8 deg about the centroid and shift 10 mm, random directions.
      Mat4 delta = Mat4::Identity();
      const Mat3 r = Eigen::AngleAxisd(8.0 * M_PI / 180.0, unit()).toRotationMatrix();
      delta.block<3, 3>(0, 0) = r;
      delta.block<3, 1>(0, 3) = t.centre - r * t.centre + 0.010 * unit();
      t.prior = t.truth * delta;
      out.push_back(std::move(t));
    }
    return out;
  }();
  return trials;
}

// Stanford bunny scans: every ordered pair of bun000/045/090, truth from bun.conf
// (p_common = R(q)^T p_scan + t). The scene differs per trial, so it is stored.
struct PairTrial {
  Trial t;
  PointCloudData scene;
};
const std::vector<PairTrial>& BunnyTrials() {
  static std::vector<PairTrial> trials = [] {
    std::vector<PairTrial> out;
    std::map<std::string, Mat4> conf;
    std::ifstream in(kData / "bunny_scans" / "bun.conf");
    for (std::string line; std::getline(in, line);) {
      std::istringstream ls(line);
      std::string tag, file;
      double tx, ty, tz, qx, qy, qz, qw;
      if (!(ls >> tag >> file >> tx >> ty >> tz >> qx >> qy >> qz >> qw) || tag != "bmesh") continue;
      Mat4 m = Mat4::Identity();
      m.block<3, 3>(0, 0) = Quat(qw, qx, qy, qz).normalized().toRotationMatrix().transpose();
      m.block<3, 1>(0, 3) = Vec3(tx, ty, tz);
      conf[file] = m;
    }
    const std::vector<std::string> files = {"bun000.ply", "bun045.ply", "bun090.ply"};
    std::map<std::string, PointCloudData> clouds;
    for (const auto& f : files) {
      Result<PointCloudData> c = ReadPointCloud(kData / "bunny_scans" / f);
      if (!c.ok() || !conf.count(f)) return out;
      c->viewpoint = Vec3(0, 0, 1);  // the scanner looks along each scan's z axis
      clouds[f] = *c;
    }
    for (const auto& a : files) {
      for (const auto& b : files) {
        if (a == b) continue;
        PairTrial p;
        p.t.tmpl = clouds[a];
        p.scene = clouds[b];
        p.t.truth = conf[b].inverse() * conf[a];
        p.t.centre = Vec3::Zero();
        for (const auto& q : p.t.tmpl.points) p.t.centre += q.position.cast<double>();
        p.t.centre /= static_cast<double>(p.t.tmpl.points.size());
        out.push_back(std::move(p));
      }
    }
    return out;
  }();
  return trials;
}

void Run(benchmark::State& state, AlignmentMethod method, bool with_prior, const std::string& name,
         bool bunny = false) {
  std::vector<const Trial*> trials;
  std::vector<const PointCloudData*> scenes;
  if (bunny) {
    for (const auto& p : BunnyTrials()) {
      trials.push_back(&p.t);
      scenes.push_back(&p.scene);
    }
  } else if (Scene()) {
    for (const auto& t : Trials()) {
      trials.push_back(&t);
      scenes.push_back(Scene());
    }
  }
  if (trials.empty()) {
    state.SkipWithError("shared data missing (../shared/data)");
    return;
  }
  Tally& tally = Tallies()[name];
  size_t i = 0;
  for (auto _ : state) {
    const Trial& t = *trials[i % trials.size()];
    const PointCloudData* scene = scenes[i % trials.size()];
    TemplateAlignmentOptions o;
    o.method = method;
    o.seed = static_cast<uint32_t>(1 + i);
    AlignmentPriors priors;
    if (with_prior) priors.prior_scene_from_template = t.prior;
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = CpuSeconds();
    Result<AlignmentResult> r = AlignTemplate(t.tmpl, *scene, priors, o);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    tally.cpu_seconds += CpuSeconds() - c0;
    ++i;
    tally.runs++;
    tally.seconds += s;
    tally.worst_seconds = std::max(tally.worst_seconds, s);
    if (!r.ok()) continue;
    const Mat4& e = r->scene_from_template;
    const Mat3 dr = e.block<3, 3>(0, 0).transpose() * t.truth.block<3, 3>(0, 0);
    const double rot = std::acos(std::clamp((dr.trace() - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / M_PI;
    const double trans = ((e.block<3, 3>(0, 0) * t.centre + e.block<3, 1>(0, 3)) -
                          (t.truth.block<3, 3>(0, 0) * t.centre + t.truth.block<3, 1>(0, 3))).norm();
    const bool ok = rot < 2.0 && trans < 0.005;
    if (!ok) {
      std::fprintf(stderr, "%s trial %zu (seed %u): FAILED rot %.2f deg trans %.1f mm, %s fitness %.3f %s\n",
                   name.c_str(), (i - 1) % trials.size(), o.seed, rot, trans * 1000, AlignmentSourceName(r->source),
                   r->fitness, r->confident ? "confident (false positive)" : "not confident");
    }
    tally.successes += ok;
    if (ok) {
      tally.sum_rot += rot;
      tally.sum_trans += trans;
    }
  }
  state.counters["success_rate"] = tally.runs ? static_cast<double>(tally.successes) / tally.runs : 0.0;
}

void BM_SacIa(benchmark::State& s) { Run(s, AlignmentMethod::kSacIa, false, "sac_ia"); }
void BM_Prerejective(benchmark::State& s) { Run(s, AlignmentMethod::kPrerejective, false, "prerejective"); }
void BM_PriorSeededIcp(benchmark::State& s) { Run(s, AlignmentMethod::kAuto, true, "prior_icp (auto+prior)"); }
void BM_AutoNoPrior(benchmark::State& s) { Run(s, AlignmentMethod::kAuto, false, "auto (no prior)"); }
void BM_BunnySacIa(benchmark::State& s) { Run(s, AlignmentMethod::kSacIa, false, "bunny sac_ia", true); }
void BM_BunnyPrerejective(benchmark::State& s) {
  Run(s, AlignmentMethod::kPrerejective, false, "bunny prerejective", true);
}

// One pass over the 8 trials each: alignments take seconds, so no repetitions.
BENCHMARK(BM_SacIa)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Prerejective)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_PriorSeededIcp)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_AutoNoPrior)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();
// The 6 ordered bunny scan pairs (partial overlaps, no prior).
BENCHMARK(BM_BunnySacIa)->Iterations(6)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_BunnyPrerejective)->Iterations(6)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace closecap

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  using closecap::Tallies;
  // Baseline per data set: SAC-IA on the same trials.
  auto base_cpu_for = [](const std::string& name) {
    const auto b = Tallies().find(name.rfind("bunny", 0) == 0 ? "bunny sac_ia" : "sac_ia");
    return b != Tallies().end() && b->second.runs ? b->second.cpu_seconds / b->second.runs : 0.0;
  };
  std::printf("\n%-24s %8s %8s %8s %9s %12s %8s %12s\n", "method", "wall_s", "worst_s", "cpu_s", "success",
              "mean_rot_deg", "mean_mm", "cpu_vs_sac_ia");
  for (const auto& [name, t] : Tallies()) {
    if (!t.runs) continue;
    const double mean = t.seconds / t.runs;
    const double cpu = t.cpu_seconds / t.runs;
    const double base_cpu = base_cpu_for(name);
    std::printf("%-24s %8.3f %8.3f %8.3f %4d/%-4d %12.3f %8.2f %12.2f\n", name.c_str(), mean, t.worst_seconds, cpu,
                t.successes, t.runs, t.successes ? t.sum_rot / t.successes : 0.0,
                t.successes ? 1000.0 * t.sum_trans / t.successes : 0.0, base_cpu > 0 ? cpu / base_cpu : 0.0);
  }
  return 0;
}
