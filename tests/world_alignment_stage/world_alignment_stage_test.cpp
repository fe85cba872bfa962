// world_alignment stage, end to end: the engine runs it on sample session s01
// (alone, and after field_calibration), then world_from_magnetic against the
// true world_from_transmitter (gt/scene.json) and every world-scan camera pose
// against gt/recordings/world_scan/camera.csv.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <vector>
#include <sstream>
#include <string>

#include "pipeline/config.h"
#include "pipeline/engine.h"
#include "pipeline/geometry.h"
#include "pipeline/stage.h"
#include "stages/eval_command/eval_report.h"
#include "stages/field_calibration/field_calibration.h"
#include "tests/world_alignment/gt_camera.h"

namespace fs = std::filesystem;
using closecap::Quat;
using closecap::Vec3;

namespace {

const fs::path kSource = CLOSECAP_SOURCE_DIR;
const fs::path kSession = kSource / "sample_sessions/s01";

std::string Slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

double AngleDeg(const Quat& a, const Quat& b) {
  return 2.0 * std::asin(std::min(1.0, (a.conjugate() * b).vec().norm())) * 180.0 / M_PI;
}

Quat QuatFromJson(const nlohmann::json& q) { return Quat(q[0], q[1], q[2], q[3]).normalized(); }
Vec3 VecFromJson(const nlohmann::json& v) { return Vec3(v[0], v[1], v[2]); }

class WorldAlignmentStageTest : public ::testing::Test {
 protected:
  fs::path tmp_;
  void SetUp() override {
    tmp_ = fs::temp_directory_path() / ("closecap_world_stage_" + std::to_string(::getpid()));
    fs::remove_all(tmp_);
    fs::create_directories(tmp_);
  }
  // CLOSECAP_KEEP_TMP=1 keeps the run folder for inspection.
  void TearDown() override {
    if (!std::getenv("CLOSECAP_KEEP_TMP")) fs::remove_all(tmp_);
  }

  // Writes a database config for s01 with the given pipeline (and extra session YAML).
  fs::path WriteConfig(const std::string& pipeline, bool with_field_calibration, const std::string& stations,
                       const std::string& options = "") {
    std::string fc;
    if (with_field_calibration) {
      // The field_calibration section of configs/sample.yaml, verbatim.
      std::string sample = Slurp(kSource / "configs/sample.yaml");
      size_t a = sample.find("    field_calibration:");
      size_t b = sample.find("    landmarks:", a);
      fc = sample.substr(a, b - a);
    }
    fs::path cfg = tmp_ / "db.yaml";
    std::ofstream f(cfg);
    f << "database: wtest\noutput: " << (tmp_ / "out").string() << "\npipeline: [" << pipeline << "]\n"
      << "sessions:\n  - id: s01\n    path: " << kSession.string() << "\n"
      << "    marker_layout: " << (kSource / "configs/layouts/s01.yaml").string() << "\n"
      << fc << "    landmarks:\n      recording: landmarks\n      stations: {" << stations << "}\n"
      // What the operator knows of the landmark sensors (as configs/sample.yaml): they lie on the floor at an
      // unknown turn, their centre half the housing's height above the corner.
      << "      sensor_offset_m: [0.0, 0.0, 0.0045]\n      orientation: unknown\n"
      << "    world_scan: world_scan\n";
    if (!options.empty()) f << "    options: {world_alignment: {" << options << "}}\n";
    return cfg;
  }
  // Runs the pipeline in process; returns the summary (failures named there).
  closecap::RunSummary Run(const fs::path& cfg, int jobs = 2, std::vector<std::string> force = {}) {
    auto db = closecap::LoadDatabaseConfig(cfg);
    EXPECT_TRUE(db.ok()) << db.status().ToString();
    if (!db.ok()) return {};
    db_ = std::make_unique<closecap::DatabaseConfig>(std::move(*db));
    auto dag = closecap::BuildDag(*db_, closecap::StageRegistry::Global());
    EXPECT_TRUE(dag.ok()) << dag.status().ToString();
    if (!dag.ok()) return {};
    closecap::RunOptions ro;
    ro.output = tmp_ / "out";
    ro.jobs = jobs;
    ro.progress = 0;
    ro.quiet = true;
    ro.force = std::move(force);
    auto sum = closecap::RunDag(*dag, ro);
    EXPECT_TRUE(sum.ok()) << sum.status().ToString();
    return sum.ok() ? *sum : closecap::RunSummary{};
  }
  static std::string Failures(const closecap::RunSummary& s) {
    std::string f;
    for (const auto& x : s.failures) f += x + "\n";
    return f;
  }
  std::unique_ptr<closecap::DatabaseConfig> db_;
  fs::path session_ = kSession;  // whose truth CheckAgainstTruth reads

  // The session block of configs/sample.yaml for `id`, with its paths made absolute.
  fs::path WriteSampleConfig(const std::string& id, const std::string& pipeline) {
    std::string sample = Slurp(kSource / "configs/sample.yaml");
    size_t a = sample.find("  - id: " + id);
    size_t b = sample.find("\n  - id: ", a + 1);
    std::string block = sample.substr(a, b == std::string::npos ? std::string::npos : b + 1 - a);
    auto abs = [&](const std::string& from, const fs::path& to) {
      size_t k = block.find(from);
      if (k != std::string::npos) block.replace(k, from.size(), to.string());
    };
    abs("../sample_sessions/" + id, kSource / "sample_sessions" / id);
    abs("layouts/" + id + ".yaml", kSource / "configs/layouts" / (id + ".yaml"));
    abs("marker_sets/", kSource / "configs/marker_sets/");
    abs("skeletons/", kSource / "configs/skeletons/");
    fs::path cfg = tmp_ / "db.yaml";
    std::ofstream f(cfg);
    f << "database: wtest\noutput: " << (tmp_ / "out").string() << "\npipeline: [" << pipeline << "]\n"
      << "sessions:\n" << block;
    return cfg;
  }

  // Camera poses of the world-scan frames against gt camera.csv: target 3 mm,
  // 0.5 deg (measured with the stage defaults, refinement lines: worst 0.83 mm, 0.034 deg over s01 and s02).
  void CheckCameras(const nlohmann::json& w) {
    const auto truth = closecap::world::test::ParseGtCameraCsv(Slurp(session_ / "gt/recordings/world_scan/camera.csv"));
    const auto& frames = w["world_scan"]["frames"];
    EXPECT_EQ(frames.size(), truth.size());
    EXPECT_GE(frames.size(), 4u);
    double worst_t = 0, worst_r = 0;
    for (const auto& f : frames) {
      EXPECT_TRUE(f.contains("world_from_camera")) << f.dump();
      EXPECT_EQ(truth.count(f["index"].get<long>()), 1u) << f.dump();
      if (!f.contains("world_from_camera") || !truth.count(f["index"].get<long>())) continue;
      const auto& gt = truth.at(f["index"].get<long>());
      Vec3 t = VecFromJson(f["world_from_camera"]["position_m"]);
      Quat q = QuatFromJson(f["world_from_camera"]["quaternion_wxyz"]);
      double et = (t - gt.translation).norm() * 1e3, er = AngleDeg(q, gt.rotation);
      std::printf("frame %ld: %zu markers, rms %.3f px, position error %.3f mm, rotation error %.4f deg\n",
                  f["index"].get<long>(), f["marker_ids"].size(), f["rms_px"].get<double>(), et, er);
      worst_t = std::max(worst_t, et);
      worst_r = std::max(worst_r, er);
      EXPECT_LT(f["rms_px"].get<double>(), 1.0);
    }
    EXPECT_LT(worst_t, 3.0);
    EXPECT_LT(worst_r, 0.5);
  }
  // With a field correction the landmarks are measured in the corrected frame,
  // the SURVEYED transmitter frame (issue 12: the survey's error is a rigid
  // transform world_alignment absorbs), so world_from_magnetic alone is not
  // comparable with the true world_from_transmitter. What matters is end to end:
  // every gt distortion-grid point inside the calibrated volume, distorted as the
  // tracker reports it, corrected, then mapped by world_from_magnetic, against its
  // true world position. Returns {RMS, worst} in mm.
  std::pair<double, double> EndToEndWorldError(const nlohmann::json& w, const fs::path& correction_json,
                                               const std::string& label) {
    auto corr = closecap::field_calibration::FieldCorrection::FromJson(Slurp(correction_json), correction_json.string());
    EXPECT_TRUE(corr.ok()) << corr.status().ToString();
    auto grid = closecap::evalreport::ReadDistortionGrid(session_ / "gt/distortion_grid.csv");
    EXPECT_TRUE(grid.ok()) << grid.status().ToString();
    if (!corr.ok() || !grid.ok()) return {1e9, 1e9};
    auto scene = nlohmann::json::parse(Slurp(session_ / "gt/scene.json"));
    const closecap::Rigid3 world_from_tx(QuatFromJson(scene["world_from_transmitter"]["quaternion_wxyz"]),
                               VecFromJson(scene["world_from_transmitter"]["position_m"]));
    const auto& m = w["world_from_magnetic"];
    const Vec3 t = VecFromJson(m["translation_m"]);
    const Quat q = QuatFromJson(m["quaternion_wxyz"]);
    const double s = m["scale"];
    double ss = 0, worst = 0;
    int n = 0;
    for (const auto& g : *grid) {
      if (!corr->Inside(g.distorted_pose.translation)) continue;
      const Vec3 est = s * (q * corr->Apply(g.distorted_pose).pose.translation) + t;
      const double e = (est - world_from_tx * g.true_pose.translation).norm() * 1e3;
      ss += e * e;
      worst = std::max(worst, e);
      ++n;
    }
    EXPECT_GT(n, 100) << label;
    const double rms = n ? std::sqrt(ss / n) : 1e9;
    std::printf("[%s] end to end (field correction + world_from_magnetic) over %d gt grid points inside the "
                "calibrated volume: RMS %.3f mm, worst %.3f mm\n", label.c_str(), n, rms, worst);
    return {rms, worst};
  }

  // Returns the worst mapped-point error, mm.
  double CheckAgainstTruth(const nlohmann::json& w, double max_t_mm, double max_worst_mm, double max_r_deg,
                           const std::string& label) {
    // True world_from_transmitter.
    auto scene = nlohmann::json::parse(Slurp(session_ / "gt/scene.json"));
    Vec3 t_true = VecFromJson(scene["world_from_transmitter"]["position_m"]);
    Quat q_true = QuatFromJson(scene["world_from_transmitter"]["quaternion_wxyz"]);
    const auto& m = w["world_from_magnetic"];
    Vec3 t = VecFromJson(m["translation_m"]);
    Quat q = QuatFromJson(m["quaternion_wxyz"]);
    double s = m["scale"];
    // Compare where it matters: the mapped positions over the work volume
    // (translation alone hides a scale error far from the transmitter).
    double worst_mm = 0;
    for (double x : {0.0, 0.5, 1.0})
      for (double y : {-0.5, 0.0, 0.5})
        for (double z : {0.0, 0.3}) {
          Vec3 p_world(x, y, z);
          Vec3 p_mag = q_true.conjugate() * (p_world - t_true);
          worst_mm = std::max(worst_mm, (s * (q * p_mag) + t - p_world).norm() * 1e3);
        }
    double ang = AngleDeg(q, q_true);
    std::printf("[%s] world_from_magnetic: translation error %.3f mm, worst mapped-point error over the work volume "
                "%.3f mm, rotation error %.4f deg, scale %.6f, landmark RMS %.3f mm / %.4f deg\n",
                label.c_str(), (t - t_true).norm() * 1e3, worst_mm, ang, s, m["rms_position_mm"].get<double>(),
                m["rms_orientation_deg"].get<double>());
    EXPECT_LT((t - t_true).norm() * 1e3, max_t_mm) << label;
    EXPECT_LT(worst_mm, max_worst_mm) << label;
    EXPECT_LT(ang, max_r_deg) << label;
    EXPECT_NEAR(s, 1.0, 0.01) << label;
    return worst_mm;
  }
};

TEST_F(WorldAlignmentStageTest, SampleSessionMatchesTruth) {
  ASSERT_TRUE(fs::exists(kSession / "session.yaml")) << "sample session missing: " << kSession;
  const std::string stations =
      "1: marker0_corner0, 2: marker0_corner2, 3: marker1_corner0, 4: marker1_corner2, 5: marker2_corner0, "
      "6: marker2_corner2, 7: marker3_corner0, 8: marker3_corner2";

  // 1. world_alignment alone (no field correction).
  fs::path cfg = WriteConfig("world_alignment", false, stations);
  auto sum = Run(cfg);
  ASSERT_EQ(sum.failed, 0) << Failures(sum);
  ASSERT_EQ(sum.executed, 1);
  fs::path node = tmp_ / "out/database/s01/world_alignment";
  ASSERT_TRUE(fs::exists(node / "world.json"));
  auto w = nlohmann::json::parse(Slurp(node / "world.json"));
  EXPECT_FALSE(w["world_from_magnetic"]["field_corrected"].get<bool>());
  EXPECT_EQ(w["landmarks"].size(), 8u);

  CheckCameras(w);
  // markers.csv: 4 rows per detected marker, header first.
  std::string csv = Slurp(node / "markers.csv");
  EXPECT_EQ(csv.rfind("frame,id,corner,x,y\n", 0), 0u);
  EXPECT_GT(std::count(csv.begin(), csv.end(), '\n'), 16);

  // Without the field correction the landmarks carry the simulated field
  // distortion (s01: ~7 mm landmark RMS, 1 deg) and, lying at an unknown turn,
  // give positions only, so this only checks the pipeline is sane (measured
  // with the operator's config, issue 12: 6.8 mm translation, 20.1 mm worst
  // point, 0.95 deg); accuracy is the corrected run below.
  const double worst_uncorrected = CheckAgainstTruth(w, 8.0, 25.0, 1.0, "uncorrected");
  std::string first_bytes = Slurp(node / "world.json");

  // Deterministic: a forced rerun writes the same bytes.
  {
    auto again = Run(cfg, 1, {"world_alignment*"});
    ASSERT_EQ(again.failed, 0) << Failures(again);
    ASSERT_EQ(again.executed, 1);
    EXPECT_EQ(Slurp(node / "world.json"), first_bytes);
  }

  // 2. after field_calibration: the landmark poses are corrected first.
  fs::remove_all(tmp_ / "out");
  cfg = WriteConfig("field_calibration, world_alignment", true, stations);
  auto sum2 = Run(cfg);
  ASSERT_EQ(sum2.failed, 0) << Failures(sum2);
  ASSERT_EQ(sum2.executed, 2);
  auto w2 = nlohmann::json::parse(Slurp(node / "world.json"));
  EXPECT_TRUE(w2["world_from_magnetic"]["field_corrected"].get<bool>());
  EXPECT_FALSE(w2["world_from_magnetic"]["used_orientations"].get<bool>());
  // End to end against the truth (see EndToEndWorldError). Issue 12's world target is 2 mm / 0.3 deg for
  // the alignment itself (closecap eval measures it against the corrected frame: s01 0.82 mm / 0.078 deg);
  // end to end it adds the field's residual (s01: 1.22 mm RMS gauge-free). Measured: RMS 1.71 mm, worst
  // 3.29 mm (s02: 1.76, 3.65); bounds: RMS 2.5 mm (2 mm world and the field's 1.2 mm in quadrature, rounded
  // up), worst 10 mm.
  const auto [rms_corrected, worst_corrected] =
      EndToEndWorldError(w2, tmp_ / "out/database/s01/field_calibration/correction.json", "field-corrected");
  EXPECT_LT(rms_corrected, 2.5);
  EXPECT_LT(worst_corrected, 10.0);
  EXPECT_LT(worst_corrected, worst_uncorrected / 4);
}

// s02 from configs/sample.yaml as shipped (other layout, transmitter pose and markers).
TEST_F(WorldAlignmentStageTest, SampleSessionS02MatchesTruth) {
  session_ = kSource / "sample_sessions/s02";
  ASSERT_TRUE(fs::exists(session_ / "session.yaml")) << "sample session missing: " << session_;
  auto sum = Run(WriteSampleConfig("s02", "field_calibration, world_alignment"));
  ASSERT_EQ(sum.failed, 0) << Failures(sum);
  auto w = nlohmann::json::parse(Slurp(tmp_ / "out/database/s02/world_alignment/world.json"));
  CheckCameras(w);
  // End to end, as for s01 (a keyed pole: the field's mean rotation per height stays uncorrected).
  const auto [rms, worst] =
      EndToEndWorldError(w, tmp_ / "out/database/s02/field_calibration/correction.json", "s02 field-corrected");
  EXPECT_LT(rms, 2.5);
  EXPECT_LT(worst, 10.0);
}

TEST_F(WorldAlignmentStageTest, UnknownLandmarkMarkerIsAClearError) {
  ASSERT_TRUE(fs::exists(kSession / "session.yaml")) << "sample session missing: " << kSession;
  fs::path cfg = WriteConfig("world_alignment", false, "1: marker9_corner0, 2: marker0_corner2, 3: marker1_corner0");
  auto sum = Run(cfg);
  ASSERT_EQ(sum.failed, 1);
  std::string f = Failures(sum);
  EXPECT_NE(f.find("marker 9 is not in the layout"), std::string::npos) << f;
  EXPECT_NE(f.find("station 1"), std::string::npos) << f;
}

}  // namespace
