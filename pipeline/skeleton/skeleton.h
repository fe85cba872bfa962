// The actor's skeleton: a joint hierarchy with bone offsets, per-joint Euler
// rotation order and joint limits, loaded from configs/skeletons/*.yaml, and
// forward kinematics over it.
//
// Frames: every joint has a frame; at rest (all angles zero) a joint's frame is
// its parent's frame translated by `offset` and rotated by `orient`. A joint's
// angles (radians, one per local axis x, y, z) rotate it further:
//   parent_from_joint = Translation(offset) * orient * R(angles, rotation_order)
// where rotation_order "ZYX" means R = Rz(z) * Ry(y) * Rx(x) (the BVH convention:
// channels listed left to right, composed left to right). The root joint (Hips)
// has `world_from_root` in front of it, so the world pose of every joint is
//   world_from_joint = world_from_root * ... * parent_from_joint.
// The skeleton frame (rest pose) is +Y up, +Z forward, +X the actor's left.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::skeleton {

// Angles of every joint, radians, indexed like Skeleton::joints; component i is
// the rotation about local axis i (x, y, z) whatever the rotation order.
using JointAngles = std::vector<Vec3>;

struct Joint {
  std::string name;
  int parent = -1;                    // index into Skeleton::joints, -1 for the root
  Vec3 offset = Vec3::Zero();         // joint origin in the parent frame at rest, metres
  Quat orient = Quat::Identity();     // rest rotation of the joint frame in the parent frame
  std::array<int, 3> rotation_order = {2, 1, 0};  // axes, outermost first ({2,1,0} = "ZYX")
  Vec3 min_angle = Vec3::Zero();      // radians, per local axis
  Vec3 max_angle = Vec3::Zero();
  bool end_site = false;              // fingertip / head top / toe end: no degrees of freedom
  std::vector<int> children;

  // True when axis `a` can move (max > min).
  bool IsFree(int a) const { return max_angle[a] > min_angle[a]; }
  std::string RotationOrderString() const;
};

struct Skeleton {
  std::string name;
  std::vector<Joint> joints;  // parents always before their children; joints[0] is the root

  // Index of a joint or end site by name, -1 when absent.
  int Find(const std::string& name) const;
  // Index or a NotFound naming the skeleton and the joint.
  Result<int> Require(const std::string& name) const;
  // All-zero angles (the rest T-pose) of the right size.
  JointAngles ZeroAngles() const { return JointAngles(joints.size(), Vec3::Zero()); }
  // Indices of `name` and all its descendants, in hierarchy order.
  std::vector<int> Subtree(int joint) const;
};

// Parses a skeleton YAML text; `source` names the file in error messages.
Result<Skeleton> ParseSkeleton(const std::string& yaml_text, const std::string& source);
// Skeleton YAML as configs/skeletons/*.yaml, `header` (comment lines) first; ParseSkeleton reads it back
// (end sites included; numbers %.9g).
std::string FormatSkeletonYaml(const Skeleton& skeleton, const std::string& header = "");
// Loads configs/skeletons/<name>.yaml (or any path).
Result<Skeleton> LoadSkeleton(const std::string& path);

// Rotation R = R_a0(v[a0]) * R_a1(v[a1]) * R_a2(v[a2]) for order {a0, a1, a2}.
Mat3 EulerToRotation(const Vec3& angles_xyz, const std::array<int, 3>& order);
// Inverse of EulerToRotation: angles per axis (x, y, z) with the middle axis in
// [-pi/2, pi/2] and the outer two in (-pi, pi].
Vec3 RotationToEuler(const Mat3& rotation, const std::array<int, 3>& order);
// "ZYX" -> {2, 1, 0}; InvalidArgument for anything but a permutation of X, Y, Z.
Result<std::array<int, 3>> ParseRotationOrder(const std::string& text);

// The local rotation of a joint: orient * R(angles).
Quat LocalRotation(const Joint& joint, const Vec3& angles);

// Forward kinematics: world_from_joint for every joint (end sites included).
// `angles` must have one entry per joint (end-site entries are ignored).
std::vector<Rigid3> ForwardKinematics(const Skeleton& skeleton, const Rigid3& world_from_root,
                                      const JointAngles& angles);

// Clamps every angle into its joint limits (locked axes become exactly their limit).
void ClampToLimits(const Skeleton& skeleton, JointAngles* angles);
// Largest violation of any joint limit, radians (0 when every angle is inside).
double MaxLimitViolation(const Skeleton& skeleton, const JointAngles& angles);

// A root pose that stands the actor upright on the floor: skeleton +Y becomes
// `world_up`, skeleton +Z (forward) becomes `world_forward` projected to the
// floor, and the lowest rest-pose foot end site touches the plane through
// `floor_point` normal to world_up.
Rigid3 StandingRootPose(const Skeleton& skeleton, const Vec3& floor_point, const Vec3& world_forward,
                        const Vec3& world_up = Vec3::UnitZ());

}  // namespace closecap::skeleton
