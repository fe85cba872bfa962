// Internals shared by engine*.cpp (not part of the public API).
#pragma once

#include <atomic>
#include <functional>
#include <mutex>
#include <unordered_map>

#include "pipeline/engine.h"

namespace closecap::internal {

// The build that runs (git describe at configure time, the manifests' tool_version). Keys do not hold it, so a
// code change outside a stage's Version() does not invalidate outputs; `plan` names the entries another build made
// (docs/engine.md, "Trust model").
const char* ToolVersion();

// Remembers raw-file hashes by (path, size, mtime, ctime, inode) so that an
// unchanged night of recordings is not re-read on every run. Any difference
// re-hashes the file. ctime is in the check because a writer can restore size
// and mtime (touch -d, rsync --times, an in-place edit of equal length) but not
// ctime, which only the kernel sets.
class RawHashCache {
 public:
  void Load(const std::filesystem::path& file);
  Status Save(const std::filesystem::path& file) const;
  // `fresh`: hash the file even when its stat matches (run --force), and keep
  // the new hash.
  Result<std::string> Get(const std::filesystem::path& path, bool fresh = false);

 private:
  struct Entry { uint64_t size = 0; int64_t mtime_ns = 0, ctime_ns = 0; uint64_t ino = 0; std::string sha; };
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

// A SHA-256 in the form the engine writes: 64 lower-case hex digits. Cache keys
// are checked with this before they become a path.
bool IsSha256Hex(const std::string& s);

// A path that stays inside the folder it is joined to: relative, no "..", no ".".
bool IsPlainRelative(const std::string& s);

// The cheap check a run and plan make before trusting a cache entry: its
// outputs.sha256 (or manifest) parses and lists every output the stage declares,
// and each of those files exists. It does not hash anything (see "Trust model"
// in docs/engine.md; `closecap verify` does); it catches deleted outputs and an
// emptied or truncated outputs.sha256. Returns the entry's outputs.
Result<std::map<std::string, std::string>> CheckEntryCheap(const std::filesystem::path& entry,
                                                           const std::vector<std::string>& declared);

// A manifest's schema (every field the engine reads, with its type) and its
// self-consistency: key == SHA-256 of key_parts, seed derived from the key, and
// stage, version, scope, options and input hashes equal to what key_parts says.
// Errors name the field.
Status CheckManifest(const nlohmann::json& m);

// The full check of one cache entry (`closecap verify`): the folder name is the
// manifest's key, the manifest passes CheckManifest(), outputs.sha256 and the
// manifest list the same files and hashes, every file hashes to it, and nothing
// else is in the entry; with a registry, every output the stage declares is
// recorded. Appends "file: problem" strings; returns the number of files hashed.
int VerifyEntry(const std::filesystem::path& entry, const StageRegistry* registry, std::vector<std::string>* problems);

// Exclusive lock on <output>/.lock, held by every command that writes to or
// deletes from an output folder (run, clean), so they never overlap.
class OutputLock {
 public:
  OutputLock() = default;
  OutputLock(const OutputLock&) = delete;
  OutputLock& operator=(const OutputLock&) = delete;
  Status Acquire(const std::filesystem::path& output);
  ~OutputLock();

 private:
  int fd_ = -1;
};

// One node's execution, shared by the in-process run and `closecap run-node` (the Slurm executor's jobs), so a
// node writes the same bytes and the same manifest whichever way it runs.
struct Upstream {
  std::string key;                                     // the producer's cache key
  const std::map<std::string, std::string>* outputs;   // its outputs (file -> sha256)
};
// Fills ctx->inputs (upstream outputs, then raw files) and the key parts. `upstream(i)` gives producer node i's
// entry; raw files are hashed through `hashes` (`fresh`: hash again whatever the stat says, as --force does).
Status ResolveNode(const Dag& dag, const Node& n, const std::filesystem::path& output,
                   const std::function<Upstream(int)>& upstream, RawHashCache* hashes, bool fresh, StageContext* ctx,
                   KeyParts* kp);

// A usable cache entry: the cheap check (and with `verify` the full one) passed; its outputs and warnings.
struct CachedEntry {
  std::map<std::string, std::string> outputs;
  std::vector<std::string> warnings;
};
Result<CachedEntry> LoadCachedEntry(const std::filesystem::path& entry, const Node& n, bool verify);

// Runs the node's stage into cache/.tmp/<key>.<tmp_tag>/ and commits it as cache/<key> by one rename (after the
// one-key-one-output check against an intact entry of the same key). `seconds` is set also on failure.
struct Executed {
  std::map<std::string, std::string> outputs;
  std::vector<std::string> warnings;
  double seconds = 0;
};
Status ExecuteNode(const Dag& dag, const Node& n, StageContext ctx, const KeyParts& kp,
                   const std::filesystem::path& output, const std::atomic<bool>* cancel, const std::string& tmp_tag,
                   Executed* out);

std::string NowIso8601();
std::string Hostname();

}  // namespace closecap::internal
