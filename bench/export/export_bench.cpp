// Export of one take: building the scene, encoding take.glb and take.fbx, and
// the whole ExportTake (files written), against the baseline of formatting the
// same motion as BVH (what the pipeline wrote before export existed) in the
// same process. Counters give the file sizes; compare the times for ratios.
//
// Inputs: a synthetic 5 s take (1,200 tracker frames at 240 Hz, the adult
// full-body skeleton, two objects with 6,000-triangle meshes), and every take
// of a processed sample database when CLOSECAP_EXPORT_BENCH_DB names its
// `<output>/database` folder (scripts/bench.sh sets it to out/sample/database
// when scripts/run.sh has made it).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "pipeline/fs.h"
#include "pipeline/skeleton/bvh.h"
#include "stages/export/fbx_writer.h"
#include "stages/export/gltf_writer.h"
#include "stages/export/take_export.h"

namespace closecap::exporter {
namespace {

namespace fs = std::filesystem;

struct SyntheticTake {
  skeleton::Skeleton sk;
  std::vector<JointsRow> rows;
  std::map<std::string, ObjectPoses> poses;
  std::vector<ObjectInput> objects;
};

TriangleMesh Sphere(double r, int rings, int segments) {
  TriangleMesh m;
  for (int i = 0; i <= rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const double th = M_PI * i / rings, ph = 2 * M_PI * j / segments;
      m.vertices.push_back(r * Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)));
      m.colors.push_back({200, 120, 40});
    }
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const int a = i * segments + j, b = i * segments + (j + 1) % segments;
      if (i > 0) m.faces.emplace_back(a, a + segments, b);
      if (i < rings - 1) m.faces.emplace_back(b, a + segments, b + segments);
    }
  return m;
}

const SyntheticTake& Synthetic() {
  static const SyntheticTake take = [] {
    SyntheticTake t;
    t.sk = *skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR_BENCH) + "/configs/skeletons/adult.yaml");
    for (size_t i = 0; i < 1200; ++i) {
      const double s = static_cast<double>(i) / 240.0;
      JointsRow r;
      r.frame = 5000 + i;
      r.world_from_root = Rigid3(Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX())), Vec3(0.1 * std::sin(s), 0, 0.95));
      r.angles = t.sk.ZeroAngles();
      for (size_t j = 1; j < r.angles.size(); ++j)
        for (int a = 0; a < 3; ++a)
          if (t.sk.joints[j].IsFree(a))
            r.angles[j][a] = 0.5 * (t.sk.joints[j].min_angle[a] + t.sk.joints[j].max_angle[a]) +
                             0.2 * std::sin(2 * M_PI * 0.7 * s + static_cast<double>(j));
      t.rows.push_back(r);
    }
    for (const char* id : {"bottle", "box"}) {
      ObjectInput o;
      o.id = id;
      o.mesh = Sphere(0.04, 55, 55);  // 5,940 triangles, like a Poisson mesh at its default budget
      t.objects.push_back(o);
      ObjectPoses& p = t.poses[id];
      for (const auto& r : t.rows) {
        p.frames.push_back(r.frame);
        p.world_from_object.push_back(Rigid3(Quat(Eigen::AngleAxisd(0.001 * static_cast<double>(r.frame), Vec3::UnitZ())),
                                             Vec3(0.5, 0.2, 0.8)));
      }
    }
    return t;
  }();
  return take;
}

ExportScene SyntheticScene() {
  const auto& t = Synthetic();
  return *BuildTakeScene("bench_take", t.sk, t.rows, 240.0, t.poses, t.objects, {}, "bench", nullptr);
}

void BM_Synthetic5s_BvhBaseline(benchmark::State& state) {
  const auto& t = Synthetic();
  std::vector<skeleton::MotionFrame> motion(t.rows.size());
  for (size_t i = 0; i < t.rows.size(); ++i) {
    motion[i].time_s = static_cast<double>(i) / 240.0;
    motion[i].world_from_root = t.rows[i].world_from_root;
    motion[i].angles = t.rows[i].angles;
  }
  size_t bytes = 0;
  for (auto _ : state) {
    auto s = skeleton::FormatBvh(t.sk, motion, 240.0);
    bytes = s->size();
    benchmark::DoNotOptimize(s);
  }
  state.counters["bvh_bytes"] = static_cast<double>(bytes);
}

void BM_Synthetic5s_BuildScene(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(SyntheticScene());
}

void BM_Synthetic5s_EncodeGlb(benchmark::State& state) {
  const ExportScene scene = SyntheticScene();
  size_t bytes = 0;
  for (auto _ : state) {
    auto s = EncodeGlb(scene);
    bytes = s->size();
    benchmark::DoNotOptimize(s);
  }
  state.counters["glb_bytes"] = static_cast<double>(bytes);
}

void BM_Synthetic5s_EncodeFbx(benchmark::State& state) {
  const ExportScene scene = SyntheticScene();
  size_t bytes = 0;
  for (auto _ : state) {
    auto s = EncodeFbx(scene);
    bytes = s->size();
    benchmark::DoNotOptimize(s);
  }
  state.counters["fbx_bytes"] = static_cast<double>(bytes);
}

// ExportTake on a processed sample take (reads the files, writes glb, fbx, bvh, report into a temp folder).
void ExportSampleTake(benchmark::State& state, fs::path db, std::string session, std::string take) {
  const fs::path t = db / session / "takes" / take;
  TakeExportInputs in;
  in.session = session;
  in.take = take;
  in.skeleton = t / "skeleton_ik" / "skeleton.yaml";
  in.joints = t / "skeleton_ik" / "joints.csv";
  in.bvh = t / "skeleton_ik" / "motion.bvh";
  if (fs::exists(t / "object_motion" / "objects.csv")) in.objects = t / "object_motion" / "objects.csv";
  for (const auto& e : fs::directory_iterator(db / session / "objects")) {
    const std::string id = e.path().filename().string();
    in.object_ids.push_back(id);
    if (fs::exists(e.path() / "poisson_mesh" / "mesh.ply")) in.meshes[id] = e.path() / "poisson_mesh" / "mesh.ply";
  }
  const fs::path out = fs::temp_directory_path() / ("cc_export_bench_" + session + "_" + take);
  fs::create_directories(out);
  nlohmann::json report;
  for (auto _ : state) {
    auto r = ExportTake(in, {}, out);
    if (!r.ok()) {
      state.SkipWithError(r.status().ToString().c_str());
      return;
    }
    report = r->report;
  }
  state.counters["keys"] = report["keys"].get<double>();
  state.counters["glb_bytes"] = report["files"]["take.glb"].get<double>();
  state.counters["fbx_bytes"] = report["files"]["take.fbx"].get<double>();
  state.counters["take_s"] = report["keys"].get<double>() / report["fps"].get<double>();
  fs::remove_all(out);
}

BENCHMARK(BM_Synthetic5s_BvhBaseline)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Synthetic5s_BuildScene)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Synthetic5s_EncodeGlb)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Synthetic5s_EncodeFbx)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace closecap::exporter

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  if (const char* db = std::getenv("CLOSECAP_EXPORT_BENCH_DB"); db && fs::is_directory(db)) {
    std::vector<std::string> sessions;
    for (const auto& s : fs::directory_iterator(db))
      if (fs::is_directory(s.path() / "takes")) sessions.push_back(s.path().filename().string());
    std::sort(sessions.begin(), sessions.end());
    for (const auto& s : sessions) {
      std::vector<std::string> takes;
      for (const auto& t : fs::directory_iterator(fs::path(db) / s / "takes"))
        if (fs::exists(t.path() / "skeleton_ik" / "joints.csv")) takes.push_back(t.path().filename().string());
      std::sort(takes.begin(), takes.end());
      for (const auto& t : takes)
        benchmark::RegisterBenchmark(("BM_SampleTake_ExportTake/" + s + "/" + t).c_str(),
                                     closecap::exporter::ExportSampleTake, fs::path(db), s, t)
            ->Unit(benchmark::kMillisecond);
    }
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
