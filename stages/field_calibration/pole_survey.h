// The truth of a pole calibration from what the operator knows.
//
// Why: the truth a field correction is fitted against must come from the
// lab's survey, not from the simulator. An operator knows
//   - the transmitter's pose in the floor frame from a tape survey
//     (a few mm, about half a degree),
//   - the nominal grid of pole placements on the floor (each placement lands
//     within a couple of mm of its grid point),
//   - the pole's spacing and the sensors' nominal mounting,
// but not the pole's turn about its own axis at each placement (unless the
// pole is keyed to the grid, then to about a degree) nor how each sensor's
// mount is tilted on the pole (0.5-1.5 deg is typical of a hand-built pole).
//
// Model. The measured orientation of pole sensor k at placement j, expressed
// in the floor frame through the surveyed rotation R_s (A_jk = R_s * q_jk),
// is E(x) * Rz(yaw_j) * S * M_k: the field's rotation error E, the pole's yaw,
// the nominal sensor rotation S and the sensor's mount M_k.
// EstimatePoleSurvey estimates yaw_j and M_k from the raw averages by
// alternating closed-form steps (chordal mean of the mounts, least-squares
// twist of each placement), treating E as noise.
//
// Observability (what the data can and cannot pin; docs/field_calibration.md):
//   - Free yaw: a common twist about the pole axis moves between all yaws and
//     all mounts; fixed by giving the mounts zero mean twist. The field's twist
//     about the pole axis, averaged over a placement's sensors, is absorbed by
//     that placement's yaw, so the orientation correction cannot correct it.
//     The mounts' tilts are observable because the pole turns: a mount's tilt
//     turns with the pole, the field's does not.
//   - Keyed yaw (+- sigma): yaws are estimated with the key as a prior, and a
//     mount's tilt is one parameter with the field's mean rotation at that
//     sensor's height (the pole never turns far enough to separate them). We
//     give it to the mount: the correction then fixes the field's variation
//     over the floor but not its mean at each height, which is safe (a mount
//     tilt taken for field would be applied to every take sensor at that
//     height, making them worse than raw).
//   - The survey's own error (position and rotation of the transmitter) is a
//     rigid transform of the whole truth: the corrected frame is the surveyed
//     transmitter frame, and world_alignment maps it to the floor from the
//     landmark sensors, so the error cancels downstream.
#pragma once

#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/field_calibration/field_calibration.h"

namespace closecap::field_calibration {

struct PoleSurveyOptions {
  Rigid3 world_from_transmitter;          // the tape survey
  Vec3 pole_axis_world = Vec3::UnitZ();   // the pole stands on the floor
  double pole_spacing_m = 0.0;            // between neighbouring sensors
  Quat sensor_rotation_world = Quat::Identity();  // nominal world_from_sensor at yaw 0
  // Free yaw (unknown per placement) or keyed to the grid: yaw 0 +- sigma.
  bool yaw_free = true;
  double yaw_keyed_sigma_rad = 0.0;
  // Orientation noise of one averaged sensor reading that is not explained by
  // yaw and mount (the field's rotation error dominates it: about 1 deg at
  // 1 m from the transmitter); weighs the data against the yaw key.
  double reading_sigma_rad = 1.0 * M_PI / 180.0;
  // Expected field position error at 1 m from the transmitter (it grows with
  // the cube of the distance; FIELD_NOTES: ~16 mm at 1 m) and the placement
  // error: weigh each point in the frame gauge.
  double field_error_at_1m_m = 0.016;
  double placement_sigma_m = 0.002;
  int iterations = 20;
  Status Check() const;
};

// One pole placement: its nominal base in the floor frame and the averaged
// measured pose of each pole sensor, base first.
struct PolePlacement {
  std::string recording;
  Vec3 base_world = Vec3::Zero();
  std::vector<Rigid3> measured;  // transmitter_from_sensor
};

struct PoleSurveyEstimate {
  std::vector<double> yaw_rad;   // per placement
  std::vector<Quat> mount;       // per pole sensor: M_k (sensor_from_mounted, near identity)
  // The frame gauge: rigid fit of the survey's truth to the measured positions
  // (surveyed transmitter frame <- measured transmitter frame).
  Rigid3 surveyed_from_measured;
  // RMS angle between each reading and its modelled rotation, before any field
  // correction: the field's rotation error plus noise.
  double residual_rms_rad = 0.0;
  // The calibration points: true pose in the (surveyed) transmitter frame.
  std::vector<CalibrationPoint> points;
};

Result<PoleSurveyEstimate> EstimatePoleSurvey(const std::vector<PolePlacement>& placements,
                                              const PoleSurveyOptions& options);

// The rotation about `axis` closest (chordal least squares) to sum of rotations
// `r` (each a 3x3): angle = atan2 of the summed antisymmetric and symmetric parts
// in the plane normal to the axis.
double BestTwist(const std::vector<Mat3>& r, const Vec3& axis);

}  // namespace closecap::field_calibration
