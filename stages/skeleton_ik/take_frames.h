// Tracker samples of a take -> world-frame sensor goals per frame, for the IK.
// Every sample is field-corrected (when the session has a correction; the
// orientation too unless told not to) and mapped to the world by the shared
// take loader (stages/take_input/take_input.h: LoadTakeSensorInputs,
// CorrectedSample, ToWorld).
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/take_input/take_input.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/skeleton_ik/actor_ik.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::actor {

struct TakeInputOptions {
  // Apply the field correction's orientation field as well as its position field.
  bool correct_orientations = true;
  Status Check() const { return Status::Ok(); }
};

// Frames from world sensor poses, every marker-set sensor in every frame (world_from_sensor[frame][sensor], as
// skeleton::SensorTrajectories gives them), frame i at i / rate_hz: synthetic takes for tests and benchmarks.
std::vector<TakeFrame> TakeFramesFromPoses(const std::vector<std::vector<Rigid3>>& world_from_sensor, double rate_hz = 240.0);

// Groups samples by frame (ascending) and keeps the stations in
// `sensor_of_station`. `where` ("session s01, take t01") prefixes errors; a
// station of the map without any sample in the take is an error naming it.
Result<std::vector<TakeFrame>> BuildTakeFrames(const std::vector<tracker::TrackerSample>& samples,
                                               const std::map<int, int>& sensor_of_station,
                                               const skeleton::MarkerSet& marker_set,
                                               const field_calibration::FieldCorrection* correction,
                                               const Sim3& world_from_magnetic, const TakeInputOptions& options,
                                               const std::string& where);

}  // namespace closecap::actor
