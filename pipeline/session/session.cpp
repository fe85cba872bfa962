#include "pipeline/session/session.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <limits>
#include <set>
#include <sstream>

#include "pipeline/config.h"
#include "pipeline/fs.h"

namespace closecap::session {

namespace {

// Error at a YAML node: "<file>:<line>: <key>: <what>".
Status NodeError(const std::string& file, const YAML::Node& n, const std::string& key,
                 const std::string& what) {
  std::string where = file;
  if (n.IsDefined()) {
    auto m = n.Mark();
    if (m.line >= 0) where += ":" + std::to_string(m.line + 1);
  }
  return DataLoss(where + ": " + key + ": " + what);
}

class YamlReader {
 public:
  explicit YamlReader(std::string file) : file_(std::move(file)) {}

  Status Unknown(const YAML::Node& map, const std::string& path, std::set<std::string> allowed) {
    for (auto it = map.begin(); it != map.end(); ++it) {
      std::string k = it->first.Scalar();
      if (!allowed.count(k))
        return NodeError(file_, it->first, path.empty() ? k : path + "." + k, "unknown key");
    }
    return Status::Ok();
  }

  template <typename T>
  Status Get(const YAML::Node& map, const std::string& key, const std::string& path, T* out,
             bool required) {
    YAML::Node n = map[key];
    std::string full = path.empty() ? key : path + "." + key;
    if (!n.IsDefined() || n.IsNull()) {
      if (required) return NodeError(file_, map, full, "missing");
      return Status::Ok();
    }
    try {
      *out = n.as<T>();
    } catch (const YAML::Exception&) {
      return NodeError(file_, n, full, "bad value '" + (n.IsScalar() ? n.Scalar() : std::string("<not a scalar>")) + "'");
    }
    return Status::Ok();
  }

  // An integer in [lo, hi] (closecap::ParseInteger): no silent wrap, no octal.
  template <typename T>
  Status GetInt(const YAML::Node& map, const std::string& key, const std::string& path, T* out, bool required,
                int64_t lo, int64_t hi) {
    YAML::Node n = map[key];
    std::string full = path.empty() ? key : path + "." + key;
    if (!n.IsDefined() || n.IsNull()) {
      if (required) return NodeError(file_, map, full, "missing");
      return Status::Ok();
    }
    if (!n.IsScalar()) return NodeError(file_, n, full, "expected an integer");
    auto v = ParseInteger(n.Scalar(), lo, hi);
    if (!v.ok()) return NodeError(file_, n, full, v.status().message());
    *out = static_cast<T>(*v);
    return Status::Ok();
  }

  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

constexpr int64_t kMaxI64 = std::numeric_limits<int64_t>::max();
constexpr int64_t kMaxPixels = 65535;

}  // namespace

const char* RecordingKindName(RecordingKind kind) {
  switch (kind) {
    case RecordingKind::kFieldCalibration: return "field_calibration";
    case RecordingKind::kLandmarks: return "landmarks";
    case RecordingKind::kWorldScan: return "world_scan";
    case RecordingKind::kObjectScan: return "object_scan";
    case RecordingKind::kTake: return "take";
    case RecordingKind::kCameraCalibration: return "camera_calibration";
    case RecordingKind::kActorCalibration: return "actor_calibration";
  }
  return "take";
}

Result<RecordingKind> ParseRecordingKind(std::string_view name) {
  for (RecordingKind k : {RecordingKind::kFieldCalibration, RecordingKind::kLandmarks,
                          RecordingKind::kWorldScan, RecordingKind::kObjectScan, RecordingKind::kTake,
                          RecordingKind::kCameraCalibration, RecordingKind::kActorCalibration})
    if (name == RecordingKindName(k)) return k;
  return InvalidArgument("unknown recording kind '" + std::string(name) +
                         "' (expected field_calibration, landmarks, world_scan, object_scan, take, camera_calibration or actor_calibration)");
}

const Recording* Session::FindRecording(std::string_view label) const {
  for (const auto& r : recordings)
    if (r.label == label) return &r;
  return nullptr;
}
Recording* Session::FindRecording(std::string_view label) {
  for (auto& r : recordings)
    if (r.label == label) return &r;
  return nullptr;
}

Status CheckLabel(std::string_view label) { return CheckRecordingLabel(label); }

Status CheckRecordingFiles(const fs::path& session_dir, const Recording& rec, int parts,
                           std::vector<std::string>* warnings) {
  auto listed = [&](const std::string& rel) {
    return std::find(rec.files.begin(), rec.files.end(), rel) != rec.files.end();
  };
  const std::string txt_rel = "liberty/" + rec.label + ".txt";
  const std::string csv_rel = "kinect/" + rec.label + "/frames.csv";
  const bool liberty = (parts & kCheckLiberty) && listed(txt_rel);
  const bool kinect = (parts & kCheckKinect) && listed(csv_rel);
  if (!liberty && !kinect) return Status::Ok();
  const std::string yaml = SessionYamlPath(session_dir).string();
  if (!rec.complete) {
    std::string what = liberty && kinect ? txt_rel + " and " + csv_rel : liberty ? txt_rel : csv_rel;
    warnings->push_back("recording '" + rec.label + "' is incomplete (complete: false in " + yaml +
                        ": the recorder did not close it); " + what + " used up to the last byte written");
    return Status::Ok();
  }
  std::error_code ec;
  if (liberty) {
    const fs::path txt = session_dir / txt_rel;
    const auto size = fs::file_size(txt, ec);
    if (ec) return NotFound(txt.string() + ": " + ec.message());
    if (static_cast<int64_t>(size) != rec.liberty_bytes) {
      char pct[32];
      std::snprintf(pct, sizeof pct, "%.1f", rec.liberty_bytes > 0 ? 100.0 * size / rec.liberty_bytes : 0.0);
      return DataLoss(txt.string() + " has " + std::to_string(size) + " bytes but " + yaml + " records liberty_bytes: " +
                      std::to_string(rec.liberty_bytes) + " for the complete recording '" + rec.label + "' (" + pct +
                      " %): the file was cut or changed after recording");
    }
  }
  if (kinect) {
    const fs::path csv = session_dir / csv_rel;
    CLOSECAP_ASSIGN_OR_RETURN(auto rows, ReadFramesCsv(csv));
    if (static_cast<int64_t>(rows.size()) != rec.kinect_frames_written)
      return DataLoss(csv.string() + " lists " + std::to_string(rows.size()) + " frames but " + yaml +
                      " records kinect_frames_written: " + std::to_string(rec.kinect_frames_written) +
                      " for the complete recording '" + rec.label + "': the file was cut or changed after recording");
  }
  return Status::Ok();
}

Status CheckRecordingFiles(const fs::path& session_dir, const std::string& label, int parts,
                           std::vector<std::string>* warnings) {
  CLOSECAP_ASSIGN_OR_RETURN(Session ses, ReadSessionYaml(SessionYamlPath(session_dir)));
  const Recording* rec = ses.FindRecording(label);
  if (!rec) return NotFound(SessionYamlPath(session_dir).string() + ": no recording '" + label + "'");
  return CheckRecordingFiles(session_dir, *rec, parts, warnings);
}

// ---------------------------------------------------------------- session.yaml

Result<Session> ParseSessionYaml(std::string_view text, const std::string& file_name) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(text));
  } catch (const YAML::ParserException& e) {
    return DataLoss(file_name + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  }
  if (!root.IsMap()) return DataLoss(file_name + ": expected a YAML mapping at the top level");
  YamlReader r(file_name);
  Session s;
  CLOSECAP_RETURN_IF_ERROR(r.Unknown(root, "", {"format_version", "id", "date", "notes", "devices", "recordings"}));
  CLOSECAP_RETURN_IF_ERROR(r.GetInt(root, "format_version", "", &s.format_version, true, 1, std::numeric_limits<int>::max()));
  if (s.format_version < 1 || s.format_version > kSessionFormatVersion)
    return NodeError(file_name, root["format_version"], "format_version",
                     "unsupported version " + std::to_string(s.format_version) + " (this build reads 1.." +
                         std::to_string(kSessionFormatVersion) + ")");
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "id", "", &s.id, true));
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "date", "", &s.date, false));
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "notes", "", &s.notes, false));

  if (YAML::Node dev = root["devices"]; dev.IsDefined() && !dev.IsNull()) {
    if (!dev.IsMap()) return NodeError(file_name, dev, "devices", "expected a mapping");
    CLOSECAP_RETURN_IF_ERROR(r.Unknown(dev, "devices", {"liberty", "kinect"}));
    if (YAML::Node l = dev["liberty"]; l.IsDefined() && !l.IsNull()) {
      if (!l.IsMap()) return NodeError(file_name, l, "devices.liberty", "expected a mapping");
      const std::string p = "devices.liberty";
      CLOSECAP_RETURN_IF_ERROR(r.Unknown(l, p, {"port", "identification", "commands", "units", "items",
                                                "rate_hz", "hemisphere", "stations"}));
      LibertyDevice d;
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "port", p, &d.port, false));
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "identification", p, &d.identification, true));
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "commands", p, &d.commands, true));
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "units", p, &d.units, true));
      if (d.units != "cm" && d.units != "in")
        return NodeError(file_name, l["units"], p + ".units", "expected cm or in, got '" + d.units + "'");
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "items", p, &d.items, true));
      for (int it : d.items)
        if (it < 0 || it > 12)
          return NodeError(file_name, l["items"], p + ".items", "item " + std::to_string(it) + " is not 0..12");
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "rate_hz", p, &d.rate_hz, true));
      if (d.rate_hz != 240.0 && d.rate_hz != 120.0)
        return NodeError(file_name, l["rate_hz"], p + ".rate_hz", "expected 240 or 120");
      std::vector<int> h;
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "hemisphere", p, &h, true));
      if (h.size() != 3) return NodeError(file_name, l["hemisphere"], p + ".hemisphere", "expected 3 numbers");
      d.hemisphere = {h[0], h[1], h[2]};
      CLOSECAP_RETURN_IF_ERROR(r.Get(l, "stations", p, &d.stations, false));
      for (int st : d.stations)
        if (st < 1 || st > 16)
          return NodeError(file_name, l["stations"], p + ".stations", "station " + std::to_string(st) + " is not 1..16");
      s.liberty = d;
    }
    if (YAML::Node k = dev["kinect"]; k.IsDefined() && !k.IsNull()) {
      if (!k.IsMap()) return NodeError(file_name, k, "devices.kinect", "expected a mapping");
      const std::string p = "devices.kinect";
      CLOSECAP_RETURN_IF_ERROR(r.Unknown(k, p, {"source", "serial", "color_width", "color_height", "depth_width",
                                                "depth_height", "fps", "intrinsics"}));
      KinectDevice d;
      CLOSECAP_RETURN_IF_ERROR(r.Get(k, "source", p, &d.source, true));
      CLOSECAP_RETURN_IF_ERROR(r.Get(k, "serial", p, &d.serial, false));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(k, "color_width", p, &d.color_width, false, 1, kMaxPixels));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(k, "color_height", p, &d.color_height, false, 1, kMaxPixels));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(k, "depth_width", p, &d.depth_width, false, 1, kMaxPixels));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(k, "depth_height", p, &d.depth_height, false, 1, kMaxPixels));
      CLOSECAP_RETURN_IF_ERROR(r.Get(k, "fps", p, &d.fps, false));
      CLOSECAP_RETURN_IF_ERROR(r.Get(k, "intrinsics", p, &d.intrinsics, false));
      s.kinect = d;
    }
  }

  if (YAML::Node recs = root["recordings"]; recs.IsDefined() && !recs.IsNull()) {
    if (!recs.IsSequence()) return NodeError(file_name, recs, "recordings", "expected a list");
    std::set<std::string> labels;
    for (size_t i = 0; i < recs.size(); ++i) {
      YAML::Node n = recs[i];
      const std::string p = "recordings[" + std::to_string(i) + "]";
      if (!n.IsMap()) return NodeError(file_name, n, p, "expected a mapping");
      CLOSECAP_RETURN_IF_ERROR(r.Unknown(n, p, {"label", "kind", "start_host_ns", "stop_host_ns", "start_wall_ns",
                                                "complete", "files", "stop_reason", "liberty_bytes",
                                                "kinect_frames_offered", "kinect_frames_written",
                                                "kinect_frames_dropped", "stations"}));
      Recording rec;
      CLOSECAP_RETURN_IF_ERROR(r.Get(n, "label", p, &rec.label, true));
      if (Status st = CheckLabel(rec.label); !st.ok())
        return NodeError(file_name, n["label"], p + ".label", st.message());
      if (!labels.insert(rec.label).second)
        return NodeError(file_name, n["label"], p + ".label", "duplicate label '" + rec.label + "'");
      std::string kind;
      CLOSECAP_RETURN_IF_ERROR(r.Get(n, "kind", p, &kind, true));
      auto k = ParseRecordingKind(kind);
      if (!k.ok()) return NodeError(file_name, n["kind"], p + ".kind", k.status().message());
      rec.kind = *k;
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(n, "start_host_ns", p, &rec.start_host_ns, true, 0, kMaxI64));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(n, "stop_host_ns", p, &rec.stop_host_ns, false, 0, kMaxI64));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(n, "start_wall_ns", p, &rec.start_wall_ns, false, 0, kMaxI64));
      CLOSECAP_RETURN_IF_ERROR(r.Get(n, "complete", p, &rec.complete, true));
      CLOSECAP_RETURN_IF_ERROR(r.Get(n, "files", p, &rec.files, false));
      for (const auto& f : rec.files)
        if (f.empty() || f[0] == '/' || f.find("..") != std::string::npos)
          return NodeError(file_name, n["files"], p + ".files", "'" + f + "' is not a path inside the session");
      CLOSECAP_RETURN_IF_ERROR(r.Get(n, "stop_reason", p, &rec.stop_reason, false));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(n, "liberty_bytes", p, &rec.liberty_bytes, false, 0, kMaxI64));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(n, "kinect_frames_offered", p, &rec.kinect_frames_offered, false, 0, kMaxI64));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(n, "kinect_frames_written", p, &rec.kinect_frames_written, false, 0, kMaxI64));
      CLOSECAP_RETURN_IF_ERROR(r.GetInt(n, "kinect_frames_dropped", p, &rec.kinect_frames_dropped, false, 0, kMaxI64));
      CLOSECAP_RETURN_IF_ERROR(r.Get(n, "stations", p, &rec.stations, false));
      if (rec.complete && rec.stop_host_ns < rec.start_host_ns)
        return NodeError(file_name, n, p, "complete recording stops before it starts");
      s.recordings.push_back(std::move(rec));
    }
  }
  return s;
}

Result<Session> ReadSessionYaml(const fs::path& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ParseSessionYaml(*text, path.string());
}

Result<Session> OpenSession(const fs::path& session_dir) {
  auto s = ReadSessionYaml(SessionYamlPath(session_dir));
  if (!s.ok()) return s.status();
  for (const auto& r : s->recordings)
    for (const auto& f : r.files)
      if (!fs::exists(session_dir / f))
        return NotFound("session " + session_dir.string() + ", recording '" + r.label + "': missing file " + f +
                        (r.complete ? "" : " (the recording is incomplete: the recorder was killed at its start?)"));
  return s;
}

std::string FormatSessionYaml(const Session& s) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "format_version" << YAML::Value << s.format_version;
  e << YAML::Key << "id" << YAML::Value << YAML::DoubleQuoted << s.id;
  e << YAML::Key << "date" << YAML::Value << YAML::DoubleQuoted << s.date;
  e << YAML::Key << "notes" << YAML::Value << YAML::DoubleQuoted << s.notes;
  e << YAML::Key << "devices" << YAML::Value << YAML::BeginMap;
  if (s.liberty) {
    const auto& d = *s.liberty;
    e << YAML::Key << "liberty" << YAML::Value << YAML::BeginMap;
    e << YAML::Key << "port" << YAML::Value << YAML::DoubleQuoted << d.port;
    e << YAML::Key << "identification" << YAML::Value << YAML::DoubleQuoted << d.identification;
    e << YAML::Key << "commands" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (const auto& c : d.commands) e << YAML::DoubleQuoted << c;
    e << YAML::EndSeq;
    e << YAML::Key << "units" << YAML::Value << d.units;
    e << YAML::Key << "items" << YAML::Value << YAML::Flow << d.items;
    e << YAML::Key << "rate_hz" << YAML::Value << d.rate_hz;
    e << YAML::Key << "hemisphere" << YAML::Value << YAML::Flow
      << std::vector<int>(d.hemisphere.begin(), d.hemisphere.end());
    e << YAML::Key << "stations" << YAML::Value << YAML::Flow << d.stations;
    e << YAML::EndMap;
  }
  if (s.kinect) {
    const auto& d = *s.kinect;
    e << YAML::Key << "kinect" << YAML::Value << YAML::BeginMap;
    e << YAML::Key << "source" << YAML::Value << YAML::DoubleQuoted << d.source;
    e << YAML::Key << "serial" << YAML::Value << YAML::DoubleQuoted << d.serial;
    e << YAML::Key << "color_width" << YAML::Value << d.color_width;
    e << YAML::Key << "color_height" << YAML::Value << d.color_height;
    e << YAML::Key << "depth_width" << YAML::Value << d.depth_width;
    e << YAML::Key << "depth_height" << YAML::Value << d.depth_height;
    e << YAML::Key << "fps" << YAML::Value << d.fps;
    e << YAML::Key << "intrinsics" << YAML::Value << d.intrinsics;
    e << YAML::EndMap;
  }
  e << YAML::EndMap;
  e << YAML::Key << "recordings" << YAML::Value << YAML::BeginSeq;
  for (const auto& r : s.recordings) {
    e << YAML::BeginMap;
    e << YAML::Key << "label" << YAML::Value << r.label;
    e << YAML::Key << "kind" << YAML::Value << RecordingKindName(r.kind);
    e << YAML::Key << "start_host_ns" << YAML::Value << r.start_host_ns;
    e << YAML::Key << "stop_host_ns" << YAML::Value << r.stop_host_ns;
    e << YAML::Key << "start_wall_ns" << YAML::Value << r.start_wall_ns;
    e << YAML::Key << "complete" << YAML::Value << r.complete;
    e << YAML::Key << "stop_reason" << YAML::Value << YAML::DoubleQuoted << r.stop_reason;
    e << YAML::Key << "liberty_bytes" << YAML::Value << r.liberty_bytes;
    e << YAML::Key << "kinect_frames_offered" << YAML::Value << r.kinect_frames_offered;
    e << YAML::Key << "kinect_frames_written" << YAML::Value << r.kinect_frames_written;
    e << YAML::Key << "kinect_frames_dropped" << YAML::Value << r.kinect_frames_dropped;
    if (!r.stations.empty()) e << YAML::Key << "stations" << YAML::Value << YAML::Flow << r.stations;
    e << YAML::Key << "files" << YAML::Value << YAML::BeginSeq;
    for (const auto& f : r.files) e << YAML::DoubleQuoted << f;
    e << YAML::EndSeq;
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::EndMap;
  return std::string("# closecap raw session (docs/session_format.md); written by closecap-record only\n") +
         e.c_str() + "\n";
}

Status WriteSessionYaml(const fs::path& path, const Session& session) {
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(path, FormatSessionYaml(session)));
  FsyncDir(path.parent_path().empty() ? fs::path(".") : path.parent_path());
  return Status::Ok();
}

// ---------------------------------------------------------------- line helpers

namespace {

template <typename T>
bool ParseInt(std::string_view s, T* out) {
  if (s.empty()) return false;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return ec == std::errc() && p == s.data() + s.size();
}

std::vector<std::string_view> Split(std::string_view line, char sep) {
  std::vector<std::string_view> out;
  size_t start = 0;
  while (true) {
    size_t pos = line.find(sep, start);
    if (pos == std::string_view::npos) {
      out.push_back(line.substr(start));
      break;
    }
    out.push_back(line.substr(start, pos - start));
    start = pos + 1;
  }
  return out;
}

}  // namespace

// ---------------------------------------------------------------- .idx

std::string FormatIdxEntry(const IdxEntry& e) {
  return std::to_string(e.byte_offset) + " " + std::to_string(e.host_monotonic_ns) + " " +
         std::to_string(e.host_wall_ns) + "\n";
}

Result<IdxFile> ParseIdx(std::string_view text, const std::string& file_name) {
  IdxFile out;
  if (text.empty()) return out;  // created but killed before the header reached the disk
  std::string_view header = kIdxHeader.substr(0, kIdxHeader.size() - 1);
  size_t pos = 0;
  int line_no = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    ++line_no;
    if (end == std::string_view::npos) {
      // A kill between write() calls leaves the last line unterminated.
      out.truncated_tail = true;
      break;
    }
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    if (line_no == 1) {
      if (line != header)
        return DataLoss(file_name + ":1: not a closecap .idx file (expected header '" + std::string(header) + "')");
      continue;
    }
    auto f = Split(line, ' ');
    IdxEntry e;
    if (f.size() != 3 || !ParseInt(f[0], &e.byte_offset) || !ParseInt(f[1], &e.host_monotonic_ns) ||
        !ParseInt(f[2], &e.host_wall_ns))
      return DataLoss(file_name + ":" + std::to_string(line_no) +
                      ": expected 'byte_offset host_monotonic_ns host_wall_ns', got '" + std::string(line) + "'");
    if (!out.entries.empty()) {
      const IdxEntry& prev = out.entries.back();
      if (e.byte_offset <= prev.byte_offset)
        return DataLoss(file_name + ":" + std::to_string(line_no) + ": byte offset " + std::to_string(e.byte_offset) +
                        " does not increase (previous " + std::to_string(prev.byte_offset) + ")");
      if (e.host_monotonic_ns < prev.host_monotonic_ns)
        return DataLoss(file_name + ":" + std::to_string(line_no) + ": host monotonic time goes backwards");
    }
    out.entries.push_back(e);
  }
  if (line_no == 1 && out.truncated_tail && text != header.substr(0, text.size()))
    return DataLoss(file_name + ":1: not a closecap .idx file");
  return out;
}

Result<IdxFile> ReadIdx(const fs::path& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ParseIdx(*text, path.string());
}

int64_t ChunkOfByte(const std::vector<IdxEntry>& entries, uint64_t offset) {
  auto it = std::upper_bound(entries.begin(), entries.end(), offset,
                             [](uint64_t o, const IdxEntry& e) { return o < e.byte_offset; });
  return static_cast<int64_t>(it - entries.begin()) - 1;
}

// ---------------------------------------------------------------- frames.csv

std::string FormatFrameRow(const FrameRow& r) {
  return std::to_string(r.index) + "," + std::to_string(r.device_timestamp) + "," +
         std::to_string(r.host_timestamp) + "," + r.color_file + "," + r.depth_file + "\n";
}

Result<std::vector<FrameRow>> ParseFramesCsv(std::string_view text, const std::string& file_name) {
  std::vector<FrameRow> rows;
  std::string_view header = kFramesCsvHeader.substr(0, kFramesCsvHeader.size() - 1);
  size_t pos = 0;
  int line_no = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line_no == 1) {
      if (line != header)
        return DataLoss(file_name + ":1: expected header '" + std::string(header) + "', got '" + std::string(line) + "'");
      continue;
    }
    if (line.empty()) continue;
    auto f = Split(line, ',');
    FrameRow r;
    if (f.size() != 5 || !ParseInt(f[0], &r.index) || !ParseInt(f[1], &r.device_timestamp) ||
        !ParseInt(f[2], &r.host_timestamp))
      return DataLoss(file_name + ":" + std::to_string(line_no) +
                      ": expected 'index,device_timestamp,host_timestamp,color_file,depth_file', got '" +
                      std::string(line) + "'");
    r.color_file = std::string(f[3]);
    r.depth_file = std::string(f[4]);
    for (const std::string* p : {&r.color_file, &r.depth_file})
      if (p->empty() || (*p)[0] == '/' || p->find("..") != std::string::npos)
        return DataLoss(file_name + ":" + std::to_string(line_no) + ": '" + *p +
                        "' is not a file inside the recording folder");
    if (!rows.empty() && r.index <= rows.back().index)
      return DataLoss(file_name + ":" + std::to_string(line_no) + ": frame index " + std::to_string(r.index) +
                      " does not increase");
    rows.push_back(std::move(r));
  }
  if (line_no == 0) return DataLoss(file_name + ": empty file (expected the header line)");
  return rows;
}

Result<std::vector<FrameRow>> ReadFramesCsv(const fs::path& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ParseFramesCsv(*text, path.string());
}

Status WriteFramesCsv(const fs::path& path, const std::vector<FrameRow>& rows) {
  std::string s(kFramesCsvHeader);
  for (const auto& r : rows) s += FormatFrameRow(r);
  return WriteFileAtomic(path, s);
}

// ---------------------------------------------------------------- intrinsics

Status KinectIntrinsics::Check() const {
  if (!(fx > 0) || !(fy > 0)) return InvalidArgument("focal lengths fx, fy must be positive");
  if (width <= 0 || height <= 0) return InvalidArgument("width and height must be positive");
  if (!(cx >= 0 && cx <= width) || !(cy >= 0 && cy <= height))
    return InvalidArgument("principal point (cx, cy) must lie inside the image");
  if (!(depth_scale > 0)) return InvalidArgument("depth_scale must be positive (metres per depth unit)");
  return Status::Ok();
}

Result<KinectIntrinsics> ParseIntrinsicsYaml(std::string_view text, const std::string& file_name) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(text));
  } catch (const YAML::ParserException& e) {
    return DataLoss(file_name + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  }
  if (!root.IsMap()) return DataLoss(file_name + ": expected a YAML mapping");
  YamlReader r(file_name);
  KinectIntrinsics k;
  CLOSECAP_RETURN_IF_ERROR(r.Unknown(root, "", {"fx", "fy", "cx", "cy", "width", "height", "depth_scale"}));
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "fx", "", &k.fx, true));
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "fy", "", &k.fy, true));
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "cx", "", &k.cx, true));
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "cy", "", &k.cy, true));
  CLOSECAP_RETURN_IF_ERROR(r.GetInt(root, "width", "", &k.width, true, 1, kMaxPixels));
  CLOSECAP_RETURN_IF_ERROR(r.GetInt(root, "height", "", &k.height, true, 1, kMaxPixels));
  CLOSECAP_RETURN_IF_ERROR(r.Get(root, "depth_scale", "", &k.depth_scale, true));
  if (Status st = k.Check(); !st.ok()) return DataLoss(file_name + ": " + st.message());
  return k;
}

Result<KinectIntrinsics> ReadIntrinsicsYaml(const fs::path& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ParseIntrinsicsYaml(*text, path.string());
}

std::string FormatIntrinsicsYaml(const KinectIntrinsics& k) {
  YAML::Emitter e;
  e.SetDoublePrecision(17);
  e << YAML::BeginMap;
  e << YAML::Key << "fx" << YAML::Value << k.fx;
  e << YAML::Key << "fy" << YAML::Value << k.fy;
  e << YAML::Key << "cx" << YAML::Value << k.cx;
  e << YAML::Key << "cy" << YAML::Value << k.cy;
  e << YAML::Key << "width" << YAML::Value << k.width;
  e << YAML::Key << "height" << YAML::Value << k.height;
  e << YAML::Key << "depth_scale" << YAML::Value << k.depth_scale;
  e << YAML::EndMap;
  return std::string("# Kinect depth camera registered to colour: pixels; depth_scale in metres per unit\n") +
         e.c_str() + "\n";
}

Status WriteIntrinsicsYaml(const fs::path& path, const KinectIntrinsics& k) {
  CLOSECAP_RETURN_IF_ERROR(k.Check().WithContext(path.string()));
  return WriteFileAtomic(path, FormatIntrinsicsYaml(k));
}

// ---------------------------------------------------------------- paths

fs::path SessionYamlPath(const fs::path& d) { return d / "session.yaml"; }
fs::path LibertyTxtPath(const fs::path& d, const std::string& label) { return d / "liberty" / (label + ".txt"); }
fs::path LibertyIdxPath(const fs::path& d, const std::string& label) { return d / "liberty" / (label + ".idx"); }
fs::path KinectDir(const fs::path& d, const std::string& label) { return d / "kinect" / label; }
fs::path IntrinsicsPath(const fs::path& d) { return d / "kinect" / "intrinsics.yaml"; }

}  // namespace closecap::session
