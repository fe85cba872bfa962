// Stage world_alignment (session scope): the floor markers define the world
// frame (layout file, docs/world_frame.md). Two results:
//   - world_from_camera of every world-scan frame (ArUco detection + one PnP
//     over all layout corners in view), with reprojection errors;
//   - world_from_magnetic (Sim3) from the landmark sensors: each one lies on a
//     marker corner ("marker<N>_corner<K>") with its axes along the marker's
//     (x: corner 0 -> 1, y: corner 3 -> 0, z out of the floor), its averaged
//     measured pose (field-corrected when the session has a field_calibration
//     node) against that known world pose (EstimateWorldFromMagnetic).
// Outputs: world.json (both results, markers seen), markers.csv
// (frame,id,corner,x,y: every detected corner of every world-scan frame),
// qa.png (contact sheet, one tile per world-scan frame: detections, the layout
// reprojected with the final pose, the reprojection error) and qa.json (per
// frame and per marker reprojection errors).
// Intrinsics: the session's camera_intrinsics node (ChArUco calibration) when
// there is one, else kinect/intrinsics.yaml.
#include <cmath>
#include <cstdio>
#include <regex>

#include "pipeline/fs.h"
#include "pipeline/session/session.h"
#include "pipeline/stage.h"
#include "stages/field_calibration/field_calibration.h"
#include "stages/tracker_import/tracker_import.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"
#include "stages/world_alignment/magnetic_alignment.h"
#include "stages/world_alignment/qa_image.h"

namespace closecap::world {
namespace {

constexpr double kDeg = M_PI / 180.0;

nlohmann::json PoseJson(const Vec3& t, const Quat& q) {
  return {{"position_m", {t.x(), t.y(), t.z()}}, {"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}}};
}

struct StageOptions {
  MarkerDetectorOptions detector;
  CameraPoseOptions pose;
  MagneticAlignmentOptions magnetic;
  field_calibration::AveragingOptions averaging;
  double latency_ms = 3.5;
  // Fail when a world-scan frame yields no camera pose (false: report it in world.json).
  bool require_all_frames = false;
  // With a field correction: also correct the landmark orientations and use
  // them in the fit. Off by default: a pole calibration's orientation truth
  // needs the pole's surveyed yaw and sensor mounting, which a grid survey
  // rarely pins to 0.1 deg; the position correction does not depend on them.
  // When off and a correction is applied, the fit uses positions only: the
  // uncorrected orientations carry the field's rotation error (s01: ~1 deg),
  // which would pull the corrected positions' fit (measured: 0.41 deg rotation
  // error with them, 0.16 deg without).
  bool correct_orientations = false;
  // QA contact sheet: tiles per row, tile scale (0 = by frame count: 1 up to
  // 4 frames, 0.5 up to 16, else 0.25).
  int qa_columns = 2;
  double qa_tile_scale = 0;
};

// The layout's dictionary wins unless the options name one.
StageOptions FromJson(const nlohmann::json& o) {
  StageOptions s;
  s.detector.dictionary = o.at("dictionary").get<std::string>();
  s.detector.refinement = o.at("refinement").get<std::string>();
  s.detector.subpix_window = o.at("subpix_window").get<int>();
  s.detector.relative_window = o.at("relative_window").get<double>();
  s.pose.min_markers = o.at("min_markers").get<int>();
  s.pose.max_rms_px = o.at("max_rms_px").get<double>();
  s.pose.reject_inconsistent_markers = o.at("reject_inconsistent_markers").get<bool>();
  s.magnetic.use_orientations = o.at("use_orientations").get<bool>();
  s.magnetic.estimate_scale = o.at("estimate_scale").get<bool>();
  s.magnetic.position_sigma_m = o.at("position_sigma_mm").get<double>() * 1e-3;
  s.magnetic.orientation_sigma_rad = o.at("orientation_sigma_deg").get<double>() * kDeg;
  s.magnetic.max_scale_deviation = o.at("max_scale_deviation").get<double>();
  s.averaging.outlier_threshold = o.at("outlier_threshold").get<double>();
  s.latency_ms = o.at("latency_ms").get<double>();
  s.require_all_frames = o.at("require_all_frames").get<bool>();
  s.correct_orientations = o.at("correct_orientations").get<bool>();
  s.qa_columns = o.at("qa_columns").get<int>();
  s.qa_tile_scale = o.at("qa_tile_scale").get<double>();
  return s;
}

class WorldAlignmentStage : public Stage {
 public:
  std::string Name() const override { return "world_alignment"; }
  int Version() const override { return 2; }
  Scope GetScope() const override { return Scope::kSession; }
  bool AppliesTo(const StageContext& ctx) const override {
    return !ctx.session->marker_layout.empty() && ctx.session->landmarks.has_value();
  }
  std::vector<InputDecl> Inputs() const override {
    return {{"field_calibration", "correction.json", Relation::kSame, /*optional=*/true},
            {"camera_intrinsics", "intrinsics.yaml", Relation::kSame, /*optional=*/true}};
  }
  std::vector<std::string> Outputs() const override { return {"world.json", "markers.csv", "qa.png", "qa.json"}; }

  nlohmann::json DefaultOptions() const override {
    MarkerDetectorOptions d;
    CameraPoseOptions p;
    MagneticAlignmentOptions m;
    field_calibration::AveragingOptions a;
    return {
        {"dictionary", ""},  // empty: the layout's dictionary (else DICT_6X6_250)
        // Measured on the sample sessions' world scans (8 frames vs gt camera
        // poses): worst camera position error lines 0.83 mm / 0.034 deg,
        // reprojection RMS 0.09-0.34 px; contour (the previous default)
        // 1.5 mm / 0.05 deg, RMS 0.64-0.70 px; subpix 4.3 mm / 0.23 deg.
        {"refinement", "lines"},
        {"subpix_window", d.subpix_window},
        {"relative_window", d.relative_window},
        {"min_markers", p.min_markers},
        {"max_rms_px", p.max_rms_px},
        {"reject_inconsistent_markers", p.reject_inconsistent_markers},
        {"use_orientations", m.use_orientations},
        {"estimate_scale", m.estimate_scale},
        {"position_sigma_mm", m.position_sigma_m * 1e3},
        {"orientation_sigma_deg", m.orientation_sigma_rad / kDeg},
        {"max_scale_deviation", m.max_scale_deviation},
        {"outlier_threshold", a.outlier_threshold},
        {"latency_ms", 3.5},
        {"require_all_frames", false},
        {"correct_orientations", false},
        {"qa_columns", 2},
        {"qa_tile_scale", 0.0},
    };
  }
  Status CheckOptions(const nlohmann::json& o) const override {
    StageOptions s = FromJson(o);
    if (!s.detector.dictionary.empty()) CLOSECAP_RETURN_IF_ERROR(s.detector.Check());
    CLOSECAP_RETURN_IF_ERROR(s.pose.Check());
    CLOSECAP_RETURN_IF_ERROR(s.magnetic.Check());
    CLOSECAP_RETURN_IF_ERROR(s.averaging.Check());
    if (!(s.latency_ms >= 0)) return InvalidArgument("latency_ms must be >= 0");
    if (s.qa_columns < 1 || s.qa_columns > 16) return InvalidArgument("qa_columns must be in [1, 16]");
    if (!(s.qa_tile_scale == 0 || (s.qa_tile_scale >= 0.25 && s.qa_tile_scale <= 2)))
      return InvalidArgument("qa_tile_scale must be 0 (automatic) or in [0.25, 2]");
    return Status::Ok();
  }

  Result<std::vector<std::string>> RawInputs(const StageContext& ctx) const override {
    const SessionConfig& s = *ctx.session;
    std::vector<std::string> raw{"session.yaml"};
    raw.push_back("liberty/" + s.landmarks->recording + ".txt");
    raw.push_back("liberty/" + s.landmarks->recording + ".idx");
    if (!s.world_scan.empty()) {
      raw.push_back("kinect/intrinsics.yaml");
      const std::string csv = "kinect/" + s.world_scan + "/frames.csv";
      raw.push_back(csv);
      CLOSECAP_ASSIGN_OR_RETURN(auto rows, session::ReadFramesCsv(s.path / csv));
      for (const auto& r : rows) raw.push_back("kinect/" + s.world_scan + "/" + r.color_file);
    }
    return raw;
  }

  Status Run(const StageContext& ctx) const override {
    const SessionConfig& s = *ctx.session;
    const std::string where = "session " + s.id + ", world_alignment";
    StageOptions opt = FromJson(ctx.options);
    auto layout = ReadMarkerLayoutYaml(s.marker_layout);
    if (!layout.ok()) return layout.status().WithContext(where);
    if (opt.detector.dictionary.empty()) {
      opt.detector.dictionary = !layout->dictionary.empty() ? layout->dictionary : "DICT_6X6_250";
      opt.detector.dictionary_file = layout->dictionary_file;
    }
    nlohmann::json out;

    // --- camera poses of the world-scan frames ---
    std::string csv = "frame,id,corner,x,y\n";
    nlohmann::json frames = nlohmann::json::array();
    std::map<int, int> seen;  // marker id -> frames it was detected in
    std::vector<FrameQaInput> qa_frames;
    nlohmann::json qa = {{"frames", nlohmann::json::array()}};
    std::optional<CameraIntrinsics> used_intrinsics;
    if (!s.world_scan.empty()) {
      // A ChArUco calibration of this session wins over the nominal file.
      std::filesystem::path intr_path = s.path / "kinect/intrinsics.yaml";
      std::string intr_source = "kinect/intrinsics.yaml";
      for (const InputFile* in : ctx.Inputs("camera_intrinsics/intrinsics.yaml")) {
        intr_path = in->path;
        intr_source = "camera_intrinsics/intrinsics.yaml";
      }
      auto intr = ReadIntrinsicsYaml(intr_path);
      if (!intr.ok()) return intr.status().WithContext(where);
      used_intrinsics = *intr;
      out["intrinsics"] = {{"source", intr_source}, {"fx", intr->fx}, {"fy", intr->fy}, {"cx", intr->cx},
                           {"cy", intr->cy}, {"distortion", intr->distortion}};
      const std::string dir = "kinect/" + s.world_scan;
      std::vector<std::string> warnings;
      CLOSECAP_RETURN_IF_ERROR(session::CheckRecordingFiles(s.path, s.world_scan, session::kCheckKinect, &warnings)
                                   .WithContext(where + ", world scan"));
      for (const auto& w : warnings) ctx.Warn(where + ", world scan: " + w);
      auto rows = session::ReadFramesCsv(s.path / dir / "frames.csv");
      if (!rows.ok()) return rows.status().WithContext(where);
      int ok_frames = 0;
      for (const auto& r : *rows) {
        if (ctx.Cancelled()) return Interrupted("cancelled");
        const std::string fw = where + ", " + dir + "/" + r.color_file + " (frame " + std::to_string(r.index) + ")";
        auto img = ReadGrayImage(s.path / dir / r.color_file);
        if (!img.ok()) return img.status().WithContext(fw);
        if (img->width != intr->width || img->height != intr->height)
          return InvalidArgument(fw + ": image is " + std::to_string(img->width) + "x" + std::to_string(img->height) +
                                 " but " + intr_source + " is for " + std::to_string(intr->width) + "x" +
                                 std::to_string(intr->height));
        auto det = DetectMarkers(*img, opt.detector);
        if (!det.ok()) return det.status().WithContext(fw);
        char buf[128];
        for (const auto& m : *det) {
          ++seen[m.id];
          for (int k = 0; k < 4; ++k) {
            std::snprintf(buf, sizeof(buf), "%lld,%d,%d,%.4f,%.4f\n", static_cast<long long>(r.index), m.id, k,
                          m.corners[k].x(), m.corners[k].y());
            csv += buf;
          }
        }
        nlohmann::json f = {{"index", r.index}, {"color_file", r.color_file}, {"markers_detected", det->size()}};
        auto pose = EstimateCameraPose(*det, *layout, *intr, opt.pose);
        FrameQaInput qf;
        qf.title = "frame " + std::to_string(r.index) + " (" + r.color_file + ")";
        qf.image = std::move(*img);
        qf.detections = *det;
        nlohmann::json qj = {{"index", r.index}, {"color_file", r.color_file}, {"markers_detected", det->size()}};
        if (!pose.ok()) {
          if (opt.require_all_frames) return pose.status().WithContext(fw);
          f["error"] = pose.status().message();
          qf.error = pose.status().message();
          ctx.Warn(fw + ": no camera pose: " + qf.error);
          qj["error"] = qf.error;
        } else {
          qf.pose = *pose;
          if (!pose->rejected_ids.empty()) {
            std::string ids;
            for (int id : pose->rejected_ids) ids += " " + std::to_string(id);
            ctx.Warn(fw + ": layout marker(s)" + ids + " inconsistent with the others (moved?), left out");
          }
          qj["rms_px"] = pose->rms_px;
          qj["max_px"] = pose->max_px;
          qj["rejected_ids"] = pose->rejected_ids;
          nlohmann::json pm = nlohmann::json::array();
          for (const auto& m : ReprojectionPerMarker(qf, *layout, *intr))
            pm.push_back({{"id", m.id}, {"rms_px", m.rms_px}, {"max_px", m.max_px}});
          qj["markers"] = pm;
          ++ok_frames;
          f["world_from_camera"] = PoseJson(pose->world_from_camera.translation, pose->world_from_camera.rotation);
          f["rms_px"] = pose->rms_px;
          f["max_px"] = pose->max_px;
          f["marker_ids"] = pose->marker_ids;
          f["ignored_ids"] = pose->ignored_ids;
          f["rejected_ids"] = pose->rejected_ids;
        }
        frames.push_back(f);
        qa["frames"].push_back(qj);
        qa_frames.push_back(std::move(qf));
      }
      if (!rows->empty() && ok_frames == 0)
        return FailedPrecondition(where + ": no camera pose in any of the " + std::to_string(rows->size()) +
                                  " frames of " + dir + " (first: " + frames[0].value("error", "") + ")");
    }
    out["world_scan"] = {{"recording", s.world_scan}, {"frames", frames}};
    nlohmann::json seen_j = nlohmann::json::array();
    for (const auto& [id, n] : seen)
      seen_j.push_back({{"id", id}, {"frames", n}, {"in_layout", layout->corners_world.count(id) > 0}});
    out["markers_seen"] = seen_j;

    // --- landmarks -> world_from_magnetic ---
    std::optional<field_calibration::FieldCorrection> correction;
    for (const InputFile* in : ctx.Inputs("field_calibration/correction.json")) {
      CLOSECAP_ASSIGN_OR_RETURN(std::string text, ReadFile(in->path));
      auto c = field_calibration::FieldCorrection::FromJson(text, in->path.string());
      if (!c.ok()) return c.status().WithContext(where);
      correction = std::move(*c);
    }
    if (correction && !opt.correct_orientations) opt.magnetic.use_orientations = false;
    const LandmarkConfig& lc = *s.landmarks;
    tracker::ImportOptions iopt;
    iopt.latency_ms = opt.latency_ms;
    std::vector<tracker::TrackerSample> samples;
    tracker::ImportReport rep;
    const std::string lw = where + ", landmarks recording " + lc.recording;
    CLOSECAP_RETURN_IF_ERROR(tracker::ImportRecording(s.path, lc.recording, iopt, &samples, &rep).WithContext(lw));
    for (const auto& w : rep.warnings) ctx.Warn(lw + ": " + w);
    static const std::regex kName(R"(marker(\d+)_corner([0-3]))");
    std::vector<Landmark> landmarks;
    nlohmann::json lm_j = nlohmann::json::array();
    for (const auto& [station, name] : lc.stations) {
      const std::string sw = lw + ", station " + std::to_string(station) + " (" + name + ")";
      std::smatch m;
      if (!std::regex_match(name, m, kName))
        return InvalidArgument(sw + ": landmark name must be marker<id>_corner<0-3>");
      const int id = std::stoi(m[1]);
      const int corner = std::stoi(m[2]);
      auto it = layout->corners_world.find(id);
      if (it == layout->corners_world.end())
        return InvalidArgument(sw + ": marker " + std::to_string(id) + " is not in the layout " +
                               s.marker_layout.string());
      const auto& c = it->second;
      // The sensor's axes are the marker's: x along the top edge, y up the left edge.
      Vec3 x = (c[1] - c[0]).normalized();
      Vec3 y = c[0] - c[3];
      y = (y - y.dot(x) * x).normalized();
      Mat3 R;
      R.col(0) = x;
      R.col(1) = y;
      R.col(2) = x.cross(y);
      std::vector<Rigid3> poses;
      for (const auto& smp : samples)
        if (smp.station == station) poses.push_back(Rigid3(smp.orientation, smp.position_m));
      auto avg = field_calibration::AveragePoses(poses, opt.averaging);
      if (!avg.ok()) return avg.status().WithContext(sw);
      Rigid3 measured = avg->pose;
      bool extrapolated = false;
      if (correction) {
        auto cp = correction->Apply(measured);
        measured.translation = cp.pose.translation;
        if (opt.correct_orientations) measured.rotation = cp.pose.rotation;
        extrapolated = cp.extrapolated;
      }
      Landmark l;
      l.name = name;
      // The sensor's centre sits off its corner (a sensor lying on the floor:
      // half its housing's height above it), given in the marker's frame.
      l.world_position = c[corner] + R * Vec3(lc.sensor_offset_m[0], lc.sensor_offset_m[1], lc.sensor_offset_m[2]);
      l.world_from_sensor = Quat(R);
      l.has_orientation = lc.orientation_known;
      l.magnetic_position = measured.translation;
      l.magnetic_from_sensor = measured.rotation;
      landmarks.push_back(l);
      lm_j.push_back({{"name", name}, {"station", station}, {"samples", avg->num_samples},
                      {"rejected", avg->num_rejected}, {"spread_mm", avg->position_spread_m * 1e3},
                      {"field_corrected", correction.has_value()}, {"extrapolated", extrapolated},
                      {"world", PoseJson(l.world_position, l.world_from_sensor)},
                      {"magnetic", PoseJson(l.magnetic_position, l.magnetic_from_sensor)}});
    }
    auto al = EstimateWorldFromMagnetic(landmarks, opt.magnetic);
    if (!al.ok()) return al.status().WithContext(lw);
    for (size_t i = 0; i < al->residuals.size() && i < lm_j.size(); ++i) {
      lm_j[i]["position_error_mm"] = al->residuals[i].position_error_mm;
      lm_j[i]["orientation_error_deg"] = al->residuals[i].orientation_error_deg;
    }
    const Sim3& w = al->world_from_magnetic;
    out["world_from_magnetic"] = {{"scale", w.scale},
                                  {"quaternion_wxyz", {w.rotation.w(), w.rotation.x(), w.rotation.y(), w.rotation.z()}},
                                  {"translation_m", {w.translation.x(), w.translation.y(), w.translation.z()}},
                                  {"rms_position_mm", al->rms_position_mm},
                                  {"rms_orientation_deg", al->rms_orientation_deg},
                                  {"used_orientations", al->used_orientations},
                                  {"field_corrected", correction.has_value()},
                                  {"orientations_corrected", correction.has_value() && opt.correct_orientations}};
    out["landmarks"] = lm_j;
    out["layout"] = s.marker_layout.filename().string();
    // QA: with no world scan, a one-tile sheet saying so (declared outputs must exist).
    qa["intrinsics_source"] = out.contains("intrinsics") ? out["intrinsics"]["source"] : nlohmann::json();
    if (qa_frames.empty()) {
      FrameQaInput none;
      none.title = "session " + s.id + ": no world-scan frames";
      none.error = s.world_scan.empty() ? "no world_scan recording in the config" : "world scan has no frames";
      qa_frames.push_back(std::move(none));
    }
    if (!used_intrinsics) {
      used_intrinsics = CameraIntrinsics{};
      used_intrinsics->fx = used_intrinsics->fy = 525;
      used_intrinsics->width = 640;
      used_intrinsics->height = 480;
      used_intrinsics->cx = 319.5;
      used_intrinsics->cy = 239.5;
    }
    ContactSheetOptions sheet;
    sheet.columns = opt.qa_columns;
    const size_t nf = qa_frames.size();
    sheet.tile_scale = opt.qa_tile_scale > 0 ? opt.qa_tile_scale : nf <= 4 ? 1.0 : nf <= 16 ? 0.5 : 0.25;
    auto png = RenderContactSheetPng(qa_frames, *layout, *used_intrinsics, sheet);
    if (!png.ok()) return png.status().WithContext(where);
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "qa.png", *png));
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "qa.json", qa.dump(2) + "\n"));
    CLOSECAP_RETURN_IF_ERROR(WriteFileAtomic(ctx.output_dir / "markers.csv", csv));
    return WriteFileAtomic(ctx.output_dir / "world.json", out.dump(2) + "\n");
  }
};

CLOSECAP_REGISTER_STAGE(WorldAlignmentStage);

}  // namespace
}  // namespace closecap::world
