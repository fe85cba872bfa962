// skeleton_ik per-frame solver speed (issue 15), same run, same frames:
//   Sparse  the solver the stage uses (ActorSolver, sparse normal equations),
//   Dense   the pre-issue-15 solver (ActorIkOptions::dense_reference: dense Jacobian and LDLT),
//   Ceres   the same per-frame problem in Ceres (ceres_ik.h: autodiff, bounds, trust region).
// Two rigs: the two-hand rig (12 sensors, root estimated from the hands, as in the sample sessions s01/s03)
// and the full-body rig (root solved). The takes are generated grasp motions (pipeline/skeleton/motion.h)
// turned into sensors with the LIBERTY noise model (0.71 mm and 0.15 deg per axis, FIELD_NOTES.md). Every
// solver is warm-started from its own previous frame with the stage's max_iterations (frame 0 from one
// SolveCold, untimed); counters: frames_per_s (single thread), mean iterations, fingertip RMS against the
// truth (accuracy must not be traded for the speed). After the run a table gives the ratios.
// BM_*_SolveTake times the stage's whole SolveTake (cold start, recovery checks), per frame and with the
// offline smoother (smoother.h), with its jitter (RMS second difference of the hand joints) against the
// truth's and the fingertip error over the fastest 10 % of frames (lag would show there).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <string>
#include <random>

#include "bench/skeleton_ik/ceres_ik.h"
#include "pipeline/skeleton/motion.h"
#include "stages/skeleton_ik/actor_ik.h"
#include "stages/skeleton_ik/take_frames.h"
#include "stages/skeleton_ik/smoother.h"

namespace closecap::actor {
namespace {

constexpr double kDeg = M_PI / 180.0;

struct Take {
  skeleton::Skeleton sk;
  skeleton::MarkerSet ms;
  std::vector<TakeFrame> frames;
  std::vector<std::vector<Rigid3>> true_joints;  // FK of the truth per frame
  std::optional<Rigid3> nominal_root;
  std::vector<int> tips;  // fingertip end sites whose distal phalanx carries a sensor
};

Take MakeTake(bool full_body) {
  Take t;
  const std::string dir = CLOSECAP_SOURCE_DIR;
  t.sk = *skeleton::LoadSkeleton(dir + "/configs/skeletons/adult.yaml");
  t.ms = *skeleton::LoadMarkerSet(dir + "/configs/marker_sets/" + (full_body ? "full_body" : "intricate_two_hand") +
                                  ".yaml");
  if (!skeleton::BindMarkerSet(t.sk, &t.ms).ok()) std::abort();
  const Rigid3 root = skeleton::StandingRootPose(t.sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  skeleton::GraspObject o;
  o.signed_distance = skeleton::CylinderSdf(0.035, 0.08);
  o.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  skeleton::MotionOptions mo;
  mo.seed = 3;
  mo.full_body = full_body;
  if (full_body) mo.step_length_m = 0.15;
  auto motion = skeleton::GenerateGraspMotion(t.sk, root, o, mo);
  if (!motion.ok()) {
    std::fprintf(stderr, "%s\n", motion.status().ToString().c_str());
    std::abort();
  }
  // LIBERTY spec noise: 0.71 mm and 0.15 deg per axis.
  const auto tracks = skeleton::AddSensorNoise(skeleton::SensorTrajectories(t.sk, t.ms, *motion), 0.71e-3, 0.15 * kDeg, 11);
  t.frames = TakeFramesFromPoses(tracks);
  for (size_t f = 0; f < tracks.size(); ++f)
    t.true_joints.push_back(
        skeleton::ForwardKinematics(t.sk, motion->frames[f].world_from_root, motion->frames[f].angles));
  if (!full_body) t.nominal_root = *EstimateNominalRoot(t.sk, t.ms, t.frames);
  for (const auto& s : t.ms.sensors)
    for (size_t j = 0; j < t.sk.joints.size(); ++j)
      if (t.sk.joints[j].end_site && t.sk.joints[j].parent == s.joint &&
          t.sk.joints[j].name.find("Tip") != std::string::npos)
        t.tips.push_back(static_cast<int>(j));
  return t;
}

const Take& Rig(bool full_body) {
  static const Take two_hand = MakeTake(false);
  static const Take body = MakeTake(true);
  return full_body ? body : two_hand;
}

double TipRmsMm(const Take& t, const std::vector<ActorPose>& poses) {
  double s = 0;
  long n = 0;
  for (size_t f = 0; f < poses.size(); ++f) {
    const auto fk = skeleton::ForwardKinematics(t.sk, poses[f].world_from_root, poses[f].angles);
    for (int j : t.tips) {
      s += (fk[j].translation - t.true_joints[f][j].translation).squaredNorm();
      ++n;
    }
  }
  return std::sqrt(s / std::max(n, 1L)) * 1e3;
}

// Jitter (RMS second difference of the hand joints' positions, mm) of the estimate and of the truth, and the
// fingertip RMS error over the 10 % of frames where the truth's fingertips move fastest (lag shows there).
struct Jitter {
  double est_mm = 0, truth_mm = 0, fast_tip_rms_mm = 0;
};
Jitter MeasureJitter(const Take& t, const std::vector<ActorPose>& poses) {
  std::vector<int> joints;
  for (size_t j = 0; j < t.sk.joints.size(); ++j) {
    if (t.sk.joints[j].end_site) continue;
    for (int a = static_cast<int>(j); a >= 0; a = t.sk.joints[a].parent)
      if (t.sk.joints[a].name == "LeftHand" || t.sk.joints[a].name == "RightHand") {
        joints.push_back(static_cast<int>(j));
        break;
      }
  }
  std::vector<std::vector<Rigid3>> est;
  for (const auto& p : poses) est.push_back(skeleton::ForwardKinematics(t.sk, p.world_from_root, p.angles));
  Jitter out;
  double se = 0, st = 0;
  long n = 0;
  for (size_t f = 1; f + 1 < poses.size(); ++f)
    for (int j : joints) {
      se += (est[f - 1][j].translation - 2 * est[f][j].translation + est[f + 1][j].translation).squaredNorm();
      st += (t.true_joints[f - 1][j].translation - 2 * t.true_joints[f][j].translation +
             t.true_joints[f + 1][j].translation).squaredNorm();
      ++n;
    }
  out.est_mm = std::sqrt(se / std::max(n, 1L)) * 1e3;
  out.truth_mm = std::sqrt(st / std::max(n, 1L)) * 1e3;
  std::vector<std::pair<double, size_t>> speed;
  for (size_t f = 1; f < poses.size(); ++f) {
    double v = 0;
    for (int j : t.tips) v = std::max(v, (t.true_joints[f][j].translation - t.true_joints[f - 1][j].translation).norm());
    speed.push_back({v, f});
  }
  std::sort(speed.rbegin(), speed.rend());
  double sf = 0;
  long nf = 0;
  for (size_t i = 0; i < speed.size() / 10; ++i)
    for (int j : t.tips) {
      sf += (est[speed[i].second][j].translation - t.true_joints[speed[i].second][j].translation).squaredNorm();
      ++nf;
    }
  out.fast_tip_rms_mm = std::sqrt(sf / std::max(nf, 1L)) * 1e3;
  return out;
}

ActorSolver MakeSolver(const Take& t, bool dense) {
  ActorIkOptions o;
  o.dense_reference = dense;
  return *ActorSolver::Create(t.sk, t.ms, std::nullopt, o, t.nominal_root);
}

enum class Method { kSparse, kDense, kCeres };

void BM_PerFrame(benchmark::State& state, bool full_body, Method method) {
  const Take& t = Rig(full_body);
  const ActorSolver solver = MakeSolver(t, method == Method::kDense);
  std::unique_ptr<bench::CeresIk> ceres;
  if (method == Method::kCeres)
    ceres = std::make_unique<bench::CeresIk>(t.sk, t.ms, solver.options(), std::nullopt, t.nominal_root);
  const ActorPose first = solver.SolveCold(t.frames[0].goals);
  std::vector<ActorPose> poses(t.frames.size());
  const int max_it = solver.options().max_iterations;
  long frames = 0, iterations = 0;
  for (auto _ : state) {
    poses[0] = first;
    for (size_t f = 1; f < t.frames.size(); ++f) {
      poses[f] = ceres ? ceres->Solve(t.frames[f].goals, poses[f - 1], max_it)
                       : solver.Solve(t.frames[f].goals, poses[f - 1], max_it);
      iterations += poses[f].iterations;
    }
    frames += static_cast<long>(t.frames.size()) - 1;
  }
  state.SetItemsProcessed(frames);
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["mean_iterations"] = static_cast<double>(iterations) / std::max(frames, 1L);
  state.counters["tip_rms_mm"] = TipRmsMm(t, poses);
}

void BM_SolveTake(benchmark::State& state, bool full_body, bool smooth) {
  const Take& t = Rig(full_body);
  const ActorSolver solver = MakeSolver(t, false);
  SmootherOptions so;
  so.enabled = smooth;
  std::vector<ActorPose> poses;
  long frames = 0;
  for (auto _ : state) {
    poses = SolveTake(solver, t.frames, so);
    frames += static_cast<long>(t.frames.size());
  }
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
  state.counters["tip_rms_mm"] = TipRmsMm(t, poses);
  const Jitter j = MeasureJitter(t, poses);
  state.counters["jitter_mm"] = j.est_mm;
  state.counters["jitter_ratio"] = j.est_mm / j.truth_mm;
  state.counters["fast_tip_rms_mm"] = j.fast_tip_rms_mm;
}

}  // namespace
}  // namespace closecap::actor

// Google Benchmark's default reporter plus a table of frames/s ratios per rig.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      auto it = r.counters.find("frames_per_s");
      if (it != r.counters.end() && !r.error_occurred) rates_[r.benchmark_name()] = it->second;
    }
    ConsoleReporter::ReportRuns(runs);
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    std::printf("\nframes/s per core (warm-started per-frame solves; ratio = sparse / other):\n");
    for (const char* rig : {"TwoHand", "FullBody"}) {
      const double sparse = Get(std::string("BM_") + rig + "/Sparse");
      const double dense = Get(std::string("BM_") + rig + "/Dense");
      const double ceres = Get(std::string("BM_") + rig + "/Ceres");
      auto ratio = [&](double other) {
        char b[32];
        if (sparse > 0 && other > 0)
          std::snprintf(b, sizeof b, "%.2fx", sparse / other);
        else
          std::snprintf(b, sizeof b, "n/a");  // filtered out of this run
        return std::string(b);
      };
      std::printf("  %-8s sparse %8.0f  dense (pre-issue-15) %8.0f  ceres %8.0f  sparse/dense %s  sparse/ceres %s\n",
                  rig, sparse, dense, ceres, ratio(dense).c_str(), ratio(ceres).c_str());
    }
  }

 private:
  double Get(const std::string& prefix) const {
    for (const auto& [name, v] : rates_)
      if (name.rfind(prefix, 0) == 0) return v;
    return 0.0;
  }
  std::map<std::string, double> rates_;
};

int main(int argc, char** argv) {
  using closecap::actor::Method;
  using closecap::actor::BM_PerFrame;
  using closecap::actor::BM_SolveTake;
  for (bool body : {false, true}) {
    const std::string rig = body ? "FullBody" : "TwoHand";
    benchmark::RegisterBenchmark(("BM_" + rig + "/Sparse").c_str(), BM_PerFrame, body, Method::kSparse)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_" + rig + "/Dense").c_str(), BM_PerFrame, body, Method::kDense)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_" + rig + "/Ceres").c_str(), BM_PerFrame, body, Method::kCeres)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_" + rig + "_SolveTake/per_frame").c_str(), BM_SolveTake, body, false)
        ->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark(("BM_" + rig + "_SolveTake/smoothed").c_str(), BM_SolveTake, body, true)
        ->Unit(benchmark::kMillisecond);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
