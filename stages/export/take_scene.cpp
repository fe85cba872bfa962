#include "stages/export/take_scene.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <set>
#include <sstream>
#include <unordered_map>

namespace closecap::exporter {
namespace {

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream is(line);
  while (std::getline(is, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream is(text);
  std::string line;
  while (std::getline(is, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (!line.empty()) out.push_back(line);
  }
  return out;
}

bool ParseDouble(const std::string& s, double* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  *v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && std::isfinite(*v);
}

bool ParseU64(const std::string& s, uint64_t* v) {
  if (s.empty() || s[0] == '-') return false;
  char* end = nullptr;
  errno = 0;
  *v = std::strtoull(s.c_str(), &end, 10);
  return errno == 0 && end == s.c_str() + s.size();
}

bool ParseI64(const std::string& s, int64_t* v) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  *v = std::strtoll(s.c_str(), &end, 10);
  return errno == 0 && end == s.c_str() + s.size();
}

std::string At(const std::string& source, size_t line) { return source + ":" + std::to_string(line + 1); }

}  // namespace

Result<std::vector<JointsRow>> ParseJointsCsv(const std::string& text, const skeleton::Skeleton& sk,
                                              const std::string& source) {
  const auto lines = Lines(text);
  if (lines.empty()) return DataLoss(source + ": empty (no header)");
  const auto header = SplitCsv(lines[0]);
  int c_frame = -1, c_time = -1;
  int c_root[7] = {-1, -1, -1, -1, -1, -1, -1};
  const char* root_names[7] = {"root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz"};
  std::vector<std::pair<int, std::pair<int, int>>> angle_cols;  // column -> (joint, axis)
  for (size_t i = 0; i < header.size(); ++i) {
    const std::string& h = header[i];
    const int c = static_cast<int>(i);
    if (h == "frame") { c_frame = c; continue; }
    if (h == "host_time_ns") { c_time = c; continue; }
    bool is_root = false;
    for (int k = 0; k < 7; ++k)
      if (h == root_names[k]) { c_root[k] = c; is_root = true; }
    if (is_root) continue;
    const size_t us = h.rfind('_');
    if (us == std::string::npos || us + 2 != h.size() || h[us + 1] < 'x' || h[us + 1] > 'z')
      return DataLoss(source + ": unexpected column '" + h + "' (expected frame, host_time_ns, <Joint>_<x|y|z> or root_*)");
    const int j = sk.Find(h.substr(0, us));
    if (j < 0) return DataLoss(source + ": column '" + h + "' names no joint of skeleton " + sk.name);
    angle_cols.push_back({c, {j, h[us + 1] - 'x'}});
  }
  if (c_frame < 0) return DataLoss(source + ": header lacks column frame");
  for (int k = 0; k < 7; ++k)
    if (c_root[k] < 0) return DataLoss(source + ": header lacks column " + root_names[k]);
  std::vector<JointsRow> rows;
  rows.reserve(lines.size() - 1);
  for (size_t l = 1; l < lines.size(); ++l) {
    const auto cells = SplitCsv(lines[l]);
    if (cells.size() != header.size())
      return DataLoss(At(source, l) + ": " + std::to_string(cells.size()) + " cells, the header has " +
                      std::to_string(header.size()));
    JointsRow r;
    if (!ParseU64(cells[static_cast<size_t>(c_frame)], &r.frame))
      return DataLoss(At(source, l) + ": frame '" + cells[static_cast<size_t>(c_frame)] + "' is not a frame number");
    if (c_time >= 0 && !ParseI64(cells[static_cast<size_t>(c_time)], &r.host_time_ns))
      return DataLoss(At(source, l) + ": host_time_ns is not an integer");
    if (!rows.empty() && r.frame <= rows.back().frame)
      return DataLoss(At(source, l) + ": frame " + std::to_string(r.frame) + " does not follow frame " +
                      std::to_string(rows.back().frame));
    double root[7];
    for (int k = 0; k < 7; ++k)
      if (!ParseDouble(cells[static_cast<size_t>(c_root[k])], &root[k]))
        return DataLoss(At(source, l) + ": " + root_names[k] + " is not a finite number");
    const Quat q(root[3], root[4], root[5], root[6]);
    if (!(std::abs(q.norm() - 1.0) < 1e-3))
      return DataLoss(At(source, l) + ": the root quaternion is not of unit norm");
    r.world_from_root = Rigid3(q.normalized(), Vec3(root[0], root[1], root[2]));
    r.angles = sk.ZeroAngles();
    for (const auto& [c, ja] : angle_cols) {
      double v;
      if (!ParseDouble(cells[static_cast<size_t>(c)], &v))
        return DataLoss(At(source, l) + ": " + header[static_cast<size_t>(c)] + " is not a finite number");
      r.angles[static_cast<size_t>(ja.first)][ja.second] = v;
    }
    rows.push_back(std::move(r));
  }
  return rows;
}

Result<std::map<std::string, ObjectPoses>> ParseObjectsCsv(const std::string& text, const std::string& source) {
  const auto lines = Lines(text);
  if (lines.empty()) return DataLoss(source + ": empty (no header)");
  // object_motion v2 appends offset_method,offset_confident,flag (where the offset came from); the pose is
  // in the first ten columns either way and that is all the export uses.
  static const std::string kHeader = "frame,host_time_ns,object,x,y,z,qw,qx,qy,qz";
  static const std::string kFlagged = kHeader + ",offset_method,offset_confident,flag";
  if (lines[0] != kHeader && lines[0] != kFlagged)
    return DataLoss(source + ": header is neither '" + kHeader + "' nor '" + kFlagged + "'");
  const size_t ncells = lines[0] == kHeader ? 10 : 13;
  std::map<std::string, ObjectPoses> out;
  for (size_t l = 1; l < lines.size(); ++l) {
    const auto cells = SplitCsv(lines[l]);
    if (cells.size() != ncells)
      return DataLoss(At(source, l) + ": " + std::to_string(cells.size()) + " cells, expected " +
                      std::to_string(ncells));
    uint64_t frame;
    if (!ParseU64(cells[0], &frame)) return DataLoss(At(source, l) + ": frame is not a frame number");
    double v[7];
    for (int k = 0; k < 7; ++k)
      if (!ParseDouble(cells[static_cast<size_t>(3 + k)], &v[k]))
        return DataLoss(At(source, l) + ": column " + std::to_string(4 + k) + " is not a finite number");
    const Quat q(v[3], v[4], v[5], v[6]);
    if (!(std::abs(q.norm() - 1.0) < 1e-3)) return DataLoss(At(source, l) + ": quaternion not of unit norm");
    ObjectPoses& p = out[cells[2]];
    if (!p.frames.empty() && frame <= p.frames.back())
      return DataLoss(At(source, l) + ": frame " + std::to_string(frame) + " of object " + cells[2] +
                      " does not follow frame " + std::to_string(p.frames.back()));
    p.frames.push_back(frame);
    p.world_from_object.push_back(Rigid3(q.normalized(), Vec3(v[0], v[1], v[2])));
  }
  return out;
}

Status TakeSceneOptions::Check() const {
  if (!(fps >= 0) || !std::isfinite(fps)) return InvalidArgument("export fps must be 0 (tracker rate) or > 0");
  if (fps > 1000) return InvalidArgument("export fps must be at most 1000 (the LIBERTY runs at 240 Hz)");
  if (object_max_triangles < 100) return InvalidArgument("export object_max_triangles must be >= 100");
  return Status::Ok();
}

// ---------------------------------------------------------------------------
// The proxy actor mesh.

namespace {

bool InHand(const std::vector<SceneJoint>& joints, int j) {
  for (; j >= 0; j = joints[static_cast<size_t>(j)].parent) {
    const std::string& n = joints[static_cast<size_t>(j)].name;
    if (n == "LeftHand" || n == "RightHand" || n == "LeftForeArm" || n == "RightForeArm") return true;
  }
  return false;
}

}  // namespace

SceneMesh BuildActorMesh(const std::vector<SceneJoint>& joints, const std::vector<Rigid3>& scene_from_joint,
                         ActorMeshCoverage coverage) {
  constexpr int kSides = 8;
  SceneMesh m;
  for (size_t j = 1; j < joints.size(); ++j) {
    const int p = joints[j].parent;
    if (p < 0) continue;
    if (coverage == ActorMeshCoverage::kHands && !InHand(joints, p)) continue;
    const Vec3 a = scene_from_joint[static_cast<size_t>(p)].translation;
    const Vec3 b = scene_from_joint[j].translation;
    const double len = (b - a).norm();
    if (len < 0.005) continue;  // coincident joints (e.g. a shoulder at the spine): no tube
    const double r0 = std::clamp(0.18 * len, 0.006, 0.06);
    const double r1 = 0.8 * r0;  // taper towards the child
    const Vec3 axis = (b - a) / len;
    const Vec3 u = axis.unitOrthogonal();
    const Vec3 v = axis.cross(u);
    const uint32_t base = static_cast<uint32_t>(m.positions.size());
    auto add = [&](const Vec3& pos, const Vec3& n) {
      m.positions.push_back(pos.cast<float>());
      m.normals.push_back(n.normalized().cast<float>());
      m.joints.push_back({static_cast<uint16_t>(p), 0, 0, 0});
      m.weights.push_back({1.0f, 0.0f, 0.0f, 0.0f});
    };
    // Side rings (their own vertices so the caps get flat normals).
    for (int ring = 0; ring < 2; ++ring)
      for (int s = 0; s < kSides; ++s) {
        const double t = 2 * M_PI * s / kSides;
        const Vec3 radial = std::cos(t) * u + std::sin(t) * v;
        add((ring ? b : a) + (ring ? r1 : r0) * radial, radial);
      }
    for (int s = 0; s < kSides; ++s) {
      const uint32_t s0 = base + static_cast<uint32_t>(s), s1 = base + static_cast<uint32_t>((s + 1) % kSides);
      m.triangles.push_back({s0, s1, s1 + kSides});
      m.triangles.push_back({s0, s1 + kSides, s0 + kSides});
    }
    // Caps: a centre and a ring each.
    for (int cap = 0; cap < 2; ++cap) {
      const Vec3 n = cap ? axis : Vec3(-axis);
      const Vec3 c = cap ? b : a;
      const double r = cap ? r1 : r0;
      const uint32_t centre = static_cast<uint32_t>(m.positions.size());
      add(c, n);
      for (int s = 0; s < kSides; ++s) {
        const double t = 2 * M_PI * s / kSides;
        add(c + r * (std::cos(t) * u + std::sin(t) * v), n);
      }
      for (int s = 0; s < kSides; ++s) {
        const uint32_t s0 = centre + 1 + static_cast<uint32_t>(s);
        const uint32_t s1 = centre + 1 + static_cast<uint32_t>((s + 1) % kSides);
        if (cap) m.triangles.push_back({centre, s0, s1});
        else m.triangles.push_back({centre, s1, s0});
      }
    }
  }
  return m;
}

// ---------------------------------------------------------------------------
// Object meshes.

std::vector<Eigen::Vector3d> VertexNormals(const TriangleMesh& mesh) {
  std::vector<Eigen::Vector3d> n(mesh.vertices.size(), Eigen::Vector3d::Zero());
  for (const auto& f : mesh.faces) {
    const Vec3& a = mesh.vertices[static_cast<size_t>(f[0])];
    const Vec3& b = mesh.vertices[static_cast<size_t>(f[1])];
    const Vec3& c = mesh.vertices[static_cast<size_t>(f[2])];
    const Vec3 fn = (b - a).cross(c - a);  // length = 2 x area: area weighting
    for (int k = 0; k < 3; ++k) n[static_cast<size_t>(f[k])] += fn;
  }
  for (auto& v : n) {
    const double l = v.norm();
    v = l > 0 ? Vec3(v / l) : Vec3::UnitZ();
  }
  return n;
}

TriangleMesh DecimateMesh(const TriangleMesh& mesh, size_t max_triangles) {
  if (mesh.faces.size() <= max_triangles || mesh.vertices.empty()) return mesh;
  Eigen::Vector3d lo = mesh.vertices[0], hi = mesh.vertices[0];
  for (const auto& v : mesh.vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  double area = 0;
  for (const auto& f : mesh.faces)
    area += 0.5 * (mesh.vertices[static_cast<size_t>(f[1])] - mesh.vertices[static_cast<size_t>(f[0])])
                      .cross(mesh.vertices[static_cast<size_t>(f[2])] - mesh.vertices[static_cast<size_t>(f[0])])
                      .norm();
  // A cell of side h leaves about area / h^2 x 2 triangles on a surface: start there.
  double h = std::sqrt(2.0 * area / static_cast<double>(max_triangles));
  const bool colors = mesh.colors.size() == mesh.vertices.size();
  for (int attempt = 0; attempt < 200; ++attempt, h *= 1.1) {
    struct Cell {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
      int count = 0;
      int index = -1;
    };
    std::map<std::array<int64_t, 3>, Cell> cells;  // ordered: deterministic output order
    std::vector<const std::array<int64_t, 3>*> cell_of(mesh.vertices.size());
    for (size_t i = 0; i < mesh.vertices.size(); ++i) {
      const Eigen::Vector3d g = ((mesh.vertices[i] - lo) / h).array().floor();
      std::array<int64_t, 3> key{static_cast<int64_t>(g.x()), static_cast<int64_t>(g.y()), static_cast<int64_t>(g.z())};
      auto it = cells.try_emplace(key).first;
      it->second.sum += mesh.vertices[i];
      if (colors) it->second.rgb += Eigen::Vector3d(mesh.colors[i][0], mesh.colors[i][1], mesh.colors[i][2]);
      it->second.count++;
      cell_of[i] = &it->first;
    }
    TriangleMesh out;
    for (auto& [key, c] : cells) {
      c.index = static_cast<int>(out.vertices.size());
      out.vertices.push_back(c.sum / c.count);
      if (colors) {
        const Eigen::Vector3d rgb = (c.rgb / c.count).array().round();
        out.colors.push_back({static_cast<uint8_t>(rgb.x()), static_cast<uint8_t>(rgb.y()), static_cast<uint8_t>(rgb.z())});
      }
    }
    std::set<std::array<int, 3>> seen;
    for (const auto& f : mesh.faces) {
      std::array<int, 3> t;
      for (int k = 0; k < 3; ++k) t[static_cast<size_t>(k)] = cells.at(*cell_of[static_cast<size_t>(f[k])]).index;
      if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;
      // One copy of each triangle whatever its starting vertex (the orientation is kept).
      std::array<int, 3> canon = t;
      std::rotate(canon.begin(), std::min_element(canon.begin(), canon.end()), canon.end());
      if (!seen.insert(canon).second) continue;
      out.faces.emplace_back(t[0], t[1], t[2]);
    }
    if (out.faces.size() <= max_triangles) return out;
  }
  return mesh;  // unreachable in practice: 200 growths of 10 % shrink any mesh to a few cells
}

SceneMesh ToSceneMesh(const TriangleMesh& m, const Rigid3& to_scene) {
  const auto normals = m.normals.size() == m.vertices.size() ? m.normals : VertexNormals(m);
  const bool colors = m.colors.size() == m.vertices.size();
  SceneMesh sm;
  for (size_t i = 0; i < m.vertices.size(); ++i) {
    sm.positions.push_back((to_scene * m.vertices[i]).cast<float>());
    sm.normals.push_back((to_scene.rotation * normals[i]).normalized().cast<float>());
    if (colors) sm.colors.push_back({m.colors[i][0], m.colors[i][1], m.colors[i][2], 255});
  }
  for (const auto& f : m.faces)
    sm.triangles.push_back({static_cast<uint32_t>(f[0]), static_cast<uint32_t>(f[1]), static_cast<uint32_t>(f[2])});
  return sm;
}

// ---------------------------------------------------------------------------
// The scene.

namespace {

// World pose of an object at tracker frame `frame`: the row of that frame, else
// interpolated between the rows around it, else the nearest end.
Rigid3 ObjectAt(const ObjectPoses& p, double frame) {
  const auto it = std::lower_bound(p.frames.begin(), p.frames.end(), frame,
                                   [](uint64_t f, double x) { return static_cast<double>(f) < x; });
  if (it == p.frames.begin()) return p.world_from_object.front();
  if (it == p.frames.end()) return p.world_from_object.back();
  const size_t i = static_cast<size_t>(it - p.frames.begin());
  if (static_cast<double>(p.frames[i]) == frame) return p.world_from_object[i];
  const double f0 = static_cast<double>(p.frames[i - 1]), f1 = static_cast<double>(p.frames[i]);
  return Interpolate(p.world_from_object[i - 1], p.world_from_object[i], (frame - f0) / (f1 - f0));
}

std::vector<Rigid3> LocalPose(const skeleton::Skeleton& sk, const JointsRow& row, const Rigid3& export_from_world) {
  std::vector<Rigid3> local(sk.joints.size());
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const auto& jt = sk.joints[j];
    const Rigid3 parent_from_joint(skeleton::LocalRotation(jt, row.angles[j]), jt.offset);
    local[j] = jt.parent < 0 ? export_from_world * row.world_from_root * parent_from_joint : parent_from_joint;
  }
  return local;
}

// Key k of a sampled track interpolated at time t (seconds), as a linear player would.
template <typename Get>
Rigid3 PlayBack(const std::vector<double>& times, double t, Get get) {
  const auto it = std::upper_bound(times.begin(), times.end(), t);
  if (it == times.begin()) return get(0);
  const size_t i = static_cast<size_t>(it - times.begin());
  if (i >= times.size()) return get(times.size() - 1);
  const double u = (t - times[i - 1]) / (times[i] - times[i - 1]);
  return Interpolate(get(i - 1), get(i), u);
}

// Hemisphere-consistent quaternions along a track, so linear players take the short way between keys.
void MakeContinuous(std::vector<Rigid3>* track) {
  for (size_t k = 1; k < track->size(); ++k)
    if ((*track)[k].rotation.dot((*track)[k - 1].rotation) < 0) (*track)[k].rotation.coeffs() *= -1;
}

}  // namespace

Result<ExportScene> BuildTakeScene(const std::string& name, const skeleton::Skeleton& sk,
                                   const std::vector<JointsRow>& rows, double rate_hz,
                                   const std::map<std::string, ObjectPoses>& object_poses,
                                   const std::vector<ObjectInput>& objects, const TakeSceneOptions& options,
                                   const std::string& where, TakeSceneReport* report) {
  CLOSECAP_RETURN_IF_ERROR(options.Check().WithContext(where));
  if (rows.empty()) return FailedPrecondition(where + ": joints.csv has no frame (the IK solved nothing)");
  if (!(rate_hz > 0)) return InvalidArgument(where + ": tracker rate must be > 0");
  TakeSceneReport rep;
  rep.tracker_frames = rows.size();
  rep.rate_hz = rate_hz;
  const Rigid3 export_from_world = ExportFromWorld();

  // Tracker-rate tracks: times, local joint poses, object poses.
  const double f0 = static_cast<double>(rows.front().frame);
  std::vector<double> tracker_t(rows.size());
  std::vector<std::vector<Rigid3>> tracker_local(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    tracker_t[i] = (static_cast<double>(rows[i].frame) - f0) / rate_hz;
    tracker_local[i] = LocalPose(sk, rows[i], export_from_world);
  }
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    for (size_t k = 1; k < rows.size(); ++k)
      if (tracker_local[k][j].rotation.dot(tracker_local[k - 1][j].rotation) < 0)
        tracker_local[k][j].rotation.coeffs() *= -1;
  }
  // Object meshes, centred on their bounding-box centre: an object's node then sits at the object's centre
  // (node pose = export_from_world * world_from_object * T(centre)), where a viewer's pivot belongs.
  std::vector<SceneMesh> object_mesh(objects.size());
  std::vector<Vec3> centre(objects.size(), Vec3::Zero());
  for (size_t o = 0; o < objects.size(); ++o) {
    TakeSceneReport::Object ro;
    ro.id = objects[o].id;
    if (!objects[o].mesh || objects[o].mesh->faces.empty()) {
      rep.warnings.push_back("object " + objects[o].id + " has no mesh: exported as an empty animated node");
      rep.objects.push_back(ro);
      continue;
    }
    ro.input_triangles = objects[o].mesh->faces.size();
    // The centre of the input mesh (not of its decimated copy), so it does not depend on the budget.
    Vec3 lo = objects[o].mesh->vertices[0], hi = lo;
    for (const auto& v : objects[o].mesh->vertices) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
    centre[o] = 0.5 * (lo + hi);
    object_mesh[o] = ToSceneMesh(DecimateMesh(*objects[o].mesh, options.object_max_triangles),
                                 Rigid3(Quat::Identity(), -centre[o]));
    const SceneMesh& sm = object_mesh[o];
    ro.has_mesh = true;
    ro.has_colors = !sm.colors.empty();
    ro.triangles = sm.triangles.size();
    ro.vertices = sm.positions.size();
    rep.objects.push_back(ro);
  }
  std::vector<std::vector<Rigid3>> tracker_objects(objects.size());
  for (size_t o = 0; o < objects.size(); ++o) {
    const auto it = object_poses.find(objects[o].id);
    const Rigid3 object_from_centred(Quat::Identity(), centre[o]);
    if (it == object_poses.end() || it->second.frames.empty()) {
      rep.warnings.push_back("object " + objects[o].id + " has no motion in objects.csv: exported at its scan pose");
      tracker_objects[o].assign(rows.size(), export_from_world * object_from_centred);
    } else {
      rep.objects[o].tracked_frames = it->second.frames.size();
      for (const auto& r : rows)
        tracker_objects[o].push_back(export_from_world * ObjectAt(it->second, static_cast<double>(r.frame)) *
                                     object_from_centred);
      MakeContinuous(&tracker_objects[o]);
    }
  }

  ExportScene scene;
  scene.name = name;
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const auto& jt = sk.joints[j];
    SceneJoint sj;
    sj.name = jt.name;
    sj.parent = jt.parent;
    sj.end_site = jt.end_site;
    sj.rest = jt.parent < 0 ? tracker_local[0][j] : Rigid3(skeleton::LocalRotation(jt, Vec3::Zero()), jt.offset);
    scene.joints.push_back(sj);
  }

  if (options.fps <= 0) {
    scene.fps = rate_hz;
    scene.key_times_s = tracker_t;
    scene.local = tracker_local;
    for (size_t o = 0; o < objects.size(); ++o) {
      SceneObject so;
      so.name = objects[o].id;
      so.export_from_object = tracker_objects[o];
      scene.objects.push_back(std::move(so));
    }
  } else {
    scene.fps = options.fps;
    const double span = tracker_t.back();
    const size_t n = static_cast<size_t>(std::floor(span * options.fps + 1e-9)) + 1;
    scene.objects.resize(objects.size());
    for (size_t o = 0; o < objects.size(); ++o) scene.objects[o].name = objects[o].id;
    for (size_t k = 0; k < n; ++k) {
      const double t = static_cast<double>(k) / options.fps;
      scene.key_times_s.push_back(t);
      std::vector<Rigid3> l(sk.joints.size());
      for (size_t j = 0; j < sk.joints.size(); ++j)
        l[j] = PlayBack(tracker_t, t, [&](size_t i) { return tracker_local[i][j]; });
      scene.local.push_back(std::move(l));
      for (size_t o = 0; o < objects.size(); ++o)
        scene.objects[o].export_from_object.push_back(
            PlayBack(tracker_t, t, [&](size_t i) { return tracker_objects[o][i]; }));
    }
    // The resampling error: play the resampled keys back at every tracker frame.
    double sum2 = 0;
    size_t count = 0;
    std::vector<Rigid3> l(sk.joints.size());
    for (size_t i = 0; i < rows.size(); ++i) {
      for (size_t j = 0; j < sk.joints.size(); ++j)
        l[j] = PlayBack(scene.key_times_s, tracker_t[i], [&](size_t k) { return scene.local[k][j]; });
      const auto played = ComposeLocal(scene.joints, l);
      const auto truth = ComposeLocal(scene.joints, tracker_local[i]);
      for (size_t j = 0; j < truth.size(); ++j) {
        const double e = (played[j].translation - truth[j].translation).norm();
        rep.resample_max_m = std::max(rep.resample_max_m, e);
        rep.resample_max_deg = std::max(rep.resample_max_deg, RotationErrorDeg(played[j].rotation, truth[j].rotation));
        sum2 += e * e;
        ++count;
      }
      for (size_t o = 0; o < objects.size(); ++o) {
        const Rigid3 p = PlayBack(scene.key_times_s, tracker_t[i],
                                  [&](size_t k) { return scene.objects[o].export_from_object[k]; });
        const double e = (p.translation - tracker_objects[o][i].translation).norm();
        rep.resample_max_m = std::max(rep.resample_max_m, e);
        rep.resample_max_deg = std::max(rep.resample_max_deg, RotationErrorDeg(p.rotation, tracker_objects[o][i].rotation));
        sum2 += e * e;
        ++count;
      }
    }
    rep.resample_rms_m = count ? std::sqrt(sum2 / static_cast<double>(count)) : 0.0;
  }

  for (size_t o = 0; o < objects.size(); ++o) scene.objects[o].mesh = std::move(object_mesh[o]);
  scene.actor_mesh = BuildActorMesh(scene.joints, scene.BindPoses(), options.coverage);
  rep.actor_vertices = scene.actor_mesh.positions.size();
  rep.actor_triangles = scene.actor_mesh.triangles.size();
  rep.keys = scene.keys();
  rep.fps = scene.fps;
  CLOSECAP_RETURN_IF_ERROR(scene.Check().WithContext(where));
  if (report) *report = std::move(rep);
  return scene;
}

}  // namespace closecap::exporter
