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
  int Version() const override { return 4; }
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
            // Thin parts (the s01 cup's 5 mm handle) shrink under CGAL's one global isovalue: its underside sat
            // 1-2 mm above the lowest handle points. Local isovalue over 10 average spacings (~20 mm; measured:
            // cup truth -> mesh 5.49 -> 5.32 mm, the other objects within their targets).
            {"local_iso_radius", 10.0},
            {"near_data_distance", o.near_data_distance},
            {"transfer_colors", o.transfer_colors},
            // The object rests on the floor (world z = 0) during its scan, but its bottom is never seen and
            // Poisson closes it with a bulge below the floor (measured 13 mm on the s01 bottle): move
            // vertices below z = 0 up onto it. Topology is unchanged, so the mesh stays watertight.
            {"clamp_to_floor", true},
            // ... and give Poisson the bottom it cannot see: points on the floor under the object's base
            // (PoissonMeshOptions::floor_cap; the floor is world z = 0 here too).
            {"floor_cap", true},
            {"floor_cap_band", o.floor_cap_band},
            {"floor_cap_min_width", o.floor_cap_min_width},
            {"floor_cap_spacing", o.floor_cap_spacing}};
  }

  static Result<PoissonMeshOptions> Parse(const nlohmann::json& j, bool* clamp = nullptr) {
    PoissonMeshOptions o;
    try {
      bool c = j.at("clamp_to_floor");
      if (clamp) *clamp = c;
      o.max_faces = j.at("max_faces");
      o.max_points = j.at("max_points");
      o.trim = j.at("trim");
      o.force_normal_estimation = j.at("force_normal_estimation");
      o.normal_neighbors = j.at("normal_neighbors");
      o.sm_angle = j.at("sm_angle");
      o.sm_radius = j.at("sm_radius");
      o.sm_distance = j.at("sm_distance");
      o.local_iso_radius = j.at("local_iso_radius");
      o.near_data_distance = j.at("near_data_distance");
      o.transfer_colors = j.at("transfer_colors");
      o.floor_cap = j.at("floor_cap");
      o.floor_cap_band = j.at("floor_cap_band");
      o.floor_cap_min_width = j.at("floor_cap_min_width");
      o.floor_cap_spacing = j.at("floor_cap_spacing");
    } catch (const std::exception& e) {
      return InvalidArgument(std::string("poisson_mesh options: ") + e.what());
    }
    CLOSECAP_RETURN_IF_ERROR(o.Check());
    return o;
  }
  Status CheckOptions(const nlohmann::json& o) const override { return Parse(o).status(); }

  Status Run(const StageContext& ctx) const override {
    const std::string where = "session " + ctx.session->id + ", object " + ctx.object->id + ", poisson_mesh";
    bool clamp = true;
    CLOSECAP_ASSIGN_OR_RETURN(PoissonMeshOptions opt, Parse(ctx.options, &clamp));
    CLOSECAP_ASSIGN_OR_RETURN(const InputFile* in, ctx.Input("scan_fusion/cloud.ply"));
    auto cloud = ReadPlyPointCloud(in->path);
    if (!cloud.ok()) return cloud.status().WithContext(where);
    if (ctx.Cancelled()) return Interrupted("cancelled");
    PoissonMeshReport report;
    auto mesh = PoissonMesh(*cloud, opt, &report);
    if (!mesh.ok()) return mesh.status().WithContext(where + ", " + in->path.string());
    size_t clamped = 0;
    if (clamp) {
      for (auto& v : mesh->vertices)
        if (v.z() < 0.0) {
          v.z() = 0.0;
          ++clamped;
        }
      // Faces lying on the floor now: their vertex normals point down.
      if (clamped && mesh->normals.size() == mesh->vertices.size())
        for (size_t i = 0; i < mesh->vertices.size(); ++i)
          if (mesh->vertices[i].z() == 0.0) mesh->normals[i] = Eigen::Vector3d(0, 0, -1);
    }
    CLOSECAP_RETURN_IF_ERROR(
        WritePlyMesh(ctx.output_dir / "mesh.ply", *mesh, {{"closecap poisson_mesh " + ctx.scope.Id()}}));
    nlohmann::ordered_json rep = nlohmann::ordered_json::parse(report.ToJson());
    rep.erase("seconds");  // timings would make the bytes differ between runs
    rep["trimmed"] = opt.trim;
    rep["clamped_to_floor_vertices"] = clamped;
    return WriteFileAtomic(ctx.output_dir / "report.json", rep.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(PoissonMeshStage);

}  // namespace
}  // namespace closecap
