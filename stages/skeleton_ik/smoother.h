// Offline smoothing for skeleton_ik (issue 15): takes are solved after the
// recording, so every frame can use its past and its future.
//
// What is smoothed: the measured sensor trajectories, before the per-frame IK.
// Per sensor and per run of consecutive tracker frames, the positions x_t
// minimise
//   sum_t ||x_t - y_t||^2 / sigma_p^2 + sum_t ||x_{t-1} - 2 x_t + x_{t+1}||^2 / (sigma_a dt^2)^2
// (y_t the measurement, absent frames weigh 0): the MAP estimate under the
// LIBERTY's white noise sigma_p and a white-acceleration motion prior sigma_a
// (a smoothing spline; a pentadiagonal solve, O(frames)); the orientations
// the same on their sign-aligned quaternions (then normalised) with sigma_r
// and sigma_alpha. Zero phase: a symmetric smoother has no lag, only the
// attenuation of motion faster than its cut-off, (sigma_p / (sigma_a
// dt^2))^(-1/2) rad/sample (12 Hz with the defaults). The IK then solves
// every smoothed frame as before, so joint limits, rest priors and the
// recovery hold unchanged; the QA residuals stay against the raw samples.
// A light second pass smooths the solved angles the same way (joints below).
//
// Why the sensors and not the joint angles: the noise model is known in
// sensor space (isotropic, white, the same for every sensor), so the weight is
// physics and no per-frame information matrix is needed; the smoothing is
// linear (exact, no relinearisation) and per sensor, which is ~1 % of the IK's
// time; the joint trajectories then follow from the smooth sensors through the
// same deterministic IK. Joint-space smoothing would have to carry the per-frame
// J^T J (the split between two finger flexions is ill-determined, their sum is
// not) through a banded solve 60-120 DOFs wide.
#pragma once

#include <vector>

#include "pipeline/status.h"
#include "stages/skeleton_ik/actor_ik.h"

namespace closecap::actor {

struct SmootherOptions {
  // Smooth the sensor trajectories before the IK (false: per-frame IK on the raw samples).
  bool enabled = true;
  // Tracker frame rate, Hz (the LIBERTY's 240): the frame counter's unit of time.
  double rate_hz = 240.0;
  // Measurement noise per axis: the LIBERTY's 0.71 mm and 0.15 deg (FIELD_NOTES.md, docs/ground_truth.md).
  double position_sigma_m = 0.71e-3;
  double orientation_sigma_rad = 0.15 * M_PI / 180.0;
  // Plausible acceleration of a sensor per axis, RMS over a take: a brisk grasp. A fingertip reaching
  // 0.3 m in 0.5 s with a minimum-jerk profile peaks at 6.9 m/s^2 (2.8 RMS over the move); the sample
  // takes' true fingertip sensors run at 1.4-4.0 m/s^2 RMS per axis (99th percentile 8-20). 4 m/s^2 =
  // 69 um per frame^2 at 240 Hz against 710 um of noise: lambda = 10, cut-off 0.32 rad/sample = 12 Hz.
  // (2 m/s^2 smooths more, but then the fastest 10 % of frames of the full-body takes lose 0.1-0.3 mm of
  // fingertip accuracy: the spline flattens the acceleration peaks.)
  double acceleration_m_s2 = 4.0;
  // Plausible angular acceleration of a sensor per axis, RMS: the same 4 m/s^2 at 5 cm from the rotation
  // (a phalanx closing, a hand turning about the wrist). 2.6 mrad of noise against 1.4 mrad per frame^2:
  // lambda = 1.9.
  double angular_acceleration_rad_s2 = 80.0;
  // Also smooth the solved joint angles and root rotation (per axis, with the orientations' lambda: an angle
  // is as noisy as the sensor orientation that fixes it; the root translation with the positions'; angles
  // clamped onto the limits):
  // a smooth function of smooth sensors has no content above the sensors' cut-off, so what the IK leaves
  // there is its own wobble along the directions the sensors hardly fix (the full-body rig's pelvis pitch
  // against hips and spine, where a warm start does not converge in max_iterations).
  bool joints = true;
  Status Check() const;
};

// The frames with every sensor's trajectory smoothed (same frames, same goals present). Runs of consecutive
// frame numbers are smoothed separately (a gap in the counter is a gap in time); a sensor seen in fewer than
// 3 frames of a run is left as measured. Deterministic, single-threaded.
std::vector<TakeFrame> SmoothSensorTrajectories(const std::vector<TakeFrame>& frames, int sensors,
                                                const SmootherOptions& options);

// The solved joint trajectories smoothed in place (see SmootherOptions::joints); runs as above.
void SmoothJointTrajectories(const skeleton::Skeleton& skeleton, const std::vector<TakeFrame>& frames,
                             const SmootherOptions& options, std::vector<ActorPose>* poses);

// SolveTake on SmoothSensorTrajectories(frames) then SmoothJointTrajectories when options.enabled, else
// SolveTake on the raw frames.
std::vector<ActorPose> SolveTake(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                                 const SmootherOptions& options);

}  // namespace closecap::actor
