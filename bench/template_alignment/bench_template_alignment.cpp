// Template alignment: time per alignment and success rate per method, side by
// side, on PCL's real Kinect scene (640x480, milk carton among clutter).
// Baseline: SAC-IA (the seed paper's method); ratios are against it.
// Trials: the milk model moved by seeded random rigid motions (any rotation
// angle up to 180 deg, up to 0.3 m), a different seed per trial for the global
// searches; the prior-seeded path starts 10 mm / 8 deg off the truth in a
// seeded random direction. Success: within 2 deg and 5 mm (at the centroid).
#include <benchmark/benchmark.h>

#include <chrono>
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
  double seconds = 0.0, worst_seconds = 0.0, sum_rot = 0.0, sum_trans = 0.0;
};
std::map<std::string, Tally>& Tallies() {
  static std::map<std::string, Tally> t;
  return t;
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

void Run(benchmark::State& state, AlignmentMethod method, bool with_prior, const std::string& name) {
  const auto& trials = Trials();
  const PointCloudData* scene = Scene();
  if (trials.empty() || !scene) {
    state.SkipWithError("shared data missing (../shared/data/kinect_scans)");
    return;
  }
  Tally& tally = Tallies()[name];
  size_t i = 0;
  for (auto _ : state) {
    const Trial& t = trials[i % trials.size()];
    TemplateAlignmentOptions o;
    o.method = method;
    o.seed = static_cast<uint32_t>(1 + i);
    AlignmentPriors priors;
    if (with_prior) priors.prior_scene_from_template = t.prior;
    const auto t0 = std::chrono::steady_clock::now();
    Result<AlignmentResult> r = AlignTemplate(t.tmpl, *scene, priors, o);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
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

// One pass over the 8 trials each: alignments take seconds, so no repetitions.
BENCHMARK(BM_SacIa)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Prerejective)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_PriorSeededIcp)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_AutoNoPrior)->Iterations(8)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace closecap

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  using closecap::Tallies;
  const auto base = Tallies().find("sac_ia");
  const double base_s = base != Tallies().end() && base->second.runs ? base->second.seconds / base->second.runs : 0.0;
  std::printf("\n%-24s %10s %10s %9s %12s %12s %14s\n", "method", "mean_s", "worst_s", "success",
              "mean_rot_deg", "mean_mm", "time_vs_sac_ia");
  for (const auto& [name, t] : Tallies()) {
    if (!t.runs) continue;
    const double mean = t.seconds / t.runs;
    std::printf("%-24s %10.3f %10.3f %4d/%-4d %12.3f %12.2f %14.2f\n", name.c_str(), mean, t.worst_seconds,
                t.successes, t.runs, t.successes ? t.sum_rot / t.successes : 0.0,
                t.successes ? 1000.0 * t.sum_trans / t.successes : 0.0, base_s > 0 ? mean / base_s : 0.0);
  }
  return 0;
}
