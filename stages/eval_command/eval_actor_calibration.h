// actor_calibration/skeleton.yaml and marker_set.yaml against the simulated actor's truth (gt/skeleton.yaml,
// gt/marker_set.yaml), next to the nominal files' error (what skeleton_ik uses without the calibration).
#pragma once

#include <filesystem>
#include <optional>

#include "pipeline/status.h"

namespace closecap::evalreport {

struct ActorCalibrationEval {
  using Figure = std::optional<double>;
  // Over the bones the calibration could estimate (a factor, i.e. qa.json gives no structural `why`): RMS of
  // length minus true length, calibrated and nominal; their count; the same over the bones it reports observed.
  Figure bone_rms_mm, bone_rms_mm_nominal, observed_bone_rms_mm, observed_bone_rms_mm_nominal;
  int bones = 0, observed_bones = 0;
  // Every sensor: RMS distance of its placement (segment_from_sensor translation) from the true one, and the
  // RMS rotation angle, calibrated and nominal.
  Figure sensor_position_rms_mm, sensor_position_rms_mm_nominal, sensor_rotation_rms_deg, sensor_rotation_rms_deg_nominal;
};

// `stage_dir`: database/<session>/actor_calibration; empty figures when it or the truth is absent. The nominal
// lengths and placements come from its qa.json (nominal_mm, nominal_segment_from_sensor).
Result<ActorCalibrationEval> EvalActorCalibration(const std::filesystem::path& stage_dir,
                                                  const std::filesystem::path& gt_dir);

}  // namespace closecap::evalreport
