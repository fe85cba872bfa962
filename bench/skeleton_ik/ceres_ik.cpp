#include "bench/skeleton_ik/ceres_ik.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>

namespace closecap::actor::bench {

using skeleton::Joint;

namespace {

bool IsFinger(const std::string& n) {
  for (const char* f : {"HandThumb", "HandIndex", "HandMiddle", "HandRing", "HandPinky"})
    if (n.find(f) != std::string::npos) return true;
  return false;
}
bool IsSpine(const std::string& n) { return n == "Hips" || n == "Spine" || n == "Spine1" || n == "Spine2"; }
bool InArm(const skeleton::Skeleton& sk, int j) {
  for (; j >= 0; j = sk.joints[j].parent)
    if (sk.joints[j].name.find("Shoulder") != std::string::npos) return true;
  return false;
}

template <typename T>
using M3 = Eigen::Matrix<T, 3, 3>;
template <typename T>
using V3 = Eigen::Matrix<T, 3, 1>;

// m * R_axis(a), only the two columns that change (what a careful user writes for Jets).
template <typename T>
void RotateLocalT(M3<T>* m, int axis, const T& a) {
  using std::cos;
  using std::sin;
  const T c = cos(a), s = sin(a);
  const int i = (axis + 1) % 3, j = (axis + 2) % 3;
  const V3<T> ci = m->col(i), cj = m->col(j);
  m->col(i) = c * ci + s * cj;
  m->col(j) = c * cj - s * ci;
}

// Shared frame data the residuals read (updated in place every frame).
struct FrameData {
  Rigid3 root0;                   // root at the start of the frame (the root block is an increment to it)
  std::vector<Rigid3> measured;   // per marker-set sensor
  std::vector<Vec3> angles;       // per joint: the constant angles (non-solved axes)
};

// One sensor's 6 residuals over the root block (if any) and the joint blocks on its chain.
struct SensorCost {
  const skeleton::Skeleton* sk;
  const FrameData* frame;
  int sensor;
  Rigid3 segment_from_sensor;
  std::vector<int> path;          // joints from the root joint to the sensor's segment
  std::vector<int> block_of;      // per path entry: parameter block index (-1: no DOF)
  std::vector<std::array<int, 3>> axis_in_block;  // per path entry and axis: index in its block (-1: constant)
  bool root_block = false;
  double w = 1.0, wr = 0.27;

  template <typename T>
  bool operator()(T const* const* p, T* res) const {
    M3<T> R;
    V3<T> t;
    const Rigid3& r0 = frame->root0;
    const M3<T> R0 = r0.rotation.toRotationMatrix().cast<T>();
    if (root_block) {
      M3<T> dR;
      ceres::AngleAxisToRotationMatrix(p[0] + 3, ceres::ColumnMajorAdapter3x3(dR.data()));
      R = dR * R0;
      t = r0.translation.cast<T>() + V3<T>(p[0][0], p[0][1], p[0][2]);
    } else {
      R = R0;
      t = r0.translation.cast<T>();
    }
    for (size_t k = 0; k < path.size(); ++k) {
      const Joint& jt = sk->joints[path[k]];
      t = t + R * jt.offset.cast<T>();
      R = R * jt.orient.toRotationMatrix().cast<T>();
      for (int slot = 0; slot < 3; ++slot) {
        const int ax = jt.rotation_order[slot];
        const int idx = axis_in_block[k][ax];
        if (idx >= 0)
          RotateLocalT<T>(&R, ax, p[block_of[k]][idx]);
        else if (frame->angles[path[k]][ax] != 0.0)
          RotateLocalT<T>(&R, ax, T(frame->angles[path[k]][ax]));
      }
    }
    const V3<T> ps = t + R * segment_from_sensor.translation.cast<T>();
    const M3<T> Rs = R * segment_from_sensor.rotation.toRotationMatrix().cast<T>();
    const Rigid3& meas = frame->measured[sensor];
    const V3<T> dp = meas.translation.cast<T>() - ps;
    const M3<T> Re = meas.rotation.toRotationMatrix().cast<T>() * Rs.transpose();
    T aa[3];
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(Re.data()), aa);
    for (int i = 0; i < 3; ++i) {
      res[i] = T(w) * dp[i];
      res[3 + i] = T(w * wr) * aa[i];
    }
    return true;
  }
};

// prior * q and temporal * (q - previous) for every axis of one joint block (linear: analytic).
class JointPrior : public ceres::CostFunction {
 public:
  JointPrior(int n, double prior, double temporal, const double* previous)
      : n_(n), prior_(prior), temporal_(temporal), previous_(previous) {
    set_num_residuals(2 * n);
    mutable_parameter_block_sizes()->push_back(n);
  }
  bool Evaluate(double const* const* p, double* res, double** jac) const override {
    for (int i = 0; i < n_; ++i) {
      res[i] = prior_ * p[0][i];
      res[n_ + i] = temporal_ * (p[0][i] - previous_[i]);
    }
    if (jac && jac[0]) {
      std::fill(jac[0], jac[0] + 2 * n_ * n_, 0.0);
      for (int i = 0; i < n_; ++i) {
        jac[0][i * n_ + i] = prior_;
        jac[0][(n_ + i) * n_ + i] = temporal_;
      }
    }
    return true;
  }

 private:
  int n_;
  double prior_, temporal_;
  const double* previous_;
};

// Hands-only rig: the root pulled towards its nominal placement.
struct RootPrior {
  const FrameData* frame;
  Rigid3 nominal;
  double wt, wr;
  template <typename T>
  bool operator()(const T* p, T* res) const {
    M3<T> dR;
    ceres::AngleAxisToRotationMatrix(p + 3, ceres::ColumnMajorAdapter3x3(dR.data()));
    const M3<T> R = dR * frame->root0.rotation.toRotationMatrix().cast<T>();
    const M3<T> Re = R * nominal.rotation.toRotationMatrix().transpose().cast<T>();
    T aa[3];
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(Re.data()), aa);
    for (int i = 0; i < 3; ++i) {
      res[i] = T(wt) * (T(frame->root0.translation[i] - nominal.translation[i]) + p[i]);
      res[3 + i] = T(wr) * aa[i];
    }
    return true;
  }
};

}  // namespace

struct CeresIk::Impl {
  const skeleton::Skeleton sk;
  const skeleton::MarkerSet ms;
  ActorIkOptions options;
  FrameData frame;
  ceres::Problem problem;
  double root[6] = {0, 0, 0, 0, 0, 0};
  bool root_free = false;
  struct Block {
    int joint = -1;
    std::vector<int> axes;
    std::vector<double> value, previous;
  };
  std::vector<Block> blocks;      // reserved up front: residuals keep pointers into them
  std::vector<int> block_of_joint;

  Impl(const skeleton::Skeleton& s, const skeleton::MarkerSet& m, const ActorIkOptions& o,
       const std::optional<Rigid3>& fixed_root, const std::optional<Rigid3>& nominal_root)
      : sk(s), ms(m), options(o) {
    const int n = static_cast<int>(sk.joints.size());
    std::vector<char> relevant(n, 0);
    for (const auto& sensor : ms.sensors)
      for (int j = sensor.joint; j >= 0; j = sk.joints[j].parent) relevant[j] = 1;
    block_of_joint.assign(n, -1);
    blocks.reserve(n);
    for (int j = 0; j < n; ++j) {
      const Joint& jt = sk.joints[j];
      if (jt.end_site || !relevant[j] || jt.parent < 0) continue;
      Block b;
      b.joint = j;
      for (int a = 0; a < 3; ++a)
        if (jt.IsFree(a)) b.axes.push_back(a);
      if (b.axes.empty()) continue;
      b.value.assign(b.axes.size(), 0.0);
      b.previous.assign(b.axes.size(), 0.0);
      block_of_joint[j] = static_cast<int>(blocks.size());
      blocks.push_back(std::move(b));
    }
    root_free = !fixed_root;
    frame.measured.resize(ms.sensors.size());
    frame.angles = sk.ZeroAngles();
    for (size_t s = 0; s < ms.sensors.size(); ++s) {
      auto* c = new SensorCost;
      c->sk = &sk;
      c->frame = &frame;
      c->sensor = static_cast<int>(s);
      c->segment_from_sensor = ms.sensors[s].segment_from_sensor;
      c->root_block = root_free;
      c->w = InArm(sk, ms.sensors[s].joint) ? 1.0 : o.body_sensor_weight;
      c->wr = o.use_orientations ? o.metres_per_radian : 0.0;
      for (int j = ms.sensors[s].joint; j >= 0; j = sk.joints[j].parent) c->path.push_back(j);
      std::reverse(c->path.begin(), c->path.end());
      auto* cost = new ceres::DynamicAutoDiffCostFunction<SensorCost, 8>(c);
      std::vector<double*> params;
      if (root_free) {
        cost->AddParameterBlock(6);
        params.push_back(root);
      }
      for (int j : c->path) {
        std::array<int, 3> ax = {-1, -1, -1};
        const int b = block_of_joint[j];
        c->block_of.push_back(-1);
        if (b >= 0) {
          c->block_of.back() = static_cast<int>(params.size());
          for (size_t i = 0; i < blocks[b].axes.size(); ++i) ax[blocks[b].axes[i]] = static_cast<int>(i);
          cost->AddParameterBlock(static_cast<int>(blocks[b].axes.size()));
          params.push_back(blocks[b].value.data());
        }
        c->axis_in_block.push_back(ax);
      }
      cost->SetNumResiduals(6);
      problem.AddResidualBlock(cost, nullptr, params);
    }
    for (Block& b : blocks) {
      const std::string& name = sk.joints[b.joint].name;
      const double prior = IsFinger(name) ? o.finger_prior_m_per_rad
                           : IsSpine(name) ? o.spine_prior_m_per_rad
                                           : o.body_prior_m_per_rad;
      problem.AddResidualBlock(new JointPrior(static_cast<int>(b.axes.size()), prior, o.temporal_prior_m_per_rad,
                                              b.previous.data()),
                               nullptr, b.value.data());
      for (size_t i = 0; i < b.axes.size(); ++i) {
        problem.SetParameterLowerBound(b.value.data(), static_cast<int>(i), sk.joints[b.joint].min_angle[b.axes[i]]);
        problem.SetParameterUpperBound(b.value.data(), static_cast<int>(i), sk.joints[b.joint].max_angle[b.axes[i]]);
      }
    }
    if (root_free && nominal_root)
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<RootPrior, 6, 6>(
                                   new RootPrior{&frame, *nominal_root, o.root_translation_prior,
                                                 o.root_rotation_prior_m_per_rad}),
                               nullptr, root);
    if (!root_free) frame.root0 = *fixed_root;
  }
};

CeresIk::CeresIk(const skeleton::Skeleton& sk, const skeleton::MarkerSet& ms, const ActorIkOptions& options,
                 const std::optional<Rigid3>& fixed_root, const std::optional<Rigid3>& nominal_root)
    : impl_(std::make_unique<Impl>(sk, ms, options, fixed_root, nominal_root)) {}
CeresIk::~CeresIk() = default;

ActorPose CeresIk::Solve(const std::vector<SensorGoal>& goals, const ActorPose& initial, int max_iterations) {
  Impl& s = *impl_;
  ActorPose cur = initial;
  skeleton::ClampToLimits(s.sk, &cur.angles);
  if (s.root_free) s.frame.root0 = cur.world_from_root;
  std::fill(s.root, s.root + 6, 0.0);
  s.frame.angles = cur.angles;
  for (const SensorGoal& g : goals) s.frame.measured[g.sensor] = g.world_from_sensor;
  for (auto& b : s.blocks)
    for (size_t i = 0; i < b.axes.size(); ++i) b.value[i] = b.previous[i] = cur.angles[b.joint][b.axes[i]];
  ceres::Solver::Options o;
  o.max_num_iterations = max_iterations;
  o.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(o, &s.problem, &summary);
  for (auto& b : s.blocks)
    for (size_t i = 0; i < b.axes.size(); ++i) cur.angles[b.joint][b.axes[i]] = b.value[i];
  if (s.root_free) {
    const Vec3 dw(s.root[3], s.root[4], s.root[5]);
    if (dw.norm() > 0) cur.world_from_root.rotation =
        (Quat(Eigen::AngleAxisd(dw.norm(), dw.normalized())) * cur.world_from_root.rotation).normalized();
    cur.world_from_root.translation += Vec3(s.root[0], s.root[1], s.root[2]);
  }
  cur.iterations = static_cast<int>(summary.iterations.size());
  return cur;
}

}  // namespace closecap::actor::bench
