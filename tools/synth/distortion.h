// A static, smooth magnetic distortion field (position AND orientation).
//
// Real AC-tracker error is repeatable in space: it grows with distance from
// the transmitter and near metal (FIELD_NOTES.md). The field here is
//   position error  e(p) = g(d) u(p) + metal bump,
//   rotation error  w(p) = h(d) a(p) + metal bump   (rotation vector, radians),
// with d = |p| the distance from the transmitter, g and h growing as
// near + (ref - near) (d / ref_distance)^exponent, and u, a unit vector fields
// that turn slowly (wavelength_m). Everything is evaluated in the transmitter
// frame (the frame the LIBERTY reports in); the metal centre is given in the
// world and converted once.
#pragma once

#include "pipeline/geometry.h"
#include "tools/synth/scene.h"

namespace closecap::synth {

class DistortionField {
 public:
  DistortionField(const DistortionOptions& options, const Rigid3& world_from_transmitter, uint64_t seed);

  // Error added to a true position p (transmitter frame, metres).
  Vec3 PositionError(const Vec3& p) const;
  // Rotation vector (radians) of the error rotation at p: reported = exp(w) * true.
  Vec3 RotationError(const Vec3& p) const;
  // The pose the tracker would report (before noise) for a true pose.
  Rigid3 Distort(const Rigid3& transmitter_from_sensor) const;

 private:
  double Grow(double near, double ref, double d) const;
  DistortionOptions o_;
  Vec3 metal_center_;  // transmitter frame
  Vec3 k_[4];          // wave vectors
  double phase_[4];
};

}  // namespace closecap::synth
