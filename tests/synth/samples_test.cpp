// The committed sample sessions are exactly what scripts/make_sample_sessions.sh
// generates from configs/scenes/ (same bytes), and each stays under 25 MB.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>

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

}  // namespace
}  // namespace closecap
