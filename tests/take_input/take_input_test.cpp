// stages/take_input: known answers for the shared take loader's queries.
#include <gtest/gtest.h>

#include "stages/take_input/take_input.h"

namespace closecap::take_input {
namespace {

// Station 3 still at (1, 2, 3) for 0.5 s at 240 Hz with +-0.5 mm alternating noise, then moving +x at 0.5 m/s.
std::vector<tracker::TrackerSample> Samples() {
  std::vector<tracker::TrackerSample> v;
  for (int i = 0; i < 240; ++i) {
    const int64_t t = 1'000'000'000 + static_cast<int64_t>(i * 1e9 / 240);
    tracker::TrackerSample s;
    s.frame = static_cast<uint64_t>(i);
    s.station = 3;
    s.host_time_ns = t;
    const double moving = i >= 120 ? 0.5 * (i - 119) / 240.0 : 0.0;
    s.position_m = Vec3(1.0 + moving + (i % 2 ? 0.0005 : -0.0005), 2.0, 3.0);
    v.push_back(s);
    tracker::TrackerSample other = s;
    other.station = 5;
    other.position_m = Vec3(-1, -1, -1);
    v.push_back(other);
  }
  return v;
}

TEST(TakeInput, MotionStartIsTheFirstSampleBeyondTheDistance) {
  const auto v = Samples();
  // Moving from sample 120 at 2.08 mm per sample: sample 121 is 4.2 mm (+-0.5 mm noise) from the still
  // median, sample 120 at most 2.6 mm.
  auto t = MotionStartNs(v, 3, 1'000'000'000, 100'000'000, 0.003);
  ASSERT_TRUE(t.has_value());
  const double sample = (*t - 1'000'000'000) * 240.0 / 1e9;
  EXPECT_NEAR(sample, 121.0, 1e-3);
  EXPECT_FALSE(MotionStartNs(v, 5, 1'000'000'000, 100'000'000, 0.003).has_value()) << "station 5 never moves";
  EXPECT_FALSE(MotionStartNs(v, 9, 1'000'000'000, 100'000'000, 0.003).has_value()) << "no such station";
}

TEST(TakeInput, SensorPoseAtAveragesTheWindowElseInterpolates) {
  const auto v = Samples();
  std::string how;
  // The still half, a 0.4 s window: the robust average lies within the +-0.5 mm noise.
  auto p = SensorPoseAt(v, 3, 1'250'000'000, 200'000'000, 200'000'000, &how);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_NEAR(p->translation.x(), 1.0, 5.5e-4);
  EXPECT_NE(how.find("average of"), std::string::npos) << how;
  // No window: interpolated between the two samples around t.
  p = SensorPoseAt(v, 3, 1'000'000'000 + static_cast<int64_t>(130.5e9 / 240), 0, 0, &how);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(how, "interpolated");
  EXPECT_NEAR(p->translation.x(), 1.0 + 0.5 * 11.5 / 240.0, 1e-4);
  EXPECT_FALSE(SensorPoseAt(v, 9, 0, 0, 0, &how).ok());
}

TEST(TakeInput, StationsWithRoleAndWorldFromMagneticErrors) {
  const std::map<int, std::string> rig{{1, "right_thumb_tip"}, {6, "right_hand_back"}, {13, "bottle"}};
  EXPECT_EQ(StationsWithRole(rig, "right_hand_back"), std::vector<int>{6});
  EXPECT_TRUE(StationsWithRole(rig, "left_hand_back").empty());
  auto w = ParseWorldFromMagnetic(nlohmann::json::parse(R"({"world_from_magnetic": {"scale": 1.0,
      "quaternion_wxyz": [1, 0, 0, 0], "translation_m": [0.1, 0.2, 0.3]}})"), "world.json");
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  EXPECT_NEAR((*w * Vec3(1, 0, 0) - Vec3(1.1, 0.2, 0.3)).norm(), 0.0, 1e-12);
  auto bad = ParseWorldFromMagnetic(nlohmann::json::parse(R"({"world_from_magnetic": {"scale": -1,
      "quaternion_wxyz": [1, 0, 0, 0], "translation_m": [0, 0, 0]}})"), "x/world.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().ToString().find("x/world.json"), std::string::npos);
  EXPECT_FALSE(ParseWorldFromMagnetic(nlohmann::json::parse("{}"), "w.json").ok());
}

}  // namespace
}  // namespace closecap::take_input
