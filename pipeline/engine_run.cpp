#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <tbb/task_arena.h>
#include <tbb/task_group.h>
#include <tbb/info.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <deque>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "pipeline/engine.h"
#include "pipeline/engine_internal.h"
#include "pipeline/fs.h"
#include "pipeline/hash.h"
#include "pipeline/log.h"
#include "pipeline/slurm_executor.h"

namespace closecap {

namespace fs = std::filesystem;

std::string CanonicalJson(const nlohmann::json& j) { return j.dump(); }

fs::path DefaultOutput(const DatabaseConfig& config) {
  if (!config.output.empty()) return config.output;
  return config.base_dir / "out" / config.name;
}

namespace internal {

std::string NowIso8601() {
  auto now = std::chrono::system_clock::now();
  std::time_t t = std::chrono::system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string Hostname() {
  char buf[256] = {0};
  ::gethostname(buf, sizeof buf - 1);
  return buf;
}

// The state file's first line; files without it (the older size-mtime-inode
// format) are ignored, so every raw file is hashed once more.
constexpr const char* kRawHashesHeader = "# closecap raw hashes 2: size mtime_ns ctime_ns ino sha256 path";

void RawHashCache::Load(const fs::path& file) {
  std::ifstream in(file);
  std::string line;
  if (!std::getline(in, line) || line != kRawHashesHeader) return;
  while (std::getline(in, line)) {
    std::istringstream ss(line);
    Entry e;
    std::string path;
    if (!(ss >> e.size >> e.mtime_ns >> e.ctime_ns >> e.ino >> e.sha)) continue;
    std::getline(ss, path);
    if (!path.empty() && path[0] == ' ') path.erase(0, 1);
    entries_[path] = e;
  }
}

Status RawHashCache::Save(const fs::path& file) const {
  std::lock_guard<std::mutex> lock(mu_);
  if (!dirty_ && fs::exists(file)) return Status::Ok();
  std::vector<std::string> keys;
  for (const auto& [k, v] : entries_) keys.push_back(k);
  std::sort(keys.begin(), keys.end());
  std::string out = std::string(kRawHashesHeader) + "\n";
  for (const auto& k : keys) {
    const Entry& e = entries_.at(k);
    out += std::to_string(e.size) + " " + std::to_string(e.mtime_ns) + " " + std::to_string(e.ctime_ns) + " " +
           std::to_string(e.ino) + " " + e.sha + " " + k + "\n";
  }
  return WriteFileAtomic(file, out);
}

Result<std::string> RawHashCache::Get(const fs::path& path, bool fresh) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return NotFound("missing raw file " + path.string());
  if (!S_ISREG(st.st_mode)) return NotFound("not a regular file: " + path.string());
  int64_t mtime = static_cast<int64_t>(st.st_mtim.tv_sec) * 1000000000LL + st.st_mtim.tv_nsec;
  int64_t ctime = static_cast<int64_t>(st.st_ctim.tv_sec) * 1000000000LL + st.st_ctim.tv_nsec;
  if (!fresh) {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = entries_.find(path.string());
    if (it != entries_.end() && it->second.size == static_cast<uint64_t>(st.st_size) &&
        it->second.mtime_ns == mtime && it->second.ctime_ns == ctime && it->second.ino == st.st_ino)
      return it->second.sha;
  }
  CLOSECAP_ASSIGN_OR_RETURN(std::string sha, Sha256File(path));
  std::lock_guard<std::mutex> lock(mu_);
  entries_[path.string()] = Entry{static_cast<uint64_t>(st.st_size), mtime, ctime, static_cast<uint64_t>(st.st_ino), sha};
  dirty_ = true;
  return sha;
}

std::string KeyParts::Key() const { return Sha256Hex(CanonicalJson(j)); }

KeyParts MakeKeyParts(const Node& n, const std::vector<std::pair<std::string, std::string>>& inputs,
                      const std::vector<std::pair<std::string, std::string>>& raw) {
  KeyParts k;
  nlohmann::json in = nlohmann::json::array();
  for (const auto& [name, sha] : inputs) in.push_back({name, sha});
  nlohmann::json rw = nlohmann::json::array();
  for (const auto& [path, sha] : raw) rw.push_back({path, sha});
  k.j = {{"stage", n.stage->Name()}, {"version", n.stage->Version()}, {"scope", n.scope.Id()},
         {"config", n.config_inputs}, {"options", n.options}, {"inputs", in}, {"raw", rw}};
  return k;
}

Result<std::map<std::string, std::string>> ReadManifestOutputs(const fs::path& entry) {
  // Fast path: the sha256sum-style sidecar (one "<sha256>  <file>" line per output).
  if (auto side = ReadFile(entry / kOutputsFile); side.ok()) {
    std::map<std::string, std::string> out;
    size_t pos = 0;
    int line = 0;
    const std::string& t = *side;
    while (pos < t.size()) {
      size_t nl = t.find('\n', pos);
      if (nl == std::string::npos) nl = t.size();
      ++line;
      // A damaged line must not silently drop an output: the entry is then not trusted.
      if (nl - pos <= 66 || !IsSha256Hex(t.substr(pos, 64)) || t.compare(pos + 64, 2, "  ") != 0)
        return DataLoss((entry / kOutputsFile).string() + ":" + std::to_string(line) + ": malformed line");
      out[t.substr(pos + 66, nl - pos - 66)] = t.substr(pos, 64);
      pos = nl + 1;
    }
    return out;
  }
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(entry / "manifest.json"));
  std::map<std::string, std::string> out;
  try {
    auto j = nlohmann::json::parse(text);
    for (const auto& o : j.at("outputs")) out[o.at("file").get<std::string>()] = o.at("sha256").get<std::string>();
  } catch (const std::exception& e) {
    return DataLoss("corrupt manifest " + (entry / "manifest.json").string() + ": " + e.what());
  }
  return out;
}

Result<std::map<std::string, std::string>> CheckEntryCheap(const fs::path& entry,
                                                           const std::vector<std::string>& declared) {
  CLOSECAP_ASSIGN_OR_RETURN(auto outs, ReadManifestOutputs(entry));
  for (const auto& o : declared) {
    if (!outs.count(o)) return DataLoss("cache entry " + entry.string() + ": " + kOutputsFile + " does not list " + o);
    std::error_code ec;
    if (!fs::is_regular_file(entry / o, ec)) return DataLoss("cache entry " + entry.string() + ": " + o + " is missing");
  }
  return outs;
}

Status OutputLock::Acquire(const fs::path& output) {
  fs::path p = output / ".lock";
  fd_ = ::open(p.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) return IoError("cannot open " + p.string() + ": " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0)
    return FailedPrecondition("output folder " + output.string() + " is in use by another closecap run");
  return Status::Ok();
}

OutputLock::~OutputLock() {
  if (fd_ >= 0) ::close(fd_);
}

const char* ToolVersion() { return CLOSECAP_VERSION; }

}  // namespace internal

namespace {

std::atomic<bool> g_cancel{false};
// First Ctrl-C / SIGTERM: stop starting nodes and let running ones return at their next Cancelled() check.
// Second: end the run at once, for a node that cannot check (CGAL's Poisson solver is one call). That is safe for
// the cache: a node's outputs enter it only by the rename of its finished temporary folder, the run lock is an
// flock the kernel releases, and the next run empties cache/.tmp under that lock.
extern "C" void OnSignal(int) {
  if (g_cancel.exchange(true)) {
    static const char kMsg[] =
        "\nclosecap: second interrupt: stopping now (finished nodes are kept, unfinished ones run again next time)\n";
    (void)!::write(2, kMsg, sizeof kMsg - 1);
    ::_exit(130);
  }
}

enum class NodeStatus { kPending, kRunning, kExecuted, kCached, kFailed, kSkipped };

struct NodeResult {
  NodeStatus status = NodeStatus::kPending;
  std::string key;
  std::map<std::string, std::string> outputs;  // file -> sha256
  std::string message;
  double seconds = 0;
  std::vector<std::string> warnings;
};

std::vector<std::string> SplitLines(const std::string& text) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    if (end > start) out.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

std::string Describe(const Node& n) {
  std::string s = "stage " + n.stage->Name();
  if (!n.scope.session.empty()) s += ", session " + n.scope.session;
  if (!n.scope.object.empty()) s += ", object " + n.scope.object;
  if (!n.scope.take.empty()) s += ", take " + n.scope.take;
  return s;
}

std::string FormatDuration(double s) {
  if (s < 0) return "--:--";
  int t = static_cast<int>(s + 0.5);
  char buf[32];
  if (t >= 3600) std::snprintf(buf, sizeof buf, "%d:%02d:%02d", t / 3600, (t / 60) % 60, t % 60);
  else std::snprintf(buf, sizeof buf, "%02d:%02d", t / 60, t % 60);
  return buf;
}

// Progress and event reporting: a bar on a terminal, otherwise a line per event.
class Reporter {
 public:
  Reporter(int total, bool bar, bool quiet, const fs::path& log_file, const fs::path& json_file)
      : total_(total), bar_(bar), quiet_(quiet), start_(Clock::now()) {
    log_.open(log_file);
    if (!json_file.empty()) json_.open(json_file);
    if (bar_) thread_ = std::thread([this] { Loop(); });
  }
  ~Reporter() { Stop(); }

  void Stop() {
    if (thread_.joinable()) {
      stop_ = true;
      thread_.join();
      Draw(true);
      std::fputs("\n", stderr);
    }
  }

  // A line in the run log only (the Slurm executor's submissions: flushed, so that whoever watches the queue can
  // tell which job runs which node).
  void Note(const std::string& line) {
    std::lock_guard<std::mutex> lock(mu_);
    log_ << internal::NowIso8601() << " " << line << "\n";
    log_.flush();
  }

  void Event(const Node& n, const char* event, const std::string& message, double seconds) {
    std::lock_guard<std::mutex> lock(mu_);
    std::string ev = event;
    if (ev == "start") running_.insert(n.id);
    else {
      running_.erase(n.id);
      ++done_;
    }
    std::string line = ev + " " + n.id;
    if (ev == "executed") line += " (" + Fixed(seconds) + " s)";
    if (!message.empty()) line += ": " + message;
    log_ << internal::NowIso8601() << " " << line << "\n";
    if (ev == "failed") log_.flush();
    if (json_.is_open()) {
      nlohmann::json j = {{"time", internal::NowIso8601()}, {"event", ev}, {"node", n.id},
                          {"stage", n.stage->Name()}, {"session", n.scope.session}, {"object", n.scope.object},
                          {"take", n.scope.take}, {"seconds", seconds}, {"message", message},
                          {"done", done_}, {"total", total_}};
      json_ << j.dump() << "\n";
    }
    if (bar_) {
      if (ev == "failed") {
        std::fprintf(stderr, "\r\033[K");
        spdlog::error("{} failed ({}): {}", n.id, Describe(n), message);
      }
    } else if (!quiet_ || ev == "failed") {
      if (ev == "failed") spdlog::error("[{}/{}] failed {} ({}): {}", done_, total_, n.id, Describe(n), message);
      else if (ev != "start" || !quiet_) spdlog::info("[{}/{}] {}", done_, total_, line);
    }
  }

 private:
  using Clock = std::chrono::steady_clock;
  static std::string Fixed(double v) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2f", v);
    return b;
  }
  void Loop() {
    while (!stop_) {
      Draw(false);
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }
  void Draw(bool final) {
    std::lock_guard<std::mutex> lock(mu_);
    double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
    double frac = total_ ? static_cast<double>(done_) / total_ : 1.0;
    int width = 30, filled = static_cast<int>(frac * width);
    std::string bar(filled, '#');
    bar += std::string(width - filled, '.');
    double eta = (done_ > 0 && done_ < total_) ? elapsed / done_ * (total_ - done_) : (done_ >= total_ ? 0 : -1);
    std::string run;
    int k = 0;
    for (const auto& r : running_) {
      if (k++ == 2) { run += " ..."; break; }
      run += (run.empty() ? "" : ", ") + r;
    }
    std::fprintf(stderr, "\r\033[K[%s] %d/%d  running %zu%s%s  elapsed %s  ETA %s", bar.c_str(), done_, total_,
                 running_.size(), run.empty() ? "" : ": ", run.c_str(), FormatDuration(elapsed).c_str(),
                 final ? "00:00" : FormatDuration(eta).c_str());
    std::fflush(stderr);
  }

  int total_;
  bool bar_, quiet_;
  Clock::time_point start_;
  std::mutex mu_;
  std::set<std::string> running_;
  int done_ = 0;
  std::ofstream log_, json_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
};

std::vector<fs::path> ListFiles(const fs::path& dir) {
  std::vector<fs::path> files;
  for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it)
    if (it->is_regular_file()) files.push_back(fs::relative(it->path(), dir));
  std::sort(files.begin(), files.end());
  return files;
}

class Runner {
 public:
  Runner(const Dag& dag, const RunOptions& opt)
      : dag_(dag), opt_(opt), results_(dag.nodes.size()), forced_(dag.nodes.size(), false) {}

  Result<RunSummary> Run() {
    std::error_code ec;
    fs::create_directories(opt_.output / "cache" / ".tmp", ec);
    fs::create_directories(opt_.output / "database", ec);
    fs::create_directories(opt_.output / "logs", ec);
    fs::create_directories(opt_.output / "state", ec);
    if (ec) return IoError("cannot create output folder " + opt_.output.string() + ": " + ec.message());
    internal::OutputLock lock;
    CLOSECAP_RETURN_IF_ERROR(lock.Acquire(opt_.output));
    // Anything left in .tmp is from a killed run: never part of the cache.
    for (auto& e : fs::directory_iterator(opt_.output / "cache" / ".tmp")) fs::remove_all(e.path(), ec);
    hashes_.Load(opt_.output / "state" / "raw_hashes.txt");

    // Selection: --only and what it needs.
    selected_.assign(dag_.nodes.size(), opt_.only.empty());
    if (!opt_.only.empty()) {
      std::vector<int> stack;
      for (const Node& n : dag_.nodes)
        for (const auto& g : opt_.only)
          if (GlobMatch(g, n.id)) stack.push_back(n.index);
      while (!stack.empty()) {
        int i = stack.back();
        stack.pop_back();
        if (selected_[i]) continue;
        selected_[i] = true;
        for (int d : dag_.nodes[i].deps) stack.push_back(d);
      }
    }
    int total = 0;
    for (bool s : selected_) total += s;

    char stamp[32];
    std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &tm);
    summary_.log_file = opt_.output / "logs" / (std::string("run-") + stamp + "-" + std::to_string(::getpid()) + ".log");
    bool bar = opt_.progress == 1 || (opt_.progress == -1 && ::isatty(STDERR_FILENO));
    reporter_ = std::make_unique<Reporter>(total, bar, opt_.quiet, summary_.log_file, opt_.log_json);

    g_cancel.store(false);
    auto old_int = std::signal(SIGINT, OnSignal);
    auto old_term = std::signal(SIGTERM, OnSignal);

    remaining_ = std::vector<std::atomic<int>>(dag_.nodes.size());
    for (const Node& n : dag_.nodes) {
      int c = 0;
      for (int d : n.deps) c += selected_[d];
      remaining_[n.index].store(c);
    }
    int jobs = opt_.jobs > 0 ? opt_.jobs : tbb::info::default_concurrency();
    tbb::task_arena arena(opt_.executor == "slurm" ? 1 : jobs);
    // The initial ready set is fixed before anything runs: once tasks start,
    // they bring dependents to zero themselves and spawn them.
    std::vector<int> ready;
    for (int i : dag_.topo_order)
      if (selected_[i] && remaining_[i].load() == 0) ready.push_back(i);
    if (opt_.executor == "slurm") {
      RunSlurm(ready);
    } else {
      arena.execute([&] {
        for (int i : ready) group_.run([this, i] { Process(i); });
        group_.wait();
      });
    }
    std::signal(SIGINT, old_int);
    std::signal(SIGTERM, old_term);
    reporter_->Stop();

    Status hs = hashes_.Save(opt_.output / "state" / "raw_hashes.txt");
    if (!hs.ok()) spdlog::warn("{}", hs.message());
    summary_.interrupted = g_cancel.load();
    nlohmann::json last = {{"finished", internal::NowIso8601()}, {"config", dag_.config->file.string()},
                           {"executed", summary_.executed.load()}, {"cached", summary_.cached.load()},
                           {"failed", summary_.failed.load()}, {"skipped", summary_.skipped.load()},
                           {"interrupted", summary_.interrupted}, {"log", summary_.log_file.string()}};
    nlohmann::json failures = nlohmann::json::object();
    for (const Node& n : dag_.nodes)
      if (results_[n.index].status == NodeStatus::kFailed) failures[n.id] = results_[n.index].message;
    last["failures"] = failures;
    nlohmann::json warnings = nlohmann::json::object();
    for (const Node& n : dag_.nodes)
      if (!results_[n.index].warnings.empty()) warnings[n.id] = results_[n.index].warnings;
    last["warnings"] = warnings;
    Status ls = WriteFileAtomic(opt_.output / "logs" / "last_run.json", last.dump(2) + "\n");
    if (!ls.ok()) spdlog::warn("{}", ls.message());

    RunSummary out;
    out.executed = summary_.executed;
    out.cached = summary_.cached;
    out.failed = summary_.failed;
    out.skipped = summary_.skipped;
    out.interrupted = summary_.interrupted;
    out.log_file = summary_.log_file;
    for (const Node& n : dag_.nodes)
      if (results_[n.index].status == NodeStatus::kFailed)
        out.failures.push_back(n.id + " (" + Describe(n) + "): " + results_[n.index].message);
    for (const Node& n : dag_.nodes)
      for (const auto& w : results_[n.index].warnings) out.warnings.push_back(n.id + " (" + Describe(n) + "): " + w);
    return out;
  }

 private:
  // Whether node i may run: its selected producers finished and the run is not interrupted; otherwise it is
  // skipped (counted and reported).
  bool Admit(int i) {
    const Node& n = dag_.nodes[i];
    NodeResult& r = results_[i];
    std::string bad;
    for (int d : n.deps) {
      if (!selected_[d]) continue;
      NodeStatus s = results_[d].status;
      if (s != NodeStatus::kExecuted && s != NodeStatus::kCached) {
        bad = dag_.nodes[d].id;
        break;
      }
    }
    if (bad.empty() && !g_cancel.load()) return true;
    r.status = NodeStatus::kSkipped;
    r.message = bad.empty() ? "interrupted" : "upstream " + bad + " did not finish";
    ++summary_.skipped;
    reporter_->Event(n, "skipped", r.message, 0);
    return false;
  }

  void Fail(int i, const std::string& message) {
    NodeResult& r = results_[i];
    r.status = NodeStatus::kFailed;
    r.message = message;
    ++summary_.failed;
    reporter_->Event(dag_.nodes[i], "failed", r.message, r.seconds);
  }

  void Process(int i) {
    if (Admit(i)) {
      Status st = Execute(dag_.nodes[i], &results_[i]);
      if (!st.ok()) Fail(i, st.message());
    }
    for (int d : dag_.nodes[i].dependents) {
      if (!selected_[d]) continue;
      if (remaining_[d].fetch_sub(1, std::memory_order_acq_rel) == 1) group_.run([this, d] { Process(d); });
    }
  }

  Status Execute(const Node& n, NodeResult* r) {
    if (!n.raw_inputs_error.empty()) return FailedPrecondition(n.raw_inputs_error);
    StageContext ctx;
    internal::KeyParts kp;
    bool forced = false;
    CLOSECAP_RETURN_IF_ERROR(Resolve(n, &ctx, &kp, &forced));
    r->key = kp.Key();
    if (!forced) {
      CLOSECAP_ASSIGN_OR_RETURN(bool cached, TryCached(n, r));
      if (cached) return Status::Ok();
    }

    reporter_->Event(n, "start", "", 0);
    static std::atomic<uint64_t> counter{0};
    internal::Executed ex;
    Status st = internal::ExecuteNode(dag_, n, std::move(ctx), kp, opt_.output, &g_cancel,
                                      std::to_string(::getpid()) + "." + std::to_string(counter.fetch_add(1)), &ex);
    r->seconds = ex.seconds;
    if (!st.ok()) return st;
    r->outputs = std::move(ex.outputs);
    r->warnings = std::move(ex.warnings);
    CLOSECAP_RETURN_IF_ERROR(Link(n, r->key));
    r->status = NodeStatus::kExecuted;
    ++summary_.executed;
    reporter_->Event(n, "executed", "", r->seconds);
    return Status::Ok();
  }

  // The node's inputs and key from its producers' results; whether --force names it.
  Status Resolve(const Node& n, StageContext* ctx, internal::KeyParts* kp, bool* forced) {
    *forced = false;
    for (const auto& g : opt_.force) *forced |= GlobMatch(g, n.id);
    auto upstream = [this](int p) { return internal::Upstream{results_[p].key, &results_[p].outputs}; };
    // --force recomputes what the key relies on, not only the outputs.
    return internal::ResolveNode(dag_, n, opt_.output, upstream, &hashes_, *forced, ctx, kp);
  }

  // A usable entry of r->key: the node is cached (linked, counted, reported). An error only when linking fails.
  Result<bool> TryCached(const Node& n, NodeResult* r) {
    fs::path entry = opt_.output / "cache" / r->key;
    if (!fs::exists(entry / "manifest.json")) return false;
    auto c = internal::LoadCachedEntry(entry, n, opt_.verify_cached);
    if (!c.ok()) {
      spdlog::warn("{}: {}; recomputing", n.id, c.status().message());
      return false;
    }
    r->outputs = std::move(c->outputs);
    r->warnings = std::move(c->warnings);
    r->status = NodeStatus::kCached;
    CLOSECAP_RETURN_IF_ERROR(Link(n, r->key));
    ++summary_.cached;
    reporter_->Event(n, "cached", "", 0);
    return true;
  }

  // ---- The Slurm executor's driver (docs/slurm.md; the Slurm commands and the job side are in
  // slurm_executor.cpp). One thread: ready nodes are skipped, found cached, or queued for submission; queued nodes
  // go out as one job array per stage and round, at most max_jobs tasks outstanding; a task is done when its result
  // file appears, or fails when Slurm says it ended without one.
  // One node in a job-array task (a task runs one node, or several of one stage with --group-seconds).
  struct SlurmJob {
    int node = -1;
    std::string array, task;  // "12", "12_3"
    fs::path spec, log;       // the node's spec; the task's Slurm output
    bool started = false;
    double ended_at = -1;  // when squeue first showed it ended (or no longer listed it) without a result
    std::string state;
  };

  static double Now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
  }

  // The last lines of a job's log, for a failure message.
  static std::string LogTail(const fs::path& log, int lines = 6) {
    auto text = ReadFile(log);
    if (!text.ok() || text->empty()) return "(empty log)";
    std::vector<std::string> all = SplitLines(*text);
    std::string out;
    for (size_t k = all.size() > static_cast<size_t>(lines) ? all.size() - lines : 0; k < all.size(); ++k)
      out += (out.empty() ? "" : " | ") + all[k];
    return out;
  }

  void RunSlurm(const std::vector<int>& initial) {
    const auto& so = opt_.slurm;
    std::vector<std::string> user_args = *slurm::SplitArgs(so.sbatch_args);  // checked by RunDag
    bool user_cpus = false;
    for (const auto& a : user_args)
      user_cpus |= a == "-c" || a.rfind("--cpus-per-task", 0) == 0 || (a.size() > 2 && a.rfind("-c", 0) == 0);
    std::error_code ec;
    const fs::path program = so.program.empty() ? fs::read_symlink("/proc/self/exe", ec) : so.program;
    const fs::path cwd = fs::current_path();
    job_dir_ = summary_.log_file.parent_path() / ("slurm-" + summary_.log_file.stem().string().substr(4));
    fs::create_directories(job_dir_, ec);
    slurm::Client client;
    std::deque<int> ready(initial.begin(), initial.end());
    std::vector<int> queued;
    std::map<std::string, SlurmJob> jobs;  // by "<task>#<position in the task>"
    auto tasks_out = [&] {
      std::set<std::string> t;
      for (const auto& [k, j] : jobs) t.insert(j.task);
      return static_cast<int>(t.size());
    };
    int seq = 0;
    bool cancel_sent = false;
    double cancel_at = 0, last_query = -1e9;
    const int max_jobs = std::max(1, so.max_jobs);
    auto release = [&](int i) {
      for (int d : dag_.nodes[i].dependents)
        if (selected_[d] && remaining_[d].fetch_sub(1) == 1) ready.push_back(d);
    };
    auto finish = [&](std::map<std::string, SlurmJob>::iterator it) {
      int i = it->second.node;
      jobs.erase(it);
      release(i);
    };
    while (true) {
      // Ready nodes: skipped, cached, or queued for a job.
      while (!ready.empty()) {
        int i = ready.front();
        ready.pop_front();
        if (Admit(i)) {
          Result<bool> cached = PrepareForJob(i);
          if (!cached.ok()) Fail(i, cached.status().message());
          else if (!*cached) {
            queued.push_back(i);
            continue;
          }
        }
        release(i);
      }
      if (g_cancel.load() && !cancel_sent) {
        // Ctrl-C / SIGTERM: cancel every job of this run, skip what was not submitted, wait for the jobs to end.
        std::set<std::string> arrays;
        for (const auto& [task, j] : jobs) arrays.insert(j.array);
        Status st = client.Cancel(std::vector<std::string>(arrays.begin(), arrays.end()));  // whole arrays
        if (!st.ok()) spdlog::warn("{}", st.message());
        reporter_->Note("interrupted: scancel of " + std::to_string(arrays.size()) + " job arrays");
        cancel_sent = true;
        cancel_at = Now();
        for (int i : queued) {
          results_[i].status = NodeStatus::kSkipped;
          results_[i].message = "interrupted";
          ++summary_.skipped;
          reporter_->Event(dag_.nodes[i], "skipped", "interrupted", 0);
          release(i);
        }
        queued.clear();
        continue;
      }
      // Submission: one array per stage, in the order the nodes became ready.
      for (int out = tasks_out(); !queued.empty() && out < max_jobs; out = tasks_out()) {
        const std::string stage = dag_.nodes[queued.front()].stage->Name();
        // --group-seconds: as many nodes per task as the stage's mean time so far (in this run) fits in.
        int per_task = 1;
        if (auto st = stage_seconds_.find(stage); so.group_seconds > 0 && st != stage_seconds_.end())
          per_task = std::clamp(static_cast<int>(so.group_seconds / std::max(st->second.first / st->second.second, 0.01)),
                                1, 1000);
        std::vector<int> batch, rest;
        const int room = std::min<int>(max_jobs - out, 1000);
        for (int i : queued) {
          if (static_cast<int>(batch.size()) < room * per_task && dag_.nodes[i].stage->Name() == stage) batch.push_back(i);
          else rest.push_back(i);
        }
        const int tasks = (static_cast<int>(batch.size()) + per_task - 1) / per_task;
        queued = std::move(rest);
        const std::string base = "a" + std::to_string(++seq);
        Status st = Status::Ok();
        auto spec_of = [&](size_t k) {
          return job_dir_ / (base + "-" + std::to_string(k / per_task) + "." + std::to_string(k % per_task) + ".json");
        };
        std::vector<std::string> lists(tasks);
        for (size_t k = 0; k < batch.size() && st.ok(); ++k) {
          const Node& n = dag_.nodes[batch[k]];
          slurm::NodeJobSpec spec;
          spec.file = spec_of(k);
          lists[k / per_task] += spec.file.string() + "\n";
          spec.config = dag_.config->file;
          spec.cwd = cwd;
          spec.output = opt_.output;
          spec.node = n.id;
          spec.key = results_[n.index].key;
          spec.force = forced_[n.index];
          spec.verify = opt_.verify_cached;
          for (int d : n.deps) spec.producers[dag_.nodes[d].id] = results_[d].key;
          st = slurm::WriteNodeJobSpec(spec);
        }
        for (int t = 0; t < tasks && st.ok(); ++t)
          st = WriteFileAtomic(job_dir_ / (base + "-" + std::to_string(t) + ".list"), lists[t]);
        const fs::path script = job_dir_ / (base + ".sh");
        if (st.ok()) {
          auto quote = [](const std::string& x) {
            std::string q = "'";
            for (char c : x) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
            return q + "'";
          };
          st = WriteFileAtomic(script, "#!/bin/sh\n# closecap " + stage + ": task i runs the nodes of " + base +
                                           "-<i>.list, one after the other\nexec " + quote(program.string()) +
                                           " run-node --list " + quote((job_dir_ / (base + "-")).string()) +
                                           "\"$SLURM_ARRAY_TASK_ID\".list\n");
        }
        std::vector<std::string> args = {"--job-name=closecap:" + stage,
                                         "--output=" + (job_dir_ / (base + "-%a.log")).string(),
                                         "--chdir=" + cwd.string()};
        if (!so.partition.empty()) args.push_back("--partition=" + so.partition);
        if (!user_cpus) args.push_back("--cpus-per-task=1");
        args.insert(args.end(), user_args.begin(), user_args.end());
        Result<std::string> array = st.ok() ? client.SubmitArray(args, tasks, script)
                                            : Result<std::string>(st);
        if (!array.ok()) {
          for (int i : batch) {
            Fail(i, "cannot submit the Slurm job: " + array.status().message());
            release(i);
          }
          continue;
        }
        for (size_t k = 0; k < batch.size(); ++k) {
          SlurmJob j;
          j.node = batch[k];
          j.array = *array;
          j.task = *array + "_" + std::to_string(k / per_task);
          j.spec = spec_of(k);
          j.log = job_dir_ / (base + "-" + std::to_string(k / per_task) + ".log");
          reporter_->Note("submitted " + dag_.nodes[j.node].id + " as Slurm job " + j.task);
          jobs[j.task + "#" + std::to_string(k % per_task)] = j;
        }
      }
      if (jobs.empty() && ready.empty() && queued.empty()) break;
      // Finished jobs: a result file, or Slurm's word that the job ended.
      const double now = Now();
      std::map<std::string, slurm::TaskState> states;
      bool have_states = false;
      if (now - last_query >= 1.0 && !jobs.empty()) {
        last_query = now;
        std::set<std::string> arrays;
        for (const auto& [task, j] : jobs) arrays.insert(j.array);
        auto q = client.Query(std::vector<std::string>(arrays.begin(), arrays.end()));
        if (q.ok()) states = std::move(*q), have_states = true;
        else spdlog::warn("{}", q.status().message());
      }
      for (auto it = jobs.begin(); it != jobs.end();) {
        SlurmJob& j = it->second;
        auto next = std::next(it);
        if (fs::exists(slurm::ResultFile(j.spec))) {
          FinishFromResult(j);
          finish(it);
        } else if (have_states) {
          auto st = states.find(j.task);
          if (st == states.end()) st = states.find(j.array + "_*");
          const bool listed = st != states.end();
          if (listed && !slurm::IsFinalState(st->second.state)) {
            j.ended_at = -1;
            j.state = st->second.state;
            if (j.state == "RUNNING" && !j.started) {
              j.started = true;
              reporter_->Event(dag_.nodes[j.node], "start", "", 0);
            }
          } else {
            if (j.ended_at < 0) j.ended_at = now;
            if (listed) j.state = st->second.state;
            // A result written just before the end may show late on a network file system: wait a little (longer
            // when the job says it completed), then believe Slurm.
            const double grace = listed && j.state == "COMPLETED" ? 30 : 3;
            if (now - j.ended_at >= grace) {
              if (fs::exists(slurm::ResultFile(j.spec))) FinishFromResult(j);
              else FinishWithoutResult(j, listed, client);
              finish(it);
            }
          }
        }
        it = next;
      }
      if (cancel_sent && !jobs.empty() && Now() - cancel_at > 120) {
        for (auto& [key, j] : jobs) {
          results_[j.node].status = NodeStatus::kSkipped;
          results_[j.node].message = "interrupted (Slurm job " + j.task + " did not end within 120 s of scancel)";
          ++summary_.skipped;
          reporter_->Event(dag_.nodes[j.node], "skipped", results_[j.node].message, 0);
        }
        while (!jobs.empty()) finish(jobs.begin());
        continue;
      }
      if (ready.empty()) std::this_thread::sleep_for(std::chrono::duration<double>(so.poll_seconds));
    }
  }

  // The driver's half of a node before its job: its key and whether it is cached (then it is done). An error fails it.
  Result<bool> PrepareForJob(int i) {
    const Node& n = dag_.nodes[i];
    NodeResult* r = &results_[i];
    if (!n.raw_inputs_error.empty()) return FailedPrecondition(n.raw_inputs_error);
    StageContext ctx;
    internal::KeyParts kp;
    bool forced = false;
    CLOSECAP_RETURN_IF_ERROR(Resolve(n, &ctx, &kp, &forced));
    r->key = kp.Key();
    forced_[i] = forced;
    if (forced) return false;
    return TryCached(n, r);
  }

  void FinishFromResult(const SlurmJob& j) {
    const Node& n = dag_.nodes[j.node];
    NodeResult* r = &results_[j.node];
    nlohmann::json res;
    if (auto text = ReadFile(slurm::ResultFile(j.spec)); text.ok()) res = nlohmann::json::parse(*text, nullptr, false);
    const std::string status = res.is_object() ? res.value("status", "") : "";
    r->seconds = res.is_object() ? res.value("seconds", 0.0) : 0.0;
    if (!j.started) reporter_->Event(n, "start", "", 0);
    const std::string where = "Slurm job " + j.task + ", log " + j.log.string();
    if (status == "executed" || status == "cached") {
      auto c = internal::LoadCachedEntry(opt_.output / "cache" / r->key, n, false);
      if (!c.ok()) return Fail(j.node, "the job finished but its cache entry is not usable: " + c.status().message() +
                                           " (" + where + ")");
      r->outputs = std::move(c->outputs);
      r->warnings = std::move(c->warnings);
      Status linked = Link(n, r->key);
      if (!linked.ok()) return Fail(j.node, linked.message());
      r->status = status == "executed" ? NodeStatus::kExecuted : NodeStatus::kCached;
      if (status == "executed") {
        auto& [sum, count] = stage_seconds_[n.stage->Name()];
        sum += r->seconds;
        ++count;
      }
      ++(status == "executed" ? summary_.executed : summary_.cached);
      reporter_->Event(n, status.c_str(), "", r->seconds);
      return;
    }
    if (status == "interrupted" && g_cancel.load()) {
      r->status = NodeStatus::kSkipped;
      r->message = "interrupted";
      ++summary_.skipped;
      reporter_->Event(n, "skipped", r->message, 0);
      return;
    }
    std::string message = res.is_object() ? res.value("message", "") : "";
    if (status == "interrupted") message = "the job was cancelled or signalled before the node finished (" + message + ")";
    if (message.empty()) message = "the job wrote an unreadable result " + slurm::ResultFile(j.spec).string();
    // run-node exits 1 on a failed node, 130 when signalled (slurm_executor.h).
    Fail(j.node, message + " (Slurm job " + j.task + " failed, exit code " + (status == "interrupted" ? "130" : "1") +
                     "; log " + j.log.string() + ")");
  }

  void FinishWithoutResult(const SlurmJob& j, bool listed, slurm::Client& client) {
    const Node& n = dag_.nodes[j.node];
    if (!j.started) reporter_->Event(n, "start", "", 0);
    if (g_cancel.load()) {
      NodeResult* r = &results_[j.node];
      r->status = NodeStatus::kSkipped;
      r->message = "interrupted (Slurm job " + j.task + " cancelled)";
      ++summary_.skipped;
      reporter_->Event(n, "skipped", r->message, 0);
      return;
    }
    auto facts = client.Show(j.task);
    std::string state = facts.count("JobState") ? facts["JobState"] : listed ? j.state : "";
    std::string how = state.empty() ? "is no longer known to Slurm" : "ended " + state;
    if (facts.count("ExitCode")) how += ", exit code " + facts["ExitCode"];
    if (facts.count("Reason") && facts["Reason"] != "None") how += ", reason " + facts["Reason"];
    Fail(j.node, "Slurm job " + j.task + " " + how + " without finishing the node; log " + j.log.string() + ": " +
                     LogTail(j.log));
  }

  Status Link(const Node& n, const std::string& key) {
    fs::path link = opt_.output / "database" / n.db_rel;
    fs::path target = (opt_.output / "cache" / key).lexically_relative(link.parent_path());
    std::error_code ec;
    if (fs::is_symlink(link, ec) && fs::read_symlink(link, ec) == target) return Status::Ok();
    return ReplaceSymlink(target, link);
  }

  const Dag& dag_;
  const RunOptions& opt_;
  std::vector<NodeResult> results_;
  std::vector<std::atomic<int>> remaining_;
  std::vector<bool> selected_;
  std::vector<bool> forced_;  // Slurm executor: --force names the node
  fs::path job_dir_;          // Slurm executor: job specs, scripts, logs and results of this run
  std::map<std::string, std::pair<double, int>> stage_seconds_;  // Slurm executor: stage -> (seconds, nodes) run
  tbb::task_group group_;
  internal::RawHashCache hashes_;
  std::unique_ptr<Reporter> reporter_;
  struct {
    std::atomic<int> executed{0}, cached{0}, failed{0}, skipped{0};
    bool interrupted = false;
    fs::path log_file;
  } summary_;
};

}  // namespace

namespace internal {

Status ResolveNode(const Dag& dag, const Node& n, const fs::path& output, const std::function<Upstream(int)>& upstream,
                   RawHashCache* hashes, bool fresh, StageContext* ctx, KeyParts* kp) {
  *ctx = dag.Context(n);
  std::vector<std::pair<std::string, std::string>> in_hashes, raw_hashes;
  for (const auto& si : n.stage_inputs) {
    const Upstream up = upstream(si.producer);
    auto it = up.outputs ? up.outputs->find(si.artifact) : std::map<std::string, std::string>::const_iterator();
    if (!up.outputs || it == up.outputs->end())
      return Internal("producer " + dag.nodes[si.producer].id + " has no output " + si.artifact);
    InputFile f;
    f.name = si.name;
    f.from = dag.nodes[si.producer].scope;
    f.path = output / "cache" / up.key / si.artifact;
    f.sha256 = it->second;
    ctx->inputs.push_back(f);
    in_hashes.push_back({si.name + "@" + f.from.Id(), f.sha256});
  }
  for (const auto& rel : n.raw_inputs) {
    fs::path p = ctx->session ? ctx->session->path / rel : dag.config->base_dir / rel;
    auto sha = hashes->Get(p, fresh);
    if (!sha.ok()) return NotFound(sha.status().message());
    InputFile f;
    f.name = "raw:" + rel;
    f.path = p;
    f.sha256 = *sha;
    ctx->inputs.push_back(f);
    raw_hashes.push_back({rel, *sha});
  }
  *kp = MakeKeyParts(n, in_hashes, raw_hashes);
  return Status::Ok();
}

Result<CachedEntry> LoadCachedEntry(const fs::path& entry, const Node& n, bool verify) {
  CachedEntry c;
  CLOSECAP_ASSIGN_OR_RETURN(c.outputs, CheckEntryCheap(entry, n.stage->Outputs()));
  if (verify) {
    std::vector<std::string> problems;
    VerifyEntry(entry, nullptr, &problems);
    if (!problems.empty()) return DataLoss("cache entry " + entry.string() + ": " + problems.front());
  }
  if (fs::exists(entry / kWarningsFile)) {
    auto w = ReadFile(entry / kWarningsFile);
    if (w.ok()) c.warnings = SplitLines(*w);
  }
  return c;
}

Status ExecuteNode(const Dag& dag, const Node& n, StageContext ctx, const KeyParts& kp, const fs::path& output,
                   const std::atomic<bool>* cancel, const std::string& tmp_tag, Executed* r) {
  const std::string key = kp.Key();
  const fs::path entry = output / "cache" / key;
  auto t0 = std::chrono::steady_clock::now();
  std::string started = NowIso8601();
  fs::path tmp = output / "cache" / ".tmp" / (key + "." + tmp_tag);
  std::error_code ec;
  fs::create_directories(tmp, ec);
  if (ec) return IoError("cannot create " + tmp.string() + ": " + ec.message());
  ctx.output_dir = tmp;
  ctx.seed = SeedFromKey(key);
  ctx.cancel = cancel;
  StageContext::WarningSink warnings;
  ctx.warnings = &warnings;
  Status st;
  try {
    st = n.stage->Run(ctx);
  } catch (const std::exception& e) {
    st = Internal(std::string("exception: ") + e.what());
  }
  r->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!st.ok()) {
    fs::remove_all(tmp, ec);
    return st;
  }
  for (const auto& o : n.stage->Outputs()) {
    if (!fs::exists(tmp / o)) {
      fs::remove_all(tmp, ec);
      return Internal("stage did not write its declared output " + o);
    }
  }
  nlohmann::json outputs = nlohmann::json::array();
  for (const auto& rel : ListFiles(tmp)) {
    auto sha = Sha256File(tmp / rel);
    if (!sha.ok()) return sha.status();
    r->outputs[rel.string()] = *sha;
    outputs.push_back({{"file", rel.string()}, {"sha256", *sha}, {"size", fs::file_size(tmp / rel)}});
  }
  nlohmann::json inputs = nlohmann::json::array();
  for (const auto& f : ctx.inputs) {
    std::string path = f.name.rfind("raw:", 0) == 0 ? f.path.string() : fs::relative(f.path, output).string();
    nlohmann::json from = {{"kind", ScopeName(f.from.scope)}, {"session", f.from.session},
                           {"object", f.from.object}, {"take", f.from.take}};
    inputs.push_back({{"name", f.name}, {"from", from}, {"path", path}, {"sha256", f.sha256}});
  }
  nlohmann::json manifest = {
      {"closecap_manifest", 1},
      {"node", n.id},
      {"stage", n.stage->Name()},
      {"version", n.stage->Version()},
      {"scope", {{"kind", ScopeName(n.scope.scope)}, {"session", n.scope.session},
                 {"object", n.scope.object}, {"take", n.scope.take}}},
      {"key", key},
      {"key_parts", kp.j},
      {"seed", ctx.seed},
      {"options", n.options},
      {"inputs", inputs},
      {"outputs", outputs},
      {"config", dag.config->file.string()},
      {"tool_version", ToolVersion()},
      {"host", Hostname()},
      {"started", started},
      {"finished", NowIso8601()},
      {"seconds", r->seconds},
      {"warnings", warnings.messages},
  };
  r->warnings = warnings.messages;
  for (auto& w : r->warnings)
    for (char& c : w)
      if (c == '\n' || c == '\r') c = ' ';  // one line per warning in warnings.txt
  if (!r->warnings.empty()) {
    std::string text;
    for (const auto& w : r->warnings) text += w + "\n";
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(tmp / kWarningsFile, text));
  }
  std::string sums;
  for (const auto& [file, sha] : r->outputs) sums += sha + "  " + file + "\n";
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(tmp / kOutputsFile, sums));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(tmp / "manifest.json", manifest.dump(2) + "\n"));
  FsyncDir(tmp);
  // One key, one set of outputs: a rerun (--force, or an entry that failed its
  // check) that writes other bytes than an intact entry of the same key shows a
  // stage that is not deterministic (or whose code changed without a Version()
  // bump); the entry is kept, the node fails.
  if (fs::exists(entry / "manifest.json")) {
    auto old_outs = ReadManifestOutputs(entry);
    std::vector<std::string> problems;
    VerifyEntry(entry, nullptr, &problems);
    if (old_outs.ok() && problems.empty() && *old_outs != r->outputs) {
      std::string files;
      for (const auto& [file, sha] : r->outputs) {
        auto it = old_outs->find(file);
        if (it == old_outs->end() || it->second != sha) files += (files.empty() ? "" : ", ") + file;
      }
      for (const auto& [file, sha] : *old_outs)
        if (!r->outputs.count(file)) files += (files.empty() ? "" : ", ") + file;
      fs::remove_all(tmp, ec);
      return FailedPrecondition("not deterministic: the rerun wrote other bytes than cache entry " + key +
                                " holds for the same key (" + files + "); the entry is kept (a stage whose code changes its "
                                "outputs must bump its Version())");
    }
  }
  // Commit: one rename makes the entry appear complete.
  if (fs::exists(entry)) {
    fs::path trash = tmp.string() + ".old";
    fs::rename(entry, trash, ec);
    fs::rename(tmp, entry, ec);
    fs::remove_all(trash);
  } else {
    fs::rename(tmp, entry, ec);
  }
  if (ec) return IoError("cannot move " + tmp.string() + " into the cache: " + ec.message());
  FsyncDir(entry.parent_path());
  return Status::Ok();
}

}  // namespace internal

Result<RunSummary> RunDag(const Dag& dag, const RunOptions& options) {
  if (options.output.empty()) return InvalidArgument("no output folder given");
  if (options.executor != "local" && options.executor != "slurm")
    return InvalidArgument("unknown executor '" + options.executor + "' (local or slurm)");
  if (options.executor == "slurm") {
    auto args = slurm::SplitArgs(options.slurm.sbatch_args);
    if (!args.ok()) return args.status();
    if (options.slurm.max_jobs < 1) return InvalidArgument("--max-jobs must be at least 1");
    slurm::CommandResult v = slurm::RunCommand({"sbatch", "--version"});
    if (v.exit_code != 0)
      return FailedPrecondition("--executor slurm: sbatch does not run (" + v.out.substr(0, v.out.find('\n')) +
                                "); is this a Slurm submit host? (a local test cluster: scripts/slurm_local.sh start)");
  }
  Runner runner(dag, options);
  return runner.Run();
}

}  // namespace closecap
