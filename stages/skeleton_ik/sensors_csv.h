// The sensor poses CSV of the plain-file commands (`closecap ik`, `closecap actor-calibrate`): the long CSV
// `closecap actor-motion --sensors` writes, one row per sensor per frame,
//   frame,time_s,phase,name,station,x,y,z,qw,qx,qy,qz
// Required: frame, name, x, y, z, qw, qx, qy, qz (world_from_sensor, metres, z-up world). Optional: time_s or
// host_time_ns (else 240 Hz from the frame number), station (checked against the marker set), any other column
// (ignored). Rows with station 0 are objects: counted and ignored. Rows may come in any order.
// Errors (a missing or empty file, a missing column, a cell that is not a number, a name that is no sensor of
// the marker set, a station contradicting it, a sensor twice in a frame, a quaternion not of unit norm, time
// running backwards, no frame left) name the file, line and column; NaN values, frames with every sensor NaN,
// gaps in time and sensors without any sample are warnings.
#pragma once

#include <string>
#include <vector>

#include "pipeline/skeleton/marker_set.h"
#include "pipeline/status.h"
#include "stages/skeleton_ik/actor_ik.h"

namespace closecap::actor {

// What reading SENSORS.csv found besides the frames.
struct SensorFile {
  std::vector<TakeFrame> frames;
  std::vector<std::string> warnings;
  size_t rows = 0, object_rows = 0, dropped_nan = 0, skipped_frames = 0, gaps = 0;
  bool has_time = false;
};

Result<SensorFile> ReadSensorsCsv(const std::string& path, const skeleton::MarkerSet& marker_set);

}  // namespace closecap::actor
