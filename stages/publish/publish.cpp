#include "stages/publish/publish.h"

#include <yaml-cpp/yaml.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <sstream>

#include "pipeline/engine.h"
#include "pipeline/fs.h"
#include "pipeline/hash.h"
#include "pipeline/ply/ply.h"
#include "stages/export/take_export.h"
#include "stages/publish/js_bundle.h"
#include "stages/publish/site.h"

namespace closecap::publish {

Result<std::map<std::string, std::string>> ReadSha256Sums(const std::filesystem::path& file) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(file));
  std::map<std::string, std::string> out;
  std::istringstream is(text);
  std::string line;
  int n = 0;
  while (std::getline(is, line)) {
    ++n;
    if (line.empty()) continue;
    if (line.size() < 67 || line.substr(64, 2) != "  ")
      return DataLoss(file.string() + ":" + std::to_string(n) + ": not a '<sha256>  <path>' line");
    out[line.substr(66)] = line.substr(0, 64);
  }
  return out;
}
namespace {

using nlohmann::json;

// One file of the release: copied from the database (src) or generated (data).
struct Entry {
  std::string rel;
  fs::path src;        // non-empty: copy this file
  std::string data;    // else: these bytes
  bool catalogue = false;  // written after every other file
  bool in_place = false;   // already in the release (a rendered preview): only hashed
  bool rendered = false;   // in_place and (re)written by this publish
};

// Called after every non-catalogue file is written, before the catalogue and SHA256SUMS: renders what
// needs it and returns the in-place entries to list. `written` holds the files written so far.
using BeforeCatalogue = std::function<Result<std::vector<Entry>>(const std::set<std::string>& written)>;

// QA files a stage folder may hold (copied into qa/<stage>/).
const std::vector<std::string> kQaFiles = {"qa.json", "qa.svg", "qa.png", "report.json"};

Result<json> ReadJson(const fs::path& p) {
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(p));
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) return DataLoss(p.string() + ": not valid JSON");
  return j;
}

// Stage folders (sorted) directly under `dir`, skipping the given names.
std::vector<std::string> StageFolders(const fs::path& dir, const std::set<std::string>& skip = {}) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (skip.count(name) || !fs::is_directory(e.path())) continue;
    if (!fs::exists(e.path() / "manifest.json")) continue;
    out.push_back(name);
  }
  std::sort(out.begin(), out.end());
  return out;
}

struct NodeInfo {
  std::string id, stage, key, scope, tool_version;
  std::string config;                                // the database config the node ran with
  std::vector<std::array<std::string, 3>> raw;       // session, file (session-relative), sha256 of raw inputs
  std::vector<std::string> warnings;
};

// Every node that produced the files of `stage_dirs`: their manifests and, transitively, the manifests
// of the cache entries their inputs came from. Sorted by node id.
Result<std::vector<NodeInfo>> Provenance(const fs::path& output, const std::vector<fs::path>& stage_dirs) {
  std::map<std::string, NodeInfo> nodes;  // by key
  std::vector<fs::path> todo = stage_dirs;
  std::set<std::string> seen_dirs;
  while (!todo.empty()) {
    fs::path dir = todo.back();
    todo.pop_back();
    std::error_code ec;
    fs::path canon = fs::weakly_canonical(dir, ec);
    if (!seen_dirs.insert(canon.string()).second) continue;
    CLOSECAP_ASSIGN_OR_RETURN(json m, ReadJson(dir / "manifest.json"));
    NodeInfo n;
    n.id = m.value("node", "");
    n.stage = m.value("stage", "");
    n.key = m.value("key", "");
    n.tool_version = m.value("tool_version", "");
    if (m.contains("scope") && m["scope"].is_object()) {
      const json& s = m["scope"];
      const std::string kind = s.value("kind", "");
      n.scope = kind == "database" ? "database"
                : kind == "session" ? s.value("session", "")
                : kind == "object"  ? s.value("session", "") + "/obj:" + s.value("object", "")
                                    : s.value("session", "") + "/" + s.value("take", "");
    }
    if (m.contains("warnings") && m["warnings"].is_array())
      for (const auto& w : m["warnings"])
        if (w.is_string()) n.warnings.push_back(w.get<std::string>());
    if (n.key.empty() || n.id.empty()) return DataLoss((dir / "manifest.json").string() + ": no node or key");
    n.config = m.value("config", "");
    if (m.contains("inputs") && m["inputs"].is_array()) {
      for (const auto& in : m["inputs"]) {
        // Raw session files, with the hash they had: `reproduce --release` checks them before re-running.
        const std::string name = in.value("name", "");
        if (name.rfind("raw:", 0) == 0 && m.contains("scope") && m["scope"].is_object())
          n.raw.push_back({m["scope"].value("session", ""), name.substr(4), in.value("sha256", "")});
        if (!in.contains("path") || !in["path"].is_string()) continue;
        fs::path p = in["path"].get<std::string>();
        if (p.is_relative()) p = output / p;
        fs::path parent = p.parent_path();
        // Upstream node outputs live in cache/<key>/ beside their manifest; raw session files do not.
        if (fs::exists(parent / "manifest.json") && fs::exists(parent / "outputs.sha256")) todo.push_back(parent);
      }
    }
    nodes[n.key] = n;
  }
  std::vector<NodeInfo> out;
  for (auto& [k, n] : nodes) out.push_back(std::move(n));
  std::sort(out.begin(), out.end(), [](const NodeInfo& a, const NodeInfo& b) { return a.id < b.id; });
  return out;
}

// The figures of a QA json worth showing: top-level numbers, booleans and short strings, and the same
// one level down in "objects" and "resample_error".
json QaFigures(const json& qa) {
  json out = json::object();
  if (!qa.is_object()) return out;
  for (auto it = qa.begin(); it != qa.end(); ++it) {
    const std::string& k = it.key();
    if (k == "session" || k == "take") continue;
    const json& v = it.value();
    if (v.is_number() || v.is_boolean() || (v.is_string() && v.get<std::string>().size() <= 120)) {
      out[k] = v;
    } else if ((k == "objects" || k == "resample_error") && v.is_object()) {
      json sub = json::object();
      for (auto o = v.begin(); o != v.end(); ++o) {
        if (o.value().is_object()) {
          json fig = json::object();
          for (auto f = o.value().begin(); f != o.value().end(); ++f)
            if (f.value().is_number() || f.value().is_boolean() ||
                (f.value().is_string() && f.value().get<std::string>().size() <= 40))
              fig[f.key()] = f.value();
          sub[o.key()] = fig;
        } else if (o.value().is_number() || o.value().is_boolean() || o.value().is_string()) {
          sub[o.key()] = o.value();
        }
      }
      out[k] = sub;
    }
  }
  return out;
}

// Release metadata: the optional YAML file, else defaults naming the project.
Result<json> LoadRelease(const DatabaseConfig& config, const fs::path& file) {
  json r = {
      {"title", "closecap database " + config.name},
      {"description",
       "Animated close hand-object interactions (opening a bottle, drawing with a pen, ...) captured with a "
       "Polhemus LIBERTY magnetic motion-capture system and a Kinect RGB-D sensor, processed by closecap "
       "(the method of Sandilands, Choi & Komura, MIG 2012)."},
      {"license", "CC-BY-4.0"},
      {"license_text", ""},
      {"authors", json::array({json{{"name", "The closecap project"}}})},
      {"version", ""},
      {"doi", ""},
      {"url", ""},
      {"date_released", ""},
      {"keywords", json::array({"motion capture", "hand-object interaction", "magnetic tracking", "RGB-D"})}};
  if (file.empty()) return r;
  YAML::Node y;
  try {
    y = YAML::LoadFile(file.string());
  } catch (const YAML::Exception& e) {
    return InvalidArgument(file.string() + ": cannot parse: " + e.what());
  }
  if (y.IsNull()) return r;
  if (!y.IsMap()) return InvalidArgument(file.string() + ": expected a map of release keys");
  for (auto it = y.begin(); it != y.end(); ++it) {
    const std::string k = it->first.as<std::string>();
    const std::string where = file.string() + ":" + std::to_string(it->first.Mark().line + 1) + ": " + k;
    if (!r.contains(k)) {
      std::string list;
      for (auto a = r.begin(); a != r.end(); ++a) list += (list.empty() ? "" : ", ") + a.key();
      return InvalidArgument(where + ": unknown key (expected one of: " + list + ")");
    }
    const YAML::Node& v = it->second;
    if (k == "authors") {
      if (!v.IsSequence()) return InvalidArgument(where + ": expected a list of {name, affiliation, orcid}");
      json a = json::array();
      for (const auto& e : v) {
        json p = json::object();
        if (e.IsScalar()) {
          p["name"] = e.Scalar();
        } else if (e.IsMap()) {
          for (auto f = e.begin(); f != e.end(); ++f) {
            const std::string fk = f->first.as<std::string>();
            if (fk != "name" && fk != "given_names" && fk != "family_names" && fk != "affiliation" && fk != "orcid")
              return InvalidArgument(where + ": author key '" + fk +
                                     "' (expected name, given_names, family_names, affiliation, orcid)");
            p[fk] = f->second.as<std::string>();
          }
        } else {
          return InvalidArgument(where + ": expected an author name or map");
        }
        a.push_back(p);
      }
      if (a.empty()) return InvalidArgument(where + ": at least one author");
      r[k] = a;
    } else if (k == "keywords") {
      if (!v.IsSequence()) return InvalidArgument(where + ": expected a list of words");
      json a = json::array();
      for (const auto& e : v) a.push_back(e.as<std::string>());
      r[k] = a;
    } else {
      if (!v.IsScalar()) return InvalidArgument(where + ": expected text");
      r[k] = v.Scalar();
    }
  }
  return r;
}

std::string Base64(std::string_view in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8) | uint8_t(in[i + 2]);
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += t[(v >> 6) & 63];
    out += t[v & 63];
  }
  if (i + 1 == in.size()) {
    uint32_t v = uint8_t(in[i]) << 16;
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == in.size()) {
    uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8);
    out += t[v >> 18];
    out += t[(v >> 12) & 63];
    out += t[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

// Paths listed by an existing SHA256SUMS (relative); none when there is none.
std::set<std::string> ListedFiles(const fs::path& sums) {
  std::set<std::string> out;
  if (!fs::exists(sums)) return out;
  auto listed = ReadSha256Sums(sums);
  if (listed.ok())
    for (const auto& [rel, sha] : *listed) out.insert(rel);
  return out;
}

bool SafeRel(const std::string& rel) {
  if (rel.empty() || rel[0] == '/') return false;
  for (const auto& part : fs::path(rel))
    if (part == ".." || part == ".") return false;
  return true;
}

// Writes the entries into `to`, each only when its bytes differ; SHA256SUMS last.
Status Sync(const fs::path& to, std::vector<Entry> entries, PublishSummary* sum, const BeforeCatalogue& hook) {
  std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    if (a.catalogue != b.catalogue) return !a.catalogue;
    return false;
  });
  std::map<std::string, std::string> sha;  // rel -> sha256
  const std::set<std::string> previous = ListedFiles(to / "SHA256SUMS");
  auto put = [&](const Entry& e) -> Status {
    if (!SafeRel(e.rel)) return Internal("bad release path " + e.rel);
    if (sha.count(e.rel)) return Internal("release file listed twice: " + e.rel);
    std::string bytes;
    std::string digest;
    if (e.in_place) {
      CLOSECAP_ASSIGN_OR_RETURN(digest, Sha256File(to / e.rel));
      sha[e.rel] = digest;
      if (e.rendered) {
        ++sum->written;
        sum->written_files.push_back(e.rel);
      } else {
        ++sum->unchanged;
      }
      return Status::Ok();
    }
    if (!e.src.empty()) {
      CLOSECAP_ASSIGN_OR_RETURN(digest, Sha256File(e.src));
    } else {
      digest = Sha256Hex(e.data);
    }
    sha[e.rel] = digest;
    const fs::path dst = to / e.rel;
    std::error_code ec;
    if (fs::is_regular_file(dst, ec) && !fs::is_symlink(dst, ec)) {
      auto have = Sha256File(dst);
      if (have.ok() && *have == digest) {
        ++sum->unchanged;
        return Status::Ok();
      }
    }
    fs::create_directories(dst.parent_path(), ec);
    if (ec) return IoError(dst.parent_path().string() + ": cannot create folder: " + ec.message());
    if (!e.src.empty()) {
      CLOSECAP_ASSIGN_OR_RETURN(bytes, ReadFile(e.src));
      if (Sha256Hex(bytes) != digest) return IoError(e.src.string() + ": changed while publishing");
      CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dst, bytes));
    } else {
      CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(dst, e.data));
    }
    ++sum->written;
    sum->written_files.push_back(e.rel);
    return Status::Ok();
  };
  bool hooked = false;
  auto run_hook = [&]() -> Status {
    if (hooked || !hook) return Status::Ok();
    hooked = true;
    const std::set<std::string> written(sum->written_files.begin(), sum->written_files.end());
    CLOSECAP_ASSIGN_OR_RETURN(std::vector<Entry> extra, hook(written));
    for (const Entry& e : extra) CLOSECAP_RETURN_IF_ERROR(put(e));
    return Status::Ok();
  };
  for (const Entry& e : entries) {
    if (e.catalogue) CLOSECAP_RETURN_IF_ERROR(run_hook());
    CLOSECAP_RETURN_IF_ERROR(put(e));
  }
  CLOSECAP_RETURN_IF_ERROR(run_hook());
  // Files of the previous release that this one no longer has.
  for (const std::string& rel : previous) {
    if (sha.count(rel) || rel == "SHA256SUMS" || !SafeRel(rel)) continue;
    std::error_code ec;
    fs::path p = to / rel;
    if (fs::is_regular_file(p, ec) && fs::remove(p, ec)) {
      ++sum->removed;
      for (fs::path d = p.parent_path(); d != to && fs::is_empty(d, ec); d = d.parent_path()) fs::remove(d, ec);
    }
  }
  std::string sums;
  for (const auto& [rel, digest] : sha) sums += digest + "  " + rel + "\n";
  Entry s;
  s.rel = "SHA256SUMS";
  s.data = sums;
  CLOSECAP_RETURN_IF_ERROR(put(s));
  std::sort(sum->written_files.begin(), sum->written_files.end());
  FsyncDir(to);
  return Status::Ok();
}

}  // namespace

std::string PublishSummary::ToString() const {
  return "publish: " + std::to_string(takes) + " takes, " + std::to_string(objects) + " objects" +
         (missing_takes ? ", " + std::to_string(missing_takes) + " takes missing" : "") + "; files written " +
         std::to_string(written) + ", unchanged " + std::to_string(unchanged) + ", removed " +
         std::to_string(removed);
}

Result<PublishSummary> Publish(const DatabaseConfig& config, const PublishOptions& opt) {
  PublishSummary sum;
  const fs::path output = fs::absolute(opt.output.empty() ? DefaultOutput(config) : opt.output).lexically_normal();
  const fs::path db = output / "database";
  if (!fs::is_directory(db))
    return NotFound(db.string() + ": no database tree (run `closecap run " + config.file.string() + "` first)");
  const fs::path to = fs::absolute(opt.to).lexically_normal();
  {
    std::error_code ec;
    if (fs::exists(to, ec) && !fs::is_directory(to, ec)) return InvalidArgument(to.string() + ": not a folder");
    if (fs::is_directory(to, ec) && !fs::is_empty(to, ec) && !fs::exists(to / "SHA256SUMS"))
      return InvalidArgument(to.string() + ": not empty and holds no release (no SHA256SUMS); refusing to write there");
    for (const char* sub : {"database", "cache"}) {
      const std::string o = (output / sub).string() + "/";
      if ((to.string() + "/").compare(0, o.size(), o) == 0)
        return InvalidArgument(to.string() + ": the release must not be inside " + (output / sub).string());
    }
  }
  fs::path release_file = opt.release_file;
  if (release_file.empty()) {
    fs::path side = config.file.parent_path() / (config.file.stem().string() + ".release.yaml");
    if (fs::exists(side)) release_file = side;
  } else if (!fs::exists(release_file)) {
    return NotFound(release_file.string() + ": release metadata file not found");
  }
  CLOSECAP_ASSIGN_OR_RETURN(json release, LoadRelease(config, release_file));
  CLOSECAP_ASSIGN_OR_RETURN(SiteTemplates site, LoadSiteTemplates(opt.site_dir));
  CLOSECAP_ASSIGN_OR_RETURN(std::string three, BundleThreeViewer(opt.three_dir));
  auto three_license = ReadFile(opt.three_dir / "LICENSE");
  if (!three_license.ok()) return three_license.status();

  std::vector<Entry> entries;
  auto copy = [&](const std::string& rel, const fs::path& src) { entries.push_back(Entry{rel, src, "", false}); };
  auto gen = [&](const std::string& rel, std::string data, bool catalogue) {
    entries.push_back(Entry{rel, fs::path(), std::move(data), catalogue});
  };

  json catalogue_sessions = json::array();
  std::vector<TakeRow> rows;
  std::vector<std::string> preview_takes;  // "<session>/<take>", with previews
  json missing = json::array();
  for (const SessionConfig& s : config.sessions) {
    const fs::path sdir = db / s.id;
    json js = {{"id", s.id}, {"takes", json::array()}, {"objects", json::array()}, {"qa", json::array()}};
    // Session QA (field calibration, world alignment, ...).
    std::vector<std::string> session_qa;
    for (const std::string& stage : StageFolders(sdir, {"takes", "objects"})) {
      for (const std::string& f : kQaFiles) {
        if (!fs::exists(sdir / stage / f)) continue;
        const std::string rel = "sessions/" + s.id + "/qa/" + stage + "/" + f;
        copy(rel, sdir / stage / f);
        js["qa"].push_back(rel);
        session_qa.push_back(rel);
      }
    }
    // Objects: the Poisson mesh of each scan.
    std::map<std::string, std::string> object_mesh;
    for (const ObjectConfig& o : s.objects) {
      const fs::path mesh = sdir / "objects" / o.id / "poisson_mesh" / "mesh.ply";
      json jo = {{"id", o.id}, {"mesh", nullptr}};
      if (fs::exists(mesh)) {
        const std::string rel = "objects/" + s.id + "/" + o.id + "/mesh.ply";
        copy(rel, mesh);
        jo["mesh"] = rel;
        // The same mesh as glb (y-up, as the takes' scenes), for viewers that do not read PLY.
        auto ply = ReadPlyMesh(mesh);
        if (!ply.ok()) return ply.status().WithContext("session " + s.id + ", object " + o.id);
        if (ply->faces.empty()) {
          sum.warnings.push_back("session " + s.id + ", object " + o.id + ": mesh.ply has no triangles (no mesh.glb)");
        } else {
          auto glb = exporter::ObjectMeshGlb(*ply, o.id);
          if (!glb.ok()) return glb.status().WithContext("session " + s.id + ", object " + o.id);
          const std::string rel_glb = "objects/" + s.id + "/" + o.id + "/mesh.glb";
          gen(rel_glb, std::move(*glb), false);
          jo["mesh_glb"] = rel_glb;
        }
        object_mesh[o.id] = rel;
        ++sum.objects;
      } else {
        sum.warnings.push_back("session " + s.id + ", object " + o.id + ": no poisson_mesh/mesh.ply (not published)");
      }
      js["objects"].push_back(jo);
    }
    for (const TakeConfig& t : s.takes) {
      const std::string where = "session " + s.id + ", take " + t.id;
      const fs::path tdir = sdir / "takes" / t.id;
      const fs::path ex = tdir / "export";
      bool complete = true;
      for (const char* f : {"take.glb", "take.fbx", "motion.bvh", "report.json"})
        complete = complete && fs::exists(ex / f);
      complete = complete && fs::exists(tdir / "skeleton_ik" / "joints.csv");
      if (!complete) {
        ++sum.missing_takes;
        missing.push_back({{"session", s.id}, {"take", t.id}});
        if (!opt.allow_partial)
          return FailedPrecondition(where + ": no export (take.glb, take.fbx, motion.bvh, report.json) or no "
                                    "skeleton_ik/joints.csv in " + tdir.string() +
                                    " (did the take fail in `closecap run`? --allow-partial publishes the others)");
        sum.warnings.push_back(where + ": not exported, not published");
        continue;
      }
      const std::string base = "takes/" + s.id + "/" + t.id + "/";
      json files = json::object();
      auto take_copy = [&](const std::string& name, const fs::path& src) {
        copy(base + name, src);
        files[name] = fs::file_size(src);
      };
      take_copy("take.glb", ex / "take.glb");
      take_copy("take.fbx", ex / "take.fbx");
      take_copy("motion.bvh", ex / "motion.bvh");
      take_copy("joints.csv", tdir / "skeleton_ik" / "joints.csv");
      if (fs::exists(tdir / "object_motion" / "objects.csv")) take_copy("objects.csv", tdir / "object_motion" / "objects.csv");
      // QA files of every take-scope stage, and their figures.
      const std::vector<std::string> stages = StageFolders(tdir);
      json qa = json::object();
      std::vector<std::string> qa_images;
      for (const std::string& stage : stages) {
        for (const std::string& f : kQaFiles) {
          if (!fs::exists(tdir / stage / f)) continue;
          const std::string name = "qa/" + stage + "/" + f;
          take_copy(name, tdir / stage / f);
          if (f == "qa.svg" || f == "qa.png") qa_images.push_back(name);
          if (f == "qa.json" || (f == "report.json" && stage == "export")) {
            auto j = ReadJson(tdir / stage / f);
            if (!j.ok()) return j.status().WithContext(where);
            json fig = QaFigures(*j);
            if (!fig.empty()) qa[stage] = fig;
          }
        }
      }
      std::vector<fs::path> stage_dirs;
      for (const std::string& stage : stages) stage_dirs.push_back(tdir / stage);
      auto nodes = Provenance(output, stage_dirs);
      if (!nodes.ok()) return nodes.status().WithContext(where);
      json jnodes = json::array();
      json warnings = json::array();
      std::set<std::array<std::string, 3>> raw_inputs;
      std::string config_path;
      for (const NodeInfo& n : *nodes) {
        jnodes.push_back({{"node", n.id}, {"stage", n.stage}, {"scope", n.scope}, {"key", n.key},
                          {"tool_version", n.tool_version}});
        for (const auto& w : n.warnings) warnings.push_back({{"node", n.id}, {"message", w}});
        raw_inputs.insert(n.raw.begin(), n.raw.end());
        if (config_path.empty()) config_path = n.config;
      }
      json jraw = json::array();
      for (const auto& ri : raw_inputs) jraw.push_back({{"session", ri[0]}, {"file", ri[1]}, {"sha256", ri[2]}});
      CLOSECAP_ASSIGN_OR_RETURN(json report, ReadJson(ex / "report.json"));
      const int frames = report.value("tracker_frames", 0);
      const double rate = report.value("tracker_rate_hz", 0.0);
      const double duration = frames > 1 && rate > 0 ? (frames - 1) / rate : 0.0;
      const std::string status = warnings.empty() ? "ok" : "warnings";
      json objects = json::array();
      for (const auto& o : t.objects) objects.push_back(o);
      json take = {{"session", s.id},
                   {"take", t.id},
                   {"recording", t.recording},
                   {"objects", objects},
                   {"frames", frames},
                   {"rate_hz", rate},
                   {"keys", report.value("keys", 0)},
                   {"duration_s", std::round(duration * 1e6) / 1e6},
                   {"joints", report.value("joints", 0)},
                   {"qa_status", status},
                   {"qa", qa},
                   {"qa_images", qa_images},
                   {"session_qa", session_qa},
                   {"warnings", warnings},
                   {"nodes", jnodes},
                   {"raw_inputs", jraw},
                   {"config", config_path},
                   {"files", files}};
      json object_meshes = json::object();
      for (const auto& o : t.objects)
        if (object_mesh.count(o)) object_meshes[o] = object_mesh[o];
      take["object_meshes"] = object_meshes;
      if (opt.previews) {
        const PreviewTools& pt = opt.preview_tools;
        take["previews"] = {{"thumbnail", "thumbnail.png"}, {"video", "preview.mp4"}, {"width", pt.width},
                            {"height", pt.height}, {"fps", pt.fps}, {"thumbnail_time_s", take["duration_s"].get<double>() / 2}};
        preview_takes.push_back(s.id + "/" + t.id);
      }
      const std::string take_text = take.dump(2) + "\n";
      gen(base + "take.json", take_text, false);
      // The glb as base64 for a classic <script>: Chromium refuses fetch() of file:// URLs.
      {
        CLOSECAP_ASSIGN_OR_RETURN(std::string glb, ReadFile(ex / "take.glb"));
        gen(base + "take.glb.js", "window.CLOSECAP_GLB_BASE64 = \"" + Base64(glb) + "\";\n", false);
      }
      CLOSECAP_ASSIGN_OR_RETURN(std::string page, RenderTakePage(site, release, take));
      gen(base + "take.html", page, false);

      TakeRow row;
      row.take = take;
      row.page = base + "take.html";
      rows.push_back(row);
      json entry = {{"session", s.id},     {"take", t.id},          {"objects", objects},
                    {"frames", frames},     {"rate_hz", rate},       {"duration_s", take["duration_s"]},
                    {"qa_status", status},  {"warnings", warnings.size()},
                    {"page", base + "take.html"}, {"take_json", base + "take.json"},
                    {"downloads", json::object()}};
      for (auto it = files.begin(); it != files.end(); ++it)
        if (it.key().rfind("qa/", 0) != 0) entry["downloads"][it.key()] = base + it.key();
      if (opt.previews) {
        entry["thumbnail"] = base + "thumbnail.png";
        entry["preview"] = base + "preview.mp4";
      }
      js["takes"].push_back(entry);
      ++sum.takes;
    }
    catalogue_sessions.push_back(js);
  }

  json catalogue = {{"closecap_release", 1},
                    {"database", config.name},
                    {"release", release},
                    {"sessions", catalogue_sessions},
                    {"missing_takes", missing},
                    {"conventions",
                     {{"take.glb", "glTF 2.0, y-up, metres"},
                      {"take.fbx", "binary FBX 7.4, y-up, centimetres"},
                      {"motion.bvh", "y-up, metres"},
                      {"joints.csv", "skeleton_ik joint angles and root pose per tracker frame, z-up world, metres"},
                      {"objects.csv", "object poses per tracker frame, z-up world, metres"}}}};
  gen("database.json", catalogue.dump(2) + "\n", true);
  CLOSECAP_ASSIGN_OR_RETURN(std::string index, RenderIndexPage(site, release, catalogue, rows));
  gen("index.html", index, true);
  gen("README", RenderReadme(release, catalogue), true);
  gen("LICENSE", RenderLicense(release), true);
  gen("CITATION.cff", RenderCitation(release), true);
  for (const auto& [name, text] : site.assets) gen("site/" + name, text, false);
  gen("vendor/three/three.bundle.js", three, false);
  gen("vendor/three/LICENSE", *three_license, false);

  {
    std::error_code ec;
    fs::create_directories(to, ec);
    if (ec) return IoError(to.string() + ": cannot create: " + ec.message());
  }
  // Previews: rendered from the pages just written, for the takes whose inputs changed or that have none yet.
  BeforeCatalogue previews;
  if (opt.previews) {
    previews = [&](const std::set<std::string>& written) -> Result<std::vector<Entry>> {
      std::error_code ec;
      const bool viewer_changed = written.count("site/take.js") || written.count("vendor/three/three.bundle.js");
      const auto script_time = fs::last_write_time(opt.preview_tools.script, ec);
      const bool script_known = !ec;
      std::vector<std::string> render;
      std::set<std::string> rendering;
      for (const std::string& id : preview_takes) {
        const std::string base = "takes/" + id + "/";
        bool need = viewer_changed;
        for (const char* f : {"take.html", "take.glb.js", "take.json"}) need = need || written.count(base + f);
        for (const char* f : {"thumbnail.png", "preview.mp4"}) {
          const fs::path p = to / (base + f);
          if (!fs::is_regular_file(p, ec)) need = true;
          else if (script_known && fs::last_write_time(p, ec) < script_time) need = true;
        }
        if (need) {
          render.push_back(id);
          rendering.insert(id);
        }
      }
      CLOSECAP_RETURN_IF_ERROR(RenderPreviews(opt.preview_tools, to, render));
      std::vector<Entry> out;
      for (const std::string& id : preview_takes)
        for (const char* f : {"thumbnail.png", "preview.mp4"}) {
          Entry e;
          e.rel = "takes/" + id + "/" + f;
          e.in_place = true;
          e.rendered = rendering.count(id) > 0;
          if (!fs::is_regular_file(to / e.rel, ec)) return Internal(e.rel + ": not written by the preview renderer");
          out.push_back(e);
        }
      return out;
    };
  }
  CLOSECAP_RETURN_IF_ERROR(Sync(to, std::move(entries), &sum, previews));
  return sum;
}

}  // namespace closecap::publish
