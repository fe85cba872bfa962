// take.glb: an ExportScene as glTF 2.0 binary, written with tinygltf.
//
// Layout of the file (docs/export.md):
// - nodes 0 .. J-1 are the joints, in ExportScene order, parented as the
//   skeleton (node j = joint j, its rest pose as TRS); node J is the skinned
//   actor mesh (a root node with no transform, as the spec asks of skinned
//   meshes); then one node per object (its mesh, or no mesh when it had none).
// - one skin over every joint, inverse bind matrices from the bind pose.
// - one animation named after the take: a rotation channel per non-end-site
//   joint, a translation channel for the root joint, translation and rotation
//   for each object; LINEAR samplers sharing one key-time accessor.
// - every accessor carries min/max (computed from the stored float values,
//   so the Khronos validator finds them exact).
#pragma once

#include <string>

#include "pipeline/fs.h"
#include "pipeline/status.h"
#include "stages/export/export_scene.h"

namespace closecap::exporter {

struct GltfOptions {
  std::string generator = "closecap";  // asset.generator
  Status Check() const;
};

// The bytes of take.glb (deterministic: equal scenes give equal bytes).
Result<std::string> EncodeGlb(const ExportScene& scene, const GltfOptions& options = {});
// A single static mesh (no skin, no animation) as a glb: the per-object
// downloads of a release (objects/<session>/<object>/mesh.glb).
Result<std::string> EncodeStaticMeshGlb(const SceneMesh& mesh, const std::string& name,
                                        const GltfOptions& options = {});
// EncodeGlb, written atomically.
Status WriteGlb(const fs::path& path, const ExportScene& scene, const GltfOptions& options = {});

}  // namespace closecap::exporter
