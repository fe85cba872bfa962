// `closecap fuse FRAMES_DIR --trajectory trajectory.log --intrinsics fx,fy,cx,cy -o cloud.ply [--qa qa.json]`
//
// FRAMES_DIR is searched as FindRgbdFrames documents (frames.csv, rgbd.match,
// or color/ + depth/ paired by stem); pose i of the trajectory belongs to frame i.
#include <iostream>

#include "pipeline/cli.h"
#include "stages/scan_fusion/scan_fusion.h"

namespace closecap {
namespace {

struct FuseArgs {
  std::string frames_dir, trajectory, intrinsics = "525,525,319.5,239.5", output, qa;
  double voxel = ScanFusionOptions().voxel;
  bool no_refine = false, no_floor = false;
  std::vector<double> crop;
};

void RunFuse(const FuseArgs& a) {
  auto fail = [](const Status& st) {
    std::cerr << "closecap fuse: " << st.ToString() << "\n";
    ExitWith(1);
  };
  auto k = CameraIntrinsics::Parse(a.intrinsics);
  if (!k.ok()) fail(k.status());
  auto frames = FindRgbdFrames(a.frames_dir);
  if (!frames.ok()) fail(frames.status());
  auto poses = ReadTrajectoryLog(a.trajectory);
  if (!poses.ok()) fail(poses.status());
  if (poses->size() < frames->size())
    fail(InvalidArgument(a.trajectory + " has " + std::to_string(poses->size()) + " poses for " +
                         std::to_string(frames->size()) + " frames in " + a.frames_dir));
  poses->resize(frames->size());
  std::vector<RgbdImage> images;
  for (const auto& f : *frames) {
    auto img = LoadRgbdImage(f);
    if (!img.ok()) fail(img.status());
    images.push_back(std::move(*img));
  }
  ScanFusionOptions o;
  o.voxel = a.voxel;
  o.refine_poses = !a.no_refine;
  o.remove_floor = !a.no_floor;
  if (!a.crop.empty()) {
    if (a.crop.size() != 6) fail(InvalidArgument("--crop needs 6 numbers: xmin ymin zmin xmax ymax zmax"));
    o.crop_min = Vec3(a.crop[0], a.crop[1], a.crop[2]);
    o.crop_max = Vec3(a.crop[3], a.crop[4], a.crop[5]);
  }
  ScanFusionReport report;
  auto cloud = FuseRgbdFrames(images, *poses, *k, o, &report);
  if (!cloud.ok()) fail(cloud.status().WithContext(a.frames_dir));
  Status st = WritePlyPointCloud(a.output, *cloud, {{"closecap fuse"}});
  if (!st.ok()) fail(st);
  if (!a.qa.empty()) {
    st = WriteFileAtomic(a.qa, report.ToJson() + "\n");
    if (!st.ok()) fail(st);
  }
  std::cerr << "closecap fuse: " << images.size() << " frames, " << report.back_projected << " points -> "
            << cloud->size() << " -> " << a.output << " (" << report.seconds << " s)\n";
}

}  // namespace
}  // namespace closecap

void AddFuseCommand(CLI::App& app) {
  auto args = std::make_shared<closecap::FuseArgs>();
  CLI::App* cmd = app.add_subcommand("fuse", "Fuse posed RGB-D frames into a coloured point cloud with normals (PLY)");
  cmd->add_option("frames_dir", args->frames_dir, "folder with frames.csv, rgbd.match, or color/ and depth/")
      ->required();
  cmd->add_option("--trajectory", args->trajectory, "camera poses, Open3D/Redwood trajectory.log (world_from_camera)")
      ->required();
  cmd->add_option("--intrinsics", args->intrinsics, "fx,fy,cx,cy in pixels")->capture_default_str();
  cmd->add_option("-o,--output", args->output, "output point cloud (binary PLY)")->required();
  cmd->add_option("--qa", args->qa, "write the QA report (JSON) here");
  cmd->add_option("--voxel", args->voxel, "voxel size in metres (0 = none)")->capture_default_str();
  cmd->add_option("--crop", args->crop, "workspace box xmin ymin zmin xmax ymax zmax (world, metres)")->expected(6);
  cmd->add_flag("--no-refine", args->no_refine, "keep the trajectory poses (no ICP refinement)");
  cmd->add_flag("--no-floor", args->no_floor, "do not remove the floor plane z = 0");
  cmd->callback([args]() { closecap::RunFuse(*args); });
}
CLOSECAP_REGISTER_COMMAND(AddFuseCommand);
