// template_alignment stage on the sample takes: time per take (and per object)
// and each method's success rate side by side, every method run alone from the
// same inputs (the same processed database: tracker.csv, world.json,
// correction.json, the scan clouds, the previous take's poses.json; so the same
// prior and the same scene crop around it):
//   auto          the stage's default (manual > prior ICP > prerejective > SAC-IA, then the prior gate)
//   icp           prior-seeded ICP only
//   prerejective  SampleConsensusPrerejective only (+ ICP refinement)
//   sac_ia        SAC-IA only (the seed paper; + ICP refinement), the baseline of the ratios
// The single-method runs switch the stage's prior gate off.
// Success: translation <= 5 mm at the gt object origin and rotation <= 3 deg
// (evalreport::EvalTemplateAlignment, the figures of `closecap eval`).
// The timed Run() includes reading the frames, the ArUco camera pose and the
// scene build (about a third of it), so per-object time is an upper bound of
// the alignment itself.
//
// Needs a processed database of configs/sample.yaml (at least up to
// template_alignment): TA_BENCH_DB=<output dir> (default <source>/out/sample).
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>

#include "pipeline/config.h"
#include "pipeline/fs.h"
#include "pipeline/stage.h"
#include "stages/eval_command/eval_report.h"

namespace closecap {
namespace {

namespace sfs = std::filesystem;
const sfs::path kSrc = CLOSECAP_SOURCE_DIR;

sfs::path DbDir() {
  const char* e = std::getenv("TA_BENCH_DB");
  return e ? sfs::path(e) : kSrc / "out" / "sample";
}

struct Tally {
  int takes = 0, objects = 0, successes = 0, confident = 0, false_confident = 0;
  double seconds = 0, worst_take_seconds = 0;
};
std::map<std::string, Tally>& Tallies() {
  static std::map<std::string, Tally> t;
  return t;
}

const DatabaseConfig* Config() {
  static Result<DatabaseConfig> c = LoadDatabaseConfig(kSrc / "configs" / "sample.yaml");
  return c.ok() ? &*c : nullptr;
}

void RunMethod(benchmark::State& state, const std::string& method) {
  const Stage* stage = StageRegistry::Global().Find("template_alignment");
  const DatabaseConfig* config = Config();
  const sfs::path db = DbDir() / "database";
  if (!stage || !config || !sfs::exists(db)) {
    state.SkipWithError(("no processed sample database at " + DbDir().string() +
                         " (run: closecap run configs/sample.yaml, or set TA_BENCH_DB)").c_str());
    return;
  }
  const sfs::path scratch = sfs::temp_directory_path() / ("cc_ta_bench_" + std::to_string(::getpid())) / method;
  Tally& tally = Tallies()[method];
  for (auto _ : state) {
    for (const SessionConfig& s : config->sessions) {
      const TakeConfig* previous = nullptr;
      for (const TakeConfig& t : s.takes) {
        const sfs::path take_db = db / s.id / "takes" / t.id;
        StageContext ctx;
        ctx.database = config;
        ctx.session = &s;
        ctx.take = &t;
        ctx.scope = {Scope::kTake, s.id, "", t.id};
        ctx.options = stage->DefaultOptions();
        ctx.options["method"] = method;
        if (method != "auto") {
          // Alone: no plausibility gate (it would fall back to prior ICP or the prior).
          ctx.options["max_prior_deviation_m"] = 100.0;
          ctx.options["max_prior_deviation_deg"] = 360.0;
        }
        ctx.seed = 1000 + static_cast<uint64_t>(&t - s.takes.data());  // fixed per take
        auto add = [&](const std::string& name, const sfs::path& p, ScopeRef from) {
          if (!sfs::exists(p)) return;
          InputFile f;
          f.name = name;
          f.path = p;
          f.from = from;
          ctx.inputs.push_back(f);
        };
        add("tracker_import/tracker.csv", take_db / "tracker_import" / "tracker.csv", ctx.scope);
        add("field_calibration/correction.json", db / s.id / "field_calibration" / "correction.json",
            {Scope::kSession, s.id, "", ""});
        add("world_alignment/world.json", db / s.id / "world_alignment" / "world.json", {Scope::kSession, s.id, "", ""});
        for (const auto& o : t.objects)
          add("scan_fusion/cloud.ply", db / s.id / "objects" / o / "scan_fusion" / "cloud.ply",
              {Scope::kObject, s.id, o, ""});
        if (previous)
          add("template_alignment/poses.json",
              db / s.id / "takes" / previous->id / "template_alignment" / "poses.json",
              {Scope::kTake, s.id, "", previous->id});
        previous = &t;
        ctx.output_dir = scratch / s.id / "takes" / t.id / "template_alignment";
        sfs::create_directories(ctx.output_dir);
        const auto t0 = std::chrono::steady_clock::now();
        Status st = stage->Run(ctx);
        const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        tally.takes++;
        tally.seconds += sec;
        tally.worst_take_seconds = std::max(tally.worst_take_seconds, sec);
        if (!st.ok()) {
          std::fprintf(stderr, "%s %s/%s: %s\n", method.c_str(), s.id.c_str(), t.id.c_str(), st.ToString().c_str());
          tally.objects += static_cast<int>(t.objects.size());
          continue;
        }
        evalreport::TakeEval te;
        std::map<std::string, evalreport::TakeObjectPoseEval> per;
        Status es = evalreport::EvalTemplateAlignment(scratch / s.id / "takes" / t.id,
                                                      s.path / "gt", t.id, &te, &per);
        if (!es.ok()) {
          std::fprintf(stderr, "eval %s/%s: %s\n", s.id.c_str(), t.id.c_str(), es.ToString().c_str());
          continue;
        }
        for (const auto& [id, e] : per) {
          const bool ok = *e.translation_error_mm <= 5.0 && *e.rotation_error_deg <= 3.0;
          tally.objects++;
          tally.successes += ok;
          tally.confident += e.confident;
          tally.false_confident += e.confident && !ok;
          if (!ok)
            std::fprintf(stderr, "%-12s %s/%s/%s: %.1f mm %.2f deg (%s%s)\n", method.c_str(), s.id.c_str(),
                         t.id.c_str(), id.c_str(), *e.translation_error_mm, *e.rotation_error_deg, e.method.c_str(),
                         e.confident ? ", confident" : "");
        }
      }
    }
  }
  state.counters["success_rate"] = tally.objects ? double(tally.successes) / tally.objects : 0.0;
  state.counters["s_per_object"] = tally.objects ? tally.seconds / tally.objects : 0.0;
  sfs::remove_all(scratch.parent_path());
}

void BM_Auto(benchmark::State& s) { RunMethod(s, "auto"); }
void BM_PriorIcp(benchmark::State& s) { RunMethod(s, "icp"); }
void BM_Prerejective(benchmark::State& s) { RunMethod(s, "prerejective"); }
void BM_SacIa(benchmark::State& s) { RunMethod(s, "sac_ia"); }
// One pass over all sample takes each (alignments take up to seconds: no repetitions).
BENCHMARK(BM_Auto)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_PriorIcp)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Prerejective)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SacIa)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace closecap

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  using closecap::Tallies;
  const auto base = Tallies().find("sac_ia");
  const double base_s = base != Tallies().end() && base->second.objects ? base->second.seconds / base->second.objects : 0;
  const double base_rate =
      base != Tallies().end() && base->second.objects ? double(base->second.successes) / base->second.objects : 0;
  std::printf("\n%-14s %6s %8s %10s %10s %10s %11s %14s %16s\n", "method", "takes", "objects", "success",
              "confident", "false_conf", "s/object", "time_vs_sac_ia", "success_vs_sac_ia");
  for (const auto& [name, t] : Tallies()) {
    if (!t.objects) continue;
    const double spo = t.seconds / t.objects, rate = double(t.successes) / t.objects;
    std::printf("%-14s %6d %8d %5d/%-4d %10d %10d %11.3f %14.2f %16.2f\n", name.c_str(), t.takes, t.objects,
                t.successes, t.objects, t.confident, t.false_confident, spo, base_s > 0 ? spo / base_s : 0.0,
                base_rate > 0 ? rate / base_rate : 0.0);
  }
  return 0;
}
