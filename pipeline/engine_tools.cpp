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
    std::string damaged;
    if (fs::exists(entry / "manifest.json")) {
      auto outs = internal::CheckEntryCheap(entry, n.stage->Outputs());
      if (outs.ok()) {
        s.kind = NodeState::kCached;
        outputs[i] = *outs;
        // Keys hold each stage's Version(), not the build: say when another build made the entry, so a lab that
        // upgraded closecap (or a library) sees which outputs it did not recompute.
        auto mt = ReadFile(entry / "manifest.json");
        if (mt.ok()) {
          const auto m = nlohmann::json::parse(*mt, nullptr, false);
          const std::string tv = m.is_object() && m.contains("tool_version") && m["tool_version"].is_string()
                                     ? m["tool_version"].get<std::string>() : "";
          if (!tv.empty() && tv != internal::ToolVersion()) s.reason = "made by another build: closecap " + tv;
        }
        continue;
      }
      damaged = outs.status().message();
    }
    s.kind = NodeState::kStale;
    s.reason = damaged.empty() ? StaleReason(output, n, kp) : "damaged, will be recomputed: " + damaged;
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
  // The run lock: a run commits entries and links them while it goes, so a clean
  // walking at the same time would delete entries committed after it read the tree.
  internal::OutputLock lock;
  CLOSECAP_RETURN_IF_ERROR(lock.Acquire(output));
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

namespace internal {

bool IsSha256Hex(const std::string& s) {
  if (s.size() != 64) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

bool IsPlainRelative(const std::string& s) {
  if (s.empty() || s.front() == '/') return false;
  for (const auto& part : fs::path(s)) {
    std::string p = part.string();
    if (p.empty() || p == "." || p == "..") return false;
  }
  return true;
}

namespace {

using Pred = bool (*)(const nlohmann::json&);
bool IsString(const nlohmann::json& j) { return j.is_string(); }
bool IsHex(const nlohmann::json& j) { return j.is_string() && IsSha256Hex(j.get<std::string>()); }
bool IsInt(const nlohmann::json& j) { return j.is_number_integer(); }
bool IsUint(const nlohmann::json& j) { return j.is_number_unsigned(); }
bool IsObject(const nlohmann::json& j) { return j.is_object(); }
bool IsArray(const nlohmann::json& j) { return j.is_array(); }
bool IsRelPath(const nlohmann::json& j) { return j.is_string() && IsPlainRelative(j.get<std::string>()); }
bool IsScopeKind(const nlohmann::json& j) {
  return j.is_string() && (j == "database" || j == "session" || j == "object" || j == "take");
}
// A [name, sha256] pair of key_parts.inputs / key_parts.raw.
bool IsNamedHash(const nlohmann::json& j) { return j.is_array() && j.size() == 2 && j[0].is_string() && IsHex(j[1]); }

Status Need(const nlohmann::json& obj, const std::string& path, const char* key, const char* what, Pred ok) {
  std::string name = path + key;
  if (!obj.contains(key)) return InvalidArgument("manifest: missing field '" + name + "'");
  if (!ok(obj[key])) {
    std::string got = obj[key].dump();
    if (got.size() > 80) got = got.substr(0, 77) + "...";
    return InvalidArgument("manifest: field '" + name + "': expected " + what + ", got " + got);
  }
  return Status::Ok();
}

Status NeedEach(const nlohmann::json& arr, const std::string& path, const char* what, Pred ok) {
  for (size_t i = 0; i < arr.size(); ++i)
    if (!ok(arr[i]))
      return InvalidArgument("manifest: field '" + path + "[" + std::to_string(i) + "]': expected " + what);
  return Status::Ok();
}

}  // namespace

Status CheckManifest(const nlohmann::json& m) {
  if (!m.is_object()) return InvalidArgument("manifest: expected a JSON object");
  if (!m.contains("closecap_manifest") || m["closecap_manifest"] != 1)
    return InvalidArgument("manifest: not a closecap manifest (closecap_manifest: 1 missing)");
  const char* hex = "a SHA-256 (64 lower-case hex digits)";
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "node", "a string", IsString));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "stage", "a string", IsString));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "version", "an integer", IsInt));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "key", hex, IsHex));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "seed", "an unsigned integer", IsUint));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "options", "an object", IsObject));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "config", "a string (the config file)", IsString));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "scope", "an object", IsObject));
  const auto& sc = m["scope"];
  CLOSECAP_RETURN_IF_ERROR(Need(sc, "scope.", "kind", "database, session, object or take", IsScopeKind));
  for (const char* k : {"session", "object", "take"})
    CLOSECAP_RETURN_IF_ERROR(Need(sc, "scope.", k, "a string", IsString));
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "key_parts", "an object", IsObject));
  const auto& kp = m["key_parts"];
  CLOSECAP_RETURN_IF_ERROR(Need(kp, "key_parts.", "stage", "a string", IsString));
  CLOSECAP_RETURN_IF_ERROR(Need(kp, "key_parts.", "version", "an integer", IsInt));
  CLOSECAP_RETURN_IF_ERROR(Need(kp, "key_parts.", "scope", "a string", IsString));
  CLOSECAP_RETURN_IF_ERROR(Need(kp, "key_parts.", "options", "an object", IsObject));
  if (!kp.contains("config")) return InvalidArgument("manifest: missing field 'key_parts.config'");
  for (const char* k : {"inputs", "raw"}) {
    CLOSECAP_RETURN_IF_ERROR(Need(kp, "key_parts.", k, "a list", IsArray));
    CLOSECAP_RETURN_IF_ERROR(NeedEach(kp[k], std::string("key_parts.") + k, "[name, sha256]", IsNamedHash));
  }
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "inputs", "a list", IsArray));
  for (size_t i = 0; i < m["inputs"].size(); ++i) {
    const auto& in = m["inputs"][i];
    std::string p = "inputs[" + std::to_string(i) + "].";
    if (!in.is_object()) return InvalidArgument("manifest: field 'inputs[" + std::to_string(i) + "]': expected an object");
    CLOSECAP_RETURN_IF_ERROR(Need(in, p, "name", "a string", IsString));
    CLOSECAP_RETURN_IF_ERROR(Need(in, p, "path", "a string", IsString));
    CLOSECAP_RETURN_IF_ERROR(Need(in, p, "sha256", hex, IsHex));
    CLOSECAP_RETURN_IF_ERROR(Need(in, p, "from", "an object", IsObject));
    CLOSECAP_RETURN_IF_ERROR(Need(in["from"], p + "from.", "kind", "database, session, object or take", IsScopeKind));
  }
  CLOSECAP_RETURN_IF_ERROR(Need(m, "", "outputs", "a list", IsArray));
  for (size_t i = 0; i < m["outputs"].size(); ++i) {
    const auto& o = m["outputs"][i];
    std::string p = "outputs[" + std::to_string(i) + "].";
    if (!o.is_object()) return InvalidArgument("manifest: field 'outputs[" + std::to_string(i) + "]': expected an object");
    CLOSECAP_RETURN_IF_ERROR(Need(o, p, "file", "a relative path inside the entry", IsRelPath));
    CLOSECAP_RETURN_IF_ERROR(Need(o, p, "sha256", hex, IsHex));
  }

  // Consistency: the key is what every other field is checked against.
  const std::string key = m["key"];
  if (Sha256Hex(CanonicalJson(kp)) != key)
    return InvalidArgument("manifest: key " + key.substr(0, 12) + "... is not the SHA-256 of key_parts (edited manifest?)");
  if (m["seed"].get<uint64_t>() != SeedFromKey(key))
    return InvalidArgument("manifest: seed is not the one derived from the key (edited manifest?)");
  if (kp["stage"] != m["stage"] || kp["version"] != m["version"])
    return InvalidArgument("manifest: stage or version differs from key_parts");
  if (kp["scope"] != ScopeFromJson(sc).Id()) return InvalidArgument("manifest: scope differs from key_parts.scope");
  if (kp["options"] != m["options"]) return InvalidArgument("manifest: options differ from key_parts.options");
  std::map<std::string, std::string> keyed_inputs, keyed_raw;
  for (const auto& e : kp["inputs"]) keyed_inputs[e[0]] = e[1];
  for (const auto& e : kp["raw"]) keyed_raw[e[0]] = e[1];
  size_t n_raw = 0, n_stage = 0;
  for (const auto& in : m["inputs"]) {
    const std::string name = in["name"];
    const bool raw = name.rfind("raw:", 0) == 0;
    const std::string k = raw ? name.substr(4) : name + "@" + ScopeFromJson(in["from"]).Id();
    const auto& keyed = raw ? keyed_raw : keyed_inputs;
    auto it = keyed.find(k);
    if (it == keyed.end() || it->second != in["sha256"])
      return InvalidArgument("manifest: input " + name + " is not in key_parts with that SHA-256");
    if (raw && !IsPlainRelative(k)) return InvalidArgument("manifest: raw input " + name + " leaves the session folder");
    (raw ? n_raw : n_stage)++;
  }
  if (n_raw != keyed_raw.size() || n_stage != keyed_inputs.size())
    return InvalidArgument("manifest: inputs and key_parts list different files");
  return Status::Ok();
}

int VerifyEntry(const fs::path& entry, const StageRegistry* registry, std::vector<std::string>* problems) {
  auto problem = [&](const std::string& file, const std::string& what) { problems->push_back(file + ": " + what); };
  const std::string name = entry.filename().string();
  if (!IsSha256Hex(name)) {
    problem(name, "not a cache entry (the name is not a key)");
    return 0;
  }
  auto text = ReadFile(entry / "manifest.json");
  if (!text.ok()) {
    problem("manifest.json", "missing or unreadable");
    return 0;
  }
  nlohmann::json m;
  try {
    m = nlohmann::json::parse(*text);
  } catch (const std::exception& e) {
    problem("manifest.json", std::string("not JSON: ") + e.what());
    return 0;
  }
  if (Status st = CheckManifest(m); !st.ok()) {
    problem("manifest.json", st.message());
    return 0;
  }
  if (m["key"] != name) problem("manifest.json", "its key is not the entry's name");
  std::map<std::string, std::string> recorded;
  for (const auto& o : m["outputs"]) recorded[o["file"]] = o["sha256"];
  if (registry)
    if (const Stage* st = registry->Find(m["stage"]))
      for (const auto& o : st->Outputs())
        if (!recorded.count(o)) problem(o, "declared by stage " + st->Name() + " but not recorded");
  if (!fs::exists(entry / kOutputsFile)) {
    problem(kOutputsFile, "missing");
  } else if (auto side = ReadManifestOutputs(entry); !side.ok()) {
    problem(kOutputsFile, side.status().message());
  } else {
    for (const auto& [file, sha] : recorded) {
      auto it = side->find(file);
      if (it == side->end()) problem(kOutputsFile, "does not list " + file);
      else if (it->second != sha) problem(kOutputsFile, "disagrees with manifest.json on " + file);
    }
    for (const auto& [file, sha] : *side)
      if (!recorded.count(file)) problem(kOutputsFile, "lists " + file + ", which manifest.json does not");
  }
  int hashed = 0;
  for (const auto& [file, sha] : recorded) {
    auto now = Sha256File(entry / file);
    ++hashed;
    if (!now.ok()) problem(file, "missing");
    else if (*now != sha) problem(file, "content differs from its recorded SHA-256");
  }
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(entry, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    if (it->is_directory()) continue;
    std::string rel = fs::relative(it->path(), entry).string();
    if (rel != "manifest.json" && rel != kOutputsFile && rel != kWarningsFile && !recorded.count(rel))
      problem(rel, "not recorded in the manifest");
  }
  return hashed;
}

}  // namespace internal

Result<VerifySummary> VerifyCache(const fs::path& output, const StageRegistry& registry) {
  fs::path cache = output / "cache";
  if (!fs::is_directory(cache)) return NotFound("no cache folder in " + output.string());
  // Under the run lock, so a concurrent run's commit is not reported as damage.
  // A read-only output folder (a published copy) cannot be locked, but nobody
  // writes to it either.
  internal::OutputLock lock;
  if (Status st = lock.Acquire(output); !st.ok() && st.code() == StatusCode::kFailedPrecondition) return st;
  VerifySummary sum;
  std::vector<fs::path> entries;
  for (auto& e : fs::directory_iterator(cache))
    if (e.path().filename() != ".tmp") entries.push_back(e.path());
  std::sort(entries.begin(), entries.end());
  for (const auto& e : entries) {
    ++sum.entries;
    std::vector<std::string> problems;
    if (!fs::is_directory(e)) problems.push_back(e.filename().string() + ": not a folder");
    else sum.files += internal::VerifyEntry(e, &registry, &problems);
    std::string node;
    if (auto t = ReadFile(e / "manifest.json"); t.ok()) {
      auto j = nlohmann::json::parse(*t, nullptr, false);
      if (j.is_object() && j.contains("node") && j["node"].is_string()) node = " (" + j["node"].get<std::string>() + ")";
    }
    for (const auto& p : problems) sum.problems.push_back("cache/" + e.filename().string() + node + ": " + p);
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
    return InvalidArgument(manifest_path.string() + ": not a manifest: " + e.what());
  }
  CLOSECAP_RETURN_IF_ERROR(internal::CheckManifest(m).WithContext(manifest_path.string()));
  const std::string key = m["key"];
  // The stored outputs are compared too, so the manifest must sit in its own
  // entry: <root>/cache/<key>/manifest.json.
  std::error_code cec;
  fs::path entry = fs::canonical(manifest_path, cec).parent_path();
  if (cec || entry.filename() != key || entry.parent_path().filename() != "cache")
    return InvalidArgument(manifest_path.string() + ": not the manifest of cache entry cache/" + key.substr(0, 12) +
                           "... (reproduce reads <output>/cache/<key>/manifest.json)");
  fs::path root = entry.parent_path().parent_path();

  const std::string stage_name = m["stage"];
  const Stage* stage = registry.Find(stage_name);
  if (!stage) return NotFound(manifest_path.string() + ": stage '" + stage_name + "' is not in this build");
  if (stage->Version() != m["version"].get<int>())
    return FailedPrecondition("stage " + stage_name + " is version " + std::to_string(stage->Version()) +
                              " in this build, the manifest was made by version " +
                              std::to_string(m["version"].get<int>()));

  CLOSECAP_ASSIGN_OR_RETURN(DatabaseConfig db, LoadDatabaseConfig(m["config"].get<std::string>()));
  ScopeRef scope = ScopeFromJson(m["scope"]);
  nlohmann::json cfg_now = internal::ScopeConfigJson(db, scope);
  if (cfg_now != m["key_parts"]["config"])
    return FailedPrecondition("the config section of " + scope.Id() + " in " + db.file.string() +
                              " changed since the manifest was written; cannot reproduce");
  const SessionConfig* session = scope.scope == Scope::kDatabase ? nullptr : db.FindSession(scope.session);
  if (scope.scope != Scope::kDatabase && !session)
    return FailedPrecondition("session " + scope.session + " is no longer in " + db.file.string());

  Dag dag;
  dag.config = &db;
  Node n;
  n.stage = stage;
  n.scope = scope;
  n.options = m["options"];
  StageContext ctx = dag.Context(n);
  std::vector<std::string> changed;
  for (const auto& in : m["inputs"]) {
    InputFile f;
    f.name = in["name"];
    f.sha256 = in["sha256"];
    f.from = ScopeFromJson(in["from"]);
    // Paths come from the config and the checked names, never from the manifest
    // as written: raw files from the session folder, upstream outputs from their
    // cache entry under this output folder.
    if (f.name.rfind("raw:", 0) == 0) {
      f.path = (session ? session->path : db.base_dir) / f.name.substr(4);
    } else {
      const std::string recorded = in["path"];
      const std::string artifact = f.name.substr(f.name.find('/') + 1);
      const std::string producer_key = recorded.size() > 71 ? recorded.substr(6, 64) : "";
      if (recorded.rfind("cache/", 0) != 0 || !internal::IsSha256Hex(producer_key) ||
          recorded != "cache/" + producer_key + "/" + artifact || !internal::IsPlainRelative(artifact))
        return InvalidArgument(manifest_path.string() + ": input " + f.name + " has path '" + recorded +
                               "', expected cache/<key>/" + artifact);
      f.path = root / recorded;
    }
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
  // The re-run goes into a folder this call creates and never one that exists:
  // nothing the user had is overwritten or removed.
  fs::path out = scratch / key;
  std::error_code ec;
  fs::create_directories(scratch, ec);
  if (ec || !fs::create_directory(out, ec) || ec)
    return FailedPrecondition("cannot create a fresh folder " + out.string() +
                              (ec ? ": " + ec.message() : " (it exists; remove it or choose another --scratch)"));
  ctx.output_dir = out;
  ctx.seed = m["seed"].get<uint64_t>();
  Status run;
  try {
    run = stage->Run(ctx);
  } catch (const std::exception& e) {
    run = Internal(std::string("exception: ") + e.what());
  }
  CLOSECAP_RETURN_IF_ERROR(run.WithContext("re-running " + m["node"].get<std::string>()));
  ReproduceResult res;
  std::set<std::string> recorded;
  for (const auto& o : m["outputs"]) {
    std::string file = o["file"];
    recorded.insert(file);
    ++res.outputs;
    auto sha = Sha256File(out / file);
    if (!sha.ok()) res.differing.push_back(file + " (not written)");
    else if (*sha != o["sha256"].get<std::string>()) res.differing.push_back(file);
  }
  for (auto it = fs::recursive_directory_iterator(out); it != fs::recursive_directory_iterator(); ++it)
    if (it->is_regular_file()) {
      std::string rel = fs::relative(it->path(), out).string();
      if (rel != "manifest.json" && rel != internal::kOutputsFile && !recorded.count(rel)) res.differing.push_back(rel + " (not in the manifest)");
    }
  // What a user downloads is the stored entry, not the manifest: it must hold
  // the same bytes.
  std::vector<std::string> stored;
  internal::VerifyEntry(entry, &registry, &stored);
  for (const auto& s : stored) res.differing.push_back("stored " + s);
  res.identical = res.differing.empty();
  return res;
}

}  // namespace closecap
