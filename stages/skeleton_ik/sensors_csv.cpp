#include "stages/skeleton_ik/sensors_csv.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "pipeline/fs.h"

namespace closecap::actor {

namespace fs = std::filesystem;

namespace {

std::vector<std::string> SplitCells(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

std::string SensorNames(const skeleton::MarkerSet& ms) {
  std::string s;
  for (const auto& p : ms.sensors) s += (s.empty() ? "" : ", ") + p.name;
  return s;
}

// A number or NaN (also for an empty cell: a missing value); nullopt for anything else.
std::optional<double> ParseValue(const std::string& cell) {
  if (cell.empty()) return std::nan("");
  char* end = nullptr;
  const double v = std::strtod(cell.c_str(), &end);
  if (end == cell.c_str() || *end != '\0') return std::nullopt;
  if (std::isinf(v)) return std::nullopt;
  return v;
}

}  // namespace

Result<SensorFile> ReadSensorsCsv(const std::string& path, const skeleton::MarkerSet& ms) {
  if (!fs::exists(path)) return NotFound(path + ": no such file (expected the sensor poses CSV)");
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line) || line.find_first_not_of(" \r\t") == std::string::npos)
    return DataLoss(path + ": empty file (expected the header frame,time_s,phase,name,station,x,y,z,qw,qx,qy,qz)");
  if (!line.empty() && line.back() == '\r') line.pop_back();
  const std::vector<std::string> header = SplitCells(line);
  auto col = [&](const std::string& n) {
    auto it = std::find(header.begin(), header.end(), n);
    return it == header.end() ? -1 : static_cast<int>(it - header.begin());
  };
  for (const char* n : {"frame", "name", "x", "y", "z", "qw", "qx", "qy", "qz"})
    if (col(n) < 0) return DataLoss(path + ":1: the header has no column '" + n + "' (header: " + line + ")");
  const int c_frame = col("frame"), c_name = col("name"), c_station = col("station");
  const int c_time = col("time_s"), c_host = col("host_time_ns");
  const int c_pose[7] = {col("x"), col("y"), col("z"), col("qw"), col("qx"), col("qy"), col("qz")};
  const char* pose_names[7] = {"x", "y", "z", "qw", "qx", "qy", "qz"};

  std::map<std::string, int> sensor_of_name;
  for (size_t s = 0; s < ms.sensors.size(); ++s) sensor_of_name[ms.sensors[s].name] = static_cast<int>(s);

  SensorFile out;
  out.has_time = c_time >= 0 || c_host >= 0;
  struct Frame {
    int64_t host_time_ns = 0;
    int first_line = 0;
    bool any_row = false;
    std::vector<SensorGoal> goals;
    std::set<int> seen;
  };
  std::map<uint64_t, Frame> by_frame;
  std::map<int, size_t> samples_of_sensor;
  std::map<uint64_t, std::vector<std::string>> nan_sensors;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    const std::string at = path + ":" + std::to_string(line_no);
    const auto cells = SplitCells(line);
    if (cells.size() != header.size())
      return DataLoss(at + ": " + std::to_string(cells.size()) + " cells, the header has " +
                      std::to_string(header.size()));
    ++out.rows;
    char* end = nullptr;
    const std::string& fc = cells[c_frame];
    const unsigned long long frame = std::strtoull(fc.c_str(), &end, 10);
    if (fc.empty() || *end != '\0' || fc[0] == '-')
      return DataLoss(at + ": column frame: not a frame number: \"" + fc + "\"");
    int station = -1;
    if (c_station >= 0) {
      const std::string& sc = cells[c_station];
      const long v = std::strtol(sc.c_str(), &end, 10);
      if (sc.empty() || *end != '\0' || v < 0) return DataLoss(at + ": column station: not a station number: \"" + sc + "\"");
      station = static_cast<int>(v);
    }
    const std::string& name = cells[c_name];
    auto it = sensor_of_name.find(name);
    if (it == sensor_of_name.end()) {
      if (station == 0) {  // an object's pose (actor-motion writes them with station 0)
        ++out.object_rows;
        continue;
      }
      return InvalidArgument(at + ": column name: '" + name + "'" +
                             (station > 0 ? " (station " + std::to_string(station) + ")" : std::string()) +
                             " names no sensor of marker set " + ms.name + " (sensors: " + SensorNames(ms) +
                             "; objects need station 0)");
    }
    const int sensor = it->second;
    if (station > 0 && station != ms.sensors[sensor].station)
      return InvalidArgument(at + ": column station: sensor " + name + " is station " +
                             std::to_string(ms.sensors[sensor].station) + " in marker set " + ms.name + ", the file says " +
                             std::to_string(station));
    int64_t host_ns = static_cast<int64_t>(std::llround(frame * 1e9 / 240.0));
    if (c_time >= 0 || c_host >= 0) {
      const int c = c_time >= 0 ? c_time : c_host;
      auto v = ParseValue(cells[c]);
      if (!v || !std::isfinite(*v))
        return DataLoss(at + ": column " + header[c] + ": not a finite number: \"" + cells[c] + "\"");
      host_ns = c_time >= 0 ? static_cast<int64_t>(std::llround(*v * 1e9)) : static_cast<int64_t>(std::llround(*v));
    }
    Frame& f = by_frame[frame];
    if (!f.any_row) {
      f.any_row = true;
      f.host_time_ns = host_ns;
      f.first_line = line_no;
    }
    if (!f.seen.insert(sensor).second)
      return DataLoss(at + ": sensor " + name + " appears twice in frame " + std::to_string(frame));
    double v[7];
    bool nan = false;
    for (int k = 0; k < 7; ++k) {
      auto p = ParseValue(cells[c_pose[k]]);
      if (!p) return DataLoss(at + ": column " + pose_names[k] + ": not a number: \"" + cells[c_pose[k]] + "\"");
      v[k] = *p;
      nan = nan || std::isnan(v[k]);
    }
    if (nan) {
      ++out.dropped_nan;
      nan_sensors[frame].push_back(name);
      continue;
    }
    const Quat q(v[3], v[4], v[5], v[6]);
    if (!(std::abs(q.norm() - 1.0) < 1e-3))
      return DataLoss(at + ": the quaternion (qw, qx, qy, qz) of " + name + " has norm " + std::to_string(q.norm()) +
                      ", expected 1");
    f.goals.push_back({sensor, Rigid3(q.normalized(), Vec3(v[0], v[1], v[2]))});
    ++samples_of_sensor[sensor];
  }
  if (by_frame.empty()) return DataLoss(path + ": no data rows after the header");

  // NaN drops, per sensor (a list per frame would flood the terminal on a long take).
  if (out.dropped_nan > 0) {
    std::map<std::string, size_t> per_sensor;
    for (const auto& [fr, names] : nan_sensors)
      for (const auto& n : names) ++per_sensor[n];
    std::string list;
    for (const auto& [n, c] : per_sensor) list += (list.empty() ? "" : ", ") + n + " " + std::to_string(c);
    out.warnings.push_back(std::to_string(out.dropped_nan) + " sensor samples with NaN values dropped from their frame (" +
                           list + "; first in frame " + std::to_string(nan_sensors.begin()->first) + ")");
  }
  for (size_t s = 0; s < ms.sensors.size(); ++s)
    if (!samples_of_sensor.count(static_cast<int>(s)))
      out.warnings.push_back("sensor " + ms.sensors[s].name + " (station " + std::to_string(ms.sensors[s].station) +
                             ") has no valid sample in the file: solved without it");

  // Time must run forwards; the median step is the rate the gaps are judged against.
  std::vector<std::pair<uint64_t, int64_t>> times;
  for (const auto& [fr, f] : by_frame) times.push_back({fr, f.host_time_ns});
  std::vector<double> steps;
  for (size_t i = 1; i < times.size(); ++i) {
    if (times[i].second <= times[i - 1].second)
      return DataLoss(path + ":" + std::to_string(by_frame[times[i].first].first_line) + ": frame " +
                      std::to_string(times[i].first) + " is not later than frame " + std::to_string(times[i - 1].first) +
                      " (time runs backwards or stands still)");
    steps.push_back(static_cast<double>(times[i].second - times[i - 1].second) / (times[i].first - times[i - 1].first));
  }
  double frame_ns = 1e9 / 240.0;
  if (!steps.empty()) {
    std::vector<double> s = steps;
    std::nth_element(s.begin(), s.begin() + s.size() / 2, s.end());
    frame_ns = s[s.size() / 2];
  }
  for (size_t i = 1; i < times.size(); ++i) {
    const uint64_t df = times[i].first - times[i - 1].first;
    const double dt = static_cast<double>(times[i].second - times[i - 1].second);
    if (df > 1 || dt > 1.5 * frame_ns) {
      ++out.gaps;
      const long long missing = df > 1 ? static_cast<long long>(df - 1) : std::llround(dt / frame_ns) - 1;
      char buf[256];
      std::snprintf(buf, sizeof buf, "gap in time between frames %llu and %llu: %.1f ms (%lld frame%s missing; "
                    "a frame is %.2f ms)", static_cast<unsigned long long>(times[i - 1].first),
                    static_cast<unsigned long long>(times[i].first), dt * 1e-6, missing, missing == 1 ? "" : "s",
                    frame_ns * 1e-6);
      out.warnings.push_back(buf);
    }
  }

  for (auto& [fr, f] : by_frame) {
    if (f.goals.empty()) {
      ++out.skipped_frames;
      out.warnings.push_back("frame " + std::to_string(fr) + " (line " + std::to_string(f.first_line) +
                             ") skipped: every sensor in it is NaN");
      continue;
    }
    TakeFrame t;
    t.frame = fr;
    t.host_time_ns = f.host_time_ns;
    t.goals = std::move(f.goals);
    std::sort(t.goals.begin(), t.goals.end(), [](const SensorGoal& a, const SensorGoal& b) { return a.sensor < b.sensor; });
    out.frames.push_back(std::move(t));
  }
  if (out.frames.empty()) return DataLoss(path + ": no frame with a valid sensor pose (every value is NaN)");
  if (!out.has_time) out.warnings.push_back("no time_s or host_time_ns column: 240 Hz assumed from the frame numbers");
  return out;
}

}  // namespace closecap::actor
