// The transmitter-frame survey (a lab that measured every pole placement's base
// position and yaw in the transmitter frame, docs/config.md) still drives the
// field_calibration stage: here the "survey" is sample s01's truth (gt/, which
// only a test may read), so the correction must beat raw by the issue-5 margin
// on held-out grid points; the pole sensors' mounts (0.5-1.5 deg, not in this
// schema) stay in the orientation truth.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <fstream>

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

TEST(TransmitterFrameSurvey, FieldCalibrationFromSurveyedBasesAndYaws) {
  const fs::path gt = kSrc / "sample_sessions" / "s01" / "gt";
  ASSERT_TRUE(fs::exists(gt / "field_calibration.json")) << gt;
  const auto fcj = nlohmann::json::parse(*ReadFile(gt / "field_calibration.json"));
  const auto scene = nlohmann::json::parse(*ReadFile(gt / "scene.json"));
  const auto& q = scene["world_from_transmitter"]["quaternion_wxyz"];
  const Quat world_from_tx(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
  const Quat tx_from_world = world_from_tx.conjugate();
  const Vec3 dir = tx_from_world * Vec3::UnitZ();

  YAML::Node s01 = testing::SampleSession("s01", kSrc);
  YAML::Node fc;
  fc["pole_stations"] = s01["field_calibration"]["pole_stations"];
  fc["pole_spacing_m"] = s01["field_calibration"]["pole_spacing_m"];
  fc["pole_direction"] = std::vector<double>{dir.x(), dir.y(), dir.z()};
  // The pole sensors at yaw 0 are squared to the floor: transmitter_from_sensor = transmitter_from_world.
  fc["pole_sensor_rotation"] = std::vector<double>{tx_from_world.w(), tx_from_world.x(), tx_from_world.y(),
                                                   tx_from_world.z()};
  fc["grid_spacing_m"] = 0.25;
  for (const auto& c : fcj["cells"]) {
    YAML::Node p;
    p["recording"] = c["label"].get<std::string>();
    p["cell"] = std::vector<int>{c["cell"][0].get<int>(), c["cell"][1].get<int>()};
    p["base_m"] = c["base_sensor_transmitter_m"].get<std::vector<double>>();
    p["yaw_deg"] = c["pole_yaw_deg"].get<double>();  // about world up, i.e. about the pole's direction
    fc["positions"].push_back(p);
  }
  s01["field_calibration"] = fc;
  YAML::Node db;
  db["database"] = "tx_survey";
  db["pipeline"] = std::vector<std::string>{"tracker_import", "field_calibration"};
  db["sessions"].push_back(s01);
  const fs::path dir_out = fs::temp_directory_path() / ("cc_tx_survey_" + std::to_string(::getpid()));
  fs::remove_all(dir_out);
  fs::create_directories(dir_out);
  YAML::Emitter em;
  em << db;
  std::ofstream(dir_out / "db.yaml") << em.c_str() << "\n";

  Child run = Spawn({kBin + "/closecap", "run", (dir_out / "db.yaml").string(), "--output", (dir_out / "out").string(),
                     "--only", "field_calibration@s01", "--no-progress", "--jobs", "2"},
                    dir_out / "run");
  ASSERT_TRUE(WaitFor(&run, 120)) << "closecap run hung";
  ASSERT_EQ(run.ExitCode(), 0) << run.Stdout() << run.Stderr();
  Child ev = Spawn({kBin + "/closecap", "eval", (dir_out / "out").string(), "--gt", gt.string(), "--session", "s01",
                    "--json", (dir_out / "eval.json").string()},
                   dir_out / "eval");
  ASSERT_TRUE(WaitFor(&ev, 60));
  ASSERT_EQ(ev.ExitCode(), 0) << ev.Stderr();
  const auto f = nlohmann::json::parse(*ReadFile(dir_out / "eval.json"))["sessions"]["s01"]["field_calibration"];
  const double p_raw = f["position_rms_mm_raw_gauge_free"], p_cor = f["position_rms_mm_corrected_gauge_free"];
  const double o_raw = f["orientation_rms_deg_raw_gauge_free"], o_cor = f["orientation_rms_deg_corrected_gauge_free"];
  std::printf("transmitter-frame survey: position %.3f -> %.3f mm, orientation %.3f -> %.3f deg, gauge %.3f mm\n",
              p_raw, p_cor, o_raw, o_cor, f["gauge_translation_mm"].get<double>());
  // Issue 5/12 position targets; the truth is exact up to the mounts, so the frame gauge is ~0.
  EXPECT_GE(p_raw / p_cor, 5.0);
  EXPECT_LE(p_cor, 2.0);
  EXPECT_LE(o_cor, o_raw);
  EXPECT_LT(f["gauge_translation_mm"].get<double>(), 0.5);
  fs::remove_all(dir_out);
}

}  // namespace
}  // namespace closecap
