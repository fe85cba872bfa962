// One take's export, shared by the export stage and `closecap export`:
// reads the plain files, builds the ExportScene (take_scene.h) and writes
// take.glb, take.fbx, motion.bvh and report.json into a folder.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/status.h"
#include "stages/export/take_scene.h"

namespace closecap::exporter {

struct TakeExportInputs {
  std::string session, take;                     // names the take in errors and the scene name
  std::filesystem::path skeleton;                // skeleton_ik/skeleton.yaml
  std::filesystem::path joints;                  // skeleton_ik/joints.csv
  std::filesystem::path bvh;                     // skeleton_ik/motion.bvh, copied verbatim; empty: written anew
  std::filesystem::path objects;                 // object_motion/objects.csv; empty: no objects
  std::vector<std::string> object_ids;           // the take's objects (config order)
  std::map<std::string, std::filesystem::path> meshes;  // object id -> mesh.ply (absent: no mesh)
  std::filesystem::path marker_set;              // decides the proxy mesh's coverage; empty: full body
  double rate_hz = 240.0;                        // the LIBERTY's configured rate (session.yaml)
};

struct TakeExportOptions {
  TakeSceneOptions scene;
  bool write_fbx = true;     // take.fbx beside take.glb
  Status Check() const;
};

// Every file written, and the report (also written as report.json).
struct TakeExportResult {
  nlohmann::json report;
  std::vector<std::string> warnings;  // for the run's warning list
};

Result<TakeExportResult> ExportTake(const TakeExportInputs& in, const TakeExportOptions& options,
                                    const std::filesystem::path& output_dir);

// An object's Poisson mesh (object frame, z-up world units) as a static glb:
// export_from_world applied (y-up, as in take.glb), not recentred, vertex
// colours kept, decimated to `max_triangles` like the takes' meshes.
Result<std::string> ObjectMeshGlb(const TriangleMesh& mesh, const std::string& name,
                                  size_t max_triangles = TakeSceneOptions().object_max_triangles);

// Hands-only rig (every sensor of the marker set below a shoulder): the
// proxy mesh covers the hands; otherwise the whole body.
Result<ActorMeshCoverage> CoverageOfMarkerSet(const std::filesystem::path& marker_set,
                                              const skeleton::Skeleton& sk);

}  // namespace closecap::exporter
