// Per-actor calibration (issue 15): from a range-of-motion recording of the
// actor wearing the take rig, estimate the actor's bone lengths and every
// sensor's placement on its segment, starting from the nominal skeleton and
// marker-set files. The paper did this by hand in MotionBuilder; without it
// the IK carries the files' morphology error (bones 5-10 %, sensors 3 mm /
// 5 deg on the samples) into every fingertip.
//
// One joint maximum-a-posteriori problem (Ceres) over
//   - per selected frame: the root (6) and every joint angle of the chains the
//     sensors hang on, within the joint limits;
//   - per bone (a joint's offset from its parent on a sensor's chain): a length
//     factor, bounded to [1 - max_bone_change, 1 + max_bone_change], with a
//     Gaussian prior around 1 (bone_sigma: how far an actor differs from the
//     file);
//   - per sensor: a translation (3) and rotation (3) added to its nominal
//     segment_from_sensor, with Gaussian priors (the marker set's stated
//     placement tolerance);
// against the sensors' measured world poses (whitened by the tracker's noise
// after field correction, Huber loss for outliers; a second pass weights each
// sensor by its own residual when that is larger, so a sensor far from the
// transmitter, with millimetres of field error left, does not bend the bones
// next to it), plus the IK's rest priors
// on the per-frame angles (the same redundant directions a hands-only rig
// cannot see: the arms and spine). Initialised from the per-frame IK with the
// nominal actor.
//
// Observability: the posterior standard deviation of every length factor and
// sensor offset (Ceres covariance at the solution) against its prior's: a
// ratio near 1 says the data did not pin the parameter and the prior holds it
// (reported per parameter, with the reason when it is structural: an end site
// has no sensor beyond it, an arm bone of a hands-only rig is traded against
// the free root).
#pragma once

#include <array>
#include <string>

#include <nlohmann/json.hpp>
#include <vector>

#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"
#include "stages/skeleton_ik/actor_ik.h"

namespace closecap::actor {

struct ActorCalibrationOptions {
  // Frames of the range-of-motion recording used, spread evenly over it (the
  // solve is over ~(6 + joints x 2) unknowns per frame).
  int max_frames = 160;
  // Prior on a bone's length factor, 1 sigma (actors differ from a nominal file by 5-10 %).
  double bone_sigma = 0.07;
  // A length factor stays within 1 +- this.
  double max_bone_change = 0.3;
  // Prior on a sensor's placement, 1 sigma per axis: a sensor taped to its segment sits within about 3 mm and
  // 5 deg of the marker set's placement, i.e. uniform over +-3 mm / +-5 deg, sigma = bound / sqrt(3).
  double sensor_position_sigma_m = 0.0017;
  double sensor_rotation_sigma_deg = 2.9;
  // Measurement noise, 1 sigma per axis, after field correction: LIBERTY 0.71 mm / 0.15 deg plus what the
  // field correction leaves (~1 mm / 0.3 deg in the calibrated volume).
  double position_noise_m = 0.0012;
  double orientation_noise_deg = 0.35;
  // Huber threshold on whitened residuals (sigmas).
  double huber_sigmas = 3.0;
  int max_iterations = 100;  // the sample sessions converge in 76-79
  // A parameter whose posterior sigma is above this fraction of its prior's is reported as held by the prior.
  double observed_ratio = 0.5;
  Status Check() const;
};

struct BoneEstimate {
  std::string joint;          // the bone ends at this joint (its offset from the parent)
  double nominal_m = 0, estimate_m = 0;
  double factor = 1, factor_sigma = 0, prior_sigma = 0;
  std::string status;         // "observed" | "weak" | "prior" (with `why`)
  std::string why;
};

struct SensorEstimate {
  std::string name;
  int station = 0;
  Rigid3 nominal_segment_from_sensor;       // the marker set's placement
  Vec3 delta_translation_m = Vec3::Zero();  // segment frame
  double delta_rotation_deg = 0;
  double position_sigma_m = 0, rotation_sigma_deg = 0;  // posterior, largest axis
  std::string status;
};

struct ActorCalibrationResult {
  skeleton::Skeleton skeleton;     // calibrated (offsets scaled)
  skeleton::MarkerSet marker_set;  // calibrated (placements moved), bound to `skeleton`
  std::vector<BoneEstimate> bones;
  std::vector<SensorEstimate> sensors;
  int frames_used = 0;
  long goals_outside_calibrated_volume = 0;  // left out by the caller (the stage), for the QA
  // RMS sensor residual over the used frames, nominal actor (per-frame IK) vs calibrated (joint solve).
  double position_rms_before_m = 0, position_rms_after_m = 0;
  double orientation_rms_before_deg = 0, orientation_rms_after_deg = 0;
  std::vector<std::array<double, 2>> sensor_residual_mm_deg;  // per marker-set sensor, after: 3-D RMS mm, deg
  std::string solver_report;       // Ceres BriefReport (of the last pass)
  bool covariance_ok = false;
};

// `frames`: the range-of-motion recording's sensor goals in the world (BuildTakeFrames); `ik` the skeleton_ik
// options (their rest priors are used here too); `nominal_root` for a hands-only rig (EstimateNominalRoot).
Result<ActorCalibrationResult> CalibrateActor(const skeleton::Skeleton& nominal_skeleton,
                                              const skeleton::MarkerSet& nominal_marker_set,
                                              const std::vector<TakeFrame>& frames, const ActorIkOptions& ik,
                                              const std::optional<Rigid3>& nominal_root,
                                              const ActorCalibrationOptions& options);

// qa.json of a calibration: residuals before/after, every bone (nominal, estimate, factor, sigmas, status, why)
// and sensor (placement change, sigmas, status, nominal placement, residual); the caller adds where it came from.
nlohmann::json ActorCalibrationQa(const ActorCalibrationResult& result);
// qa.svg: every bone's length factor with its +-1 sigma bar, coloured by status.
std::string RenderBonesSvg(const ActorCalibrationResult& result, const std::string& title_prefix);

}  // namespace closecap::actor
