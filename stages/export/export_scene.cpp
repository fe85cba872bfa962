#include "stages/export/export_scene.h"

#include <cmath>

namespace closecap::exporter {

Rigid3 ExportFromWorld() {
  // (x, y, z) z-up -> (x, z, -y) y-up.
  return Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitX())), Vec3::Zero());
}

std::vector<Rigid3> ComposeLocal(const std::vector<SceneJoint>& joints, const std::vector<Rigid3>& local) {
  std::vector<Rigid3> g(joints.size());
  for (size_t j = 0; j < joints.size(); ++j) {
    const int p = joints[j].parent;
    g[j] = p < 0 ? local[j] : g[static_cast<size_t>(p)] * local[j];
  }
  return g;
}

std::vector<Rigid3> ExportScene::GlobalPoses(size_t k) const { return ComposeLocal(joints, local[k]); }

std::vector<Rigid3> ExportScene::BindPoses() const {
  std::vector<Rigid3> g(joints.size());
  for (size_t j = 0; j < joints.size(); ++j) {
    const int p = joints[j].parent;
    if (p < 0) g[j] = local.empty() ? joints[j].rest : local[0][j];
    else g[j] = g[static_cast<size_t>(p)] * joints[j].rest;
  }
  return g;
}

namespace {

Status CheckMesh(const SceneMesh& m, const std::string& what, size_t num_joints) {
  const size_t n = m.positions.size();
  if (m.normals.size() != n)
    return InvalidArgument(what + ": " + std::to_string(m.normals.size()) + " normals for " + std::to_string(n) +
                           " positions");
  if (!m.colors.empty() && m.colors.size() != n)
    return InvalidArgument(what + ": " + std::to_string(m.colors.size()) + " colours for " + std::to_string(n) +
                           " positions");
  for (const auto& t : m.triangles)
    for (uint32_t v : t)
      if (v >= n) return InvalidArgument(what + ": triangle index " + std::to_string(v) + " out of range");
  if (m.joints.size() != m.weights.size() || (!m.joints.empty() && m.joints.size() != n))
    return InvalidArgument(what + ": skin arrays do not match the positions");
  for (size_t i = 0; i < m.joints.size(); ++i) {
    float sum = 0;
    for (int c = 0; c < 4; ++c) {
      if (m.weights[i][c] < 0) return InvalidArgument(what + ": negative skin weight");
      if (m.weights[i][c] > 0 && m.joints[i][c] >= num_joints)
        return InvalidArgument(what + ": skin joint " + std::to_string(m.joints[i][c]) + " out of range");
      sum += m.weights[i][c];
    }
    if (std::abs(sum - 1.0f) > 1e-5f)
      return InvalidArgument(what + ": skin weights of vertex " + std::to_string(i) + " sum to " +
                             std::to_string(sum));
  }
  return Status::Ok();
}

}  // namespace

Status ExportScene::Check() const {
  if (joints.empty()) return InvalidArgument("export scene " + name + ": no joints");
  if (key_times_s.empty()) return InvalidArgument("export scene " + name + ": no keys");
  if (!(fps > 0)) return InvalidArgument("export scene " + name + ": fps must be > 0");
  if (key_times_s.front() != 0.0) return InvalidArgument("export scene " + name + ": the first key must be at 0 s");
  for (size_t k = 1; k < key_times_s.size(); ++k)
    if (!(key_times_s[k] > key_times_s[k - 1]))
      return InvalidArgument("export scene " + name + ": key times must increase (key " + std::to_string(k) + ")");
  for (size_t j = 0; j < joints.size(); ++j) {
    const int p = joints[j].parent;
    if ((j == 0) != (p < 0) || p >= static_cast<int>(j))
      return InvalidArgument("export scene " + name + ": joint " + joints[j].name + " has a bad parent");
  }
  if (local.size() != key_times_s.size())
    return InvalidArgument("export scene " + name + ": " + std::to_string(local.size()) + " poses for " +
                           std::to_string(key_times_s.size()) + " keys");
  for (const auto& l : local)
    if (l.size() != joints.size()) return InvalidArgument("export scene " + name + ": a pose lacks joints");
  CLOSECAP_RETURN_IF_ERROR(CheckMesh(actor_mesh, "export scene " + name + ": actor mesh", joints.size()));
  for (const auto& o : objects) {
    if (o.export_from_object.size() != key_times_s.size())
      return InvalidArgument("export scene " + name + ": object " + o.name + " has " +
                             std::to_string(o.export_from_object.size()) + " poses for " +
                             std::to_string(key_times_s.size()) + " keys");
    CLOSECAP_RETURN_IF_ERROR(CheckMesh(o.mesh, "export scene " + name + ": object " + o.name, 0));
    if (o.mesh.skinned()) return InvalidArgument("export scene " + name + ": object " + o.name + " is skinned");
  }
  return Status::Ok();
}

}  // namespace closecap::exporter
