// `closecap mesh POINTS.ply -o MESH.ply [--faces N] [--no-trim] [--report R.json]`
//
// Meshes a point cloud with PoissonMesh. Normals are estimated (jet fit) and
// oriented (minimum spanning tree) when the PLY has none. The command trims
// surface far from the points by default (an open mesh, as a viewer wants it);
// --no-trim keeps the watertight Poisson surface (what the database stores).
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
  bool no_trim = false;
  bool force_normals = false;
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
  PoissonMeshReport report;
  auto mesh = PoissonMesh(*cloud, options, &report);
  if (!mesh.ok()) fail(mesh.status().WithContext(a.input));
  Status st = WritePlyMesh(a.output, *mesh, {{"closecap mesh (CGAL Poisson)"}});
  if (!st.ok()) fail(st);
  if (!a.report.empty()) {
    st = WriteFileAtomic(a.report, report.ToJson() + "\n");
    if (!st.ok()) fail(st);
  }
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
  cmd->add_option("--max-points", args->max_points, "downsample larger inputs to about this many points (0 = never)")
      ->capture_default_str();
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
