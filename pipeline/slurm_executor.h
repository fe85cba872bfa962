// The Slurm executor's two halves (docs/slurm.md).
//
// The driver (`closecap run CONFIG --executor slurm`) plans as a local run does and submits every node that is
// ready and not cached as a task of a job array (one `sbatch` per stage and round of ready nodes), at most
// `max_jobs` tasks queued or running at once. Each task runs `closecap run-node SPEC` on the shared file system
// that holds the output folder: SPEC names the config, the node, the key the driver computed and the keys of the
// producers. The job rebuilds the node's inputs from those cache entries, checks that the key is still the same,
// runs the stage through the same code as a local run (internal::ExecuteNode: cache/.tmp, then one rename) and
// writes SPEC's result file. The driver links the entry into the database tree, so only the driver writes there.
//
// This file holds what speaks to Slurm (sbatch, squeue, scontrol, scancel through their command lines, no
// library) and the job side (RunNodeJob); the driver's loop is in engine_run.cpp beside the local one.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/engine.h"
#include "pipeline/status.h"

namespace closecap::slurm {

// A program's exit status and everything it printed (stdout then stderr).
struct CommandResult {
  int exit_code = -1;
  std::string out;
};
// Runs argv[0] (looked up in PATH) without a shell.
CommandResult RunCommand(const std::vector<std::string>& argv);

// Splits "--qos=low --comment 'a b'" as a shell would (quotes and backslashes; no expansions).
Result<std::vector<std::string>> SplitArgs(const std::string& text);

// One array task's state as squeue reports it ("PENDING", "RUNNING", "COMPLETED", "CANCELLED", ...).
struct TaskState {
  std::string state;
  std::string reason;
};
// Slurm states after which a task no longer runs.
bool IsFinalState(const std::string& state);

class Client {
 public:
  // Submits `script` as an array of `count` tasks (0..count-1); returns the array's job id.
  // `args` are sbatch options (partition, output pattern, user arguments). Retries transient failures.
  Result<std::string> SubmitArray(const std::vector<std::string>& args, int count, const std::filesystem::path& script);
  // The current state of every task of these arrays that squeue lists: "<array>_<task>" -> state. Pending tasks that
  // squeue shows as one record ("12_[3-9]") are expanded. An error when squeue itself fails (try again later).
  Result<std::map<std::string, TaskState>> Query(const std::vector<std::string>& arrays);
  // "JobState=CANCELLED Reason=None ExitCode=0:15" style facts of one task from scontrol (empty if unknown).
  std::map<std::string, std::string> Show(const std::string& task);
  // scancel of whole arrays.
  Status Cancel(const std::vector<std::string>& arrays);
};

// The job side: `closecap run-node SPEC...` or `run-node --list FILE` (one spec path a line). A spec is JSON
// written by the driver:
//   {"closecap_node_job": 1, "config": ..., "cwd": ..., "output": ..., "node": ..., "key": ..., "force": bool,
//    "verify": bool, "producers": {"<node id>": "<key>", ...}}
// Writes <SPEC without .json>.result.json ({"status": executed|cached|failed|interrupted, "message", "seconds",
// "host", "job"}) and returns the exit status (0 executed or cached, 1 failed, 130 interrupted).
struct NodeJobSpec {
  std::filesystem::path file;
  std::filesystem::path config, cwd, output;
  std::string node, key;
  bool force = false, verify = false;
  std::map<std::string, std::string> producers;
};
Result<NodeJobSpec> ReadNodeJobSpec(const std::filesystem::path& file);
Status WriteNodeJobSpec(const NodeJobSpec& spec);
std::filesystem::path ResultFile(const std::filesystem::path& spec);
// Runs the nodes one after the other (a task of --group-seconds runs several of one stage; all share the config).
// After SIGTERM the remaining nodes are not started (their result says interrupted). `jobs`: threads per node (0:
// SLURM_CPUS_PER_TASK, else all cores). Returns 130 if any was interrupted, else 1 if any failed, else 0.
int RunNodeJobs(const Dag& dag, const std::vector<NodeJobSpec>& specs, int jobs);

}  // namespace closecap::slurm
