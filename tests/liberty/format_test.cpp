// Formatter: exact bytes for known values, both headers, both units; Euler <-> quaternion.
#include <gtest/gtest.h>

#include <random>

#include "pipeline/liberty/liberty_format.h"

namespace closecap::liberty {
namespace {

TEST(LibertyFormat, ExactBytesFiveByteHeaderCm) {
  Format f;
  f.items = {2, 7, 8, 9, 1};
  f.units = Units::kCentimetres;
  f.header = HeaderStyle::kFiveByte;
  StationState s;
  s.station = 3;
  s.position_m = Vec3(0.16082, -0.00387, 1.2345678);
  s.orientation = Quat(1, 0, 0, 0);
  s.timestamp_ms = 123456;
  s.frame_count = 4294967295u;
  EXPECT_EQ(FormatRecord(f, s),
            "03P    16.082   -0.387  123.457  1.00000  0.00000  0.00000  0.00000 123456 4294967295 \r\n");
}

TEST(LibertyFormat, ExactBytesFourByteHeaderInchesAllItems) {
  Format f;
  f.items = {0, 2, 3, 4, 5, 10, 11, 12, 6, 1};
  f.units = Units::kInches;
  f.header = HeaderStyle::kFourByte;
  StationState s;
  s.station = 12;
  s.position_m = Vec3(0.0254, -0.254, 0.0);
  s.orientation = QuatFromAzElRollDeg(90, 0, 0);
  s.stylus = 1;
  s.distortion = 2;
  s.sync = 0;
  s.error = 'e';
  EXPECT_EQ(FormatRecord(f, s),
            "12e "   // header: station 12, error 'e', blank
            " "      // item 0
            "   1.000  -10.000    0.000 "
            " 1.000000E+000 -1.000000E+001  0.000000E+000 "
            "  90.000    0.000    0.000 "
            " 9.000000E+001  0.000000E+000  0.000000E+000 "
            "120"
            " 0.00000  1.00000  0.00000 \r\n"
            "-1.00000  0.00000  0.00000 \r\n"
            " 0.00000  0.00000  1.00000 \r\n"
            "\r\n");
}

TEST(LibertyFormat, EulerQuaternionRoundTripAndManualMatrix) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> az(-179, 179), el(-89, 89);
  for (int i = 0; i < 1000; ++i) {
    double a = az(rng), e = el(rng), r = az(rng);
    Quat q = QuatFromAzElRollDeg(a, e, r);
    // Columns of the manual's attitude matrix.
    double CA = std::cos(a * M_PI / 180), SA = std::sin(a * M_PI / 180);
    double CE = std::cos(e * M_PI / 180), SE = std::sin(e * M_PI / 180);
    double CR = std::cos(r * M_PI / 180), SR = std::sin(r * M_PI / 180);
    Mat3 m;
    m.col(0) = Vec3(CA * CE, SA * CE, -SE);
    m.col(1) = Vec3(CA * SE * SR - SA * CR, CA * CR + SA * SE * SR, CE * SR);
    m.col(2) = Vec3(CA * SE * CR + SA * SR, SA * SE * CR - CA * SR, CE * CR);
    EXPECT_LT((q.toRotationMatrix() - m).cwiseAbs().maxCoeff(), 1e-12);
    Vec3 back = AzElRollDegFromQuat(q);
    EXPECT_NEAR(back[0], a, 1e-9);
    EXPECT_NEAR(back[1], e, 1e-9);
    EXPECT_NEAR(back[2], r, 1e-9);
  }
  // Gimbal lock still reproduces the rotation.
  Quat g = QuatFromAzElRollDeg(30, 90, 10);
  Vec3 b = AzElRollDegFromQuat(g);
  EXPECT_LT(RotationErrorDeg(g, QuatFromAzElRollDeg(b[0], b[1], b[2])), 1e-6);
}

TEST(LibertyFormat, ItemListAndUnitsParsing) {
  auto a = ParseItemList("O*,2,7,8,9,1");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(*a, (std::vector<int>{2, 7, 8, 9, 1}));
  EXPECT_EQ(ItemListToString(*a), "2,7,8,9,1");
  EXPECT_FALSE(ParseItemList("2,13").ok());
  EXPECT_FALSE(ParseItemList("2,,1").ok());
  EXPECT_FALSE(ParseItemList("").ok());
  EXPECT_EQ(*ParseUnits("cm"), Units::kCentimetres);
  EXPECT_EQ(*ParseUnits("U0"), Units::kInches);
  EXPECT_FALSE(ParseUnits("mm").ok());
}

// session.yaml's devices.liberty: the commands sent must agree with the typed units/items/rate, and the item
// list must carry an orientation (else every pose would get an identity orientation).
TEST(LibertyFormat, RecordedConfigurationChecks) {
  const std::vector<std::string> sent = {"F0", "U1", "R4", "O*,2,7,8,9,1", "H*,1,0,0", "Q0", "C"};
  EXPECT_TRUE(CheckRecordedConfiguration(sent, "cm", {2, 7, 8, 9, 1}, 240).ok());
  EXPECT_TRUE(CheckRecordedConfiguration({}, "cm", {2, 7, 8, 9, 1}, 240).ok());  // commands not recorded
  for (int o : {4, 5, 6, 7}) EXPECT_TRUE(HasOrientationItem({2, o, 1})) << o;
  EXPECT_FALSE(HasOrientationItem({2, 3, 8, 9, 1}));

  Status no_orientation = CheckRecordedConfiguration({"U1", "O*,2,8,9,1"}, "cm", {2, 8, 9, 1}, 240);
  ASSERT_FALSE(no_orientation.ok());
  EXPECT_NE(no_orientation.message().find("no orientation item"), std::string::npos) << no_orientation.message();
  EXPECT_FALSE(CheckRecordedConfiguration({}, "cm", {2, 8, 9, 1}, 240).ok());  // even without commands

  Status units = CheckRecordedConfiguration({"U0", "O*,2,7,8,9,1"}, "cm", {2, 7, 8, 9, 1}, 240);
  ASSERT_FALSE(units.ok());
  EXPECT_NE(units.message().find("set units in but units is cm"), std::string::npos) << units.message();
  // No U command: the device default, inches.
  EXPECT_FALSE(CheckRecordedConfiguration({"O*,2,7,8,9,1"}, "cm", {2, 7, 8, 9, 1}, 240).ok());
  EXPECT_TRUE(CheckRecordedConfiguration({"O*,2,7,8,9,1"}, "in", {2, 7, 8, 9, 1}, 240).ok());

  Status items = CheckRecordedConfiguration({"U1", "O*,2,4,1"}, "cm", {2, 7, 8, 9, 1}, 240);
  ASSERT_FALSE(items.ok());
  EXPECT_NE(items.message().find("set the item list 2,4,1 but items is [2,7,8,9,1]"), std::string::npos)
      << items.message();
  // No O command: the default O*,2,4,1.
  EXPECT_TRUE(CheckRecordedConfiguration({"U1"}, "cm", {2, 4, 1}, 240).ok());
  EXPECT_FALSE(CheckRecordedConfiguration({"U1"}, "cm", {2, 7, 1}, 240).ok());
  // One station configured differently: the parser has one item list.
  Status station = CheckRecordedConfiguration({"U1", "O*,2,7,1", "O3,2,4,1"}, "cm", {2, 7, 1}, 240);
  ASSERT_FALSE(station.ok());
  EXPECT_NE(station.message().find("station 3"), std::string::npos) << station.message();
  // Reset (^Y) returns to the defaults; the later commands apply.
  EXPECT_TRUE(CheckRecordedConfiguration({"U1", "^Y", "O*,2,7,1"}, "in", {2, 7, 1}, 240).ok());
  Status rate = CheckRecordedConfiguration({"U1", "R3", "O*,2,7,1"}, "cm", {2, 7, 1}, 240);
  ASSERT_FALSE(rate.ok());
  EXPECT_NE(rate.message().find("120 Hz but rate_hz is 240"), std::string::npos) << rate.message();
  EXPECT_FALSE(CheckRecordedConfiguration({"F1", "U1", "O*,2,7,1"}, "cm", {2, 7, 1}, 240).ok());
  Status bad = CheckRecordedConfiguration({"U2", "O*,2,7,1"}, "cm", {2, 7, 1}, 240);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.message().find("'U2'"), std::string::npos) << bad.message();
}

}  // namespace
}  // namespace closecap::liberty
