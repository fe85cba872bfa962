// Stage camera_intrinsics (session scope): calibrates the Kinect colour camera
// from the session's ChArUco frames (recordings of kind camera_calibration,
// docs/session_format.md) with cv::aruco::calibrateCameraCharuco
// (world::CalibrateFromCharuco), so world_alignment (and later scan fusion) use
// this session's intrinsics instead of the nominal kinect/intrinsics.yaml.
// Applies only to sessions whose session.yaml lists a complete
// camera_calibration recording with Kinect frames; consumers read its
// intrinsics.yaml as an optional input and fall back to kinect/intrinsics.yaml.
// The board is described by the stage options (per session: the config's
// `options: {camera_intrinsics: {...}}`).
// Outputs: intrinsics.yaml (kinect/intrinsics.yaml's format: fx fy cx cy width
// height [distortion], depth_scale, other keys copied from the nominal file)
// and qa.json (RMS reprojection error, frames used/skipped, calibrated against
// nominal values, depth scale).
// Depth scale (option estimate_depth_scale): the board's pose from the colour
// image vs the board plane in the frames' depth images (depth_scale.h) gives
// the metres per depth unit and the depth/colour registration shift; written
// as depth_scale when it could be estimated (frames with depth on the board),
// else the nominal file's depth_scale is kept and qa.json says why.
#include <opencv2/imgcodecs.hpp>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>

#include "pipeline/fs.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "stages/camera_intrinsics/depth_scale.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap::world {
namespace {

struct StageOptions {
  CharucoBoardSpec board;
  CharucoCalibrationOptions calibration;
  // At most this many frames, evenly spaced over the recordings (consecutive
  // Kinect frames at 30 Hz are near duplicates and the solve grows with them).
  int max_frames = 40;
  // A calibration with a larger RMS reprojection error is refused (a wrong
  // board description or a blurred recording), pixels.
  double max_rms_px = 1.0;
  bool estimate_depth_scale = true;
  DepthScaleOptions depth;
};

StageOptions FromJson(const nlohmann::json& o) {
  StageOptions s;
  s.board.squares_x = o.at("squares_x").get<int>();
  s.board.squares_y = o.at("squares_y").get<int>();
  s.board.square_length_m = o.at("square_length_m").get<double>();
  s.board.marker_length_m = o.at("marker_length_m").get<double>();
  s.board.dictionary = o.at("dictionary").get<std::string>();
  s.calibration.min_corners_per_frame = o.at("min_corners_per_frame").get<int>();
  s.calibration.min_frames = o.at("min_frames").get<int>();
  s.calibration.estimate_distortion = o.at("estimate_distortion").get<bool>();
  s.max_frames = o.at("max_frames").get<int>();
  s.max_rms_px = o.at("max_rms_px").get<double>();
  s.estimate_depth_scale = o.at("estimate_depth_scale").get<bool>();
  s.depth.min_pixels_per_frame = o.at("depth_min_pixels_per_frame").get<int>();
  s.depth.min_frames = o.at("depth_min_frames").get<int>();
  s.depth.outlier_mm = o.at("depth_outlier_mm").get<double>();
  s.depth.estimate_registration = o.at("depth_estimate_registration").get<bool>();
  s.depth.refine_focal = o.at("depth_refine_focal").get<bool>();
  return s;
}

// The complete camera_calibration recordings of the session that have Kinect frames.
std::vector<std::string> CalibrationRecordings(const SessionConfig& s) {
  std::vector<std::string> labels;
  auto session = session::ReadSessionYaml(s.path / "session.yaml");
  if (!session.ok()) return labels;  // the stages that read session.yaml report it
  for (const auto& r : session->recordings) {
    if (r.kind != session::RecordingKind::kCameraCalibration || !r.complete) continue;
    const std::string csv = "kinect/" + r.label + "/frames.csv";
    if (std::find(r.files.begin(), r.files.end(), csv) != r.files.end()) labels.push_back(r.label);
  }
  return labels;
}

struct Frame {
  std::string recording;
  session::FrameRow row;
};

Result<std::vector<Frame>> SelectFrames(const SessionConfig& s, int max_frames) {
  std::vector<Frame> all;
  for (const auto& label : CalibrationRecordings(s)) {
    CLOSECAP_ASSIGN_OR_RETURN(auto rows, session::ReadFramesCsv(s.path / ("kinect/" + label + "/frames.csv")));
    for (const auto& r : rows) all.push_back({label, r});
  }
  if (static_cast<int>(all.size()) <= max_frames) return all;
  std::vector<Frame> picked;
  for (int i = 0; i < max_frames; ++i)
    picked.push_back(all[static_cast<size_t>(std::llround(i * (all.size() - 1.0) / (max_frames - 1.0)))]);
  return picked;
}

class CameraIntrinsicsStage : public Stage {
 public:
  std::string Name() const override { return "camera_intrinsics"; }
  int Version() const override { return 2; }
  Scope GetScope() const override { return Scope::kSession; }
  bool AppliesTo(const StageContext& ctx) const override { return !CalibrationRecordings(*ctx.session).empty(); }
  std::vector<std::string> Outputs() const override { return {"intrinsics.yaml", "qa.json"}; }

  nlohmann::json DefaultOptions() const override {
    CharucoBoardSpec b;
    CharucoCalibrationOptions c;
    StageOptions s;
    return {{"squares_x", b.squares_x},
            {"squares_y", b.squares_y},
            {"square_length_m", b.square_length_m},
            {"marker_length_m", b.marker_length_m},
            {"dictionary", b.dictionary},
            {"min_corners_per_frame", c.min_corners_per_frame},
            {"min_frames", c.min_frames},
            {"estimate_distortion", c.estimate_distortion},
            {"max_frames", s.max_frames},
            {"max_rms_px", s.max_rms_px},
            {"estimate_depth_scale", s.estimate_depth_scale},
            {"depth_min_pixels_per_frame", s.depth.min_pixels_per_frame},
            {"depth_min_frames", s.depth.min_frames},
            {"depth_outlier_mm", s.depth.outlier_mm},
            {"depth_estimate_registration", s.depth.estimate_registration},
            // fx, fy x the factor under which the board planes agree with the depth (depth_scale.h):
            // off, it did not beat the colour calibration on simulated recordings (docs/world_frame.md).
            {"depth_refine_focal", s.depth.refine_focal}};
  }
  Status CheckOptions(const nlohmann::json& o) const override {
    StageOptions s = FromJson(o);
    CLOSECAP_RETURN_IF_ERROR(s.board.Check());
    CLOSECAP_RETURN_IF_ERROR(s.calibration.Check());
    if (s.max_frames < s.calibration.min_frames) return InvalidArgument("max_frames must be >= min_frames");
    if (!(s.max_rms_px > 0)) return InvalidArgument("max_rms_px must be > 0");
    CLOSECAP_RETURN_IF_ERROR(s.depth.Check());
    return Status::Ok();
  }

  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    const SessionConfig& s = *ctx.session;
    std::vector<std::string> raw{"session.yaml", "kinect/intrinsics.yaml"};
    for (const auto& label : CalibrationRecordings(s)) raw.push_back("kinect/" + label + "/frames.csv");
    CLOSECAP_ASSIGN_OR_RETURN(auto frames, SelectFrames(s, FromJson(ctx.options).max_frames));
    for (const auto& f : frames) raw.push_back("kinect/" + f.recording + "/" + f.row.color_file);
    if (FromJson(ctx.options).estimate_depth_scale)
      for (const auto& f : frames) raw.push_back("kinect/" + f.recording + "/" + f.row.depth_file);
    return raw;
  }

  Status Run(const StageContext& ctx) const override {
    const SessionConfig& s = *ctx.session;
    const std::string where = "session " + s.id + ", camera_intrinsics";
    const StageOptions opt = FromJson(ctx.options);
    auto nominal = ReadIntrinsicsYaml(s.path / "kinect/intrinsics.yaml");
    if (!nominal.ok()) return nominal.status().WithContext(where);
    auto frames = SelectFrames(s, opt.max_frames);
    if (!frames.ok()) return frames.status().WithContext(where);
    std::vector<GrayImage> images;
    for (const auto& f : *frames) {
      if (ctx.Cancelled()) return Interrupted("cancelled");
      const std::string file = "kinect/" + f.recording + "/" + f.row.color_file;
      auto g = ReadGrayImage(s.path / file);
      if (!g.ok()) return g.status().WithContext(where + ", " + file + " (frame " + std::to_string(f.row.index) + ")");
      if (g->width != nominal->width || g->height != nominal->height)
        return InvalidArgument(where + ", " + file + ": image is " + std::to_string(g->width) + "x" +
                               std::to_string(g->height) + " but kinect/intrinsics.yaml is for " +
                               std::to_string(nominal->width) + "x" + std::to_string(nominal->height));
      images.push_back(std::move(*g));
    }
    auto cal = CalibrateFromCharuco(images, opt.board, opt.calibration);
    if (!cal.ok()) return cal.status().WithContext(where);
    char buf[256];
    if (cal->rms_px > opt.max_rms_px) {
      std::snprintf(buf, sizeof(buf),
                    ": ChArUco calibration RMS reprojection error %.3f px exceeds max_rms_px %.3f (board options "
                    "squares %dx%d, square %.4f m, marker %.4f m, %s: do they match the printed board?)",
                    cal->rms_px, opt.max_rms_px, opt.board.squares_x, opt.board.squares_y, opt.board.square_length_m,
                    opt.board.marker_length_m, opt.board.dictionary.c_str());
      return FailedPrecondition(where + buf);
    }
    const CameraIntrinsics& k = cal->intrinsics;
    CameraIntrinsics written = k;  // fx, fy refined with the depth when estimated
    std::snprintf(buf, sizeof(buf), "# ChArUco calibration (camera_intrinsics stage): %d frames, RMS %.4f px\n",
                  cal->frames_used, cal->rms_px);
    std::string yaml = buf;
    // Depth scale from the board in the depth images.
    double nominal_depth_scale = 0.001;
    try {
      YAML::Node root = YAML::LoadFile((s.path / "kinect/intrinsics.yaml").string());
      if (root["depth_scale"]) nominal_depth_scale = root["depth_scale"].as<double>();
    } catch (const YAML::Exception& e) {
      return DataLoss(where + ": kinect/intrinsics.yaml: " + e.what());
    }
    nlohmann::json depth_qa = {{"estimated", false}, {"nominal", nominal_depth_scale}};
    std::optional<DepthScaleEstimate> depth_est;
    if (opt.estimate_depth_scale) {
      std::vector<std::vector<uint16_t>> depths;
      for (const auto& f : *frames) {
        if (ctx.Cancelled()) return Interrupted("cancelled");
        const std::string file = "kinect/" + f.recording + "/" + f.row.depth_file;
        cv::Mat d = cv::imread((s.path / file).string(), cv::IMREAD_ANYDEPTH);
        if (d.empty() || d.type() != CV_16U || d.cols != k.width || d.rows != k.height)
          return DataLoss(where + ", " + file + ": not a 16-bit depth PNG of " + std::to_string(k.width) + "x" +
                          std::to_string(k.height));
        depths.emplace_back(reinterpret_cast<const uint16_t*>(d.data),
                            reinterpret_cast<const uint16_t*>(d.data) + d.total());
      }
      DepthScaleOptions dopt = opt.depth;
      dopt.depth_unit_m = nominal_depth_scale;
      auto est = EstimateDepthScale(images, depths, k, opt.board, opt.calibration.detector, dopt);
      if (est.ok()) {
        depth_est = *est;
        depth_qa = {{"estimated", true},
                    {"nominal", nominal_depth_scale},
                    {"depth_scale", est->depth_scale},
                    {"depth_scale_sigma", est->depth_scale_sigma},
                    {"scale_vs_nominal", est->scale},
                    {"scale_sigma", est->scale_sigma},
                    {"registration_px", {est->registration_px.x(), est->registration_px.y()}},
                    {"focal_factor", est->focal_factor},
                    {"frames_used", est->frames_used},
                    {"pixels_used", est->pixels_used},
                    {"residual_rms_mm", est->residual_rms_mm},
                    {"frame_scales", est->frame_scales},
                    {"note", "true z = reported z * scale_vs_nominal; depth pixel (u, v) holds the depth of colour "
                             "pixel (u - registration_px[0], v - registration_px[1]); sigma: per-frame spread, "
                             "without the focal length's own error; focal_factor: fx, fy of the colour calibration x "
                             "focal_factor make the board planes agree with the depth images (written to "
                             "intrinsics.yaml)"}};
        if (opt.depth.refine_focal) {
          written.fx = k.fx * est->focal_factor;
          written.fy = k.fy * est->focal_factor;
          std::snprintf(buf, sizeof(buf), "# fx, fy x %.6f: refined with the board in depth (qa.json depth_scale)\n",
                        est->focal_factor);
          yaml += buf;
        }
      } else {
        depth_qa["why"] = est.status().message();
        ctx.Warn(where + ": depth scale not estimated (nominal kept): " + est.status().message());
      }
    }
    yaml += IntrinsicsToYaml(written);
    if (depth_est) {
      std::snprintf(buf, sizeof(buf), "depth_scale: %.9g\ndepth_registration_px: [%.4f, %.4f]\n",
                    depth_est->depth_scale, depth_est->registration_px.x(), depth_est->registration_px.y());
      yaml += buf;
    }
    // Keep the nominal file's other keys (depth_scale, ...): consumers of
    // kinect/intrinsics.yaml can read this file instead.
    try {
      YAML::Node root = YAML::LoadFile((s.path / "kinect/intrinsics.yaml").string());
      for (const auto& kv : root) {
        const std::string key = kv.first.as<std::string>();
        if (key == "fx" || key == "fy" || key == "cx" || key == "cy" || key == "width" || key == "height" ||
            key == "distortion" || ((key == "depth_scale" || key == "depth_registration_px") && depth_est) || !kv.second.IsScalar())
          continue;
        yaml += key + ": " + kv.second.as<std::string>() + "\n";
      }
    } catch (const YAML::Exception& e) {
      return DataLoss(where + ": kinect/intrinsics.yaml: " + e.what());
    }
    if (!cal->frames_skipped.empty())
      ctx.Warn(where + ": " + std::to_string(cal->frames_skipped.size()) + " of " + std::to_string(frames->size()) +
               " frames skipped (fewer than " + std::to_string(opt.calibration.min_corners_per_frame) +
               " board corners), listed in qa.json");
    nlohmann::json skipped = nlohmann::json::array();
    for (int i : cal->frames_skipped)
      skipped.push_back({{"recording", (*frames)[i].recording}, {"index", (*frames)[i].row.index}});
    nlohmann::json qa = {
        {"rms_px", cal->rms_px},
        {"frames_offered", frames->size()},
        {"frames_used", cal->frames_used},
        {"frames_skipped", skipped},
        {"recordings", CalibrationRecordings(s)},
        {"calibrated", {{"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}, {"distortion", k.distortion}}},
        {"written", {{"fx", written.fx}, {"fy", written.fy}, {"cx", written.cx}, {"cy", written.cy},
                     {"distortion", written.distortion}}},
        {"nominal", {{"fx", nominal->fx}, {"fy", nominal->fy}, {"cx", nominal->cx}, {"cy", nominal->cy}}},
        {"depth_scale", depth_qa},
        {"board",
         {{"squares_x", opt.board.squares_x}, {"squares_y", opt.board.squares_y},
          {"square_length_m", opt.board.square_length_m}, {"marker_length_m", opt.board.marker_length_m},
          {"dictionary", opt.board.dictionary}}}};
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "intrinsics.yaml", yaml));
    return WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(CameraIntrinsicsStage);

}  // namespace
}  // namespace closecap::world
