#include "pipeline/liberty/liberty_synthetic.h"

#include <cmath>

namespace closecap::liberty {

Status SyntheticStreamOptions::Check() const {
  if (stations.empty()) return InvalidArgument("synthetic LIBERTY stream needs at least one station");
  for (int s : stations)
    if (s < 1 || s > kMaxStation) return InvalidArgument("station " + std::to_string(s) + " not in 1..16");
  if (frames < 0) return InvalidArgument("frames must be >= 0");
  if (!(rate_hz > 0)) return InvalidArgument("rate_hz must be > 0");
  return Status::Ok();
}

namespace {
// A small deterministic hash -> [0, 1), so that every (seed, station) has its own motion.
double Unit(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  x ^= x >> 31;
  return static_cast<double>(x >> 11) * (1.0 / 9007199254740992.0);
}
}  // namespace

std::vector<StationState> SyntheticFrame(const SyntheticStreamOptions& o, int index) {
  std::vector<StationState> out;
  out.reserve(o.stations.size());
  const double t = index / o.rate_hz;
  for (int st : o.stations) {
    uint64_t k = o.seed * 1000003ull + static_cast<uint64_t>(st) * 7919ull;
    StationState s;
    s.station = st;
    // Sensors move within ~0.6 m of the transmitter, on Lissajous-like paths.
    for (int i = 0; i < 3; ++i) {
      double c = (Unit(k + i) - 0.5) * 0.8;
      double a = 0.05 + 0.2 * Unit(k + 10 + i);
      double f = 0.2 + 1.5 * Unit(k + 20 + i);
      double ph = 6.283185307179586 * Unit(k + 30 + i);
      s.position_m[i] = c + a * std::sin(6.283185307179586 * f * t + ph);
    }
    double az = 170.0 * std::sin(0.7 * t + 6.28 * Unit(k + 40));
    double el = 80.0 * std::sin(0.5 * t + 6.28 * Unit(k + 41));
    double roll = 170.0 * std::sin(0.9 * t + 6.28 * Unit(k + 42));
    s.orientation = QuatFromAzElRollDeg(az, el, roll);
    if (s.orientation.w() < 0) s.orientation.coeffs() *= -1.0;
    s.frame_count = o.first_frame_count + static_cast<uint32_t>(index);
    s.timestamp_ms = o.first_timestamp_ms +
                     static_cast<uint32_t>(std::llround(index * 1000.0 / o.rate_hz));
    s.stylus = (index / 100 + st) % 2;
    s.distortion = (index / 50 + st) % 3;
    s.sync = (index / 30) % 2;
    out.push_back(s);
  }
  return out;
}

std::string SyntheticStream(const Format& format, const SyntheticStreamOptions& options) {
  std::string out;
  for (int i = 0; i < options.frames; ++i) AppendFrame(format, SyntheticFrame(options, i), &out);
  return out;
}

}  // namespace closecap::liberty
