// Yaw and mount estimation of the calibration pole (see pole_survey.h).
#include "stages/field_calibration/pole_survey.h"

#include <Eigen/SVD>

#include <cmath>

#include "stages/field_calibration/field_model.h"

namespace closecap::field_calibration {
namespace {

Mat3 Skew(const Vec3& a) {
  Mat3 k;
  k << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return k;
}

Mat3 AxisRotation(const Vec3& axis, double angle) { return Eigen::AngleAxisd(angle, axis).toRotationMatrix(); }

double Angle(const Mat3& a, const Mat3& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

}  // namespace

Status PoleSurveyOptions::Check() const {
  if (!(pole_spacing_m > 0)) return InvalidArgument("pole survey: pole_spacing_m must be > 0");
  if (!(pole_axis_world.norm() > 0.5)) return InvalidArgument("pole survey: pole axis must be a unit vector");
  if (!yaw_free && !(yaw_keyed_sigma_rad > 0))
    return InvalidArgument("pole survey: a keyed pole needs its yaw sigma > 0");
  if (!(reading_sigma_rad > 0)) return InvalidArgument("pole survey: reading_sigma_rad must be > 0");
  if (iterations < 1 || iterations > 1000) return InvalidArgument("pole survey: iterations must be in 1..1000");
  return Status::Ok();
}

double BestTwist(const std::vector<Mat3>& r, const Vec3& axis_in) {
  // tr(R_a(t)^T C) = a'Ca + cos t (tr C - a'Ca) + sin t tr([a]x' C): maximised at
  // t = atan2(tr([a]x' C), tr C - a'Ca).
  const Vec3 a = axis_in.normalized();
  Mat3 c = Mat3::Zero();
  for (const Mat3& ri : r) c += ri;
  const double s = (Skew(a).transpose() * c).trace();
  const double k = c.trace() - a.dot(c * a);
  return std::atan2(s, k);
}

Result<PoleSurveyEstimate> EstimatePoleSurvey(const std::vector<PolePlacement>& placements,
                                              const PoleSurveyOptions& o) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  const int J = static_cast<int>(placements.size());
  if (J < 3) return InvalidArgument("pole survey: need at least 3 placements, got " + std::to_string(J));
  const int K = static_cast<int>(placements[0].measured.size());
  if (K < 1) return InvalidArgument("pole survey: placements hold no sensors");
  for (const auto& p : placements)
    if (static_cast<int>(p.measured.size()) != K)
      return InvalidArgument("pole survey: placement " + p.recording + " has " + std::to_string(p.measured.size()) +
                             " sensors, the first has " + std::to_string(K));
  const Vec3 axis = o.pole_axis_world.normalized();
  const Mat3 Rs = o.world_from_transmitter.rotation.toRotationMatrix();
  const Mat3 S = o.sensor_rotation_world.normalized().toRotationMatrix();

  // The frame gauge from the positions: the rigid transform surveyed <- measured
  // transmitter frame, weighted by the inverse of the expected field error,
  // which grows with the cube of the distance from the transmitter
  // (FIELD_NOTES: ~16 mm at 1 m) on top of the placement error, so the points
  // near the transmitter pin the frame. Orientations are compared in this
  // gauge, so the orientation correction maps into the same frame as the
  // position correction (world_alignment then maps that frame to the floor).
  const Rigid3 transmitter_from_world = o.world_from_transmitter.Inverse();
  Rigid3 surveyed_from_measured;
  {
    Vec3 cm = Vec3::Zero(), ct = Vec3::Zero();
    double sw = 0;
    std::vector<double> w;
    std::vector<Vec3> pm, pt;
    for (int j = 0; j < J; ++j)
      for (int k = 0; k < K; ++k) {
        pm.push_back(placements[j].measured[k].translation);
        pt.push_back(transmitter_from_world *
                     (placements[j].base_world + axis * (o.pole_spacing_m * static_cast<double>(k))));
        const double r = pm.back().norm();
        const double field = o.field_error_at_1m_m * r * r * r;
        w.push_back(1.0 / (o.placement_sigma_m * o.placement_sigma_m + field * field));
        cm += w.back() * pm.back();
        ct += w.back() * pt.back();
        sw += w.back();
      }
    cm /= sw;
    ct /= sw;
    Mat3 cov = Mat3::Zero();
    for (size_t i = 0; i < pm.size(); ++i) cov += w[i] * (pt[i] - ct) * (pm[i] - cm).transpose();
    Eigen::JacobiSVD<Mat3> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Mat3 D = Mat3::Identity();
    if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
    const Mat3 R = svd.matrixU() * D * svd.matrixV().transpose();
    surveyed_from_measured = Rigid3(Quat(R), ct - R * cm);
  }
  const Mat3 G = surveyed_from_measured.rotation.toRotationMatrix();

  // Readings in the floor frame through the gauge and the surveyed rotation.
  std::vector<std::vector<Mat3>> A(J, std::vector<Mat3>(K));
  for (int j = 0; j < J; ++j)
    for (int k = 0; k < K; ++k) A[j][k] = Rs * G * placements[j].measured[k].rotation.normalized().toRotationMatrix();

  // Keyed pole: the data's yaw (variance reading_sigma^2 / K) is shrunk towards
  // the key (variance sigma^2); the posterior mean of two Gaussians.
  const double data_var = o.reading_sigma_rad * o.reading_sigma_rad / K;
  const double shrink = o.yaw_free ? 1.0 : o.yaw_keyed_sigma_rad * o.yaw_keyed_sigma_rad /
                                               (o.yaw_keyed_sigma_rad * o.yaw_keyed_sigma_rad + data_var);

  std::vector<Mat3> M(K, Mat3::Identity());
  std::vector<double> yaw(J, 0.0);
  // A low-order model of the field's rotation, fitted alongside so that it
  // does not leak into the mounts: E(x) = exp(C * phi(x)), phi quadratic in the
  // normalised floor-frame position. A keyed pole cannot tell a mount from the
  // field's mean at its height (see the header), so there the basis leaves out
  // everything that depends on the height alone (1, z, z^2).
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  std::vector<std::vector<Vec3>> xw(J, std::vector<Vec3>(K));
  for (int j = 0; j < J; ++j)
    for (int k = 0; k < K; ++k) {
      xw[j][k] = placements[j].base_world + axis * (o.pole_spacing_m * static_cast<double>(k));
      lo = lo.cwiseMin(xw[j][k]);
      hi = hi.cwiseMax(xw[j][k]);
    }
  const Vec3 mid = 0.5 * (lo + hi), half = (0.5 * (hi - lo)).cwiseMax(Vec3::Constant(1e-3));
  auto basis = [&](const Vec3& x) {
    const Vec3 u = (x - mid).cwiseQuotient(half);
    std::vector<double> b;
    if (o.yaw_free) b = {1.0, u.z(), u.z() * u.z()};
    for (double v : {u.x(), u.y(), u.x() * u.y(), u.x() * u.z(), u.y() * u.z(), u.x() * u.x(), u.y() * u.y()})
      b.push_back(v);
    return b;
  };
  std::vector<std::vector<Mat3>> Ac = A;  // readings with the field model removed
  auto solve_yaws = [&] {
    for (int j = 0; j < J; ++j) {
      std::vector<Mat3> c;
      for (int k = 0; k < K; ++k) c.push_back(Ac[j][k] * (S * M[k]).transpose());
      yaw[j] = shrink * BestTwist(c, axis);
    }
  };
  auto fit_field = [&] {
    const int nb = static_cast<int>(basis(mid).size());
    Eigen::MatrixXd X(J * K, nb), Y(J * K, 3);
    for (int j = 0; j < J; ++j)
      for (int k = 0; k < K; ++k) {
        const auto b = basis(xw[j][k]);
        for (int i = 0; i < nb; ++i) X(j * K + k, i) = b[i];
        const Eigen::AngleAxisd r(A[j][k] * (AxisRotation(axis, yaw[j]) * S * M[k]).transpose());
        Y.row(j * K + k) = (r.axis() * r.angle()).transpose();
      }
    // A small ridge keeps the fit defined for degenerate grids.
    const Eigen::MatrixXd XtX = X.transpose() * X + 1e-6 * Eigen::MatrixXd::Identity(nb, nb);
    const Eigen::MatrixXd C = XtX.ldlt().solve(X.transpose() * Y);
    for (int j = 0; j < J; ++j)
      for (int k = 0; k < K; ++k) {
        const Eigen::RowVectorXd e = X.row(j * K + k) * C;
        const Vec3 w(e[0], e[1], e[2]);
        const double a = w.norm();
        const Mat3 E = a > 0 ? AxisRotation(w / a, a) : Mat3::Identity();
        Ac[j][k] = E.transpose() * A[j][k];
      }
  };
  solve_yaws();
  for (int it = 0; it < o.iterations; ++it) {
    for (int k = 0; k < K; ++k) {
      std::vector<Quat> m;
      for (int j = 0; j < J; ++j) m.push_back(Quat((AxisRotation(axis, yaw[j]) * S).transpose() * Ac[j][k]));
      M[k] = MarkleyMean(m).normalized().toRotationMatrix();
    }
    if (o.yaw_free) {
      // Gauge: the mounts carry no mean twist about the pole axis.
      std::vector<Mat3> twist;
      for (int k = 0; k < K; ++k) twist.push_back(S * M[k] * S.transpose());
      const double c = BestTwist(twist, axis);
      for (int k = 0; k < K; ++k) M[k] = S.transpose() * AxisRotation(axis, -c) * S * M[k];
    }
    solve_yaws();
    fit_field();
  }

  PoleSurveyEstimate out;
  out.yaw_rad = yaw;
  out.surveyed_from_measured = surveyed_from_measured;
  double ss = 0;
  for (int j = 0; j < J; ++j)
    for (int k = 0; k < K; ++k) {
      const Mat3 r = AxisRotation(axis, yaw[j]) * S * M[k];
      const double a = Angle(r, A[j][k]);
      ss += a * a;
      CalibrationPoint cp;
      cp.position = placements[j].recording;
      cp.sensor = k;
      cp.true_pose = transmitter_from_world *
                     Rigid3(Quat(r), placements[j].base_world + axis * (o.pole_spacing_m * static_cast<double>(k)));
      cp.measured_pose = placements[j].measured[k];
      out.points.push_back(cp);
    }
  out.residual_rms_rad = std::sqrt(ss / (J * K));
  for (const Mat3& m : M) out.mount.push_back(Quat(m).normalized());
  return out;
}

}  // namespace closecap::field_calibration
