// The committed sample sessions are exactly what scripts/make_sample_sessions.sh
// generates from configs/scenes/ (same bytes), and each stays under 25 MB.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>

#include "pipeline/config.h"
#include "pipeline/fs.h"
#include "pipeline/hash.h"

namespace closecap {
namespace {

namespace fs = std::filesystem;

std::map<std::string, std::string> Digests(const fs::path& root, int64_t* bytes) {
  std::map<std::string, std::string> out;
  *bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) {
      out[fs::relative(e.path(), root).string()] = *Sha256File(e.path());
      *bytes += static_cast<int64_t>(e.file_size());
    }
  return out;
}

TEST(SampleSessions, RegeneratedBytesEqualTheCommittedOnes) {
  const fs::path src(CLOSECAP_SOURCE_DIR);
  const fs::path committed = src / "sample_sessions";
  ASSERT_TRUE(fs::is_directory(committed / "s01")) << committed << " is missing: run scripts/make_sample_sessions.sh";
  const fs::path tmp = fs::temp_directory_path() / ("cc_samples_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  std::string cmd = "CLOSECAP_SYNTH='" + std::string(CLOSECAP_BIN_DIR) + "/closecap-synth' '" +
                    (src / "scripts/make_sample_sessions.sh").string() + "' '" + tmp.string() + "' > /dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  for (const char* s : {"s01", "s02"}) {
    int64_t a_bytes = 0, b_bytes = 0;
    auto a = Digests(committed / s, &a_bytes), b = Digests(tmp / s, &b_bytes);
    EXPECT_EQ(a.size(), b.size()) << s;
    for (const auto& [path, digest] : b) {
      auto it = a.find(path);
      if (it == a.end()) {
        ADD_FAILURE() << s << "/" << path << " is generated but not committed";
        continue;
      }
      EXPECT_EQ(it->second, digest) << s << "/" << path << " differs from the committed file";
    }
    std::printf("%s: %zu files, %.2f MB\n", s, b.size(), b_bytes / 1e6);
    EXPECT_LT(b_bytes, 25 * 1000 * 1000) << s << " exceeds 25 MB";
  }
  fs::remove_all(tmp);
}

TEST(SampleSessions, SampleDatabaseConfigDescribesBothSessions) {
  auto db = LoadDatabaseConfig(fs::path(CLOSECAP_SOURCE_DIR) / "configs/sample.yaml");
  ASSERT_TRUE(db.ok()) << db.status().message();
  ASSERT_EQ(db->sessions.size(), 2u);
  for (const auto& s : db->sessions) {
    ASSERT_TRUE(s.field_calibration.has_value()) << s.id;
    EXPECT_EQ(s.field_calibration->positions.size(), 25u) << s.id;
    for (const auto& p : s.field_calibration->positions) {
      ASSERT_TRUE(p.base_m.has_value());
      // Every labelled recording exists in the session.
      EXPECT_TRUE(fs::exists(s.path / "liberty" / (p.recording + ".txt"))) << p.recording;
    }
    ASSERT_TRUE(s.landmarks.has_value());
    EXPECT_EQ(s.landmarks->stations.size(), 8u);
    EXPECT_EQ(s.objects.size(), 2u);
    for (const auto& o : s.objects) EXPECT_TRUE(fs::exists(s.path / "kinect" / o.scan / "frames.csv")) << o.scan;
    EXPECT_EQ(s.takes.size(), 3u);
    EXPECT_EQ(s.rig.size(), 14u);
    EXPECT_FALSE(s.world_scan.empty());
  }
}

}  // namespace
}  // namespace closecap
