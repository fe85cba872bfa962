// End to end: `closecap run` (tracker_import + field_calibration) on sample
// session s01, then `closecap eval` against its ground truth, asserting the
// field-calibration targets of issue 5 on grid points the calibration did not
// use.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "pipeline/fs.h"
#include "pipeline/geometry.h"
#include "tests/common/child_process.h"
#include "tests/common/sample_config.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;
using testing::Child;
using testing::Spawn;
using testing::WaitFor;

const std::string kBin = CLOSECAP_BIN_DIR;
const fs::path kSrc = CLOSECAP_SOURCE_DIR;

// Station 1's true orientation in gt/recordings/<label>/sensors_static.csv.
Quat FirstStationOrientation(const fs::path& csv) {
  std::ifstream in(csv);
  std::string header, row;
  std::getline(in, header);
  std::getline(in, row);
  std::vector<double> v;
  std::stringstream ss(row);
  std::string c;
  while (std::getline(ss, c, ',')) v.push_back(std::stod(c));
  return v.size() >= 8 ? Quat(v[4], v[5], v[6], v[7]).normalized() : Quat::Identity();
}

// s01 only, paths made absolute; the pole survey (pole_sensor_rotation and
// yaw_deg) derived from the gt when the sample config lacks it.
std::string S01Config(const fs::path& gt) {
  YAML::Node s01 = testing::SampleSession("s01", kSrc);
  YAML::Node fc = s01["field_calibration"];
  bool has_yaw = false;
  for (const auto& p : fc["positions"]) has_yaw |= static_cast<bool>(p["yaw_deg"]);
  if (!fc["pole_sensor_rotation"] && !has_yaw) {
    auto d = fc["pole_direction"].as<std::vector<double>>();
    Vec3 dir = Vec3(d[0], d[1], d[2]).normalized();
    Quat rot0;
    bool first = true;
    for (auto p : fc["positions"]) {
      Quat q = FirstStationOrientation(gt / "recordings" / p["recording"].as<std::string>() / "sensors_static.csv");
      if (first) {
        rot0 = q;
        fc["pole_sensor_rotation"] = std::vector<double>{q.w(), q.x(), q.y(), q.z()};
        first = false;
      }
      Quat rel = q * rot0.inverse();
      if (rel.w() < 0) rel.coeffs() *= -1.0;
      p["yaw_deg"] = 2.0 * std::atan2(rel.vec().dot(dir), rel.w()) * 180.0 / M_PI;
    }
  }
  YAML::Node out;
  out["database"] = "eval_e2e";
  out["pipeline"] = std::vector<std::string>{"tracker_import", "field_calibration"};
  out["sessions"].push_back(s01);
  YAML::Emitter em;
  em << out;
  return std::string(em.c_str()) + "\n";
}

TEST(EvalE2E, FieldCalibrationMeetsIssue5Targets) {
  const fs::path gt = kSrc / "sample_sessions" / "s01" / "gt";
  ASSERT_TRUE(fs::exists(gt / "distortion_grid.csv")) << "sample session s01 missing at " << gt;
  fs::path dir = fs::temp_directory_path() / ("cc_eval_e2e_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "db.yaml") << S01Config(gt);

  Child run = Spawn({kBin + "/closecap", "run", (dir / "db.yaml").string(), "--output", (dir / "out").string(),
                     "--only", "field_calibration@s01", "--no-progress", "--jobs", "2"},
                    dir / "run");
  ASSERT_TRUE(WaitFor(&run, 100)) << "closecap run hung";
  ASSERT_EQ(run.ExitCode(), 0) << run.Stdout() << run.Stderr();

  Child ev = Spawn({kBin + "/closecap", "eval", (dir / "out").string(), "--gt", gt.string(), "--session", "s01",
                    "--json", (dir / "eval.json").string()},
                   dir / "eval");
  ASSERT_TRUE(WaitFor(&ev, 60)) << "closecap eval hung";
  ASSERT_EQ(ev.ExitCode(), 0) << ev.Stdout() << ev.Stderr();
  std::cout << ev.Stdout();
  auto text = ReadFile(dir / "eval.json");
  ASSERT_TRUE(text.ok()) << text.status().message();
  auto j = nlohmann::json::parse(*text);
  const auto& f = j["sessions"]["s01"]["field_calibration"];
  for (const char* k : {"position_rms_mm_raw", "position_rms_mm_corrected", "linear_baseline_position_rms_mm",
                        "orientation_rms_deg_raw", "orientation_rms_deg_corrected"})
    ASSERT_TRUE(f[k].is_number()) << k << " is " << f[k].dump();
  const double p_raw = f["position_rms_mm_raw"], p_cor = f["position_rms_mm_corrected"];
  const double p_lin = f["linear_baseline_position_rms_mm"];
  const double o_raw = f["orientation_rms_deg_raw"], o_cor = f["orientation_rms_deg_corrected"];
  // Issue 5: position RMS reduced >= 5x and <= 2 mm; orientation RMS reduced >= 3x; better than linear.
  EXPECT_GE(p_raw / p_cor, 5.0);
  EXPECT_LE(p_cor, 2.0);
  EXPECT_GE(o_raw / o_cor, 3.0);
  EXPECT_LT(p_cor, p_lin);
  // Stages not in this pipeline are reported missing, never 0.
  EXPECT_TRUE(j["sessions"]["s01"]["world_alignment"]["translation_error_mm"].is_null());
  EXPECT_TRUE(j["sessions"]["s01"]["objects"]["cup"]["cloud_median_mm"].is_null());

  // A bad OUTPUT_DIR or gt dir: clear error, non-zero exit.
  Child bad = Spawn({kBin + "/closecap", "eval", (dir / "nope").string(), "--gt", gt.string()}, dir / "bad");
  ASSERT_TRUE(WaitFor(&bad, 30));
  EXPECT_NE(bad.ExitCode(), 0);
  EXPECT_NE(bad.Stderr().find("nope"), std::string::npos) << bad.Stderr();
  Child bad_gt = Spawn({kBin + "/closecap", "eval", (dir / "out").string(), "--gt", dir.string()}, dir / "badgt");
  ASSERT_TRUE(WaitFor(&bad_gt, 30));
  EXPECT_NE(bad_gt.ExitCode(), 0);
  EXPECT_NE(bad_gt.Stderr().find("scene.json"), std::string::npos) << bad_gt.Stderr();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace closecap
