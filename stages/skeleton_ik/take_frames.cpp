#include "stages/skeleton_ik/take_frames.h"

#include <set>


namespace closecap::actor {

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
    f.goals.push_back({it->second, take_input::ToWorld(world_from_magnetic,
                                                       take_input::CorrectedSample(s, correction, options.correct_orientations))});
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

std::vector<TakeFrame> TakeFramesFromPoses(const std::vector<std::vector<Rigid3>>& world_from_sensor, double rate_hz) {
  std::vector<TakeFrame> frames;
  frames.reserve(world_from_sensor.size());
  for (size_t f = 0; f < world_from_sensor.size(); ++f) {
    TakeFrame tf;
    tf.frame = f;
    tf.host_time_ns = static_cast<int64_t>(f * 1e9 / rate_hz);
    for (size_t s = 0; s < world_from_sensor[f].size(); ++s) tf.goals.push_back({static_cast<int>(s), world_from_sensor[f][s]});
    frames.push_back(std::move(tf));
  }
  return frames;
}

}  // namespace closecap::actor
