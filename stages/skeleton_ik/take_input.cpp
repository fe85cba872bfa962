#include "stages/skeleton_ik/take_input.h"

#include <set>

#include "pipeline/fs.h"

namespace closecap::actor {

Result<Sim3> ParseWorldFromMagnetic(const nlohmann::json& j, const std::string& source) {
  if (!j.contains("world_from_magnetic") || !j["world_from_magnetic"].is_object())
    return DataLoss(source + ": no object 'world_from_magnetic'");
  const auto& w = j["world_from_magnetic"];
  try {
    Sim3 s;
    s.scale = w.at("scale").get<double>();
    const auto q = w.at("quaternion_wxyz").get<std::vector<double>>();
    const auto t = w.at("translation_m").get<std::vector<double>>();
    if (q.size() != 4 || t.size() != 3) return DataLoss(source + ": world_from_magnetic needs 4 + 3 numbers");
    s.rotation = Quat(q[0], q[1], q[2], q[3]).normalized();
    s.translation = Vec3(t[0], t[1], t[2]);
    if (!(s.scale > 0)) return DataLoss(source + ": world_from_magnetic.scale must be > 0");
    return s;
  } catch (const std::exception& e) {
    return DataLoss(source + ": world_from_magnetic: " + e.what());
  }
}

Rigid3 CorrectedSample(const tracker::TrackerSample& s, const field_calibration::FieldCorrection* correction,
                       bool correct_orientations) {
  Rigid3 measured(s.orientation, s.position_m);
  if (!correction) return measured;
  Rigid3 c = correction->Apply(measured).pose;
  if (!correct_orientations) c.rotation = measured.rotation;
  return c;
}

Rigid3 ToWorld(const Sim3& w, const Rigid3& m) {
  return Rigid3(w.rotation * m.rotation, w * m.translation);
}

Result<std::vector<TakeFrame>> BuildTakeFrames(const std::vector<tracker::TrackerSample>& samples,
                                               const std::map<int, int>& sensor_of_station,
                                               const skeleton::MarkerSet& ms,
                                               const field_calibration::FieldCorrection* correction,
                                               const Sim3& world_from_magnetic, const TakeInputOptions& options,
                                               const std::string& where) {
  std::set<int> seen, recorded;
  std::map<uint64_t, TakeFrame> by_frame;
  for (const auto& s : samples) {
    recorded.insert(s.station);
    auto it = sensor_of_station.find(s.station);
    if (it == sensor_of_station.end()) continue;
    seen.insert(s.station);
    TakeFrame& f = by_frame[s.frame];
    if (f.goals.empty()) {
      f.frame = s.frame;
      f.host_time_ns = s.host_time_ns;
    }
    bool dup = false;
    for (const auto& g : f.goals) dup = dup || g.sensor == it->second;
    if (dup) continue;  // a duplicated record: keep the first
    f.goals.push_back({it->second, ToWorld(world_from_magnetic, CorrectedSample(s, correction, options.correct_orientations))});
  }
  for (const auto& [station, sensor] : sensor_of_station) {
    if (seen.count(station)) continue;
    std::string rec;
    for (int r : recorded) rec += (rec.empty() ? "" : ",") + std::to_string(r);
    return NotFound(where + ": rig station " + std::to_string(station) + " (" + ms.sensors[sensor].name +
                    ") has no sample in the take's tracker recording (stations recorded: " +
                    (rec.empty() ? "none" : rec) + ")");
  }
  std::vector<TakeFrame> out;
  out.reserve(by_frame.size());
  for (auto& [k, f] : by_frame) {
    std::sort(f.goals.begin(), f.goals.end(), [](const SensorGoal& a, const SensorGoal& b) { return a.sensor < b.sensor; });
    out.push_back(std::move(f));
  }
  if (out.empty()) return DataLoss(where + ": the take has no tracker frame");
  return out;
}

Result<TakeSensorInputs> LoadTakeSensorInputs(const StageContext& ctx) {
  TakeSensorInputs in;
  CLOSECAP_ASSIGN_OR_RETURN(const InputFile* tracker_in, ctx.Input("tracker_import/tracker.csv"));
  CLOSECAP_ASSIGN_OR_RETURN(std::string tracker_text, ReadFile(tracker_in->path));
  CLOSECAP_ASSIGN_OR_RETURN(in.samples, tracker::ParseTrackerCsv(tracker_text, tracker_in->path.string()));
  for (const InputFile* f : ctx.Inputs("field_calibration/correction.json")) {
    CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(f->path));
    CLOSECAP_ASSIGN_OR_RETURN(auto c, field_calibration::FieldCorrection::FromJson(text, f->path.string()));
    in.correction = std::move(c);
  }
  CLOSECAP_ASSIGN_OR_RETURN(const InputFile* world_in, ctx.Input("world_alignment/world.json"));
  CLOSECAP_ASSIGN_OR_RETURN(std::string world_text, ReadFile(world_in->path));
  nlohmann::json world_json = nlohmann::json::parse(world_text, nullptr, false);
  if (world_json.is_discarded()) return DataLoss(world_in->path.string() + ": not valid JSON");
  CLOSECAP_ASSIGN_OR_RETURN(in.world_from_magnetic, ParseWorldFromMagnetic(world_json, world_in->path.string()));
  return in;
}

}  // namespace closecap::actor
