#include "pipeline/skeleton/ik.h"

#include <Eigen/Dense>

namespace closecap::skeleton {

Status IkOptions::Check() const {
  if (max_iterations < 1) return InvalidArgument("IkOptions.max_iterations must be >= 1");
  if (!(damping > 0)) return InvalidArgument("IkOptions.damping must be > 0");
  if (!(position_tolerance_m > 0)) return InvalidArgument("IkOptions.position_tolerance_m must be > 0");
  if (!(rotation_tolerance_rad > 0)) return InvalidArgument("IkOptions.rotation_tolerance_rad must be > 0");
  if (!(metres_per_radian > 0)) return InvalidArgument("IkOptions.metres_per_radian must be > 0");
  return Status::Ok();
}

Result<std::vector<IkDof>> FreeDofs(const Skeleton& skeleton, const std::vector<std::string>& names) {
  std::vector<IkDof> dofs;
  for (const std::string& n : names) {
    CLOSECAP_ASSIGN_OR_RETURN(int j, skeleton.Require(n));
    for (int a = 0; a < 3; ++a)
      if (skeleton.joints[j].IsFree(a)) dofs.push_back({j, a, 1.0});
  }
  return dofs;
}

namespace {

// Residual vector: per goal 3 position rows (+ 3 rotation rows, scaled to metres).
Eigen::VectorXd Residual(const Skeleton& sk, const Rigid3& root, const JointAngles& q,
                         const std::vector<IkGoal>& goals, double m_per_rad, double* pos_err, double* rot_err) {
  std::vector<Rigid3> fk = ForwardKinematics(sk, root, q);
  int rows = 0;
  for (const IkGoal& g : goals) rows += g.use_rotation ? 6 : 3;
  Eigen::VectorXd r(rows);
  int at = 0;
  double pe = 0, re = 0;
  for (const IkGoal& g : goals) {
    Rigid3 cur = fk[g.joint] * g.joint_from_point;
    Vec3 dp = g.world_from_target.translation - cur.translation;
    pe = std::max(pe, dp.norm());
    r.segment<3>(at) = g.weight * dp;
    at += 3;
    if (g.use_rotation) {
      Eigen::AngleAxisd aa(g.world_from_target.rotation * cur.rotation.conjugate());
      double ang = aa.angle();
      Vec3 axis = aa.axis();
      if (ang > M_PI) ang -= 2 * M_PI;
      re = std::max(re, std::abs(ang));
      r.segment<3>(at) = g.weight * m_per_rad * ang * axis;
      at += 3;
    }
  }
  if (pos_err) *pos_err = pe;
  if (rot_err) *rot_err = re;
  return r;
}

}  // namespace

Result<IkResult> SolveIk(const Skeleton& sk, const Rigid3& world_from_root, const JointAngles& initial,
                         const std::vector<IkDof>& dofs, const std::vector<IkGoal>& goals,
                         const IkOptions& opt) {
  CLOSECAP_RETURN_IF_ERROR(opt.Check());
  const int n = static_cast<int>(sk.joints.size());
  for (const IkDof& d : dofs)
    if (d.joint < 0 || d.joint >= n || d.axis < 0 || d.axis > 2 || !(d.weight > 0))
      return InvalidArgument("SolveIk: bad degree of freedom (joint " + std::to_string(d.joint) + ", axis " +
                             std::to_string(d.axis) + ")");
  for (const IkGoal& g : goals)
    if (g.joint < 0 || g.joint >= n) return InvalidArgument("SolveIk: goal joint index out of range");
  IkResult res;
  res.angles = initial;
  ClampToLimits(sk, &res.angles);
  const int m = static_cast<int>(dofs.size());
  double pe = 0, re = 0;
  Eigen::VectorXd r = Residual(sk, world_from_root, res.angles, goals, opt.metres_per_radian, &pe, &re);
  for (int it = 0; it < opt.max_iterations; ++it) {
    res.iterations = it;
    if (pe < opt.position_tolerance_m && re < opt.rotation_tolerance_rad) {
      res.converged = true;
      break;
    }
    if (m == 0) break;
    Eigen::MatrixXd jac(r.size(), m);
    const double h = 1e-7;
    for (int k = 0; k < m; ++k) {
      JointAngles q = res.angles;
      q[dofs[k].joint][dofs[k].axis] += h;
      // r = target - current, so d(current)/dq = -(dr/dq).
      jac.col(k) = -(Residual(sk, world_from_root, q, goals, opt.metres_per_radian, nullptr, nullptr) - r) / h;
    }
    Eigen::VectorXd w(m);
    for (int k = 0; k < m; ++k) w[k] = dofs[k].weight;
    // Weighted DLS, dq = W J^T (J W J^T + lambda^2 I)^-1 r, with an active set:
    // an axis sitting on a limit that the step would push further out is frozen
    // and the step recomputed, so the other axes make up for it.
    Eigen::VectorXd dq(m);
    for (int pass = 0; pass < m; ++pass) {
      Eigen::MatrixXd jw = jac * w.asDiagonal();
      Eigen::MatrixXd a = jw * jac.transpose();
      a.diagonal().array() += opt.damping * opt.damping;
      dq = jw.transpose() * a.ldlt().solve(r);
      bool froze = false;
      for (int k = 0; k < m; ++k) {
        if (w[k] == 0.0) continue;
        const Joint& jt = sk.joints[dofs[k].joint];
        const double v = res.angles[dofs[k].joint][dofs[k].axis];
        const bool at_min = v <= jt.min_angle[dofs[k].axis] + 1e-9 && dq[k] < 0;
        const bool at_max = v >= jt.max_angle[dofs[k].axis] - 1e-9 && dq[k] > 0;
        if (at_min || at_max) {
          w[k] = 0.0;
          froze = true;
        }
      }
      if (!froze) break;
    }
    // Limit the step so the linearisation stays valid.
    const double max_step = 0.3;
    double mx = dq.cwiseAbs().maxCoeff();
    if (mx > max_step) dq *= max_step / mx;
    JointAngles trial = res.angles;
    for (int k = 0; k < m; ++k) trial[dofs[k].joint][dofs[k].axis] += dq[k];
    ClampToLimits(sk, &trial);
    double tpe = 0, tre = 0;
    Eigen::VectorXd tr = Residual(sk, world_from_root, trial, goals, opt.metres_per_radian, &tpe, &tre);
    // Backtrack (halve the step) while the residual grows; stop when nothing helps.
    for (int bt = 0; bt < 6 && tr.squaredNorm() > r.squaredNorm(); ++bt) {
      dq *= 0.5;
      trial = res.angles;
      for (int k = 0; k < m; ++k) trial[dofs[k].joint][dofs[k].axis] += dq[k];
      ClampToLimits(sk, &trial);
      tr = Residual(sk, world_from_root, trial, goals, opt.metres_per_radian, &tpe, &tre);
    }
    if (tr.squaredNorm() >= r.squaredNorm()) break;
    res.angles = trial;
    r = tr;
    pe = tpe;
    re = tre;
  }
  res.position_error_m = pe;
  res.rotation_error_rad = re;
  if (pe < opt.position_tolerance_m && re < opt.rotation_tolerance_rad) res.converged = true;
  return res;
}

}  // namespace closecap::skeleton
