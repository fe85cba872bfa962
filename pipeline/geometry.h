// Geometry types shared by every stage.
//
// Naming: a transform is named `a_from_b`; it maps coordinates in frame b to
// frame a, so `a_from_c = a_from_b * b_from_c` reads right. Units are metres
// and radians inside the code; degrees appear only at I/O boundaries.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace closecap {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Quat = Eigen::Quaterniond;

// A rigid transform (rotation + translation), stored as unit quaternion + vector.
struct Rigid3 {
  Quat rotation = Quat::Identity();
  Vec3 translation = Vec3::Zero();

  Rigid3() = default;
  Rigid3(const Quat& q, const Vec3& t) : rotation(q.normalized()), translation(t) {}

  static Rigid3 FromMatrix(const Mat4& m) {
    return Rigid3(Quat(Mat3(m.block<3, 3>(0, 0))), m.block<3, 1>(0, 3));
  }
  Mat4 ToMatrix() const {
    Mat4 m = Mat4::Identity();
    m.block<3, 3>(0, 0) = rotation.toRotationMatrix();
    m.block<3, 1>(0, 3) = translation;
    return m;
  }
  Rigid3 Inverse() const {
    Quat qi = rotation.conjugate();
    return Rigid3(qi, -(qi * translation));
  }
  Vec3 operator*(const Vec3& p) const { return rotation * p + translation; }
  Rigid3 operator*(const Rigid3& o) const {
    return Rigid3(rotation * o.rotation, rotation * o.translation + translation);
  }
};

// A similarity transform: scale * R * p + t (world_from_magnetic may carry scale).
struct Sim3 {
  double scale = 1.0;
  Quat rotation = Quat::Identity();
  Vec3 translation = Vec3::Zero();
  Vec3 operator*(const Vec3& p) const { return scale * (rotation * p) + translation; }
};

// Angle of the rotation between two orientations, in degrees.
inline double RotationErrorDeg(const Quat& a, const Quat& b) {
  double d = std::abs(a.normalized().dot(b.normalized()));
  if (d > 1.0) d = 1.0;
  return 2.0 * std::acos(d) * 180.0 / M_PI;
}

// Spherical interpolation between two rigid transforms (t in [0, 1]).
inline Rigid3 Interpolate(const Rigid3& a, const Rigid3& b, double t) {
  return Rigid3(a.rotation.slerp(t, b.rotation), (1.0 - t) * a.translation + t * b.translation);
}

}  // namespace closecap
