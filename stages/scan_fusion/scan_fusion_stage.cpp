// Stage scan_fusion (object scope): the object's Kinect scan recording ->
// one coloured point cloud with normals, in the world frame.
//
// Each frame's world_from_camera comes from the ArUco floor markers of the
// session's marker layout (one PnP over every detected layout corner, the
// world_alignment library); frames where no pose can be found are skipped and
// listed in qa.json. Then FuseRgbdFrames: ICP refinement, floor removal, crop
// to a workspace box above the floor, outlier removal, voxel grid, normals.
//
// Crop: the object rests on the floor inside the marker layout, so by default
// the box is centred on the centroid of the layout's marker centres
// (option crop_center_xy overrides it), +-crop_half_m in x and y, from the
// floor up to crop_height_m. Inside it, segment_object keeps the cluster of
// points above the floor nearest that centre and the low points within its
// footprint (ScanFusionOptions): the object alone, whatever its size.
//
// Intrinsics: the session's camera_intrinsics/intrinsics.yaml (ChArUco
// calibration, optional input) when there is one, else kinect/intrinsics.yaml:
// fx fy cx cy and distortion for the marker poses and the (undistorted)
// back-projection, depth_scale (metres per depth unit) and
// depth_registration_px for the depth; qa.json `intrinsics` says which file.
#include <cmath>

#include "pipeline/fs.h"
#include "pipeline/ply/ply.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "stages/scan_fusion/scan_fusion.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap {
namespace {

class ScanFusionStage : public Stage {
 public:
  std::string Name() const override { return "scan_fusion"; }
  int Version() const override { return 4; }
  Scope GetScope() const override { return Scope::kObject; }
  // The session's ChArUco calibration (camera_intrinsics) wins over kinect/intrinsics.yaml.
  std::vector<InputDecl> Inputs() const override {
    return {{"camera_intrinsics", "intrinsics.yaml", Relation::kSession, /*optional=*/true}};
  }
  // Objects given as a template mesh have no scan to fuse.
  bool AppliesTo(const StageContext& ctx) const override { return ctx.object && !ctx.object->scan.empty(); }
  std::vector<std::string> Outputs() const override { return {"cloud.ply", "qa.json"}; }

  nlohmann::json DefaultOptions() const override {
    ScanFusionOptions f;
    world::MarkerDetectorOptions d;
    world::CameraPoseOptions p;
    return {{"max_frames", 0},                       // 0 = every frame of the recording
            {"crop_half_m", 0.15},                   // workspace box half-size in x and y, metres
            {"crop_height_m", 0.6},                  // workspace box top above the floor, metres
            {"crop_center_xy", nlohmann::json::array()},  // [] = centroid of the layout markers
            {"dictionary", d.dictionary},            // used when the layout names none
            {"relative_window", d.relative_window},
            {"subpix_window", d.subpix_window},
            {"min_markers", p.min_markers},
            {"max_rms_px", p.max_rms_px},
            {"min_frames", 3},                       // fewer posed frames is an error
            {"refine_poses", f.refine_poses},
            {"remove_floor", f.remove_floor},
            // With the object segmented out of the floor (below), only a thin band is removed as floor
            // so a low object (a pen lying on the floor is 11 mm high) keeps its lower half.
            {"floor_distance", 0.002},
            {"segment_object", true},                // keep the object nearest the crop centre (scan_fusion.h)
            {"object_min_height", f.object_min_height},
            {"object_cluster_tolerance", f.object_cluster_tolerance},
            {"object_footprint_margin", f.object_footprint_margin},
            // Grazing views are the noisiest (ScanFusionOptions::max_incidence_deg); a scan around the object
            // sees every surface head-on from another view. The normal that decides it over +-2 px.
            {"max_incidence_deg", 72.0},
            {"depth_normal_step_px", 2},
            {"remove_outliers", f.remove_outliers},
            {"sor_stddev", f.sor_stddev},
            // 3 mm rather than the library's 5 mm: the pen is 11 mm across, the cup wall 4 mm thick.
            {"voxel", 0.003},
            // Both faces of a thin wall survive the voxel grid, sampled every 0.75 mm where they share a voxel
            // (ScanFusionOptions::voxel_split_sides, thin_subdivisions). The s01 cup's wall (4 mm; ~2 mm in the
            // cloud where the scan saw it only at grazing angles) had a hole through it in the Poisson mesh:
            // CGAL's implicit function has no vertex between two sheets that close, so the wall's inside never
            // reached the isovalue there (truth -> mesh 6.2 mm). The box's flat faces keep the 3 mm averaging.
            {"voxel_split_sides", true},
            {"thin_subdivisions", 4},
            {"pixel_stride", f.pixel_stride}};
  }

  struct Parsed {
    ScanFusionOptions fusion;
    world::MarkerDetectorOptions detector;
    world::CameraPoseOptions pose;
    int max_frames = 0, min_frames = 3;
    double crop_half = 0.15, crop_height = 0.6;
    std::vector<double> crop_center;
  };

  static Result<Parsed> Parse(const nlohmann::json& o) {
    Parsed p;
    try {
      p.max_frames = o.at("max_frames");
      p.min_frames = o.at("min_frames");
      p.crop_half = o.at("crop_half_m");
      p.crop_height = o.at("crop_height_m");
      p.crop_center = o.at("crop_center_xy").get<std::vector<double>>();
      p.detector.dictionary = o.at("dictionary");
      p.detector.relative_window = o.at("relative_window");
      p.detector.subpix_window = o.at("subpix_window");
      p.pose.min_markers = o.at("min_markers");
      p.pose.max_rms_px = o.at("max_rms_px");
      p.fusion.refine_poses = o.at("refine_poses");
      p.fusion.remove_floor = o.at("remove_floor");
      p.fusion.floor_distance = o.at("floor_distance");
      p.fusion.segment_object = o.at("segment_object");
      p.fusion.object_min_height = o.at("object_min_height");
      p.fusion.object_cluster_tolerance = o.at("object_cluster_tolerance");
      p.fusion.object_footprint_margin = o.at("object_footprint_margin");
      p.fusion.max_incidence_deg = o.at("max_incidence_deg");
      p.fusion.depth_normal_step_px = o.at("depth_normal_step_px");
      p.fusion.remove_outliers = o.at("remove_outliers");
      p.fusion.sor_stddev = o.at("sor_stddev");
      p.fusion.voxel = o.at("voxel");
      p.fusion.voxel_split_sides = o.at("voxel_split_sides");
      p.fusion.thin_subdivisions = o.at("thin_subdivisions");
      p.fusion.pixel_stride = o.at("pixel_stride");
    } catch (const std::exception& e) {
      return InvalidArgument(std::string("scan_fusion options: ") + e.what());
    }
    if (p.max_frames < 0) return InvalidArgument("scan_fusion: max_frames must be >= 0");
    if (p.min_frames < 1) return InvalidArgument("scan_fusion: min_frames must be >= 1");
    if (!(p.crop_half > 0) || !(p.crop_height > 0))
      return InvalidArgument("scan_fusion: crop_half_m and crop_height_m must be > 0");
    if (!p.crop_center.empty() && p.crop_center.size() != 2)
      return InvalidArgument("scan_fusion: crop_center_xy must be [] or [x, y]");
    CLOSECAP_RETURN_IF_ERROR(p.detector.Check());
    CLOSECAP_RETURN_IF_ERROR(p.pose.Check());
    CLOSECAP_RETURN_IF_ERROR(p.fusion.Check());
    return p;
  }

  Status CheckOptions(const nlohmann::json& o) const override { return Parse(o).status(); }

  static fs::path ScanDir(const StageContext& ctx) { return ctx.session->path / "kinect" / ctx.object->scan; }

  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    std::vector<std::string> raw{"session.yaml", "kinect/intrinsics.yaml",
                                 "kinect/" + ctx.object->scan + "/frames.csv"};
    auto frames = FindRgbdFrames(ScanDir(ctx));
    if (!frames.ok())
      return frames.status().WithContext("session " + ctx.session->id + ", object " + ctx.object->id);
    for (const auto& f : *frames) {
      raw.push_back(f.color.lexically_relative(ctx.session->path).generic_string());
      raw.push_back(f.depth.lexically_relative(ctx.session->path).generic_string());
    }
    return raw;
  }

  Status Run(const StageContext& ctx) const override {
    const std::string where = "session " + ctx.session->id + ", object " + ctx.object->id + ", scan_fusion";
    CLOSECAP_ASSIGN_OR_RETURN(Parsed opt, Parse(ctx.options));
    std::vector<std::string> warnings;
    CLOSECAP_RETURN_IF_ERROR(session::CheckRecordingFiles(ctx.session->path, ctx.object->scan, session::kCheckKinect,
                                                          &warnings).WithContext(where));
    for (const auto& w : warnings) ctx.Warn(where + ": " + w);
    opt.fusion.seed = static_cast<uint32_t>(ctx.seed ^ (ctx.seed >> 32));
    if (ctx.session->marker_layout.empty())
      return FailedPrecondition(where + ": the session has no marker_layout (needed for the camera poses)");
    auto layout = world::ReadMarkerLayoutYaml(ctx.session->marker_layout);
    if (!layout.ok()) return layout.status().WithContext(where);
    CLOSECAP_RETURN_IF_ERROR(layout->Check().WithContext(where + ", " + ctx.session->marker_layout.string()));
    if (!layout->dictionary.empty()) opt.detector.dictionary = layout->dictionary;
    opt.detector.dictionary_file = layout->dictionary_file;
    fs::path intr_path = ctx.session->path / "kinect" / "intrinsics.yaml";
    std::string intr_source = "kinect/intrinsics.yaml";
    for (const InputFile* in : ctx.Inputs("camera_intrinsics/intrinsics.yaml")) {
      intr_path = in->path;
      intr_source = "camera_intrinsics/intrinsics.yaml";
    }
    auto wk = world::ReadIntrinsicsYaml(intr_path);
    if (!wk.ok()) return wk.status().WithContext(where);
    // fx fy cx cy, distortion (undistorted back-projection) and depth_scale.
    auto rk = ReadRgbdIntrinsicsYaml(intr_path);
    if (!rk.ok()) return rk.status().WithContext(where);
    CameraIntrinsics k = *rk;

    // Crop box from the layout (or the option).
    Vec3 centre = Vec3::Zero();
    for (const auto& [id, c] : layout->corners_world) centre += (c[0] + c[1] + c[2] + c[3]) / 4.0;
    centre /= static_cast<double>(layout->corners_world.size());
    if (!opt.crop_center.empty()) centre = Vec3(opt.crop_center[0], opt.crop_center[1], 0.0);
    opt.fusion.crop_min = Vec3(centre.x() - opt.crop_half, centre.y() - opt.crop_half, -0.05);
    opt.fusion.crop_max = Vec3(centre.x() + opt.crop_half, centre.y() + opt.crop_half, opt.crop_height);
    opt.fusion.object_centre_xy = centre.head<2>();

    CLOSECAP_ASSIGN_OR_RETURN(auto frames, FindRgbdFrames(ScanDir(ctx)));
    if (opt.max_frames > 0 && frames.size() > static_cast<size_t>(opt.max_frames)) {
      // Spread the kept frames evenly over the recording (the scan goes around the object).
      std::vector<RgbdFramePaths> kept;
      for (int i = 0; i < opt.max_frames; ++i) kept.push_back(frames[i * frames.size() / opt.max_frames]);
      frames = std::move(kept);
    }
    std::vector<RgbdImage> images;
    std::vector<Rigid3> poses;
    nlohmann::json frame_qa = nlohmann::json::array();
    for (const auto& f : frames) {
      if (ctx.Cancelled()) return Interrupted("cancelled");
      const std::string fw = where + ", frame " + f.name;
      auto gray = world::ReadGrayImage(f.color);
      if (!gray.ok()) return gray.status().WithContext(fw);
      auto det = world::DetectMarkers(*gray, opt.detector);
      if (!det.ok()) return det.status().WithContext(fw + " (" + f.color.string() + ")");
      auto pose = world::EstimateCameraPose(*det, *layout, *wk, opt.pose);
      nlohmann::json q = {{"frame", f.name}, {"detected", det->size()}};
      if (!pose.ok()) {
        q["used"] = false;
        q["why"] = pose.status().message();
        frame_qa.push_back(q);
        continue;
      }
      auto img = LoadRgbdImage(f);
      if (!img.ok()) return img.status().WithContext(fw);
      q["used"] = true;
      q["markers"] = pose->marker_ids;
      q["rejected_markers"] = pose->rejected_ids;
      q["rms_px"] = pose->rms_px;
      q["max_px"] = pose->max_px;
      frame_qa.push_back(q);
      images.push_back(std::move(*img));
      poses.push_back(pose->world_from_camera);
    }
    if (images.size() < static_cast<size_t>(opt.min_frames))
      return FailedPrecondition(where + ": only " + std::to_string(images.size()) + " of " +
                                std::to_string(frames.size()) + " frames have a marker pose (min_frames " +
                                std::to_string(opt.min_frames) + "); see the markers in view and the layout " +
                                ctx.session->marker_layout.string());
    ScanFusionReport report;
    auto cloud = FuseRgbdFrames(images, poses, k, opt.fusion, &report);
    if (!cloud.ok()) return cloud.status().WithContext(where);
    if (cloud->size() == 0) return FailedPrecondition(where + ": no points left after floor removal and crop");
    CLOSECAP_RETURN_IF_ERROR(
        WritePlyPointCloud(ctx.output_dir / "cloud.ply", *cloud, {{"closecap scan_fusion " + ctx.scope.Id()}}));
    nlohmann::json qa = nlohmann::json::parse(report.ToJson());
    qa.erase("seconds");  // timing would make the bytes differ between runs
    qa["marker_poses"] = frame_qa;
    qa["frames_total"] = frames.size();
    qa["frames_used"] = images.size();
    qa["crop_min"] = {opt.fusion.crop_min.x(), opt.fusion.crop_min.y(), opt.fusion.crop_min.z()};
    qa["crop_max"] = {opt.fusion.crop_max.x(), opt.fusion.crop_max.y(), opt.fusion.crop_max.z()};
    qa["intrinsics"] = {{"source", intr_source}, {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy},
                        {"distortion", k.distortion}, {"depth_scale", k.depth_scale}};
    return WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(ScanFusionStage);

}  // namespace
}  // namespace closecap
