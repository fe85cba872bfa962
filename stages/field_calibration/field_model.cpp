// The field models: evaluation, (de)serialisation of their parameters.
#include "stages/field_calibration/field_model.h"

#include <algorithm>
#include <cmath>

namespace closecap::field_calibration {

Quat ExpRotation(const Vec3& w) {
  const double theta = w.norm();
  if (theta < 1e-12) return Quat(1.0, 0.5 * w.x(), 0.5 * w.y(), 0.5 * w.z()).normalized();
  const double s = std::sin(0.5 * theta) / theta;
  return Quat(std::cos(0.5 * theta), s * w.x(), s * w.y(), s * w.z());
}

Vec3 LogRotation(const Quat& q_in) {
  Quat q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2.0 * v;
  return (2.0 * std::atan2(s, q.w()) / s) * v;
}

// ---------------------------------------------------------------------------
// Volume

bool Volume::Inside(const Vec3& p) const {
  const Vec3 f = ToFrame(p);
  return (f.array() >= lo.array()).all() && (f.array() <= hi.array()).all();
}

Vec3 Volume::ClampGrown(const Vec3& p) const {
  const Vec3 f = ToFrame(p);
  const Vec3 g = f.cwiseMax(lo - Vec3::Constant(margin_m)).cwiseMin(hi + Vec3::Constant(margin_m));
  if (g == f) return p;
  return origin + frame_from_world.transpose() * g;
}

namespace {

nlohmann::json VecJson(const Vec3& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }

nlohmann::json DoublesJson(const std::vector<double>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (double x : v) a.push_back(x);
  return a;
}

Status ReadDoubles(const nlohmann::json& j, const char* key, size_t n, const std::string& where,
                   std::vector<double>* out) {
  auto it = j.find(key);
  if (it == j.end() || !it->is_array())
    return DataLoss(where + ": missing array '" + key + "'");
  if (n != 0 && it->size() != n)
    return DataLoss(where + ": '" + key + "' has " + std::to_string(it->size()) + " values, expected " +
                    std::to_string(n));
  out->clear();
  for (const auto& x : *it) {
    if (!x.is_number()) return DataLoss(where + ": '" + key + "' holds a non-number");
    const double d = x.get<double>();
    if (!std::isfinite(d)) return DataLoss(where + ": '" + key + "' holds a non-finite value");
    out->push_back(d);
  }
  return Status::Ok();
}

Status ReadVec3(const nlohmann::json& j, const char* key, const std::string& where, Vec3* out) {
  std::vector<double> v;
  CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, key, 3, where, &v));
  *out = Vec3(v[0], v[1], v[2]);
  return Status::Ok();
}

Status ReadNumber(const nlohmann::json& j, const char* key, const std::string& where, double* out) {
  auto it = j.find(key);
  if (it == j.end() || !it->is_number() || !std::isfinite(it->get<double>()))
    return DataLoss(where + ": missing or invalid number '" + key + "'");
  *out = it->get<double>();
  return Status::Ok();
}

Status ReadInt(const nlohmann::json& j, const char* key, const std::string& where, int lo, int hi,
               int* out) {
  auto it = j.find(key);
  if (it == j.end() || !it->is_number_integer())
    return DataLoss(where + ": missing or invalid integer '" + key + "'");
  const long long v = it->get<long long>();
  if (v < lo || v > hi)
    return DataLoss(where + ": '" + key + "' = " + std::to_string(v) + " outside [" + std::to_string(lo) +
                    ", " + std::to_string(hi) + "]");
  *out = static_cast<int>(v);
  return Status::Ok();
}

}  // namespace

nlohmann::json Volume::ToJson() const {
  nlohmann::json j;
  j["origin_m"] = VecJson(origin);
  std::vector<double> r(frame_from_world.data(), frame_from_world.data() + 9);  // column-major
  j["frame_from_world_colmajor"] = DoublesJson(r);
  j["lo_m"] = VecJson(lo);
  j["hi_m"] = VecJson(hi);
  j["margin_m"] = margin_m;
  return j;
}

Result<Volume> Volume::FromJson(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) return DataLoss(where + ": 'volume' is not an object");
  Volume v;
  CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "origin_m", where, &v.origin));
  std::vector<double> r;
  CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, "frame_from_world_colmajor", 9, where, &r));
  v.frame_from_world = Eigen::Map<const Mat3>(r.data());
  if ((v.frame_from_world * v.frame_from_world.transpose() - Mat3::Identity()).norm() > 1e-6)
    return DataLoss(where + ": volume frame is not a rotation");
  CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "lo_m", where, &v.lo));
  CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "hi_m", where, &v.hi));
  CLOSECAP_RETURN_IF_ERROR(ReadNumber(j, "margin_m", where, &v.margin_m));
  if (!(v.lo.array() <= v.hi.array()).all() || v.margin_m < 0)
    return DataLoss(where + ": volume box is empty or its margin negative");
  return v;
}

// ---------------------------------------------------------------------------
// Linear (the seed paper's baseline): trilinear interpolation on the lattice.

namespace {

class LinearModel final : public FieldModel {
 public:
  // `node_error`: per node, the forward error (measured - true position, then
  // the rotation vector of q_meas * q_true^-1), 6 values.
  LinearModel(const Vec3& origin, const Mat3& A, std::array<int, 3> dims, std::vector<double> node_error,
              int iterations)
      : origin_(origin), A_(A), A_inv_(A.inverse()), dims_(dims), node_(std::move(node_error)),
        iterations_(iterations) {}

  const std::string& Name() const override {
    static const std::string n = "linear";
    return n;
  }

  void Eval(const Vec3& p, Vec3* dp, Vec3* w) const override {
    // Invert p_meas = p_true + e(p_true): fixed point p_true <- p_meas - e(p_true).
    Vec3 g = A_inv_ * (p - origin_);
    double e[6];
    for (int it = 0; it < iterations_; ++it) {
      Trilinear(g, 3, e);
      g = A_inv_ * (p - Vec3(e[0], e[1], e[2]) - origin_);
    }
    Trilinear(g, 6, e);
    *dp = -Vec3(e[0], e[1], e[2]);
    *w = -Vec3(e[3], e[4], e[5]);
  }

  nlohmann::json ParamsJson() const override {
    nlohmann::json j;
    j["origin_m"] = VecJson(origin_);
    j["lattice_colmajor"] = DoublesJson(std::vector<double>(A_.data(), A_.data() + 9));
    j["dims"] = {dims_[0], dims_[1], dims_[2]};
    j["node_error"] = DoublesJson(node_);
    j["iterations"] = iterations_;
    return j;
  }

 private:
  void Trilinear(const Vec3& g, int channels, double* out) const {
    int i0[3];
    double f[3];
    for (int a = 0; a < 3; ++a) {
      const int n = dims_[a];
      if (n == 1) {
        i0[a] = 0;
        f[a] = 0.0;
        continue;
      }
      const double x = std::clamp(g[a], 0.0, double(n - 1));
      i0[a] = std::min(static_cast<int>(x), n - 2);
      f[a] = x - i0[a];
    }
    for (int c = 0; c < channels; ++c) out[c] = 0.0;
    const int su = 1, sv = dims_[0], sk = dims_[0] * dims_[1];
    for (int corner = 0; corner < 8; ++corner) {
      const int du = corner & 1, dv = (corner >> 1) & 1, dk = (corner >> 2) & 1;
      if ((du && dims_[0] == 1) || (dv && dims_[1] == 1) || (dk && dims_[2] == 1)) continue;
      const double wgt = (du ? f[0] : 1 - f[0]) * (dv ? f[1] : 1 - f[1]) * (dk ? f[2] : 1 - f[2]);
      const double* v = &node_[6 * ((i0[0] + du) * su + (i0[1] + dv) * sv + (i0[2] + dk) * sk)];
      for (int c = 0; c < channels; ++c) out[c] += wgt * v[c];
    }
  }

  Vec3 origin_;
  Mat3 A_, A_inv_;
  std::array<int, 3> dims_;
  std::vector<double> node_;
  int iterations_;
};

// ---------------------------------------------------------------------------
// RBF: polyharmonic kernel + linear polynomial, in normalised coordinates.

class RbfModel final : public FieldModel {
 public:
  RbfModel(bool cubic, const Vec3& center, const Vec3& scale, std::vector<double> centers,
           std::vector<double> weights, std::vector<double> poly, double lambda_pos, double lambda_rot)
      : cubic_(cubic), center_(center), scale_(scale), weights_(std::move(weights)),
        poly_(std::move(poly)), lambda_pos_(lambda_pos), lambda_rot_(lambda_rot) {
    const size_t n = centers.size() / 3;
    cx_.resize(n);
    cy_.resize(n);
    cz_.resize(n);
    for (size_t i = 0; i < n; ++i) {
      cx_[i] = centers[3 * i];
      cy_[i] = centers[3 * i + 1];
      cz_[i] = centers[3 * i + 2];
    }
  }

  const std::string& Name() const override {
    static const std::string n = "rbf";
    return n;
  }

  void Eval(const Vec3& p, Vec3* dp, Vec3* w) const override {
    const Vec3 x = (volume.ToFrame(p) - center_).cwiseQuotient(scale_);
    double acc[6];
    for (int c = 0; c < 6; ++c)
      acc[c] = poly_[c] + x.x() * poly_[6 + c] + x.y() * poly_[12 + c] + x.z() * poly_[18 + c];
    const size_t n = cx_.size();
    const double* W = weights_.data();
    double a0 = 0, a1 = 0, a2 = 0, a3 = 0, a4 = 0, a5 = 0;
    for (size_t i = 0; i < n; ++i) {
      const double ux = x.x() - cx_[i], uy = x.y() - cy_[i], uz = x.z() - cz_[i];
      const double r2 = ux * ux + uy * uy + uz * uz;
      const double r = std::sqrt(r2);
      const double phi = cubic_ ? r * r2 : r;
      const double* wi = W + 6 * i;
      a0 += phi * wi[0];
      a1 += phi * wi[1];
      a2 += phi * wi[2];
      a3 += phi * wi[3];
      a4 += phi * wi[4];
      a5 += phi * wi[5];
    }
    *dp = Vec3(acc[0] + a0, acc[1] + a1, acc[2] + a2);
    *w = Vec3(acc[3] + a3, acc[4] + a4, acc[5] + a5);
  }

  nlohmann::json ParamsJson() const override {
    nlohmann::json j;
    j["kernel"] = cubic_ ? "cubic" : "linear";
    j["center"] = VecJson(center_);
    j["scale_m"] = VecJson(scale_);
    std::vector<double> c;
    for (size_t i = 0; i < cx_.size(); ++i) {
      c.push_back(cx_[i]);
      c.push_back(cy_[i]);
      c.push_back(cz_[i]);
    }
    j["centers"] = DoublesJson(c);
    j["weights"] = DoublesJson(weights_);
    j["polynomial"] = DoublesJson(poly_);
    j["smoothing_position"] = lambda_pos_;
    j["smoothing_orientation"] = lambda_rot_;
    return j;
  }

 private:
  bool cubic_;
  Vec3 center_;
  Vec3 scale_;
  std::vector<double> cx_, cy_, cz_;
  std::vector<double> weights_;  // 6 per center: dp (3), w (3)
  std::vector<double> poly_;     // 4 x 6: constant, x, y, z rows
  double lambda_pos_, lambda_rot_;
};

// ---------------------------------------------------------------------------
// Polynomial of total degree d in per-axis normalised coordinates.

class PolyModel final : public FieldModel {
 public:
  struct Part {
    int degree = 0;
    double ridge = 0.0;
    std::vector<double> coeffs;  // 3 per monomial
    std::vector<std::array<int, 3>> exponents;
  };
  PolyModel(const Vec3& center, const Vec3& half, Part pos, Part rot)
      : center_(center), half_(half), pos_(std::move(pos)), rot_(std::move(rot)) {
    pos_.exponents = Monomials(pos_.degree);
    rot_.exponents = Monomials(rot_.degree);
    max_degree_ = std::max(pos_.degree, rot_.degree);
  }

  const std::string& Name() const override {
    static const std::string n = "poly";
    return n;
  }

  void Eval(const Vec3& p, Vec3* dp, Vec3* w) const override {
    const Vec3 x = (volume.ToFrame(p) - center_).cwiseQuotient(half_);
    double pw[3][kMaxDegree + 1];
    for (int a = 0; a < 3; ++a) {
      pw[a][0] = 1.0;
      for (int d = 1; d <= max_degree_; ++d) pw[a][d] = pw[a][d - 1] * x[a];
    }
    *dp = Sum(pos_, pw);
    *w = Sum(rot_, pw);
  }

  nlohmann::json ParamsJson() const override {
    nlohmann::json j;
    j["center"] = VecJson(center_);
    j["half_extent"] = VecJson(half_);
    auto part = [](const Part& p) {
      nlohmann::json q;
      q["degree"] = p.degree;
      q["ridge"] = p.ridge;
      q["coeffs"] = DoublesJson(p.coeffs);
      return q;
    };
    j["position"] = part(pos_);
    j["orientation"] = part(rot_);
    return j;
  }

  static constexpr int kMaxDegree = 6;

  // Monomials x^a y^b z^c with a + b + c <= degree, in a fixed order.
  static std::vector<std::array<int, 3>> Monomials(int degree) {
    std::vector<std::array<int, 3>> m;
    for (int t = 0; t <= degree; ++t)
      for (int a = t; a >= 0; --a)
        for (int b = t - a; b >= 0; --b) m.push_back({a, b, t - a - b});
    return m;
  }

 private:
  static Vec3 Sum(const Part& part, const double (*pw)[kMaxDegree + 1]) {
    double s0 = 0, s1 = 0, s2 = 0;
    const double* c = part.coeffs.data();
    for (size_t i = 0; i < part.exponents.size(); ++i) {
      const auto& e = part.exponents[i];
      const double m = pw[0][e[0]] * pw[1][e[1]] * pw[2][e[2]];
      s0 += m * c[3 * i];
      s1 += m * c[3 * i + 1];
      s2 += m * c[3 * i + 2];
    }
    return Vec3(s0, s1, s2);
  }

  Vec3 center_, half_;
  Part pos_, rot_;
  int max_degree_ = 0;
};

// ---------------------------------------------------------------------------
// Composite: position from one family, orientation from another (the two
// fields are independent, and cross-validation may favour different families).

// No correction: the orientation part of a composite whose orientation field
// did not cross-validate better than the raw readings.
class NoneModel final : public FieldModel {
 public:
  const std::string& Name() const override {
    static const std::string name = "none";
    return name;
  }
  void Eval(const Vec3&, Vec3* dp, Vec3* w) const override {
    *dp = Vec3::Zero();
    *w = Vec3::Zero();
  }
  nlohmann::json ParamsJson() const override { return nlohmann::json::object(); }
};

class CompositeModel final : public FieldModel {
 public:
  CompositeModel(std::shared_ptr<const FieldModel> pos, std::shared_ptr<const FieldModel> rot)
      : pos_(std::move(pos)), rot_(std::move(rot)), name_(pos_->Name() + "+" + rot_->Name()) {}
  const std::string& Name() const override { return name_; }
  std::string Kind() const override { return "composite"; }
  void Eval(const Vec3& p, Vec3* dp, Vec3* w) const override {
    Vec3 unused;
    pos_->Eval(p, dp, &unused);
    rot_->Eval(p, &unused, w);
  }
  nlohmann::json ParamsJson() const override {
    nlohmann::json j;
    j["position"] = {{"model", pos_->Name()}, {"params", pos_->ParamsJson()}};
    j["orientation"] = {{"model", rot_->Name()}, {"params", rot_->ParamsJson()}};
    return j;
  }
 private:
  std::shared_ptr<const FieldModel> pos_, rot_;
  std::string name_;
};

}  // namespace

std::shared_ptr<FieldModel> MakeLinearModel(const Vec3& origin, const Mat3& A, std::array<int, 3> dims,
                                            std::vector<double> node_error, int iterations) {
  return std::make_shared<LinearModel>(origin, A, dims, std::move(node_error), iterations);
}

std::vector<std::array<int, 3>> PolyMonomials(int degree) { return PolyModel::Monomials(degree); }

Result<std::shared_ptr<const FieldModel>> ModelFromJson(const std::string& name,
                                                        const nlohmann::json& j,
                                                        const Volume& volume,
                                                        const std::string& where_in) {
  const std::string where = where_in + ", model '" + name + "'";
  if (!j.is_object()) return DataLoss(where + ": 'params' is not an object");
  std::shared_ptr<FieldModel> model;
  if (name == "linear") {
    Vec3 origin;
    CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "origin_m", where, &origin));
    std::vector<double> a, dims_d, node;
    CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, "lattice_colmajor", 9, where, &a));
    const Mat3 A = Eigen::Map<const Mat3>(a.data());
    if (!(std::abs(A.determinant()) > 1e-12)) return DataLoss(where + ": lattice matrix is singular");
    CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, "dims", 3, where, &dims_d));
    std::array<int, 3> dims;
    size_t nodes = 1;
    for (int i = 0; i < 3; ++i) {
      dims[i] = static_cast<int>(dims_d[i]);
      if (dims[i] < 1 || dims[i] > 1000 || dims[i] != dims_d[i])
        return DataLoss(where + ": invalid lattice dims");
      nodes *= dims[i];
    }
    CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, "node_error", 6 * nodes, where, &node));
    int iterations = 0;
    CLOSECAP_RETURN_IF_ERROR(ReadInt(j, "iterations", where, 0, 100, &iterations));
    model = MakeLinearModel(origin, A, dims, std::move(node), iterations);
  } else if (name == "rbf") {
    auto k = j.find("kernel");
    if (k == j.end() || !k->is_string() || (*k != "cubic" && *k != "linear"))
      return DataLoss(where + ": 'kernel' must be \"cubic\" or \"linear\"");
    Vec3 center, scale;
    double lp = 0, lr = 0;
    CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "center", where, &center));
    CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "scale_m", where, &scale));
    if (!(scale.array() > 0).all()) return DataLoss(where + ": 'scale_m' must be positive");
    CLOSECAP_RETURN_IF_ERROR(ReadNumber(j, "smoothing_position", where, &lp));
    CLOSECAP_RETURN_IF_ERROR(ReadNumber(j, "smoothing_orientation", where, &lr));
    std::vector<double> centers, weights, poly;
    CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, "centers", 0, where, &centers));
    if (centers.empty() || centers.size() % 3 != 0)
      return DataLoss(where + ": 'centers' must hold 3 values per center");
    CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, "weights", 2 * centers.size(), where, &weights));
    CLOSECAP_RETURN_IF_ERROR(ReadDoubles(j, "polynomial", 24, where, &poly));
    model = std::make_shared<RbfModel>(*k == "cubic", center, scale, std::move(centers), std::move(weights),
                                       std::move(poly), lp, lr);
  } else if (name == "poly") {
    Vec3 center, half;
    CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "center", where, &center));
    CLOSECAP_RETURN_IF_ERROR(ReadVec3(j, "half_extent", where, &half));
    if (!(half.array() > 0).all()) return DataLoss(where + ": 'half_extent' must be positive");
    PolyModel::Part parts[2];
    const char* keys[2] = {"position", "orientation"};
    for (int i = 0; i < 2; ++i) {
      auto it = j.find(keys[i]);
      if (it == j.end() || !it->is_object()) return DataLoss(where + ": missing object '" + keys[i] + "'");
      const std::string w2 = where + "." + keys[i];
      CLOSECAP_RETURN_IF_ERROR(ReadInt(*it, "degree", w2, 0, PolyModel::kMaxDegree, &parts[i].degree));
      CLOSECAP_RETURN_IF_ERROR(ReadNumber(*it, "ridge", w2, &parts[i].ridge));
      const size_t m = PolyModel::Monomials(parts[i].degree).size();
      CLOSECAP_RETURN_IF_ERROR(ReadDoubles(*it, "coeffs", 3 * m, w2, &parts[i].coeffs));
    }
    model = std::make_shared<PolyModel>(center, half, std::move(parts[0]), std::move(parts[1]));
  } else if (name == "none") {
    model = std::make_shared<NoneModel>();
  } else if (name == "composite") {
    std::shared_ptr<const FieldModel> parts[2];
    const char* keys[2] = {"position", "orientation"};
    for (int i = 0; i < 2; ++i) {
      auto it = j.find(keys[i]);
      if (it == j.end() || !it->is_object() || !it->contains("model") || !(*it)["model"].is_string() ||
          (*it)["model"] == "composite" || !it->contains("params"))
        return DataLoss(where + ": '" + keys[i] + "' must name a model (linear, rbf, poly, none) and its params");
      CLOSECAP_ASSIGN_OR_RETURN(parts[i], ModelFromJson((*it)["model"].get<std::string>(), (*it)["params"], volume,
                                                        where_in + ", " + keys[i]));
    }
    model = std::make_shared<CompositeModel>(parts[0], parts[1]);
  } else {
    return DataLoss(where_in + ": unknown model '" + name + "' (expected linear, rbf, poly or composite)");
  }
  model->volume = volume;
  return std::shared_ptr<const FieldModel>(std::move(model));
}

}  // namespace closecap::field_calibration
