#include "pipeline/config.h"

#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <set>
#include <sstream>

namespace closecap {

namespace fs = std::filesystem;

std::string Location::ToString() const {
  std::ostringstream s;
  s << file;
  if (line > 0) s << ":" << line << ":" << column;
  if (!key_path.empty()) s << ": " << key_path;
  return s.str();
}

const ObjectConfig* SessionConfig::FindObject(const std::string& oid) const {
  for (const auto& o : objects)
    if (o.id == oid) return &o;
  return nullptr;
}
const TakeConfig* SessionConfig::FindTake(const std::string& tid) const {
  for (const auto& t : takes)
    if (t.id == tid) return &t;
  return nullptr;
}
const SessionConfig* DatabaseConfig::FindSession(const std::string& sid) const {
  for (const auto& s : sessions)
    if (s.id == sid) return &s;
  return nullptr;
}

Result<int64_t> ParseInteger(std::string_view text, int64_t lo, int64_t hi) {
  const std::string t(text);
  const std::string range = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  std::string_view digits = text;
  if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);
  int64_t v = 0;
  auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v, 10);
  bool whole = !digits.empty() && end == digits.data() + digits.size();
  if (whole && ec == std::errc()) {
    if (v < lo || v > hi) return InvalidArgument(t + " is out of range: expected " + range);
    return v;
  }
  if (whole && ec == std::errc::result_out_of_range) return InvalidArgument(t + " is out of range: expected " + range);
  char* dend = nullptr;
  double d = t.empty() ? 0.0 : std::strtod(t.c_str(), &dend);
  if (t.empty() || *dend != '\0' || !std::isfinite(d) || std::floor(d) != d)
    return InvalidArgument("expected " + range + ", got '" + t + "'");
  // Compared as doubles: lo and hi are exact in a double for every range used here.
  if (d < static_cast<double>(lo) || d > static_cast<double>(hi))
    return InvalidArgument(t + " is out of range: expected " + range);
  return static_cast<int64_t>(d);
}

Status CheckRecordingLabel(std::string_view label) {
  if (label.empty()) return InvalidArgument("empty recording label");
  if (label.size() > 100) return InvalidArgument("recording label too long: " + std::string(label));
  for (char c : label) {
    bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
              c == '-' || c == '.';
    if (!ok)
      return InvalidArgument("recording label '" + std::string(label) +
                             "' may only use letters, digits, '_', '-' and '.'");
  }
  if (label[0] == '.') return InvalidArgument("recording label '" + std::string(label) + "' starts with '.'");
  return Status::Ok();
}

namespace {

// Reads YAML with a key path, collecting errors that name file:line:col and key.
class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  Location Where(const YAML::Node& n, const std::string& path) const {
    Location l;
    l.file = file_;
    l.key_path = path;
    if (n.IsDefined()) {
      auto m = n.Mark();
      if (m.line >= 0) {
        l.line = m.line + 1;
        l.column = m.column + 1;
      }
    }
    return l;
  }

  void Error(const YAML::Node& n, const std::string& path, const std::string& msg) {
    errors_.push_back(Where(n, path).ToString() + ": " + msg);
  }

  bool Map(const YAML::Node& n, const std::string& path, const std::set<std::string>& allowed) {
    if (!n.IsMap()) {
      Error(n, path, "expected a map");
      return false;
    }
    for (auto it = n.begin(); it != n.end(); ++it) {
      std::string k = it->first.as<std::string>();
      if (!allowed.count(k)) {
        std::string list;
        for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
        Error(it->first, Join(path, k), "unknown key '" + k + "' (expected one of: " + list + ")");
      }
    }
    return true;
  }

  static std::string Join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
  }

  std::string Str(const YAML::Node& parent, const std::string& key, const std::string& path,
                  bool required, const std::string& def = "") {
    YAML::Node n = parent[key];
    if (!n.IsDefined() || n.IsNull()) {
      if (required) Error(parent, Join(path, key), "missing required key '" + key + "'");
      return def;
    }
    if (!n.IsScalar()) {
      Error(n, Join(path, key), "expected a string");
      return def;
    }
    return n.Scalar();
  }

  // A recording label (see CheckRecordingLabel): it becomes a path inside the
  // session. Remembered for the check against the session's recordings.
  std::string Label(const YAML::Node& parent, const std::string& key, const std::string& path, bool required,
                    const std::string& def = "") {
    std::string s = Str(parent, key, path, required, def);
    if (s.empty()) return s;
    const YAML::Node at = parent[key].IsDefined() ? parent[key] : parent;
    if (Status st = CheckRecordingLabel(s); !st.ok()) Error(at, Join(path, key), st.message());
    else labels_.push_back({at, Join(path, key), s});
    return s;
  }

  // Every label read since the last call must be a recording listed in
  // <session>/session.yaml, when the session folder has one (the recorder writes
  // it; hand-made test sessions may not).
  void CheckLabelsAreRecordings(const fs::path& session_dir, const std::string& session_id) {
    std::vector<LabelUse> used;
    used.swap(labels_);
    const fs::path yaml = session_dir / "session.yaml";
    std::error_code ec;
    if (session_dir.empty() || !fs::is_regular_file(yaml, ec)) return;
    std::set<std::string> recordings;
    try {
      YAML::Node root = YAML::LoadFile(yaml.string());
      if (YAML::Node recs = root["recordings"]; recs.IsSequence())
        for (const auto& r : recs)
          if (r.IsMap() && r["label"].IsScalar()) recordings.insert(r["label"].Scalar());
    } catch (const YAML::Exception& e) {
      errors_.push_back(yaml.string() + ": cannot read the session's recordings: " + e.what());
      return;
    }
    for (const auto& u : used)
      if (!recordings.count(u.label))
        Error(u.node, u.path, "'" + u.label + "' is not a recording of session " + session_id + " (" + yaml.string() + ")");
  }

  template <typename T>
  bool As(const YAML::Node& n, const std::string& path, const char* what, T* out) {
    if (!n.IsScalar()) {
      Error(n, path, std::string("expected ") + what);
      return false;
    }
    try {
      *out = n.as<T>();
      return true;
    } catch (const YAML::Exception&) {
      Error(n, path, std::string("expected ") + what + ", got '" + n.Scalar() + "'");
      return false;
    }
  }

  // An integer scalar in [lo, hi] (ParseInteger()); errors name the key and the range.
  bool IntValue(const YAML::Node& n, const std::string& path, int64_t lo, int64_t hi, int* out) {
    if (!n.IsScalar()) {
      Error(n, path, "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
      return false;
    }
    auto v = ParseInteger(n.Scalar(), lo, hi);
    if (!v.ok()) {
      Error(n, path, v.status().message());
      return false;
    }
    *out = static_cast<int>(*v);
    return true;
  }

  int Int(const YAML::Node& parent, const std::string& key, const std::string& path, bool required,
          int def = 0, int64_t lo = INT_MIN, int64_t hi = INT_MAX) {
    YAML::Node n = parent[key];
    if (!n.IsDefined() || n.IsNull()) {
      if (required) Error(parent, Join(path, key), "missing required key '" + key + "'");
      return def;
    }
    int v = def;
    IntValue(n, Join(path, key), lo, hi, &v);
    return v;
  }

  double Double(const YAML::Node& parent, const std::string& key, const std::string& path,
                bool required, double def = 0.0) {
    YAML::Node n = parent[key];
    if (!n.IsDefined() || n.IsNull()) {
      if (required) Error(parent, Join(path, key), "missing required key '" + key + "'");
      return def;
    }
    double v = def;
    As(n, Join(path, key), "a number", &v);
    return v;
  }

  template <size_t N>
  bool Doubles(const YAML::Node& n, const std::string& path, std::array<double, N>* out) {
    if (!n.IsSequence() || n.size() != N) {
      Error(n, path, "expected a list of " + std::to_string(N) + " numbers");
      return false;
    }
    bool ok = true;
    for (size_t i = 0; i < N; ++i) ok &= As(n[i], path + "[" + std::to_string(i) + "]", "a number", &(*out)[i]);
    return ok;
  }

  fs::path File(const YAML::Node& parent, const std::string& key, const std::string& path,
                const fs::path& base, bool must_exist, bool required = false) {
    std::string s = Str(parent, key, path, required);
    if (s.empty()) return {};
    fs::path p = fs::path(s).is_absolute() ? fs::path(s) : base / s;
    p = p.lexically_normal();
    if (must_exist && !fs::exists(p)) Error(parent[key], Join(path, key), "file not found: " + p.string());
    return p;
  }

  const std::vector<std::string>& errors() const { return errors_; }
  const std::string& file() const { return file_; }

 private:
  struct LabelUse {
    YAML::Node node;
    std::string path, label;
  };
  std::string file_;
  std::vector<std::string> errors_;
  std::vector<LabelUse> labels_;
};

// Stage overrides: a map stage -> map of options. Options are checked against
// the stages later; here only the shape.
nlohmann::json ReadOptions(Reader* r, const YAML::Node& n, const std::string& path) {
  if (!n.IsDefined() || n.IsNull()) return nlohmann::json::object();
  if (!n.IsMap()) {
    r->Error(n, path, "expected a map of stage name -> options");
    return nlohmann::json::object();
  }
  for (auto it = n.begin(); it != n.end(); ++it) {
    if (!it->second.IsMap())
      r->Error(it->second, Reader::Join(path, it->first.as<std::string>()), "expected a map of options");
  }
  return YamlToJson(&n);
}

bool ValidId(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) return false;
  return s != "." && s != "..";
}

std::map<int, std::string> ReadStationMap(Reader* r, const YAML::Node& n, const std::string& path) {
  std::map<int, std::string> out;
  if (!n.IsMap()) {
    r->Error(n, path, "expected a map of station number -> name");
    return out;
  }
  for (auto it = n.begin(); it != n.end(); ++it) {
    int st = 0;
    std::string key = it->first.as<std::string>();
    if (!r->IntValue(it->first, Reader::Join(path, key), 1, 16, &st)) continue;
    if (!it->second.IsScalar()) {
      r->Error(it->second, Reader::Join(path, key), "expected a name");
      continue;
    }
    out[st] = it->second.Scalar();
  }
  return out;
}

void ReadSession(Reader* r, const YAML::Node& n, const std::string& path, const fs::path& base,
                 SessionConfig* s) {
  if (!r->Map(n, path, {"id", "path", "rig", "marker_set", "skeleton", "marker_layout", "field_calibration",
                        "landmarks", "world_scan", "objects", "takes", "options"}))
    return;
  s->where = r->Where(n, path);
  s->id = r->Str(n, "id", path, true);
  if (!s->id.empty() && !ValidId(s->id))
    r->Error(n["id"], path + ".id", "session id may use letters, digits, '_', '-', '.' only");
  s->path = r->File(n, "path", path, base, true, true);
  if (!s->path.empty() && fs::exists(s->path) && !fs::is_directory(s->path))
    r->Error(n["path"], path + ".path", "not a folder: " + s->path.string());

  YAML::Node rig = n["rig"];
  if (rig.IsDefined() && !rig.IsNull()) {
    if (rig.IsScalar()) {
      s->rig_file = r->File(n, "rig", path, base, true);
      if (!s->rig_file.empty() && fs::exists(s->rig_file)) {
        try {
          YAML::Node rf = YAML::LoadFile(s->rig_file.string());
          Reader rr(s->rig_file.string());
          if (rr.Map(rf, "", {"name", "stations", "description"}))
            s->rig = ReadStationMap(&rr, rf["stations"], "stations");
          for (const auto& e : rr.errors()) r->Error(rig, path + ".rig", e);
        } catch (const YAML::Exception& e) {
          r->Error(rig, path + ".rig", std::string("cannot parse ") + s->rig_file.string() + ": " + e.what());
        }
      }
    } else {
      s->rig = ReadStationMap(r, rig, path + ".rig");
    }
  }
  s->marker_set = r->File(n, "marker_set", path, base, true);
  s->skeleton = r->File(n, "skeleton", path, base, true);
  s->marker_layout = r->File(n, "marker_layout", path, base, true);

  if (YAML::Node fc = n["field_calibration"]; fc.IsDefined()) {
    std::string p = path + ".field_calibration";
    FieldCalibrationConfig f;
    if (r->Map(fc, p, {"pole_stations", "pole_spacing_m", "pole_direction", "pole_sensor_rotation",
                       "grid_spacing_m", "positions", "model", "transmitter", "grid", "pole_yaw",
                       "mount_sigma_deg", "pole_sensor_rotation_world"})) {
      if (YAML::Node ps = fc["pole_stations"]; ps.IsSequence()) {
        for (size_t i = 0; i < ps.size(); ++i) {
          int v = 0;
          if (r->IntValue(ps[i], p + ".pole_stations[" + std::to_string(i) + "]", 1, 16, &v))
            f.pole_stations.push_back(v);
        }
      } else {
        r->Error(fc, p + ".pole_stations", "expected a list of station numbers");
      }
      f.pole_spacing_m = r->Double(fc, "pole_spacing_m", p, true);
      f.grid_spacing_m = r->Double(fc, "grid_spacing_m", p, false);
      if (fc["pole_direction"].IsDefined()) r->Doubles(fc["pole_direction"], p + ".pole_direction", &f.pole_direction);
      if (fc["pole_sensor_rotation"].IsDefined())
        r->Doubles(fc["pole_sensor_rotation"], p + ".pole_sensor_rotation", &f.pole_sensor_rotation);
      f.model = r->Str(fc, "model", p, false);
      // Floor-frame survey: the transmitter's pose and the nominal grid in the world frame.
      if (YAML::Node tx = fc["transmitter"]; tx.IsDefined()) {
        const std::string tp = p + ".transmitter";
        TransmitterSurvey t;
        if (r->Map(tx, tp, {"position_m", "rotation_zyx_deg", "position_sigma_m", "rotation_sigma_deg"})) {
          if (tx["position_m"].IsDefined()) r->Doubles(tx["position_m"], tp + ".position_m", &t.position_m);
          else r->Error(tx, tp + ".position_m", "missing required key 'position_m'");
          if (tx["rotation_zyx_deg"].IsDefined())
            r->Doubles(tx["rotation_zyx_deg"], tp + ".rotation_zyx_deg", &t.rotation_zyx_deg);
          else r->Error(tx, tp + ".rotation_zyx_deg", "missing required key 'rotation_zyx_deg'");
          t.position_sigma_m = r->Double(tx, "position_sigma_m", tp, false, t.position_sigma_m);
          t.rotation_sigma_deg = r->Double(tx, "rotation_sigma_deg", tp, false, t.rotation_sigma_deg);
          if (!(t.position_sigma_m > 0) || !(t.rotation_sigma_deg > 0))
            r->Error(tx, tp, "position_sigma_m and rotation_sigma_deg must be > 0 (a survey has an error)");
        }
        f.transmitter = t;
        YAML::Node g = fc["grid"];
        const std::string gp = p + ".grid";
        if (!g.IsDefined()) {
          r->Error(fc, gp, "a floor-frame survey (transmitter) needs the nominal grid: grid: {origin_m, spacing_m, base_height_m}");
        } else if (r->Map(g, gp, {"origin_m", "spacing_m", "base_height_m", "placement_sigma_m"})) {
          if (g["origin_m"].IsDefined()) r->Doubles(g["origin_m"], gp + ".origin_m", &f.grid.origin_m);
          else r->Error(g, gp + ".origin_m", "missing required key 'origin_m'");
          f.grid.spacing_m = r->Double(g, "spacing_m", gp, true);
          f.grid.base_height_m = r->Double(g, "base_height_m", gp, true);
          f.grid.placement_sigma_m = r->Double(g, "placement_sigma_m", gp, false, f.grid.placement_sigma_m);
          if (!(f.grid.spacing_m > 0)) r->Error(g, gp + ".spacing_m", "must be > 0");
          if (!(f.grid.placement_sigma_m > 0)) r->Error(g, gp + ".placement_sigma_m", "must be > 0");
        }
        if (YAML::Node y = fc["pole_yaw"]; y.IsDefined()) {
          if (y.IsScalar() && y.Scalar() == "free") {
            f.yaw_free = true;
          } else if (y.IsMap() && r->Map(y, p + ".pole_yaw", {"keyed_sigma_deg"})) {
            f.yaw_free = false;
            f.yaw_keyed_sigma_deg = r->Double(y, "keyed_sigma_deg", p + ".pole_yaw", true);
            if (!(f.yaw_keyed_sigma_deg > 0)) r->Error(y, p + ".pole_yaw.keyed_sigma_deg", "must be > 0");
          } else if (!y.IsMap()) {
            r->Error(y, p + ".pole_yaw", "expected 'free' or {keyed_sigma_deg: S}");
          }
        }
        f.mount_sigma_deg = r->Double(fc, "mount_sigma_deg", p, false, f.mount_sigma_deg);
        if (!(f.mount_sigma_deg > 0)) r->Error(fc, p + ".mount_sigma_deg", "must be > 0");
        if (fc["pole_sensor_rotation_world"].IsDefined())
          r->Doubles(fc["pole_sensor_rotation_world"], p + ".pole_sensor_rotation_world", &f.pole_sensor_rotation_world);
        for (const char* k : {"pole_direction", "pole_sensor_rotation", "grid_spacing_m"})
          if (fc[k].IsDefined())
            r->Error(fc[k], p + "." + k, std::string("'") + k + "' belongs to the transmitter-frame survey; with 'transmitter' the grid is given in the floor frame");
      } else {
        for (const char* k : {"grid", "pole_yaw", "mount_sigma_deg", "pole_sensor_rotation_world"})
          if (fc[k].IsDefined())
            r->Error(fc[k], p + "." + k, std::string("'") + k + "' needs the floor-frame survey ('transmitter')");
      }
      YAML::Node pos = fc["positions"];
      if (!pos.IsSequence()) {
        r->Error(fc, p + ".positions", "expected a list of pole positions");
      } else {
        for (size_t i = 0; i < pos.size(); ++i) {
          std::string pp = p + ".positions[" + std::to_string(i) + "]";
          if (!r->Map(pos[i], pp, {"recording", "cell", "base_m", "yaw_deg"})) continue;
          FieldCalibrationPosition fp;
          fp.recording = r->Label(pos[i], "recording", pp, true);
          if (YAML::Node cell = pos[i]["cell"]; !cell.IsSequence() || cell.size() != 2) {
            r->Error(cell, pp + ".cell", "expected a list of 2 integers [row, col]");
          } else {
            r->IntValue(cell[0], pp + ".cell[0]", 0, INT_MAX, &fp.row);
            r->IntValue(cell[1], pp + ".cell[1]", 0, INT_MAX, &fp.col);
          }
          if (f.transmitter && (pos[i]["base_m"].IsDefined() || pos[i]["yaw_deg"].IsDefined()))
            r->Error(pos[i], pp, "base_m and yaw_deg belong to the transmitter-frame survey; with 'transmitter' "
                                 "each placement is its grid cell and its yaw is estimated");
          if (pos[i]["base_m"].IsDefined()) {
            std::array<double, 3> b{};
            if (r->Doubles(pos[i]["base_m"], pp + ".base_m", &b)) fp.base_m = b;
          }
          fp.yaw_deg = r->Double(pos[i], "yaw_deg", pp, false, 0.0);
          f.positions.push_back(fp);
        }
      }
    }
    s->field_calibration = f;
  }
  if (YAML::Node lm = n["landmarks"]; lm.IsDefined()) {
    std::string p = path + ".landmarks";
    LandmarkConfig l;
    if (r->Map(lm, p, {"recording", "stations", "sensor_offset_m", "orientation"})) {
      l.recording = r->Label(lm, "recording", p, true);
      l.stations = ReadStationMap(r, lm["stations"], p + ".stations");
      if (lm["sensor_offset_m"].IsDefined()) r->Doubles(lm["sensor_offset_m"], p + ".sensor_offset_m", &l.sensor_offset_m);
      const std::string o = r->Str(lm, "orientation", p, false, "marker");
      if (o == "unknown") l.orientation_known = false;
      else if (o != "marker") r->Error(lm["orientation"], p + ".orientation", "expected 'marker' or 'unknown', got '" + o + "'");
    }
    s->landmarks = l;
  }
  s->world_scan = r->Label(n, "world_scan", path, false);

  if (YAML::Node objs = n["objects"]; objs.IsDefined()) {
    if (!objs.IsSequence()) r->Error(objs, path + ".objects", "expected a list of objects");
    for (size_t i = 0; objs.IsSequence() && i < objs.size(); ++i) {
      std::string p = path + ".objects[" + std::to_string(i) + "]";
      if (!r->Map(objs[i], p, {"id", "scan", "station", "mesh", "options"})) continue;
      ObjectConfig o;
      o.where = r->Where(objs[i], p);
      o.id = r->Str(objs[i], "id", p, true);
      if (!o.id.empty() && !ValidId(o.id)) r->Error(objs[i]["id"], p + ".id", "invalid object id");
      o.scan = r->Label(objs[i], "scan", p, false);
      o.station = r->Int(objs[i], "station", p, false, 0, 1, 16);
      o.mesh = r->File(objs[i], "mesh", p, base, true).string();
      o.options = ReadOptions(r, objs[i]["options"], p + ".options");
      for (const auto& prev : s->objects)
        if (prev.id == o.id) r->Error(objs[i]["id"], p + ".id", "duplicate object id '" + o.id + "'");
      s->objects.push_back(std::move(o));
    }
  }
  if (YAML::Node takes = n["takes"]; takes.IsDefined()) {
    if (!takes.IsSequence()) r->Error(takes, path + ".takes", "expected a list of takes");
    for (size_t i = 0; takes.IsSequence() && i < takes.size(); ++i) {
      std::string p = path + ".takes[" + std::to_string(i) + "]";
      if (!r->Map(takes[i], p, {"id", "recording", "objects", "manual_pose", "options"})) continue;
      TakeConfig t;
      t.where = r->Where(takes[i], p);
      t.id = r->Str(takes[i], "id", p, true);
      if (!t.id.empty() && !ValidId(t.id)) r->Error(takes[i]["id"], p + ".id", "invalid take id");
      t.recording = r->Label(takes[i], "recording", p, false, t.id);
      if (YAML::Node ob = takes[i]["objects"]; ob.IsDefined()) {
        if (!ob.IsSequence()) {
          r->Error(ob, p + ".objects", "expected a list of object ids");
        } else {
          for (size_t k = 0; k < ob.size(); ++k) {
            std::string oid = ob[k].IsScalar() ? ob[k].Scalar() : "";
            if (!s->FindObject(oid))
              r->Error(ob[k], p + ".objects[" + std::to_string(k) + "]",
                       "unknown object '" + oid + "' (not in this session's objects)");
            t.objects.push_back(oid);
          }
        }
      }
      if (YAML::Node mp = takes[i]["manual_pose"]; mp.IsDefined()) {
        if (!mp.IsMap()) {
          r->Error(mp, p + ".manual_pose", "expected a map object -> 16 numbers (row-major 4x4)");
        } else {
          for (auto it = mp.begin(); it != mp.end(); ++it) {
            std::string oid = it->first.as<std::string>();
            std::array<double, 16> m{};
            if (!s->FindObject(oid))
              r->Error(it->first, p + ".manual_pose." + oid, "unknown object '" + oid + "'");
            if (r->Doubles(it->second, p + ".manual_pose." + oid, &m)) t.manual_pose[oid] = m;
          }
        }
      }
      t.options = ReadOptions(r, takes[i]["options"], p + ".options");
      for (const auto& prev : s->takes)
        if (prev.id == t.id) r->Error(takes[i]["id"], p + ".id", "duplicate take id '" + t.id + "'");
      s->takes.push_back(std::move(t));
    }
  }
  s->options = ReadOptions(r, n["options"], path + ".options");
  r->CheckLabelsAreRecordings(s->path, s->id);
}

}  // namespace

nlohmann::json YamlToJson(const void* yaml_node) {
  const YAML::Node& n = *static_cast<const YAML::Node*>(yaml_node);
  switch (n.Type()) {
    case YAML::NodeType::Null:
    case YAML::NodeType::Undefined:
      return nullptr;
    case YAML::NodeType::Scalar: {
      const std::string& s = n.Scalar();
      if (n.Tag() == "!") return s;  // quoted scalar: a string
      if (s == "true" || s == "True" || s == "yes") return true;
      if (s == "false" || s == "False" || s == "no") return false;
      char* end = nullptr;
      errno = 0;
      long long iv = std::strtoll(s.c_str(), &end, 10);
      // An integer too large for 64 bits stays a number (a double), so that
      // MergeOptions() reports it out of range instead of seeing LLONG_MAX.
      if (!s.empty() && *end == '\0' && errno != ERANGE) return iv;
      double dv = std::strtod(s.c_str(), &end);
      if (!s.empty() && *end == '\0') return dv;
      return s;
    }
    case YAML::NodeType::Sequence: {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& e : n) a.push_back(YamlToJson(&e));
      return a;
    }
    case YAML::NodeType::Map: {
      nlohmann::json o = nlohmann::json::object();
      for (auto it = n.begin(); it != n.end(); ++it) o[it->first.as<std::string>()] = YamlToJson(&it->second);
      return o;
    }
  }
  return nullptr;
}

Status MergeOptions(nlohmann::json* base, const nlohmann::json& overrides, const std::string& where) {
  if (!overrides.is_object()) return InvalidArgument(where + ": expected a map of options");
  for (auto it = overrides.begin(); it != overrides.end(); ++it) {
    std::string key_where = where + "." + it.key();
    if (!base->contains(it.key())) {
      std::string list;
      for (auto b = base->begin(); b != base->end(); ++b) list += (list.empty() ? "" : ", ") + b.key();
      return InvalidArgument(key_where + ": unknown option '" + it.key() + "' (known: " + list + ")");
    }
    nlohmann::json& dst = (*base)[it.key()];
    const nlohmann::json& src = it.value();
    if (dst.is_object()) {
      CLOSECAP_RETURN_IF_ERROR(MergeOptions(&dst, src, key_where));
    } else if (dst.is_number_float()) {
      if (!src.is_number()) return InvalidArgument(key_where + ": expected a number, got " + src.dump());
      dst = src.get<double>();
    } else if (dst.is_number_integer()) {
      // Stages read integer options as int: a wider value would wrap (4294967298 -> 2).
      const std::string range = "an integer in [" + std::to_string(INT_MIN) + ", " + std::to_string(INT_MAX) + "]";
      if (src.is_number_float() && std::isfinite(src.get<double>()) && std::floor(src.get<double>()) == src.get<double>() &&
          std::fabs(src.get<double>()) > INT_MAX)
        return InvalidArgument(key_where + ": " + src.dump() + " is out of range: expected " + range);
      if (!src.is_number_integer()) return InvalidArgument(key_where + ": expected an integer, got " + src.dump());
      if (src.is_number_unsigned() ? src.get<uint64_t>() > static_cast<uint64_t>(INT_MAX)
                                   : (src.get<int64_t>() < INT_MIN || src.get<int64_t>() > INT_MAX))
        return InvalidArgument(key_where + ": " + src.dump() + " is out of range: expected " + range);
      dst = src;
    } else if (dst.is_boolean()) {
      if (!src.is_boolean()) return InvalidArgument(key_where + ": expected true or false, got " + src.dump());
      dst = src;
    } else if (dst.is_string()) {
      if (!src.is_string()) return InvalidArgument(key_where + ": expected a string, got " + src.dump());
      dst = src;
    } else if (dst.is_array()) {
      if (!src.is_array()) return InvalidArgument(key_where + ": expected a list, got " + src.dump());
      dst = src;
    } else {
      dst = src;  // null default: anything goes
    }
  }
  return Status::Ok();
}

Result<DatabaseConfig> LoadDatabaseConfig(const fs::path& file_in) {
  std::error_code ec;
  fs::path file = fs::absolute(file_in, ec).lexically_normal();
  if (!fs::exists(file)) return NotFound("config file not found: " + file_in.string());
  YAML::Node root;
  try {
    root = YAML::LoadFile(file.string());
  } catch (const YAML::ParserException& e) {
    return InvalidArgument(file_in.string() + ":" + std::to_string(e.mark.line + 1) + ":" +
                           std::to_string(e.mark.column + 1) + ": YAML syntax error: " + e.msg);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(file_in.string() + ": cannot read: " + e.what());
  }
  Reader r(file_in.string());
  DatabaseConfig db;
  db.file = file;
  db.base_dir = file.parent_path();
  if (r.Map(root, "", {"database", "output", "stage_defaults", "pipeline", "options", "sessions"})) {
    db.name = r.Str(root, "database", "", true);
    std::string out = r.Str(root, "output", "", false, "");
    db.output = out.empty() ? fs::path() : (fs::path(out).is_absolute() ? fs::path(out) : db.base_dir / out).lexically_normal();
    std::string sd = r.Str(root, "stage_defaults", "", false, "stages");
    db.stage_defaults_dir = (fs::path(sd).is_absolute() ? fs::path(sd) : db.base_dir / sd).lexically_normal();
    if (root["stage_defaults"].IsDefined() && !fs::is_directory(db.stage_defaults_dir))
      r.Error(root["stage_defaults"], "stage_defaults", "folder not found: " + db.stage_defaults_dir.string());
    if (YAML::Node p = root["pipeline"]; p.IsDefined()) {
      if (!p.IsSequence()) r.Error(p, "pipeline", "expected a list of stage names");
      for (size_t i = 0; p.IsSequence() && i < p.size(); ++i) {
        if (!p[i].IsScalar()) r.Error(p[i], "pipeline[" + std::to_string(i) + "]", "expected a stage name");
        else db.pipeline.push_back(p[i].Scalar());
      }
    }
    db.options = ReadOptions(&r, root["options"], "options");
    YAML::Node ss = root["sessions"];
    if (!ss.IsDefined() || !ss.IsSequence()) {
      r.Error(ss.IsDefined() ? ss : root, "sessions", "expected a list of sessions");
    } else {
      for (size_t i = 0; i < ss.size(); ++i) {
        SessionConfig s;
        ReadSession(&r, ss[i], "sessions[" + std::to_string(i) + "]", db.base_dir, &s);
        for (const auto& prev : db.sessions)
          if (!s.id.empty() && prev.id == s.id)
            r.Error(ss[i]["id"], "sessions[" + std::to_string(i) + "].id", "duplicate session id '" + s.id + "'");
        db.sessions.push_back(std::move(s));
      }
    }
  }
  if (!r.errors().empty()) {
    std::string msg;
    for (const auto& e : r.errors()) msg += (msg.empty() ? "" : "\n") + e;
    return InvalidArgument(msg);
  }
  return db;
}

}  // namespace closecap
