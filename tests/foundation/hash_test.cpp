#include <gtest/gtest.h>

#include "pipeline/hash.h"

namespace closecap {
namespace {

// FIPS 180-2 test vectors.
TEST(Sha256, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Sha256, IncrementalEqualsOneShot) {
  Sha256 h;
  h.Update("a");
  h.Update("bc");
  EXPECT_EQ(h.HexDigest(), Sha256Hex("abc"));
}

TEST(Sha256, SeedFromKeyUsesLeadingDigits) {
  EXPECT_EQ(SeedFromKey("00000000000000ff"), 255u);
  EXPECT_NE(SeedFromKey(Sha256Hex("a")), SeedFromKey(Sha256Hex("b")));
}

}  // namespace
}  // namespace closecap
