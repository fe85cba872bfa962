#include "stages/skeleton_ik/smoother.h"

#include <algorithm>
#include <cmath>

namespace closecap::actor {

Status SmootherOptions::Check() const {
  if (!(rate_hz > 0)) return InvalidArgument("skeleton_ik.smoother_rate_hz must be > 0");
  if (!(position_sigma_m > 0) || !(orientation_sigma_rad > 0))
    return InvalidArgument("skeleton_ik smoother noise sigmas (smoother_position_sigma_mm, "
                           "smoother_orientation_sigma_deg) must be > 0");
  if (!(acceleration_m_s2 > 0) || !(angular_acceleration_rad_s2 > 0))
    return InvalidArgument("skeleton_ik smoother accelerations (smoother_acceleration_m_s2, "
                           "smoother_angular_acceleration_rad_s2) must be > 0");
  return Status::Ok();
}

namespace {

// Solves (W + lambda^2 D^T D) x = W y for the 4 columns of y (D: second difference), W = diag(weight).
// A banded (pentadiagonal) Cholesky, O(n); needs >= 2 weighted samples.
void SmoothColumns(const std::vector<double>& weight, double lambda2, std::vector<Eigen::Vector4d>* y) {
  const int n = static_cast<int>(weight.size());
  std::vector<double> d0(n), d1(n, 0.0), d2(n, 0.0);  // A(i,i), A(i,i-1), A(i,i-2)
  for (int i = 0; i < n; ++i) d0[i] = weight[i];
  for (int r = 0; r + 2 < n; ++r) {
    d0[r] += lambda2, d0[r + 1] += 4 * lambda2, d0[r + 2] += lambda2;
    d1[r + 1] -= 2 * lambda2, d1[r + 2] -= 2 * lambda2;
    d2[r + 2] += lambda2;
  }
  std::vector<double> l0(n), l1(n, 0.0), l2(n, 0.0);
  for (int i = 0; i < n; ++i) {
    if (i >= 2) l2[i] = d2[i] / l0[i - 2];
    if (i >= 1) l1[i] = (d1[i] - (i >= 2 ? l2[i] * l1[i - 1] : 0.0)) / l0[i - 1];
    l0[i] = std::sqrt(d0[i] - l1[i] * l1[i] - l2[i] * l2[i]);
  }
  std::vector<Eigen::Vector4d>& v = *y;
  for (int i = 0; i < n; ++i) {
    Eigen::Vector4d z = weight[i] * v[i];
    if (i >= 1) z -= l1[i] * v[i - 1];
    if (i >= 2) z -= l2[i] * v[i - 2];
    v[i] = z / l0[i];
  }
  for (int i = n - 1; i >= 0; --i) {
    Eigen::Vector4d x = v[i];
    if (i + 1 < n) x -= l1[i + 1] * v[i + 1];
    if (i + 2 < n) x -= l2[i + 2] * v[i + 2];
    v[i] = x / l0[i];
  }
}

}  // namespace

std::vector<TakeFrame> SmoothSensorTrajectories(const std::vector<TakeFrame>& frames, int sensors,
                                                const SmootherOptions& o) {
  std::vector<TakeFrame> out = frames;
  const double dt2 = 1.0 / (o.rate_hz * o.rate_hz);
  const double lp = o.position_sigma_m / (o.acceleration_m_s2 * dt2);
  const double lr = o.orientation_sigma_rad / (o.angular_acceleration_rad_s2 * dt2);
  size_t begin = 0;
  while (begin < frames.size()) {
    size_t end = begin + 1;
    while (end < frames.size() && frames[end].frame == frames[end - 1].frame + 1) ++end;
    const int n = static_cast<int>(end - begin);
    for (int s = 0; s < sensors && n >= 3; ++s) {
      std::vector<double> w(n, 0.0);
      std::vector<int> goal(n, -1);
      std::vector<Eigen::Vector4d> pos(n, Eigen::Vector4d::Zero()), rot(n, Eigen::Vector4d::Zero());
      Eigen::Vector4d last_q(1, 0, 0, 0);
      int seen = 0;
      for (int i = 0; i < n; ++i) {
        const auto& goals = frames[begin + i].goals;
        for (size_t g = 0; g < goals.size(); ++g)
          if (goals[g].sensor == s) goal[i] = static_cast<int>(g);
        if (goal[i] < 0) continue;
        const Rigid3& p = goals[goal[i]].world_from_sensor;
        w[i] = 1.0;
        pos[i] << p.translation, 0.0;
        Eigen::Vector4d q(p.rotation.w(), p.rotation.x(), p.rotation.y(), p.rotation.z());
        if (seen > 0 && q.dot(last_q) < 0) q = -q;  // q and -q are the same rotation: keep the path continuous
        rot[i] = last_q = q;
        ++seen;
      }
      if (seen < 3) continue;
      SmoothColumns(w, lp * lp, &pos);
      SmoothColumns(w, lr * lr, &rot);
      for (int i = 0; i < n; ++i) {
        if (goal[i] < 0) continue;
        Rigid3& p = out[begin + i].goals[goal[i]].world_from_sensor;
        p.translation = pos[i].head<3>();
        p.rotation = Quat(rot[i][0], rot[i][1], rot[i][2], rot[i][3]).normalized();
      }
    }
    begin = end;
  }
  return out;
}

void SmoothJointTrajectories(const skeleton::Skeleton& sk, const std::vector<TakeFrame>& frames,
                             const SmootherOptions& o, std::vector<ActorPose>* poses) {
  const double dt2 = 1.0 / (o.rate_hz * o.rate_hz);
  const double l = o.position_sigma_m / (o.acceleration_m_s2 * dt2);
  const double la = o.orientation_sigma_rad / (o.angular_acceleration_rad_s2 * dt2);
  std::vector<std::pair<int, int>> axes;
  for (size_t j = 0; j < sk.joints.size(); ++j)
    for (int a = 0; a < 3; ++a)
      if (sk.joints[j].IsFree(a)) axes.push_back({static_cast<int>(j), a});
  size_t begin = 0;
  while (begin < frames.size() && begin < poses->size()) {
    size_t end = begin + 1;
    while (end < frames.size() && end < poses->size() && frames[end].frame == frames[end - 1].frame + 1) ++end;
    const int n = static_cast<int>(end - begin);
    if (n >= 3) {
      const std::vector<double> w(n, 1.0);
      std::vector<Eigen::Vector4d> v(n);
      // Angles, four axes per solve; clamped back onto the limits (the spline may overshoot a limit the IK
      // held a joint on).
      for (size_t k = 0; k < axes.size(); k += 4) {
        const size_t c = std::min<size_t>(4, axes.size() - k);
        for (int i = 0; i < n; ++i) {
          v[i].setZero();
          for (size_t e = 0; e < c; ++e) v[i][e] = (*poses)[begin + i].angles[axes[k + e].first][axes[k + e].second];
        }
        SmoothColumns(w, la * la, &v);
        for (int i = 0; i < n; ++i)
          for (size_t e = 0; e < c; ++e) {
            const auto& jt = sk.joints[axes[k + e].first];
            const int a = axes[k + e].second;
            (*poses)[begin + i].angles[axes[k + e].first][a] = std::clamp(v[i][e], jt.min_angle[a], jt.max_angle[a]);
          }
      }
      // Root translation and rotation (sign-aligned quaternion).
      for (int i = 0; i < n; ++i) v[i] << (*poses)[begin + i].world_from_root.translation, 0.0;
      SmoothColumns(w, l * l, &v);
      for (int i = 0; i < n; ++i) (*poses)[begin + i].world_from_root.translation = v[i].head<3>();
      Eigen::Vector4d last(1, 0, 0, 0);
      for (int i = 0; i < n; ++i) {
        const Quat& q = (*poses)[begin + i].world_from_root.rotation;
        v[i] << q.w(), q.x(), q.y(), q.z();
        if (i > 0 && v[i].dot(last) < 0) v[i] = -v[i];
        last = v[i];
      }
      SmoothColumns(w, la * la, &v);
      for (int i = 0; i < n; ++i)
        (*poses)[begin + i].world_from_root.rotation = Quat(v[i][0], v[i][1], v[i][2], v[i][3]).normalized();
    }
    begin = end;
  }
}

std::vector<ActorPose> SolveTake(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                                 const SmootherOptions& options) {
  if (!options.enabled) return SolveTake(solver, frames);
  std::vector<ActorPose> poses = SolveTake(
      solver, SmoothSensorTrajectories(frames, static_cast<int>(solver.marker_set().sensors.size()), options));
  if (options.joints) SmoothJointTrajectories(solver.skeleton(), frames, options, &poses);
  return poses;
}

}  // namespace closecap::actor
