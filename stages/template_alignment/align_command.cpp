// `closecap align TEMPLATE SCENE -o pose.txt [--init pose.txt] [--manual pose.txt] [--method ...]`
#include <cstdio>
#include <memory>
#include <vector>

#include "pipeline/cli.h"
#include "stages/template_alignment/template_alignment.h"

namespace closecap {

namespace {

struct AlignArgs {
  std::string template_path, scene_path, output, init, manual, method = "auto";
  uint32_t seed = 1;
  double voxel = 0.005;
  std::vector<double> template_viewpoint, scene_viewpoint;  // empty: from the file
};

[[noreturn]] void Fail(const Status& st) {
  std::fprintf(stderr, "closecap align: error: %s\n", st.ToString().c_str());
  ExitWith(st.code() == StatusCode::kInvalidArgument ? 2 : 1);
}

void RunAlign(const AlignArgs& a) {
  TemplateAlignmentOptions opt;
  Result<AlignmentMethod> method = ParseAlignmentMethod(a.method);
  if (!method.ok()) Fail(method.status());
  opt.method = *method;
  opt.seed = a.seed;
  // Every other distance scales with the voxel, as in the defaults (5 mm).
  opt = ScaledToVoxel(opt, a.voxel);
  if (Status st = opt.Check(); !st.ok()) Fail(st);

  AlignmentPriors priors;
  if (!a.init.empty()) {
    Result<Mat4> m = ReadPoseFile(a.init);
    if (!m.ok()) Fail(m.status().WithContext("--init"));
    priors.prior_scene_from_template = *m;
  }
  if (!a.manual.empty()) {
    Result<Mat4> m = ReadPoseFile(a.manual);
    if (!m.ok()) Fail(m.status().WithContext("--manual"));
    priors.manual_scene_from_template = *m;
  }
  Result<PointCloudData> tmpl = ReadPointCloud(a.template_path);
  if (!tmpl.ok()) Fail(tmpl.status().WithContext("template"));
  Result<PointCloudData> scene = ReadPointCloud(a.scene_path);
  if (!scene.ok()) Fail(scene.status().WithContext("scene"));

  if (a.template_viewpoint.size() == 3) tmpl->viewpoint = Vec3(a.template_viewpoint.data());
  if (a.scene_viewpoint.size() == 3) {
    scene->viewpoint = Vec3(a.scene_viewpoint.data());
    scene->viewpoint_known = true;
  }
  Result<AlignmentResult> r = AlignTemplate(*tmpl, *scene, priors, opt);
  if (!r.ok()) Fail(r.status());
  for (const std::string& line : r->attempts) std::fprintf(stderr, "  %s\n", line.c_str());
  if (Status st = WritePoseFile(a.output, *r); !st.ok()) Fail(st);
  if (!r->confident) {
    std::fprintf(stderr,
                 "closecap align: no confident pose (best: %s, fitness %.3f, rmse %.2f mm); "
                 "wrote it to %s with 'confident 0'\n",
                 AlignmentSourceName(r->source), r->fitness, r->inlier_rmse * 1000.0, a.output.c_str());
    ExitWith(3);
  }
  std::fprintf(stderr, "closecap align: %s, fitness %.3f, rmse %.2f mm -> %s\n",
               AlignmentSourceName(r->source), r->fitness, r->inlier_rmse * 1000.0, a.output.c_str());
}

}  // namespace

void AddAlignCommand(CLI::App& app) {
  auto args = std::make_shared<AlignArgs>();
  CLI::App* cmd = app.add_subcommand(
      "align",
      "Find the pose of an object template in a scene point cloud (PLY or PCD, metres). Writes "
      "scene_from_template (4x4, row-major) then 'fitness <value>'. Exit 3 when no confident pose.");
  cmd->add_option("template", args->template_path, "template cloud (.ply or .pcd)")->required();
  cmd->add_option("scene", args->scene_path, "scene cloud (.ply or .pcd)")->required();
  cmd->add_option("-o,--output", args->output, "pose file to write")->required();
  cmd->add_option("--init", args->init, "prior pose file (scene_from_template): ICP starts there");
  cmd->add_option("--manual", args->manual, "manual pose file: used as is (only scored)");
  cmd->add_option("--method", args->method, "auto | ransac | sac_ia | prerejective | icp")
      ->check(CLI::IsMember({"auto", "ransac", "sac_ia", "prerejective", "icp"}));
  cmd->add_option("--seed", args->seed, "seed for the global search");
  cmd->add_option("--voxel", args->voxel, "ICP voxel in metres (default 0.005); every other distance scales with it")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--template-viewpoint", args->template_viewpoint,
                  "sensor position in template coordinates (orients estimated normals); default: from the file")
      ->expected(3);
  cmd->add_option("--scene-viewpoint", args->scene_viewpoint,
                  "sensor position in scene coordinates; default: from the file (PCD VIEWPOINT; a PLY file has none: the "
                  "visibility tests are then off and confidence rests on the overlap evidence)")
      ->expected(3);
  cmd->callback([args] { RunAlign(*args); });
}

CLOSECAP_REGISTER_COMMAND(AddAlignCommand);

}  // namespace closecap
