#include "stages/publish/reproduce_release.h"

#include <unistd.h>

#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "pipeline/config.h"
#include "pipeline/fs.h"
#include "pipeline/hash.h"
#include "stages/publish/publish.h"

namespace closecap::publish {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Where a file of a published take comes from in the database tree of its take
// (docs/publish.md's table): downloads from their stage, qa/<stage>/<file> from <stage>/<file>.
std::string DatabasePathOfTakeFile(const std::string& file) {
  if (file == "take.glb" || file == "take.fbx" || file == "motion.bvh") return "export/" + file;
  if (file == "joints.csv") return "skeleton_ik/" + file;
  if (file == "objects.csv") return "object_motion/" + file;
  if (file.rfind("qa/", 0) == 0) return file.substr(3);
  return "";
}

bool SameBytes(const fs::path& a, const fs::path& b) {
  auto x = ReadFile(a), y = ReadFile(b);
  return x.ok() && y.ok() && *x == *y;
}

}  // namespace

Status ReproduceReleaseOptions::Check() const {
  if (release.empty()) return InvalidArgument("--release: the release folder is required");
  const size_t slash = take.find('/');
  if (slash == std::string::npos || slash == 0 || slash + 1 == take.size() || take.find('/', slash + 1) != std::string::npos)
    return InvalidArgument("--take must be SESSION/TAKE (got '" + take + "')");
  if (jobs < 0) return InvalidArgument("--jobs must be >= 0");
  return Status::Ok();
}

Result<ReproduceReleaseResult> ReproduceRelease(const ReproduceReleaseOptions& o, const StageRegistry& registry) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  const std::string session = o.take.substr(0, o.take.find('/'));
  const std::string take = o.take.substr(o.take.find('/') + 1);
  const fs::path take_dir = o.release / "takes" / session / take;
  // take.json names files by plain relative paths (the publisher wrote them); refuse anything else, since a
  // release is downloaded input.
  auto plain = [](const std::string& p) {
    return !p.empty() && p[0] != '/' && p.find("..") == std::string::npos && p.find('\\') == std::string::npos;
  };
  CLOSECAP_ASSIGN_OR_RETURN(std::string take_text, ReadFile(take_dir / "take.json"));
  const json tj = json::parse(take_text, nullptr, false);
  if (tj.is_discarded() || !tj.is_object() || !tj.contains("files") || !tj.contains("nodes"))
    return DataLoss((take_dir / "take.json").string() + ": not a take.json of a closecap release");
  CLOSECAP_ASSIGN_OR_RETURN(auto sums, ReadSha256Sums(o.release / "SHA256SUMS"));

  ReproduceReleaseResult r;
  const std::string rel_take = "takes/" + session + "/" + take + "/";

  // 1. The published files against SHA256SUMS (take.json included: it holds the keys and hashes used below).
  std::vector<std::pair<std::string, std::string>> published;  // release-relative path, database-relative path
  published.push_back({rel_take + "take.json", ""});
  for (auto it = tj["files"].begin(); it != tj["files"].end(); ++it) {
    if (!plain(it.key())) return DataLoss((take_dir / "take.json").string() + ": file name '" + it.key() + "' is not plain");
    published.push_back({rel_take + it.key(), DatabasePathOfTakeFile(it.key())});
  }
  if (tj.contains("object_meshes") && tj["object_meshes"].is_object())
    for (auto it = tj["object_meshes"].begin(); it != tj["object_meshes"].end(); ++it) {
      const std::string p = it.value().get<std::string>();
      if (!plain(p)) return DataLoss((take_dir / "take.json").string() + ": mesh path '" + p + "' is not plain");
      published.push_back({p, "../../objects/" + it.key() + "/poisson_mesh/mesh.ply"});
    }
  for (const auto& [rel, db] : published) {
    const auto it = sums.find(rel);
    auto sha = Sha256File(o.release / rel);
    if (!sha.ok()) r.problems.push_back("release: " + rel + ": missing or unreadable");
    else if (it == sums.end()) r.problems.push_back("release: " + rel + ": not listed in SHA256SUMS");
    else if (*sha != it->second) r.problems.push_back("release: " + rel + ": SHA-256 differs from SHA256SUMS (tampered or damaged)");
  }
  if (!r.problems.empty()) return r;

  // 2. The config and the raw files the take's nodes read.
  fs::path config_path = o.config;
  if (config_path.empty()) {
    if (!tj.contains("config") || !tj["config"].is_string())
      return DataLoss((take_dir / "take.json").string() + ": records no config (give --config)");
    config_path = tj["config"].get<std::string>();
  }
  CLOSECAP_ASSIGN_OR_RETURN(DatabaseConfig db, LoadDatabaseConfig(config_path));
  if (tj.contains("raw_inputs") && tj["raw_inputs"].is_array()) {
    for (const auto& ri : tj["raw_inputs"]) {
      const std::string s = ri.value("session", ""), file = ri.value("file", ""), want = ri.value("sha256", "");
      const SessionConfig* sc = db.FindSession(s);
      if (!sc) {
        r.problems.push_back("raw: session " + s + ": not in " + config_path.string());
        continue;
      }
      if (!plain(file)) return DataLoss((take_dir / "take.json").string() + ": raw file '" + file + "' is not plain");
      auto sha = Sha256File(sc->path / file);
      if (!sha.ok()) r.problems.push_back("raw: " + (sc->path / file).string() + ": missing or unreadable");
      else if (*sha != want) r.problems.push_back("raw: " + (sc->path / file).string() + ": changed since publication (SHA-256 differs)");
    }
  }
  if (!r.problems.empty()) return r;

  // 3. A fresh run of the take's export node and what it needs, no cache.
  fs::path out;
  if (o.keep.empty()) {
    std::string tmpl = (fs::temp_directory_path() / "closecap-reproduce-release-XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) return IoError("cannot create a temporary folder: " + std::string(std::strerror(errno)));
    out = tmpl;
  } else {
    out = o.keep;
    std::error_code ec;
    if (fs::exists(out)) return FailedPrecondition(out.string() + " exists: --keep needs a fresh folder");
    fs::create_directories(out, ec);
    if (ec) return IoError(out.string() + ": " + ec.message());
  }
  struct Cleanup {
    fs::path dir;
    ~Cleanup() {
      std::error_code ec;
      if (!dir.empty()) fs::remove_all(dir, ec);
    }
  } cleanup{o.keep.empty() ? out : fs::path()};
  CLOSECAP_ASSIGN_OR_RETURN(Dag dag, BuildDag(db, registry));
  const std::string target = "export@" + session + "/" + take;
  if (!dag.by_id.count(target)) return NotFound(config_path.string() + " has no node " + target);
  RunOptions ro;
  ro.output = out;
  ro.jobs = o.jobs;
  ro.only = {target};
  ro.progress = 0;
  ro.quiet = true;
  CLOSECAP_ASSIGN_OR_RETURN(RunSummary sum, RunDag(dag, ro));
  r.nodes = sum.executed;
  for (const auto& f : sum.failures) r.problems.push_back("run: " + f);
  if (sum.failed || sum.skipped || sum.interrupted) return r;

  // 4. Keys, then bytes.
  CLOSECAP_ASSIGN_OR_RETURN(auto states, PlanDag(dag, out));
  std::map<std::string, std::string> key_of;
  for (size_t i = 0; i < dag.nodes.size() && i < states.size(); ++i) key_of[dag.nodes[i].id] = states[i].key;
  for (const auto& n : tj["nodes"]) {
    const std::string id = n.value("node", ""), key = n.value("key", "");
    const auto it = key_of.find(id);
    if (it == key_of.end()) r.problems.push_back("key: " + id + ": no such node in " + config_path.string());
    else if (it->second != key)
      r.problems.push_back("key: " + id + ": " + it->second.substr(0, 12) + " now, " + key.substr(0, 12) +
                           " published (its config section, options, inputs or stage version changed)");
  }
  const fs::path db_take = out / "database" / session / "takes" / take;
  for (const auto& [rel, db_rel] : published) {
    if (db_rel.empty()) continue;  // take.json: checked through SHA256SUMS and the keys
    ++r.files;
    if (!SameBytes(o.release / rel, db_take / db_rel))
      r.problems.push_back("bytes: " + rel + ": differs from the re-derived " + db_rel);
  }
  return r;
}

}  // namespace closecap::publish
