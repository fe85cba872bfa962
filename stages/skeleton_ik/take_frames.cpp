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

}  // namespace closecap::actor
