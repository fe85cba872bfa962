#include "pipeline/slurm_executor.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <tbb/info.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "pipeline/engine_internal.h"
#include "pipeline/fs.h"
#include "pipeline/log.h"

namespace closecap::slurm {

namespace fs = std::filesystem;

CommandResult RunCommand(const std::vector<std::string>& argv) {
  CommandResult r;
  int pipefd[2];
  if (argv.empty() || ::pipe2(pipefd, O_CLOEXEC) != 0) return r;
  pid_t pid = ::fork();
  if (pid < 0) {
    ::close(pipefd[0]);
    ::close(pipefd[1]);
    r.out = std::string("fork: ") + std::strerror(errno);
    return r;
  }
  if (pid == 0) {
    ::dup2(pipefd[1], 1);
    ::dup2(pipefd[1], 2);
    int devnull = ::open("/dev/null", O_RDONLY);
    if (devnull >= 0) ::dup2(devnull, 0);
    // The driver ignores nothing the child should get; restore default dispositions.
    ::signal(SIGINT, SIG_DFL);
    ::signal(SIGTERM, SIG_DFL);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    const std::string msg = argv[0] + ": cannot run: " + std::strerror(errno) + "\n";
    (void)!::write(2, msg.data(), msg.size());
    ::_exit(127);
  }
  ::close(pipefd[1]);
  char buf[4096];
  ssize_t n;
  while ((n = ::read(pipefd[0], buf, sizeof buf)) > 0 || (n < 0 && errno == EINTR))
    if (n > 0) r.out.append(buf, n);
  ::close(pipefd[0]);
  int st = 0;
  while (::waitpid(pid, &st, 0) < 0 && errno == EINTR) {
  }
  r.exit_code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return r;
}

Result<std::vector<std::string>> SplitArgs(const std::string& text) {
  std::vector<std::string> out;
  std::string cur;
  bool have = false;
  char quote = 0;
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (quote) {
      if (c == quote) quote = 0;
      else if (c == '\\' && quote == '"' && i + 1 < text.size()) cur += text[++i];
      else cur += c;
    } else if (c == '\'' || c == '"') {
      quote = c;
      have = true;
    } else if (c == '\\' && i + 1 < text.size()) {
      cur += text[++i];
      have = true;
    } else if (std::isspace(static_cast<unsigned char>(c))) {
      if (have) out.push_back(cur);
      cur.clear();
      have = false;
    } else {
      cur += c;
      have = true;
    }
  }
  if (quote) return InvalidArgument("unterminated quote in --sbatch-args: " + text);
  if (have) out.push_back(cur);
  return out;
}

bool IsFinalState(const std::string& s) {
  static const std::set<std::string> kLive = {"PENDING",   "RUNNING",    "CONFIGURING", "COMPLETING", "SUSPENDED",
                                              "REQUEUED",  "REQUEUE_FED", "REQUEUE_HOLD", "RESIZING",  "SIGNALING",
                                              "STAGE_OUT", "STOPPED",    "RESV_DEL_HOLD"};
  return !kLive.count(s);
}

namespace {

std::string Trim(const std::string& s) {
  size_t a = s.find_first_not_of(" \t\r\n"), b = s.find_last_not_of(" \t\r\n");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

// Messages of sbatch that a later try may not get (the controller busy or restarting).
bool Transient(const std::string& out) {
  for (const char* m : {"Socket timed out", "Resource temporarily unavailable", "Unable to contact slurm controller",
                        "Zero Bytes were transmitted", "Connection refused", "try again"})
    if (out.find(m) != std::string::npos) return true;
  return false;
}

}  // namespace

Result<std::string> Client::SubmitArray(const std::vector<std::string>& args, int count, const fs::path& script) {
  std::vector<std::string> argv = {"sbatch", "--parsable", "--array=0-" + std::to_string(count - 1)};
  argv.insert(argv.end(), args.begin(), args.end());
  argv.push_back(script.string());
  CommandResult r;
  for (int attempt = 0; attempt < 5; ++attempt) {
    r = RunCommand(argv);
    if (r.exit_code == 0 || !Transient(r.out)) break;
    std::this_thread::sleep_for(std::chrono::seconds(1 << attempt));
  }
  if (r.exit_code != 0) return IoError("sbatch failed (exit " + std::to_string(r.exit_code) + "): " + Trim(r.out));
  // --parsable: "<job id>[;<cluster>]" on the last line (warnings may come before it).
  std::string last = Trim(r.out);
  if (size_t nl = last.rfind('\n'); nl != std::string::npos) last = Trim(last.substr(nl + 1));
  std::string id = last.substr(0, last.find(';'));
  if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos)
    return IoError("sbatch printed no job id: " + Trim(r.out));
  return id;
}

Result<std::map<std::string, TaskState>> Client::Query(const std::vector<std::string>& arrays) {
  std::map<std::string, TaskState> out;
  if (arrays.empty()) return out;
  // --me and a filter here rather than --jobs: squeue fails on the whole list when one id is no longer known.
  CommandResult r = RunCommand({"squeue", "--me", "--noheader", "--array", "--states=all", "--format=%i|%T|%r"});
  if (r.exit_code != 0) return IoError("squeue failed: " + Trim(r.out));
  std::set<std::string> wanted(arrays.begin(), arrays.end());
  size_t pos = 0;
  while (pos < r.out.size()) {
    size_t nl = r.out.find('\n', pos);
    if (nl == std::string::npos) nl = r.out.size();
    std::string line = Trim(r.out.substr(pos, nl - pos));
    pos = nl + 1;
    size_t b1 = line.find('|'), b2 = line.find('|', b1 == std::string::npos ? b1 : b1 + 1);
    if (b1 == std::string::npos || b2 == std::string::npos) continue;
    std::string id = line.substr(0, b1);
    TaskState st{line.substr(b1 + 1, b2 - b1 - 1), line.substr(b2 + 1)};
    std::string array = id.substr(0, id.find('_'));
    if (!wanted.count(array)) continue;
    if (id.find('_') == std::string::npos) {
      // The array's record before any task was split off (all pending, or cancelled while pending).
      out[array + "_*"] = st;
      continue;
    }
    std::string tasks = id.substr(id.find('_') + 1);
    if (tasks.empty() || tasks[0] != '[') {
      out[id] = st;
      continue;
    }
    // "[3-9,12%4]": the pending tasks still in one record.
    tasks = tasks.substr(1, tasks.find_first_of("]%") - 1);
    size_t p = 0;
    while (p < tasks.size()) {
      size_t c = tasks.find(',', p);
      if (c == std::string::npos) c = tasks.size();
      std::string range = tasks.substr(p, c - p);
      p = c + 1;
      size_t dash = range.find('-');
      try {
        int lo = std::stoi(range.substr(0, dash)), hi = dash == std::string::npos ? lo : std::stoi(range.substr(dash + 1));
        for (int t = lo; t <= hi; ++t) out[array + "_" + std::to_string(t)] = st;
      } catch (const std::exception&) {
      }
    }
  }
  return out;
}

std::map<std::string, std::string> Client::Show(const std::string& task) {
  std::map<std::string, std::string> facts;
  CommandResult r = RunCommand({"scontrol", "--oneliner", "show", "job", task});
  if (r.exit_code != 0) return facts;
  std::string line = r.out.substr(0, r.out.find('\n'));
  size_t p = 0;
  while (p < line.size()) {
    size_t sp = line.find(' ', p);
    if (sp == std::string::npos) sp = line.size();
    std::string kv = line.substr(p, sp - p);
    p = sp + 1;
    size_t eq = kv.find('=');
    if (eq != std::string::npos) facts[kv.substr(0, eq)] = kv.substr(eq + 1);
  }
  return facts;
}

Status Client::Cancel(const std::vector<std::string>& arrays) {
  if (arrays.empty()) return Status::Ok();
  std::vector<std::string> argv = {"scancel"};
  argv.insert(argv.end(), arrays.begin(), arrays.end());
  CommandResult r = RunCommand(argv);
  if (r.exit_code != 0) return IoError("scancel failed: " + Trim(r.out));
  return Status::Ok();
}

// ---- The job side ----

fs::path ResultFile(const fs::path& spec) {
  fs::path r = spec;
  r.replace_extension(".result.json");
  return r;
}

Result<NodeJobSpec> ReadNodeJobSpec(const fs::path& file) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(file));
  NodeJobSpec s;
  s.file = file;
  try {
    auto j = nlohmann::json::parse(text);
    if (j.at("closecap_node_job").get<int>() != 1) return InvalidArgument(file.string() + ": unknown spec version");
    s.config = j.at("config").get<std::string>();
    s.cwd = j.at("cwd").get<std::string>();
    s.output = j.at("output").get<std::string>();
    s.node = j.at("node").get<std::string>();
    s.key = j.at("key").get<std::string>();
    s.force = j.at("force").get<bool>();
    s.verify = j.at("verify").get<bool>();
    for (auto it = j.at("producers").begin(); it != j.at("producers").end(); ++it)
      s.producers[it.key()] = it.value().get<std::string>();
  } catch (const std::exception& e) {
    return InvalidArgument(file.string() + ": malformed node job spec: " + e.what());
  }
  if (!internal::IsSha256Hex(s.key)) return InvalidArgument(file.string() + ": key is not a SHA-256");
  for (const auto& [id, key] : s.producers)
    if (!internal::IsSha256Hex(key)) return InvalidArgument(file.string() + ": key of " + id + " is not a SHA-256");
  return s;
}

Status WriteNodeJobSpec(const NodeJobSpec& s) {
  nlohmann::json producers = nlohmann::json::object();
  for (const auto& [id, key] : s.producers) producers[id] = key;
  nlohmann::json j = {{"closecap_node_job", 1}, {"config", s.config.string()}, {"cwd", s.cwd.string()},
                      {"output", s.output.string()}, {"node", s.node}, {"key", s.key}, {"force", s.force},
                      {"verify", s.verify}, {"producers", producers}};
  return WriteFileAtomic(s.file, j.dump(1) + "\n");
}

namespace {

std::atomic<bool> g_job_cancel{false};
// scancel sends SIGTERM (then SIGKILL after KillWait): a stage that checks Cancelled() stops early and its temporary
// folder is removed; one that cannot is killed, and its folder in cache/.tmp is emptied by the next run.
extern "C" void OnJobSignal(int) { g_job_cancel.store(true); }

Status RunNodeJobImpl(const Dag& dag, const NodeJobSpec& spec, int jobs, std::string* status, double* seconds) {
  auto it = dag.by_id.find(spec.node);
  if (it == dag.by_id.end()) return NotFound("the config has no node " + spec.node);
  const Node& n = dag.nodes[it->second];
  if (!n.raw_inputs_error.empty()) return FailedPrecondition(n.raw_inputs_error);
  // The producers' entries, as the driver saw them.
  std::map<int, std::pair<std::string, std::map<std::string, std::string>>> ups;
  for (int d : n.deps) {
    const Node& p = dag.nodes[d];
    auto k = spec.producers.find(p.id);
    if (k == spec.producers.end()) return InvalidArgument(spec.file.string() + ": no key for producer " + p.id);
    auto outs = internal::CheckEntryCheap(spec.output / "cache" / k->second, p.stage->Outputs());
    if (!outs.ok()) return DataLoss("input from " + p.id + ": " + outs.status().message());
    ups[d] = {k->second, std::move(*outs)};
  }
  internal::RawHashCache hashes;
  hashes.Load(spec.output / "state" / "raw_hashes.txt");  // read only: the driver owns the file
  StageContext ctx;
  internal::KeyParts kp;
  auto upstream = [&](int p) {
    auto u = ups.find(p);
    return u == ups.end() ? internal::Upstream{"", nullptr} : internal::Upstream{u->second.first, &u->second.second};
  };
  CLOSECAP_RETURN_IF_ERROR(internal::ResolveNode(dag, n, spec.output, upstream, &hashes, spec.force, &ctx, &kp));
  const std::string key = kp.Key();
  if (key != spec.key)
    return FailedPrecondition("the node's inputs changed after the run planned it (key " + spec.key + ", now " + key +
                              "): run again");
  const fs::path entry = spec.output / "cache" / key;
  if (!spec.force && fs::exists(entry / "manifest.json") && internal::LoadCachedEntry(entry, n, spec.verify).ok()) {
    *status = "cached";
    return Status::Ok();
  }
  const char* job = std::getenv("SLURM_JOB_ID");
  const std::string tag = std::string("job") + (job ? job : "0") + "." + internal::Hostname() + "." + std::to_string(::getpid());
  if (jobs <= 0) {
    const char* cpus = std::getenv("SLURM_CPUS_PER_TASK");
    jobs = cpus ? std::atoi(cpus) : 0;
  }
  if (jobs <= 0) jobs = tbb::info::default_concurrency();
  internal::Executed ex;
  Status st;
  tbb::task_arena arena(jobs);
  arena.execute([&] { st = internal::ExecuteNode(dag, n, std::move(ctx), kp, spec.output, &g_job_cancel, tag, &ex); });
  *seconds = ex.seconds;
  if (!st.ok()) return st;
  *status = "executed";
  return Status::Ok();
}

}  // namespace

int RunNodeJobs(const Dag& dag, const std::vector<NodeJobSpec>& specs, int jobs) {
  g_job_cancel.store(false);
  std::signal(SIGTERM, OnJobSignal);
  std::signal(SIGINT, OnJobSignal);
  const char* job = std::getenv("SLURM_JOB_ID");
  int code = 0;
  for (const NodeJobSpec& spec : specs) {
    std::string status;
    double seconds = 0;
    Status st = g_job_cancel.load() ? Interrupted("cancelled before it started")
                                    : RunNodeJobImpl(dag, spec, jobs, &status, &seconds);
    if (!st.ok()) status = st.code() == StatusCode::kInterrupted || g_job_cancel.load() ? "interrupted" : "failed";
    nlohmann::json r = {{"status", status}, {"message", st.ok() ? "" : st.message()}, {"seconds", seconds},
                        {"host", internal::Hostname()}, {"job", job ? job : ""}};
    if (st.ok()) std::printf("run-node %s: %s (%.2f s)\n", spec.node.c_str(), status.c_str(), seconds);
    else std::fprintf(stderr, "run-node %s: %s: %s\n", spec.node.c_str(), status.c_str(), st.message().c_str());
    std::fflush(stdout);
    Status w = WriteFileAtomic(ResultFile(spec.file), r.dump() + "\n");
    if (!w.ok()) {
      std::fprintf(stderr, "run-node %s: cannot write the result: %s\n", spec.node.c_str(), w.message().c_str());
      status = "failed";
    }
    if (status == "interrupted") code = 130;
    else if (status == "failed" && code == 0) code = 1;
  }
  return code;
}

}  // namespace closecap::slurm
