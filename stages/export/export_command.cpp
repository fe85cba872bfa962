// `closecap export --skeleton S.yaml --joints J.csv -o DIR [--objects O.csv]
//  [--object ID[=MESH.ply]]... [--marker-set M.yaml] [--rate HZ] [--fps F] [--bvh B.bvh] [--no-fbx]`
//
// The export stage on plain files: skeleton_ik's skeleton.yaml and joints.csv,
// object_motion's objects.csv and the objects' meshes -> DIR/take.glb,
// take.fbx, motion.bvh and report.json.
#include <cstdio>

#include "pipeline/cli.h"
#include "stages/export/take_export.h"

namespace closecap {
namespace {

struct ExportArgs {
  std::string skeleton, joints, objects, marker_set, bvh, output, name = "export";
  std::vector<std::string> object_specs;
  double rate = 240.0, fps = 0.0;
  size_t max_triangles = exporter::TakeSceneOptions().object_max_triangles;
  bool no_fbx = false;
};

[[noreturn]] void Fail(const Status& st) {
  std::fprintf(stderr, "closecap export: error: %s\n", st.ToString().c_str());
  ExitWith(st.code() == StatusCode::kInvalidArgument ? 2 : 1);
}

void RunExport(const ExportArgs& a) {
  exporter::TakeExportInputs in;
  in.session = a.name;
  in.take = "take";
  in.skeleton = a.skeleton;
  in.joints = a.joints;
  in.objects = a.objects;
  in.marker_set = a.marker_set;
  in.bvh = a.bvh;
  in.rate_hz = a.rate;
  for (const auto& spec : a.object_specs) {
    const size_t eq = spec.find('=');
    const std::string id = spec.substr(0, eq);
    if (id.empty()) Fail(InvalidArgument("--object '" + spec + "': expected ID or ID=MESH.ply"));
    in.object_ids.push_back(id);
    if (eq != std::string::npos) in.meshes[id] = spec.substr(eq + 1);
  }
  exporter::TakeExportOptions opt;
  opt.scene.fps = a.fps;
  opt.scene.object_max_triangles = a.max_triangles;
  opt.write_fbx = !a.no_fbx;
  if (!(a.rate > 0)) Fail(InvalidArgument("--rate must be > 0"));
  if (Status st = opt.Check(); !st.ok()) Fail(st);
  std::error_code ec;
  std::filesystem::create_directories(a.output, ec);
  if (ec) Fail(IoError(a.output + ": cannot create the folder: " + ec.message()));
  auto r = exporter::ExportTake(in, opt, a.output);
  if (!r.ok()) Fail(r.status());
  for (const auto& w : r->warnings) std::fprintf(stderr, "closecap export: warning: %s\n", w.c_str());
  std::fprintf(stderr, "closecap export: %zu keys at %g fps -> %s (glb %zu bytes, fbx %zu bytes)\n",
               r->report["keys"].get<size_t>(), r->report["fps"].get<double>(), a.output.c_str(),
               r->report["files"]["take.glb"].get<size_t>(), r->report["files"]["take.fbx"].get<size_t>());
}

void AddExportCommand(CLI::App& app) {
  auto a = std::make_shared<ExportArgs>();
  CLI::App* c = app.add_subcommand("export", "write a take as take.glb, take.fbx and motion.bvh from plain files");
  c->add_option("--skeleton", a->skeleton, "skeleton YAML (skeleton_ik/skeleton.yaml)")->required()->check(CLI::ExistingFile);
  c->add_option("--joints", a->joints, "joints.csv of skeleton_ik")->required()->check(CLI::ExistingFile);
  c->add_option("--objects", a->objects, "objects.csv of object_motion")->check(CLI::ExistingFile);
  c->add_option("--object", a->object_specs, "an object of the take: ID or ID=MESH.ply (repeatable)");
  c->add_option("--marker-set", a->marker_set, "marker set YAML: a hands-only rig gets a hands-only proxy mesh")
      ->check(CLI::ExistingFile);
  c->add_option("--bvh", a->bvh, "copy this motion.bvh instead of writing one")->check(CLI::ExistingFile);
  c->add_option("--rate", a->rate, "tracker rate, Hz (the LIBERTY's R4 = 240)");
  c->add_option("--fps", a->fps, "resample the keys to this rate (0 = one key per tracker frame)");
  c->add_option("--max-triangles", a->max_triangles, "triangle budget per object mesh");
  c->add_option("--name", a->name, "scene name prefix");
  c->add_flag("--no-fbx", a->no_fbx, "do not write take.fbx");
  c->add_option("-o,--output", a->output, "output folder")->required();
  c->callback([a] { RunExport(*a); });
}

}  // namespace
}  // namespace closecap

// The registration macro needs the adder at namespace scope.
void AddExportCommand(CLI::App& app) { closecap::AddExportCommand(app); }
CLOSECAP_REGISTER_COMMAND(AddExportCommand);
