// Builds the ExportScene of one take from the pipeline's plain files:
//   skeleton_ik/skeleton.yaml + joints.csv  -> the joint hierarchy and its keys
//   object_motion/objects.csv               -> each object's world pose per frame
//   poisson_mesh/mesh.ply (per object)      -> the object meshes (object frame)
// The same code serves the export stage and `closecap export` on plain files.
//
// Objects: a mesh is recentred on the bounding-box centre c of its input
// vertices (object frame), and its node's pose is
//   export_from_world * world_from_object * T(c),
// so the node origin is the object's centre (a viewer's pivot); an object
// without a mesh has c = 0.
//
// Keys: one per solved tracker frame at time (frame - first frame) / rate_hz
// (the LIBERTY's configured rate, from session.yaml), or, with a resampling
// rate, one every 1/fps seconds, interpolated (slerp / lerp, as glTF's LINEAR
// and FBX's linear keys interpolate) between the two tracker frames around
// it; the report then carries the resampling error: how far every joint and
// object centre lands from its tracker-rate position when the resampled keys
// are played back at the tracker frames.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/ply/ply.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"
#include "stages/export/export_scene.h"

namespace closecap::exporter {

// One row of skeleton_ik's joints.csv (angles in radians; absent axes are 0).
struct JointsRow {
  uint64_t frame = 0;
  int64_t host_time_ns = 0;
  Rigid3 world_from_root;
  skeleton::JointAngles angles;
};
// joints.csv text -> rows, in file order. `source` names the file in errors;
// a column naming no joint of `sk`, a non-number or a frame that does not
// increase is a DataLoss naming file and line.
Result<std::vector<JointsRow>> ParseJointsCsv(const std::string& text, const skeleton::Skeleton& sk,
                                              const std::string& source);

// One object's poses from object_motion's objects.csv, by increasing frame.
struct ObjectPoses {
  std::vector<uint64_t> frames;
  std::vector<Rigid3> world_from_object;
};
Result<std::map<std::string, ObjectPoses>> ParseObjectsCsv(const std::string& text, const std::string& source);

// Which parts of the actor the skinned proxy mesh covers.
enum class ActorMeshCoverage {
  kHands,     // both hands with their fingers and the forearms (a hands-only rig: the body is not observed)
  kFullBody,  // every bone
};

struct TakeSceneOptions {
  // Key rate: 0 = one key per tracker frame (the LIBERTY rate); > 0 = resample to this many keys per second.
  double fps = 0.0;
  // Object meshes with more triangles than this are decimated (vertex clustering) until they fit:
  // 20,000 triangles is ~0.7 MB of glb per object, small enough for a browser to play a take with a few
  // objects, and well above the Poisson meshes' default of 6,000 (poisson_mesh max_faces), which pass unchanged.
  size_t object_max_triangles = 20000;
  ActorMeshCoverage coverage = ActorMeshCoverage::kFullBody;
  Status Check() const;
};

struct ObjectInput {
  std::string id;
  std::optional<TriangleMesh> mesh;  // in the object frame (the template's); none = an empty animated node
};

struct TakeSceneReport {
  size_t tracker_frames = 0;          // rows of joints.csv
  size_t keys = 0;
  double rate_hz = 0;                 // tracker rate
  double fps = 0;                     // key rate
  // Resampling error (0 at the tracker rate): max and RMS over every joint origin and object centre at every
  // tracker frame, metres, and the largest rotation error, degrees.
  double resample_max_m = 0, resample_rms_m = 0, resample_max_deg = 0;
  size_t actor_vertices = 0, actor_triangles = 0;
  struct Object {
    std::string id;
    size_t input_triangles = 0, triangles = 0, vertices = 0;
    bool has_mesh = false, has_colors = false;
    size_t tracked_frames = 0;        // rows of objects.csv for it
  };
  std::vector<Object> objects;
  std::vector<std::string> warnings;  // e.g. an object without a mesh or without motion
};

// The scene; `name` is "<session>_<take>". Errors name `where`.
Result<ExportScene> BuildTakeScene(const std::string& name, const skeleton::Skeleton& sk,
                                   const std::vector<JointsRow>& joints, double rate_hz,
                                   const std::map<std::string, ObjectPoses>& object_poses,
                                   const std::vector<ObjectInput>& objects, const TakeSceneOptions& options,
                                   const std::string& where, TakeSceneReport* report);

// The proxy skin: one tapered 8-sided tube per bone (parent joint origin to
// child joint origin), rigidly weighted to the parent joint, radius 18 % of the
// bone's length clamped to [6, 60] mm (a finger phalanx of 40 mm gets 7 mm, a
// thigh 60 mm). Modelled at the bind poses `scene_from_joint`.
SceneMesh BuildActorMesh(const std::vector<SceneJoint>& joints, const std::vector<Rigid3>& scene_from_joint,
                         ActorMeshCoverage coverage);

// Vertex-clustering decimation to at most `max_triangles` (grid cells grow by
// 10 % until the result fits); vertex colours averaged per cell. Deterministic.
TriangleMesh DecimateMesh(const TriangleMesh& mesh, size_t max_triangles);

// A mesh as the writers take it: vertices mapped by `to_scene` (normals
// rotated; area-weighted ones when the mesh has none), colours opaque RGBA.
SceneMesh ToSceneMesh(const TriangleMesh& mesh, const Rigid3& to_scene);

// Area-weighted vertex normals (unit; +z for an isolated vertex).
std::vector<Eigen::Vector3d> VertexNormals(const TriangleMesh& mesh);

}  // namespace closecap::exporter
