#include "stages/tracker_import/tracker_import.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "pipeline/liberty/liberty_format.h"
#include "pipeline/liberty/liberty_parser.h"
#include "pipeline/session/session.h"

namespace closecap::tracker {

namespace fs = std::filesystem;

Status ImportOptions::Check() const {
  if (!(latency_ms >= 0 && latency_ms < 100)) return InvalidArgument("latency_ms must be in [0, 100)");
  if (!(envelope_quantile >= 0 && envelope_quantile < 0.5)) return InvalidArgument("envelope_quantile must be in [0, 0.5)");
  return Status::Ok();
}

namespace {

class Collector : public liberty::Sink {
 public:
  void OnFrame(const liberty::Frame& f) override { frames.push_back(f); }
  void OnEvent(const liberty::Event& e) override {
    if (events.size() < 100) events.push_back(e.message);
  }
  std::vector<liberty::Frame> frames;
  std::vector<std::string> events;
};

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  size_t k = static_cast<size_t>(q * (v.size() - 1));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

}  // namespace

Status ImportRecording(const fs::path& session_dir, const std::string& label, const ImportOptions& options,
                       std::vector<TrackerSample>* samples, ImportReport* report) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  CLOSECAP_ASSIGN_OR_RETURN(session::Session ses, session::ReadSessionYaml(session::SessionYamlPath(session_dir)));
  const session::Recording* rec = ses.FindRecording(label);
  if (!rec) return NotFound(session::SessionYamlPath(session_dir).string() + ": no recording '" + label + "'");
  if (!ses.liberty) return NotFound(session::SessionYamlPath(session_dir).string() + ": no LIBERTY device entry");
  const std::string where = session::SessionYamlPath(session_dir).string() + ": session " + ses.id + ", recording '" +
                            label + "'";
  // An item list without orientation, or commands that disagree with units/items, would import every sample
  // with a wrong scale or an identity orientation: refuse (docs/session_format.md).
  if (Status cfg = liberty::CheckRecordedConfiguration(ses.liberty->commands, ses.liberty->units, ses.liberty->items,
                                                       ses.liberty->rate_hz);
      !cfg.ok())
    return InvalidArgument(where + ": devices.liberty: " + cfg.message());
  report->recording_complete = rec->complete;
  report->warnings.clear();
  CLOSECAP_RETURN_IF_ERROR(session::CheckRecordingFiles(session_dir, *rec, session::kCheckLiberty, &report->warnings));

  liberty::ParserOptions po;
  po.items = ses.liberty->items;
  po.units = ses.liberty->units == "in" ? liberty::Units::kInches : liberty::Units::kCentimetres;
  po.rate_hz = ses.liberty->rate_hz;
  fs::path txt = session::LibertyTxtPath(session_dir, label);
  po.source_name = txt.string();
  Collector col;
  CLOSECAP_ASSIGN_OR_RETURN(liberty::Stats stats, liberty::ParseFile(txt, po, &col));
  CLOSECAP_ASSIGN_OR_RETURN(session::IdxFile idx, session::ReadIdx(session::LibertyIdxPath(session_dir, label)));
  if (col.frames.size() < 2) return DataLoss(txt.string() + ": fewer than 2 tracker frames");
  if (idx.entries.empty()) return DataLoss(session::LibertyIdxPath(session_dir, label).string() + ": no entries");

  // Chunk time of each frame's last byte (the next frame's first byte - 1).
  uint64_t file_size = stats.bytes;
  size_t n = col.frames.size();
  std::vector<double> x(n), y(n);
  for (size_t i = 0; i < n; ++i) {
    uint64_t last = i + 1 < n ? col.frames[i + 1].samples.front().byte_offset - 1 : file_size - 1;
    int64_t c = session::ChunkOfByte(idx.entries, last);
    if (c < 0) c = 0;
    x[i] = static_cast<double>(col.frames[i].frame - col.frames[0].frame);
    y[i] = static_cast<double>(idx.entries[c].host_monotonic_ns - idx.entries[0].host_monotonic_ns) * 1e-6;  // ms
  }
  // Lower envelope: least squares, then refit on the least-delayed points
  // (lowest residuals) a few times, so bursts of late chunks neither tilt nor
  // lift the line; finally shift it to the envelope quantile.
  std::vector<size_t> use(n);
  for (size_t i = 0; i < n; ++i) use[i] = i;
  double slope = 1000.0 / po.rate_hz, icpt = 0;
  std::vector<double> res(n);
  for (int iter = 0; iter < 4; ++iter) {
    double mx = 0, my = 0;
    for (size_t i : use) mx += x[i], my += y[i];
    mx /= use.size(), my /= use.size();
    double sxx = 0, sxy = 0;
    for (size_t i : use) sxx += (x[i] - mx) * (x[i] - mx), sxy += (x[i] - mx) * (y[i] - my);
    if (sxx > 0) slope = sxy / sxx;
    icpt = my - slope * mx;
    for (size_t i = 0; i < n; ++i) res[i] = y[i] - (icpt + slope * x[i]);
    double cut = Quantile(res, 0.25);
    std::vector<size_t> next;
    for (size_t i = 0; i < n; ++i)
      if (res[i] <= cut) next.push_back(i);
    if (next.size() < 10) break;
    use.swap(next);
  }
  double shift = Quantile(res, options.envelope_quantile);
  double offset = icpt + shift - options.latency_ms;
  for (double& r : res) r -= shift;
  report->clock_residual_p50_ms = Quantile(res, 0.5);
  report->clock_residual_p99_ms = Quantile(res, 0.99);
  report->rate_hz = slope > 0 ? 1000.0 / slope : 0;

  samples->clear();
  int64_t t0 = idx.entries[0].host_monotonic_ns;
  for (size_t i = 0; i < n; ++i) {
    int64_t t = t0 + static_cast<int64_t>(std::llround((offset + slope * x[i]) * 1e6));
    for (const auto& s : col.frames[i].samples) {
      if (!s.has_orientation)
        return DataLoss(where + ": " + txt.string() + " line " + std::to_string(s.line) + ": station " +
                        std::to_string(s.station) + " has no orientation");
      TrackerSample ts;
      ts.frame = s.frame;
      ts.station = s.station;
      ts.host_time_ns = t;
      ts.position_m = s.position_m;
      ts.orientation = s.orientation;
      samples->push_back(ts);
    }
  }
  report->frames = n;
  report->samples = samples->size();
  report->bad_records = stats.bad_records;
  report->gaps = stats.gaps;
  report->missing_frames = stats.missing_frames;
  report->duplicates = stats.duplicate_frames;
  for (int s = 1; s <= 16; ++s)
    if (stats.station_mask & (1u << s)) report->stations.push_back(s);
  report->events = col.events;
  return Status::Ok();
}

std::string FormatTrackerCsv(const std::vector<TrackerSample>& samples) {
  std::string out = "frame,station,host_time_ns,x,y,z,qw,qx,qy,qz\n";
  out.reserve(samples.size() * 96);
  char buf[256];
  for (const auto& s : samples) {
    // 9 significant digits: well below the device's printed precision.
    int len = std::snprintf(buf, sizeof buf, "%llu,%d,%lld,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n",
                            static_cast<unsigned long long>(s.frame), s.station, static_cast<long long>(s.host_time_ns),
                            s.position_m.x(), s.position_m.y(), s.position_m.z(), s.orientation.w(),
                            s.orientation.x(), s.orientation.y(), s.orientation.z());
    out.append(buf, static_cast<size_t>(len));
  }
  return out;
}

Result<std::vector<TrackerSample>> ParseTrackerCsv(const std::string& text, const std::string& file_name) {
  std::vector<TrackerSample> out;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line_no == 1) {
      if (line != "frame,station,host_time_ns,x,y,z,qw,qx,qy,qz")
        return DataLoss(file_name + ":1: unexpected header '" + line + "'");
      continue;
    }
    if (line.empty()) continue;
    TrackerSample s;
    unsigned long long f = 0;
    long long t = 0;
    double v[7];
    if (std::sscanf(line.c_str(), "%llu,%d,%lld,%lf,%lf,%lf,%lf,%lf,%lf,%lf", &f, &s.station, &t, &v[0], &v[1], &v[2],
                    &v[3], &v[4], &v[5], &v[6]) != 10)
      return DataLoss(file_name + ":" + std::to_string(line_no) + ": expected 10 comma-separated values");
    s.frame = f;
    s.host_time_ns = t;
    s.position_m = Vec3(v[0], v[1], v[2]);
    s.orientation = Quat(v[3], v[4], v[5], v[6]);
    out.push_back(s);
  }
  return out;
}

}  // namespace closecap::tracker
