// Deterministic synthetic LIBERTY streams for tests and benchmarks: smooth
// sensor trajectories printed by the formatter. (The full synthetic session
// generator lives elsewhere; this is only a byte-stream source.)
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/liberty/liberty_format.h"

namespace closecap::liberty {

struct SyntheticStreamOptions {
  // Active stations, printed in this order every frame.
  std::vector<int> stations = {1, 2, 3, 4};
  // Number of frames.
  int frames = 240;
  // Frame rate (sets the timestamp step).
  double rate_hz = 240.0;
  // Raw frame count / timestamp of the first frame (set near 2^32 to test rollover).
  uint32_t first_frame_count = 0;
  uint32_t first_timestamp_ms = 0;
  // Seed of the trajectories.
  uint64_t seed = 1;
  Status Check() const;
};

// The ground truth of frame `index` (0-based) of the stream described by `options`.
std::vector<StationState> SyntheticFrame(const SyntheticStreamOptions& options, int index);

// All frames, formatted with `format`.
std::string SyntheticStream(const Format& format, const SyntheticStreamOptions& options);

}  // namespace closecap::liberty
