// SHA-256 content hashing (OpenSSL). Every cache key and every manifest entry
// is a lower-case hex SHA-256.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "pipeline/status.h"

namespace closecap {

// Incremental hasher.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, size_t size);
  void Update(std::string_view s) { Update(s.data(), s.size()); }
  std::string HexDigest();  // finalises; call once
  void Digest(uint8_t out[32]);

 private:
  void* ctx_;
};

std::string Sha256Hex(std::string_view data);
Result<std::string> Sha256File(const std::filesystem::path& path);

// 64-bit seed derived from a hex key: "seed every random choice from the node's key".
uint64_t SeedFromKey(std::string_view hex_key);

}  // namespace closecap
