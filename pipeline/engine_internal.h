// Internals shared by engine*.cpp (not part of the public API).
#pragma once

#include <mutex>
#include <unordered_map>

#include "pipeline/engine.h"

namespace closecap::internal {

// Remembers raw-file hashes by (path, size, mtime, inode) so that an unchanged
// night of recordings is not re-read on every run.
class RawHashCache {
 public:
  void Load(const std::filesystem::path& file);
  Status Save(const std::filesystem::path& file) const;
  Result<std::string> Get(const std::filesystem::path& path);

 private:
  struct Entry { uint64_t size = 0; int64_t mtime_ns = 0; uint64_t ino = 0; std::string sha; };
  mutable std::mutex mu_;
  std::unordered_map<std::string, Entry> entries_;
  bool dirty_ = false;
};

// The config section a node's scope contributes to its key.
nlohmann::json ScopeConfigJson(const DatabaseConfig& db, const ScopeRef& scope);

// Everything that makes up a key; Key() hashes it.
struct KeyParts {
  nlohmann::json j;
  std::string Key() const;
};
KeyParts MakeKeyParts(const Node& n, const std::vector<std::pair<std::string, std::string>>& inputs,
                      const std::vector<std::pair<std::string, std::string>>& raw);

// Beside manifest.json in every cache entry: "<sha256>  <file>" per output, so
// `sha256sum -c outputs.sha256` verifies an entry and the engine reads hashes fast.
inline constexpr const char* kOutputsFile = "outputs.sha256";
// A node's ctx.Warn() messages, one per line, next to its manifest (which also
// lists them): a cached node's warnings cost one stat, not a JSON parse.
inline constexpr const char* kWarningsFile = "warnings.txt";

// Reads cache/<key>/manifest.json's outputs (file -> sha256).
Result<std::map<std::string, std::string>> ReadManifestOutputs(const std::filesystem::path& entry);

std::string NowIso8601();
std::string Hostname();

}  // namespace closecap::internal
