// Fitting and leave-one-position-out cross-validation of each model family.
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <set>

#include "stages/field_calibration/field_model.h"

namespace closecap::field_calibration {

namespace {

constexpr double kPosUnit = 0.71e-3;             // LIBERTY position accuracy (m RMS)
constexpr double kRotUnit = 0.15 * M_PI / 180.0;  // LIBERTY orientation accuracy (rad RMS)

std::string Fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

// Runs `fit_predict(train, test, dp_out, w_out)` once per held-out pole
// position and collects the held-out predictions.
using FitPredict = std::function<bool(const std::vector<int>& train, const std::vector<int>& test,
                                      std::vector<Vec3>* dp, std::vector<Vec3>* w)>;

bool CrossValidate(const Targets& t, const FitPredict& fit_predict, CvPrediction* out) {
  const size_t n = t.p.size();
  out->dp.assign(n, Vec3::Zero());
  out->w.assign(n, Vec3::Zero());
  for (int g = 0; g < t.num_groups; ++g) {
    std::vector<int> train, test;
    for (size_t i = 0; i < n; ++i) (t.group[i] == g ? test : train).push_back(static_cast<int>(i));
    std::vector<Vec3> dp, w;
    if (!fit_predict(train, test, &dp, &w)) return false;
    for (size_t k = 0; k < test.size(); ++k) {
      if (!dp[k].allFinite() || !w[k].allFinite()) return false;
      out->dp[test[k]] = dp[k];
      out->w[test[k]] = w[k];
    }
  }
  return true;
}

double Score(const ErrorStats& e) { return e.pos_rms / kPosUnit + e.rot_rms / kRotUnit; }

}  // namespace

ErrorStats Errors(const Targets& t, const std::vector<Vec3>& dp_hat, const std::vector<Vec3>& w_hat) {
  ErrorStats s;
  const size_t n = t.p.size();
  if (n == 0) return s;
  double sp = 0, sr = 0;
  for (size_t i = 0; i < n; ++i) {
    const double ep = (dp_hat[i] - t.dp[i]).norm();
    const double er = 2.0 * std::asin(std::min(
        1.0, (ExpRotation(w_hat[i]) * ExpRotation(t.w[i]).conjugate()).vec().norm()));
    sp += ep * ep;
    sr += er * er;
    s.pos_max = std::max(s.pos_max, ep);
    s.rot_max = std::max(s.rot_max, er);
  }
  s.pos_rms = std::sqrt(sp / n);
  s.rot_rms = std::sqrt(sr / n);
  return s;
}

// ---------------------------------------------------------------------------
// Lattice

Result<Lattice> InferLattice(const std::vector<CalibrationPoint>& points, const Targets& t) {
  const int G = t.num_groups;
  if (G < 2) return FailedPrecondition("the linear model needs at least 2 pole positions");
  // Sensors of each position, by index along the pole.
  std::vector<std::map<int, int>> sensors(G);
  for (size_t i = 0; i < points.size(); ++i) {
    if (!sensors[t.group[i]].emplace(points[i].sensor, static_cast<int>(i)).second)
      return FailedPrecondition("position '" + points[i].position + "' has sensor " +
                                std::to_string(points[i].sensor) + " twice");
  }
  const int S = static_cast<int>(sensors[0].size());
  for (int g = 0; g < G; ++g) {
    bool ok = static_cast<int>(sensors[g].size()) == S;
    int k = 0;
    for (const auto& [s, i] : sensors[g]) ok = ok && s == k++;
    if (!ok)
      return FailedPrecondition("the linear model needs every pole position to have sensors 0.." +
                                std::to_string(S - 1) + "; position '" +
                                points[sensors[g].begin()->second].position + "' differs");
  }
  auto T = [&](int g, int k) -> Vec3 { return points[sensors[g].at(k)].true_pose.translation; };

  Vec3 a3 = Vec3::Zero();
  if (S > 1) {
    for (int g = 0; g < G; ++g)
      for (int k = 0; k + 1 < S; ++k) a3 += T(g, k + 1) - T(g, k);
    a3 /= double(G * (S - 1));
  }
  const bool has_pole = a3.norm() > 1e-4;
  auto perp = [&](const Vec3& d) -> Vec3 {
    if (!has_pole) return d;
    const Vec3 u = a3.normalized();
    return d - d.dot(u) * u;
  };
  Vec3 a1 = Vec3::Zero(), a2 = Vec3::Zero();
  double best1 = 1e300;
  for (int j = 0; j < G; ++j)
    for (int l = j + 1; l < G; ++l) {
      const Vec3 d = perp(T(l, 0) - T(j, 0));
      if (d.norm() > 1e-4 && d.norm() < best1 - 1e-9) best1 = d.norm(), a1 = d;
    }
  if (best1 == 1e300) return FailedPrecondition("all pole positions coincide");
  double best2 = 1e300;
  for (int j = 0; j < G; ++j)
    for (int l = j + 1; l < G; ++l) {
      const Vec3 d = perp(T(l, 0) - T(j, 0));
      if (d.norm() > 1e-4 && a1.normalized().cross(d.normalized()).norm() > 0.5 && d.norm() < best2 - 1e-9)
        best2 = d.norm(), a2 = d;
    }
  const bool has_v = best2 != 1e300;
  if (!has_v) a2 = has_pole ? a3.normalized().cross(a1) : Vec3(a1.y(), -a1.x(), 0.0);
  if (!has_pole) a3 = a1.cross(a2).normalized() * a1.norm();
  Mat3 A0;
  A0 << a1, a2, a3;
  if (std::abs(A0.determinant()) < 1e-12) return FailedPrecondition("degenerate pole geometry");
  const Mat3 A0_inv = A0.inverse();

  Lattice lat;
  std::vector<std::array<int, 2>> uv(G);
  int umin = 1 << 30, vmin = 1 << 30, umax = -(1 << 30), vmax = -(1 << 30);
  for (int g = 0; g < G; ++g) {
    const Vec3 c = A0_inv * (T(g, 0) - T(0, 0));
    const int u = static_cast<int>(std::lround(c.x())), v = static_cast<int>(std::lround(c.y()));
    if (std::abs(c.x() - u) > 0.15 || std::abs(c.y() - v) > 0.15)
      return FailedPrecondition("pole position '" + points[sensors[g].at(0)].position +
                                "' is not on the grid of the other positions");
    uv[g] = {u, v};
    umin = std::min(umin, u), vmin = std::min(vmin, v), umax = std::max(umax, u), vmax = std::max(vmax, v);
  }
  lat.dims = {umax - umin + 1, vmax - vmin + 1, S};
  if (lat.dims[0] * lat.dims[1] != G)
    return FailedPrecondition("the " + std::to_string(G) + " pole positions do not form a complete " +
                              std::to_string(lat.dims[0]) + "x" + std::to_string(lat.dims[1]) + " grid");
  const int nodes = lat.dims[0] * lat.dims[1] * lat.dims[2];
  lat.node_of_point.assign(points.size(), -1);
  lat.point_of_node.assign(nodes, -1);
  for (int g = 0; g < G; ++g)
    for (const auto& [k, i] : sensors[g]) {
      const int node = (uv[g][0] - umin) + lat.dims[0] * ((uv[g][1] - vmin) + lat.dims[1] * k);
      if (lat.point_of_node[node] >= 0)
        return FailedPrecondition("two pole positions fall on the same grid cell");
      lat.point_of_node[node] = i;
      lat.node_of_point[i] = node;
    }

  // Refine origin and lattice vectors by least squares over every point.
  std::vector<int> free_axes;
  for (int a = 0; a < 3; ++a)
    if (lat.dims[a] > 1) free_axes.push_back(a);
  const int N = static_cast<int>(points.size());
  Eigen::MatrixXd X(N, 1 + free_axes.size());
  Eigen::MatrixXd Y(N, 3);
  auto grid = [&](int i) {
    const int node = lat.node_of_point[i];
    return Vec3(node % lat.dims[0], (node / lat.dims[0]) % lat.dims[1], node / (lat.dims[0] * lat.dims[1]));
  };
  for (int i = 0; i < N; ++i) {
    const Vec3 g = grid(i);
    X(i, 0) = 1.0;
    for (size_t c = 0; c < free_axes.size(); ++c) X(i, 1 + c) = g[free_axes[c]];
    Y.row(i) = points[i].true_pose.translation.transpose();
  }
  const Eigen::MatrixXd beta = X.colPivHouseholderQr().solve(Y);
  lat.A = A0;
  lat.origin = beta.row(0).transpose();
  for (size_t c = 0; c < free_axes.size(); ++c) lat.A.col(free_axes[c]) = beta.row(1 + c).transpose();
  double min_step = 1e300, max_dev = 0;
  for (int a : free_axes) min_step = std::min(min_step, lat.A.col(a).norm());
  for (int i = 0; i < N; ++i)
    max_dev = std::max(max_dev, (lat.origin + lat.A * grid(i) - points[i].true_pose.translation).norm());
  if (std::abs(lat.A.determinant()) < 1e-12) return FailedPrecondition("degenerate lattice");
  if (max_dev > 0.1 * min_step)
    return FailedPrecondition("the true positions deviate by up to " + Fmt("%.1f", max_dev * 1e3) +
                              " mm from a regular lattice (grid step " + Fmt("%.1f", min_step * 1e3) +
                              " mm)");
  return lat;
}

// ---------------------------------------------------------------------------
// Linear

Result<FamilyFit> FitLinearFamily(const Targets& t, const Lattice& lat, const FieldCorrectionOptions& o) {
  const int nodes = lat.dims[0] * lat.dims[1] * lat.dims[2];
  std::vector<double> node(6 * nodes);
  for (int n = 0; n < nodes; ++n) {
    const int i = lat.point_of_node[n];
    for (int c = 0; c < 3; ++c) {
      node[6 * n + c] = -t.dp[i][c];  // forward error: measured - true
      node[6 * n + 3 + c] = -t.w[i][c];
    }
  }
  FamilyFit fit;
  const int nu = lat.dims[0], nv = lat.dims[1], nk = lat.dims[2];
  auto fit_predict = [&](const std::vector<int>& train, const std::vector<int>& test,
                         std::vector<Vec3>* dp, std::vector<Vec3>* w) {
    (void)train;
    // The held-out pole's nodes are refilled by linear inter/extrapolation
    // from the neighbouring poles in the same layer, as the baseline would
    // predict them had that pole not been measured.
    std::vector<char> missing(nodes, 0);
    for (int i : test) missing[lat.node_of_point[i]] = 1;
    std::vector<double> v = node;
    auto id = [&](int u, int vv, int k) { return u + nu * (vv + nv * k); };
    auto avail = [&](int u, int vv, int k) {
      return u >= 0 && u < nu && vv >= 0 && vv < nv && !missing[id(u, vv, k)];
    };
    for (int k = 0; k < nk; ++k)
      for (int vv = 0; vv < nv; ++vv)
        for (int u = 0; u < nu; ++u) {
          if (!missing[id(u, vv, k)]) continue;
          double acc[6] = {0, 0, 0, 0, 0, 0};
          int count = 0;
          auto add = [&](int n1, double w1, int n2, double w2) {
            for (int c = 0; c < 6; ++c) acc[c] += w1 * node[6 * n1 + c] + w2 * node[6 * n2 + c];
            ++count;
          };
          for (int axis = 0; axis < 2; ++axis) {
            const int du = axis == 0, dv = axis == 1;
            if (avail(u - du, vv - dv, k) && avail(u + du, vv + dv, k))
              add(id(u - du, vv - dv, k), 0.5, id(u + du, vv + dv, k), 0.5);
            else if (avail(u + du, vv + dv, k) && avail(u + 2 * du, vv + 2 * dv, k))
              add(id(u + du, vv + dv, k), 2.0, id(u + 2 * du, vv + 2 * dv, k), -1.0);
            else if (avail(u - du, vv - dv, k) && avail(u - 2 * du, vv - 2 * dv, k))
              add(id(u - du, vv - dv, k), 2.0, id(u - 2 * du, vv - 2 * dv, k), -1.0);
          }
          if (count == 0) {  // no line through neighbours: nearest available node
            int best = -1, bd = 1 << 30;
            for (int v2 = 0; v2 < nv; ++v2)
              for (int u2 = 0; u2 < nu; ++u2)
                if (avail(u2, v2, k) && std::abs(u2 - u) + std::abs(v2 - vv) < bd)
                  bd = std::abs(u2 - u) + std::abs(v2 - vv), best = id(u2, v2, k);
            if (best < 0) return false;
            add(best, 1.0, best, 0.0);
          }
          for (int c = 0; c < 6; ++c) v[6 * id(u, vv, k) + c] = acc[c] / count;
        }
    auto model = MakeLinearModel(lat.origin, lat.A, lat.dims, std::move(v), o.linear_iterations);
    for (int i : test) {
      Vec3 a, b;
      model->Eval(t.p[i], &a, &b);
      dp->push_back(a);
      w->push_back(b);
    }
    return true;
  };
  if (!CrossValidate(t, fit_predict, &fit.cv))
    return FailedPrecondition("the linear model's cross-validation failed");
  auto model = MakeLinearModel(lat.origin, lat.A, lat.dims, node, o.linear_iterations);
  fit.params = model->ParamsJson();
  fit.description = "trilinear on a " + std::to_string(nu) + "x" + std::to_string(nv) + "x" +
                    std::to_string(nk) + " lattice, " + std::to_string(o.linear_iterations) +
                    " fixed-point iterations";
  return fit;
}

// ---------------------------------------------------------------------------
// RBF

namespace {

struct RbfSolution {
  Eigen::MatrixXd weights;  // n x 6
  Eigen::Matrix<double, 4, 6> poly;
};

double Kernel(bool cubic, double r) { return cubic ? r * r * r : r; }

bool SolveRbf(const std::vector<Vec3>& x, const Eigen::MatrixXd& F, const std::vector<int>& idx, bool cubic,
              double lambda, RbfSolution* sol) {
  const int n = static_cast<int>(idx.size());
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + 4, n + 4);
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n + 4, 6);
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) K(a, b) = Kernel(cubic, (x[idx[a]] - x[idx[b]]).norm());
    K(a, a) += lambda;
    K(a, n) = K(n, a) = 1.0;
    for (int d = 0; d < 3; ++d) K(a, n + 1 + d) = K(n + 1 + d, a) = x[idx[a]][d];
    rhs.row(a) = F.row(idx[a]);
  }
  const Eigen::MatrixXd c = K.partialPivLu().solve(rhs);
  if (!c.allFinite()) return false;
  // Reject numerically singular systems (duplicate centres without smoothing).
  if ((K * c - rhs).norm() > 1e-6 * (1.0 + rhs.norm())) return false;
  sol->weights = c.topRows(n);
  sol->poly = c.bottomRows(4);
  return true;
}

Eigen::Matrix<double, 1, 6> EvalRbf(const std::vector<Vec3>& x, const std::vector<int>& idx, bool cubic,
                                    const RbfSolution& s, const Vec3& q) {
  Eigen::Matrix<double, 1, 6> out = s.poly.row(0) + q.x() * s.poly.row(1) + q.y() * s.poly.row(2) +
                                    q.z() * s.poly.row(3);
  for (size_t a = 0; a < idx.size(); ++a) out += Kernel(cubic, (q - x[idx[a]]).norm()) * s.weights.row(a);
  return out;
}

std::vector<double> RowMajor(const Eigen::MatrixXd& m) {
  std::vector<double> v;
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) v.push_back(m(r, c));
  return v;
}

nlohmann::json VecJson(const Vec3& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }

}  // namespace

Result<FamilyFit> FitRbfFamily(const Targets& t, const Volume& vol, const FieldCorrectionOptions& o) {
  const int N = static_cast<int>(t.p.size());
  const Vec3 center = 0.5 * (vol.lo + vol.hi);
  // Per-axis scaling to [-1, 1]: the grid step along the pole (0.15 m) and
  // across the grid (0.25 m) then look alike to the isotropic kernel.
  Vec3 scale = 0.5 * (vol.hi - vol.lo);
  const double smax = std::max(scale.maxCoeff(), 1e-3);
  for (int a = 0; a < 3; ++a) scale[a] = std::max({scale[a], 0.1 * smax, 1e-3});
  std::vector<Vec3> x(N);
  Eigen::MatrixXd F(N, 6);
  for (int i = 0; i < N; ++i) {
    x[i] = (vol.ToFrame(t.p[i]) - center).cwiseQuotient(scale);
    F.block<1, 3>(i, 0) = t.dp[i].transpose();
    F.block<1, 3>(i, 3) = t.w[i].transpose();
  }
  struct Best {
    double err = 1e300;
    double lambda = 0;
    CvPrediction cv;
  };
  double best_score = 1e300;
  Best best_pos, best_rot;
  bool best_cubic = true;
  for (const std::string& kname : o.rbf_kernels) {
    const bool cubic = kname == "cubic";
    Best bp, br;
    for (double lambda : o.rbf_smoothing) {
      CvPrediction cv;
      auto fit_predict = [&](const std::vector<int>& train, const std::vector<int>& test,
                             std::vector<Vec3>* dp, std::vector<Vec3>* w) {
        RbfSolution s;
        if (!SolveRbf(x, F, train, cubic, lambda, &s)) return false;
        for (int i : test) {
          const auto r = EvalRbf(x, train, cubic, s, x[i]);
          dp->push_back(r.head<3>().transpose());
          w->push_back(r.tail<3>().transpose());
        }
        return true;
      };
      if (!CrossValidate(t, fit_predict, &cv)) continue;
      const ErrorStats e = Errors(t, cv.dp, cv.w);
      if (e.pos_rms < bp.err) bp = {e.pos_rms, lambda, cv};
      if (e.rot_rms < br.err) br = {e.rot_rms, lambda, cv};
    }
    if (bp.err == 1e300) continue;
    const double score = bp.err / kPosUnit + br.err / kRotUnit;
    if (score < best_score) {
      best_score = score;
      best_pos = bp;
      best_rot = br;
      best_cubic = cubic;
    }
  }
  if (best_score == 1e300)
    return FailedPrecondition("no RBF candidate could be solved (duplicate measured positions?)");

  std::vector<int> all(N);
  for (int i = 0; i < N; ++i) all[i] = i;
  RbfSolution sp, sr;
  if (!SolveRbf(x, F, all, best_cubic, best_pos.lambda, &sp) ||
      !SolveRbf(x, F, all, best_cubic, best_rot.lambda, &sr))
    return FailedPrecondition("the final RBF system is singular");
  Eigen::MatrixXd W(N, 6);
  W << sp.weights.leftCols(3), sr.weights.rightCols(3);
  Eigen::MatrixXd P(4, 6);
  P << sp.poly.leftCols(3), sr.poly.rightCols(3);

  FamilyFit fit;
  fit.cv.dp = best_pos.cv.dp;
  fit.cv.w = best_rot.cv.w;
  std::vector<double> centers;
  for (const Vec3& c : x) centers.insert(centers.end(), {c.x(), c.y(), c.z()});
  fit.params["kernel"] = best_cubic ? "cubic" : "linear";
  fit.params["center"] = VecJson(center);
  fit.params["scale_m"] = VecJson(scale);
  fit.params["centers"] = centers;
  fit.params["weights"] = RowMajor(W);
  fit.params["polynomial"] = RowMajor(P);
  fit.params["smoothing_position"] = best_pos.lambda;
  fit.params["smoothing_orientation"] = best_rot.lambda;
  fit.description = std::string(best_cubic ? "cubic" : "linear") + " kernel, smoothing " +
                    Fmt("%g", best_pos.lambda) + " (position) / " + Fmt("%g", best_rot.lambda) +
                    " (orientation)";
  return fit;
}

// ---------------------------------------------------------------------------
// Polynomial

namespace {

Eigen::MatrixXd Design(const std::vector<Vec3>& x, const std::vector<int>& idx,
                       const std::vector<std::array<int, 3>>& mono) {
  Eigen::MatrixXd D(idx.size(), mono.size());
  for (size_t r = 0; r < idx.size(); ++r)
    for (size_t c = 0; c < mono.size(); ++c)
      D(r, c) = std::pow(x[idx[r]].x(), mono[c][0]) * std::pow(x[idx[r]].y(), mono[c][1]) *
                std::pow(x[idx[r]].z(), mono[c][2]);
  return D;
}

// Ridge least squares: min |D c - F|^2 + ridge * n * |c without constant|^2.
bool SolvePoly(const std::vector<Vec3>& x, const Eigen::MatrixXd& F, const std::vector<int>& idx,
               int degree, double ridge, Eigen::MatrixXd* coeffs) {
  const auto mono = PolyMonomials(degree);
  const int n = static_cast<int>(idx.size()), m = static_cast<int>(mono.size());
  if (ridge == 0.0 && n < m) return false;
  const int extra = ridge > 0 ? m - 1 : 0;
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(n + extra, m);
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(n + extra, F.cols());
  D.topRows(n) = Design(x, idx, mono);
  for (int r = 0; r < n; ++r) R.row(r) = F.row(idx[r]);
  for (int e = 0; e < extra; ++e) D(n + e, 1 + e) = std::sqrt(ridge * n);
  auto qr = D.colPivHouseholderQr();
  if (qr.rank() < m) return false;
  *coeffs = qr.solve(R);
  return coeffs->allFinite();
}

}  // namespace

Result<FamilyFit> FitPolyFamily(const Targets& t, const Volume& vol, const FieldCorrectionOptions& o) {
  const int N = static_cast<int>(t.p.size());
  const Vec3 center = 0.5 * (vol.lo + vol.hi);
  Vec3 half = 0.5 * (vol.hi - vol.lo);
  const double hmax = std::max(half.maxCoeff(), 1e-3);
  for (int a = 0; a < 3; ++a) half[a] = std::max({half[a], 0.1 * hmax, 1e-3});
  std::vector<Vec3> x(N);
  Eigen::MatrixXd F(N, 6);
  for (int i = 0; i < N; ++i) {
    x[i] = (vol.ToFrame(t.p[i]) - center).cwiseQuotient(half);
    F.block<1, 3>(i, 0) = t.dp[i].transpose();
    F.block<1, 3>(i, 3) = t.w[i].transpose();
  }
  struct Best {
    double err = 1e300;
    int degree = 0;
    double ridge = 0;
    CvPrediction cv;
  };
  Best bp, br;
  for (int degree : o.poly_degrees)
    for (double ridge : o.poly_ridge) {
      CvPrediction cv;
      auto fit_predict = [&](const std::vector<int>& train, const std::vector<int>& test,
                             std::vector<Vec3>* dp, std::vector<Vec3>* w) {
        Eigen::MatrixXd c;
        if (!SolvePoly(x, F, train, degree, ridge, &c)) return false;
        const Eigen::MatrixXd pred = Design(x, test, PolyMonomials(degree)) * c;
        for (size_t k = 0; k < test.size(); ++k) {
          dp->push_back(pred.block<1, 3>(k, 0).transpose());
          w->push_back(pred.block<1, 3>(k, 3).transpose());
        }
        return true;
      };
      if (!CrossValidate(t, fit_predict, &cv)) continue;
      const ErrorStats e = Errors(t, cv.dp, cv.w);
      if (e.pos_rms < bp.err) bp = {e.pos_rms, degree, ridge, cv};
      if (e.rot_rms < br.err) br = {e.rot_rms, degree, ridge, cv};
    }
  if (bp.err == 1e300) return FailedPrecondition("no polynomial candidate could be fitted (too few points)");

  std::vector<int> all(N);
  for (int i = 0; i < N; ++i) all[i] = i;
  Eigen::MatrixXd cp, cr;
  if (!SolvePoly(x, F.leftCols(3), all, bp.degree, bp.ridge, &cp) ||
      !SolvePoly(x, F.rightCols(3), all, br.degree, br.ridge, &cr))
    return FailedPrecondition("the final polynomial fit is rank-deficient");
  FamilyFit fit;
  fit.cv.dp = bp.cv.dp;
  fit.cv.w = br.cv.w;
  fit.params["center"] = VecJson(center);
  fit.params["half_extent"] = VecJson(half);
  fit.params["position"] = {{"degree", bp.degree}, {"ridge", bp.ridge}, {"coeffs", RowMajor(cp)}};
  fit.params["orientation"] = {{"degree", br.degree}, {"ridge", br.ridge}, {"coeffs", RowMajor(cr)}};
  fit.description = "degree " + std::to_string(bp.degree) + ", ridge " + Fmt("%g", bp.ridge) +
                    " (position) / degree " + std::to_string(br.degree) + ", ridge " + Fmt("%g", br.ridge) +
                    " (orientation)";
  return fit;
}

}  // namespace closecap::field_calibration
