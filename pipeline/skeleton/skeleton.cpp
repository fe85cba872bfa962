#include "pipeline/skeleton/skeleton.h"

#include <cmath>
#include <map>

#include "pipeline/fs.h"
#include "pipeline/skeleton/yaml_util.h"

namespace closecap::skeleton {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

Mat3 AxisRotation(int axis, double angle) {
  return Eigen::AngleAxisd(angle, Vec3::Unit(axis)).toRotationMatrix();
}

}  // namespace

std::string Joint::RotationOrderString() const {
  std::string s;
  for (int a : rotation_order) s += static_cast<char>('X' + a);
  return s;
}

int Skeleton::Find(const std::string& name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

Result<int> Skeleton::Require(const std::string& joint_name) const {
  int i = Find(joint_name);
  if (i < 0) return NotFound("skeleton '" + name + "' has no joint named '" + joint_name + "'");
  return i;
}

std::vector<int> Skeleton::Subtree(int joint) const {
  std::vector<int> out;
  if (joint < 0 || joint >= static_cast<int>(joints.size())) return out;
  std::vector<bool> in(joints.size(), false);
  in[joint] = true;
  for (size_t i = joint; i < joints.size(); ++i) {
    if (static_cast<int>(i) != joint && (joints[i].parent < 0 || !in[joints[i].parent])) continue;
    in[i] = true;
    out.push_back(static_cast<int>(i));
  }
  return out;
}

Result<std::array<int, 3>> ParseRotationOrder(const std::string& text) {
  if (text.size() != 3) return InvalidArgument("rotation order '" + text + "' must be 3 letters such as ZYX");
  std::array<int, 3> order{};
  bool seen[3] = {false, false, false};
  for (int i = 0; i < 3; ++i) {
    char c = static_cast<char>(std::toupper(static_cast<unsigned char>(text[i])));
    if (c < 'X' || c > 'Z') return InvalidArgument("rotation order '" + text + "' may use only X, Y and Z");
    order[i] = c - 'X';
    if (seen[order[i]]) return InvalidArgument("rotation order '" + text + "' repeats an axis");
    seen[order[i]] = true;
  }
  return order;
}

Mat3 EulerToRotation(const Vec3& angles, const std::array<int, 3>& order) {
  return AxisRotation(order[0], angles[order[0]]) * AxisRotation(order[1], angles[order[1]]) *
         AxisRotation(order[2], angles[order[2]]);
}

Vec3 RotationToEuler(const Mat3& r, const std::array<int, 3>& order) {
  const int i = order[0], j = order[1], k = order[2];
  // Even permutations of (x, y, z) have sign +1.
  const double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
  Vec3 out;
  double sb = s * r(i, k);
  sb = std::max(-1.0, std::min(1.0, sb));
  out[j] = std::asin(sb);
  if (std::abs(sb) < 1.0 - 1e-12) {
    out[i] = std::atan2(-s * r(j, k), r(k, k));
    out[k] = std::atan2(-s * r(i, j), r(i, i));
  } else {
    // Gimbal lock: only the sum/difference of the outer angles is defined; put it all on i.
    out[k] = 0.0;
    out[i] = std::atan2(s * r(k, j), r(j, j));
  }
  return out;
}

Quat LocalRotation(const Joint& joint, const Vec3& angles) {
  if (joint.end_site) return joint.orient;
  return (joint.orient * Quat(EulerToRotation(angles, joint.rotation_order))).normalized();
}

std::vector<Rigid3> ForwardKinematics(const Skeleton& skeleton, const Rigid3& world_from_root,
                                      const JointAngles& angles) {
  std::vector<Rigid3> world_from_joint(skeleton.joints.size());
  for (size_t i = 0; i < skeleton.joints.size(); ++i) {
    const Joint& jt = skeleton.joints[i];
    const Vec3 a = i < angles.size() ? angles[i] : Vec3::Zero();
    Rigid3 parent_from_joint(LocalRotation(jt, a), jt.offset);
    world_from_joint[i] = (jt.parent < 0 ? world_from_root : world_from_joint[jt.parent]) * parent_from_joint;
  }
  return world_from_joint;
}

void ClampToLimits(const Skeleton& skeleton, JointAngles* angles) {
  angles->resize(skeleton.joints.size(), Vec3::Zero());
  for (size_t i = 0; i < skeleton.joints.size(); ++i) {
    const Joint& jt = skeleton.joints[i];
    for (int a = 0; a < 3; ++a)
      (*angles)[i][a] = std::min(jt.max_angle[a], std::max(jt.min_angle[a], (*angles)[i][a]));
  }
}

double MaxLimitViolation(const Skeleton& skeleton, const JointAngles& angles) {
  double worst = 0.0;
  for (size_t i = 0; i < skeleton.joints.size() && i < angles.size(); ++i) {
    const Joint& jt = skeleton.joints[i];
    if (jt.end_site) continue;
    for (int a = 0; a < 3; ++a) {
      worst = std::max(worst, jt.min_angle[a] - angles[i][a]);
      worst = std::max(worst, angles[i][a] - jt.max_angle[a]);
    }
  }
  return worst;
}

Rigid3 StandingRootPose(const Skeleton& skeleton, const Vec3& floor_point, const Vec3& world_forward,
                        const Vec3& world_up) {
  const Vec3 up = world_up.normalized();
  Vec3 fwd = world_forward - world_forward.dot(up) * up;
  if (fwd.norm() < 1e-9) fwd = up.unitOrthogonal();
  fwd.normalize();
  Mat3 world_from_skel;
  world_from_skel.col(0) = up.cross(fwd);  // skeleton +X (left) = up x forward
  world_from_skel.col(1) = up;
  world_from_skel.col(2) = fwd;
  // Lowest point of the rest pose (usually the toe end sites) goes on the floor.
  std::vector<Rigid3> rest = ForwardKinematics(skeleton, Rigid3(), skeleton.ZeroAngles());
  double lowest = 0.0;
  for (const Rigid3& p : rest) lowest = std::min(lowest, p.translation.y());
  return Rigid3(Quat(world_from_skel), floor_point - lowest * up);
}

Result<Skeleton> ParseSkeleton(const std::string& text, const std::string& source) {
  using namespace internal;
  CLOSECAP_ASSIGN_OR_RETURN(YAML::Node root, LoadYaml(text, source));
  Skeleton sk;
  CLOSECAP_ASSIGN_OR_RETURN(sk.name, GetString(root, "name", source));
  const YAML::Node joints = root["joints"];
  if (!joints || !joints.IsSequence() || joints.size() == 0)
    return InvalidArgument(source + ": 'joints' must be a non-empty list");
  std::map<std::string, int> index;
  auto add_parent = [&](Joint& jt, const YAML::Node& node, const std::string& where) -> Status {
    const YAML::Node p = node["parent"];
    if (!p) return InvalidArgument(where + ": missing key 'parent' (use ~ for the root)");
    if (p.IsNull()) {
      if (!sk.joints.empty()) return InvalidArgument(where + ": only the first joint may be the root (parent ~)");
      jt.parent = -1;
      return Status::Ok();
    }
    if (!p.IsScalar()) return InvalidArgument(where + ".parent: expected a joint name");
    auto it = index.find(p.as<std::string>());
    if (it == index.end())
      return InvalidArgument(where + ".parent: '" + p.as<std::string>() +
                             "' is not a joint listed earlier (parents must come before children)");
    jt.parent = it->second;
    return Status::Ok();
  };
  for (size_t i = 0; i < joints.size(); ++i) {
    const YAML::Node n = joints[i];
    std::string where = source + ": joints[" + std::to_string(i) + "]";
    if (!n.IsMap()) return InvalidArgument(where + ": expected a mapping");
    Joint jt;
    CLOSECAP_ASSIGN_OR_RETURN(jt.name, GetString(n, "name", where));
    where += " (" + jt.name + ")";
    if (index.count(jt.name)) return InvalidArgument(where + ": duplicate joint name");
    CLOSECAP_RETURN_IF_ERROR(add_parent(jt, n, where));
    if (i == 0 && jt.parent != -1) return InvalidArgument(where + ": the first joint must be the root (parent ~)");
    CLOSECAP_ASSIGN_OR_RETURN(jt.offset, GetVec3(n["offset"], where + ".offset"));
    CLOSECAP_ASSIGN_OR_RETURN(std::string order, GetString(n, "rotation_order", where));
    auto ord = ParseRotationOrder(order);
    if (!ord.ok()) return InvalidArgument(where + ".rotation_order: " + ord.status().message());
    jt.rotation_order = *ord;
    if (n["orient"]) {
      CLOSECAP_ASSIGN_OR_RETURN(jt.orient, GetQuatWxyz(n["orient"], where + ".orient"));
    }
    const YAML::Node lim = n["limits"];
    if (!lim || !lim.IsMap()) return InvalidArgument(where + ": missing 'limits' {x: [min, max], y: ..., z: ...}");
    for (int a = 0; a < 3; ++a) {
      std::string key(1, static_cast<char>('x' + a));
      CLOSECAP_ASSIGN_OR_RETURN(std::vector<double> mm, GetNumbers(lim[key], 2, where + ".limits." + key));
      if (mm[0] > mm[1])
        return InvalidArgument(where + ".limits." + key + ": min " + std::to_string(mm[0]) + " > max " +
                               std::to_string(mm[1]));
      jt.min_angle[a] = mm[0] * kDegToRad;
      jt.max_angle[a] = mm[1] * kDegToRad;
    }
    index[jt.name] = static_cast<int>(sk.joints.size());
    sk.joints.push_back(jt);
  }
  const YAML::Node ends = root["end_sites"];
  if (ends) {
    if (!ends.IsSequence()) return InvalidArgument(source + ": 'end_sites' must be a list");
    for (size_t i = 0; i < ends.size(); ++i) {
      const YAML::Node n = ends[i];
      std::string where = source + ": end_sites[" + std::to_string(i) + "]";
      if (!n.IsMap()) return InvalidArgument(where + ": expected a mapping");
      Joint jt;
      jt.end_site = true;
      CLOSECAP_ASSIGN_OR_RETURN(jt.name, GetString(n, "name", where));
      where += " (" + jt.name + ")";
      if (index.count(jt.name)) return InvalidArgument(where + ": duplicate joint name");
      CLOSECAP_RETURN_IF_ERROR(add_parent(jt, n, where));
      if (jt.parent < 0) return InvalidArgument(where + ": an end site needs a parent joint");
      if (sk.joints[jt.parent].end_site) return InvalidArgument(where + ": the parent of an end site must be a joint");
      CLOSECAP_ASSIGN_OR_RETURN(jt.offset, GetVec3(n["offset"], where + ".offset"));
      index[jt.name] = static_cast<int>(sk.joints.size());
      sk.joints.push_back(jt);
    }
  }
  for (size_t i = 0; i < sk.joints.size(); ++i)
    if (sk.joints[i].parent >= 0) sk.joints[sk.joints[i].parent].children.push_back(static_cast<int>(i));
  return sk;
}

Result<Skeleton> LoadSkeleton(const std::string& path) {
  auto text = ReadFile(path);
  if (!text.ok()) return text.status();
  return ParseSkeleton(*text, path);
}

// Skeleton YAML as configs/skeletons/*.yaml (ParseSkeleton reads it back).
std::string FormatSkeletonYaml(const Skeleton& sk, const std::string& header) {
  std::string s = header + "name: " + sk.name + "\nunits: {length: m, angle: deg}\njoints:\n";
  const double deg = 180.0 / M_PI;
  for (const auto& j : sk.joints) {
    if (j.end_site) continue;
    s += "  - name: " + j.name + "\n    parent: " + (j.parent < 0 ? std::string("~") : sk.joints[j.parent].name) + "\n";
    s += "    offset: " + internal::V3Text(j.offset) + "\n    rotation_order: " + j.RotationOrderString() + "\n";
    s += "    limits: {x: [" + internal::Num(j.min_angle.x() * deg) + ", " + internal::Num(j.max_angle.x() * deg) + "], y: [" +
         internal::Num(j.min_angle.y() * deg) + ", " + internal::Num(j.max_angle.y() * deg) + "], z: [" + internal::Num(j.min_angle.z() * deg) + ", " +
         internal::Num(j.max_angle.z() * deg) + "]}\n";
    if (j.orient.angularDistance(Quat::Identity()) > 1e-12) s += "    orient: " + internal::QText(j.orient) + "\n";
  }
  bool ends = false;
  for (const auto& j : sk.joints) {
    if (!j.end_site) continue;
    if (!ends) s += "end_sites:\n", ends = true;
    s += "  - {name: " + j.name + ", parent: " + sk.joints[j.parent].name + ", offset: " + internal::V3Text(j.offset) + "}\n";
  }
  return s;
}


}  // namespace closecap::skeleton
