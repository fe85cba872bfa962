#include "pipeline/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <unordered_map>

namespace closecap::eval {

Result<PoseErrors> ComparePoses(const std::vector<Rigid3>& est, const std::vector<Rigid3>& truth) {
  if (est.size() != truth.size())
    return InvalidArgument("ComparePoses: " + std::to_string(est.size()) + " estimated poses vs " +
                           std::to_string(truth.size()) + " true poses");
  if (est.empty()) return InvalidArgument("ComparePoses: no poses");
  PoseErrors e;
  e.count = static_cast<int>(est.size());
  double sp = 0, sr = 0, sr2 = 0;
  for (size_t i = 0; i < est.size(); ++i) {
    const double dp = (est[i].translation - truth[i].translation).norm();
    const double dr = RotationErrorDeg(est[i].rotation, truth[i].rotation);
    sp += dp * dp;
    sr += dr;
    sr2 += dr * dr;
    e.max_position_m = std::max(e.max_position_m, dp);
    e.max_rotation_deg = std::max(e.max_rotation_deg, dr);
  }
  e.rms_position_m = std::sqrt(sp / e.count);
  e.mean_rotation_deg = sr / e.count;
  e.rms_rotation_deg = std::sqrt(sr2 / e.count);
  return e;
}

Result<double> RmsPositionError(const std::vector<Vec3>& est, const std::vector<Vec3>& truth) {
  if (est.size() != truth.size())
    return InvalidArgument("RmsPositionError: " + std::to_string(est.size()) + " estimated points vs " +
                           std::to_string(truth.size()) + " true points");
  if (est.empty()) return InvalidArgument("RmsPositionError: no points");
  double s = 0;
  for (size_t i = 0; i < est.size(); ++i) s += (est[i] - truth[i]).squaredNorm();
  return std::sqrt(s / est.size());
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = std::min(100.0, std::max(0.0, q)) / 100.0 * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

DistanceStats Summarize(std::vector<double> d) {
  DistanceStats s;
  s.count = static_cast<int>(d.size());
  if (d.empty()) return s;
  std::sort(d.begin(), d.end());
  double sum = 0, sum2 = 0;
  for (double x : d) {
    sum += x;
    sum2 += x * x;
  }
  s.mean = sum / d.size();
  s.rms = std::sqrt(sum2 / d.size());
  s.median = Percentile(d, 50);
  s.p95 = Percentile(d, 95);
  s.max = d.back();
  return s;
}

Status MeshDistanceOptions::Check() const {
  if (samples < 1) return InvalidArgument("MeshDistanceOptions.samples must be >= 1");
  return Status::Ok();
}

namespace {
Status CheckMesh(const TriangleMesh& m, const char* what) {
  if (m.faces.empty()) return InvalidArgument(std::string(what) + ": mesh has no faces");
  const int nv = static_cast<int>(m.vertices.size());
  for (size_t f = 0; f < m.faces.size(); ++f)
    for (int k = 0; k < 3; ++k)
      if (m.faces[f][k] < 0 || m.faces[f][k] >= nv)
        return InvalidArgument(std::string(what) + ": face " + std::to_string(f) + " refers to vertex " +
                               std::to_string(m.faces[f][k]) + " of " + std::to_string(nv));
  if (!(m.SurfaceArea() > 0)) return InvalidArgument(std::string(what) + ": mesh has zero surface area");
  return Status::Ok();
}

std::vector<double> DistancesTo(const TriangleTree& tree, const std::vector<Vec3>& pts) {
  std::vector<double> d(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) d[i] = tree.Closest(pts[i]).distance;
  return d;
}
}  // namespace

Result<MeshDistance> CompareMeshes(const TriangleMesh& a, const TriangleMesh& b, const MeshDistanceOptions& opt) {
  CLOSECAP_RETURN_IF_ERROR(opt.Check());
  CLOSECAP_RETURN_IF_ERROR(CheckMesh(a, "CompareMeshes, mesh a"));
  CLOSECAP_RETURN_IF_ERROR(CheckMesh(b, "CompareMeshes, mesh b"));
  TriangleTree ta(a), tb(b);
  MeshDistance r;
  r.a_to_b = Summarize(DistancesTo(tb, SampleSurface(a, opt.samples, opt.seed)));
  r.b_to_a = Summarize(DistancesTo(ta, SampleSurface(b, opt.samples, opt.seed + 1)));
  r.chamfer = 0.5 * (r.a_to_b.mean + r.b_to_a.mean);
  r.hausdorff = std::max(r.a_to_b.max, r.b_to_a.max);
  return r;
}

Result<DistanceStats> CloudToMesh(const std::vector<Vec3>& cloud, const TriangleMesh& mesh) {
  CLOSECAP_RETURN_IF_ERROR(CheckMesh(mesh, "CloudToMesh"));
  if (cloud.empty()) return InvalidArgument("CloudToMesh: empty point cloud");
  TriangleTree tree(mesh);
  return Summarize(DistancesTo(tree, cloud));
}

Status CompletenessOptions::Check() const {
  if (!(threshold_m > 0)) return InvalidArgument("CompletenessOptions.threshold_m must be > 0");
  if (samples < 1) return InvalidArgument("CompletenessOptions.samples must be >= 1");
  return Status::Ok();
}

Result<double> Completeness(const TriangleMesh& truth, const std::vector<Vec3>& cloud, const CompletenessOptions& opt) {
  CLOSECAP_RETURN_IF_ERROR(opt.Check());
  CLOSECAP_RETURN_IF_ERROR(CheckMesh(truth, "Completeness"));
  if (cloud.empty()) return 0.0;
  // Uniform hash grid with the threshold as cell size: a neighbour within the
  // threshold is always in one of the 27 surrounding cells.
  const double cell = opt.threshold_m;
  auto key = [cell](const Vec3& p) {
    return Eigen::Vector3i(static_cast<int>(std::floor(p.x() / cell)), static_cast<int>(std::floor(p.y() / cell)),
                           static_cast<int>(std::floor(p.z() / cell)));
  };
  auto hash = [](const Eigen::Vector3i& k) {
    return (static_cast<uint64_t>(static_cast<uint32_t>(k.x())) * 73856093ull) ^
           (static_cast<uint64_t>(static_cast<uint32_t>(k.y())) * 19349663ull) ^
           (static_cast<uint64_t>(static_cast<uint32_t>(k.z())) * 83492791ull);
  };
  std::unordered_multimap<uint64_t, int> grid;
  grid.reserve(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) grid.emplace(hash(key(cloud[i])), static_cast<int>(i));
  const double t2 = opt.threshold_m * opt.threshold_m;
  const std::vector<Vec3> samples = SampleSurface(truth, opt.samples, opt.seed);
  int covered = 0;
  for (const Vec3& s : samples) {
    const Eigen::Vector3i k = key(s);
    bool hit = false;
    for (int dx = -1; dx <= 1 && !hit; ++dx)
      for (int dy = -1; dy <= 1 && !hit; ++dy)
        for (int dz = -1; dz <= 1 && !hit; ++dz) {
          const Eigen::Vector3i kk = k + Eigen::Vector3i(dx, dy, dz);
          auto range = grid.equal_range(hash(kk));
          for (auto it = range.first; it != range.second; ++it)
            if ((cloud[it->second] - s).squaredNorm() <= t2) {
              hit = true;
              break;
            }
        }
    covered += hit;
  }
  return static_cast<double>(covered) / samples.size();
}

WatertightReport CheckWatertight(const TriangleMesh& mesh) {
  WatertightReport r;
  // Undirected edge -> (uses, sum of directions: +1 for a<b traversal, -1 otherwise).
  std::map<std::pair<int, int>, std::pair<int, int>> edges;
  const int nv = static_cast<int>(mesh.vertices.size());
  for (const auto& f : mesh.faces) {
    bool bad = false;
    for (int k = 0; k < 3; ++k) bad |= f[k] < 0 || f[k] >= nv;
    if (bad || f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) {
      ++r.degenerate_faces;
      continue;
    }
    for (int k = 0; k < 3; ++k) {
      const int a = f[k], b = f[(k + 1) % 3];
      auto& e = edges[std::minmax(a, b)];
      e.first += 1;
      e.second += a < b ? 1 : -1;
    }
  }
  for (const auto& [edge, use] : edges) {
    if (use.first == 1) ++r.boundary_edges;
    else if (use.first > 2) ++r.nonmanifold_edges;
    else if (use.second != 0) ++r.inconsistent_edges;  // both faces traverse it the same way
  }
  return r;
}

double WindingNumber(const TriangleMesh& mesh, const Vec3& p) {
  // Sum of signed solid angles (Van Oosterom & Strackee 1983) over 4 pi.
  double total = 0;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const Vec3 a = mesh.Corner(static_cast<int>(f), 0) - p;
    const Vec3 b = mesh.Corner(static_cast<int>(f), 1) - p;
    const Vec3 c = mesh.Corner(static_cast<int>(f), 2) - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double det = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    total += 2.0 * std::atan2(det, den);
  }
  return total / (4.0 * M_PI);
}

struct MeshSignedDistance::PseudoNormals {
  std::vector<Vec3> face;    // unit face normals
  std::vector<Vec3> vertex;  // angle-weighted sums of incident face normals
  std::unordered_map<uint64_t, Vec3> edge;  // sum of the two adjacent face normals
  double orientation = 1.0;  // -1 for a closed mesh whose normals point inwards
  static uint64_t Key(int a, int b) {
    if (a > b) std::swap(a, b);
    return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
  }
};

MeshSignedDistance::MeshSignedDistance(const TriangleMesh& mesh)
    : tree_(std::make_shared<const TriangleTree>(mesh)) {
  const WatertightReport w = CheckWatertight(mesh);
  if (mesh.faces.empty() || !w.watertight() || !w.consistently_oriented()) return;
  auto n = std::make_shared<PseudoNormals>();
  n->face.resize(mesh.faces.size());
  n->vertex.assign(mesh.vertices.size(), Vec3::Zero());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const int fi = static_cast<int>(f);
    Vec3 nf = (mesh.Corner(fi, 1) - mesh.Corner(fi, 0)).cross(mesh.Corner(fi, 2) - mesh.Corner(fi, 0));
    if (nf.norm() > 0) nf.normalize();
    n->face[f] = nf;
    for (int k = 0; k < 3; ++k) {
      const Vec3 e1 = mesh.Corner(fi, (k + 1) % 3) - mesh.Corner(fi, k);
      const Vec3 e2 = mesh.Corner(fi, (k + 2) % 3) - mesh.Corner(fi, k);
      const double den = e1.norm() * e2.norm();
      const double angle = den > 0 ? std::acos(std::max(-1.0, std::min(1.0, e1.dot(e2) / den))) : 0.0;
      n->vertex[mesh.faces[f][k]] += angle * nf;
      // Explicit zero: a default-constructed Eigen vector is uninitialised.
      auto it = n->edge.try_emplace(PseudoNormals::Key(mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]), Vec3::Zero()).first;
      it->second += nf;
    }
  }
  n->orientation = mesh.Volume() < 0 ? -1.0 : 1.0;
  normals_ = n;
}

bool MeshSignedDistance::InsideFromHit(const Vec3& p, const ClosestHit& hit) const {
  // |w| so that a mesh with inward-facing normals still has a defined inside.
  if (!normals_) return std::abs(WindingNumber(tree_->mesh(), p)) > 0.5;
  if (hit.face < 0) return false;
  const auto& f = tree_->mesh().faces[hit.face];
  Vec3 nrm;
  switch (hit.feature) {
    case TriangleFeature::kVertexA: nrm = normals_->vertex[f[0]]; break;
    case TriangleFeature::kVertexB: nrm = normals_->vertex[f[1]]; break;
    case TriangleFeature::kVertexC: nrm = normals_->vertex[f[2]]; break;
    case TriangleFeature::kEdgeAB: nrm = normals_->edge.at(PseudoNormals::Key(f[0], f[1])); break;
    case TriangleFeature::kEdgeBC: nrm = normals_->edge.at(PseudoNormals::Key(f[1], f[2])); break;
    case TriangleFeature::kEdgeCA: nrm = normals_->edge.at(PseudoNormals::Key(f[2], f[0])); break;
    default: nrm = normals_->face[hit.face]; break;
  }
  return normals_->orientation * (p - hit.point).dot(nrm) < 0;
}

bool MeshSignedDistance::Inside(const Vec3& p) const { return InsideFromHit(p, tree_->Closest(p)); }

double MeshSignedDistance::operator()(const Vec3& p) const {
  const ClosestHit hit = tree_->Closest(p);
  return InsideFromHit(p, hit) ? -hit.distance : hit.distance;
}

std::function<double(const Vec3&)> MeshSignedDistance::AsFunction() const {
  MeshSignedDistance copy = *this;
  return [copy](const Vec3& p) { return copy(p); };
}

Result<PenetrationStats> MaxPenetration(const TriangleMesh& mesh, const std::vector<Vec3>& points) {
  CLOSECAP_RETURN_IF_ERROR(CheckMesh(mesh, "MaxPenetration"));
  const WatertightReport w = CheckWatertight(mesh);
  if (!w.watertight() || !w.consistently_oriented())
    return FailedPrecondition("MaxPenetration: mesh is not closed and consistently oriented (" +
                              std::to_string(w.boundary_edges) + " boundary, " + std::to_string(w.nonmanifold_edges) +
                              " non-manifold, " + std::to_string(w.inconsistent_edges) +
                              " inconsistently oriented edges): inside is undefined");
  MeshSignedDistance sdf(mesh);
  PenetrationStats s;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!sdf.Inside(points[i])) continue;
    ++s.inside_count;
    const double d = sdf.Unsigned(points[i]);
    if (d > s.max_depth_m || s.deepest_index < 0) {
      s.max_depth_m = d;
      s.deepest_index = static_cast<int>(i);
    }
  }
  return s;
}

}  // namespace closecap::eval
