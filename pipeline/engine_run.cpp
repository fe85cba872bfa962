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
  Runner(const Dag& dag, const RunOptions& opt) : dag_(dag), opt_(opt), results_(dag.nodes.size()) {}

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
    tbb::task_arena arena(jobs);
    // The initial ready set is fixed before anything runs: once tasks start,
    // they bring dependents to zero themselves and spawn them.
    std::vector<int> ready;
    for (int i : dag_.topo_order)
      if (selected_[i] && remaining_[i].load() == 0) ready.push_back(i);
    arena.execute([&] {
      for (int i : ready) group_.run([this, i] { Process(i); });
      group_.wait();
    });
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
  void Process(int i) {
    const Node& n = dag_.nodes[i];
    NodeResult& r = results_[i];
    bool upstream_ok = true;
    std::string bad;
    for (int d : n.deps) {
      if (!selected_[d]) continue;
      NodeStatus s = results_[d].status;
      if (s != NodeStatus::kExecuted && s != NodeStatus::kCached) {
        upstream_ok = false;
        bad = dag_.nodes[d].id;
        break;
      }
    }
    if (!upstream_ok) {
      r.status = NodeStatus::kSkipped;
      r.message = "upstream " + bad + " did not finish";
      ++summary_.skipped;
      reporter_->Event(n, "skipped", r.message, 0);
    } else if (g_cancel.load()) {
      r.status = NodeStatus::kSkipped;
      r.message = "interrupted";
      ++summary_.skipped;
      reporter_->Event(n, "skipped", r.message, 0);
    } else {
      Status st = Execute(n, &r);
      if (!st.ok()) {
        r.status = NodeStatus::kFailed;
        r.message = st.message();
        ++summary_.failed;
        reporter_->Event(n, "failed", r.message, r.seconds);
      }
    }
    for (int d : n.dependents) {
      if (!selected_[d]) continue;
      if (remaining_[d].fetch_sub(1, std::memory_order_acq_rel) == 1) group_.run([this, d] { Process(d); });
    }
  }

  Status Execute(const Node& n, NodeResult* r) {
    if (!n.raw_inputs_error.empty()) return FailedPrecondition(n.raw_inputs_error);
    StageContext ctx = dag_.Context(n);
    std::vector<std::pair<std::string, std::string>> in_hashes, raw_hashes;
    for (const auto& si : n.stage_inputs) {
      const NodeResult& pr = results_[si.producer];
      auto it = pr.outputs.find(si.artifact);
      if (it == pr.outputs.end())
        return Internal("producer " + dag_.nodes[si.producer].id + " has no output " + si.artifact);
      InputFile f;
      f.name = si.name;
      f.from = dag_.nodes[si.producer].scope;
      f.path = opt_.output / "cache" / pr.key / si.artifact;
      f.sha256 = it->second;
      ctx.inputs.push_back(f);
      in_hashes.push_back({si.name + "@" + f.from.Id(), f.sha256});
    }
    bool forced = false;
    for (const auto& g : opt_.force) forced |= GlobMatch(g, n.id);
    for (const auto& rel : n.raw_inputs) {
      fs::path p = ctx.session ? ctx.session->path / rel : dag_.config->base_dir / rel;
      // --force recomputes what the key relies on, not only the outputs.
      auto sha = hashes_.Get(p, forced);
      if (!sha.ok()) return NotFound(sha.status().message());
      InputFile f;
      f.name = "raw:" + rel;
      f.path = p;
      f.sha256 = *sha;
      ctx.inputs.push_back(f);
      raw_hashes.push_back({rel, *sha});
    }
    internal::KeyParts kp = internal::MakeKeyParts(n, in_hashes, raw_hashes);
    r->key = kp.Key();
    fs::path entry = opt_.output / "cache" / r->key;
    if (!forced && fs::exists(entry / "manifest.json")) {
      auto outs = internal::CheckEntryCheap(entry, n.stage->Outputs());
      if (outs.ok() && opt_.verify_cached) {
        std::vector<std::string> problems;
        internal::VerifyEntry(entry, nullptr, &problems);
        if (!problems.empty()) outs = DataLoss("cache entry " + entry.string() + ": " + problems.front());
      }
      if (outs.ok()) {
        r->outputs = *outs;
        r->status = NodeStatus::kCached;
        if (fs::exists(entry / internal::kWarningsFile)) {
          auto w = ReadFile(entry / internal::kWarningsFile);
          if (w.ok()) r->warnings = SplitLines(*w);
        }
        CLOSECAP_RETURN_IF_ERROR(Link(n, r->key));
        ++summary_.cached;
        reporter_->Event(n, "cached", "", 0);
        return Status::Ok();
      }
      spdlog::warn("{}: {}; recomputing", n.id, outs.status().message());
    }

    reporter_->Event(n, "start", "", 0);
    auto t0 = std::chrono::steady_clock::now();
    std::string started = internal::NowIso8601();
    static std::atomic<uint64_t> counter{0};
    fs::path tmp = opt_.output / "cache" / ".tmp" /
                   (r->key + "." + std::to_string(::getpid()) + "." + std::to_string(counter.fetch_add(1)));
    std::error_code ec;
    fs::create_directories(tmp, ec);
    if (ec) return IoError("cannot create " + tmp.string() + ": " + ec.message());
    ctx.output_dir = tmp;
    ctx.seed = SeedFromKey(r->key);
    ctx.cancel = &g_cancel;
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
      std::string path = f.name.rfind("raw:", 0) == 0 ? f.path.string()
                                                       : fs::relative(f.path, opt_.output).string();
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
        {"key", r->key},
        {"key_parts", kp.j},
        {"seed", ctx.seed},
        {"options", n.options},
        {"inputs", inputs},
        {"outputs", outputs},
        {"config", dag_.config->file.string()},
        {"tool_version", internal::ToolVersion()},
        {"host", internal::Hostname()},
        {"started", started},
        {"finished", internal::NowIso8601()},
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
      CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(tmp / internal::kWarningsFile, text));
    }
    std::string sums;
    for (const auto& [file, sha] : r->outputs) sums += sha + "  " + file + "\n";
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(tmp / internal::kOutputsFile, sums));
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(tmp / "manifest.json", manifest.dump(2) + "\n"));
    FsyncDir(tmp);
    // One key, one set of outputs: a rerun (--force, or an entry that failed its
    // check) that writes other bytes than an intact entry of the same key shows a
    // stage that is not deterministic (or whose code changed without a Version()
    // bump); the entry is kept, the node fails.
    if (fs::exists(entry / "manifest.json")) {
      auto old_outs = internal::ReadManifestOutputs(entry);
      std::vector<std::string> problems;
      internal::VerifyEntry(entry, nullptr, &problems);
      if (old_outs.ok() && problems.empty() && *old_outs != r->outputs) {
        std::string files;
        for (const auto& [file, sha] : r->outputs) {
          auto it = old_outs->find(file);
          if (it == old_outs->end() || it->second != sha) files += (files.empty() ? "" : ", ") + file;
        }
        for (const auto& [file, sha] : *old_outs)
          if (!r->outputs.count(file)) files += (files.empty() ? "" : ", ") + file;
        fs::remove_all(tmp, ec);
        return FailedPrecondition("not deterministic: the rerun wrote other bytes than cache entry " + r->key +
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
    CLOSECAP_RETURN_IF_ERROR(Link(n, r->key));
    r->status = NodeStatus::kExecuted;
    ++summary_.executed;
    reporter_->Event(n, "executed", "", r->seconds);
    return Status::Ok();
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

Result<RunSummary> RunDag(const Dag& dag, const RunOptions& options) {
  if (options.output.empty()) return InvalidArgument("no output folder given");
  Runner runner(dag, options);
  return runner.Run();
}

}  // namespace closecap
