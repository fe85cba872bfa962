// `closecap reproduce --release DIR --take SESSION/TAKE [--config CONFIG] [--jobs N]`:
// re-derives one published take from the raw sessions and the config its
// release records, and verifies every published file of the take bit for bit.
//
// Steps, each a named failure (exit 1) that names the file:
//   1. the take's published files against the release's SHA256SUMS (a
//      tampered or damaged download);
//   2. the raw session files every node of the take read, against the SHA-256
//      take.json records for them (a changed raw recording);
//   3. a fresh `run` of the take's export node and everything it needs, into
//      a new temporary output folder (no cache), with the recorded config;
//   4. every node's key against the key take.json records (the config or a
//      stage changed), and every published file against the re-derived one.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/engine.h"
#include "pipeline/status.h"

namespace closecap::publish {

struct ReproduceReleaseOptions {
  std::filesystem::path release;  // the release folder (holds SHA256SUMS, takes/)
  std::string take;               // "SESSION/TAKE"
  std::filesystem::path config;   // empty: the config path the release records
  int jobs = 0;                   // threads for the re-run (0 = all cores)
  std::filesystem::path keep;     // empty: the re-run's output folder is removed; else it is made here (fresh)
  Status Check() const;
};

struct ReproduceReleaseResult {
  int files = 0;                         // published files compared
  int nodes = 0;                         // nodes re-run
  std::vector<std::string> problems;     // one line each: "<what>: <file or node>: <why>"
  bool identical() const { return problems.empty(); }
};

// InvalidArgument/NotFound when the release or the take cannot be read (a
// usage error); otherwise the result lists every difference found.
Result<ReproduceReleaseResult> ReproduceRelease(const ReproduceReleaseOptions& options, const StageRegistry& registry);

}  // namespace closecap::publish
