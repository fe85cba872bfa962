// `closecap actor-motion` end to end: writes a BVH and a sensor CSV, and fails
// with a clear message and a non-zero exit on bad input.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "pipeline/fs.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;

std::string Bin() { return std::string(CLOSECAP_BIN_DIR) + "/closecap"; }
std::string Cfg(const std::string& rel) { return std::string(CLOSECAP_SOURCE_DIR) + "/configs/" + rel; }

int RunActor(const std::string& args, const fs::path& log) {
  const std::string cmd = Bin() + " actor-motion " + args + " > " + log.string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(ActorCommand, WritesBvhAndSensorCsv) {
  ASSERT_TRUE(fs::exists(Bin())) << "build/bin/closecap not built: " << Bin();
  const fs::path dir = fs::temp_directory_path() / "closecap_actor_command_test";
  fs::create_directories(dir);
  const std::string common = "--skeleton " + Cfg("skeletons/adult.yaml") + " --marker-set " +
                             Cfg("marker_sets/full_body.yaml");
  ASSERT_EQ(RunActor(common + " --seed 4 --bvh " + (dir / "a.bvh").string() + " --sensors " + (dir / "a.csv").string(),
                dir / "log.txt"),
            0)
      << ReadFile(dir / "log.txt").value();
  auto bvh = ReadFile(dir / "a.bvh");
  auto csv = ReadFile(dir / "a.csv");
  ASSERT_TRUE(bvh.ok());
  ASSERT_TRUE(csv.ok());
  EXPECT_EQ(bvh->rfind("HIERARCHY\nROOT Hips", 0), 0u);
  EXPECT_NE(bvh->find("Frame Time: 0.004166667"), std::string::npos);
  // 12 sensors + the object per frame, plus the header.
  std::istringstream in(*csv);
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) ++lines;
  EXPECT_GT(lines, 13 * 240 * 5);
  EXPECT_EQ((lines - 1) % 13, 0);
  // Same seed, same bytes.
  ASSERT_EQ(RunActor(common + " --seed 4 --sensors " + (dir / "b.csv").string(), dir / "log.txt"), 0);
  EXPECT_EQ(*csv, ReadFile(dir / "b.csv").value());
  // Out of reach: clear message, non-zero exit.
  EXPECT_EQ(RunActor(common + " --at 0.1 1.5 0.5", dir / "log.txt"), 2);
  EXPECT_NE(ReadFile(dir / "log.txt").value().find("out of reach"), std::string::npos);
  EXPECT_EQ(RunActor("--skeleton /nonexistent.yaml", dir / "log.txt"), 2);
  EXPECT_NE(ReadFile(dir / "log.txt").value().find("/nonexistent.yaml"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace closecap
