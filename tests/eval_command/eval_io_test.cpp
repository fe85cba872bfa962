// The eval readers: CSV cells, header checks and the errors that name file and line.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>

#include "pipeline/fs.h"
#include "stages/eval_command/eval_io.h"

namespace fs = std::filesystem;
using namespace closecap;
using namespace closecap::evalreport;

namespace {

fs::path WriteTemp(const std::string& name, const std::string& text) {
  const fs::path p = fs::temp_directory_path() / ("cc_eval_io_" + std::to_string(::getpid()) + "_" + name);
  EXPECT_TRUE(WriteFileAtomic(p, text).ok());
  return p;
}

TEST(EvalIo, TableKeepsTextColumnsAndNumbers) {
  const fs::path p = WriteTemp("ok.csv", "frame,object,x\r\n0,cup,0.5\n\n1,pen,-2e-3\n");
  auto t = ReadTable(p, {"object"}, {"frame", "x"});
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  ASSERT_EQ(t->rows.size(), 2u);
  EXPECT_EQ(t->Col("x"), 2);
  EXPECT_EQ(t->Col("y"), -1);
  EXPECT_EQ(t->words[1].at(0), "pen");
  EXPECT_DOUBLE_EQ(t->rows[1][2], -2e-3);
  EXPECT_DOUBLE_EQ(t->rows[0][0], 0.0);
  fs::remove(p);
}

TEST(EvalIo, ErrorsNameFileLineAndCause) {
  const fs::path bad = WriteTemp("bad.csv", "a,b\n1,2\n3,x\n");
  auto t = ReadTable(bad);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().ToString().find(bad.string() + ":3: column b: not a number: \"x\""), std::string::npos)
      << t.status().ToString();
  const fs::path short_row = WriteTemp("short.csv", "a,b\n1\n");
  auto s = ReadTable(short_row);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().ToString().find(":2: 1 cells, header has 2"), std::string::npos) << s.status().ToString();
  auto r = ReadTable(bad, {}, {"c"});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().ToString().find("header lacks column \"c\""), std::string::npos);
  const fs::path nan = WriteTemp("nan.csv", "a\nnan\n");
  EXPECT_TRUE(ReadTable(nan).ok());  // estimated outputs may mark gaps
  auto n = ReadNumericCsv(nan, {"a"});
  ASSERT_FALSE(n.ok());
  EXPECT_NE(n.status().ToString().find("not a finite number"), std::string::npos);
  for (const auto& p : {bad, short_row, nan}) fs::remove(p);
}

TEST(EvalIo, GtPoseAndMissingScan) {
  auto p = GtPose(nlohmann::json::parse(R"({"position_m":[1,2,3],"quaternion_wxyz":[0,0,0,1]})"), "x.json");
  ASSERT_TRUE(p.ok());
  EXPECT_NEAR((*p * Vec3(1, 0, 0) - Vec3(0, 2, 3)).norm(), 0.0, 1e-12);  // 180 deg about z, then +t
  auto bad = GtPose(nlohmann::json::parse(R"({"position_m":[1,2]})"), "x.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().ToString().find("x.json: bad pose"), std::string::npos);
  auto none = GtScanWorldFromObject(fs::temp_directory_path() / "cc_eval_io_no_such_gt", "cup");
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().ToString().find("no object_scan recording of object \"cup\""), std::string::npos);
}

}  // namespace
