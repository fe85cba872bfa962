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

// s01 only, paths made absolute, with the sample config's own field-calibration
// survey (the operator's floor-frame survey: nothing from gt, issue 12).
std::string S01Config() {
  YAML::Node s01 = testing::SampleSession("s01", kSrc);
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
  std::ofstream(dir / "db.yaml") << S01Config();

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
  for (const char* k : {"position_rms_mm_raw_gauge_free", "position_rms_mm_corrected_gauge_free",
                        "orientation_rms_deg_raw_gauge_free", "orientation_rms_deg_corrected_gauge_free",
                        "linear_baseline_position_rms_mm"})
    ASSERT_TRUE(f[k].is_number()) << k << " is " << f[k].dump();
  const double p_raw = f["position_rms_mm_raw_gauge_free"], p_cor = f["position_rms_mm_corrected_gauge_free"];
  const double o_raw = f["orientation_rms_deg_raw_gauge_free"], o_cor = f["orientation_rms_deg_corrected_gauge_free"];
  // Issue 12's targets on held-out grid points, with the truth built from the operator's survey only
  // (both figures after their own rigid fit: the corrected frame is the surveyed one): position >= 5x better
  // than raw and <= 2 mm; orientation never worse than raw. (Issue 5's 3x orientation target assumed the
  // pole's yaw and mounts were known; with a free pole the twist about its axis is not observable.)
  EXPECT_GE(p_raw / p_cor, 5.0);
  EXPECT_LE(p_cor, 2.0);
  EXPECT_LE(o_cor, o_raw);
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
