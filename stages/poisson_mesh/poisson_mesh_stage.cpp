// Stage poisson_mesh (object scope): the fused scan cloud -> the object's
// database mesh (octree Poisson at a depth derived from the cloud's spacing and noise, best component,
// holes closed, decimated, coloured; a mesh that fails the QA fails the node).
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
  // 5: octree Poisson (PCL) instead of CGAL's Delaunay Poisson, resolution and floor-cap lengths derived
  // from the cloud, a floor cap per floor contact instead of one convex hull, QA failures are errors.
  int Version() const override { return 5; }
  Scope GetScope() const override { return Scope::kObject; }
  bool AppliesTo(const StageContext& ctx) const override { return ctx.object && !ctx.object->scan.empty(); }
  std::vector<InputDecl> Inputs() const override { return {{"scan_fusion", "cloud.ply", Relation::kSame}}; }
  std::vector<std::string> Outputs() const override { return {"mesh.ply", "report.json"}; }

  nlohmann::json DefaultOptions() const override {
    PoissonMeshOptions o;
    // The database keeps CGAL's Delaunay Poisson with the local isovalue for the Kinect object scans: on the
    // sample cups (4 mm walls around a cavity whose inner bottom no view sees) the octree method was worse
    // against the truth (s01 cup Chamfer / Hausdorff 0.82 / 6.26 mm -> 1.03 / 8.68 mm at the derived depth,
    // 0.95 / 7.19 mm one level finer; s03 cup 16.3 -> 31.4 / 27.5 mm Hausdorff), the bottles and the box
    // alike. The octree method is the library's and `closecap mesh`'s default (real scans: docs/poisson_mesh.md).
    return {{"method", "delaunay"},
            {"depth", o.depth},
            {"resolution_spacings", o.resolution_spacings},
            {"fit_vertices", o.fit_vertices},
            // Contact and penetration tests and the template alignment downstream want a bounded mesh.
            {"max_faces", 100000},
            {"max_points", o.max_points},
            {"trim", o.trim},
            {"force_normal_estimation", o.force_normal_estimation},
            {"normal_neighbors", o.normal_neighbors},
            {"sm_angle", o.sm_angle},
            {"sm_radius", o.sm_radius},
            {"sm_distance", o.sm_distance},
            // method delaunay only: thin parts (the s01 cup's 5 mm handle) shrink under CGAL's one global
            // isovalue: its underside sat 1-2 mm above the lowest handle points. Local isovalue over 10 average
            // spacings (~20 mm; measured: cup truth -> mesh 5.49 -> 5.32 mm).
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
            {"floor_cap_spacing", o.floor_cap_spacing},
            {"floor_cap_link", o.floor_cap_link},
            {"qa_max_far_fraction", o.qa_max_far_fraction},
            {"qa_distance_leaves", o.qa_distance_leaves},
            {"qa_distance_noise", o.qa_distance_noise}};
  }

  static Result<PoissonMeshOptions> Parse(const nlohmann::json& j, bool* clamp = nullptr) {
    PoissonMeshOptions o;
    try {
      const std::string method = j.at("method");
      if (method == "octree") {
        o.method = PoissonMethod::kOctree;
      } else if (method == "delaunay") {
        o.method = PoissonMethod::kDelaunay;
      } else {
        return InvalidArgument("poisson_mesh options: method must be \"octree\" or \"delaunay\", got \"" + method +
                               "\"");
      }
      o.depth = j.at("depth");
      o.resolution_spacings = j.at("resolution_spacings");
      o.fit_vertices = j.at("fit_vertices");
      o.floor_cap_link = j.at("floor_cap_link");
      o.qa_max_far_fraction = j.at("qa_max_far_fraction");
      o.qa_distance_leaves = j.at("qa_distance_leaves");
      o.qa_distance_noise = j.at("qa_distance_noise");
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
