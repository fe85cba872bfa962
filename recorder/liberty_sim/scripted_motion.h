// The smooth motion closecap-liberty-sim plays when no pose file is given.
// A pure function of (station, frame count, rate), so a test can recompute the
// ground truth of any record it parses back without a log from the simulator.
#pragma once

#include <cmath>
#include <cstdint>

#include "pipeline/geometry.h"
#include "pipeline/liberty/liberty_format.h"

namespace closecap::liberty_sim {

struct ScriptedPose {
  Vec3 position_m;
  Quat orientation;  // transmitter_from_sensor
};

// Each station moves on its own Lissajous curve (about 5-15 cm amplitude, well
// inside the +X hemisphere) and turns with azimuth/elevation/roll sweeps that
// stay clear of the elevation = +-90 deg gimbal lock.
inline ScriptedPose ScriptedMotion(int station, uint64_t frame_count, double rate_hz) {
  const double t = static_cast<double>(frame_count) / rate_hz;
  const double s = static_cast<double>(station);
  ScriptedPose p;
  p.position_m = Vec3(0.30 + 0.02 * s + 0.10 * std::sin(0.9 * t + 0.4 * s),
                      -0.20 + 0.025 * s + 0.15 * std::cos(0.7 * t + 0.3 * s),
                      0.05 * std::sin(1.3 * t + s) - 0.01 * s);
  const double az_deg = 170.0 * std::sin(0.5 * t + 0.2 * s);
  const double el_deg = 60.0 * std::sin(0.8 * t + 0.5 * s);
  const double roll_deg = 175.0 * std::cos(0.6 * t + 0.7 * s);
  p.orientation = liberty::QuatFromAzElRollDeg(az_deg, el_deg, roll_deg).normalized();
  return p;
}

}  // namespace closecap::liberty_sim
