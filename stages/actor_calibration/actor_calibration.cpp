#include "stages/actor_calibration/actor_calibration.h"

#include <ceres/ceres.h>
#include <ceres/normal_prior.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <sstream>

namespace closecap::actor {

using skeleton::Joint;
using skeleton::MarkerSet;
using skeleton::Skeleton;

Status ActorCalibrationOptions::Check() const {
  if (max_frames < 10) return InvalidArgument("actor_calibration.max_frames must be >= 10");
  if (!(bone_sigma > 0) || !(max_bone_change > 0 && max_bone_change < 0.9))
    return InvalidArgument("actor_calibration: bone_sigma must be > 0 and max_bone_change in (0, 0.9)");
  if (!(sensor_position_sigma_m > 0) || !(sensor_rotation_sigma_deg > 0))
    return InvalidArgument("actor_calibration: the sensor placement sigmas must be > 0");
  if (!(position_noise_m > 0) || !(orientation_noise_deg > 0))
    return InvalidArgument("actor_calibration: the noise sigmas must be > 0");
  if (!(huber_sigmas > 0)) return InvalidArgument("actor_calibration.huber_sigmas must be > 0");
  if (max_iterations < 1) return InvalidArgument("actor_calibration.max_iterations must be >= 1");
  if (!(observed_ratio > 0 && observed_ratio < 1)) return InvalidArgument("actor_calibration.observed_ratio must be in (0, 1)");
  return Status::Ok();
}

namespace {

template <typename T>
using M3 = Eigen::Matrix<T, 3, 3>;
template <typename T>
using V3 = Eigen::Matrix<T, 3, 1>;

template <typename T>
M3<T> AxisRotation(int axis, const T& a) {
  M3<T> r = M3<T>::Identity();
  const T c = cos(a), s = sin(a);
  const int i = (axis + 1) % 3, k = (axis + 2) % 3;
  r(i, i) = c, r(i, k) = -s, r(k, i) = s, r(k, k) = c;
  return r;
}

template <typename T>
M3<T> ExpMap(const T* w) {
  T m[9];
  ceres::AngleAxisToRotationMatrix(w, ceres::ColumnMajorAdapter3x3(m));
  M3<T> r;
  for (int c = 0; c < 3; ++c)
    for (int rr = 0; rr < 3; ++rr) r(rr, c) = m[c * 3 + rr];
  return r;
}

// The layout of the unknowns.
// Every sensor hangs below a "top": a sensor-carrying segment with no sensor-carrying segment above it (a hand
// back on a hands-only rig; the torso and the feet on the full-body rig). Per frame each top gets a free pose,
// and below it every joint's angles: what lies above a top (the arms of a hands-only rig, the pelvis) is
// invisible to the sensors, so its bones cannot be calibrated and its angles would only add nuisance.
struct Layout {
  std::vector<int> tops;                     // top segments, skeleton order
  std::vector<int> top_of_sensor;            // per sensor: index into tops
  std::vector<int> solved_joints;            // joints strictly below a top on a sensor's chain, skeleton order
  std::map<int, int> angle_block;            // joint -> index into solved_joints
  std::vector<int> scaled_joints;            // those of solved_joints with an offset (bones)
  std::map<int, int> scale_index;            // joint -> index into scaled_joints
  std::vector<std::vector<int>> chain;       // per sensor: the joints strictly below its top ... its segment
};

// One sensor's measured pose in one frame against the chain's FK. Parameters, in order: the frame's delta of the
// sensor's top pose (6: rotation vector, translation), each chain joint's angles (3) and factor (1, when it has
// an offset), the sensor's placement delta (6).
struct SensorCost {
  const Skeleton* sk;
  std::vector<int> chain;
  std::vector<int> angle_param;  // per chain element: parameter index of its angles, -1 = fixed (root joint)
  std::vector<int> scale_param;  // per chain element: parameter index of its factor, -1 = none
  Rigid3 top0;                   // the frame's initial world_from_top (the delta applies on the left)
  Rigid3 nominal_segment_from_sensor;
  Rigid3 world_from_sensor;      // measured
  double inv_sigma_p, inv_sigma_r;
  int sensor_param;

  template <typename T>
  bool operator()(T const* const* p, T* r) const {
    const M3<T> r0 = top0.rotation.toRotationMatrix().cast<T>();
    M3<T> rot = ExpMap(p[0]) * r0;
    V3<T> pos = top0.translation.cast<T>() + V3<T>(p[0][3], p[0][4], p[0][5]);
    for (size_t c = 0; c < chain.size(); ++c) {
      const Joint& jt = sk->joints[chain[c]];
      V3<T> off = jt.offset.cast<T>();
      if (scale_param[c] >= 0) off *= p[scale_param[c]][0];
      pos = pos + rot * off;
      rot = rot * jt.orient.toRotationMatrix().cast<T>();
      if (angle_param[c] >= 0)
        for (int k = 0; k < 3; ++k) {
          const int a = jt.rotation_order[k];
          rot = rot * AxisRotation(a, p[angle_param[c]][a]);
        }
    }
    const T* d = p[sensor_param];
    const V3<T> t_s = nominal_segment_from_sensor.translation.cast<T>() + V3<T>(d[0], d[1], d[2]);
    const M3<T> r_s = nominal_segment_from_sensor.rotation.toRotationMatrix().cast<T>() * ExpMap(d + 3);
    const V3<T> ps = pos + rot * t_s;
    const M3<T> rs = rot * r_s;
    for (int k = 0; k < 3; ++k) r[k] = (T(world_from_sensor.translation[k]) - ps[k]) * T(inv_sigma_p);
    // Orientation residual: the rotation vector of measured * predicted^T.
    const M3<T> e = world_from_sensor.rotation.toRotationMatrix().cast<T>() * rs.transpose();
    T m[9];
    for (int c = 0; c < 3; ++c)
      for (int rr = 0; rr < 3; ++rr) m[c * 3 + rr] = e(rr, c);
    T aa[3];
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(static_cast<const T*>(m)), aa);
    for (int k = 0; k < 3; ++k) r[3 + k] = aa[k] * T(inv_sigma_r);
    return true;
  }
};

double LogAngle(const Quat& q) { return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w())); }

}  // namespace

Result<ActorCalibrationResult> CalibrateActor(const Skeleton& sk, const MarkerSet& ms_in,
                                              const std::vector<TakeFrame>& all_frames, const ActorIkOptions& ik,
                                              const std::optional<Rigid3>& nominal_root,
                                              const ActorCalibrationOptions& o) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  if (all_frames.size() < 10)
    return FailedPrecondition("the range-of-motion recording has " + std::to_string(all_frames.size()) +
                              " frames with sensors; the calibration needs at least 10");
  MarkerSet ms = ms_in;
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk, &ms));
  const int n_joints = static_cast<int>(sk.joints.size());

  // Frames spread evenly over the recording, each with at least half the rig's sensors.
  std::vector<TakeFrame> frames;
  {
    std::vector<const TakeFrame*> usable;
    for (const auto& f : all_frames)
      if (2 * f.goals.size() >= ms.sensors.size()) usable.push_back(&f);
    const size_t k = std::min<size_t>(usable.size(), static_cast<size_t>(o.max_frames));
    for (size_t i = 0; i < k; ++i)
      frames.push_back(*usable[k == 1 ? 0 : static_cast<size_t>(std::llround(i * (usable.size() - 1.0) / (k - 1.0)))]);
  }
  if (frames.size() < 10) return FailedPrecondition("fewer than 10 frames of the range-of-motion recording see half the rig");

  // Initial poses: the IK with the nominal actor, warm-started along the selected frames.
  CLOSECAP_ASSIGN_OR_RETURN(ActorSolver solver, ActorSolver::Create(sk, ms, std::nullopt, ik, nominal_root));
  const std::vector<ActorPose> initial = SolveTake(solver, frames);

  Layout L;
  std::vector<char> carries(n_joints, 0), on_chain(n_joints, 0);
  for (const auto& p : ms.sensors) carries[p.joint] = 1;
  std::map<int, int> top_index;
  L.chain.resize(ms.sensors.size());
  L.top_of_sensor.resize(ms.sensors.size());
  for (size_t s = 0; s < ms.sensors.size(); ++s) {
    int top = ms.sensors[s].joint;
    for (int j = sk.joints[top].parent; j >= 0; j = sk.joints[j].parent)
      if (carries[j]) top = j;
    std::vector<int> c;
    for (int j = ms.sensors[s].joint; j != top; j = sk.joints[j].parent) c.push_back(j), on_chain[j] = 1;
    std::reverse(c.begin(), c.end());
    L.chain[s] = c;
    top_index.emplace(top, 0);
    L.top_of_sensor[s] = top;  // joint for now, index below
  }
  for (auto& [j, i] : top_index) i = static_cast<int>(L.tops.size()), L.tops.push_back(j);
  for (int& t : L.top_of_sensor) t = top_index.at(t);
  for (int j = 0; j < n_joints; ++j) {
    if (!on_chain[j]) continue;
    const Joint& jt = sk.joints[j];
    if (jt.IsFree(0) || jt.IsFree(1) || jt.IsFree(2)) {
      L.angle_block[j] = static_cast<int>(L.solved_joints.size());
      L.solved_joints.push_back(j);
    }
    if (jt.offset.norm() > 1e-9) {
      L.scale_index[j] = static_cast<int>(L.scaled_joints.size());
      L.scaled_joints.push_back(j);
    }
  }

  // Unknowns, initialised from the nominal IK: per frame each top's pose delta and the chain angles.
  const size_t nf = frames.size(), nt = L.tops.size();
  std::vector<std::vector<Rigid3>> top0(nf, std::vector<Rigid3>(nt));
  std::vector<std::vector<std::array<double, 6>>> top_delta(nf, std::vector<std::array<double, 6>>(nt));
  std::vector<std::vector<std::array<double, 3>>> angles(nf, std::vector<std::array<double, 3>>(L.solved_joints.size()));
  std::vector<double> scale(L.scaled_joints.size(), 1.0);
  std::vector<std::array<double, 6>> sensor_delta(ms.sensors.size());
  for (auto& d : sensor_delta) d.fill(0.0);
  ActorCalibrationResult out;
  {
    double sp = 0, sr = 0;
    long n = 0;
    for (size_t f = 0; f < nf; ++f) {
      const auto fk = skeleton::ForwardKinematics(sk, initial[f].world_from_root, initial[f].angles);
      for (size_t t = 0; t < nt; ++t) top0[f][t] = fk[L.tops[t]], top_delta[f][t].fill(0.0);
      for (size_t b = 0; b < L.solved_joints.size(); ++b)
        for (int a = 0; a < 3; ++a) angles[f][b][a] = initial[f].angles[L.solved_joints[b]][a];
      for (const SensorGoal& g : frames[f].goals) {
        const Rigid3 pred = fk[ms.sensors[g.sensor].joint] * ms.sensors[g.sensor].segment_from_sensor;
        sp += (pred.translation - g.world_from_sensor.translation).squaredNorm();
        const double a = LogAngle(g.world_from_sensor.rotation * pred.rotation.conjugate());
        sr += a * a;
        ++n;
      }
    }
    out.position_rms_before_m = n ? std::sqrt(sp / n) : 0.0;
    out.orientation_rms_before_deg = n ? std::sqrt(sr / n) * 180.0 / M_PI : 0.0;
  }

  const double inv_p = 1.0 / o.position_noise_m, inv_r = 1.0 / (o.orientation_noise_deg * M_PI / 180.0);
  ceres::Problem problem;
  // Angle blocks: locked axes constant, limits as bounds.
  for (size_t f = 0; f < nf; ++f) {
    for (auto& d : top_delta[f]) problem.AddParameterBlock(d.data(), 6);
    for (size_t b = 0; b < L.solved_joints.size(); ++b) {
      double* q = angles[f][b].data();
      problem.AddParameterBlock(q, 3);
      const Joint& jt = sk.joints[L.solved_joints[b]];
      std::vector<int> locked;
      for (int a = 0; a < 3; ++a) {
        if (!jt.IsFree(a)) {
          locked.push_back(a);
          continue;
        }
        q[a] = std::clamp(q[a], jt.min_angle[a], jt.max_angle[a]);
      }
      if (!locked.empty()) problem.SetManifold(q, new ceres::SubsetManifold(3, locked));
      for (int a = 0; a < 3; ++a)
        if (jt.IsFree(a)) {
          problem.SetParameterLowerBound(q, a, jt.min_angle[a]);
          problem.SetParameterUpperBound(q, a, jt.max_angle[a]);
        }
    }
  }
  for (double& s : scale) {
    problem.AddParameterBlock(&s, 1);
    problem.SetParameterLowerBound(&s, 0, 1.0 - o.max_bone_change);
    problem.SetParameterUpperBound(&s, 0, 1.0 + o.max_bone_change);
  }
  for (auto& d : sensor_delta) problem.AddParameterBlock(d.data(), 6);

  // Sensor residuals (kept for the residual figures after the solve).
  struct Term {
    SensorCost* cost;  // owned by the problem
    std::vector<double*> blocks;
    int sensor = -1;
  };
  std::vector<Term> terms;
  for (size_t f = 0; f < nf; ++f)
    for (const SensorGoal& g : frames[f].goals) {
      auto* cost = new SensorCost;
      cost->sk = &sk;
      cost->chain = L.chain[g.sensor];
      cost->top0 = top0[f][L.top_of_sensor[g.sensor]];
      cost->nominal_segment_from_sensor = ms.sensors[g.sensor].segment_from_sensor;
      cost->world_from_sensor = g.world_from_sensor;
      cost->inv_sigma_p = inv_p;
      cost->inv_sigma_r = inv_r;
      auto* fn = new ceres::DynamicAutoDiffCostFunction<SensorCost, 8>(cost);
      std::vector<double*> blocks{top_delta[f][L.top_of_sensor[g.sensor]].data()};
      fn->AddParameterBlock(6);
      for (int j : cost->chain) {
        auto it = L.angle_block.find(j);
        cost->angle_param.push_back(it == L.angle_block.end() ? -1 : static_cast<int>(blocks.size()));
        if (it != L.angle_block.end()) blocks.push_back(angles[f][it->second].data()), fn->AddParameterBlock(3);
        auto is = L.scale_index.find(j);
        cost->scale_param.push_back(is == L.scale_index.end() ? -1 : static_cast<int>(blocks.size()));
        if (is != L.scale_index.end()) blocks.push_back(&scale[is->second]), fn->AddParameterBlock(1);
      }
      cost->sensor_param = static_cast<int>(blocks.size());
      blocks.push_back(sensor_delta[g.sensor].data());
      fn->AddParameterBlock(6);
      fn->SetNumResiduals(6);
      problem.AddResidualBlock(fn, new ceres::HuberLoss(o.huber_sigmas), blocks);
      terms.push_back({cost, blocks, g.sensor});
    }

  // Priors (whitened like the sensors: metres of residual per radian over the position noise). Every angle
  // gets only the IK's finger prior, a pull towards rest too weak to matter where the sensors see the angle:
  // the IK's stronger body priors choose among redundant arm poses (the elbow swivel between a torso and a
  // forearm sensor) by their bend, and a range of motion bends the arms far from rest, so here they would bias
  // the lengths that redundancy leaves unobserved (s02: upper arm and shoulder 7-8 % short where the truth was
  // 6-7 % long) instead of leaving them to their prior and saying so.
  for (size_t f = 0; f < nf; ++f)
    for (size_t b = 0; b < L.solved_joints.size(); ++b) {
      const double w = ik.finger_prior_m_per_rad * inv_p;
      if (w <= 0) continue;
      Eigen::Matrix3d a = Eigen::Matrix3d::Identity() * w;
      problem.AddResidualBlock(new ceres::NormalPrior(a, Eigen::Vector3d::Zero()), nullptr, angles[f][b].data());
    }
  for (double& s : scale) {
    Eigen::Matrix<double, 1, 1> a;
    a(0, 0) = 1.0 / o.bone_sigma;
    Eigen::VectorXd b(1);
    b[0] = 1.0;
    problem.AddResidualBlock(new ceres::NormalPrior(a, b), nullptr, &s);
  }
  const double inv_st = 1.0 / o.sensor_position_sigma_m, inv_sr = 1.0 / (o.sensor_rotation_sigma_deg * M_PI / 180.0);
  for (auto& d : sensor_delta) {
    Eigen::Matrix<double, 6, 6> a = Eigen::Matrix<double, 6, 6>::Zero();
    for (int k = 0; k < 3; ++k) a(k, k) = inv_st, a(3 + k, 3 + k) = inv_sr;
    problem.AddResidualBlock(new ceres::NormalPrior(a, Eigen::VectorXd::Zero(6)), nullptr, d.data());
  }

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = 1;  // same bytes whatever the machine
  so.function_tolerance = 1e-9;
  ceres::Solver::Summary summary;
  // Per-sensor residuals in metres and radians (each row unwhitened).
  auto sensor_rms = [&](std::vector<double>* pos, std::vector<double>* rot, double* pos_all, double* rot_all) {
    std::vector<double> sp(ms.sensors.size(), 0.0), sr(ms.sensors.size(), 0.0);
    std::vector<long> n(ms.sensors.size(), 0);
    double ap = 0, ar = 0;
    for (const Term& t : terms) {
      double r[6];
      (*t.cost)(t.blocks.data(), r);
      const double p2 = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) / (t.cost->inv_sigma_p * t.cost->inv_sigma_p);
      const double r2 = (r[3] * r[3] + r[4] * r[4] + r[5] * r[5]) / (t.cost->inv_sigma_r * t.cost->inv_sigma_r);
      sp[t.sensor] += p2, sr[t.sensor] += r2, ++n[t.sensor], ap += p2, ar += r2;
    }
    for (size_t k = 0; k < sp.size(); ++k) {
      (*pos)[k] = n[k] ? std::sqrt(sp[k] / n[k]) : 0.0;
      (*rot)[k] = n[k] ? std::sqrt(sr[k] / n[k]) : 0.0;
    }
    *pos_all = terms.empty() ? 0.0 : std::sqrt(ap / terms.size());
    *rot_all = terms.empty() ? 0.0 : std::sqrt(ar / terms.size());
  };
  std::vector<double> pos_rms(ms.sensors.size()), rot_rms(ms.sensors.size());
  double pos_all = 0, rot_all = 0;
  // Two passes: the first with the nominal noise for every sensor; then each sensor is weighted by its own
  // residual when that is larger (a sensor far from the transmitter keeps 5-10 mm of field error after the
  // correction, systematic along the motion, which would otherwise bend the bones between it and the next sensor).
  for (int pass = 0; pass < 2; ++pass) {
    ceres::Solve(so, &problem, &summary);
    if (!summary.IsSolutionUsable()) return Internal("actor calibration: the solve failed: " + summary.BriefReport());
    sensor_rms(&pos_rms, &rot_rms, &pos_all, &rot_all);
    if (pass == 1) break;
    bool reweighted = false;
    for (Term& t : terms) {
      // Per axis: the 3-D RMS over sqrt(3).
      const double sp = std::max(o.position_noise_m, pos_rms[t.sensor] / std::sqrt(3.0));
      const double sr = std::max(o.orientation_noise_deg * M_PI / 180.0, rot_rms[t.sensor] / std::sqrt(3.0));
      reweighted |= sp > 1.5 * o.position_noise_m || sr > 1.5 * o.orientation_noise_deg * M_PI / 180.0;
      t.cost->inv_sigma_p = 1.0 / sp, t.cost->inv_sigma_r = 1.0 / sr;
    }
    if (!reweighted) break;
  }
  out.solver_report = summary.BriefReport();
  out.position_rms_after_m = pos_all;
  out.orientation_rms_after_deg = rot_all * 180.0 / M_PI;
  for (size_t k = 0; k < ms.sensors.size(); ++k) out.sensor_residual_mm_deg.push_back({pos_rms[k] * 1e3, rot_rms[k] * 180.0 / M_PI});
  out.frames_used = static_cast<int>(nf);

  // Posterior spread of the actor's parameters.
  std::vector<double> scale_sigma(scale.size(), std::numeric_limits<double>::quiet_NaN());
  std::vector<std::array<double, 2>> sensor_sigma(sensor_delta.size(), {std::numeric_limits<double>::quiet_NaN(), 0});
  {
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::SPARSE_QR;
    co.num_threads = 1;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (double& s : scale) blocks.push_back({&s, &s});
    for (auto& d : sensor_delta) blocks.push_back({d.data(), d.data()});
    if (cov.Compute(blocks, &problem)) {
      out.covariance_ok = true;
      for (size_t i = 0; i < scale.size(); ++i) {
        double c = 0;
        cov.GetCovarianceBlock(&scale[i], &scale[i], &c);
        scale_sigma[i] = std::sqrt(std::max(0.0, c));
      }
      for (size_t s = 0; s < sensor_delta.size(); ++s) {
        double c[36];
        cov.GetCovarianceBlock(sensor_delta[s].data(), sensor_delta[s].data(), c);
        double p = 0, r = 0;
        for (int k = 0; k < 3; ++k) p = std::max(p, c[k * 7]), r = std::max(r, c[(3 + k) * 7]);
        sensor_sigma[s] = {std::sqrt(std::max(0.0, p)), std::sqrt(std::max(0.0, r)) * 180.0 / M_PI};
      }
    }
  }

  // The calibrated actor.
  out.skeleton = sk;
  out.marker_set = ms;
  for (int j = 0; j < n_joints; ++j) {
    const Joint& jt = sk.joints[j];
    if (jt.parent < 0 || jt.offset.norm() < 1e-9) continue;
    BoneEstimate b;
    b.joint = jt.name;
    b.nominal_m = jt.offset.norm();
    b.prior_sigma = o.bone_sigma;
    auto it = L.scale_index.find(j);
    if (it == L.scale_index.end()) {
      b.estimate_m = b.nominal_m;
      b.factor_sigma = o.bone_sigma;
      b.status = "prior";
      b.why = jt.end_site ? "end site: no sensor beyond it"
              : on_chain[j] ? ""
                            : "no sensor-carrying segment above it (only the nominal length places what hangs below)";
      if (!jt.end_site && !on_chain[j]) {
        bool below = false;  // is any sensor at or below this bone?
        for (const auto& p : ms.sensors)
          for (int k = p.joint; k >= 0 && !below; k = sk.joints[k].parent) below = k == j;
        if (!below) b.why = "no sensor on or beyond this bone";
      }
    } else {
      b.factor = scale[it->second];
      b.factor_sigma = scale_sigma[it->second];
      out.skeleton.joints[j].offset = jt.offset * b.factor;
      b.estimate_m = out.skeleton.joints[j].offset.norm();
      const double ratio = b.factor_sigma / o.bone_sigma;
      b.status = !std::isfinite(ratio) ? "unknown" : ratio < o.observed_ratio ? "observed" : ratio < 0.9 ? "weak" : "prior";
    }
    out.bones.push_back(b);
  }
  for (size_t s = 0; s < ms.sensors.size(); ++s) {
    auto& p = out.marker_set.sensors[s].segment_from_sensor;
    const auto& d = sensor_delta[s];
    const Vec3 w(d[3], d[4], d[5]);
    p.translation += Vec3(d[0], d[1], d[2]);
    if (w.norm() > 0) p.rotation = (p.rotation * Quat(Eigen::AngleAxisd(w.norm(), w.normalized()))).normalized();
    SensorEstimate e;
    e.name = ms.sensors[s].name;
    e.station = ms.sensors[s].station;
    e.nominal_segment_from_sensor = ms.sensors[s].segment_from_sensor;
    e.delta_translation_m = Vec3(d[0], d[1], d[2]);
    e.delta_rotation_deg = w.norm() * 180.0 / M_PI;
    e.position_sigma_m = sensor_sigma[s][0];
    e.rotation_sigma_deg = sensor_sigma[s][1];
    const double ratio = std::max(e.position_sigma_m / o.sensor_position_sigma_m, e.rotation_sigma_deg / o.sensor_rotation_sigma_deg);
    e.status = !std::isfinite(ratio) ? "unknown" : ratio < o.observed_ratio ? "observed" : ratio < 0.9 ? "weak" : "prior";
    out.sensors.push_back(e);
  }
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(out.skeleton, &out.marker_set));
  return out;
}

namespace {

nlohmann::json Round(double v, double scale) { return std::isfinite(v) ? nlohmann::json(std::round(v * scale) / scale) : nlohmann::json(nullptr); }

nlohmann::json PoseJson(const Rigid3& p) {
  Quat q = p.rotation.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  return {{"translation_m", {Round(p.translation.x(), 1e9), Round(p.translation.y(), 1e9), Round(p.translation.z(), 1e9)}},
          {"quaternion_wxyz", {Round(q.w(), 1e9), Round(q.x(), 1e9), Round(q.y(), 1e9), Round(q.z(), 1e9)}}};
}

}  // namespace

nlohmann::json ActorCalibrationQa(const ActorCalibrationResult& r) {
  nlohmann::json bones = nlohmann::json::array(), sensors = nlohmann::json::array();
  int observed = 0, weak = 0, prior = 0;
  for (const auto& b : r.bones) {
    nlohmann::json e = {{"joint", b.joint},
                        {"nominal_mm", Round(b.nominal_m * 1e3, 1e3)},
                        {"estimate_mm", Round(b.estimate_m * 1e3, 1e3)},
                        {"factor", Round(b.factor, 1e5)},
                        {"factor_sigma", Round(b.factor_sigma, 1e5)},
                        {"prior_sigma", b.prior_sigma},
                        {"status", b.status}};
    if (!b.why.empty()) e["why"] = b.why;
    observed += b.status == "observed", weak += b.status == "weak", prior += b.status == "prior";
    bones.push_back(e);
  }
  for (size_t k = 0; k < r.sensors.size(); ++k) {
    const SensorEstimate& e = r.sensors[k];
    sensors.push_back({{"name", e.name},
                       {"station", e.station},
                       {"delta_mm", {Round(e.delta_translation_m.x() * 1e3, 1e3), Round(e.delta_translation_m.y() * 1e3, 1e3),
                                     Round(e.delta_translation_m.z() * 1e3, 1e3)}},
                       {"delta_deg", Round(e.delta_rotation_deg, 1e3)},
                       {"position_sigma_mm", Round(e.position_sigma_m * 1e3, 1e3)},
                       {"rotation_sigma_deg", Round(e.rotation_sigma_deg, 1e3)},
                       {"status", e.status},
                       {"nominal_segment_from_sensor", PoseJson(e.nominal_segment_from_sensor)},
                       {"residual_rms_mm", Round(r.sensor_residual_mm_deg.at(k)[0], 1e3)},
                       {"residual_rms_deg", Round(r.sensor_residual_mm_deg.at(k)[1], 1e3)}});
  }
  nlohmann::json qa = {{"frames_used", r.frames_used},
                       {"position_rms_before_mm", Round(r.position_rms_before_m * 1e3, 1e4)},
                       {"position_rms_after_mm", Round(r.position_rms_after_m * 1e3, 1e4)},
                       {"orientation_rms_before_deg", Round(r.orientation_rms_before_deg, 1e4)},
                       {"orientation_rms_after_deg", Round(r.orientation_rms_after_deg, 1e4)},
                       {"covariance", r.covariance_ok},
                       {"goals_outside_calibrated_volume", r.goals_outside_calibrated_volume},
                       {"bones_observed", observed},
                       {"bones_weak", weak},
                       {"bones_held_by_prior", prior},
                       {"bones", bones},
                       {"sensors", sensors}};
  return qa;
}

// Bone length factors with +-1 sigma bars, one row per bone the rig observes at all.
std::string RenderBonesSvg(const ActorCalibrationResult& r, const std::string& title_prefix) {
  const std::string title = title_prefix + ": bone length factor (+-1 sigma); blue observed, orange weak, grey prior";
  std::vector<const BoneEstimate*> rows;
  for (const auto& b : r.bones)
    if (b.why.empty() || b.status != "prior") rows.push_back(&b);
  const double row_h = 14, left = 190, width = 520, top = 40;
  const double h = top + row_h * rows.size() + 40;
  auto X = [&](double f) { return left + (f - 0.7) / 0.6 * width; };  // factors 0.7 .. 1.3
  std::ostringstream os;
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" font-family=\"sans-serif\" "
                "font-size=\"11\">\n<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n<text x=\"10\" y=\"20\" "
                "font-size=\"13\">%s</text>\n",
                left + width + 150, h, title.c_str());
  os << buf;
  for (double f : {0.8, 0.9, 1.0, 1.1, 1.2}) {
    std::snprintf(buf, sizeof buf,
                  "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\"/><text x=\"%.1f\" y=\"%.1f\" "
                  "text-anchor=\"middle\">%.1f</text>\n",
                  X(f), top - 5, X(f), h - 30, f == 1.0 ? "black" : "#ddd", X(f), h - 15, f);
    os << buf;
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    const BoneEstimate& b = *rows[i];
    const double y = top + row_h * i + row_h / 2;
    const char* c = b.status == "observed" ? "#1f77b4" : b.status == "weak" ? "#ff7f0e" : "#999";
    const double s = std::isfinite(b.factor_sigma) ? b.factor_sigma : 0.0;
    std::snprintf(buf, sizeof buf,
                  "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%s</text><line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" "
                  "y2=\"%.1f\" stroke=\"%s\"/><circle cx=\"%.1f\" cy=\"%.1f\" r=\"3\" fill=\"%s\"/><text x=\"%.1f\" "
                  "y=\"%.1f\">%s, %.1f mm</text>\n",
                  left - 6, y + 4, b.joint.c_str(), X(b.factor - s), y, X(b.factor + s), y, c, X(b.factor), y, c,
                  left + width + 8, y + 4, b.status.c_str(), b.estimate_m * 1e3);
    os << buf;
  }
  os << "</svg>\n";
  return os.str();
}


}  // namespace closecap::actor
