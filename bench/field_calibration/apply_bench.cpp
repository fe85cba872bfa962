// Cost per tracker sample of FieldCorrection::Apply, per model, against the
// paper's linear baseline (and a pass-through copy, the floor). Later stages
// apply the correction to every sample of every take (240 Hz x sensors).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <map>
#include <random>

#include "stages/field_calibration/field_calibration.h"
#include "tests/field_calibration/synthetic_field.h"

namespace fc = closecap::field_calibration;
using closecap::Quat;
using closecap::Rigid3;
using closecap::Vec3;

namespace {

const std::vector<fc::CalibrationPoint>& Points() {
  static const auto pts = [] {
    int rejected = 0, glitches = 0;
    return fc::testing::SimulateCalibration(fc::testing::SyntheticField{}, fc::testing::Grid{},
                                            fc::testing::Noise{}, 1, &rejected, &glitches);
  }();
  return pts;
}

const fc::FieldCorrection& Correction(const std::string& model) {
  static std::map<std::string, fc::FieldCorrection> cache;
  auto it = cache.find(model);
  if (it == cache.end()) {
    fc::FieldCorrectionOptions o;
    o.model = model;
    auto r = fc::FieldCorrection::Fit(Points(), o);
    if (!r.ok()) {
      std::fprintf(stderr, "fit %s failed: %s\n", model.c_str(), r.status().message().c_str());
      std::abort();
    }
    it = cache.emplace(model, *r).first;
  }
  return it->second;
}

// 4096 measured samples spread over the calibrated volume (5 % outside).
const std::vector<Rigid3>& Samples() {
  static const auto s = [] {
    std::mt19937_64 rng(2);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<Rigid3> v;
    const fc::testing::SyntheticField field;
    for (int i = 0; i < 4096; ++i) {
      const Vec3 p(0.45 + 1.1 * u(rng), -0.55 + 1.1 * u(rng), -0.33 + 0.66 * u(rng));
      v.push_back(field.Distort(Rigid3(Quat(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized(), p)));
    }
    return v;
  }();
  return s;
}

void BM_PassThrough(benchmark::State& state) {
  const auto& s = Samples();
  size_t i = 0;
  for (auto _ : state) {
    Rigid3 out = s[i++ & 4095];
    benchmark::DoNotOptimize(out);
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_Apply(benchmark::State& state, const std::string& model) {
  const fc::FieldCorrection& c = Correction(model);
  const auto& s = Samples();
  size_t i = 0;
  for (auto _ : state) {
    fc::CorrectedPose out = c.Apply(s[i++ & 4095]);
    benchmark::DoNotOptimize(out);
  }
  state.SetItemsProcessed(state.iterations());
}

// Prints each model's time per sample relative to the linear baseline.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& r : runs) ns_[r.benchmark_name()] = r.GetAdjustedCPUTime();  // CPU: the machine is shared
    ConsoleReporter::ReportRuns(runs);
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    const auto base = ns_.find("Apply/linear");
    if (base == ns_.end()) return;
    std::printf("\ncost per sample (CPU) relative to the linear baseline (%.1f ns):\n", base->second);
    for (const auto& [name, ns] : ns_) std::printf("  %-20s %8.1f ns  x%.2f\n", name.c_str(), ns, ns / base->second);
  }

 private:
  std::map<std::string, double> ns_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::RegisterBenchmark("PassThrough", BM_PassThrough);
  for (const char* m : {"linear", "rbf", "poly", "auto"})
    benchmark::RegisterBenchmark((std::string("Apply/") + m).c_str(), [m](benchmark::State& st) { BM_Apply(st, m); });
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
