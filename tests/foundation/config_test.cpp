#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <yaml-cpp/yaml.h>

#include "pipeline/config.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;

class ConfigTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("cc_cfg_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "s01");
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path Write(const std::string& text) {
    fs::path p = dir_ / "db.yaml";
    std::ofstream(p) << text;
    return p;
  }
  fs::path dir_;
};

TEST_F(ConfigTest, LoadsSessionsTakesAndOptions) {
  auto r = LoadDatabaseConfig(Write(R"(database: demo
sessions:
  - id: s01
    path: s01
    rig: {1: right_thumb_tip, 13: bottle}
    objects:
      - {id: bottle, scan: scan_bottle, station: 13}
    takes:
      - id: t01
        objects: [bottle]
        options: {template_alignment: {icp_max_distance_m: 0.02}}
)"));
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->sessions.size(), 1u);
  const auto& s = r->sessions[0];
  EXPECT_EQ(s.rig.at(13), "bottle");
  ASSERT_EQ(s.takes.size(), 1u);
  EXPECT_EQ(s.takes[0].recording, "t01");  // defaults to the take id
  EXPECT_DOUBLE_EQ(s.takes[0].options["template_alignment"]["icp_max_distance_m"].get<double>(), 0.02);
  EXPECT_EQ(s.path, (dir_ / "s01").lexically_normal());
}

TEST_F(ConfigTest, UnknownKeyNamesFileLineAndKeyPath) {
  auto r = LoadDatabaseConfig(Write("database: demo\nsessions:\n  - id: s01\n    path: s01\n    takes:\n      - id: t01\n        objcts: [x]\n"));
  ASSERT_FALSE(r.ok());
  const std::string& m = r.status().message();
  EXPECT_NE(m.find("db.yaml:7:"), std::string::npos) << m;
  EXPECT_NE(m.find("sessions[0].takes[0].objcts"), std::string::npos) << m;
  EXPECT_NE(m.find("unknown key"), std::string::npos) << m;
}

TEST_F(ConfigTest, WrongTypeAndMissingFolderAreErrors) {
  auto r = LoadDatabaseConfig(Write(
      "database: demo\nsessions:\n  - id: s01\n    path: nope\n    objects:\n      - {id: cup, station: abc}\n"));
  ASSERT_FALSE(r.ok());
  const std::string& m = r.status().message();
  EXPECT_NE(m.find("sessions[0].path: file not found"), std::string::npos) << m;
  EXPECT_NE(m.find("sessions[0].objects[0].station: expected an integer in [1, 16], got 'abc'"), std::string::npos) << m;
}

TEST_F(ConfigTest, TakeNamingUnknownObjectIsAnError) {
  auto r = LoadDatabaseConfig(Write(
      "database: demo\nsessions:\n  - id: s01\n    path: s01\n    takes:\n      - {id: t01, objects: [ghost]}\n"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("unknown object 'ghost'"), std::string::npos);
}

TEST_F(ConfigTest, YamlSyntaxErrorHasLine) {
  auto r = LoadDatabaseConfig(Write("database: demo\nsessions: [\n"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("YAML syntax error"), std::string::npos);
}

TEST(MergeOptions, TypesFollowDefaults) {
  nlohmann::json base = {{"voxel_m", 0.005}, {"iterations", 50}, {"method", "icp"}, {"nested", {{"a", true}}}};
  ASSERT_TRUE(MergeOptions(&base, {{"voxel_m", 1}, {"nested", {{"a", false}}}}, "x").ok());
  EXPECT_TRUE(base["voxel_m"].is_number_float());  // 1 -> 1.0: canonical for hashing
  EXPECT_EQ(base["nested"]["a"], false);
  Status st = MergeOptions(&base, {{"iteratons", 3}}, "stages.fc");
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("stages.fc.iteratons: unknown option"), std::string::npos) << st.message();
  st = MergeOptions(&base, {{"iterations", 2.5}}, "stages.fc");
  EXPECT_NE(st.message().find("expected an integer"), std::string::npos) << st.message();
}

TEST_F(ConfigTest, RecordingLabelsArePlainLabels) {
  // Labels become paths inside the session (kinect/<label>/, liberty/<label>.txt).
  auto r = LoadDatabaseConfig(Write(R"(database: demo
sessions:
  - id: s01
    path: s01
    landmarks: {recording: .hidden, stations: {1: a}}
    world_scan: ../../../../elsewhere/scan
    objects:
      - {id: bottle, scan: "../../../../elsewhere/scan", station: 13}
    takes:
      - {id: t01, recording: "a/b"}
      - {id: t02, recording: take_02.v2}
)"));
  ASSERT_FALSE(r.ok());
  const std::string& m = r.status().message();
  EXPECT_NE(m.find("sessions[0].landmarks.recording: recording label '.hidden' starts with '.'"), std::string::npos) << m;
  EXPECT_NE(m.find("sessions[0].world_scan: recording label '../../../../elsewhere/scan' may only use letters"),
            std::string::npos) << m;
  EXPECT_NE(m.find("db.yaml:8:28: sessions[0].objects[0].scan: recording label '../../../../elsewhere/scan'"), std::string::npos) << m;
  EXPECT_NE(m.find("sessions[0].takes[0].recording: recording label 'a/b'"), std::string::npos) << m;
  EXPECT_EQ(m.find("take_02.v2"), std::string::npos) << m;
}

TEST_F(ConfigTest, RecordingLabelsMustBeRecordingsOfTheSession) {
  std::ofstream(dir_ / "s01" / "session.yaml")
      << "format_version: 1\nid: s01\nrecordings:\n  - {label: scan_bottle, kind: object_scan}\n"
      << "  - {label: t01, kind: take}\n";
  auto r = LoadDatabaseConfig(Write(R"(database: demo
sessions:
  - id: s01
    path: s01
    objects:
      - {id: bottle, scan: scan_bottle, station: 13}
      - {id: cup, scan: scan_cup, station: 14}
    takes:
      - {id: t01}
      - {id: t02}
)"));
  ASSERT_FALSE(r.ok());
  const std::string& m = r.status().message();
  EXPECT_NE(m.find("db.yaml:7:25: sessions[0].objects[1].scan: 'scan_cup' is not a recording of session s01"),
            std::string::npos) << m;
  // A take's recording defaults to its id.
  EXPECT_NE(m.find("sessions[0].takes[1].recording: 't02' is not a recording of session s01"), std::string::npos) << m;
  EXPECT_EQ(m.find("scan_bottle"), std::string::npos) << m;
  EXPECT_EQ(m.find("'t01'"), std::string::npos) << m;
}

TEST_F(ConfigTest, IntegersAreRangeCheckedWithTheKeyAndRange) {
  auto r = LoadDatabaseConfig(Write(R"(database: demo
sessions:
  - id: s01
    path: s01
    rig: {4294967298: right_thumb_tip}
    field_calibration:
      pole_stations: [1, 4294967298]
      pole_spacing_m: 0.1
      positions:
        - {recording: fc0, cell: [1e12, 0]}
        - {recording: fc1, cell: [0.5, 2]}
    objects:
      - {id: bottle, scan: scan_bottle, station: 99999999999999999999}
)"));
  ASSERT_FALSE(r.ok());
  const std::string& m = r.status().message();
  EXPECT_NE(m.find("sessions[0].rig.4294967298: 4294967298 is out of range: expected an integer in [1, 16]"),
            std::string::npos) << m;
  EXPECT_NE(m.find("field_calibration.pole_stations[1]: 4294967298 is out of range"), std::string::npos) << m;
  EXPECT_NE(m.find("positions[0].cell[0]: 1e12 is out of range: expected an integer in [0, 2147483647]"),
            std::string::npos) << m;
  EXPECT_NE(m.find("positions[1].cell[0]: expected an integer in [0, 2147483647], got '0.5'"), std::string::npos) << m;
  EXPECT_NE(m.find("objects[0].station: 99999999999999999999 is out of range: expected an integer in [1, 16]"),
            std::string::npos) << m;
}

TEST_F(ConfigTest, FloorFrameSurveyAndLandmarkOffsets) {
  auto r = LoadDatabaseConfig(Write(R"(database: demo
sessions:
  - id: s01
    path: s01
    field_calibration:
      pole_stations: [1, 2, 3]
      pole_spacing_m: 0.18
      transmitter: {position_m: [-0.15, 0.0, 0.05], rotation_zyx_deg: [0, 0, 180], position_sigma_m: 0.002, rotation_sigma_deg: 0.5}
      grid: {origin_m: [0.0, -0.5], spacing_m: 0.25, base_height_m: 0.05}
      pole_yaw: {keyed_sigma_deg: 1.0}
      positions:
        - {recording: fc0, cell: [1, 2]}
    landmarks: {recording: lm, stations: {1: marker0_corner0}, sensor_offset_m: [0, 0, 0.0045], orientation: unknown}
)"));
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const SessionConfig& s = r->sessions.at(0);
  ASSERT_TRUE(s.field_calibration->transmitter.has_value());
  EXPECT_EQ(s.field_calibration->transmitter->rotation_zyx_deg[2], 180);
  EXPECT_EQ(s.field_calibration->grid.spacing_m, 0.25);
  EXPECT_EQ(s.field_calibration->grid.origin_m[1], -0.5);
  EXPECT_FALSE(s.field_calibration->yaw_free);
  EXPECT_EQ(s.field_calibration->yaw_keyed_sigma_deg, 1.0);
  EXPECT_EQ(s.field_calibration->positions.at(0).col, 2);
  EXPECT_EQ(s.landmarks->sensor_offset_m[2], 0.0045);
  EXPECT_FALSE(s.landmarks->orientation_known);
}

TEST_F(ConfigTest, FloorFrameSurveyRefusesTransmitterFrameKeys) {
  auto r = LoadDatabaseConfig(Write(R"(database: demo
sessions:
  - id: s01
    path: s01
    field_calibration:
      pole_stations: [1, 2, 3]
      pole_spacing_m: 0.18
      pole_sensor_rotation: [0, 1, 0, 0]
      transmitter: {position_m: [0, 0, 0], rotation_zyx_deg: [0, 0, 0]}
      pole_yaw: sideways
      positions:
        - {recording: fc0, cell: [0, 0], yaw_deg: 3.1}
    landmarks: {recording: lm, stations: {1: marker0_corner0}, orientation: roughly}
)"));
  ASSERT_FALSE(r.ok());
  const std::string& m = r.status().message();
  EXPECT_NE(m.find("field_calibration.grid: a floor-frame survey (transmitter) needs the nominal grid"),
            std::string::npos) << m;
  EXPECT_NE(m.find("field_calibration.pole_sensor_rotation: 'pole_sensor_rotation' belongs to the transmitter-frame survey"),
            std::string::npos) << m;
  EXPECT_NE(m.find("field_calibration.pole_yaw: expected 'free' or {keyed_sigma_deg: S}"), std::string::npos) << m;
  EXPECT_NE(m.find("positions[0]: base_m and yaw_deg belong to the transmitter-frame survey"), std::string::npos) << m;
  EXPECT_NE(m.find("landmarks.orientation: expected 'marker' or 'unknown', got 'roughly'"), std::string::npos) << m;
}

TEST(MergeOptions, IntegerOptionsDoNotWrap) {
  nlohmann::json base = {{"frames", 30}, {"scale", 1.0}};
  auto merge = [&](const std::string& yaml) {
    nlohmann::json b = base;
    YAML::Node n = YAML::Load(yaml);
    return MergeOptions(&b, YamlToJson(&n), "options.s");
  };
  Status st = merge("{frames: 4294967298}");
  EXPECT_NE(st.message().find("options.s.frames: 4294967298 is out of range: expected an integer in [-2147483648, "
                              "2147483647]"),
            std::string::npos) << st.message();
  st = merge("{frames: 99999999999999999999}");
  EXPECT_NE(st.message().find("options.s.frames: 1e+20 is out of range"), std::string::npos) << st.message();
  st = merge("{frames: -2147483648}");
  EXPECT_TRUE(st.ok()) << st.message();
}

}  // namespace
}  // namespace closecap
