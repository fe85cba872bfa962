// Take figures of the actor (skeleton_ik) and the field correction measured
// along the takes, for `closecap eval` (eval_report.h). Kept apart from
// eval_report.cpp so the object figures and these can change independently.
//
// Actor figures (docs/eval.md):
//   fingertip_rms_mm       every fingertip end site (*Tip) whose distal phalanx carries a sensor in the gt
//                          marker set: FK of skeleton_ik/joints.csv with the skeleton the stage used
//                          (skeleton_ik/skeleton.yaml) vs FK of gt joints.csv with gt/skeleton.yaml, world
//                          frame, over every frame present in both (RMS of 3-D distances).
//   joint_position_rms_mm  the same over the joints the rig observes (end sites excluded): every joint for a rig
//                          with a sensor outside the arms; for a hands-only rig (every gt marker-set sensor below
//                          a shoulder) both hands only: LeftHand/RightHand and their finger joints.
//   joint_angle_rms_deg    the finger joints the marker set constrains (each fingertip sensor's segment and
//                          its finger ancestors, every free axis), estimated vs gt angle.
//   max_penetration_mm     deepest point of the finger bones (5 points per phalanx on the skeleton's bone
//                          line, tips included) inside any object of the take, the object being the gt mesh
//                          placed at object_motion's estimated world_from_object (which is in the
//                          template's frame, the object scan's world: gt mesh -> scan world by the scan's
//                          gt world_from_object); null without object_motion output.
//   jitter_mm              RMS second difference (p[f-1] - 2 p[f] + p[f+1], per tracker frame, 3-D) of the
//                          joints joint_position_rms_mm uses, over every run of three consecutive frame numbers
//                          present in both; gt_jitter_mm the same of the truth over the same frames, and
//                          jitter_ratio = jitter_mm / gt_jitter_mm (the smoother's target: <= 1.2). At 240 Hz
//                          1 mm of second difference is 57.6 m/s^2 of acceleration.
//   fast_fingertip_rms_mm  fingertip_rms_mm over the 10 % of frames where the truth's fastest fingertip moves
//                          most from the previous frame: a smoother that lags or flattens fast motion shows here.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "pipeline/status.h"

namespace closecap::evalreport {

struct ActorTakeFigures {
  std::optional<double> fingertip_rms_mm, joint_position_rms_mm, joint_angle_rms_deg, max_penetration_mm;
  std::optional<double> jitter_mm, gt_jitter_mm, jitter_ratio, fast_fingertip_rms_mm;
  int frames = 0;
};

// take_dir = OUTPUT/database/<session>/takes/<take>; gt_dir = the session's gt/.
// Every figure stays null when skeleton_ik's output is absent.
Result<ActorTakeFigures> EvalTakeActor(const std::filesystem::path& take_dir, const std::filesystem::path& gt_dir,
                                       const std::string& take);

// Raw vs field-corrected tracker samples of every take against the true
// transmitter_from_sensor (gt/recordings/<take>/sensors.csv), every station,
// only samples whose measured position lies inside the calibrated volume.
struct TakeFieldFigures {
  std::optional<double> position_rms_mm_raw, position_rms_mm_corrected, orientation_rms_deg_raw,
      orientation_rms_deg_corrected;
  long inside = 0, outside = 0;
};
// db_session_dir = OUTPUT/database/<session>; null figures without correction.json or tracker.csv.
Result<TakeFieldFigures> EvalFieldAlongTakes(const std::filesystem::path& db_session_dir,
                                             const std::filesystem::path& gt_dir);

}  // namespace closecap::evalreport
