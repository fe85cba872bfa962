// `closecap mesh POINTS.ply -o MESH.ply [--faces N] [--no-trim] [--depth D] [--delaunay] [--report R.json]`
//
// Meshes a point cloud with PoissonMesh. Normals are estimated (jet fit) and
// oriented (minimum spanning tree) when the PLY has none. The command trims
// surface far from the points by default (an open mesh, as a viewer wants it);
// --no-trim keeps the watertight Poisson surface (what the database stores).
// A mesh that fails PoissonMesh's QA (collapsed, far from the points, not closed
// under --no-trim) is not written: exit 1 with the input file and the cause.
#include <iostream>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "pipeline/log.h"
#include "stages/poisson_mesh/poisson_mesh.h"

namespace closecap {
namespace {

struct MeshArgs {
  std::string input, output, report;
  size_t faces = PoissonMeshOptions().max_faces;
  size_t max_points = PoissonMeshOptions().max_points;
  int depth = 0;
  double qa_distance_leaves = PoissonMeshOptions().qa_distance_leaves;
  bool no_trim = false;
  bool force_normals = false;
  bool delaunay = false;
};

void RunMesh(const MeshArgs& a) {
  auto fail = [](const Status& st) {
    std::cerr << "closecap mesh: " << st.ToString() << "\n";
    ExitWith(1);
  };
  auto cloud = ReadPlyPointCloud(a.input);
  if (!cloud.ok()) fail(cloud.status());
  PoissonMeshOptions options;
  options.max_faces = a.faces;
  options.max_points = a.max_points;
  options.trim = !a.no_trim;
  options.force_normal_estimation = a.force_normals;
  options.depth = a.depth;
  options.qa_distance_leaves = a.qa_distance_leaves;
  if (a.delaunay) options.method = PoissonMethod::kDelaunay;
  PoissonMeshReport report;
  auto mesh = PoissonMesh(*cloud, options, &report);
  if (!a.report.empty()) {  // also when the QA failed: it says why
    Status st = WriteFileAtomic(a.report, report.ToJson() + "\n");
    if (!st.ok()) fail(st);
  }
  if (!mesh.ok()) fail(mesh.status().WithContext(a.input));
  Status st = WritePlyMesh(a.output, *mesh, {{"closecap mesh (" + report.method + " Poisson)"}});
  if (!st.ok()) fail(st);
  std::cerr << "closecap mesh: " << report.input_points << " points -> " << report.vertices << " vertices, "
            << report.faces << " faces, " << (report.watertight ? "watertight" : "open") << ", "
            << report.time_total << " s -> " << a.output << "\n";
}

void AddMeshCommand(CLI::App& app) {
  auto args = std::make_shared<MeshArgs>();
  CLI::App* cmd = app.add_subcommand("mesh", "Poisson surface reconstruction of a point cloud (PLY) into a mesh (PLY)");
  cmd->add_option("points", args->input, "input point cloud (PLY; normals optional)")->required();
  cmd->add_option("-o,--output", args->output, "output mesh (binary PLY)")->required();
  cmd->add_option("--faces", args->faces, "face budget (0 = no decimation)")->capture_default_str();
  cmd->add_option("--max-points", args->max_points, "downsample larger inputs to about this many points (0 = never; --delaunay: 40000)")
      ->capture_default_str();
  cmd->add_option("--depth", args->depth, "octree depth (0 = derived from the point spacing and noise)")
      ->capture_default_str();
  cmd->add_option("--qa-distance-leaves", args->qa_distance_leaves,
                  "QA: at most 5 % of the points may lie farther than this many leaves from the mesh")
      ->capture_default_str();
  cmd->add_flag("--delaunay", args->delaunay, "CGAL's Delaunay-refinement Poisson instead of the octree one");
  cmd->add_flag("--no-trim", args->no_trim, "keep the watertight surface (no trimming far from the points)");
  cmd->add_flag("--estimate-normals", args->force_normals, "recompute normals even if the input has them");
  cmd->add_option("--report", args->report, "write the QA report (JSON) here");
  cmd->callback([args]() { RunMesh(*args); });
}

}  // namespace
}  // namespace closecap

// The registration macro needs the adder at namespace scope.
void AddMeshCommand(CLI::App& app) { closecap::AddMeshCommand(app); }
CLOSECAP_REGISTER_COMMAND(AddMeshCommand);
