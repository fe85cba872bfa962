#include <fnmatch.h>

#include <set>

#include "pipeline/engine.h"

#include <spdlog/spdlog.h>
#include "pipeline/engine_internal.h"
#include "pipeline/fs.h"
#include "pipeline/hash.h"

namespace closecap {

namespace fs = std::filesystem;

bool GlobMatch(const std::string& pattern, const std::string& text) {
  return ::fnmatch(pattern.c_str(), text.c_str(), 0) == 0;
}

namespace {

// Why does the node's current key differ from the one it had when last linked?
std::string StaleReason(const fs::path& output, const Node& n, const internal::KeyParts& now) {
  fs::path link = output / "database" / n.db_rel;
  std::error_code ec;
  if (!fs::is_symlink(link, ec)) return "never run";
  auto text = ReadFile(link / "manifest.json");
  if (!text.ok()) return "previous output missing";
  nlohmann::json old;
  try {
    old = nlohmann::json::parse(*text).at("key_parts");
  } catch (const std::exception&) {
    return "previous manifest unreadable";
  }
  std::vector<std::string> why;
  if (old.value("version", -1) != now.j["version"].get<int>())
    why.push_back("stage version " + std::to_string(old.value("version", -1)) + " -> " +
                  std::to_string(now.j["version"].get<int>()));
  auto diff_paths = [](const nlohmann::json& a, const nlohmann::json& b) {
    std::string s;
    for (const auto& op : nlohmann::json::diff(a, b)) s += (s.empty() ? "" : ", ") + op["path"].get<std::string>();
    return s;
  };
  if (old["options"] != now.j["options"]) why.push_back("options changed: " + diff_paths(old["options"], now.j["options"]));
  if (old["config"] != now.j["config"]) why.push_back("config changed: " + diff_paths(old["config"], now.j["config"]));
  auto as_map = [](const nlohmann::json& arr) {
    std::map<std::string, std::string> m;
    for (const auto& e : arr) m[e[0].get<std::string>()] = e[1].get<std::string>();
    return m;
  };
  for (const char* kind : {"inputs", "raw"}) {
    auto a = as_map(old[kind]), b = as_map(now.j[kind]);
    for (const auto& [k, v] : b) {
      auto it = a.find(k);
      if (it == a.end()) why.push_back(std::string(kind == std::string("raw") ? "new raw file " : "new input ") + k);
      else if (it->second != v) why.push_back(std::string(kind == std::string("raw") ? "raw file changed: " : "input changed: ") + k);
    }
    for (const auto& [k, v] : a)
      if (!b.count(k)) why.push_back(std::string("input removed: ") + k);
  }
  if (why.empty()) return "cache entry missing";
  std::string s;
  for (const auto& w : why) s += (s.empty() ? "" : "; ") + w;
  return s;
}

ScopeRef ScopeFromJson(const nlohmann::json& sc) {
  ScopeRef scope;
  std::string kind = sc.value("kind", "database");
  scope.scope = kind == "database" ? Scope::kDatabase
                : kind == "session" ? Scope::kSession
                : kind == "object"  ? Scope::kObject
                                    : Scope::kTake;
  scope.session = sc.value("session", "");
  scope.object = sc.value("object", "");
  scope.take = sc.value("take", "");
  return scope;
}

}  // namespace

Result<std::vector<NodeState>> PlanDag(const Dag& dag, const fs::path& output) {
  std::vector<NodeState> states(dag.nodes.size());
  std::vector<std::map<std::string, std::string>> outputs(dag.nodes.size());
  internal::RawHashCache hashes;
  hashes.Load(output / "state" / "raw_hashes.txt");
  for (int i : dag.topo_order) {
    const Node& n = dag.nodes[i];
    NodeState& s = states[i];
    std::string blocked;
    for (int d : n.deps)
      if (states[d].kind != NodeState::kCached) blocked = dag.nodes[d].id;
    if (!blocked.empty()) {
      s.kind = NodeState::kBlocked;
      s.reason = "waits for " + blocked;
      continue;
    }
    if (!n.raw_inputs_error.empty()) {
      s.kind = NodeState::kStale;
      s.reason = "cannot run: " + n.raw_inputs_error;
      continue;
    }
    std::vector<std::pair<std::string, std::string>> in, raw;
    bool ok = true;
    for (const auto& si : n.stage_inputs) {
      auto it = outputs[si.producer].find(si.artifact);
      if (it == outputs[si.producer].end()) {
        ok = false;
        s.reason = "producer " + dag.nodes[si.producer].id + " lacks " + si.artifact;
        break;
      }
      in.push_back({si.name + "@" + dag.nodes[si.producer].scope.Id(), it->second});
    }
    const SessionConfig* ses = n.scope.scope == Scope::kDatabase ? nullptr : dag.config->FindSession(n.scope.session);
    for (const auto& rel : n.raw_inputs) {
      if (!ok) break;
      auto sha = hashes.Get(ses ? ses->path / rel : dag.config->base_dir / rel);
      if (!sha.ok()) {
        ok = false;
        s.reason = "cannot run: " + sha.status().message();
        break;
      }
      raw.push_back({rel, *sha});
    }
    if (!ok) {
      s.kind = NodeState::kStale;
      continue;
    }
    internal::KeyParts kp = internal::MakeKeyParts(n, in, raw);
    s.key = kp.Key();
    fs::path entry = output / "cache" / s.key;
    if (fs::exists(entry / "manifest.json")) {
      auto outs = n.dependents.empty() ? Result<std::map<std::string, std::string>>(std::map<std::string, std::string>{})
                                       : internal::ReadManifestOutputs(entry);
      if (outs.ok()) {
        s.kind = NodeState::kCached;
        outputs[i] = *outs;
        continue;
      }
    }
    s.kind = NodeState::kStale;
    s.reason = StaleReason(output, n, kp);
  }
  // Keep what was hashed, so repeated plan/status calls after a raw file changed
  // do not rehash it each time. Only into an existing output (plan never creates
  // one); the file is replaced atomically, so a concurrent run loses nothing but
  // a few cached hashes.
  if (fs::is_directory(output / "state")) {
    Status saved = hashes.Save(output / "state" / "raw_hashes.txt");
    if (!saved.ok()) spdlog::warn("{}", saved.message());
  }
  return states;
}

Result<CleanSummary> CleanCache(const Dag& dag, const fs::path& output, bool dry_run) {
  CleanSummary sum;
  fs::path cache = output / "cache";
  if (!fs::is_directory(cache)) return sum;
  std::set<std::string> referenced;
  std::error_code ec;
  for (const Node& n : dag.nodes) {
    fs::path link = output / "database" / n.db_rel;
    if (fs::is_symlink(link, ec)) referenced.insert(fs::read_symlink(link, ec).filename().string());
  }
  for (auto& e : fs::directory_iterator(cache)) {
    std::string name = e.path().filename().string();
    if (name == ".tmp") continue;
    if (referenced.count(name)) {
      ++sum.kept;
      continue;
    }
    for (auto it = fs::recursive_directory_iterator(e.path()); it != fs::recursive_directory_iterator(); ++it)
      if (it->is_regular_file()) sum.bytes_freed += it->file_size();
    ++sum.removed;
    if (!dry_run) fs::remove_all(e.path(), ec);
  }
  return sum;
}

Result<ReproduceResult> Reproduce(const fs::path& manifest_path, const StageRegistry& registry,
                                  const fs::path& scratch) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(manifest_path));
  nlohmann::json m;
  try {
    m = nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    return DataLoss(manifest_path.string() + ": not a manifest: " + e.what());
  }
  if (!m.contains("closecap_manifest")) return InvalidArgument(manifest_path.string() + ": not a closecap manifest");
  const std::string stage_name = m.at("stage");
  const Stage* stage = registry.Find(stage_name);
  if (!stage) return NotFound(manifest_path.string() + ": stage '" + stage_name + "' is not in this build");
  if (stage->Version() != m.at("version").get<int>())
    return FailedPrecondition("stage " + stage_name + " is version " + std::to_string(stage->Version()) +
                              " in this build, the manifest was made by version " +
                              std::to_string(m.at("version").get<int>()));
  // The output root is <root>/cache/<key>/manifest.json.
  std::error_code cec;
  fs::path root = fs::canonical(manifest_path, cec).parent_path().parent_path().parent_path();

  CLOSECAP_ASSIGN_OR_RETURN(DatabaseConfig db, LoadDatabaseConfig(m.at("config").get<std::string>()));
  ScopeRef scope = ScopeFromJson(m.at("scope"));
  nlohmann::json cfg_now = internal::ScopeConfigJson(db, scope);
  if (cfg_now != m.at("key_parts").at("config"))
    return FailedPrecondition("the config section of " + scope.Id() + " in " + db.file.string() +
                              " changed since the manifest was written; cannot reproduce");

  Dag dag;
  dag.config = &db;
  Node n;
  n.stage = stage;
  n.scope = scope;
  n.options = m.at("options");
  StageContext ctx = dag.Context(n);
  std::vector<std::string> changed;
  for (const auto& in : m.at("inputs")) {
    InputFile f;
    f.name = in.at("name");
    fs::path p = in.at("path").get<std::string>();
    f.path = p.is_absolute() ? p : root / p;
    f.sha256 = in.at("sha256");
    if (in.contains("from") && in["from"].is_object()) f.from = ScopeFromJson(in["from"]);
    auto sha = Sha256File(f.path);
    if (!sha.ok()) changed.push_back(f.path.string() + " (missing)");
    else if (*sha != f.sha256) changed.push_back(f.path.string() + " (content changed)");
    ctx.inputs.push_back(f);
  }
  if (!changed.empty()) {
    std::string s;
    for (const auto& c : changed) s += "\n  " + c;
    return FailedPrecondition("recorded inputs are not available as they were:" + s);
  }
  std::error_code ec;
  fs::path out = scratch / m.at("key").get<std::string>();
  fs::remove_all(out, ec);
  fs::create_directories(out, ec);
  ctx.output_dir = out;
  ctx.seed = m.at("seed").get<uint64_t>();
  CLOSECAP_RETURN_IF_ERROR(stage->Run(ctx).WithContext("re-running " + m.at("node").get<std::string>()));
  ReproduceResult res;
  std::set<std::string> recorded;
  for (const auto& o : m.at("outputs")) {
    std::string file = o.at("file");
    recorded.insert(file);
    ++res.outputs;
    auto sha = Sha256File(out / file);
    if (!sha.ok()) res.differing.push_back(file + " (not written)");
    else if (*sha != o.at("sha256").get<std::string>()) res.differing.push_back(file);
  }
  for (auto it = fs::recursive_directory_iterator(out); it != fs::recursive_directory_iterator(); ++it)
    if (it->is_regular_file()) {
      std::string rel = fs::relative(it->path(), out).string();
      if (rel != "manifest.json" && rel != internal::kOutputsFile && !recorded.count(rel)) res.differing.push_back(rel + " (not in the manifest)");
    }
  res.identical = res.differing.empty();
  return res;
}

}  // namespace closecap
