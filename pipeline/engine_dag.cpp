#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <queue>
#include <set>

#include "pipeline/engine.h"
#include "pipeline/engine_internal.h"
#include "pipeline/hash.h"

namespace closecap {

namespace fs = std::filesystem;

namespace internal {

namespace {
nlohmann::json FileRef(const fs::path& p) {
  if (p.empty()) return nullptr;
  auto sha = Sha256File(p);
  return {{"file", p.filename().string()}, {"sha256", sha.ok() ? *sha : "missing"}};
}
nlohmann::json ObjectJson(const ObjectConfig& o) {
  return {{"id", o.id}, {"scan", o.scan}, {"station", o.station},
          {"mesh", o.mesh.empty() ? nlohmann::json(nullptr) : FileRef(o.mesh)}};
}
// The custom ArUco dictionary a marker layout names (`dictionary_file`, relative
// to the layout; docs/world_frame.md), or an empty path. Every stage that reads
// the layout reads this file too, so it must be in their keys.
fs::path LayoutDictionary(const fs::path& layout) {
  if (layout.empty()) return {};
  try {
    YAML::Node root = YAML::LoadFile(layout.string());
    if (!root.IsMap() || !root["dictionary_file"] || !root["dictionary_file"].IsScalar()) return {};
    fs::path f = root["dictionary_file"].Scalar();
    return f.is_relative() ? layout.parent_path() / f : f;
  } catch (const YAML::Exception&) {
    return {};  // the layout's own hash is in the key; the stage reports the error
  }
}
nlohmann::json SessionBaseJson(const SessionConfig& s) {
  nlohmann::json rig = nlohmann::json::object();
  for (const auto& [st, role] : s.rig) rig[std::to_string(st)] = role;
  nlohmann::json j = {{"id", s.id}, {"rig", rig}, {"marker_set", FileRef(s.marker_set)},
                      {"skeleton", FileRef(s.skeleton)}, {"marker_layout", FileRef(s.marker_layout)}};
  // Only when present, so the keys of sessions whose layout names no file do not change.
  if (fs::path dict = LayoutDictionary(s.marker_layout); !dict.empty()) j["marker_layout_dictionary"] = FileRef(dict);
  return j;
}
}  // namespace

nlohmann::json ScopeConfigJson(const DatabaseConfig& db, const ScopeRef& scope) {
  if (scope.scope == Scope::kDatabase) return {{"database", db.name}};
  const SessionConfig* s = db.FindSession(scope.session);
  if (!s) return nullptr;
  nlohmann::json j = SessionBaseJson(*s);
  if (scope.scope == Scope::kSession) {
    if (s->field_calibration) {
      const auto& f = *s->field_calibration;
      nlohmann::json pos = nlohmann::json::array();
      for (const auto& p : f.positions) {
        nlohmann::json e = {{"recording", p.recording}, {"cell", {p.row, p.col}}, {"yaw_deg", p.yaw_deg}};
        if (p.base_m) e["base_m"] = *p.base_m;
        pos.push_back(e);
      }
      j["field_calibration"] = {{"pole_stations", f.pole_stations}, {"pole_spacing_m", f.pole_spacing_m},
                                {"pole_direction", f.pole_direction}, {"pole_sensor_rotation", f.pole_sensor_rotation},
                                {"grid_spacing_m", f.grid_spacing_m},
                                {"positions", pos}, {"model", f.model}};
      // Only when present, so the keys of transmitter-frame surveys do not change.
      if (f.transmitter) {
        const auto& t = *f.transmitter;
        j["field_calibration"]["floor_survey"] = {
            {"transmitter", {{"position_m", t.position_m}, {"rotation_zyx_deg", t.rotation_zyx_deg},
                             {"position_sigma_m", t.position_sigma_m}, {"rotation_sigma_deg", t.rotation_sigma_deg}}},
            {"grid", {{"origin_m", f.grid.origin_m}, {"spacing_m", f.grid.spacing_m},
                      {"base_height_m", f.grid.base_height_m}, {"placement_sigma_m", f.grid.placement_sigma_m}}},
            {"yaw_free", f.yaw_free}, {"yaw_keyed_sigma_deg", f.yaw_keyed_sigma_deg},
            {"mount_sigma_deg", f.mount_sigma_deg}, {"pole_sensor_rotation_world", f.pole_sensor_rotation_world}};
      }
    }
    if (s->landmarks) {
      nlohmann::json st = nlohmann::json::object();
      for (const auto& [k, v] : s->landmarks->stations) st[std::to_string(k)] = v;
      j["landmarks"] = {{"recording", s->landmarks->recording}, {"stations", st}};
      // Only when set, so the keys of sessions without them do not change.
      const auto& off = s->landmarks->sensor_offset_m;
      if (off[0] != 0 || off[1] != 0 || off[2] != 0) j["landmarks"]["sensor_offset_m"] = off;
      if (!s->landmarks->orientation_known) j["landmarks"]["orientation"] = "unknown";
    }
    j["world_scan"] = s->world_scan;
    nlohmann::json objs = nlohmann::json::array();
    for (const auto& o : s->objects) objs.push_back(ObjectJson(o));
    j["objects"] = objs;
  } else if (scope.scope == Scope::kObject) {
    if (const ObjectConfig* o = s->FindObject(scope.object)) j["object"] = ObjectJson(*o);
  } else if (scope.scope == Scope::kTake) {
    if (const TakeConfig* t = s->FindTake(scope.take)) {
      nlohmann::json mp = nlohmann::json::object();
      for (const auto& [oid, m] : t->manual_pose) mp[oid] = m;
      nlohmann::json objs = nlohmann::json::array();
      for (const auto& oid : t->objects)
        if (const ObjectConfig* o = s->FindObject(oid)) objs.push_back(ObjectJson(*o));
      j["take"] = {{"id", t->id}, {"recording", t->recording}, {"objects", objs}, {"manual_pose", mp}};
    }
  }
  return j;
}

}  // namespace internal

StageContext Dag::Context(const Node& n) const {
  StageContext ctx;
  ctx.scope = n.scope;
  ctx.database = config;
  if (n.scope.scope != Scope::kDatabase) ctx.session = config->FindSession(n.scope.session);
  if (ctx.session && n.scope.scope == Scope::kObject) ctx.object = ctx.session->FindObject(n.scope.object);
  if (ctx.session && n.scope.scope == Scope::kTake) ctx.take = ctx.session->FindTake(n.scope.take);
  ctx.options = n.options;
  return ctx;
}

namespace {

std::vector<ScopeRef> Instances(const DatabaseConfig& db, Scope scope) {
  std::vector<ScopeRef> out;
  if (scope == Scope::kDatabase) {
    out.push_back(ScopeRef{Scope::kDatabase, "", "", ""});
    return out;
  }
  for (const auto& s : db.sessions) {
    if (scope == Scope::kSession) out.push_back(ScopeRef{Scope::kSession, s.id, "", ""});
    if (scope == Scope::kObject)
      for (const auto& o : s.objects) out.push_back(ScopeRef{Scope::kObject, s.id, o.id, ""});
    if (scope == Scope::kTake)
      for (const auto& t : s.takes) out.push_back(ScopeRef{Scope::kTake, s.id, "", t.id});
  }
  return out;
}

fs::path DbRel(const ScopeRef& s, const std::string& stage) {
  switch (s.scope) {
    case Scope::kDatabase: return fs::path("_database") / stage;
    case Scope::kSession: return fs::path(s.session) / stage;
    case Scope::kObject: return fs::path(s.session) / "objects" / s.object / stage;
    case Scope::kTake: return fs::path(s.session) / "takes" / s.take / stage;
  }
  return {};
}

// Stage overrides given at one level: {stage: {...}}; unknown stage names are errors.
Status ApplyOverrides(nlohmann::json* opts, const nlohmann::json& level, const std::string& stage,
                      const std::set<std::string>& known, const std::string& where) {
  for (auto it = level.begin(); it != level.end(); ++it) {
    if (!known.count(it.key()))
      return InvalidArgument(where + "." + it.key() + ": unknown stage '" + it.key() + "' in options");
  }
  if (level.contains(stage)) CLOSECAP_RETURN_IF_ERROR(MergeOptions(opts, level[stage], where + "." + stage));
  return Status::Ok();
}

std::string Where(const Location& l, const std::string& suffix) {
  Location x = l;
  x.key_path += suffix;
  return x.ToString();
}

}  // namespace

Result<Dag> BuildDag(const DatabaseConfig& db, const StageRegistry& registry) {
  Dag dag;
  dag.config = &db;
  std::vector<const Stage*> stages;
  std::set<std::string> in_pipeline;
  std::set<std::string> known;
  for (const Stage* s : registry.All()) known.insert(s->Name());
  std::string cfg = db.file.string();
  if (db.pipeline.empty()) {
    stages = registry.All();
  } else {
    for (size_t i = 0; i < db.pipeline.size(); ++i) {
      const Stage* s = registry.Find(db.pipeline[i]);
      if (!s) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
        return InvalidArgument(cfg + ": pipeline[" + std::to_string(i) + "]: unknown stage '" + db.pipeline[i] +
                               "' (known: " + list + ")");
      }
      if (in_pipeline.count(s->Name()))
        return InvalidArgument(cfg + ": pipeline[" + std::to_string(i) + "]: stage listed twice");
      stages.push_back(s);
    }
  }
  for (const Stage* s : stages) in_pipeline.insert(s->Name());

  // Stage defaults: built-in, then configs/stages/<name>.yaml.
  std::map<std::string, nlohmann::json> defaults;
  for (const Stage* s : stages) {
    nlohmann::json d = s->DefaultOptions();
    fs::path f = db.stage_defaults_dir / (s->Name() + ".yaml");
    if (fs::exists(f)) {
      try {
        YAML::Node y = YAML::LoadFile(f.string());
        if (!y.IsNull()) CLOSECAP_RETURN_IF_ERROR(MergeOptions(&d, YamlToJson(&y), f.string() + ": " + s->Name()));
      } catch (const YAML::Exception& e) {
        return InvalidArgument(f.string() + ": cannot parse: " + e.what());
      }
    }
    defaults[s->Name()] = d;
  }

  // Nodes.
  for (const Stage* s : stages) {
    for (const ScopeRef& sc : Instances(db, s->GetScope())) {
      Node n;
      n.stage = s;
      n.scope = sc;
      n.id = s->Name() + "@" + sc.Id();
      n.db_rel = DbRel(sc, s->Name());
      n.options = defaults[s->Name()];
      CLOSECAP_RETURN_IF_ERROR(ApplyOverrides(&n.options, db.options, s->Name(), known, cfg + ": options"));
      const SessionConfig* ses = sc.scope == Scope::kDatabase ? nullptr : db.FindSession(sc.session);
      if (ses) CLOSECAP_RETURN_IF_ERROR(ApplyOverrides(&n.options, ses->options, s->Name(), known, Where(ses->where, ".options")));
      if (ses && sc.scope == Scope::kObject) {
        const ObjectConfig* o = ses->FindObject(sc.object);
        CLOSECAP_RETURN_IF_ERROR(ApplyOverrides(&n.options, o->options, s->Name(), known, Where(o->where, ".options")));
      }
      if (ses && sc.scope == Scope::kTake) {
        const TakeConfig* t = ses->FindTake(sc.take);
        CLOSECAP_RETURN_IF_ERROR(ApplyOverrides(&n.options, t->options, s->Name(), known, Where(t->where, ".options")));
      }
      Status st = s->CheckOptions(n.options);
      if (!st.ok()) return InvalidArgument(cfg + ": " + n.id + ": invalid options: " + st.message());
      n.index = static_cast<int>(dag.nodes.size());
      StageContext ctx = dag.Context(n);
      if (!s->AppliesTo(ctx)) continue;
      auto raw = s->RawInputs(ctx);
      if (raw.ok()) n.raw_inputs = *raw;
      else n.raw_inputs_error = raw.status().message();
      // Raw files are read from (and hashed in) the session folder only.
      for (const auto& rel : n.raw_inputs)
        if (!internal::IsPlainRelative(rel) && n.raw_inputs_error.empty())
          n.raw_inputs_error = "raw input '" + rel + "' is not a path inside the session folder";
      n.config_inputs = internal::ScopeConfigJson(db, sc);
      dag.by_id[n.id] = n.index;
      dag.nodes.push_back(std::move(n));
    }
  }

  // Edges.
  std::map<std::string, std::vector<int>> nodes_of_stage;
  for (const Node& n : dag.nodes) nodes_of_stage[n.stage->Name()].push_back(n.index);
  for (Node& n : dag.nodes) {
    for (const InputDecl& in : n.stage->Inputs()) {
      const Stage* prod = registry.Find(in.stage);
      if (!prod || !in_pipeline.count(in.stage)) {
        if (in.optional) continue;
        return InvalidArgument(cfg + ": stage '" + n.stage->Name() + "' reads " + in.stage + "/" + in.artifact +
                               " but stage '" + in.stage + "' is not in the pipeline");
      }
      auto outs = prod->Outputs();
      if (std::find(outs.begin(), outs.end(), in.artifact) == outs.end())
        return InvalidArgument(cfg + ": stage '" + n.stage->Name() + "' reads " + in.stage + "/" + in.artifact +
                               " but '" + in.stage + "' does not declare that output");
      std::vector<int> producers;
      for (int pi : nodes_of_stage[in.stage]) {
        const ScopeRef& ps = dag.nodes[pi].scope;
        bool match = false;
        switch (in.relation) {
          case Relation::kSame:
            match = ps.scope == n.scope.scope && ps.Id() == n.scope.Id();
            break;
          case Relation::kSession:
            match = ps.scope == Scope::kSession && ps.session == n.scope.session;
            break;
          case Relation::kObjectsOfTake:
            if (ps.scope == Scope::kObject && ps.session == n.scope.session && n.scope.scope == Scope::kTake) {
              const TakeConfig* t = db.FindSession(n.scope.session)->FindTake(n.scope.take);
              match = std::find(t->objects.begin(), t->objects.end(), ps.object) != t->objects.end();
            }
            break;
          case Relation::kAllInSession:
            match = ps.session == n.scope.session;
            break;
          case Relation::kAll:
            match = true;
            break;
          case Relation::kPreviousTake:
            break;  // resolved below: it picks one node, not a set
        }
        if (match) producers.push_back(pi);
      }
      if (in.relation == Relation::kPreviousTake && n.scope.scope == Scope::kTake) {
        const SessionConfig* sess = db.FindSession(n.scope.session);
        std::map<std::string, int> take_node;
        for (int pi : nodes_of_stage[in.stage]) {
          const ScopeRef& ps = dag.nodes[pi].scope;
          if (ps.scope == Scope::kTake && ps.session == n.scope.session) take_node[ps.take] = pi;
        }
        int self = -1;
        for (size_t k = 0; k < sess->takes.size(); ++k)
          if (sess->takes[k].id == n.scope.take) self = static_cast<int>(k);
        for (int k = self - 1; k >= 0; --k) {
          auto it = take_node.find(sess->takes[static_cast<size_t>(k)].id);
          if (it != take_node.end()) {
            producers.push_back(it->second);
            break;
          }
        }
      }
      bool needs_one = in.relation == Relation::kSame || in.relation == Relation::kSession;
      if (needs_one && producers.empty() && !in.optional)
        return InvalidArgument(cfg + ": " + n.id + " reads " + in.stage + "/" + in.artifact + " but there is no " +
                               in.stage + " node for " + (in.relation == Relation::kSame ? n.scope.Id() : n.scope.session) +
                               " (unsatisfiable input)");
      for (int pi : producers) {
        n.stage_inputs.push_back({in.stage + "/" + in.artifact, pi, in.artifact});
        n.deps.push_back(pi);
      }
    }
    std::sort(n.deps.begin(), n.deps.end());
    n.deps.erase(std::unique(n.deps.begin(), n.deps.end()), n.deps.end());
    if (std::find(n.deps.begin(), n.deps.end(), n.index) != n.deps.end())
      return InvalidArgument(cfg + ": cycle: " + n.id + " reads its own output");
  }
  for (Node& n : dag.nodes)
    for (int d : n.deps) dag.nodes[d].dependents.push_back(n.index);

  // Topological order (Kahn, lowest index first so the order is stable).
  std::vector<int> indeg(dag.nodes.size());
  std::priority_queue<int, std::vector<int>, std::greater<int>> ready;
  for (const Node& n : dag.nodes) {
    indeg[n.index] = static_cast<int>(n.deps.size());
    if (indeg[n.index] == 0) ready.push(n.index);
  }
  while (!ready.empty()) {
    int i = ready.top();
    ready.pop();
    dag.topo_order.push_back(i);
    for (int d : dag.nodes[i].dependents)
      if (--indeg[d] == 0) ready.push(d);
  }
  if (dag.topo_order.size() != dag.nodes.size()) {
    std::set<std::string> cyc;
    for (const Node& n : dag.nodes)
      if (indeg[n.index] > 0) cyc.insert(n.stage->Name());
    std::string list;
    for (const auto& c : cyc) list += (list.empty() ? "" : ", ") + c;
    return InvalidArgument(cfg + ": cycle between stages: " + list);
  }
  return dag;
}

}  // namespace closecap
