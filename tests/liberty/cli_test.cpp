// Runs build/bin/closecap liberty2csv on generated recordings and checks the CSV
// numbers against the ground truth at the printed precision, the stderr report
// and the exit codes on bad input.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/liberty/liberty_format.h"
#include "pipeline/liberty/liberty_synthetic.h"

namespace closecap::liberty {
namespace {

namespace fs = std::filesystem;

struct CliResult {
  int exit_code = -1;
  std::string err;
};

class Liberty2CsvTest : public ::testing::Test {
 protected:
  void SetUp() override {
    bin_ = fs::path(CLOSECAP_BIN_DIR) / "closecap";
    ASSERT_TRUE(fs::exists(bin_)) << bin_ << " is missing: build the closecap target first";
    dir_ = fs::temp_directory_path() / ("liberty_cli_test_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "liberty");
  }
  void TearDown() override { fs::remove_all(dir_); }

  CliResult Run(const std::string& args) {
    fs::path err = dir_ / "stderr.txt";
    std::string cmd = bin_.string() + " liberty2csv " + args + " 2> " + err.string();
    int rc = std::system(cmd.c_str());
    CliResult r;
    r.exit_code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    std::ifstream in(err);
    std::stringstream ss;
    ss << in.rdbuf();
    r.err = ss.str();
    return r;
  }

  fs::path bin_, dir_;
};

std::vector<std::vector<std::string>> ReadCsv(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(p);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    if (!line.empty() && line.back() == ',') cells.push_back("");
    rows.push_back(cells);
  }
  return rows;
}

TEST_F(Liberty2CsvTest, ConvertsWithGapDuplicateAndBadRecord) {
  Format f;
  f.items = {2, 7, 8, 9, 1};
  f.units = Units::kCentimetres;
  f.header = HeaderStyle::kFourByte;
  SyntheticStreamOptions so;
  so.stations = {1, 2, 3};
  so.frames = 300;
  so.first_frame_count = 500;
  so.first_timestamp_ms = 10000;
  std::string data;
  std::map<std::pair<uint64_t, int>, StationState> truth;
  for (int i = 0; i < so.frames; ++i) {
    auto states = SyntheticFrame(so, i);
    if (i >= 100 && i < 104) continue;  // gap: frames 600-603
    std::string fr = FormatFrame(f, states);
    if (i == 200) {  // station 2's record gets a bad digit
      size_t second = fr.find("\r\n") + 2;
      fr[second + 10] = '?';
      states.erase(states.begin() + 1);
    }
    for (const auto& s : states) truth[{s.frame_count, s.station}] = s;
    data += fr;
    if (i == 250) data += fr;  // duplicate frame 750
  }
  fs::path in = dir_ / "liberty" / "take01.txt";
  ASSERT_TRUE(WriteFileAtomic(in, data).ok());
  fs::path out = dir_ / "out" / "take01.csv";
  CliResult r = Run(in.string() + " --items 2,7,8,9,1 --units cm -o " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("gap"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("frames 600-603"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("duplicate frame 750"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("corrupt or truncated record"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("1 bad record(s)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("3 stations"), std::string::npos) << r.err;
  size_t rate_at = r.err.find("rate ");
  ASSERT_NE(rate_at, std::string::npos) << r.err;
  EXPECT_NEAR(std::stod(r.err.substr(rate_at + 5)), 240.0, 0.1) << r.err;  // ms timestamps: 1/1246 resolution

  auto rows = ReadCsv(out);
  ASSERT_FALSE(rows.empty());
  EXPECT_EQ(rows[0], (std::vector<std::string>{"frame", "station", "timestamp_ms", "x", "y", "z", "qw", "qx", "qy", "qz"}));
  ASSERT_EQ(rows.size() - 1, truth.size());
  double max_pos_err = 0, max_q_err = 0;
  for (size_t i = 1; i < rows.size(); ++i) {
    ASSERT_EQ(rows[i].size(), 10u) << "row " << i;
    uint64_t frame = std::stoull(rows[i][0]);
    int station = std::stoi(rows[i][1]);
    auto it = truth.find({frame, station});
    ASSERT_NE(it, truth.end()) << "row " << i << " frame " << frame << " station " << station;
    const StationState& t = it->second;
    EXPECT_EQ(std::stoull(rows[i][2]), t.timestamp_ms);
    for (int k = 0; k < 3; ++k) {
      double expect = PrintedPositionMetres(t.position_m[k], 2, Units::kCentimetres);
      max_pos_err = std::max(max_pos_err, std::fabs(std::stod(rows[i][3 + k]) - expect));
    }
    Quat q(std::stod(rows[i][6]), std::stod(rows[i][7]), std::stod(rows[i][8]), std::stod(rows[i][9]));
    max_q_err = std::max(max_q_err, RotationErrorDeg(q, t.orientation));
  }
  EXPECT_LT(max_pos_err, 1e-8);  // CSV prints 8 decimals of metres
  EXPECT_LT(max_q_err, 2e-3);    // quaternion printed with 5 decimals
  // No temporary file left behind.
  int files = 0;
  for (auto& e : fs::directory_iterator(dir_ / "out")) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST_F(Liberty2CsvTest, SessionYamlSummaryAndBadInput) {
  Format f;
  f.items = {2, 4, 8, 9, 1};
  f.units = Units::kInches;
  SyntheticStreamOptions so;
  so.stations = {1, 2};
  so.frames = 50;
  fs::path in = dir_ / "liberty" / "rec.txt";
  ASSERT_TRUE(WriteFileAtomic(in, SyntheticStream(f, so)).ok());
  ASSERT_TRUE(WriteFileAtomic(dir_ / "session.yaml",
                              "devices:\n  liberty:\n    units: in\n    items: [2,4,8,9,1]\n    stations: [1,2]\n"
                              "    rate_hz: 240\n").ok());
  fs::path out = dir_ / "rec.csv";
  CliResult r = Run(in.string() + " --session " + (dir_ / "session.yaml").string() + " -o " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto rows = ReadCsv(out);
  ASSERT_EQ(rows.size(), 101u);
  // Inches converted to metres.
  EXPECT_NEAR(std::stod(rows[1][3]), PrintedPositionMetres(SyntheticFrame(so, 0)[0].position_m[0], 2, Units::kInches), 1e-8);

  // The session.yaml is found from <session>/liberty/<rec>.txt.
  fs::path out2 = dir_ / "rec2.csv";
  r = Run(in.string() + " -o " + out2.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadCsv(out2), rows);

  // --summary writes nothing.
  fs::path out3 = dir_ / "rec3.csv";
  r = Run(in.string() + " --items 2,4,8,9,1 --units in --summary -o " + out3.string());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(fs::exists(out3));
  EXPECT_NE(r.err.find("50 frames"), std::string::npos) << r.err;

  // Bad input: clear errors, non-zero exit, no output.
  r = Run((dir_ / "missing.txt").string() + " --items 2,4,1 --units in -o " + out3.string());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("missing.txt"), std::string::npos) << r.err;
  r = Run(in.string() + " --items 2,44 --units in -o " + out3.string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--items"), std::string::npos) << r.err;
  r = Run(in.string() + " --items 2,7,1 --units cm -o " + out3.string());  // wrong list: nothing parses
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("no valid LIBERTY record"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out3));
  ASSERT_TRUE(WriteFileAtomic(dir_ / "bad.yaml", "devices:\n  liberty:\n    units: mm\n    items: [2]\n").ok());
  r = Run(in.string() + " --session " + (dir_ / "bad.yaml").string() + " -o " + out3.string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad.yaml"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("units"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out3));
}

}  // namespace
}  // namespace closecap::liberty
