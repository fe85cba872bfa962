#include "stages/world_alignment/magnetic_alignment.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/SVD>
#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>

namespace closecap::world {
namespace {

// world_p - (exp(log_s) R magnetic_p + t), in units of the position noise.
struct PositionResidual {
  PositionResidual(const Vec3& world, const Vec3& magnetic, double sigma)
      : world_(world), magnetic_(magnetic), inv_sigma_(1.0 / sigma) {}
  template <typename T>
  bool operator()(const T* log_s, const T* q, const T* t, T* r) const {
    Eigen::Map<const Eigen::Quaternion<T>> rot(q);
    const Eigen::Matrix<T, 3, 1> m = magnetic_.cast<T>();
    const Eigen::Matrix<T, 3, 1> p = ceres::exp(log_s[0]) * (rot * m) + Eigen::Map<const Eigen::Matrix<T, 3, 1>>(t);
    for (int i = 0; i < 3; ++i) r[i] = (p[i] - T(world_[i])) * T(inv_sigma_);
    return true;
  }
  Vec3 world_, magnetic_;
  double inv_sigma_;
};

// Angle-axis of world_R_sensor^T * R * magnetic_R_sensor, in units of the orientation noise.
struct OrientationResidual {
  OrientationResidual(const Quat& world, const Quat& magnetic, double sigma)
      : world_inv_(world.conjugate()), magnetic_(magnetic), inv_sigma_(1.0 / sigma) {}
  template <typename T>
  bool operator()(const T* q, T* r) const {
    Eigen::Map<const Eigen::Quaternion<T>> rot(q);
    const Eigen::Quaternion<T> e = world_inv_.cast<T>() * rot * magnetic_.cast<T>();
    const T wxyz[4] = {e.w(), e.x(), e.y(), e.z()};
    T aa[3];
    ceres::QuaternionToAngleAxis(wxyz, aa);
    for (int i = 0; i < 3; ++i) r[i] = aa[i] * T(inv_sigma_);
    return true;
  }
  Quat world_inv_, magnetic_;
  double inv_sigma_;
};

Mat3 ProjectToSO3(const Mat3& m) {
  Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 d = Mat3::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

double MaxPairwiseDistance(const std::vector<Vec3>& p) {
  double best = 0;
  for (size_t i = 0; i < p.size(); ++i)
    for (size_t j = i + 1; j < p.size(); ++j) best = std::max(best, (p[i] - p[j]).norm());
  return best;
}

// Largest distance of a point from the principal line through the points.
double MaxDistanceFromLine(const std::vector<Vec3>& p) {
  Vec3 c = Vec3::Zero();
  for (const auto& x : p) c += x;
  c /= static_cast<double>(p.size());
  Mat3 cov = Mat3::Zero();
  for (const auto& x : p) cov += (x - c) * (x - c).transpose();
  Eigen::SelfAdjointEigenSolver<Mat3> es(cov);
  const Vec3 dir = es.eigenvectors().col(2);
  double best = 0;
  for (const auto& x : p) {
    const Vec3 d = x - c;
    best = std::max(best, (d - d.dot(dir) * dir).norm());
  }
  return best;
}

std::string Mm(double m) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f mm", m * 1e3);
  return buf;
}

}  // namespace

Status MagneticAlignmentOptions::Check() const {
  if (!(position_sigma_m > 0)) return InvalidArgument("world_from_magnetic: position_sigma_m must be > 0");
  if (!(orientation_sigma_rad > 0)) return InvalidArgument("world_from_magnetic: orientation_sigma_rad must be > 0");
  if (!(min_spread_m > 0)) return InvalidArgument("world_from_magnetic: min_spread_m must be > 0");
  if (!(max_scale_deviation > 0)) return InvalidArgument("world_from_magnetic: max_scale_deviation must be > 0");
  if (max_iterations < 1) return InvalidArgument("world_from_magnetic: max_iterations must be >= 1");
  return Status::Ok();
}

Result<Sim3> UmeyamaSim3(const std::vector<Vec3>& src, const std::vector<Vec3>& dst, bool with_scale) {
  if (src.size() != dst.size()) return InvalidArgument("umeyama: point lists differ in length");
  if (src.size() < 3) return InvalidArgument("umeyama: needs >= 3 point pairs, got " + std::to_string(src.size()));
  Eigen::Matrix3Xd a(3, src.size()), b(3, dst.size());
  for (size_t i = 0; i < src.size(); ++i) {
    a.col(i) = src[i];
    b.col(i) = dst[i];
  }
  const Mat4 m = Eigen::umeyama(a, b, with_scale);
  if (!m.allFinite()) return FailedPrecondition("umeyama: degenerate points (no unique solution)");
  Sim3 s;
  const Mat3 sr = m.block<3, 3>(0, 0);
  s.scale = std::cbrt(sr.determinant());
  if (!(s.scale > 0)) return FailedPrecondition("umeyama: degenerate points (zero scale)");
  s.rotation = Quat(ProjectToSO3(sr / s.scale));
  s.translation = m.block<3, 1>(0, 3);
  return s;
}

Result<MagneticAlignment> EstimateWorldFromMagnetic(const std::vector<Landmark>& landmarks,
                                                    const MagneticAlignmentOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  const size_t n = landmarks.size();
  std::vector<Vec3> pw, pm;
  int n_orient = 0;
  for (const auto& l : landmarks) {
    if (!l.world_position.allFinite() || !l.magnetic_position.allFinite()) {
      return InvalidArgument("world_from_magnetic: landmark \"" + l.name + "\" has a non-finite position");
    }
    pw.push_back(l.world_position);
    pm.push_back(l.magnetic_position);
    if (options.use_orientations && l.has_orientation) ++n_orient;
  }
  const bool use_orient = n_orient > 0;

  // Determinacy (see the header for what we choose).
  if (use_orient ? n < 2 : n < 3) {
    return FailedPrecondition("world_from_magnetic: " + std::to_string(n) + " landmark(s), need at least " +
                              (use_orient ? std::string("2 (with orientations)")
                                          : std::string("3 non-collinear (positions only)")));
  }
  const double spread = MaxPairwiseDistance(pw);
  if (spread < options.min_spread_m) {
    return FailedPrecondition("world_from_magnetic: degenerate landmarks: all world positions lie within " +
                              Mm(spread) + " of each other (need >= " + Mm(options.min_spread_m) + ")");
  }
  const double spread_m = MaxPairwiseDistance(pm);
  if (spread_m < 0.5 * options.min_spread_m) {
    return FailedPrecondition("world_from_magnetic: degenerate landmarks: all measured (magnetic) positions lie within " +
                              Mm(spread_m) + " of each other; are the sensors reading the same station?");
  }
  const double off_line = MaxDistanceFromLine(pw);
  const bool collinear = n < 3 || off_line < options.min_spread_m;
  if (collinear && !use_orient) {
    return FailedPrecondition("world_from_magnetic: degenerate landmarks: positions are collinear (every one within " +
                              Mm(off_line) + " of a line, need >= " + Mm(options.min_spread_m) +
                              " off it); the rotation about that line is undetermined without orientations");
  }

  MagneticAlignment out;
  out.used_orientations = use_orient;
  // 1. Closed-form start.
  Sim3 init;
  if (!collinear) {
    CLOSECAP_ASSIGN_OR_RETURN(init, UmeyamaSim3(pm, pw, options.estimate_scale));
  } else {
    Mat3 sum = Mat3::Zero();
    for (const auto& l : landmarks) {
      if (l.has_orientation) {
        sum += (l.world_from_sensor.normalized() * l.magnetic_from_sensor.normalized().conjugate()).toRotationMatrix();
      }
    }
    const Mat3 r = ProjectToSO3(sum);
    Vec3 cw = Vec3::Zero(), cm = Vec3::Zero();
    for (size_t i = 0; i < n; ++i) {
      cw += pw[i];
      cm += pm[i];
    }
    cw /= n;
    cm /= n;
    double num = 0, den = 0;
    for (size_t i = 0; i < n; ++i) {
      num += (r * (pm[i] - cm)).dot(pw[i] - cw);
      den += (pm[i] - cm).squaredNorm();
    }
    init.rotation = Quat(r);
    init.scale = options.estimate_scale ? num / den : 1.0;
    init.translation = cw - init.scale * (r * cm);
  }
  if (!(init.scale > 0)) return FailedPrecondition("world_from_magnetic: closed-form start has non-positive scale");
  out.initial = init;

  // 2. Joint refinement weighted by the sensor noise.
  double log_s = std::log(init.scale);
  Quat q = init.rotation.normalized();
  double qv[4] = {q.x(), q.y(), q.z(), q.w()};  // Eigen storage order
  double t[3] = {init.translation.x(), init.translation.y(), init.translation.z()};
  ceres::Problem problem;
  for (size_t i = 0; i < n; ++i) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PositionResidual, 3, 1, 4, 3>(
                                 new PositionResidual(pw[i], pm[i], options.position_sigma_m)),
                             nullptr, &log_s, qv, t);
    if (use_orient && landmarks[i].has_orientation) {
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<OrientationResidual, 3, 4>(new OrientationResidual(
              landmarks[i].world_from_sensor.normalized(), landmarks[i].magnetic_from_sensor.normalized(),
              options.orientation_sigma_rad)),
          nullptr, qv);
    }
  }
  problem.SetManifold(qv, new ceres::EigenQuaternionManifold);
  if (!options.estimate_scale) problem.SetParameterBlockConstant(&log_s);
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.num_threads = 1;  // deterministic
  so.function_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  so.gradient_tolerance = 1e-14;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  out.solver_report = summary.BriefReport();
  if (!summary.IsSolutionUsable()) {
    return Internal("world_from_magnetic: Ceres refinement failed: " + summary.BriefReport());
  }
  out.world_from_magnetic.scale = std::exp(log_s);
  out.world_from_magnetic.rotation = Quat(qv[3], qv[0], qv[1], qv[2]).normalized();
  out.world_from_magnetic.translation = Vec3(t[0], t[1], t[2]);
  if (std::abs(out.world_from_magnetic.scale - 1.0) > options.max_scale_deviation) {
    char buf[200];
    std::snprintf(buf, sizeof(buf),
                  "world_from_magnetic: fitted scale %.4f differs from 1 by more than %.2f (cm vs m units? wrong "
                  "landmark assignment?)",
                  out.world_from_magnetic.scale, options.max_scale_deviation);
    return FailedPrecondition(buf);
  }

  double sp = 0, so2 = 0;
  int no = 0;
  for (size_t i = 0; i < n; ++i) {
    LandmarkResidual r;
    r.name = landmarks[i].name;
    r.position_error_mm = (pw[i] - out.world_from_magnetic * pm[i]).norm() * 1e3;
    sp += r.position_error_mm * r.position_error_mm;
    if (landmarks[i].has_orientation) {
      r.orientation_error_deg = RotationErrorDeg(landmarks[i].world_from_sensor,
                                                 out.world_from_magnetic.rotation * landmarks[i].magnetic_from_sensor);
      so2 += r.orientation_error_deg * r.orientation_error_deg;
      ++no;
    }
    out.residuals.push_back(r);
  }
  out.rms_position_mm = std::sqrt(sp / n);
  out.rms_orientation_deg = no ? std::sqrt(so2 / no) : 0.0;
  return out;
}

}  // namespace closecap::world
