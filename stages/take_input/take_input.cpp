#include "stages/take_input/take_input.h"

#include <algorithm>
#include <cstdlib>

#include "pipeline/fs.h"

namespace closecap::take_input {

Result<Sim3> ParseWorldFromMagnetic(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object() || !j.contains("world_from_magnetic") || !j["world_from_magnetic"].is_object())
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

Rigid3 CorrectedPose(const Rigid3& measured, const field_calibration::FieldCorrection* correction,
                     bool correct_orientations) {
  if (!correction) return measured;
  Rigid3 c = correction->Apply(measured).pose;
  if (!correct_orientations) c.rotation = measured.rotation;
  return c;
}

Rigid3 CorrectedSample(const tracker::TrackerSample& s, const field_calibration::FieldCorrection* correction,
                       bool correct_orientations) {
  return CorrectedPose(Rigid3(s.orientation, s.position_m), correction, correct_orientations);
}

Rigid3 ToWorld(const Sim3& w, const Rigid3& m) { return Rigid3(w.rotation * m.rotation, w * m.translation); }

Result<TakeSensorInputs> LoadSensorFrameInputs(const StageContext& ctx) {
  TakeSensorInputs in;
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

Result<TakeSensorInputs> LoadTakeSensorInputs(const StageContext& ctx) {
  CLOSECAP_ASSIGN_OR_RETURN(TakeSensorInputs in, LoadSensorFrameInputs(ctx));
  CLOSECAP_ASSIGN_OR_RETURN(const InputFile* tracker_in, ctx.Input("tracker_import/tracker.csv"));
  CLOSECAP_ASSIGN_OR_RETURN(std::string tracker_text, ReadFile(tracker_in->path));
  CLOSECAP_ASSIGN_OR_RETURN(in.samples, tracker::ParseTrackerCsv(tracker_text, tracker_in->path.string()));
  return in;
}

std::vector<const tracker::TrackerSample*> StationSamples(const std::vector<tracker::TrackerSample>& samples,
                                                          int station) {
  std::vector<const tracker::TrackerSample*> s;
  for (const auto& x : samples)
    if (x.station == station) s.push_back(&x);
  std::stable_sort(s.begin(), s.end(), [](auto* a, auto* b) { return a->host_time_ns < b->host_time_ns; });
  return s;
}

Result<Rigid3> SensorPoseAt(const std::vector<tracker::TrackerSample>& samples, int station, int64_t t_ns,
                            int64_t before_ns, int64_t after_ns, std::string* how) {
  const auto s = StationSamples(samples, station);
  if (s.empty()) return NotFound("no tracker samples of station " + std::to_string(station));
  std::vector<Rigid3> in;
  for (auto* x : s)
    if (x->host_time_ns >= t_ns - before_ns && x->host_time_ns <= t_ns + after_ns)
      in.push_back(Rigid3(x->orientation, x->position_m));
  if (before_ns + after_ns > 0 && in.size() >= 3) {
    auto avg = field_calibration::AveragePoses(in);
    if (avg.ok()) {
      *how = "average of " + std::to_string(in.size()) + " samples";
      return avg->pose;
    }
  }
  auto it = std::lower_bound(s.begin(), s.end(), t_ns, [](auto* a, int64_t t) { return a->host_time_ns < t; });
  if (it == s.begin()) {
    *how = "first sample (the time precedes the tracker)";
    return Rigid3((*it)->orientation, (*it)->position_m);
  }
  if (it == s.end()) {
    *how = "last sample (the time follows the tracker)";
    return Rigid3(s.back()->orientation, s.back()->position_m);
  }
  const auto* b = *it;
  const auto* a = *(it - 1);
  const double span = static_cast<double>(b->host_time_ns - a->host_time_ns);
  const double u = span > 0 ? static_cast<double>(t_ns - a->host_time_ns) / span : 0.0;
  *how = "interpolated";
  return Interpolate(Rigid3(a->orientation, a->position_m), Rigid3(b->orientation, b->position_m), u);
}

std::optional<int64_t> MotionStartNs(const std::vector<tracker::TrackerSample>& samples, int station,
                                     int64_t from_ns, int64_t settle_ns, double distance_m) {
  const auto s = StationSamples(samples, station);
  std::vector<double> xs[3];
  for (auto* x : s)
    if (x->host_time_ns >= from_ns && x->host_time_ns <= from_ns + settle_ns)
      for (int k = 0; k < 3; ++k) xs[k].push_back(x->position_m[k]);
  if (xs[0].empty()) {
    // No sample in the settle window: the first sample after from_ns is the reference.
    for (auto* x : s)
      if (x->host_time_ns >= from_ns) {
        for (int k = 0; k < 3; ++k) xs[k].push_back(x->position_m[k]);
        break;
      }
    if (xs[0].empty()) return std::nullopt;
  }
  Vec3 ref;
  for (int k = 0; k < 3; ++k) {
    std::nth_element(xs[k].begin(), xs[k].begin() + xs[k].size() / 2, xs[k].end());
    ref[k] = xs[k][xs[k].size() / 2];
  }
  for (auto* x : s)
    if (x->host_time_ns >= from_ns && (x->position_m - ref).norm() > distance_m) return x->host_time_ns;
  return std::nullopt;
}

std::vector<int> StationsWithRole(const std::map<int, std::string>& rig, const std::string& role) {
  std::vector<int> out;
  for (const auto& [station, r] : rig)
    if (r == role) out.push_back(station);
  return out;
}

}  // namespace closecap::take_input
