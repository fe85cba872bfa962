// Stage poisson_mesh (object scope): the fused scan cloud -> the object's
// database mesh (CGAL Poisson, best component, decimated, coloured).
//
// trim is off by default so the mesh stays watertight (contact and
// penetration tests downstream need a closed surface). PoissonMesh is
// deterministic without a seed (it reseeds CGAL's generator itself and
// serialises calls behind a process-wide mutex, deterministic_arena.h), so
// parallel nodes of this stage simply wait for each other inside it.
#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "pipeline/stage.h"
#include "stages/poisson_mesh/poisson_mesh.h"

namespace closecap {
namespace {

class PoissonMeshStage : public Stage {
 public:
  std::string Name() const override { return "poisson_mesh"; }
  int Version() const override { return 1; }
  Scope GetScope() const override { return Scope::kObject; }
  bool AppliesTo(const StageContext& ctx) const override { return ctx.object && !ctx.object->scan.empty(); }
  std::vector<InputDecl> Inputs() const override { return {{"scan_fusion", "cloud.ply", Relation::kSame}}; }
  std::vector<std::string> Outputs() const override { return {"mesh.ply", "report.json"}; }

  nlohmann::json DefaultOptions() const override {
    PoissonMeshOptions o;
    return {{"max_faces", o.max_faces},
            {"max_points", o.max_points},
            {"trim", o.trim},
            {"force_normal_estimation", o.force_normal_estimation},
            {"normal_neighbors", o.normal_neighbors},
            {"sm_angle", o.sm_angle},
            {"sm_radius", o.sm_radius},
            {"sm_distance", o.sm_distance},
            {"near_data_distance", o.near_data_distance},
            {"transfer_colors", o.transfer_colors}};
  }

  static Result<PoissonMeshOptions> Parse(const nlohmann::json& j) {
    PoissonMeshOptions o;
    try {
      o.max_faces = j.at("max_faces");
      o.max_points = j.at("max_points");
      o.trim = j.at("trim");
      o.force_normal_estimation = j.at("force_normal_estimation");
      o.normal_neighbors = j.at("normal_neighbors");
      o.sm_angle = j.at("sm_angle");
      o.sm_radius = j.at("sm_radius");
      o.sm_distance = j.at("sm_distance");
      o.near_data_distance = j.at("near_data_distance");
      o.transfer_colors = j.at("transfer_colors");
    } catch (const std::exception& e) {
      return InvalidArgument(std::string("poisson_mesh options: ") + e.what());
    }
    CLOSECAP_RETURN_IF_ERROR(o.Check());
    return o;
  }
  Status CheckOptions(const nlohmann::json& o) const override { return Parse(o).status(); }

  Status Run(const StageContext& ctx) const override {
    const std::string where = "session " + ctx.session->id + ", object " + ctx.object->id + ", poisson_mesh";
    CLOSECAP_ASSIGN_OR_RETURN(PoissonMeshOptions opt, Parse(ctx.options));
    CLOSECAP_ASSIGN_OR_RETURN(const InputFile* in, ctx.Input("scan_fusion/cloud.ply"));
    auto cloud = ReadPlyPointCloud(in->path);
    if (!cloud.ok()) return cloud.status().WithContext(where);
    if (ctx.Cancelled()) return Interrupted("cancelled");
    PoissonMeshReport report;
    auto mesh = PoissonMesh(*cloud, opt, &report);
    if (!mesh.ok()) return mesh.status().WithContext(where + ", " + in->path.string());
    CLOSECAP_RETURN_IF_ERROR(
        WritePlyMesh(ctx.output_dir / "mesh.ply", *mesh, {{"closecap poisson_mesh " + ctx.scope.Id()}}));
    nlohmann::ordered_json rep = nlohmann::ordered_json::parse(report.ToJson());
    rep.erase("seconds");  // timings would make the bytes differ between runs
    rep["trimmed"] = opt.trim;
    return WriteFileAtomic(ctx.output_dir / "report.json", rep.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(PoissonMeshStage);

}  // namespace
}  // namespace closecap
