// Tracker samples of a take -> world-frame sensor goals per frame, for the IK.
// Every sample is field-corrected (when the session has a correction; the
// orientation too unless told not to) and mapped to the world:
//   world_from_sensor = world_from_magnetic (Sim3) * corrected transmitter_from_sensor,
// the Sim3's scale applying to positions only.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/geometry.h"
#include "pipeline/stage.h"
#include "pipeline/status.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/skeleton_ik/actor_ik.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::actor {

struct TakeInputOptions {
  // Apply the field correction's orientation field as well as its position field.
  bool correct_orientations = true;
  Status Check() const { return Status::Ok(); }
};

// world.json's "world_from_magnetic" {scale, quaternion_wxyz, translation_m}.
Result<Sim3> ParseWorldFromMagnetic(const nlohmann::json& world_json, const std::string& source);

// What every take stage that maps tracker samples into the world reads: the
// take's tracker.csv, the session's field correction (optional input) and
// world_from_magnetic from world.json. Errors name the file.
struct TakeSensorInputs {
  std::vector<tracker::TrackerSample> samples;
  std::optional<field_calibration::FieldCorrection> correction;
  Sim3 world_from_magnetic;
};
Result<TakeSensorInputs> LoadTakeSensorInputs(const StageContext& ctx);

// The magnetic (transmitter) pose of a sample, field-corrected when `correction` is given.
Rigid3 CorrectedSample(const tracker::TrackerSample& s, const field_calibration::FieldCorrection* correction,
                       bool correct_orientations);
Rigid3 ToWorld(const Sim3& world_from_magnetic, const Rigid3& magnetic_from_sensor);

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
