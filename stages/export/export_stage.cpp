// Stage export (take scope, after skeleton_ik and object_motion): the take as
// the files a database user downloads (docs/export.md):
//   take.glb    glTF 2.0 binary: skeleton + IK animation, skinned proxy actor
//               mesh, every object's Poisson mesh animated by object_motion
//   take.fbx    binary FBX 7.4, the same content (fbx_writer.h)
//   motion.bvh  skeleton_ik's BVH, verbatim
//   report.json keys, rate, resampling error, mesh budgets, file sizes, warnings
// A take whose IK failed has no skeleton_ik output: the engine skips this node
// and names the failed upstream node. An object without a mesh (no
// poisson_mesh node for it) is exported as an empty animated node, with a run
// warning.
#include "pipeline/fs.h"
#include "pipeline/log.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "stages/export/take_export.h"

namespace closecap::exporter {
namespace {

TakeExportOptions FromJson(const nlohmann::json& o) {
  TakeExportOptions t;
  t.scene.fps = o.at("fps").get<double>();
  t.scene.object_max_triangles = o.at("object_max_triangles").get<size_t>();
  t.write_fbx = o.at("fbx").get<bool>();
  return t;
}

class ExportStage : public Stage {
 public:
  std::string Name() const override { return "export"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kTake; }
  bool AppliesTo(const StageContext& ctx) const override {
    return !ctx.session->skeleton.empty() && !ctx.session->marker_set.empty();
  }
  std::vector<InputDecl> Inputs() const override {
    return {{"skeleton_ik", "skeleton.yaml", Relation::kSame, false},
            {"skeleton_ik", "joints.csv", Relation::kSame, false},
            {"skeleton_ik", "motion.bvh", Relation::kSame, false},
            {"object_motion", "objects.csv", Relation::kSame, /*optional=*/true},
            {"poisson_mesh", "mesh.ply", Relation::kObjectsOfTake, /*optional=*/true}};
  }
  Result<std::vector<std::string>> RawInputs(const StageContext&) const override {
    return std::vector<std::string>{"session.yaml"};  // the LIBERTY's configured rate
  }
  std::vector<std::string> Outputs() const override { return {"take.glb", "take.fbx", "motion.bvh", "report.json"}; }
  nlohmann::json DefaultOptions() const override {
    TakeExportOptions d;
    return {// Keys per second: 0 = one key per tracker frame (240 Hz); > 0 resamples (report.json gives the error).
            {"fps", d.scene.fps},
            // Triangle budget per object mesh; larger meshes are decimated (vertex clustering).
            {"object_max_triangles", d.scene.object_max_triangles},
            // Write take.fbx; false leaves take.fbx empty (the output is declared, so the file exists).
            {"fbx", d.write_fbx}};
  }
  Status CheckOptions(const nlohmann::json& o) const override { return FromJson(o).Check(); }

  Status Run(const StageContext& ctx) const override {
    const std::string where = "session " + ctx.scope.session + ", take " + ctx.scope.take;
    TakeExportOptions opt = FromJson(ctx.options);
    TakeExportInputs in;
    in.session = ctx.scope.session;
    in.take = ctx.scope.take;
    CLOSECAP_ASSIGN_OR_RETURN(const InputFile* sk, ctx.Input("skeleton_ik/skeleton.yaml"));
    CLOSECAP_ASSIGN_OR_RETURN(const InputFile* joints, ctx.Input("skeleton_ik/joints.csv"));
    CLOSECAP_ASSIGN_OR_RETURN(const InputFile* bvh, ctx.Input("skeleton_ik/motion.bvh"));
    in.skeleton = sk->path;
    in.joints = joints->path;
    in.bvh = bvh->path;
    if (auto o = ctx.Inputs("object_motion/objects.csv"); !o.empty()) in.objects = o[0]->path;
    in.object_ids = ctx.take->objects;
    for (const InputFile* m : ctx.Inputs("poisson_mesh/mesh.ply")) in.meshes[m->from.object] = m->path;
    in.marker_set = ctx.session->marker_set;
    CLOSECAP_ASSIGN_OR_RETURN(const InputFile* yaml, ctx.Input("raw:session.yaml"));
    CLOSECAP_ASSIGN_OR_RETURN(session::Session s, session::ReadSessionYaml(yaml->path));
    if (!s.liberty) return DataLoss(where + ": " + yaml->path.string() + " has no LIBERTY device (no tracker rate)");
    in.rate_hz = s.liberty->rate_hz;
    if (ctx.Cancelled()) return Interrupted("export interrupted");
    const bool fbx = opt.write_fbx;
    CLOSECAP_ASSIGN_OR_RETURN(TakeExportResult r, ExportTake(in, opt, ctx.output_dir));
    if (!fbx)
      CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "take.fbx", std::string()));
    for (const auto& w : r.warnings) ctx.Warn("export " + where + ": " + w);
    spdlog::info("export {}: {} keys at {} fps, glb {} bytes, fbx {} bytes", where, r.report["keys"].get<size_t>(),
                 r.report["fps"].get<double>(), r.report["files"]["take.glb"].get<size_t>(),
                 r.report["files"]["take.fbx"].get<size_t>());
    return Status::Ok();
  }
};

CLOSECAP_REGISTER_STAGE(ExportStage);

}  // namespace
}  // namespace closecap::exporter
