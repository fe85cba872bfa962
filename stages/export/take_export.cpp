#include "stages/export/take_export.h"

#include <cmath>

#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "pipeline/skeleton/bvh.h"
#include "pipeline/skeleton/marker_set.h"
#include "stages/export/fbx_writer.h"
#include "stages/export/gltf_writer.h"

namespace closecap::exporter {
namespace {

nlohmann::json Round(double v, double scale) { return std::round(v * scale) / scale; }

}  // namespace

Status TakeExportOptions::Check() const { return scene.Check(); }

Result<ActorMeshCoverage> CoverageOfMarkerSet(const std::filesystem::path& marker_set, const skeleton::Skeleton& sk) {
  if (marker_set.empty()) return ActorMeshCoverage::kFullBody;
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet(marker_set.string()));
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk, &ms));
  for (const auto& s : ms.sensors) {
    bool in_arm = false;
    for (int j = s.joint; j >= 0; j = sk.joints[static_cast<size_t>(j)].parent)
      if (sk.joints[static_cast<size_t>(j)].name.find("Shoulder") != std::string::npos) in_arm = true;
    if (!in_arm) return ActorMeshCoverage::kFullBody;
  }
  return ActorMeshCoverage::kHands;
}

Result<std::string> ObjectMeshGlb(const TriangleMesh& input, const std::string& name, size_t max_triangles) {
  return EncodeStaticMeshGlb(ToSceneMesh(DecimateMesh(input, max_triangles), ExportFromWorld()), name);
}

Result<TakeExportResult> ExportTake(const TakeExportInputs& in, const TakeExportOptions& options,
                                    const std::filesystem::path& out) {
  const std::string where = "session " + in.session + ", take " + in.take;
  CLOSECAP_RETURN_IF_ERROR(options.Check().WithContext(where));

  // Read.
  CLOSECAP_ASSIGN_OR_RETURN(std::string skeleton_text, ReadFile(in.skeleton));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::ParseSkeleton(skeleton_text, in.skeleton.string()));
  CLOSECAP_ASSIGN_OR_RETURN(std::string joints_text, ReadFile(in.joints));
  auto rows = ParseJointsCsv(joints_text, sk, in.joints.string());
  if (!rows.ok()) return rows.status().WithContext(where);
  std::map<std::string, ObjectPoses> poses;
  if (!in.objects.empty()) {
    CLOSECAP_ASSIGN_OR_RETURN(std::string objects_text, ReadFile(in.objects));
    auto p = ParseObjectsCsv(objects_text, in.objects.string());
    if (!p.ok()) return p.status().WithContext(where);
    poses = std::move(*p);
  }
  std::vector<ObjectInput> objects;
  for (const auto& id : in.object_ids) {
    ObjectInput o;
    o.id = id;
    const auto it = in.meshes.find(id);
    if (it != in.meshes.end()) {
      auto m = ReadPlyMesh(it->second);
      if (!m.ok()) return m.status().WithContext(where + ", object " + id);
      o.mesh = std::move(*m);
    }
    objects.push_back(std::move(o));
  }
  TakeExportOptions opt = options;
  auto coverage = CoverageOfMarkerSet(in.marker_set, sk);
  if (!coverage.ok()) return coverage.status().WithContext(where);
  opt.scene.coverage = *coverage;

  // Build the scene once; both writers read it.
  TakeSceneReport rep;
  CLOSECAP_ASSIGN_OR_RETURN(ExportScene scene, BuildTakeScene(in.session + "_" + in.take, sk, *rows, in.rate_hz,
                                                              poses, objects, opt.scene, where, &rep));

  // Write.
  CLOSECAP_ASSIGN_OR_RETURN(std::string glb, EncodeGlb(scene));
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(out / "take.glb", glb));
  size_t fbx_bytes = 0;
  if (opt.write_fbx) {
    CLOSECAP_ASSIGN_OR_RETURN(std::string fbx, EncodeFbx(scene, FbxOptions{}));
    fbx_bytes = fbx.size();
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(out / "take.fbx", fbx));
  }
  std::string bvh;
  if (!in.bvh.empty()) {
    CLOSECAP_ASSIGN_OR_RETURN(bvh, ReadFile(in.bvh));
  } else {
    std::vector<skeleton::MotionFrame> motion(rows->size());
    for (size_t i = 0; i < rows->size(); ++i) {
      motion[i].time_s = static_cast<double>((*rows)[i].frame - rows->front().frame) / in.rate_hz;
      motion[i].world_from_root = (*rows)[i].world_from_root;
      motion[i].angles = (*rows)[i].angles;
    }
    skeleton::BvhOptions bo;
    bo.bvh_from_world = ExportFromWorld();  // z-up -> y-up, as skeleton_ik writes it
    CLOSECAP_ASSIGN_OR_RETURN(bvh, skeleton::FormatBvh(sk, motion, in.rate_hz, bo));
  }
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(out / "motion.bvh", bvh));

  TakeExportResult result;
  result.warnings = rep.warnings;
  nlohmann::json objects_json = nlohmann::json::object();
  for (const auto& o : rep.objects)
    objects_json[o.id] = {{"has_mesh", o.has_mesh},          {"vertex_colors", o.has_colors},
                          {"input_triangles", o.input_triangles}, {"triangles", o.triangles},
                          {"vertices", o.vertices},          {"tracked_frames", o.tracked_frames}};
  // No timings in the report: its bytes must not depend on the machine (the stage logs them).
  result.report = {
      {"session", in.session},
      {"take", in.take},
      {"scene", scene.name},
      {"tracker_frames", rep.tracker_frames},
      {"tracker_rate_hz", rep.rate_hz},
      {"keys", rep.keys},
      {"fps", rep.fps},
      {"resampled", opt.scene.fps > 0},
      {"resample_error", {{"max_mm", Round(rep.resample_max_m * 1e3, 1e4)},
                          {"rms_mm", Round(rep.resample_rms_m * 1e3, 1e4)},
                          {"max_deg", Round(rep.resample_max_deg, 1e4)}}},
      {"joints", scene.joints.size()},
      {"actor_mesh", {{"coverage", opt.scene.coverage == ActorMeshCoverage::kHands ? "hands" : "full_body"},
                      {"vertices", rep.actor_vertices},
                      {"triangles", rep.actor_triangles}}},
      {"object_max_triangles", opt.scene.object_max_triangles},
      {"objects", objects_json},
      {"files", {{"take.glb", glb.size()}, {"take.fbx", fbx_bytes}, {"motion.bvh", bvh.size()}}},
      {"conventions", {{"glb", "y-up, metres (glTF)"},
                       {"fbx", "y-up, centimetres, UnitScaleFactor 1"},
                       {"bvh", "y-up, metres"}}},
      {"warnings", rep.warnings}};
  CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(out / "report.json", result.report.dump(2) + "\n"));
  return result;
}

}  // namespace closecap::exporter
