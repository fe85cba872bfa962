// Tracker samples of a take in the world frame, shared by every take stage that
// maps sensor samples into the world (template_alignment, skeleton_ik,
// object_motion). A sample is field-corrected (when the session has a
// correction; its orientation only when asked) and mapped to the world:
//   world_from_sensor = world_from_magnetic (Sim3) * corrected transmitter_from_sensor,
// the Sim3's scale applying to positions only.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/geometry.h"
#include "pipeline/stage.h"
#include "pipeline/status.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/tracker_import/tracker_import.h"

namespace closecap::take_input {

// world.json's "world_from_magnetic" {scale, quaternion_wxyz, translation_m}.
Result<Sim3> ParseWorldFromMagnetic(const nlohmann::json& world_json, const std::string& source);

// What a take stage reads to map its tracker samples into the world: the take's
// tracker.csv (input "tracker_import/tracker.csv"), the session's field
// correction (optional input "field_calibration/correction.json") and
// world_from_magnetic ("world_alignment/world.json"). Errors name the file.
struct TakeSensorInputs {
  std::vector<tracker::TrackerSample> samples;
  std::optional<field_calibration::FieldCorrection> correction;
  Sim3 world_from_magnetic;
  const field_calibration::FieldCorrection* Correction() const { return correction ? &*correction : nullptr; }
};
Result<TakeSensorInputs> LoadTakeSensorInputs(const StageContext& ctx);
// The same without the tracker samples (`samples` empty): for a session stage that imports its own recording.
Result<TakeSensorInputs> LoadSensorFrameInputs(const StageContext& ctx);

// The magnetic (transmitter) pose of a sample, field-corrected when `correction` is given.
Rigid3 CorrectedSample(const tracker::TrackerSample& s, const field_calibration::FieldCorrection* correction,
                       bool correct_orientations);
Rigid3 CorrectedPose(const Rigid3& measured, const field_calibration::FieldCorrection* correction,
                     bool correct_orientations);
Rigid3 ToWorld(const Sim3& world_from_magnetic, const Rigid3& magnetic_from_sensor);

// The samples of one station, sorted by host time.
std::vector<const tracker::TrackerSample*> StationSamples(const std::vector<tracker::TrackerSample>& samples,
                                                          int station);

// transmitter_from_sensor of one station at host time t_ns (uncorrected): the
// robust average of the samples within [t_ns - before_ns, t_ns + after_ns]
// (>= 3 of them), else linear/slerp interpolation between the two samples around
// t_ns (clamped at the ends). `how` says which ("average of 24 samples", ...).
Result<Rigid3> SensorPoseAt(const std::vector<tracker::TrackerSample>& samples, int station, int64_t t_ns,
                            int64_t before_ns, int64_t after_ns, std::string* how);

// The host time at which a station first moves: the time of the first sample
// after `from_ns` farther than `distance_m` (transmitter frame, uncorrected)
// from the station's reference position, the per-axis median of its samples in
// [from_ns, from_ns + settle_ns] (so one noisy sample does not set it).
// nullopt when it never moves (or has no sample after from_ns).
std::optional<int64_t> MotionStartNs(const std::vector<tracker::TrackerSample>& samples, int station,
                                     int64_t from_ns, int64_t settle_ns, double distance_m);

// The stations of the rig whose role is `role` (session config rig: station -> role).
std::vector<int> StationsWithRole(const std::map<int, std::string>& rig, const std::string& role);

}  // namespace closecap::take_input
