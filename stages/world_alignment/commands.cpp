// `closecap markers` and `closecap camera-pose`: the detector and the camera
// pose from the command line, for checking a setup and debugging.
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/cli.h"
#include "pipeline/fs.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap {
namespace {

[[noreturn]] void Fail(const std::string& command, const Status& st) {
  std::cerr << "closecap " << command << ": error: " << st.ToString() << "\n";
  ExitWith(st.code() == StatusCode::kInvalidArgument || st.code() == StatusCode::kNotFound ? 2 : 1);
}

struct MarkersArgs {
  std::vector<std::string> images;
  std::string dict = "DICT_6X6_250";
  std::string dict_file;
  std::string refine = "lines";
  std::string output;
};

void AddMarkersCommand(CLI::App& app) {
  auto args = std::make_shared<MarkersArgs>();
  CLI::App* cmd = app.add_subcommand("markers", "Detect ArUco markers and write their corners as CSV "
                                                "(image,id,corner,x,y; corners 0-3 in OpenCV order)");
  cmd->add_option("IMAGE", args->images, "image file(s)")->required();
  cmd->add_option("--dict", args->dict, "predefined dictionary, e.g. DICT_4X4_50, DICT_6X6_250, DICT_ARUCO_ORIGINAL")
      ->capture_default_str();
  cmd->add_option("--dict-file", args->dict_file, "custom dictionary YAML (OpenCV readDictionary format)");
  cmd->add_option("--refine", args->refine, "corner refinement: subpix, lines, contour or none")->capture_default_str();
  cmd->add_option("-o,--output", args->output, "output CSV (written atomically)")->required();
  cmd->callback([args]() {
    world::MarkerDetectorOptions opt;
    opt.refinement = args->refine;
    opt.dictionary = args->dict;
    opt.dictionary_file = args->dict_file;
    std::string csv = "image,id,corner,x,y\n";
    size_t total = 0;
    for (const auto& image : args->images) {
      auto r = world::DetectMarkersInFile(image, opt);
      if (!r.ok()) Fail("markers", r.status());
      total += r->size();
      csv += world::MarkersToCsv(image, *r, /*with_header=*/false);
      std::fprintf(stderr, "%s: %zu marker(s)\n", image.c_str(), r->size());
    }
    Status st = WriteFileAtomic(args->output, csv);
    if (!st.ok()) Fail("markers", st);
    std::fprintf(stderr, "wrote %zu marker(s) to %s\n", total, args->output.c_str());
  });
}

struct PoseArgs {
  std::string image, layout, intrinsics, output, dict, dict_file;
  int min_markers = 2;
  double max_rms = 3.0;
};

void AddCameraPoseCommand(CLI::App& app) {
  auto args = std::make_shared<PoseArgs>();
  CLI::App* cmd = app.add_subcommand("camera-pose", "Camera pose (world_from_camera) from the floor markers in "
                                                    "one image: one PnP over all detected layout corners");
  cmd->add_option("IMAGE", args->image, "image file")->required();
  cmd->add_option("--layout", args->layout, "marker layout YAML (docs/world_frame.md)")->required();
  cmd->add_option("--intrinsics", args->intrinsics, "intrinsics YAML (fx, fy, cx, cy, width, height)")->required();
  cmd->add_option("--dict", args->dict, "dictionary (default: the layout's, else DICT_6X6_250)");
  cmd->add_option("--dict-file", args->dict_file, "custom dictionary YAML (default: the layout's)");
  cmd->add_option("--min-markers", args->min_markers, "fewest layout markers in view")->capture_default_str();
  cmd->add_option("--max-rms", args->max_rms, "largest accepted RMS reprojection error, px")->capture_default_str();
  cmd->add_option("-o,--output", args->output, "output text file (written atomically)")->required();
  cmd->callback([args]() {
    auto layout = world::ReadMarkerLayoutYaml(args->layout);
    if (!layout.ok()) Fail("camera-pose", layout.status());
    auto intr = world::ReadIntrinsicsYaml(args->intrinsics);
    if (!intr.ok()) Fail("camera-pose", intr.status());
    world::MarkerDetectorOptions det;
    det.dictionary = !args->dict.empty() ? args->dict : !layout->dictionary.empty() ? layout->dictionary : "DICT_6X6_250";
    det.dictionary_file = !args->dict_file.empty() ? args->dict_file : args->dict.empty() ? layout->dictionary_file : "";
    auto gimg = world::ReadGrayImage(args->image);
    if (!gimg.ok()) Fail("camera-pose", gimg.status());
    if (gimg->width != intr->width || gimg->height != intr->height) {
      Fail("camera-pose", InvalidArgument("image " + args->image + " is " + std::to_string(gimg->width) + "x" +
                                          std::to_string(gimg->height) + " but " + args->intrinsics + " is for " +
                                          std::to_string(intr->width) + "x" + std::to_string(intr->height)));
    }
    auto markers = world::DetectMarkers(*gimg, det);
    if (!markers.ok()) Fail("camera-pose", markers.status().WithContext("image " + args->image));
    world::CameraPoseOptions popt;
    popt.min_markers = args->min_markers;
    popt.max_rms_px = args->max_rms;
    auto pose = world::EstimateCameraPose(*markers, *layout, *intr, popt);
    if (!pose.ok()) Fail("camera-pose", pose.status().WithContext("image " + args->image));
    const Mat4 m = pose->world_from_camera.ToMatrix();
    std::string out = "# world_from_camera (metres; camera axes: x right, y down, z forward)\n";
    char buf[256];
    for (int r = 0; r < 4; ++r) {
      std::snprintf(buf, sizeof(buf), "%.6f %.6f %.6f %.6f\n", m(r, 0), m(r, 1), m(r, 2), m(r, 3));
      out += buf;
    }
    std::snprintf(buf, sizeof(buf), "# rms_reprojection_px: %.4f\n# max_reprojection_px: %.4f\n", pose->rms_px,
                  pose->max_px);
    out += buf;
    out += "# markers_used:";
    for (int id : pose->marker_ids) out += " " + std::to_string(id);
    out += "\n# markers_not_in_layout:";
    for (int id : pose->ignored_ids) out += " " + std::to_string(id);
    out += "\n# markers_rejected_inconsistent:";
    for (int id : pose->rejected_ids) out += " " + std::to_string(id);
    out += "\n";
    if (!pose->rejected_ids.empty()) {
      std::fprintf(stderr, "closecap camera-pose: warning: %zu layout marker(s) disagree with the others and were "
                           "left out (moved, or a wrong layout entry?)\n", pose->rejected_ids.size());
    }
    std::cout << out;
    Status st = WriteFileAtomic(args->output, out);
    if (!st.ok()) Fail("camera-pose", st);
  });
}

struct CalibArgs {
  std::vector<std::string> images;
  world::CharucoBoardSpec board;
  bool distortion = false;
  std::string output;
};

void AddCalibrateCharucoCommand(CLI::App& app) {
  auto args = std::make_shared<CalibArgs>();
  CLI::App* cmd = app.add_subcommand("calibrate-charuco", "Camera intrinsics from ChArUco board images "
                                                          "(writes intrinsics.yaml)");
  cmd->add_option("IMAGE", args->images, "board images (>= 4, one camera, one size)")->required();
  cmd->add_option("--squares-x", args->board.squares_x, "chessboard squares along x")->capture_default_str();
  cmd->add_option("--squares-y", args->board.squares_y, "chessboard squares along y")->capture_default_str();
  cmd->add_option("--square", args->board.square_length_m, "square side, metres")->capture_default_str();
  cmd->add_option("--marker", args->board.marker_length_m, "marker side, metres")->capture_default_str();
  cmd->add_option("--dict", args->board.dictionary, "predefined dictionary")->capture_default_str();
  cmd->add_option("--dict-file", args->board.dictionary_file, "custom dictionary YAML");
  cmd->add_flag("--distortion", args->distortion, "also estimate k1, k2 (needs many varied views)");
  cmd->add_option("-o,--output", args->output, "output intrinsics YAML (written atomically)")->required();
  cmd->callback([args]() {
    std::vector<world::GrayImage> frames;
    for (const auto& image : args->images) {
      auto g = world::ReadGrayImage(image);
      if (!g.ok()) Fail("calibrate-charuco", g.status());
      frames.push_back(std::move(*g));
    }
    world::CharucoCalibrationOptions opt;
    opt.estimate_distortion = args->distortion;
    auto cal = world::CalibrateFromCharuco(frames, args->board, opt);
    if (!cal.ok()) Fail("calibrate-charuco", cal.status());
    for (int f : cal->frames_skipped) {
      std::fprintf(stderr, "closecap calibrate-charuco: skipped %s (too few board corners)\n",
                   args->images[f].c_str());
    }
    std::string yaml = world::IntrinsicsToYaml(cal->intrinsics);
    char buf[160];
    std::snprintf(buf, sizeof(buf), "# calibrate-charuco: %d frames, RMS reprojection %.3f px\n", cal->frames_used,
                  cal->rms_px);
    yaml = buf + yaml;
    Status st = WriteFileAtomic(args->output, yaml);
    if (!st.ok()) Fail("calibrate-charuco", st);
    std::cout << yaml;
  });
}

}  // namespace
}  // namespace closecap

CLOSECAP_REGISTER_COMMAND(closecap::AddCalibrateCharucoCommand);
CLOSECAP_REGISTER_COMMAND(closecap::AddMarkersCommand);
CLOSECAP_REGISTER_COMMAND(closecap::AddCameraPoseCommand);
