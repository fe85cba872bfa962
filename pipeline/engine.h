// The pipeline engine: builds the DAG of nodes (a stage applied to a scope)
// from a database config, and runs it in parallel with a content-addressed
// cache.
//
// Cache layout under the output folder:
//   cache/<key>/            one node's outputs + manifest.json (complete or absent:
//                           written in cache/.tmp/ and renamed into place)
//   database/<session>/...  the tree users browse: one symlink per node into cache/
//   logs/                   run logs and the last run's summary
//   state/                  raw-file hash cache (path, size, mtime -> sha256)
// A node's key hashes its stage name and version, its scope and the config data
// it reads, its effective options (canonical JSON) and the SHA-256 of every
// input file. Inputs produced by other nodes enter by their content hash, so a
// rerun that reproduces the same bytes does not invalidate anything downstream.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/config.h"
#include "pipeline/stage.h"
#include "pipeline/status.h"

namespace closecap {

struct Node {
  int index = 0;
  const Stage* stage = nullptr;
  ScopeRef scope;
  std::string id;  // "<stage>@<scope id>"
  struct StageInput {
    std::string name;      // "<producer stage>/<artifact>"
    int producer = -1;
    std::string artifact;
  };
  std::vector<StageInput> stage_inputs;  // declaration order, expanded per producer
  std::vector<std::string> raw_inputs;   // relative to the session folder
  std::string raw_inputs_error;          // set when RawInputs() failed: the node fails
  nlohmann::json options;                // effective options
  nlohmann::json config_inputs;          // the scope's config section (part of the key)
  std::vector<int> deps;                 // unique producer nodes, sorted
  std::vector<int> dependents;
  std::filesystem::path db_rel;          // path under database/ for this node
};

struct Dag {
  const DatabaseConfig* config = nullptr;
  std::vector<Node> nodes;
  std::vector<int> topo_order;
  std::map<std::string, int> by_id;
  // Context for a node (without inputs/output_dir/seed).
  StageContext Context(const Node& n) const;
};

// Builds and validates the DAG. Unknown stages, unknown or mistyped options,
// inputs from stages not in the pipeline, unknown artifacts and cycles are
// errors naming the config file and key.
Result<Dag> BuildDag(const DatabaseConfig& config, const StageRegistry& registry);

struct RunOptions {
  std::filesystem::path output;        // output folder (required)
  int jobs = 0;                        // threads for the whole run; 0 = all cores
  std::vector<std::string> only;       // run only nodes matching (and what they need)
  std::vector<std::string> force;      // rerun matching nodes even when cached
  std::filesystem::path log_json;      // JSON-lines event log, optional
  int progress = -1;                   // -1 auto (terminal), 0 log lines, 1 progress bar
  bool quiet = false;                  // no per-node log lines
  // Hash every output of a cached entry before trusting it (what `closecap
  // verify` does) instead of only checking that the declared outputs exist and
  // are listed: catches changed bytes, costs reading the whole cache.
  bool verify_cached = false;
  // Where nodes run: "local" (threads of this process) or "slurm" (a job per node, docs/slurm.md).
  std::string executor = "local";
  struct Slurm {
    std::string partition;              // sbatch --partition (default: the cluster's default)
    int max_jobs = 500;                 // array tasks queued or running at once
    std::string sbatch_args;            // more sbatch options, split as a shell would
    // Pack ready nodes of one stage into one task until their expected time (the mean of the stage's nodes run
    // so far in this run) reaches this many seconds; 0: one node per task. Fewer, longer jobs for small nodes.
    double group_seconds = 0;
    std::filesystem::path program;      // the closecap binary the jobs run (default: this one)
    double poll_seconds = 0.2;          // how often the driver looks for finished jobs
  } slurm;
};

struct RunSummary {
  int executed = 0, cached = 0, failed = 0, skipped = 0;
  bool interrupted = false;
  std::vector<std::string> failures;         // "node: message"
  std::vector<std::string> warnings;         // "node (session, take, stage): message", executed and cached nodes
  std::filesystem::path log_file;
};

// Runs the DAG. Returns an error only when the run could not start (lock held,
// output folder unusable); node failures are counted in the summary.
Result<RunSummary> RunDag(const Dag& dag, const RunOptions& options);

// Node state for plan/status.
struct NodeState {
  enum Kind { kCached, kStale, kBlocked } kind = kStale;
  std::string key;     // when computable
  std::string reason;  // why stale
};
Result<std::vector<NodeState>> PlanDag(const Dag& dag, const std::filesystem::path& output);

// Removes cache entries not linked from the database tree of the current DAG.
struct CleanSummary { int removed = 0, kept = 0; uint64_t bytes_freed = 0; };
Result<CleanSummary> CleanCache(const Dag& dag, const std::filesystem::path& output, bool dry_run);

// Checks every cache entry in full (see internal::VerifyEntry): hashes every
// output against outputs.sha256 and the manifest, and the key against key_parts.
struct VerifySummary { int entries = 0, files = 0; std::vector<std::string> problems; };
Result<VerifySummary> VerifyCache(const std::filesystem::path& output, const StageRegistry& registry);

// Re-runs the node of <output>/cache/<key>/manifest.json into `scratch`/<key>
// (created fresh; refused if it exists) and compares every output with the
// manifest, and the stored entry with the manifest. The manifest must pass
// internal::CheckManifest(); every path read is derived from the config and the
// checked key and names.
struct ReproduceResult { bool identical = false; std::vector<std::string> differing; int outputs = 0; };
Result<ReproduceResult> Reproduce(const std::filesystem::path& manifest, const StageRegistry& registry,
                                  const std::filesystem::path& scratch);

// fnmatch-style glob on node ids ("*" matches across '/').
bool GlobMatch(const std::string& pattern, const std::string& text);

// Canonical JSON text for hashing (sorted keys, no whitespace).
std::string CanonicalJson(const nlohmann::json& j);

// The output folder for a config: --output, else the config's `output`, else
// "<config dir>/out/<database>".
std::filesystem::path DefaultOutput(const DatabaseConfig& config);

}  // namespace closecap
