#include <gtest/gtest.h>

#include <filesystem>

#include "pipeline/fs.h"

namespace closecap {
namespace {

TEST(Fs, AtomicWriteReplacesAndLeavesNoTemp) {
  fs::path dir = fs::temp_directory_path() / ("cc_fs_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_TRUE(WriteFileAtomic(dir / "a.txt", "one").ok());
  ASSERT_TRUE(WriteFileAtomic(dir / "a.txt", "two").ok());
  EXPECT_EQ(*ReadFile(dir / "a.txt"), "two");
  int n = 0;
  for (auto& e : fs::directory_iterator(dir)) { (void)e; ++n; }
  EXPECT_EQ(n, 1);
  fs::remove_all(dir);
}

TEST(Fs, WriteIntoMissingParentOfFileFailsClearly) {
  fs::path dir = fs::temp_directory_path() / ("cc_fs_test2_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_TRUE(WriteFileAtomic(dir / "f", "x").ok());
  // "f" is a file, so "f/g" cannot be created.
  Status st = WriteFileAtomic(dir / "f" / "g", "y");
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("f/g"), std::string::npos) << st.message();
  fs::remove_all(dir);
}

TEST(Fs, ReadMissingFileNamesIt) {
  auto r = ReadFile("/nonexistent/closecap.txt");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("/nonexistent/closecap.txt"), std::string::npos);
}

}  // namespace
}  // namespace closecap
