// closecap actor-motion: one synthetic grasp take from the motion generator,
// written as BVH (File > Import > Motion Capture in Blender) and as a CSV of
// sensor and object poses per frame. Meant for looking at the generator's
// output; the simulator (closecap-synth) builds full sessions from the library.
#include <cstdio>
#include <iostream>
#include <sstream>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "pipeline/skeleton/bvh.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/motion.h"

namespace closecap {
namespace {

struct ActorArgs {
  std::string skeleton = "configs/skeletons/adult.yaml";
  std::string marker_set = "configs/marker_sets/intricate_two_hand.yaml";
  std::string shape = "cylinder";        // cylinder | sphere | box
  std::vector<double> size = {0.035, 0.08};  // cylinder: radius, half height; sphere: radius; box: half extents
  std::vector<double> at = {0.12, 0.32, 1.05};  // object centre, metres, z-up world, actor at the origin facing +y
  std::string hand = "Right";
  uint64_t seed = 1;
  bool full_body = false;
  double step_m = 0.0;
  std::string bvh;
  std::string sensors_csv;
};

Status RunActorMotion(const ActorArgs& a) {
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::Skeleton sk, skeleton::LoadSkeleton(a.skeleton));
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::MarkerSet ms, skeleton::LoadMarkerSet(a.marker_set));
  CLOSECAP_RETURN_IF_ERROR(skeleton::BindMarkerSet(sk, &ms));
  skeleton::GraspObject obj;
  obj.name = a.shape;
  if (a.shape == "cylinder" && a.size.size() == 2) {
    obj.signed_distance = skeleton::CylinderSdf(a.size[0], a.size[1]);
  } else if (a.shape == "sphere" && a.size.size() == 1) {
    obj.signed_distance = skeleton::SphereSdf(a.size[0]);
  } else if (a.shape == "box" && a.size.size() == 3) {
    obj.signed_distance = skeleton::BoxSdf(Vec3(a.size[0], a.size[1], a.size[2]));
  } else {
    return InvalidArgument("--shape " + a.shape + " with " + std::to_string(a.size.size()) +
                           " --size values: expected cylinder R H, sphere R or box X Y Z (metres)");
  }
  if (a.at.size() != 3) return InvalidArgument("--at needs 3 values (x y z, metres)");
  obj.world_from_object = Rigid3(Quat::Identity(), Vec3(a.at[0], a.at[1], a.at[2]));
  const Rigid3 root = skeleton::StandingRootPose(sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  skeleton::MotionOptions opt;
  opt.hand = a.hand;
  opt.seed = a.seed;
  opt.full_body = a.full_body;
  opt.step_length_m = a.step_m;
  CLOSECAP_ASSIGN_OR_RETURN(skeleton::Motion m, skeleton::GenerateGraspMotion(sk, root, obj, opt));
  for (const auto& c : m.contacts)
    std::printf("%-20s %s, %.2f mm from the surface, closure %.2f\n", c.tip.c_str(),
                c.touching ? "touching" : "NOT touching", c.signed_distance_m * 1000, c.closure);
  std::printf("%zu frames at %.0f Hz (%.2f s), manipulation scale %.2f\n", m.frames.size(), m.rate_hz,
              m.frames.size() / m.rate_hz, m.manipulation_scale);
  if (!a.bvh.empty()) {
    skeleton::BvhOptions bo;
    bo.bvh_from_world = Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitX())), Vec3::Zero());  // z-up -> y-up
    CLOSECAP_RETURN_IF_ERROR(skeleton::WriteBvh(a.bvh, sk, m.frames, m.rate_hz, bo));
    std::printf("wrote %s\n", a.bvh.c_str());
  }
  if (!a.sensors_csv.empty()) {
    std::ostringstream out;
    out.precision(9);
    out << "frame,time_s,phase,name,station,x,y,z,qw,qx,qy,qz\n";
    auto row = [&](size_t i, const skeleton::MotionFrame& f, const std::string& name, int station, const Rigid3& p) {
      out << i << ',' << f.time_s << ',' << skeleton::MotionPhaseName(f.phase) << ',' << name << ',' << station << ','
          << p.translation.x() << ',' << p.translation.y() << ',' << p.translation.z() << ',' << p.rotation.w() << ','
          << p.rotation.x() << ',' << p.rotation.y() << ',' << p.rotation.z() << '\n';
    };
    for (size_t i = 0; i < m.frames.size(); ++i) {
      const auto& f = m.frames[i];
      auto poses = skeleton::SensorPoses(ms, skeleton::ForwardKinematics(sk, f.world_from_root, f.angles));
      for (size_t s = 0; s < poses.size(); ++s) row(i, f, ms.sensors[s].name, ms.sensors[s].station, poses[s]);
      row(i, f, "object", 0, f.world_from_object);
    }
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(a.sensors_csv, out.str()));
    std::printf("wrote %s\n", a.sensors_csv.c_str());
  }
  return Status::Ok();
}

void AddActorMotionCommand(CLI::App& app) {
  auto args = std::make_shared<ActorArgs>();
  CLI::App* cmd = app.add_subcommand("actor-motion", "Generate a synthetic grasp take (BVH + sensor poses CSV)");
  cmd->add_option("--skeleton", args->skeleton, "skeleton YAML")->capture_default_str();
  cmd->add_option("--marker-set", args->marker_set, "marker set YAML")->capture_default_str();
  cmd->add_option("--shape", args->shape, "cylinder | sphere | box")->capture_default_str();
  cmd->add_option("--size", args->size, "cylinder: radius half_height; sphere: radius; box: half extents (m)");
  cmd->add_option("--at", args->at, "object centre x y z (m; z up, actor at the origin facing +y)");
  cmd->add_option("--hand", args->hand, "Right | Left")->capture_default_str();
  cmd->add_option("--seed", args->seed, "random seed")->capture_default_str();
  cmd->add_flag("--full-body", args->full_body, "lean the torso and turn the head");
  cmd->add_option("--step", args->step_m, "with --full-body: step forward this far first (m)");
  cmd->add_option("--bvh", args->bvh, "write the motion as BVH (Y-up, metres)");
  cmd->add_option("--sensors", args->sensors_csv, "write world sensor and object poses per frame (CSV)");
  cmd->callback([args]() {
    Status st = RunActorMotion(*args);
    if (!st.ok()) {
      std::cerr << "closecap actor-motion: " << st.ToString() << "\n";
      ExitWith(2);
    }
  });
}

}  // namespace
CLOSECAP_REGISTER_COMMAND(AddActorMotionCommand);
}  // namespace closecap
