// `closecap field-calibrate` and `closecap field-correct`, run as a user would.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include <sys/wait.h>
#include <unistd.h>

#include "pipeline/fs.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/field_calibration/field_calibration_csv.h"
#include "tests/field_calibration/synthetic_field.h"

namespace closecap::field_calibration {
namespace {

namespace fsys = std::filesystem;

struct CmdResult {
  int code = 0;
  std::string out, err;
};

std::string Slurp(const fsys::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    bin_ = fsys::path(CLOSECAP_BIN_DIR) / "closecap";
    ASSERT_TRUE(fsys::exists(bin_)) << "build/bin/closecap not built: " << bin_;
    dir_ = fsys::temp_directory_path() /
           ("closecap_fieldcal_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) +
            "_" + std::to_string(::getpid()));
    fsys::remove_all(dir_);
    fsys::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty()) fsys::remove_all(dir_);
  }

  CmdResult Closecap(const std::string& args) {
    const fsys::path out = dir_ / "stdout.txt", err = dir_ / "stderr.txt";
    const std::string cmd = bin_.string() + " " + args + " >" + out.string() + " 2>" + err.string();
    const int rc = std::system(cmd.c_str());
    CmdResult r;
    r.code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    r.out = Slurp(out);
    r.err = Slurp(err);
    return r;
  }

  fsys::path Write(const std::string& name, const std::string& text) {
    const fsys::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << text;
    return p;
  }

  static std::string Row(const CalibrationPoint& p, double scale, const Rigid3& meas) {
    char b[512];
    const Vec3 t = p.true_pose.translation / scale, m = meas.translation / scale;
    const Quat &qt = p.true_pose.rotation, &qm = meas.rotation;
    std::snprintf(b, sizeof b, "%s,%d,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f\n",
                  p.position.c_str(), p.sensor, t.x(), t.y(), t.z(), qt.w(), qt.x(), qt.y(), qt.z(), m.x(), m.y(),
                  m.z(), qm.w(), qm.x(), qm.y(), qm.z());
    return b;
  }
  static constexpr const char* kHeader =
      "position,sensor,true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz,meas_x,meas_y,meas_z,meas_qw,"
      "meas_qx,meas_qy,meas_qz\n";

  std::vector<CalibrationPoint> Points() {
    int rejected = 0, glitches = 0;
    return testing::SimulateCalibration(field_, testing::Grid{}, testing::Noise{}, 99, &rejected, &glitches);
  }

  fsys::path bin_, dir_;
  testing::SyntheticField field_;
};

TEST_F(CliTest, CalibrateThenCorrectATrackerCsv) {
  const auto pts = Points();
  std::string csv = kHeader;
  for (const auto& p : pts) csv += Row(p, 0.01, p.measured_pose);  // centimetres, as LIBERTY's U1
  const fsys::path in = Write("cal.csv", csv);
  const fsys::path json = dir_ / "corr.json", svg = dir_ / "qa.svg";
  CmdResult r = Closecap("field-calibrate " + in.string() + " -o " + json.string() + " --svg " + svg.string() +
                   " --units cm");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("<- chosen"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("125 calibration points at 25 pole positions"), std::string::npos) << r.out;
  auto corr = FieldCorrection::FromJson(Slurp(json), json.string());
  ASSERT_TRUE(corr.ok()) << corr.status().ToString();
  EXPECT_NE(Slurp(svg).find("</svg>"), std::string::npos);

  // Deterministic bytes across runs.
  const fsys::path json2 = dir_ / "corr2.json";
  ASSERT_EQ(Closecap("field-calibrate " + in.string() + " -o " + json2.string() + " --units cm").code, 0);
  EXPECT_EQ(Slurp(json), Slurp(json2));

  // A tracker CSV (liberty2csv format, cm) of held-out points, one outside.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const testing::Grid grid;
  std::string track = "frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz\n";
  std::vector<Rigid3> truth;
  for (int i = 0; i < 300; ++i) {
    Vec3 p = grid.Lo() + (grid.Hi() - grid.Lo()).cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
    if (i == 299) p = Vec3(1.9, 0.0, 0.0);
    truth.emplace_back(Quat(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized(), p);
    const Rigid3 m = field_.Distort(truth.back());
    char b[256];
    std::snprintf(b, sizeof b, "%d,%d,%d,%.4f,%.4f,%.4f,%.6f,%.6f,%.6f,%.6f\n", i / 2, 1 + i % 2, 1000 + 4 * i,
                  m.translation.x() * 100, m.translation.y() * 100, m.translation.z() * 100, m.rotation.w(),
                  m.rotation.x(), m.rotation.y(), m.rotation.z());
    track += b;
  }
  const fsys::path tin = Write("take.csv", track), tout = dir_ / "take_corrected.csv";
  r = Closecap("field-correct " + json.string() + " " + tin.string() + " -o " + tout.string() + " --units cm");
  ASSERT_EQ(r.code, 0) << r.err;
  std::istringstream lines(Slurp(tout));
  std::string line;
  std::getline(lines, line);
  EXPECT_EQ(line, "frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz,extrapolated");
  double raw = 0, corrected = 0;
  int n = 0, flagged_inside = 0;
  for (int i = 0; std::getline(lines, line); ++i) {
    int frame, station, ts, ex;
    double x, y, z, qw, qx, qy, qz;
    ASSERT_EQ(std::sscanf(line.c_str(), "%d,%d,%d,%lf,%lf,%lf,%lf,%lf,%lf,%lf,%d", &frame, &station, &ts, &x, &y, &z,
                          &qw, &qx, &qy, &qz, &ex),
              11)
        << line;
    EXPECT_EQ(frame, i / 2);
    EXPECT_EQ(station, 1 + i % 2);
    EXPECT_EQ(ts, 1000 + 4 * i);
    if (i == 299) {
      EXPECT_EQ(ex, 1) << "the sample outside the grid must be flagged";
      continue;
    }
    flagged_inside += ex;
    raw += (field_.Distort(truth[i]).translation - truth[i].translation).squaredNorm();
    corrected += (Vec3(x, y, z) * 0.01 - truth[i].translation).squaredNorm();
    ++n;
  }
  EXPECT_EQ(n, 299);
  raw = std::sqrt(raw / n), corrected = std::sqrt(corrected / n);
  std::printf("field-correct: raw %.3f mm -> %.3f mm RMS (%d inside samples flagged)\n", raw * 1e3,
              corrected * 1e3, flagged_inside);
  EXPECT_LT(corrected, raw / 5);
  EXPECT_LT(flagged_inside, 30);  // only samples at the very faces of the box
}

TEST_F(CliTest, RepeatedRowsAreAveragedRobustly) {
  const auto pts = Points();
  std::string csv = kHeader;
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g(0.0, 0.7e-3);
  for (const auto& p : pts)
    for (int s = 0; s < 12; ++s) {
      Rigid3 m = p.measured_pose;
      m.translation += Vec3(g(rng), g(rng), g(rng));
      if (s == 7) m.translation.z() += 0.05;  // one glitch per stream
      csv += Row(p, 1.0, m);
    }
  const fsys::path in = Write("stream.csv", csv), json = dir_ / "c.json";
  CmdResult r = Closecap("field-calibrate " + in.string() + " -o " + json.string() + " --model poly");
  ASSERT_EQ(r.code, 0) << r.err;
  // Every glitch goes; with 12 samples per stream the MAD is a noisy scale,
  // so a few clean samples (< 3 %) beyond 4 robust sigmas go too.
  int rows = 0, rejected = 0;
  const size_t at = r.out.find("(");
  ASSERT_NE(at, std::string::npos) << r.out;
  ASSERT_EQ(std::sscanf(r.out.c_str() + at, "(%d rows, %d samples rejected as outliers)", &rows, &rejected), 2)
      << r.out;
  EXPECT_EQ(rows, 1500);
  EXPECT_GE(rejected, 125);
  EXPECT_LE(rejected, 125 + 40);
  auto corr = FieldCorrection::FromJson(Slurp(json), json.string());
  ASSERT_TRUE(corr.ok());
  EXPECT_EQ(corr->model_name(), "poly");
}

// A quaternion that, printed with 9 decimals and parsed twice, made the old
// check's angle between the two parses 2.4e-6 deg (acos near 1: one or two
// roundings of the dot product), above its 1e-6 deg bound; about 1 in 40
// random quaternions printed like this do.
constexpr double kAcosRoundingQuat[4] = {-0.793357640, -0.433714546, 0.404197580, 0.138201536};

// Regression: field-calibrate rejected a stream of byte-identical rows of its
// own format ("true pose of position 'r0c0' sensor 0 differs from line 2").
TEST_F(CliTest, ByteIdenticalRepeatedRowsAreAccepted) {
  const Quat bad(kAcosRoundingQuat[0], kAcosRoundingQuat[1], kAcosRoundingQuat[2], kAcosRoundingQuat[3]);
  std::string csv = kHeader;
  for (auto p : Points()) {
    // Same turn added to the true and the measured orientation: the field is unchanged.
    const Quat turn = bad * p.true_pose.rotation.conjugate();
    p.true_pose.rotation = bad;
    const Rigid3 meas(turn * p.measured_pose.rotation, p.measured_pose.translation);
    const std::string row = Row(p, 0.01, meas);
    ASSERT_NE(row.find(",-0.793357640,-0.433714546,0.404197580,0.138201536,"), std::string::npos) << row;
    csv += row + row + row;
  }
  const fsys::path in = Write("identical.csv", csv), json = dir_ / "c.json";
  CmdResult r = Closecap("field-calibrate " + in.string() + " -o " + json.string() + " --units cm --model linear");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("125 calibration points at 25 pole positions"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(375 rows, 0 samples rejected as outliers)"), std::string::npos) << r.out;
}

TEST_F(CliTest, BadCalibrationCsvNamesFileLineAndCause) {
  const auto pts = Points();
  const std::string good1 = Row(pts[0], 1.0, pts[0].measured_pose);
  const std::string good2 = Row(pts[1], 1.0, pts[1].measured_pose);
  std::string badq = good2;
  badq.replace(badq.rfind(",", badq.rfind(",", badq.rfind(",") - 1) - 1), std::string::npos, ",0.5,0.1,0.1\n");
  struct Case {
    std::string name, text, expect;
  } cases[] = {
      {"missing_column.csv", "position,sensor,true_x\n", "missing_column.csv:1: header lacks column 'true_y'"},
      {"short_row.csv", std::string(kHeader) + good1 + "r0c0,1,0.5,0.5\n", "short_row.csv:3: expected 16 fields, got 4"},
      {"not_number.csv", std::string(kHeader) + good1.substr(0, good1.find(',', 5)) + ",abc" +
                             good1.substr(good1.find(',', good1.find(',', 5) + 1)),
       "not_number.csv:2: column 'true_x': 'abc' is not a finite number"},
      {"bad_quat.csv", std::string(kHeader) + good1 + badq, "bad_quat.csv:3: quaternion meas_qw..meas_qz has norm"},
      {"bad_sensor.csv", std::string(kHeader) + "r0c0,-1" + good1.substr(good1.find(',', 5)),
       "bad_sensor.csv:2: column 'sensor': '-1' is not a non-negative integer"},
      {"empty.csv", "", "empty.csv: empty file"},
      {"header_only.csv", kHeader, "header_only.csv: no data rows"},
      {"two_positions.csv", std::string(kHeader) + good1 + good2, "needs at least 3 pole positions"},
  };
  for (const auto& c : cases) {
    const fsys::path in = Write(c.name, c.text);
    CmdResult r = Closecap("field-calibrate " + in.string() + " -o " + (dir_ / "x.json").string());
    EXPECT_NE(r.code, 0) << c.name;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.name << ": stderr was: " << r.err;
    EXPECT_FALSE(fsys::exists(dir_ / "x.json")) << c.name;
  }
  CmdResult r = Closecap("field-calibrate " + (dir_ / "nope.csv").string() + " -o " + (dir_ / "x.json").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("nope.csv"), std::string::npos) << r.err;
  r = Closecap("field-calibrate " + Write("ok.csv", std::string(kHeader) + good1).string() + " -o x.json --model spline");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("'spline' is not one of auto, linear, rbf, poly"), std::string::npos) << r.err;
  r = Closecap("field-calibrate " + (dir_ / "ok.csv").string() + " -o x.json --units furlong");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("unknown units 'furlong'"), std::string::npos) << r.err;
}

TEST_F(CliTest, BadTrackerCsvAndCorrectionAreReported) {
  const auto pts = Points();
  FieldCorrectionOptions o;
  o.model = "poly";
  auto fc = FieldCorrection::Fit(pts, o);
  ASSERT_TRUE(fc.ok());
  const fsys::path json = Write("c.json", fc->ToJson());
  const std::string header = "frame,station,timestamp_ms,x,y,z,qw,qx,qy,qz\n";
  struct Case {
    std::string name, text, expect;
  } cases[] = {
      {"t_header.csv", "frame,station,x\n", "t_header.csv:1: header lacks column 'timestamp_ms'"},
      {"t_fields.csv", header + "0,1,0,100,0,0,1,0,0,0\n0,2,0,100,0\n", "t_fields.csv:3: expected 10 fields, got 5"},
      {"t_number.csv", header + "\n0,1,0,100,0,0,1,0,0,0\n1,1,4,1e400,0,0,1,0,0,0\n",
       "t_number.csv:4: column 'x': '1e400' is not a finite number"},
      {"t_quat.csv", header + "0,1,0,100,0,0,0,0,0,0\n", "t_quat.csv:2: quaternion qw..qz has norm 0.0000"},
  };
  for (const auto& c : cases) {
    const fsys::path in = Write(c.name, c.text);
    CmdResult r = Closecap("field-correct " + json.string() + " " + in.string() + " -o " + (dir_ / "o.csv").string() +
                     " --units cm");
    EXPECT_NE(r.code, 0) << c.name;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.name << ": stderr was: " << r.err;
    EXPECT_FALSE(fsys::exists(dir_ / "o.csv")) << c.name;
  }
  const fsys::path broken = Write("broken.json", "{\"format\": \"closecap.field_correction\", \"version\": 1");
  CmdResult r = Closecap("field-correct " + broken.string() + " " + Write("t.csv", header).string() + " -o " +
                   (dir_ / "o.csv").string());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("broken.json: not valid JSON"), std::string::npos) << r.err;
}

TEST(CalibrationCsv, ParsesUnitsAndAveragesRepeatedRows) {
  const std::string text =
      "meas_qz,position,sensor,true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz,meas_x,meas_y,meas_z,meas_qw,"
      "meas_qx,meas_qy,meas_qz_unused,meas_qx_dup\n";
  // Column order differs from the documented one and extra columns are
  // ignored, but meas_qz and meas_qx are required; here meas_qx is present.
  const std::string row = "0,A,0,100,0,0,1,0,0,0,101,0,0,1,0,0,x,y\n";
  auto r = ParseCalibrationCsv(text + row + row + row, "t.csv", 0.01);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->points.size(), 1u);
  EXPECT_EQ(r->num_rows, 3);
  EXPECT_NEAR(r->points[0].true_pose.translation.x(), 1.0, 1e-12);
  EXPECT_NEAR(r->points[0].measured_pose.translation.x(), 1.01, 1e-12);
  auto clash = ParseCalibrationCsv(text + row + "0,A,0,100,0,1,1,0,0,0,101,0,0,1,0,0,x,y\n", "t.csv", 0.01);
  ASSERT_FALSE(clash.ok());
  EXPECT_NE(clash.status().message().find("t.csv:3: true pose of position 'A' sensor 0 differs from line 2"),
            std::string::npos)
      << clash.status().message();
}

// Regression (see ByteIdenticalRepeatedRowsAreAccepted): true poses of
// repeated rows are compared as printed, to half a unit in the 6th decimal
// (positions, file units) and the 8th (quaternion components).
TEST(CalibrationCsv, RepeatedTruePosesAgreeToThePrintedPrecision) {
  const std::string header =
      "position,sensor,true_x,true_y,true_z,true_qw,true_qx,true_qy,true_qz,meas_x,meas_y,meas_z,meas_qw,meas_qx,"
      "meas_qy,meas_qz\n";
  const std::string q = "-0.793357640,-0.433714546,0.404197580,0.138201536";
  const std::string meas = ",12.6,-3.2,40.1," + q + "\n";
  auto rows = [&](const std::string& true_x, const std::string& true_q) {
    return "11,0," + true_x + ",-3.25,40.0," + true_q + meas;
  };
  const std::string row = rows("12.500000000", q);
  {
    // What the old check computed for two copies of this row (for the record).
    const Quat a =
        Rigid3(Quat(kAcosRoundingQuat[0], kAcosRoundingQuat[1], kAcosRoundingQuat[2], kAcosRoundingQuat[3]),
               Vec3::Zero())
            .rotation;
    std::printf("[ measured ] angle between two parses of the row's quaternion: %.3g deg\n",
                RotationErrorDeg(a, a));
  }
  auto same = ParseCalibrationCsv(header + row + row + row, "same.csv", 0.01);
  ASSERT_TRUE(same.ok()) << same.status().ToString();
  EXPECT_EQ(same->num_rows, 3);
  ASSERT_EQ(same->points.size(), 1u);
  EXPECT_NEAR(same->points[0].true_pose.translation.x(), 0.125, 1e-15);

  // Finer than the printed precision: the same pose (and -q is the same turn).
  const std::string minus_q = "0.793357640,0.433714546,-0.404197580,-0.138201536";
  auto finer = ParseCalibrationCsv(header + row + rows("12.5000004", q) + rows("12.500000000", minus_q) +
                                       rows("12.5", "-0.793357636,-0.433714546,0.404197580,0.138201536"),
                                   "finer.csv", 0.01);
  ASSERT_TRUE(finer.ok()) << finer.status().ToString();
  EXPECT_EQ(finer->points.size(), 1u);

  // Beyond it (a unit or more in the 6th decimal of a position, or in the 8th of
  // a quaternion component): a different pose.
  for (const std::string& other :
       {rows("12.500001", q), rows("12.499999", q), rows("12.5", "-0.79335765,-0.433714546,0.404197580,0.138201536"),
        rows("12.5", "-0.793357640,-0.433714546,0.404197580,0.13820155")}) {
    auto clash = ParseCalibrationCsv(header + row + row + other, "clash.csv", 0.01);
    ASSERT_FALSE(clash.ok()) << other;
    EXPECT_NE(clash.status().message().find("clash.csv:4: true pose of position '11' sensor 0 differs from line 2"),
              std::string::npos)
        << clash.status().message();
  }
}

}  // namespace
}  // namespace closecap::field_calibration
