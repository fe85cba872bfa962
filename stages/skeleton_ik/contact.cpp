#include "stages/skeleton_ik/contact.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/log.h"
#include "pipeline/ply/ply.h"

namespace closecap::actor {

namespace {

constexpr double kMm = 1e-3;
constexpr double kDeg = M_PI / 180.0;

nlohmann::json Round(double v, double scale) { return std::round(v * scale) / scale; }

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::istringstream is(line);
  while (std::getline(is, cell, ',')) cells.push_back(cell);
  if (!line.empty() && line.back() == ',') cells.push_back("");
  return cells;
}

bool ParseNumber(const std::string& s, double* v) {
  try {
    size_t used = 0;
    *v = std::stod(s, &used);
    return used == s.size() && std::isfinite(*v);
  } catch (...) {
    return false;
  }
}

// World pose of every joint of one finger chain (and its tip) from the hand's
// world pose: the chain part of skeleton::ForwardKinematics (only the chain's
// entries of `world_from_joint`, indexed like the skeleton, are written).
void ChainFk(const skeleton::Skeleton& sk, const FingerModel& f, const Rigid3& world_from_base,
             const skeleton::JointAngles& angles, std::vector<Rigid3>* world_from_joint) {
  (*world_from_joint)[f.base_parent] = world_from_base;
  auto place = [&](int j) {
    const auto& jt = sk.joints[j];
    (*world_from_joint)[j] = (*world_from_joint)[jt.parent] * Rigid3(skeleton::LocalRotation(jt, angles[j]), jt.offset);
  };
  for (int j : f.joints) place(j);
  for (const auto& c : f.capsules) place(c.to_joint);  // the tip end site (chain joints again: same value)
}

// Object poses present at one tracker frame.
struct PlacedObject {
  const ContactObject* object;
  Rigid3 object_from_world;
};
std::vector<PlacedObject> ObjectsAt(const std::vector<ContactObject>& objects, uint64_t frame) {
  std::vector<PlacedObject> out;
  for (const auto& o : objects) {
    auto it = o.world_from_object.find(frame);
    if (it != o.world_from_object.end()) out.push_back({&o, it->second.Inverse()});
  }
  return out;
}

// Axis sample points of a finger's capsules with their radii.
struct AxisPoint {
  Vec3 world;
  double radius_m;
};
void CapsulePoints(const FingerModel& f, const std::vector<Rigid3>& world_from_joint, int samples,
                   std::vector<AxisPoint>* out) {
  out->clear();
  for (const auto& c : f.capsules) {
    const Vec3 a = world_from_joint[c.from_joint].translation;
    Vec3 b = world_from_joint[c.to_joint].translation;
    // The fingertip end site is the skin's end: the capsule's cap ends there.
    if (c.distal && (b - a).norm() > c.radius_m) b -= c.radius_m * (b - a).normalized();
    for (int k = 0; k < samples; ++k) out->push_back({a + (b - a) * (k / double(samples - 1)), c.radius_m});
  }
}

// Signed distance of a world point to the nearest placed object. An object
// whose bounding sphere is farther than `cull_m` is not queried: the gap to
// its sphere stands in, a lower bound of the distance (+inf with no object).
double SignedDistance(const std::vector<PlacedObject>& placed, const Vec3& world, double cull_m,
                      const ContactObject** nearest = nullptr) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& p : placed) {
    const Vec3 q = p.object_from_world * world;
    const double gap = (q - p.object->centre).norm() - p.object->bound_radius_m;
    if (gap > cull_m) {
      best = std::min(best, gap);
      continue;
    }
    const double d = (*p.object->sdf)(q);
    if (d < best) {
      best = d;
      if (nearest) *nearest = p.object;
    }
  }
  return best;
}

// Deepest penetration (radius - signed distance, may be negative = gap) of a finger.
double FingerDepth(const FingerModel& f, const std::vector<Rigid3>& world_from_joint,
                   const std::vector<PlacedObject>& placed, const ContactOptions& o, std::vector<AxisPoint>* scratch,
                   const ContactObject** nearest = nullptr, int* deepest_capsule = nullptr) {
  CapsulePoints(f, world_from_joint, o.samples_per_segment, scratch);
  double depth = -std::numeric_limits<double>::infinity();
  // The last queried point: a signed distance field is 1-Lipschitz, so a point
  // near one far from every surface is far too and needs no query (its depth
  // is below -contact_distance_m, which no caller tells apart from "no contact").
  Vec3 last = Vec3::Zero();
  double last_sd = -std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < scratch->size(); ++k) {
    const auto& p = (*scratch)[k];
    if (last_sd - (p.world - last).norm() - p.radius_m > o.contact_distance_m) {
      depth = std::max(depth, -o.contact_distance_m - 1e-3);
      continue;
    }
    const ContactObject* n = nullptr;
    const double sd = SignedDistance(placed, p.world, o.contact_distance_m + p.radius_m + 0.01, &n);
    last = p.world;
    last_sd = sd;
    const double d = p.radius_m - sd;
    if (d > depth) {
      depth = d;
      if (nearest) *nearest = n;
      if (deepest_capsule) *deepest_capsule = static_cast<int>(k) / o.samples_per_segment;
    }
  }
  return depth;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double x = q * (v.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(x));
  const size_t j = std::min(i + 1, v.size() - 1);
  return v[i] + (x - i) * (v[j] - v[i]);
}

}  // namespace

Status ContactOptions::Check() const {
  for (double r : {proximal_radius_m, middle_radius_m, distal_radius_m})
    if (!(r >= 0 && r <= 0.015))
      return InvalidArgument("skeleton_ik.contacts: capsule radii must be in [0, 15] mm (a finger is at most 3 cm thick)");
  if (samples_per_segment < 2 || samples_per_segment > 50)
    return InvalidArgument("skeleton_ik.contacts.samples_per_segment must be in [2, 50] (both capsule ends are sampled)");
  if (!(contact_distance_m >= 0)) return InvalidArgument("skeleton_ik.contacts.contact_distance_mm must be >= 0");
  if (!(resolve_above_m >= 0)) return InvalidArgument("skeleton_ik.contacts.resolve_above_mm must be >= 0");
  if (!(target_clearance_m >= 0 && target_clearance_m < 0.005))
    return InvalidArgument("skeleton_ik.contacts.target_clearance_mm must be in [0, 5)");
  if (!(penetration_weight > 0)) return InvalidArgument("skeleton_ik.contacts.penetration_weight must be > 0");
  if (!(prior_m_per_rad >= 0)) return InvalidArgument("skeleton_ik.contacts.prior_m_per_rad must be >= 0");
  if (max_iterations < 1) return InvalidArgument("skeleton_ik.contacts.max_iterations must be >= 1");
  if (rounds < 1 || rounds > 5) return InvalidArgument("skeleton_ik.contacts.rounds must be in [1, 5]");
  if (!(smoothing_frames >= 0 && smoothing_frames <= 60))
    return InvalidArgument("skeleton_ik.contacts.smoothing_frames must be in [0, 60] (0: no smoothing)");
  if (!(max_position_increase_m >= 0) || !(max_orientation_increase_rad >= 0))
    return InvalidArgument("skeleton_ik.contacts: the allowed residual increases must be >= 0");
  if (!(warn_penetration_m > 0)) return InvalidArgument("skeleton_ik.contacts.warn_penetration_mm must be > 0");
  return Status::Ok();
}

nlohmann::json ContactOptionsToJson(const ContactOptions& o) {
  return {{"enabled", o.enabled},
          {"proximal_radius_mm", o.proximal_radius_m / kMm},
          {"middle_radius_mm", o.middle_radius_m / kMm},
          {"distal_radius_mm", o.distal_radius_m / kMm},
          {"samples_per_segment", o.samples_per_segment},
          {"contact_distance_mm", o.contact_distance_m / kMm},
          {"resolve_above_mm", o.resolve_above_m / kMm},
          {"target_clearance_mm", o.target_clearance_m / kMm},
          {"penetration_weight", o.penetration_weight},
          {"prior_m_per_rad", o.prior_m_per_rad},
          {"max_iterations", o.max_iterations},
          {"rounds", o.rounds},
          {"smoothing_frames", o.smoothing_frames},
          {"max_position_increase_mm", o.max_position_increase_m / kMm},
          {"max_orientation_increase_deg", o.max_orientation_increase_rad / kDeg},
          {"warn_penetration_mm", o.warn_penetration_m / kMm}};
}

Result<ContactOptions> ContactOptionsFromJson(const nlohmann::json& j) {
  ContactOptions o;
  try {
    o.enabled = j.at("enabled").get<bool>();
    o.proximal_radius_m = j.at("proximal_radius_mm").get<double>() * kMm;
    o.middle_radius_m = j.at("middle_radius_mm").get<double>() * kMm;
    o.distal_radius_m = j.at("distal_radius_mm").get<double>() * kMm;
    o.samples_per_segment = j.at("samples_per_segment").get<int>();
    o.contact_distance_m = j.at("contact_distance_mm").get<double>() * kMm;
    o.resolve_above_m = j.at("resolve_above_mm").get<double>() * kMm;
    o.target_clearance_m = j.at("target_clearance_mm").get<double>() * kMm;
    o.penetration_weight = j.at("penetration_weight").get<double>();
    o.prior_m_per_rad = j.at("prior_m_per_rad").get<double>();
    o.max_iterations = j.at("max_iterations").get<int>();
    o.rounds = j.at("rounds").get<int>();
    o.smoothing_frames = j.at("smoothing_frames").get<double>();
    o.max_position_increase_m = j.at("max_position_increase_mm").get<double>() * kMm;
    o.max_orientation_increase_rad = j.at("max_orientation_increase_deg").get<double>() * kDeg;
    o.warn_penetration_m = j.at("warn_penetration_mm").get<double>() * kMm;
  } catch (const std::exception& e) {
    return InvalidArgument(std::string("skeleton_ik.contacts: ") + e.what());
  }
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  return o;
}

Result<HandModel> BuildHandModel(const skeleton::Skeleton& sk, const skeleton::MarkerSet& ms,
                                 const ContactOptions& o) {
  HandModel hand;
  const double radius[3] = {o.proximal_radius_m, o.middle_radius_m, o.distal_radius_m};
  for (const char* side : {"Left", "Right"})
    for (const char* finger : {"Thumb", "Index", "Middle", "Ring", "Pinky"}) {
      FingerModel f;
      f.name = std::string(side) + "Hand" + finger;
      const int first = sk.Find(f.name + "1");
      if (first < 0) continue;
      for (int k = 1; k <= 3; ++k) {
        const int j = sk.Find(f.name + std::to_string(k));
        if (j < 0) return InvalidArgument("skeleton " + sk.name + ": finger " + f.name + " lacks joint " + f.name + std::to_string(k));
        if (k > 1 && sk.joints[j].parent != f.joints.back())
          return InvalidArgument("skeleton " + sk.name + ": " + f.name + std::to_string(k) + " is not a child of " +
                                 sk.joints[f.joints.back()].name);
        f.joints.push_back(j);
      }
      const int tip = sk.Find(f.name + "Tip");
      if (tip < 0 || sk.joints[tip].parent != f.joints.back())
        return InvalidArgument("skeleton " + sk.name + ": finger " + f.name + " lacks its end site " + f.name + "Tip");
      f.base_parent = sk.joints[first].parent;
      for (int k = 0; k < 3; ++k)
        f.capsules.push_back({f.joints[k], k < 2 ? f.joints[k + 1] : tip, radius[k], k == 2});
      for (size_t s = 0; s < ms.sensors.size(); ++s)
        if (std::find(f.joints.begin(), f.joints.end(), ms.sensors[s].joint) != f.joints.end())
          f.sensors.push_back(static_cast<int>(s));
      hand.fingers.push_back(std::move(f));
    }
  return hand;
}

Result<ContactObject> MakeContactObject(const std::string& id, const eval::TriangleMesh& mesh) {
  if (mesh.vertices.empty() || mesh.faces.empty()) return InvalidArgument("object " + id + ": empty mesh");
  ContactObject o;
  o.id = id;
  Vec3 lo = mesh.vertices.front(), hi = lo;
  for (const auto& v : mesh.vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  o.centre = 0.5 * (lo + hi);
  o.bound_radius_m = 0.5 * (hi - lo).norm();
  o.sdf = std::make_shared<const eval::MeshSignedDistance>(mesh);
  o.tree = std::make_shared<const eval::TriangleTree>(mesh);
  return o;
}

Result<std::map<std::string, std::map<uint64_t, Rigid3>>> ParseObjectPoses(const std::string& text,
                                                                           const std::string& source) {
  std::istringstream is(text);
  std::string line;
  if (!std::getline(is, line)) return DataLoss(source + ": empty (no header)");
  const auto header = SplitCsvLine(line);
  const char* names[] = {"frame", "object", "x", "y", "z", "qw", "qx", "qy", "qz"};
  int col[9];
  for (int k = 0; k < 9; ++k) {
    col[k] = static_cast<int>(std::find(header.begin(), header.end(), names[k]) - header.begin());
    if (col[k] == static_cast<int>(header.size())) return DataLoss(source + ": header lacks column " + names[k]);
  }
  std::map<std::string, std::map<uint64_t, Rigid3>> out;
  for (int l = 2; std::getline(is, line); ++l) {
    if (line.empty()) continue;
    const auto cells = SplitCsvLine(line);
    const std::string at = source + ":" + std::to_string(l);
    if (cells.size() != header.size())
      return DataLoss(at + ": " + std::to_string(cells.size()) + " cells, the header has " + std::to_string(header.size()));
    double v[9];
    for (int k = 0; k < 9; ++k)
      if (k != 1 && !ParseNumber(cells[col[k]], &v[k]))
        return DataLoss(at + ": column " + names[k] + " is not a finite number ('" + cells[col[k]] + "')");
    if (v[0] < 0 || v[0] != std::floor(v[0])) return DataLoss(at + ": frame is not a frame number");
    const Quat q(v[5], v[6], v[7], v[8]);
    if (!(std::abs(q.norm() - 1.0) < 1e-3)) return DataLoss(at + ": quaternion not of unit norm");
    out[cells[col[1]]][static_cast<uint64_t>(v[0])] = Rigid3(q.normalized(), Vec3(v[2], v[3], v[4]));
  }
  return out;
}

nlohmann::json ContactFigures::ToJson() const {
  nlohmann::json per_finger = nlohmann::json::object();
  for (const auto& [f, n] : contact_frames) per_finger[f] = n;
  nlohmann::json j = {{"frames_with_objects", frames_with_objects},
                      {"penetrating_frames", penetrating_frames},
                      {"max_penetration_mm", Round(max_penetration_m / kMm, 1e4)},
                      {"p95_penetration_mm", Round(p95_penetration_m / kMm, 1e4)},
                      {"contact_frames", per_finger}};
  if (!deepest.empty()) j["deepest"] = deepest;
  return j;
}

ContactFigures MeasureContacts(const skeleton::Skeleton& sk, const HandModel& hand,
                               const std::vector<ContactObject>& objects, const std::vector<TakeFrame>& frames,
                               const std::vector<ActorPose>& poses, const ContactOptions& o) {
  ContactFigures out;
  for (const auto& f : hand.fingers) out.contact_frames[f.name] = 0;
  std::vector<double> frame_depth;  // frames with a contact: the deepest finger's penetration (>= 0)
  std::vector<AxisPoint> scratch;
  for (size_t i = 0; i < frames.size() && i < poses.size(); ++i) {
    const auto placed = ObjectsAt(objects, frames[i].frame);
    if (placed.empty()) continue;
    ++out.frames_with_objects;
    const auto fk = skeleton::ForwardKinematics(sk, poses[i].world_from_root, poses[i].angles);
    bool contact = false;
    double deepest = 0.0;
    for (const auto& f : hand.fingers) {
      const ContactObject* nearest = nullptr;
      int capsule = 0;
      const double depth = FingerDepth(f, fk, placed, o, &scratch, &nearest, &capsule);
      if (depth < -o.contact_distance_m) continue;
      contact = true;
      ++out.contact_frames[f.name];
      deepest = std::max(deepest, depth);
      if (depth > out.max_penetration_m) {
        out.max_penetration_m = depth;
        static const char* kPhalanx[] = {"proximal", "middle", "distal"};
        out.deepest = "frame " + std::to_string(frames[i].frame) + ", " + kPhalanx[std::clamp(capsule, 0, 2)] +
                      " phalanx of " + f.name + ", object " + (nearest ? nearest->id : std::string("?"));
      }
    }
    if (!contact) continue;
    frame_depth.push_back(deepest);
    if (deepest > 0) ++out.penetrating_frames;
  }
  out.p95_penetration_m = Percentile(frame_depth, 0.95);
  return out;
}

nlohmann::json ContactPassReport::ToJson() const {
  return {{"candidates", candidates},
          {"resolved", resolved},
          {"weakened", weakened},
          {"rejected", rejected},
          {"scaled_back", scaled_back},
          {"max_position_residual_increase_mm", Round(max_position_increase_m / kMm, 1e4)},
          {"max_orientation_residual_increase_deg", Round(max_orientation_increase_rad / kDeg, 1e4)},
          {"max_angle_change_deg", Round(max_angle_change_rad / kDeg, 1e4)}};
}

namespace {

// One finger's re-solve: Levenberg-Marquardt over its free axes, residuals
// [sensor position (m), sensor orientation (m via metres_per_radian),
// penetration hinges * weight, prior towards the IK angles]. Derivatives: the
// sensor poses and capsule points numerically through the chain's FK (cheap),
// the distance field analytically (its gradient is the unit vector from the
// closest surface point), so each iteration queries the mesh once per point.
class FingerProblem {
 public:
  FingerProblem(const skeleton::Skeleton& sk, const skeleton::MarkerSet& ms, const FingerModel& f,
                const std::vector<SensorGoal>& goals, const std::vector<Rigid3>& fk, const skeleton::JointAngles& start,
                const std::vector<PlacedObject>& placed, const ContactOptions& o, double metres_per_radian)
      : sk_(sk), ms_(ms), f_(f), placed_(placed), o_(o), mpr_(metres_per_radian), start_(start), fk_(fk), chain_fk_(fk) {
    for (int j : f.joints)
      for (int a = 0; a < 3; ++a)
        if (sk.joints[j].IsFree(a)) axes_.push_back({j, a});
    for (const auto& g : goals)
      if (std::find(f.sensors.begin(), f.sensors.end(), g.sensor) != f.sensors.end()) goals_.push_back(g);
  }
  size_t dofs() const { return axes_.size(); }
  const std::vector<std::pair<int, int>>& axes() const { return axes_; }

  // The angles minimising the cost with penetration weight `w`, iterating from `from`.
  skeleton::JointAngles Solve(double w, const skeleton::JointAngles& from) const {
    const size_t n = axes_.size();
    State x = Evaluate(from, w, nullptr);
    Eigen::MatrixXd J = Jacobian(x, w);
    double lambda = 1e-4;
    for (int it = 0; it < o_.max_iterations; ++it) {
      const Eigen::MatrixXd JtJ = J.transpose() * J;
      const Eigen::VectorXd g = J.transpose() * x.r;
      bool improved = false;
      for (int tries = 0; tries < 6 && !improved; ++tries) {
        Eigen::MatrixXd A = JtJ;
        A.diagonal() += lambda * (JtJ.diagonal().array() + 1e-12).matrix();
        const Eigen::VectorXd step = A.ldlt().solve(-g);
        skeleton::JointAngles ya = x.angles;
        double biggest = 0;
        for (size_t c = 0; c < n; ++c) {
          const auto [j, a] = axes_[c];
          ya[j][a] = std::clamp(ya[j][a] + step[c], sk_.joints[j].min_angle[a], sk_.joints[j].max_angle[a]);
          biggest = std::max(biggest, std::abs(ya[j][a] - x.angles[j][a]));
        }
        State y = Evaluate(ya, w, &x);
        const double cost = x.r.squaredNorm(), cy = y.r.squaredNorm();
        if (cy < cost) {
          improved = true;
          const bool converged = biggest < 1e-5 || cost - cy < 1e-6 * cost;
          x = std::move(y);
          lambda = std::max(1e-9, lambda / 10);
          if (converged) return x.angles;
          J = Jacobian(x, w);
        } else {
          lambda *= 10;
        }
      }
      if (!improved) break;
    }
    return x.angles;
  }

 private:
  struct State {
    skeleton::JointAngles angles;
    std::vector<Rigid3> sensors;
    std::vector<AxisPoint> pts;
    // Per point: the signed distance, or a lower bound of it when the point is
    // known to be clear of every object; the object it was measured against.
    std::vector<double> sd;
    std::vector<const PlacedObject*> nearest;
    Eigen::VectorXd r;
  };

  // Sensor poses and capsule axis points of the chain at `angles`.
  void Points(const skeleton::JointAngles& angles, std::vector<Rigid3>* sensors, std::vector<AxisPoint>* pts) const {
    std::vector<Rigid3>& fk = chain_fk_;  // only the chain's entries change: no copy of the whole skeleton's
    ChainFk(sk_, f_, fk_[f_.base_parent], angles, &fk);
    sensors->clear();
    for (const auto& g : goals_) sensors->push_back(fk[ms_.sensors[g.sensor].joint] * ms_.sensors[g.sensor].segment_from_sensor);
    CapsulePoints(f_, fk, o_.samples_per_segment, pts);
  }

  // Residuals at `angles`. With `near` (a state the points moved from), a
  // point whose distance there minus how far it moved still clears the hinge
  // is not queried: a signed distance field is 1-Lipschitz.
  State Evaluate(const skeleton::JointAngles& angles, double w, const State* near) const {
    State st;
    st.angles = angles;
    Points(angles, &st.sensors, &st.pts);
    const size_t n = axes_.size(), m = 6 * goals_.size() + st.pts.size() + n;
    st.r.setZero(m);
    st.sd.assign(st.pts.size(), std::numeric_limits<double>::infinity());
    st.nearest.assign(st.pts.size(), nullptr);
    int k = 0;
    for (size_t s = 0; s < goals_.size(); ++s, k += 6) {
      st.r.segment<3>(k) = st.sensors[s].translation - goals_[s].world_from_sensor.translation;
      const Eigen::AngleAxisd d(goals_[s].world_from_sensor.rotation.conjugate() * st.sensors[s].rotation);
      st.r.segment<3>(k + 3) = mpr_ * d.angle() * d.axis();
    }
    for (size_t p = 0; p < st.pts.size(); ++p, ++k) {
      const double level = st.pts[p].radius_m + o_.target_clearance_m;
      if (near) {
        const double bound = near->sd[p] - (st.pts[p].world - near->pts[p].world).norm();
        if (bound > level) {
          st.sd[p] = bound;
          continue;
        }
      }
      for (const auto& po : placed_) {
        const Vec3 q = po.object_from_world * st.pts[p].world;
        // Beyond the bounding sphere: the distance is at least the gap to it.
        const double gap = (q - po.object->centre).norm() - po.object->bound_radius_m;
        if (gap > level + 0.01) {
          st.sd[p] = std::min(st.sd[p], gap);
          continue;
        }
        const double d = (*po.object->sdf)(q);
        if (d < st.sd[p]) {
          st.sd[p] = d;
          st.nearest[p] = &po;
        }
      }
      if (st.sd[p] < level) st.r[k] = w * (level - st.sd[p]);
    }
    for (size_t c = 0; c < n; ++c, ++k)
      st.r[k] = o_.prior_m_per_rad * (angles[axes_[c].first][axes_[c].second] - start_[axes_[c].first][axes_[c].second]);
    return st;
  }

  Eigen::MatrixXd Jacobian(const State& st, double w) const {
    const size_t n = axes_.size(), np = st.pts.size();
    // d(hinge)/d(point) = -w * d(sd)/dp: from the closest surface point outwards (inside: towards it).
    std::vector<Vec3> gradient(np, Vec3::Zero());
    for (size_t p = 0; p < np; ++p) {
      if (st.r[6 * goals_.size() + p] == 0 || !st.nearest[p]) continue;
      const PlacedObject& po = *st.nearest[p];
      const Vec3 q = po.object_from_world * st.pts[p].world;
      const eval::ClosestHit hit = po.object->tree->Closest(q);
      if (hit.distance < 1e-9) continue;
      const Vec3 grad_object = (q - hit.point) / hit.distance * (st.sd[p] < 0 ? -1.0 : 1.0);
      gradient[p] = -w * (po.object_from_world.rotation.conjugate() * grad_object);
    }
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(st.r.size(), n);
    const double h = 1e-6;
    std::vector<Rigid3> sensors_h;
    std::vector<AxisPoint> pts_h;
    skeleton::JointAngles xh = st.angles;
    for (size_t c = 0; c < n; ++c) {
      double& axis = xh[axes_[c].first][axes_[c].second];
      const double saved = axis;
      axis += h;
      Points(xh, &sensors_h, &pts_h);
      axis = saved;
      int row = 0;
      for (size_t s = 0; s < goals_.size(); ++s, row += 6) {
        J.block<3, 1>(row, c) = (sensors_h[s].translation - st.sensors[s].translation) / h;
        const Eigen::AngleAxisd d(goals_[s].world_from_sensor.rotation.conjugate() * sensors_h[s].rotation);
        J.block<3, 1>(row + 3, c) = (mpr_ * d.angle() * d.axis() - st.r.segment<3>(row + 3)) / h;
      }
      for (size_t p = 0; p < np; ++p, ++row) J(row, c) = gradient[p].dot((pts_h[p].world - st.pts[p].world) / h);
      J(row + c, c) = o_.prior_m_per_rad;
    }
    return J;
  }

  const skeleton::Skeleton& sk_;
  const skeleton::MarkerSet& ms_;
  const FingerModel& f_;
  const std::vector<PlacedObject>& placed_;
  const ContactOptions& o_;
  double mpr_;
  skeleton::JointAngles start_;
  std::vector<Rigid3> fk_;
  mutable std::vector<Rigid3> chain_fk_;  // scratch of Points (one problem is used by one thread)
  std::vector<std::pair<int, int>> axes_;
  std::vector<SensorGoal> goals_;
};

}  // namespace

namespace {

// Which marker-set sensors a finger's residual guard looks at: the worst
// increase over them against the reference (IK) residuals.
void Increase(const FingerModel& f, const std::vector<SensorResidual>& reference, const std::vector<SensorResidual>& now,
              double* dp, double* dr) {
  *dp = *dr = 0;
  for (size_t g = 0; g < now.size() && g < reference.size(); ++g) {
    if (std::find(f.sensors.begin(), f.sensors.end(), now[g].sensor) == f.sensors.end()) continue;
    *dp = std::max(*dp, now[g].position_m - reference[g].position_m);
    *dr = std::max(*dr, now[g].orientation_rad - reference[g].orientation_rad);
  }
}

// One round of per-frame re-solves of the penetrating (frame, finger) pairs of
// `poses`; the residual guard compares with the IK's (`reference`).
void ResolveRound(const ActorSolver& solver, const HandModel& hand, const std::vector<ContactObject>& objects,
                  const std::vector<TakeFrame>& frames, const ContactOptions& o,
                  const std::vector<ActorPose>& reference, std::vector<ActorPose>* poses, ContactPassReport* report) {
  ContactPassReport& rep = *report;
  const auto& sk = solver.skeleton();
  const auto& ms = solver.marker_set();
  const double mpr = solver.options().use_orientations ? solver.options().metres_per_radian : 0.0;
  std::vector<AxisPoint> scratch;
  for (size_t i = 0; i < frames.size() && i < poses->size(); ++i) {
    const auto placed = ObjectsAt(objects, frames[i].frame);
    if (placed.empty()) continue;
    ActorPose& pose = (*poses)[i];
    const auto fk = skeleton::ForwardKinematics(sk, pose.world_from_root, pose.angles);
    const auto before = solver.Residuals(frames[i].goals, reference[i]);
    for (const auto& f : hand.fingers) {
      const double depth = FingerDepth(f, fk, placed, o, &scratch);
      if (depth <= o.resolve_above_m) continue;
      ++rep.candidates;
      FingerProblem problem(sk, ms, f, frames[i].goals, fk, pose.angles, placed, o, mpr);
      if (problem.dofs() == 0) {
        ++rep.rejected;
        continue;
      }
      // Full weight first. When that moves the finger's sensors beyond their
      // noise, the strongest weight that stays within it (log-scale bisection
      // down to 1/1000, each solve started from the last one that fitted):
      // as much of the penetration as the data allow.
      auto attempt = [&](double w, const skeleton::JointAngles& from, ActorPose* trial, double* dp, double* dr) {
        *trial = pose;
        trial->angles = problem.Solve(w, from);
        Increase(f, before, solver.Residuals(frames[i].goals, *trial), dp, dr);
        return *dp <= o.max_position_increase_m && (mpr == 0 || *dr <= o.max_orientation_increase_rad);
      };
      ActorPose best = pose, trial;
      double best_dp = 0, best_dr = 0, dp = 0, dr = 0;
      const bool full = attempt(o.penetration_weight, pose.angles, &trial, &dp, &dr);
      bool accepted = full;
      if (full) best = trial, best_dp = dp, best_dr = dr;
      double lo = std::log(o.penetration_weight / 1000), hi = std::log(o.penetration_weight);
      for (int step = 0; step < 6 && !full; ++step) {
        const double mid = step == 0 ? lo : 0.5 * (lo + hi);
        if (attempt(std::exp(mid), pose.angles, &trial, &dp, &dr)) {
          accepted = true;
          best = trial, best_dp = dp, best_dr = dr;
          lo = mid;
        } else if (step == 0) {
          break;  // not even the weakest penalty fits the sensors
        } else {
          hi = mid;
        }
      }
      // The hinge sums over the capsules' points: a solve may trade a deeper
      // point for shallower ones. Keep only what makes the deepest shallower.
      if (accepted) {
        const auto fk_best = skeleton::ForwardKinematics(sk, best.world_from_root, best.angles);
        accepted = FingerDepth(f, fk_best, placed, o, &scratch) < depth;
      }
      if (accepted) {
        (full ? rep.resolved : rep.weakened)++;
        (void)best_dp, (void)best_dr;  // the final figures are taken after the smoothing
        pose.angles = best.angles;  // only this finger's axes differ
      }
      if (!accepted) ++rep.rejected;
    }
  }
}

// The corrections (poses - reference) of every finger axis, smoothed over time
// with a Gaussian of `sigma` frames: per-frame re-solves switch on and off and
// land on slightly different angles from frame to frame, which would put
// jitter into a take the IK (and the smoother) solved smoothly. Frames without
// any object pose split the take into separate runs.
void SmoothCorrections(const skeleton::Skeleton& sk, const HandModel& hand, const std::vector<ContactObject>& objects,
                       const std::vector<TakeFrame>& frames, double sigma, const std::vector<ActorPose>& reference,
                       std::vector<ActorPose>* poses) {
  if (sigma <= 0) return;
  const int half = static_cast<int>(std::ceil(3 * sigma));
  std::vector<double> kernel(2 * half + 1);
  for (int k = -half; k <= half; ++k) kernel[k + half] = std::exp(-0.5 * k * k / (sigma * sigma));
  const size_t n = std::min(frames.size(), poses->size());
  std::vector<char> has(n, 0);
  for (size_t i = 0; i < n; ++i) has[i] = !ObjectsAt(objects, frames[i].frame).empty();
  for (const auto& f : hand.fingers)
    for (int j : f.joints)
      for (int a = 0; a < 3; ++a) {
        if (!sk.joints[j].IsFree(a)) continue;
        std::vector<double> d(n, 0.0), out(n, 0.0);
        bool any = false;
        for (size_t i = 0; i < n; ++i) {
          d[i] = (*poses)[i].angles[j][a] - reference[i].angles[j][a];
          any |= d[i] != 0;
        }
        if (!any) continue;
        for (size_t i = 0; i < n; ++i) {
          if (!has[i]) continue;
          double sum = 0, wsum = 0;
          for (int k = -half; k <= half; ++k) {
            const long m = static_cast<long>(i) + k;
            if (m < 0 || m >= static_cast<long>(n) || !has[m]) continue;
            sum += kernel[k + half] * d[m];
            wsum += kernel[k + half];
          }
          out[i] = sum / wsum;
        }
        for (size_t i = 0; i < n; ++i)
          (*poses)[i].angles[j][a] = std::clamp(reference[i].angles[j][a] + out[i], sk.joints[j].min_angle[a],
                                                sk.joints[j].max_angle[a]);
      }
}

}  // namespace

ContactPassReport ResolveContacts(const ActorSolver& solver, const HandModel& hand,
                                  const std::vector<ContactObject>& objects, const std::vector<TakeFrame>& frames,
                                  const ContactOptions& o, std::vector<ActorPose>* poses) {
  ContactPassReport rep;
  const auto& sk = solver.skeleton();
  const double mpr = solver.options().use_orientations ? solver.options().metres_per_radian : 0.0;
  const std::vector<ActorPose> reference = *poses;
  // Re-solve, smooth; re-solve what the smoothing left inside (from the
  // smoothed angles, so neighbouring frames agree), smooth again.
  for (int round = 0; round < o.rounds; ++round) {
    ResolveRound(solver, hand, objects, frames, o, reference, poses, &rep);
    SmoothCorrections(sk, hand, objects, frames, o.smoothing_frames, reference, poses);
  }
  // The smoothing mixes neighbouring frames' corrections: where that takes a
  // finger's sensors beyond the noise, its correction is scaled back (bisected)
  // until they are within it again.
  for (size_t i = 0; i < frames.size() && i < poses->size(); ++i) {
    ActorPose& pose = (*poses)[i];
    if (pose.angles == reference[i].angles) continue;
    const auto base = solver.Residuals(frames[i].goals, reference[i]);
    for (const auto& f : hand.fingers) {
      bool changed = false;
      for (int j : f.joints) changed |= pose.angles[j] != reference[i].angles[j];
      if (!changed) continue;
      const skeleton::JointAngles full = pose.angles;
      auto at = [&](double t, double* dp, double* dr) {
        for (int j : f.joints) pose.angles[j] = reference[i].angles[j] + t * (full[j] - reference[i].angles[j]);
        Increase(f, base, solver.Residuals(frames[i].goals, pose), dp, dr);
        return *dp <= o.max_position_increase_m && (mpr == 0 || *dr <= o.max_orientation_increase_rad);
      };
      double dp = 0, dr = 0;
      if (!at(1.0, &dp, &dr)) {
        ++rep.scaled_back;
        double lo = 0, hi = 1;
        for (int step = 0; step < 10; ++step) {
          const double mid = 0.5 * (lo + hi);
          (at(mid, &dp, &dr) ? lo : hi) = mid;
        }
        at(lo, &dp, &dr);
      }
      rep.max_position_increase_m = std::max(rep.max_position_increase_m, dp);
      rep.max_orientation_increase_rad = std::max(rep.max_orientation_increase_rad, dr);
      for (int j : f.joints)
        for (int a = 0; a < 3; ++a)
          rep.max_angle_change_rad = std::max(rep.max_angle_change_rad, std::abs(pose.angles[j][a] - reference[i].angles[j][a]));
    }
  }
  return rep;
}

Result<nlohmann::json> ContactPostPass(const StageContext& ctx, const ActorSolver& solver,
                                       const std::vector<TakeFrame>& frames, std::vector<ActorPose>* poses) {
  const std::string where = "session " + ctx.scope.session + ", take " + ctx.scope.take;
  CLOSECAP_ASSIGN_OR_RETURN(ContactOptions o, ContactOptionsFromJson(ctx.options.at("contacts")));
  if (!o.enabled) return nlohmann::json{{"status", "disabled"}};
  const auto motion_in = ctx.Inputs("object_motion/objects.csv");
  const auto meshes_in = ctx.Inputs("poisson_mesh/mesh.ply");
  if (motion_in.empty() || meshes_in.empty())
    return nlohmann::json{{"status", "no_objects"},
                          {"message", "no object_motion/objects.csv or no poisson_mesh/mesh.ply: nothing to touch"}};
  CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(motion_in[0]->path));
  CLOSECAP_ASSIGN_OR_RETURN(auto tracks, ParseObjectPoses(text, motion_in[0]->path.string()));
  std::vector<ContactObject> objects;
  nlohmann::json used = nlohmann::json::array();
  for (const InputFile* m : meshes_in) {
    const std::string& id = m->from.object;
    auto t = tracks.find(id);
    if (t == tracks.end() || t->second.empty()) continue;  // no motion (object_motion skipped it): nothing to place
    CLOSECAP_ASSIGN_OR_RETURN(TriangleMesh ply, ReadPlyMesh(m->path));
    eval::TriangleMesh mesh;
    mesh.vertices = ply.vertices;
    mesh.faces = ply.faces;
    auto obj = MakeContactObject(id, mesh);
    if (!obj.ok()) return obj.status().WithContext(where + ", " + m->path.string());
    obj->world_from_object = t->second;
    objects.push_back(std::move(*obj));
    used.push_back(id);
  }
  if (objects.empty())
    return nlohmann::json{{"status", "no_objects"}, {"message", "no object of the take has both a motion and a mesh"}};
  CLOSECAP_ASSIGN_OR_RETURN(HandModel hand, BuildHandModel(solver.skeleton(), solver.marker_set(), o));
  const auto t0 = std::chrono::steady_clock::now();
  const ContactFigures before = MeasureContacts(solver.skeleton(), hand, objects, frames, *poses, o);
  const ContactPassReport pass = ResolveContacts(solver, hand, objects, frames, o, poses);
  const ContactFigures after = MeasureContacts(solver.skeleton(), hand, objects, frames, *poses, o);
  spdlog::info("skeleton_ik {}: contacts: max penetration {:.2f} -> {:.2f} mm, p95 {:.2f} -> {:.2f} mm "
               "({} resolved, {} weakened, {} rejected; {:.2f} s)",
               where, before.max_penetration_m / kMm, after.max_penetration_m / kMm, before.p95_penetration_m / kMm,
               after.p95_penetration_m / kMm, pass.resolved, pass.weakened, pass.rejected,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  if (after.max_penetration_m > o.warn_penetration_m)
    ctx.Warn("skeleton_ik " + where + ": a finger stays " + std::to_string(after.max_penetration_m / kMm).substr(0, 5) +
             " mm inside an object after the contact pass (" + after.deepest + "; " +
             std::to_string(pass.weakened + pass.rejected) +
             " finger re-solves held back to keep the sensors within their noise: object pose, mesh or hand model off?)");
  return nlohmann::json{{"status", "ok"},
                        {"objects", used},
                        {"radii_mm", {Round(o.proximal_radius_m / kMm, 1e4), Round(o.middle_radius_m / kMm, 1e4),
                                      Round(o.distal_radius_m / kMm, 1e4)}},
                        {"contact_distance_mm", Round(o.contact_distance_m / kMm, 1e4)},
                        {"before", before.ToJson()},
                        {"after", after.ToJson()},
                        {"pass", pass.ToJson()}};
}

}  // namespace closecap::actor
