// The actor's body as a triangle mesh, so the Kinect renderer draws it into
// take frames like any object (same z-buffer, shading and depth noise rules)
// and it occludes what is behind it.
//
// Shapes (world coordinates, posed by the skeleton's forward kinematics):
// tapered capsules per bone (finger phalanges 7-11 mm radius, forearm,
// upper arm; with `full_body` also torso, neck, head, legs), the palm as a
// box between the wrist and the knuckles. The last phalanx ends with its cap
// on the fingertip end site, and finger joints inside an obstacle (the
// objects, given by their signed distance) are pushed out along its gradient
// until the capsule surface only touches it: the skeleton's fingertips lie on
// the object surface, the rendered fingers must not sink into it.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/skeleton.h"
#include "tools/synth/mesh.h"

namespace closecap::synth {

// Signed distance (metres, negative inside) of a world point to one obstacle.
using WorldSdf = std::function<double(const Vec3& world)>;

struct ActorMeshOptions {
  // Render the torso, neck, head and legs too (full-body actor); otherwise the arms from the shoulder down.
  bool full_body = false;
  // Skin colour (RGB).
  std::array<uint8_t, 3> skin_rgb{214, 160, 128};
  // Segments around each capsule (tessellation).
  int segments = 12;
  Status Check() const;
};

struct ActorMeshReport {
  // Deepest penetration of any hand shape into any obstacle after the push-out, metres (sampled).
  double max_penetration_m = 0.0;
  // Largest push-out applied to a finger joint, metres.
  double max_push_m = 0.0;
  // The shape of the deepest penetration (e.g. "RightHandIndex2-RightHandIndex3", "RightHand palm").
  std::string worst_part;
};

// `world_from_joint`: ForwardKinematics of `skeleton` (one pose per joint).
Mesh BuildActorMesh(const skeleton::Skeleton& skeleton, const std::vector<Rigid3>& world_from_joint,
                    const std::vector<WorldSdf>& obstacles, const ActorMeshOptions& options,
                    ActorMeshReport* report = nullptr);

}  // namespace closecap::synth
