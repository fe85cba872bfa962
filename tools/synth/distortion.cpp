#include "tools/synth/distortion.h"

#include "tools/synth/rng.h"

namespace closecap::synth {

DistortionField::DistortionField(const DistortionOptions& options, const Rigid3& world_from_transmitter,
                                 uint64_t seed)
    : o_(options) {
  metal_center_ = world_from_transmitter.Inverse() * options.metal_center_m;
  Rng rng(seed, "distortion");
  for (int i = 0; i < 4; ++i) {
    Vec3 dir(rng.Normal(), rng.Normal(), rng.Normal());
    k_[i] = dir.normalized() * (2.0 * M_PI / o_.wavelength_m);
    phase_[i] = rng.Uniform(0.0, 2.0 * M_PI);
  }
}

double DistortionField::Grow(double near, double ref, double d) const {
  return near + (ref - near) * std::pow(d / o_.ref_distance_m, o_.exponent);
}

Vec3 DistortionField::PositionError(const Vec3& p) const {
  double d = p.norm();
  Vec3 radial = d > 1e-9 ? Vec3(p / d) : Vec3::UnitX();
  // Turn the radial direction by smooth angles (at most ~50 deg) so the error
  // is neither purely radial nor random.
  double a0 = 0.9 * std::sin(k_[0].dot(p) + phase_[0]);
  double a1 = 0.9 * std::sin(k_[1].dot(p) + phase_[1]);
  Vec3 u = Eigen::AngleAxisd(a0, Vec3::UnitZ()) * (Eigen::AngleAxisd(a1, Vec3::UnitY()) * radial);
  Vec3 e = Grow(o_.position_near_m, o_.position_ref_m, d) * u;
  Vec3 dm = metal_center_ - p;
  double r = o_.metal_radius_m;
  // Gradient-of-Gaussian bump: smooth, zero at the centre, peak at distance r.
  e += o_.metal_position_m * std::sqrt(M_E) * (dm / r) * std::exp(-dm.squaredNorm() / (2 * r * r));
  return e;
}

Vec3 DistortionField::RotationError(const Vec3& p) const {
  double d = p.norm();
  double a2 = 0.9 * std::sin(k_[2].dot(p) + phase_[2]);
  double a3 = 0.8 * std::sin(k_[3].dot(p) + phase_[3]);
  Vec3 axis = Eigen::AngleAxisd(a2, Vec3::UnitZ()) * (Eigen::AngleAxisd(a3, Vec3::UnitY()) * Vec3::UnitX());
  const double deg = M_PI / 180.0;
  Vec3 w = Grow(o_.rotation_near_deg, o_.rotation_ref_deg, d) * deg * axis;
  double r = o_.metal_radius_m;
  double g = std::exp(-(metal_center_ - p).squaredNorm() / (2 * r * r));
  w += o_.metal_rotation_deg * deg * g * Vec3(0.0, 0.6, 0.8);
  return w;
}

Rigid3 DistortionField::Distort(const Rigid3& t) const {
  Vec3 w = RotationError(t.translation);
  double angle = w.norm();
  Quat dq = angle > 1e-15 ? Quat(Eigen::AngleAxisd(angle, w / angle)) : Quat::Identity();
  return Rigid3(dq * t.rotation, t.translation + PositionError(t.translation));
}

}  // namespace closecap::synth
