// Helpers of the Slurm executor's tests: the local cluster (scripts/slurm_local.sh), shell commands, and the
// comparison of two output folders (cache entries byte for byte, manifests but for host and times, the tree).
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/fs.h"
#include "pipeline/hash.h"
#include "tests/common/child_process.h"

namespace closecap::slurm_test {

namespace fs = std::filesystem;

using closecap::testing::Sh;  // tests/common/child_process.h

// Starts (or checks) the single-node cluster; "" when it takes jobs, else why not.
inline std::string StartCluster() {
  auto [rc, out] = Sh("timeout 600 " + std::string(CLOSECAP_SOURCE_DIR) + "/scripts/slurm_local.sh start");
  return rc == 0 ? "" : "scripts/slurm_local.sh start failed (" + std::to_string(rc) + "):\n" + out;
}

// The Slurm job a run submitted for `node`, from its run log ("submitted <node> as Slurm job <id>").
inline std::string JobOf(const fs::path& output, const std::string& node) {
  std::error_code ec;
  if (!fs::is_directory(output / "logs", ec)) return "";
  const std::string needle = "submitted " + node + " as Slurm job ";
  for (const auto& e : fs::directory_iterator(output / "logs", ec)) {
    if (e.path().extension() != ".log") continue;
    auto text = ReadFile(e.path());
    if (!text.ok()) continue;
    size_t p = text->rfind(needle);
    if (p == std::string::npos) continue;
    p += needle.size();
    const size_t end = text->find('\n', p);
    if (end == std::string::npos) continue;  // a line still being written
    return text->substr(p, end - p);
  }
  return "";
}

// squeue's state of a job ("" when it no longer lists it).
inline std::string JobState(const std::string& job) {
  auto [rc, out] = Sh("squeue --noheader --array --states=all --format=%i:%T --me");
  size_t p = out.find(job + ":");
  while (p != std::string::npos && p > 0 && out[p - 1] != '\n') p = out.find(job + ":", p + 1);
  if (p == std::string::npos) return "";
  p += job.size() + 1;
  return out.substr(p, out.find('\n', p) - p);
}

// Waits until `node` has a Slurm job that has been running for `seconds_running`; returns its id, or "" on timeout
// (then `*seen`, if given, says which job and states were seen).
// `driver`: the run's process; the wait ends early when it has exited (its status is kept in *driver_status).
inline std::string WaitForRunningJob(const fs::path& output, const std::string& node, double timeout_s,
                                     double seconds_running = 0, std::string* seen = nullptr, pid_t driver = -1,
                                     int* driver_status = nullptr) {
  auto t0 = std::chrono::steady_clock::now();
  auto since = [](auto t) { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count(); };
  std::string job, states;
  bool running = false;
  auto run_t0 = t0;
  while (since(t0) < timeout_s) {
    int st = 0;
    if (driver > 0 && ::waitpid(driver, &st, WNOHANG) == driver) {
      if (driver_status) *driver_status = st;
      states += " (the driver exited: " + std::to_string(WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st)) + ")";
      break;
    }
    if (job.empty()) job = JobOf(output, node);
    if (!job.empty()) {
      const std::string js = JobState(job);
      if (states.empty() || states.substr(states.rfind(' ') + 1) != js) states += " " + js;
      if (js == "RUNNING") {
        if (!running) running = true, run_t0 = std::chrono::steady_clock::now();
        if (since(run_t0) >= seconds_running) return job;
      } else {
        running = false;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (seen) *seen = "job '" + job + "', states:" + states;
  return "";
}

// Every difference between two output folders: the set of cache entries, each file's bytes (manifest.json
// without host, started, finished and seconds, which differ between any two runs) and the database tree.
inline std::vector<std::string> CompareOutputs(const fs::path& a, const fs::path& b) {
  std::vector<std::string> diffs;
  auto files = [](const fs::path& root, const fs::path& sub) {
    std::map<std::string, fs::path> m;
    std::error_code ec;
    if (!fs::is_directory(root / sub, ec)) return m;
    for (auto it = fs::recursive_directory_iterator(root / sub); it != fs::recursive_directory_iterator(); ++it) {
      const std::string rel = fs::relative(it->path(), root).string();
      if (rel.rfind("cache/.tmp", 0) == 0) continue;
      if (it->is_symlink() || it->is_regular_file()) m[rel] = it->path();
    }
    return m;
  };
  for (const char* sub : {"cache", "database"}) {
    auto fa = files(a, sub), fb = files(b, sub);
    for (const auto& [rel, p] : fa)
      if (!fb.count(rel)) diffs.push_back("only in " + a.string() + ": " + rel);
    for (const auto& [rel, p] : fb)
      if (!fa.count(rel)) diffs.push_back("only in " + b.string() + ": " + rel);
    for (const auto& [rel, pa] : fa) {
      auto it = fb.find(rel);
      if (it == fb.end()) continue;
      const fs::path& pb = it->second;
      if (fs::is_symlink(pa)) {
        if (!fs::is_symlink(pb) || fs::read_symlink(pa) != fs::read_symlink(pb)) diffs.push_back("link differs: " + rel);
        continue;
      }
      if (pa.filename() == "manifest.json") {
        auto ja = nlohmann::json::parse(*ReadFile(pa), nullptr, false), jb = nlohmann::json::parse(*ReadFile(pb), nullptr, false);
        for (auto* j : {&ja, &jb})
          for (const char* k : {"host", "started", "finished", "seconds"}) j->erase(k);
        if (ja != jb) diffs.push_back("manifest differs (beyond host and times): " + rel);
        continue;
      }
      if (*Sha256File(pa) != *Sha256File(pb)) diffs.push_back("bytes differ: " + rel);
    }
  }
  return diffs;
}

}  // namespace closecap::slurm_test
