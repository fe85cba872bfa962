#include "stages/skeleton_ik/actor_ik.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <sstream>

namespace closecap::actor {

using skeleton::Joint;
using skeleton::JointAngles;
using skeleton::MarkerSet;
using skeleton::Skeleton;

Status ActorIkOptions::Check() const {
  if (max_iterations < 1) return InvalidArgument("skeleton_ik.max_iterations must be >= 1");
  if (first_frame_iterations < 1) return InvalidArgument("skeleton_ik.first_frame_iterations must be >= 1");
  if (!(metres_per_radian > 0)) return InvalidArgument("skeleton_ik.metres_per_radian must be > 0");
  if (!(body_prior_m_per_rad >= 0) || !(spine_prior_m_per_rad >= 0) || !(finger_prior_m_per_rad >= 0))
    return InvalidArgument("skeleton_ik priors must be >= 0");
  if (!(damping_m_per_rad > 0)) return InvalidArgument("skeleton_ik.damping_m_per_rad must be > 0");
  if (!(step_tolerance_rad > 0)) return InvalidArgument("skeleton_ik.step_tolerance_rad must be > 0");
  if (!(cost_tolerance >= 0) || !(cost_tolerance < 1))
    return InvalidArgument("skeleton_ik.cost_tolerance must be in [0, 1)");
  if (!(body_sensor_weight > 0)) return InvalidArgument("skeleton_ik.body_sensor_weight must be > 0");
  if (!(temporal_prior_m_per_rad >= 0)) return InvalidArgument("skeleton_ik.temporal_prior_m_per_rad must be >= 0");
  if (!(recovery_residual_m > 0)) return InvalidArgument("skeleton_ik.recovery_residual_mm must be > 0");
  if (!(recovery_gain_m >= 0)) return InvalidArgument("skeleton_ik.recovery_gain_mm must be >= 0");
  if (recovery_retry_frames < 1) return InvalidArgument("skeleton_ik.recovery_retry_frames must be >= 1");
  if (!(root_translation_prior > 0) || !(root_rotation_prior_m_per_rad > 0))
    return InvalidArgument("skeleton_ik root priors must be > 0");
  return Status::Ok();
}

namespace {

bool IsFinger(const std::string& n) {
  for (const char* f : {"HandThumb", "HandIndex", "HandMiddle", "HandRing", "HandPinky"})
    if (n.find(f) != std::string::npos) return true;
  return false;
}
bool IsSpine(const std::string& n) {
  return n == "Hips" || n == "Spine" || n == "Spine1" || n == "Spine2";
}

Mat3 AxisRot(int axis, double a) {
  return Mat3(Eigen::AngleAxisd(a, Vec3::Unit(axis)));
}

// Rotation vector of a quaternion, angle in [0, pi].
Vec3 LogQuat(Quat q) {
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2.0 * v;
  return (2.0 * std::atan2(s, q.w()) / s) * v;
}

// Forward kinematics keeping what the Jacobian needs.
struct Fk {
  std::vector<Mat3> rot;   // world_from_joint rotation
  std::vector<Vec3> pos;   // world_from_joint translation
  std::vector<Mat3> axis_frames;  // per joint 3 partial rotations (flattened 3 per joint)
};

void RunFk(const Skeleton& sk, const Rigid3& root, const JointAngles& q, Fk* fk) {
  const size_t n = sk.joints.size();
  fk->rot.resize(n);
  fk->pos.resize(n);
  fk->axis_frames.resize(3 * n);
  const Mat3 root_r = root.rotation.toRotationMatrix();
  for (size_t i = 0; i < n; ++i) {
    const Joint& jt = sk.joints[i];
    const Mat3& pr = jt.parent < 0 ? root_r : fk->rot[jt.parent];
    const Vec3& pt = jt.parent < 0 ? root.translation : fk->pos[jt.parent];
    Mat3 m = pr * jt.orient.toRotationMatrix();
    fk->pos[i] = pt + pr * jt.offset;
    for (int k = 0; k < 3; ++k) {
      fk->axis_frames[3 * i + k] = m;
      const int a = jt.rotation_order[k];
      m = m * AxisRot(a, q[i][a]);
    }
    fk->rot[i] = m;
  }
}

}  // namespace

bool ActorSolver::RootUnobservable(const Skeleton& sk, const MarkerSet& ms) {
  for (const auto& s : ms.sensors) {
    bool in_arm = false;
    for (int j = s.joint; j >= 0 && j < static_cast<int>(sk.joints.size()); j = sk.joints[j].parent)
      if (sk.joints[j].name.find("Shoulder") != std::string::npos) in_arm = true;
    if (!in_arm) return false;
  }
  return true;
}

Result<ActorSolver> ActorSolver::Create(const Skeleton& sk, const MarkerSet& ms,
                                        const std::optional<Rigid3>& fixed_root, const ActorIkOptions& options,
                                        const std::optional<Rigid3>& nominal_root) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  if (ms.sensors.empty()) return InvalidArgument("marker set " + ms.name + " has no sensors");
  for (const auto& s : ms.sensors)
    if (s.joint < 0 || s.joint >= static_cast<int>(sk.joints.size()))
      return FailedPrecondition("marker set " + ms.name + " is not bound to skeleton " + sk.name);
  ActorSolver solver;
  solver.skeleton_ = sk;
  solver.marker_set_ = ms;
  solver.fixed_root_ = fixed_root;
  solver.options_ = options;
  const int n = static_cast<int>(sk.joints.size());
  // ancestor-or-self sets per sensor
  std::vector<std::vector<char>> chain(ms.sensors.size(), std::vector<char>(n, 0));
  std::vector<char> relevant(n, 0);
  for (size_t s = 0; s < ms.sensors.size(); ++s)
    for (int j = ms.sensors[s].joint; j >= 0; j = sk.joints[j].parent) chain[s][j] = relevant[j] = 1;
  solver.sensor_weight_.assign(ms.sensors.size(), 1.0);
  for (size_t s = 0; s < ms.sensors.size(); ++s) {
    bool in_arm = false;
    for (int j = ms.sensors[s].joint; j >= 0; j = sk.joints[j].parent)
      if (sk.joints[j].name.find("Shoulder") != std::string::npos) in_arm = true;
    if (!in_arm) solver.sensor_weight_[s] = options.body_sensor_weight;
  }
  if (!fixed_root) {
    // The root is observable only through a sensor outside both arms.
    bool body = false;
    for (size_t s = 0; s < ms.sensors.size(); ++s) {
      bool in_arm = false;
      for (int j = ms.sensors[s].joint; j >= 0; j = sk.joints[j].parent)
        if (sk.joints[j].name.find("Shoulder") != std::string::npos) in_arm = true;
      body = body || !in_arm;
    }
    if (!body && nominal_root) {
      solver.nominal_root_ = nominal_root;
    } else if (!body)
      return FailedPrecondition("marker set " + ms.name +
                                " has no sensor on the torso, pelvis, head or legs, so the actor's root (Hips) pose "
                                "is unobservable: give skeleton_ik the option world_from_root "
                                "[x, y, z, qw, qx, qy, qz] (the pelvis pose in the world) or a nominal root "
                                "(EstimateNominalRoot)");
    for (int a = 0; a < 6; ++a) {
      const double prior = !solver.nominal_root_ ? 0.0
                           : a < 3               ? options.root_translation_prior
                                                 : options.root_rotation_prior_m_per_rad;
      solver.dofs_.push_back({-1, a, prior});
      std::vector<char> aff(ms.sensors.size(), 1);
      solver.affects_.push_back(aff);
    }
  }
  for (int j = 0; j < n; ++j) {
    const Joint& jt = sk.joints[j];
    // The root joint's own angles duplicate world_from_root (free) or the pelvis pose given (fixed).
    if (jt.end_site || !relevant[j] || jt.parent < 0) continue;
    const double prior = IsFinger(jt.name) ? options.finger_prior_m_per_rad
                         : IsSpine(jt.name) ? options.spine_prior_m_per_rad
                                            : options.body_prior_m_per_rad;
    for (int a = 0; a < 3; ++a) {
      if (!jt.IsFree(a)) continue;
      solver.dofs_.push_back({j, a, prior});
      std::vector<char> aff(ms.sensors.size(), 0);
      for (size_t s = 0; s < ms.sensors.size(); ++s) aff[s] = chain[s][j];
      solver.affects_.push_back(aff);
    }
  }
  // Sparse structure: each sensor's chain (ascending DOF index = root, then joints parents first), each DOF's
  // row in the packed factor. All chains through a DOF share the prefix before it (the path to the root is
  // unique), so that prefix is the DOF's whole coupling.
  const int m = static_cast<int>(solver.dofs_.size());
  solver.chains_.assign(ms.sensors.size(), {});
  for (int k = 0; k < m; ++k) {
    Dof& d = solver.dofs_[k];
    if (d.joint >= 0) {
      const Joint& jt = sk.joints[d.joint];
      while (jt.rotation_order[d.slot] != d.axis) ++d.slot;
    }
    for (size_t s = 0; s < ms.sensors.size(); ++s)
      if (solver.affects_[k][s]) {
        if (d.chain < 0) {
          d.chain = static_cast<int>(s);
          d.depth = static_cast<int>(solver.chains_[s].size());
        }
        solver.chains_[s].push_back(k);
      }
  }
  for (int k = 0; k < m; ++k) {
    solver.dofs_[k].row = solver.packed_size_;
    solver.packed_size_ += solver.dofs_[k].depth + 1;
  }
  solver.joint_dof_.assign(n, -1);
  for (int k = m - 1; k >= 0; --k)
    if (solver.dofs_[k].joint >= 0) solver.joint_dof_[solver.dofs_[k].joint] = k;
  for (int j = 0; j < n; ++j)
    if (relevant[j]) solver.fk_joints_.push_back(j);
  return solver;
}

std::vector<std::string> ActorSolver::SolvedJoints() const {
  std::vector<std::string> out;
  for (const Dof& d : dofs_)
    if (d.joint >= 0 && (out.empty() || out.back() != skeleton_.joints[d.joint].name))
      out.push_back(skeleton_.joints[d.joint].name);
  return out;
}

ActorPose ActorSolver::InitialPose(const std::vector<SensorGoal>& goals) const {
  ActorPose p;
  p.angles = skeleton_.ZeroAngles();
  // Rest, but 10 % of the range away from any limit: a joint starting on its limit (a straight knee or elbow,
  // a straight finger) is frozen by the active set when the first step pushes outwards and the solve can end
  // in the mirror-image local minimum.
  for (const Dof& d : dofs_) {
    if (d.joint < 0) continue;
    const Joint& jt = skeleton_.joints[d.joint];
    const double margin = 0.1 * (jt.max_angle[d.axis] - jt.min_angle[d.axis]);
    p.angles[d.joint][d.axis] = std::clamp(0.0, jt.min_angle[d.axis] + margin, jt.max_angle[d.axis] - margin);
  }
  if (fixed_root_ || nominal_root_) {
    p.world_from_root = fixed_root_ ? *fixed_root_ : *nominal_root_;
    return p;
  }
  std::vector<Rigid3> rest = skeleton::ForwardKinematics(skeleton_, Rigid3(), skeleton_.ZeroAngles());
  int best = -1, best_depth = 1 << 30;
  for (const SensorGoal& g : goals) {
    int depth = 0;
    bool in_arm = false;
    for (int j = marker_set_.sensors[g.sensor].joint; j >= 0; j = skeleton_.joints[j].parent, ++depth)
      if (skeleton_.joints[j].name.find("Shoulder") != std::string::npos) in_arm = true;
    if (in_arm) depth += 1000;
    if (depth < best_depth) {
      best_depth = depth;
      best = static_cast<int>(&g - goals.data());
    }
  }
  if (best >= 0) {
    const auto& s = marker_set_.sensors[goals[best].sensor];
    const Rigid3 root_from_sensor = rest[s.joint] * s.segment_from_sensor;
    p.world_from_root = goals[best].world_from_sensor * root_from_sensor.Inverse();
  }
  return p;
}

namespace {

// x * R_axis(a) for a local axis rotation: only two columns change.
inline void RotateLocal(Mat3* m, int axis, double a) {
  if (a == 0.0) return;
  const double c = std::cos(a), s = std::sin(a);
  const int i = (axis + 1) % 3, j = (axis + 2) % 3;
  const Vec3 ci = m->col(i), cj = m->col(j);
  m->col(i) = c * ci + s * cj;
  m->col(j) = c * cj - s * ci;
}

}  // namespace

// The sparse solver's per-frame state: FK of one pose, reused between attempts (swapped, never copied).
struct ActorSolver::FkState {
  std::vector<Mat3> rot;         // world_from_joint rotation, per joint (FK joints only)
  std::vector<Vec3> pos;         // world_from_joint translation
  std::vector<Vec3> axis;        // per DOF: its world rotation axis (root translation: the world axis)
  std::vector<Vec3> sensor_pos;  // per goal: predicted sensor position
  Eigen::VectorXd r;             // residuals, 6 per goal
};

ActorPose ActorSolver::Solve(const std::vector<SensorGoal>& goals, const ActorPose& initial, int max_iterations,
                             bool temporal) const {
  if (options_.dense_reference) return SolveDense(goals, initial, max_iterations, temporal);
  const Skeleton& sk = skeleton_;
  const int m = static_cast<int>(dofs_.size());
  const int ng = static_cast<int>(goals.size());
  const double wr = options_.use_orientations ? options_.metres_per_radian : 0.0;
  ActorPose cur = initial;
  skeleton::ClampToLimits(sk, &cur.angles);
  // The previous frame's angles per DOF (temporal prior) and the current ones.
  Eigen::VectorXd previous(m), q(m);
  for (int k = 0; k < m; ++k) {
    const Dof& d = dofs_[k];
    previous[k] = q[k] = d.joint >= 0 ? cur.angles[d.joint][d.axis] : 0.0;
  }
  const double tw2 = temporal ? options_.temporal_prior_m_per_rad * options_.temporal_prior_m_per_rad : 0.0;
  std::vector<Quat> seg_rot(marker_set_.sensors.size());
  for (size_t s = 0; s < seg_rot.size(); ++s) seg_rot[s] = marker_set_.sensors[s].segment_from_sensor.rotation;

  FkState a_state, b_state;
  for (FkState* st : {&a_state, &b_state}) {
    st->rot.resize(sk.joints.size());
    st->pos.resize(sk.joints.size());
    st->axis.resize(m);
    st->sensor_pos.resize(ng);
    st->r.resize(6 * ng);
  }
  FkState* fk = &a_state;
  FkState* trial_fk = &b_state;

  // Cost of `p` (angles `qv` for the DOFs); fills `st`.
  auto evaluate = [&](const ActorPose& p, const Eigen::VectorXd& qv, FkState* st) {
    const Mat3 root_r = p.world_from_root.rotation.toRotationMatrix();
    for (int j : fk_joints_) {
      const Joint& jt = sk.joints[j];
      const Mat3& pr = jt.parent < 0 ? root_r : st->rot[jt.parent];
      const Vec3& pt = jt.parent < 0 ? p.world_from_root.translation : st->pos[jt.parent];
      Mat3 mj = pr * jt.orient.toRotationMatrix();
      st->pos[j] = pt + pr * jt.offset;
      const int first = joint_dof_[j];
      for (int slot = 0; slot < 3; ++slot) {
        const int ax = jt.rotation_order[slot];
        if (first >= 0)
          for (int k = first; k < m && dofs_[k].joint == j; ++k)
            if (dofs_[k].slot == slot) st->axis[k] = mj.col(ax);
        RotateLocal(&mj, ax, p.angles[j][ax]);
      }
      st->rot[j] = mj;
    }
    for (int k = 0; k < m && dofs_[k].joint < 0; ++k) st->axis[k] = Vec3::Unit(dofs_[k].axis % 3);
    for (int g = 0; g < ng; ++g) {
      const auto& s = marker_set_.sensors[goals[g].sensor];
      const Mat3& R = st->rot[s.joint];
      const Vec3 ps = st->pos[s.joint] + R * s.segment_from_sensor.translation;
      const Quat qs = Quat(R) * seg_rot[goals[g].sensor];
      st->sensor_pos[g] = ps;
      const double w = sensor_weight_[goals[g].sensor];
      st->r.segment<3>(6 * g) = w * (goals[g].world_from_sensor.translation - ps);
      st->r.segment<3>(6 * g + 3) = w * wr * LogQuat(goals[g].world_from_sensor.rotation * qs.conjugate());
    }
    double cost = st->r.squaredNorm() + RootPriorCost(p);
    for (int k = 0; k < m; ++k) {
      const Dof& d = dofs_[k];
      if (d.joint < 0) continue;
      const double v = qv[k], dv = v - previous[k];
      cost += d.prior * d.prior * v * v + tw2 * dv * dv;
    }
    return cost;
  };

  double cost = evaluate(cur, q, fk);
  double lambda = options_.damping_m_per_rad;
  // Packed lower-triangular normal equations: row k holds H(k, chain prefix) then H(k, k).
  std::vector<double> jtj(packed_size_), h(packed_size_);
  Eigen::VectorXd jtr(m), g(m), dq(m), trial_q(m);
  std::vector<Eigen::Matrix<double, 6, 1>> col;
  std::vector<char> frozen(m);
  ActorPose trial = cur;
  int it = 0;
  for (; it < max_iterations && m > 0; ++it) {
    // J^T J and J^T r, sensor by sensor over its chain only.
    std::fill(jtj.begin(), jtj.end(), 0.0);
    jtr.setZero();
    for (int gi = 0; gi < ng; ++gi) {
      const int s = goals[gi].sensor;
      const std::vector<int>& chain = chains_[s];
      const int n = static_cast<int>(chain.size());
      const double w = sensor_weight_[s];
      col.resize(std::max<size_t>(col.size(), n));
      const Vec3& ps = fk->sensor_pos[gi];
      for (int i = 0; i < n; ++i) {
        const Dof& d = dofs_[chain[i]];
        const Vec3& u = fk->axis[chain[i]];
        if (d.joint < 0 && d.axis < 3) {
          col[i] << w * u, Vec3::Zero();
        } else {
          const Vec3& o = d.joint < 0 ? cur.world_from_root.translation : fk->pos[d.joint];
          col[i] << w * u.cross(ps - o), (w * wr) * u;
        }
      }
      const auto rg = fk->r.segment<6>(6 * gi);
      for (int i = 0; i < n; ++i) {
        double* row = &jtj[dofs_[chain[i]].row];
        for (int j = 0; j <= i; ++j) row[j] += col[i].dot(col[j]);
        jtr[chain[i]] += col[i].dot(rg);
      }
    }
    Vec3 root_dt = Vec3::Zero(), root_dw = Vec3::Zero();
    if (nominal_root_) {
      root_dt = cur.world_from_root.translation - nominal_root_->translation;
      root_dw = LogQuat(cur.world_from_root.rotation * nominal_root_->rotation.conjugate());
    }
    bool accepted = false;
    for (int attempt = 0; attempt < 8 && !accepted; ++attempt) {
      // Active set: an axis on a limit that the step would push further out is frozen.
      std::fill(frozen.begin(), frozen.end(), 0);
      for (int pass = 0; pass < 4; ++pass) {
        h = jtj;
        for (int k = 0; k < m; ++k) {
          const Dof& d = dofs_[k];
          double* row = &h[d.row];
          row[d.depth] += lambda * lambda + d.prior * d.prior + (d.joint >= 0 ? tw2 : 0.0);
          g[k] = jtr[k];
          if (d.joint >= 0)
            g[k] -= d.prior * d.prior * q[k] + tw2 * (q[k] - previous[k]);
          else if (nominal_root_)
            g[k] -= d.prior * d.prior * (d.axis < 3 ? root_dt[d.axis] : root_dw[d.axis - 3]);
          if (frozen[k]) {
            std::fill(row, row + d.depth, 0.0);
            row[d.depth] = 1.0;
            g[k] = 0.0;
          } else {
            const int* prefix = chains_[d.chain].data();
            for (int i = 0; i < d.depth; ++i)
              if (frozen[prefix[i]]) row[i] = 0.0;
          }
        }
        // LDL^T without fill-in, deepest DOF first (see the header).
        for (int k = m - 1; k >= 0; --k) {
          const Dof& d = dofs_[k];
          double* row = &h[d.row];
          const double dk = row[d.depth];
          const int* prefix = chains_[d.chain].data();
          for (int i = 0; i < d.depth; ++i) {
            const double f = row[i] / dk;
            if (f == 0.0) continue;
            double* arow = &h[dofs_[prefix[i]].row];  // its prefix is prefix[0..i)
            for (int j = 0; j <= i; ++j) arow[j] -= f * row[j];
            g[prefix[i]] -= f * g[k];
          }
          for (int i = 0; i < d.depth; ++i) row[i] /= dk;
        }
        for (int k = 0; k < m; ++k) {
          const Dof& d = dofs_[k];
          const double* row = &h[d.row];
          const int* prefix = chains_[d.chain].data();
          double x = g[k] / row[d.depth];
          for (int i = 0; i < d.depth; ++i) x -= row[i] * dq[prefix[i]];
          dq[k] = x;
        }
        bool froze = false;
        for (int k = 0; k < m; ++k) {
          const Dof& d = dofs_[k];
          if (d.joint < 0 || frozen[k]) continue;
          const Joint& jt = sk.joints[d.joint];
          if ((q[k] <= jt.min_angle[d.axis] + 1e-9 && dq[k] < 0) || (q[k] >= jt.max_angle[d.axis] - 1e-9 && dq[k] > 0)) {
            frozen[k] = 1;
            froze = true;
          }
        }
        if (!froze) break;
      }
      const double mx = dq.cwiseAbs().maxCoeff();
      if (mx > 0.5) dq *= 0.5 / mx;
      // Apply: angles projected onto their limits, the root rotation as a world-frame increment.
      trial.world_from_root = cur.world_from_root;
      trial.angles = cur.angles;
      Vec3 dt = Vec3::Zero(), dw = Vec3::Zero();
      double moved = 0;  // largest applied change (after the projection), radians
      for (int k = 0; k < m; ++k) {
        const Dof& d = dofs_[k];
        if (d.joint < 0) {
          (d.axis < 3 ? dt[d.axis] : dw[d.axis - 3]) += dq[k];
          moved = std::max(moved, std::abs(dq[k]));
          continue;
        }
        const Joint& jt = sk.joints[d.joint];
        const double v = std::clamp(q[k] + dq[k], jt.min_angle[d.axis], jt.max_angle[d.axis]);
        moved = std::max(moved, std::abs(v - q[k]));
        trial_q[k] = v;
        trial.angles[d.joint][d.axis] = v;
      }
      if (dw.norm() > 0)
        trial.world_from_root.rotation =
            (Quat(Eigen::AngleAxisd(dw.norm(), dw.normalized())) * trial.world_from_root.rotation).normalized();
      trial.world_from_root.translation += dt;
      const double tc = evaluate(trial, trial_q, trial_fk);
      if (tc < cost) {
        std::swap(cur.angles, trial.angles);
        cur.world_from_root = trial.world_from_root;
        for (int k = 0; k < m; ++k)
          if (dofs_[k].joint >= 0) q[k] = trial_q[k];
        std::swap(fk, trial_fk);
        accepted = true;
        // Converged when the applied step is below the tolerance (a DOF pushed into its limit does not count:
        // the projection took its step back) or the cost falls by less than cost_tolerance of itself.
        const bool small = moved < options_.step_tolerance_rad || cost - tc < options_.cost_tolerance * cost + 1e-14;
        cost = tc;
        lambda = std::max(lambda / 3.0, 1e-6);
        if (small) it = max_iterations;
      } else {
        lambda *= 4.0;
      }
    }
    if (!accepted) break;
  }
  cur.iterations = std::min(it, max_iterations);
  return cur;
}

ActorPose ActorSolver::SolveDense(const std::vector<SensorGoal>& goals, const ActorPose& initial, int max_iterations,
                                  bool temporal) const {
  const Skeleton& sk = skeleton_;
  const int m = static_cast<int>(dofs_.size());
  const int rows = 6 * static_cast<int>(goals.size());
  const double wr = options_.use_orientations ? options_.metres_per_radian : 0.0;
  ActorPose cur = initial;
  skeleton::ClampToLimits(sk, &cur.angles);
  const JointAngles previous = cur.angles;
  const double tw2 = temporal ? options_.temporal_prior_m_per_rad * options_.temporal_prior_m_per_rad : 0.0;
  Fk fk;
  Eigen::VectorXd r(rows);
  std::vector<Vec3> sensor_pos(goals.size());

  auto evaluate = [&](const ActorPose& p, Eigen::VectorXd* res) {
    RunFk(sk, p.world_from_root, p.angles, &fk);
    double cost = 0;
    for (size_t g = 0; g < goals.size(); ++g) {
      const auto& s = marker_set_.sensors[goals[g].sensor];
      const Mat3& R = fk.rot[s.joint];
      const Vec3 ps = fk.pos[s.joint] + R * s.segment_from_sensor.translation;
      const Quat qs(R * s.segment_from_sensor.rotation.toRotationMatrix());
      sensor_pos[g] = ps;
      const double w = sensor_weight_[goals[g].sensor];
      res->segment<3>(6 * g) = w * (goals[g].world_from_sensor.translation - ps);
      res->segment<3>(6 * g + 3) = w * wr * LogQuat(goals[g].world_from_sensor.rotation * qs.conjugate());
    }
    cost = res->squaredNorm() + RootPriorCost(p);
    for (const Dof& d : dofs_)
      if (d.joint >= 0) {
        const double v = p.angles[d.joint][d.axis], dv = v - previous[d.joint][d.axis];
        cost += d.prior * d.prior * v * v + tw2 * dv * dv;
      }
    return cost;
  };
  auto apply = [&](const ActorPose& p, const Eigen::VectorXd& dq) {
    ActorPose t = p;
    Vec3 dt = Vec3::Zero(), dw = Vec3::Zero();
    for (int k = 0; k < m; ++k) {
      const Dof& d = dofs_[k];
      if (d.joint < 0) {
        (d.axis < 3 ? dt[d.axis] : dw[d.axis - 3]) += dq[k];
      } else {
        t.angles[d.joint][d.axis] += dq[k];
      }
    }
    if (dw.norm() > 0) t.world_from_root.rotation = (Quat(Eigen::AngleAxisd(dw.norm(), dw.normalized())) *
                                                     t.world_from_root.rotation).normalized();
    t.world_from_root.translation += dt;
    skeleton::ClampToLimits(sk, &t.angles);
    return t;
  };

  double cost = evaluate(cur, &r);
  double lambda = options_.damping_m_per_rad;
  Eigen::MatrixXd jac(rows, m);
  Eigen::VectorXd trial_r(rows);
  int it = 0;
  for (; it < max_iterations && m > 0; ++it) {
    // Jacobian of the predicted sensor poses (fk/sensor_pos are those of `cur`).
    jac.setZero();
    for (int k = 0; k < m; ++k) {
      const Dof& d = dofs_[k];
      Vec3 u, o;
      bool translation = false;
      if (d.joint < 0) {
        translation = d.axis < 3;
        u = Vec3::Unit(d.axis % 3);
        o = cur.world_from_root.translation;
      } else {
        const Joint& jt = sk.joints[d.joint];
        int slot = 0;
        while (jt.rotation_order[slot] != d.axis) ++slot;
        u = fk.axis_frames[3 * d.joint + slot].col(d.axis);
        o = fk.pos[d.joint];
      }
      for (size_t g = 0; g < goals.size(); ++g) {
        if (!affects_[k][goals[g].sensor]) continue;
        const double w = sensor_weight_[goals[g].sensor];
        if (translation) {
          jac.block<3, 1>(6 * g, k) = w * u;
        } else {
          jac.block<3, 1>(6 * g, k) = w * u.cross(sensor_pos[g] - o);
          jac.block<3, 1>(6 * g + 3, k) = w * wr * u;
        }
      }
    }
    const Eigen::MatrixXd jtj = jac.transpose() * jac;
    const Eigen::VectorXd jtr = jac.transpose() * r;
    // Root prior residual (hands-only rig), d/d(root DOF) = identity per axis (small-angle for rotation).
    Vec3 root_dt = Vec3::Zero(), root_dw = Vec3::Zero();
    if (nominal_root_) {
      root_dt = cur.world_from_root.translation - nominal_root_->translation;
      root_dw = LogQuat(cur.world_from_root.rotation * nominal_root_->rotation.conjugate());
    }
    bool accepted = false;
    Eigen::VectorXd dq(m);
    for (int attempt = 0; attempt < 8 && !accepted; ++attempt) {
      // Active set: an axis on a limit that the step would push further out is frozen.
      std::vector<char> frozen(m, 0);
      for (int pass = 0; pass < 4; ++pass) {
        Eigen::MatrixXd h = jtj;
        Eigen::VectorXd g = jtr;
        for (int k = 0; k < m; ++k) {
          const Dof& d = dofs_[k];
          h(k, k) += lambda * lambda + d.prior * d.prior + (d.joint >= 0 ? tw2 : 0.0);
          if (d.joint >= 0)
            g[k] -= d.prior * d.prior * cur.angles[d.joint][d.axis] +
                    tw2 * (cur.angles[d.joint][d.axis] - previous[d.joint][d.axis]);
          else if (nominal_root_)
            g[k] -= d.prior * d.prior * (d.axis < 3 ? root_dt[d.axis] : root_dw[d.axis - 3]);
          if (frozen[k]) {
            h.row(k).setZero();
            h.col(k).setZero();
            h(k, k) = 1.0;
            g[k] = 0.0;
          }
        }
        dq = h.ldlt().solve(g);
        bool froze = false;
        for (int k = 0; k < m; ++k) {
          const Dof& d = dofs_[k];
          if (d.joint < 0 || frozen[k]) continue;
          const Joint& jt = sk.joints[d.joint];
          const double v = cur.angles[d.joint][d.axis];
          if ((v <= jt.min_angle[d.axis] + 1e-9 && dq[k] < 0) || (v >= jt.max_angle[d.axis] - 1e-9 && dq[k] > 0)) {
            frozen[k] = 1;
            froze = true;
          }
        }
        if (!froze) break;
      }
      const double mx = dq.cwiseAbs().maxCoeff();
      if (mx > 0.5) dq *= 0.5 / mx;
      ActorPose trial = apply(cur, dq);
      Fk keep = fk;
      std::vector<Vec3> keep_pos = sensor_pos;
      const double tc = evaluate(trial, &trial_r);
      if (tc < cost) {
        cur = trial;
        r = trial_r;
        accepted = true;
        const bool small = dq.cwiseAbs().maxCoeff() < options_.step_tolerance_rad || cost - tc < 1e-9 * cost + 1e-14;
        cost = tc;
        lambda = std::max(lambda / 3.0, 1e-6);
        if (small) {
          it = max_iterations;  // converged
        }
      } else {
        fk = std::move(keep);
        sensor_pos = std::move(keep_pos);
        lambda *= 4.0;
      }
    }
    if (!accepted) break;
  }
  cur.iterations = std::min(it, max_iterations);
  return cur;
}

double ActorSolver::Cost(const std::vector<SensorGoal>& goals, const ActorPose& pose) const {
  const double wr = options_.use_orientations ? options_.metres_per_radian : 0.0;
  double cost = 0;
  for (const SensorResidual& r : Residuals(goals, pose))
    cost += sensor_weight_[r.sensor] * sensor_weight_[r.sensor] *
            (r.position_m * r.position_m + wr * wr * r.orientation_rad * r.orientation_rad);
  for (const Dof& d : dofs_)
    if (d.joint >= 0) cost += d.prior * d.prior * pose.angles[d.joint][d.axis] * pose.angles[d.joint][d.axis];
  return cost + RootPriorCost(pose);
}

double ActorSolver::RootPriorCost(const ActorPose& pose) const {
  if (!nominal_root_) return 0.0;
  const double wt = options_.root_translation_prior, wr = options_.root_rotation_prior_m_per_rad;
  return wt * wt * (pose.world_from_root.translation - nominal_root_->translation).squaredNorm() +
         wr * wr * LogQuat(pose.world_from_root.rotation * nominal_root_->rotation.conjugate()).squaredNorm();
}

Result<Rigid3> EstimateNominalRoot(const Skeleton& sk, const MarkerSet& ms, const std::vector<TakeFrame>& frames) {
  const Vec3 up_w = Vec3::UnitZ();
  auto horizontal = [&](Vec3 v) { return Vec3(v - v.dot(up_w) * up_w); };
  // Per side: hand-back sensor (segment <Side>Hand) and that side's fingertip sensors (segment <Side>Hand*).
  Vec3 back_sum[2] = {Vec3::Zero(), Vec3::Zero()};
  long back_n[2] = {0, 0};
  Vec3 finger_dir = Vec3::Zero();
  for (const TakeFrame& f : frames) {
    const Vec3* back[2] = {nullptr, nullptr};
    for (const SensorGoal& g : f.goals) {
      const std::string& seg = sk.joints[ms.sensors[g.sensor].joint].name;
      for (int side = 0; side < 2; ++side)
        if (seg == (side == 0 ? "LeftHand" : "RightHand")) {
          back[side] = &g.world_from_sensor.translation;
          back_sum[side] += g.world_from_sensor.translation;
          ++back_n[side];
        }
    }
    for (const SensorGoal& g : f.goals) {
      const std::string& seg = sk.joints[ms.sensors[g.sensor].joint].name;
      for (int side = 0; side < 2; ++side) {
        const std::string prefix = side == 0 ? "LeftHand" : "RightHand";
        if (back[side] && seg.size() > prefix.size() && seg.compare(0, prefix.size(), prefix) == 0)
          finger_dir += horizontal(g.world_from_sensor.translation - *back[side]).normalized();
      }
    }
  }
  if (back_n[0] + back_n[1] == 0)
    return FailedPrecondition("marker set " + ms.name +
                              ": no hand-back sensor (segment LeftHand/RightHand) measured in the take, so the actor's "
                              "root cannot be estimated; give skeleton_ik the option world_from_root");
  Vec3 hands = Vec3::Zero();
  for (int side = 0; side < 2; ++side)
    if (back_n[side]) hands += back_sum[side] / back_n[side];
  hands /= (back_n[0] && back_n[1]) ? 2.0 : 1.0;
  Vec3 forward_w = Vec3::Zero();
  if (back_n[0] && back_n[1]) {
    const Vec3 lateral = horizontal(back_sum[0] / back_n[0] - back_sum[1] / back_n[1]);
    if (lateral.norm() > 0.03) forward_w += lateral.normalized().cross(up_w);
  }
  if (finger_dir.norm() > 1e-6) forward_w += finger_dir.normalized();
  if (forward_w.norm() < 1e-6) forward_w = Vec3::UnitX();
  forward_w = horizontal(forward_w).normalized();
  const Vec3 left_w = up_w.cross(forward_w);

  // The skeleton's own axes and arm lengths at rest (root at identity).
  const auto rest = skeleton::ForwardKinematics(sk, Rigid3(), sk.ZeroAngles());
  auto pos = [&](const char* n) -> Result<Vec3> {
    const int j = sk.Find(n);
    if (j < 0) return FailedPrecondition("skeleton " + sk.name + " has no joint " + n + " (needed to place the root)");
    return rest[j].translation;
  };
  CLOSECAP_ASSIGN_OR_RETURN(Vec3 head, pos("Head"));
  CLOSECAP_ASSIGN_OR_RETURN(Vec3 l_arm, pos("LeftArm"));
  CLOSECAP_ASSIGN_OR_RETURN(Vec3 r_arm, pos("RightArm"));
  CLOSECAP_ASSIGN_OR_RETURN(Vec3 l_fore, pos("LeftForeArm"));
  CLOSECAP_ASSIGN_OR_RETURN(Vec3 l_hand, pos("LeftHand"));
  const Vec3 root_pos = rest[0].translation;
  const Vec3 up_r = (head - root_pos).normalized();
  const Vec3 left_r = (l_arm - r_arm - (l_arm - r_arm).dot(up_r) * up_r).normalized();
  const Vec3 fwd_r = left_r.cross(up_r);
  const double upper = (l_fore - l_arm).norm(), fore = (l_hand - l_fore).norm();
  // Nominal manipulation pose: upper arms hanging, elbows at the sides, forearms 45 deg above horizontal.
  const Vec3 hands_r = 0.5 * (l_arm + r_arm) + fwd_r * (fore * M_SQRT1_2) - up_r * (upper - fore * M_SQRT1_2);
  Mat3 world_axes, root_axes;
  world_axes << forward_w, left_w, up_w;
  root_axes << fwd_r, left_r, up_r;
  const Mat3 world_from_root = world_axes * root_axes.transpose();
  const Quat q(world_from_root);
  return Rigid3(q.normalized(), hands - world_from_root * hands_r);
}

Result<std::optional<Rigid3>> NominalRootIfUnobservable(const Skeleton& sk, const MarkerSet& ms,
                                                        const std::vector<TakeFrame>& frames) {
  if (!ActorSolver::RootUnobservable(sk, ms)) return std::optional<Rigid3>();
  CLOSECAP_ASSIGN_OR_RETURN(Rigid3 root, EstimateNominalRoot(sk, ms, frames));
  return std::optional<Rigid3>(root);
}

ActorPose ActorSolver::SolveCold(const std::vector<SensorGoal>& goals) const {
  std::vector<SensorGoal> body;
  for (const SensorGoal& g : goals)
    if (!IsFinger(skeleton_.joints[marker_set_.sensors[g.sensor].joint].name)) body.push_back(g);
  if (body.empty()) body = goals;
  const int n = options_.first_frame_iterations;
  // Seeds for the arms (a solve from the T-pose to hands hanging at the sides can end with the spine bent to
  // its limit instead): T-pose, arms down, arms forward; elbows a little bent. The best after the body solve wins.
  const ActorPose base = InitialPose(goals);
  ActorPose best;
  double best_cost = std::numeric_limits<double>::infinity();
  int spent = 0;
  for (int seed = 0; seed < 3; ++seed) {
    ActorPose p = base;
    auto set = [&](const char* joint, int axis, double v) {
      const int j = skeleton_.Find(joint);
      if (j < 0) return;
      const Joint& jt = skeleton_.joints[j];
      p.angles[j][axis] = std::clamp(v, jt.min_angle[axis], jt.max_angle[axis]);
    };
    if (seed == 1) {
      set("LeftArm", 2, -1.3), set("RightArm", 2, 1.3), set("LeftForeArm", 1, -0.3), set("RightForeArm", 1, 0.3);
    } else if (seed == 2) {
      set("LeftArm", 1, -1.3), set("RightArm", 1, 1.3), set("LeftForeArm", 1, -0.8), set("RightForeArm", 1, 0.8);
    }
    p = Solve(body, p, n / 2, false);
    spent += p.iterations;
    const double c = Cost(body, p);
    if (c < best_cost) best_cost = c, best = p;
  }
  ActorPose out = Solve(goals, best, n, false);
  out.iterations += spent;
  return out;
}

std::vector<SensorResidual> ActorSolver::Residuals(const std::vector<SensorGoal>& goals, const ActorPose& pose) const {
  std::vector<Rigid3> fk = skeleton::ForwardKinematics(skeleton_, pose.world_from_root, pose.angles);
  std::vector<SensorResidual> out;
  for (const SensorGoal& g : goals) {
    const auto& s = marker_set_.sensors[g.sensor];
    const Rigid3 pred = fk[s.joint] * s.segment_from_sensor;
    out.push_back({g.sensor, (pred.translation - g.world_from_sensor.translation).norm(),
                   LogQuat(g.world_from_sensor.rotation * pred.rotation.conjugate()).norm()});
  }
  return out;
}

std::vector<ActorPose> SolveTake(const ActorSolver& solver, const std::vector<TakeFrame>& frames) {
  std::vector<ActorPose> out;
  out.reserve(frames.size());
  const ActorIkOptions& o = solver.options();
  long last_futile = std::numeric_limits<long>::min() / 2;  // frame of the last cold start that lost
  double previous_worst = std::numeric_limits<double>::infinity();  // worst residual of the previous frame
  for (size_t i = 0; i < frames.size(); ++i) {
    if (i == 0) {
      out.push_back(solver.SolveCold(frames[i].goals));
    } else {
      ActorPose p = solver.Solve(frames[i].goals, out.back(), o.max_iterations);
      // Recovery: a warm start carried from a wrong local minimum (or a jump in the data) leaves a large
      // residual; a cold start decides then.
      double worst = 0;
      for (const SensorResidual& r : solver.Residuals(frames[i].goals, p)) worst = std::max(worst, r.position_m);
      if (o.dense_reference) {
        // The pre-issue-15 rule: every such frame, and the lower cost wins.
        if (worst > o.recovery_residual_m) {
          ActorPose c = solver.SolveCold(frames[i].goals);
          if (solver.Cost(frames[i].goals, c) < solver.Cost(frames[i].goals, p)) {
            c.iterations += p.iterations;
            p = c;
          }
        }
      } else if (worst > o.recovery_residual_m &&
                 (worst > 1.5 * previous_worst || static_cast<long>(i) - last_futile >= o.recovery_retry_frames)) {
        ActorPose c = solver.SolveCold(frames[i].goals);
        if (solver.Cost(frames[i].goals, c) < solver.Cost(frames[i].goals, p) - o.recovery_gain_m * o.recovery_gain_m) {
          c.iterations += p.iterations;
          p = c;
          worst = 0;
          for (const SensorResidual& r : solver.Residuals(frames[i].goals, p)) worst = std::max(worst, r.position_m);
        } else {
          p.iterations += c.iterations;
          last_futile = static_cast<long>(i);
        }
      }
      previous_worst = worst;
      out.push_back(p);
    }
  }
  return out;
}

Result<std::map<int, int>> StationsToSensors(const std::map<int, std::string>& rig, const MarkerSet& ms,
                                             const std::string& where) {
  std::map<int, int> out;
  std::map<int, int> station_of;
  for (const auto& [station, role] : rig) {
    for (size_t s = 0; s < ms.sensors.size(); ++s) {
      if (ms.sensors[s].name != role) continue;
      if (station_of.count(static_cast<int>(s)))
        return InvalidArgument(where + ": rig stations " + std::to_string(station_of[s]) + " and " +
                               std::to_string(station) + " both name marker-set sensor " + role);
      station_of[static_cast<int>(s)] = station;
      out[station] = static_cast<int>(s);
    }
  }
  if (out.empty())
    return InvalidArgument(where + ": no rig role names a sensor of marker set " + ms.name +
                           " (roles must be the marker set's sensor names, e.g. " + ms.sensors[0].name + ")");
  return out;
}

std::string FormatJointsCsv(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                            const std::vector<ActorPose>& poses) {
  const Skeleton& sk = solver.skeleton();
  std::vector<std::pair<int, int>> cols;
  std::set<std::string> solved;
  for (const auto& n : solver.SolvedJoints()) solved.insert(n);
  std::ostringstream os;
  os << "frame,host_time_ns";
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    if (!solved.count(sk.joints[j].name)) continue;
    for (int a = 0; a < 3; ++a)
      if (sk.joints[j].IsFree(a)) {
        cols.push_back({static_cast<int>(j), a});
        os << ',' << sk.joints[j].name << '_' << "xyz"[a];
      }
  }
  os << ",root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz\n";
  char buf[64];
  for (size_t i = 0; i < frames.size() && i < poses.size(); ++i) {
    os << frames[i].frame << ',' << frames[i].host_time_ns;
    for (const auto& [j, a] : cols) {
      std::snprintf(buf, sizeof buf, ",%.6f", poses[i].angles[j][a]);
      os << buf;
    }
    const Rigid3& root = poses[i].world_from_root;
    Quat q = root.rotation;
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    std::snprintf(buf, sizeof buf, ",%.6f,%.6f,%.6f", root.translation.x(), root.translation.y(),
                  root.translation.z());
    os << buf;
    std::snprintf(buf, sizeof buf, ",%.7f,%.7f,%.7f,%.7f\n", q.w(), q.x(), q.y(), q.z());
    os << buf;
  }
  return os.str();
}

std::vector<SensorQa> TakeQa(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                             const std::vector<ActorPose>& poses, const std::map<int, int>& station_of_sensor) {
  const MarkerSet& ms = solver.marker_set();
  std::vector<SensorQa> qa(ms.sensors.size());
  for (size_t s = 0; s < qa.size(); ++s) {
    qa[s].name = ms.sensors[s].name;
    auto it = station_of_sensor.find(static_cast<int>(s));
    qa[s].station = it == station_of_sensor.end() ? 0 : it->second;
    qa[s].position_m.assign(frames.size(), std::numeric_limits<double>::quiet_NaN());
  }
  for (size_t i = 0; i < frames.size() && i < poses.size(); ++i) {
    for (const SensorResidual& r : solver.Residuals(frames[i].goals, poses[i])) {
      SensorQa& q = qa[r.sensor];
      ++q.samples;
      q.position_rms_m += r.position_m * r.position_m;
      q.orientation_rms_rad += r.orientation_rad * r.orientation_rad;
      q.position_max_m = std::max(q.position_max_m, r.position_m);
      q.orientation_max_rad = std::max(q.orientation_max_rad, r.orientation_rad);
      q.position_m[i] = r.position_m;
    }
  }
  for (SensorQa& q : qa)
    if (q.samples > 0) {
      q.position_rms_m = std::sqrt(q.position_rms_m / q.samples);
      q.orientation_rms_rad = std::sqrt(q.orientation_rms_rad / q.samples);
    }
  return qa;
}

std::string RenderResidualSvg(const std::vector<SensorQa>& qa, const std::vector<TakeFrame>& frames,
                              const std::string& title) {
  const double w = 900, h = 420, left = 60, right = 200, top = 40, bottom = 50;
  double ymax = 1e-3;  // at least 1 mm
  for (const auto& q : qa)
    for (double v : q.position_m)
      if (std::isfinite(v)) ymax = std::max(ymax, v);
  ymax *= 1.05;
  const double t0 = frames.empty() ? 0 : frames.front().host_time_ns * 1e-9;
  const double t1 = frames.empty() ? 1 : std::max(t0 + 1e-3, frames.back().host_time_ns * 1e-9);
  auto X = [&](double t) { return left + (t - t0) / (t1 - t0) * (w - left - right); };
  auto Y = [&](double v) { return h - bottom - v / ymax * (h - top - bottom); };
  static const char* kColors[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                                  "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939",
                                  "#8c6d31", "#843c39", "#7b4173", "#3182bd"};
  std::ostringstream os;
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" font-family=\"sans-serif\" "
                "font-size=\"12\">\n<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n",
                w, h);
  os << buf;
  os << "<text x=\"" << left << "\" y=\"20\" font-size=\"14\">" << title << "</text>\n";
  std::snprintf(buf, sizeof buf,
                "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"black\"/>\n"
                "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"black\"/>\n",
                left, Y(0), w - right, Y(0), left, Y(0), left, Y(ymax));
  os << buf;
  for (int k = 0; k <= 4; ++k) {
    const double v = ymax * k / 4;
    std::snprintf(buf, sizeof buf, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%.2f</text>\n", left - 5,
                  Y(v) + 4, v * 1e3);
    os << buf;
    const double t = t0 + (t1 - t0) * k / 4;
    std::snprintf(buf, sizeof buf, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%.2f</text>\n", X(t),
                  h - bottom + 16, t - t0);
    os << buf;
  }
  std::snprintf(buf, sizeof buf,
                "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">time since first frame (s)</text>\n"
                "<text x=\"15\" y=\"%.1f\" transform=\"rotate(-90 15 %.1f)\" text-anchor=\"middle\">position "
                "residual after IK (mm)</text>\n",
                (left + w - right) / 2, h - 12, (top + h - bottom) / 2, (top + h - bottom) / 2);
  os << buf;
  for (size_t s = 0; s < qa.size(); ++s) {
    const char* c = kColors[s % 16];
    std::string pts;
    for (size_t i = 0; i < frames.size() && i < qa[s].position_m.size(); ++i) {
      if (!std::isfinite(qa[s].position_m[i])) continue;
      std::snprintf(buf, sizeof buf, "%.1f,%.1f ", X(frames[i].host_time_ns * 1e-9), Y(qa[s].position_m[i]));
      pts += buf;
    }
    if (!pts.empty())
      os << "<polyline fill=\"none\" stroke=\"" << c << "\" stroke-width=\"1\" points=\"" << pts << "\"/>\n";
    std::snprintf(buf, sizeof buf,
                  "<text x=\"%.1f\" y=\"%.1f\" fill=\"%s\">%d %s: rms %.2f mm, %.2f deg</text>\n", w - right + 8,
                  top + 14.0 * s, c, qa[s].station, qa[s].name.c_str(), qa[s].position_rms_m * 1e3,
                  qa[s].orientation_rms_rad * 180 / M_PI);
    os << buf;
  }
  os << "</svg>\n";
  return os.str();
}

}  // namespace closecap::actor
