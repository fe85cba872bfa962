#include "stages/object_motion/object_motion.h"

#include <cstdio>
#include <set>
#include <sstream>

namespace closecap::objectmotion {

Result<Rigid3> ParseObjectFromMarker(const nlohmann::json& poses, const std::string& object, const std::string& source) {
  if (!poses.contains("objects") || !poses["objects"].is_object() || !poses["objects"].contains(object))
    return NotFound(source + ": no entry objects." + object);
  const auto& o = poses["objects"][object];
  if (!o.contains("object_from_marker") || o["object_from_marker"].is_null())
    return NotFound(source + ": objects." + object + " has no object_from_marker");
  try {
    const auto q = o["object_from_marker"].at("quaternion_wxyz").get<std::vector<double>>();
    const auto t = o["object_from_marker"].at("translation_m").get<std::vector<double>>();
    if (q.size() != 4 || t.size() != 3)
      return DataLoss(source + ": objects." + object + ".object_from_marker needs 4 + 3 numbers");
    Quat qq(q[0], q[1], q[2], q[3]);
    if (!(qq.norm() > 0.5)) return DataLoss(source + ": objects." + object + ".object_from_marker: bad quaternion");
    return Rigid3(qq.normalized(), Vec3(t[0], t[1], t[2]));
  } catch (const std::exception& e) {
    return DataLoss(source + ": objects." + object + ".object_from_marker: " + e.what());
  }
}

const char* OffsetFlag(const OffsetSource& source) {
  if (source.method == "manual") return "manual";
  if (source.confident.has_value() && !*source.confident) return "low_confidence";
  if (!source.confident.has_value()) return "unknown";
  return "ok";
}

Result<OffsetSource> ParseOffsetSource(const nlohmann::json& poses, const std::string& object,
                                       const std::string& source) {
  OffsetSource out;
  if (!poses.contains("objects") || !poses["objects"].is_object() || !poses["objects"].contains(object)) return out;
  const auto& o = poses["objects"][object];
  if (o.contains("method") && !o["method"].is_null()) {
    if (!o["method"].is_string()) return DataLoss(source + ": objects." + object + ".method is not a string");
    out.method = o["method"].get<std::string>();
    // The method lands in a CSV cell: refuse what would break the row.
    if (out.method.empty() || out.method.find_first_of(",\n\r\"") != std::string::npos)
      return DataLoss(source + ": objects." + object + ".method \"" + out.method + "\" is not a plain word");
  }
  if (o.contains("confident") && !o["confident"].is_null()) {
    if (!o["confident"].is_boolean()) return DataLoss(source + ": objects." + object + ".confident is not true/false");
    out.confident = o["confident"].get<bool>();
  }
  return out;
}

Result<std::vector<ObjectTrack>> TrackObjects(const std::vector<tracker::TrackerSample>& samples,
                                              const std::map<std::string, int>& station_of_object,
                                              const std::map<std::string, Rigid3>& object_from_marker,
                                              const field_calibration::FieldCorrection* correction,
                                              const Sim3& world_from_magnetic, bool correct_orientations,
                                              const std::string& where) {
  std::vector<ObjectTrack> tracks;
  std::map<int, size_t> track_of_station;
  for (const auto& [id, st] : station_of_object) {
    auto it = object_from_marker.find(id);
    if (it == object_from_marker.end()) return InvalidArgument(where + ": object " + id + " has no object_from_marker");
    if (track_of_station.count(st))
      return InvalidArgument(where + ": objects " + tracks[track_of_station[st]].id + " and " + id +
                             " share station " + std::to_string(st));
    track_of_station[st] = tracks.size();
    ObjectTrack t;
    t.id = id;
    t.station = st;
    t.object_from_marker = it->second;
    tracks.push_back(t);
  }
  std::set<int> recorded;
  std::map<std::pair<int, uint64_t>, bool> seen;
  // Samples sorted by frame keep each track in frame order.
  std::vector<const tracker::TrackerSample*> order;
  for (const auto& s : samples) order.push_back(&s);
  std::stable_sort(order.begin(), order.end(), [](auto* a, auto* b) { return a->frame < b->frame; });
  for (const auto* s : order) {
    recorded.insert(s->station);
    auto it = track_of_station.find(s->station);
    if (it == track_of_station.end()) continue;
    if (seen[{s->station, s->frame}]) continue;  // duplicated record: keep the first
    seen[{s->station, s->frame}] = true;
    ObjectTrack& t = tracks[it->second];
    const Rigid3 world_from_marker =
        take_input::ToWorld(world_from_magnetic, take_input::CorrectedSample(*s, correction, correct_orientations));
    t.frames.push_back(s->frame);
    t.host_time_ns.push_back(s->host_time_ns);
    t.world_from_object.push_back(world_from_marker * t.object_from_marker.Inverse());
  }
  for (const auto& t : tracks) {
    if (!t.frames.empty()) continue;
    std::string rec;
    for (int r : recorded) rec += (rec.empty() ? "" : ",") + std::to_string(r);
    return NotFound(where + ": object " + t.id + ": station " + std::to_string(t.station) +
                    " has no sample in the take's tracker recording (stations recorded: " + (rec.empty() ? "none" : rec) +
                    ")");
  }
  return tracks;
}

std::string FormatObjectsCsv(const std::vector<ObjectTrack>& tracks) {
  struct Row {
    uint64_t frame;
    size_t track, index;
  };
  std::vector<Row> rows;
  for (size_t k = 0; k < tracks.size(); ++k)
    for (size_t i = 0; i < tracks[k].frames.size(); ++i) rows.push_back({tracks[k].frames[i], k, i});
  std::stable_sort(rows.begin(), rows.end(), [&](const Row& a, const Row& b) {
    if (a.frame != b.frame) return a.frame < b.frame;
    return tracks[a.track].id < tracks[b.track].id;
  });
  std::ostringstream os;
  os << "frame,host_time_ns,object,x,y,z,qw,qx,qy,qz,offset_method,offset_confident,flag\n";
  char buf[160];
  for (const Row& r : rows) {
    const ObjectTrack& t = tracks[r.track];
    const Rigid3& p = t.world_from_object[r.index];
    Quat q = p.rotation;
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    std::snprintf(buf, sizeof buf, ",%.6f,%.6f,%.6f,%.7f,%.7f,%.7f,%.7f,", p.translation.x(), p.translation.y(),
                  p.translation.z(), q.w(), q.x(), q.y(), q.z());
    os << r.frame << ',' << t.host_time_ns[r.index] << ',' << t.id << buf << t.offset.method << ','
       << (t.offset.confident.value_or(false) ? 1 : 0) << ',' << OffsetFlag(t.offset) << '\n';
  }
  return os.str();
}

}  // namespace closecap::objectmotion
