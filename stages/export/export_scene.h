// The neutral scene of one exported take: what take.glb and take.fbx both
// hold, built once from the pipeline's outputs (skeleton_ik's skeleton and
// joints.csv, object_motion's objects.csv, poisson_mesh's meshes) so the two
// writers cannot disagree about content.
//
// Conventions (docs/export.md):
// - The scene frame is y-up, right-handed, metres: export_from_world maps the
//   pipeline's z-up world (x, y, z) to (x, z, -y), a rotation of -90 deg about
//   x. glTF stores it as is; the FBX writer scales lengths to centimetres.
// - Joints keep the skeleton's hierarchy and names. A joint's local transform
//   is the skeleton's parent_from_joint = T(offset) * orient * R(angles)
//   (pipeline/skeleton/skeleton.h); the root's local transform is
//   export_from_world * world_from_root. End sites are joints without
//   animation.
// - Keys: every joint and object has one key per entry of key_times_s (shared
//   by all channels), in seconds from the first key.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap::exporter {

// export_from_world: z-up world -> y-up scene (rotation of -90 deg about x).
Rigid3 ExportFromWorld();

struct SceneJoint {
  std::string name;
  int parent = -1;                       // index into ExportScene::joints; -1 for the root (joints[0])
  Rigid3 rest;                           // parent_from_joint at rest (all angles zero); the root's is its first key
  bool end_site = false;                 // no degrees of freedom, not animated
};

// Triangles in the frame of the node that carries them (the scene root for
// the skinned actor, the object's node for an object).
struct SceneMesh {
  std::vector<Eigen::Vector3f> positions;               // metres
  std::vector<Eigen::Vector3f> normals;                 // unit, one per position
  std::vector<std::array<uint8_t, 4>> colors;           // RGBA, empty or one per position
  std::vector<std::array<uint32_t, 3>> triangles;       // counter-clockwise seen from outside
  // Skin (the actor's mesh only): up to four influences per vertex, weights
  // summing to 1, joints indexing ExportScene::joints. Empty when unskinned.
  std::vector<std::array<uint16_t, 4>> joints;
  std::vector<std::array<float, 4>> weights;
  bool empty() const { return positions.empty(); }
  bool skinned() const { return !joints.empty(); }
};

struct SceneObject {
  std::string name;                      // the object id of the session config
  SceneMesh mesh;                        // empty: the object had no mesh (an empty animated node)
  std::vector<Rigid3> export_from_object;  // one per key
};

// scene_from_joint of every joint from their local transforms (parent_from_joint, the root's scene_from_root).
std::vector<Rigid3> ComposeLocal(const std::vector<SceneJoint>& joints, const std::vector<Rigid3>& local);

struct ExportScene {
  std::string name;                      // "<session>_<take>"
  double fps = 240.0;                    // key rate (the tracker rate, or the resampling rate)
  std::vector<double> key_times_s;       // strictly increasing, first 0
  std::vector<SceneJoint> joints;        // parents before children; joints[0] the root
  // local[k][j]: parent_from_joint of joint j at key k (rest for end sites);
  // for the root, export_from_root.
  std::vector<std::vector<Rigid3>> local;
  SceneMesh actor_mesh;                  // skinned to joints, modelled in the rest pose of key 0's root
  std::vector<SceneObject> objects;

  size_t keys() const { return key_times_s.size(); }
  // scene_from_joint of every joint at key k (forward kinematics over `local`).
  std::vector<Rigid3> GlobalPoses(size_t k) const;
  // scene_from_joint of every joint in the bind pose (rest angles, root at key 0):
  // the pose the actor mesh is modelled in.
  std::vector<Rigid3> BindPoses() const;
  // InvalidArgument naming what is inconsistent (sizes, parents, times, weights).
  Status Check() const;
};

}  // namespace closecap::exporter
