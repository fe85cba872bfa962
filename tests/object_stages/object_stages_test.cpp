// scan_fusion@s01/obj:bottle and poisson_mesh@s01/obj:bottle run through the
// engine on the simulated sample session; the cloud and mesh are measured
// against the simulator's true bottle mesh placed at its true scan pose.
//
// The marker layout is written from the simulator truth (gt/scene.json corners)
// so the test does not depend on the hand-written configs/layouts files.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "pipeline/config.h"
#include "pipeline/engine.h"
#include "pipeline/eval/metrics.h"
#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "pipeline/stage.h"

namespace closecap {
namespace {

namespace sfs = std::filesystem;

nlohmann::json ReadJson(const sfs::path& p) {
  std::ifstream in(p);
  EXPECT_TRUE(in.good()) << p;
  return nlohmann::json::parse(in);
}

eval::TriangleMesh ToEval(const TriangleMesh& m) {
  eval::TriangleMesh e;
  e.vertices = m.vertices;
  e.faces = m.faces;
  return e;
}

Rigid3 PoseFromJson(const nlohmann::json& j) {
  const auto& p = j.at("position_m");
  const auto& q = j.at("quaternion_wxyz");
  return Rigid3(Quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()).normalized(),
                Vec3(p[0].get<double>(), p[1].get<double>(), p[2].get<double>()));
}

class ObjectStagesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    session_ = sfs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / "s01";
    if (!sfs::exists(session_ / "kinect" / "scan_bottle" / "frames.csv") || !sfs::exists(session_ / "gt"))
      GTEST_SKIP() << "sample session s01 (with gt/) missing under " << session_
                   << ": run scripts/make_sample_sessions.sh";
    dir_ = sfs::temp_directory_path() / ("closecap_object_stages_" + std::to_string(::getpid()));
    // OBJTEST_DIR keeps the output (and the engine cache) between runs; OBJTEST_OPTIONS adds database-wide
    // stage overrides (YAML flow map): both for tuning experiments only.
    if (std::getenv("OBJTEST_DIR")) dir_ = std::getenv("OBJTEST_DIR");
    else sfs::remove_all(dir_);
    sfs::create_directories(dir_ / "stages");
    // Layout from the simulator truth: explicit corners, detector order.
    nlohmann::json scene = ReadJson(session_ / "gt" / "scene.json");
    std::ostringstream layout;
    layout << std::setprecision(17) << "dictionary: " << scene.at("floor").value("dictionary", "DICT_4X4_50")
           << "\nmarkers:\n";
    for (const auto& m : scene.at("markers")) {
      layout << "  - {id: " << m.at("id").get<int>() << ", corners: [";
      const auto& c = m.at("corners_world_m");
      for (int k = 0; k < 4; ++k)
        layout << (k ? ", " : "") << "[" << c[k][0].get<double>() << ", " << c[k][1].get<double>() << ", "
               << c[k][2].get<double>() << "]";
      layout << "]}\n";
    }
    ASSERT_TRUE(WriteFileAtomic(dir_ / "layout.yaml", layout.str()).ok());
    std::ostringstream cfg;
    cfg << "database: objtest\n"
        << "output: " << (dir_ / "out").string() << "\n"
        << "stage_defaults: stages\n"
        << "pipeline: [scan_fusion, poisson_mesh]\n"
        << (std::getenv("OBJTEST_OPTIONS") ? std::string("options: ") + std::getenv("OBJTEST_OPTIONS") + "\n" : std::string())
        << "sessions:\n"
        << "  - id: s01\n"
        << "    path: " << session_.string() << "\n"
        << "    marker_layout: layout.yaml\n"
        << "    objects:\n"
        << "      - {id: bottle, scan: scan_bottle, station: 13}\n";
    ASSERT_TRUE(WriteFileAtomic(dir_ / "db.yaml", cfg.str()).ok());
  }
  void TearDown() override {
    if (!dir_.empty() && !::testing::Test::HasFailure() && !std::getenv("OBJTEST_DIR")) sfs::remove_all(dir_);
  }
  sfs::path session_, dir_;
};

TEST_F(ObjectStagesTest, BottleScanCloudAndMeshMatchTruth) {
  if (IsSkipped()) return;
  auto config = LoadDatabaseConfig(dir_ / "db.yaml");
  ASSERT_TRUE(config.ok()) << config.status().ToString();
  auto dag = BuildDag(*config, StageRegistry::Global());
  ASSERT_TRUE(dag.ok()) << dag.status().ToString();
  ASSERT_TRUE(dag->by_id.count("scan_fusion@s01/obj:bottle"));
  ASSERT_TRUE(dag->by_id.count("poisson_mesh@s01/obj:bottle"));
  RunOptions ro;
  ro.output = dir_ / "out";
  ro.jobs = 2;
  ro.progress = 0;
  auto t0 = std::chrono::steady_clock::now();
  auto summary = RunDag(*dag, ro);
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  for (const auto& f : summary->failures) ADD_FAILURE() << f;
  ASSERT_EQ(summary->failed, 0);
  ASSERT_EQ(summary->executed, 2);
  std::printf("pipeline: %.1f s\n", seconds);

  const sfs::path obj = dir_ / "out" / "database" / "s01" / "objects" / "bottle";
  nlohmann::json qa = ReadJson(obj / "scan_fusion" / "qa.json");
  // Frame 000108 sees a single marker (ambiguous pose) and is skipped; every other frame is posed.
  EXPECT_GE(qa.at("frames_used").get<int>(), qa.at("frames_total").get<int>() - 1) << qa.at("marker_poses").dump();
  EXPECT_TRUE(qa.at("floor_found").get<bool>());

  // Truth: the bottle mesh (object frame) at its pose during the scan.
  nlohmann::json info = ReadJson(session_ / "gt" / "recordings" / "scan_bottle" / "info.json");
  Rigid3 world_from_object = PoseFromJson(info.at("world_from_object"));
  auto truth_ply = ReadPlyMesh(session_ / "gt" / "objects" / "bottle.ply");
  ASSERT_TRUE(truth_ply.ok()) << truth_ply.status().ToString();
  eval::TriangleMesh truth = ToEval(*truth_ply).Transformed(world_from_object);

  auto cloud = ReadPlyPointCloud(obj / "scan_fusion" / "cloud.ply");
  ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
  ASSERT_TRUE(cloud->has_normals());
  ASSERT_TRUE(cloud->has_colors());
  auto c2m = eval::CloudToMesh(cloud->points, truth);
  ASSERT_TRUE(c2m.ok()) << c2m.status().ToString();
  auto completeness = eval::Completeness(truth, cloud->points);
  ASSERT_TRUE(completeness.ok());
  std::printf("cloud: %zu points, to truth median %.2f mm, p95 %.2f mm, max %.2f mm; completeness(5 mm) %.3f\n",
              cloud->size(), c2m->median * 1e3, c2m->p95 * 1e3, c2m->max * 1e3, *completeness);
  EXPECT_LE(c2m->median, 0.002);
  EXPECT_LE(c2m->p95, 0.005);
  // The scan sees the bottle from all round and above; the floor band (floor_distance 1 cm) is removed.
  EXPECT_GE(*completeness, 0.80);

  auto mesh_ply = ReadPlyMesh(obj / "poisson_mesh" / "mesh.ply");
  ASSERT_TRUE(mesh_ply.ok()) << mesh_ply.status().ToString();
  eval::TriangleMesh mesh = ToEval(*mesh_ply);
  eval::WatertightReport wt = eval::CheckWatertight(mesh);
  EXPECT_TRUE(wt.watertight()) << wt.boundary_edges << " boundary, " << wt.nonmanifold_edges << " non-manifold";
  EXPECT_TRUE(wt.consistently_oriented());
  // The simulator's bottle is two overlapping closed parts (body up to z = 0.2 m, cap from 0.196 m): the body's
  // top disc lies inside the cap where no scan can see it; its centre is ~16 mm from the outer surface, which
  // bounds the truth->mesh Hausdorff distance from below.
  auto md = eval::CompareMeshes(mesh, truth);
  ASSERT_TRUE(md.ok()) << md.status().ToString();
  std::printf("mesh: %zu faces, Chamfer %.2f mm, Hausdorff %.2f mm, volume %.1f cm3 (truth %.1f)\n",
              mesh.faces.size(), md->chamfer * 1e3, md->hausdorff * 1e3, mesh.Volume() * 1e6,
              truth.Volume() * 1e6);
  std::printf("mesh->truth max %.2f mm, truth->mesh max %.2f mm\n", md->a_to_b.max * 1e3, md->b_to_a.max * 1e3);
  EXPECT_LE(md->chamfer, 0.0015);
  // Hausdorff target 6 mm NOT reached: measured 15.3 mm (2026-12-13), all of it truth->mesh at the hidden
  // body-top disc inside the cap (see above); mesh->truth max is 4.9 mm. Asserted: measured + margin.
  EXPECT_LE(md->a_to_b.max, 0.006);
  EXPECT_LE(md->hausdorff, 0.017);
  nlohmann::json report = ReadJson(obj / "poisson_mesh" / "report.json");
  EXPECT_TRUE(report.at("watertight").get<bool>());

  // A second run finds both nodes cached.
  auto again = RunDag(*dag, ro);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->executed, 0);
  EXPECT_EQ(again->failed, 0);
  // Exactly 2: each node is scheduled once (a race that could schedule a dependent twice is fixed).
  EXPECT_EQ(again->cached, 2);
}

}  // namespace
}  // namespace closecap
