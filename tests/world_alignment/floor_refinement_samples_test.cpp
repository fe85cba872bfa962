// RefineCameraPoseWithFloor on the sample sessions' Kinect takes (s01, s02: t01-t03),
// against the simulator's gt camera: camera error and the scene shift at the objects,
// PnP (as the template_alignment stage does it) vs refined with the floor.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/fs.h"
#include "gt_camera.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"
#include "stages/world_alignment/floor_refinement.h"

namespace fs = std::filesystem;
using namespace closecap;
using namespace closecap::world;

namespace {

const fs::path kSource = CLOSECAP_SOURCE_DIR;

struct TakeFigures {
  double pnp_mm = 0, pnp_deg = 0, pnp_shift_mm = 0;
  double ref_mm = 0, ref_deg = 0, ref_shift_mm = 0;
  bool refined = false;
  FloorRefinement r;
};

// Largest |(est * true^-1) p - p| over the objects' gt positions (first frame of objects.csv).
double SceneShiftMm(const Rigid3& est, const Rigid3& truth, const std::vector<Vec3>& objects) {
  const Rigid3 d = est * truth.Inverse();
  double m = 0;
  for (const Vec3& p : objects) m = std::max(m, (d * p - p).norm() * 1e3);
  return m;
}

std::vector<Vec3> GtObjectPositions(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  std::vector<Vec3> out;
  long first = -1;
  while (std::getline(in, line)) {
    long frame;
    char name[64];
    double x, y, z;
    if (std::sscanf(line.c_str(), "%ld,%63[^,],%lf,%lf,%lf", &frame, name, &x, &y, &z) != 5) continue;
    if (first < 0) first = frame;
    if (frame != first) break;
    out.emplace_back(x, y, z);
  }
  return out;
}

// The template_alignment stage's camera: DetectMarkers ("lines", grey 0.299/0.587/0.114) on the first
// 3 frames, lowest RMS; depth: per pixel the median of the valid depths of the first 12 frames.
std::optional<TakeFigures> RunTake(const std::string& session, const std::string& take) {
  const fs::path sdir = kSource / "sample_sessions" / session;
  const fs::path kdir = sdir / "kinect" / take;
  auto intr = ReadIntrinsicsYaml(sdir / "kinect" / "intrinsics.yaml");
  EXPECT_TRUE(intr.ok()) << intr.status().ToString();
  auto layout = ReadMarkerLayoutYaml(kSource / "configs" / "layouts" / (session + ".yaml"));
  EXPECT_TRUE(layout.ok()) << layout.status().ToString();
  if (!intr.ok() || !layout.ok()) return std::nullopt;
  auto gt_text = ReadFile(sdir / "gt" / "recordings" / take / "camera.csv");
  EXPECT_TRUE(gt_text.ok()) << gt_text.status().ToString();
  if (!gt_text.ok()) return std::nullopt;
  const auto truth = test::ParseGtCameraCsv(*gt_text);
  const std::vector<Vec3> objects = GtObjectPositions(sdir / "gt" / "recordings" / take / "objects.csv");
  EXPECT_FALSE(objects.empty()) << "no objects in " << take;

  MarkerDetectorOptions det_opt;
  det_opt.dictionary = layout->dictionary.empty() ? "DICT_6X6_250" : layout->dictionary;
  det_opt.refinement = "lines";
  const int w = intr->width, h = intr->height;
  std::optional<CameraPose> best;
  std::vector<MarkerDetection> best_det;
  long best_frame = -1;
  std::vector<cv::Mat> depths;
  for (int f = 0; f < 12; ++f) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", f);
    cv::Mat d = cv::imread((kdir / "depth" / name).string(), cv::IMREAD_UNCHANGED);
    EXPECT_FALSE(d.empty()) << kdir / "depth" / name;
    if (d.empty()) return std::nullopt;
    depths.push_back(d);
    if (f >= 3) continue;
    cv::Mat bgr = cv::imread((kdir / "color" / name).string(), cv::IMREAD_COLOR);
    EXPECT_FALSE(bgr.empty()) << kdir / "color" / name;
    if (bgr.empty()) return std::nullopt;
    GrayImage gray;
    gray.width = bgr.cols;
    gray.height = bgr.rows;
    gray.pixels.resize(static_cast<size_t>(bgr.cols) * bgr.rows);
    for (int y = 0; y < bgr.rows; ++y)
      for (int x = 0; x < bgr.cols; ++x) {
        const cv::Vec3b c = bgr.at<cv::Vec3b>(y, x);
        gray.pixels[static_cast<size_t>(y) * bgr.cols + x] =
            static_cast<uint8_t>(std::lround(0.299 * c[2] + 0.587 * c[1] + 0.114 * c[0]));
      }
    auto det = DetectMarkers(gray, det_opt);
    EXPECT_TRUE(det.ok()) << det.status().ToString();
    if (!det.ok()) continue;
    auto pose = EstimateCameraPose(*det, *layout, *intr, CameraPoseOptions{});
    if (pose.ok() && (!best || pose->rms_px < best->rms_px)) {
      best = *pose;
      best_det = *det;
      best_frame = f;
    }
  }
  EXPECT_TRUE(best.has_value()) << session << " " << take << ": no PnP pose in the first 3 frames";
  if (!best) return std::nullopt;
  std::vector<float> depth(static_cast<size_t>(w) * h, 0.0f);
  std::vector<uint16_t> vals;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      vals.clear();
      for (const cv::Mat& d : depths)
        if (d.at<uint16_t>(y, x) > 0) vals.push_back(d.at<uint16_t>(y, x));
      if (vals.size() * 2 <= depths.size()) continue;
      std::nth_element(vals.begin(), vals.begin() + vals.size() / 2, vals.end());
      depth[static_cast<size_t>(y) * w + x] = vals[vals.size() / 2] * 1e-3f;
    }
  auto r = RefineCameraPoseWithFloor(*best, best_det, *layout, *intr, depth, w, h, FloorRefinementOptions{});
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  if (!r.ok()) return std::nullopt;
  const auto it = truth.find(best_frame);
  EXPECT_NE(it, truth.end()) << "gt camera.csv has no row " << best_frame;
  if (it == truth.end()) return std::nullopt;
  const Rigid3& gt = it->second;
  if (std::getenv("FLOOR_DEBUG")) {
    for (const auto& d : best_det) {
      if (!layout->corners_world.count(d.id)) continue;
      for (int k = 0; k < 4; ++k) {
        Eigen::Vector2d pg, pp, pr;
        ProjectPoint(*intr, gt, layout->corners_world.at(d.id)[k], &pg);
        ProjectPoint(*intr, best->world_from_camera, layout->corners_world.at(d.id)[k], &pp);
        ProjectPoint(*intr, r->pose.world_from_camera, layout->corners_world.at(d.id)[k], &pr);
        std::printf("  id %d c%d det-gt (%.2f %.2f) det-pnp (%.2f %.2f) det-ref (%.2f %.2f)\n", d.id, k,
                    d.corners[k].x() - pg.x(), d.corners[k].y() - pg.y(), d.corners[k].x() - pp.x(),
                    d.corners[k].y() - pp.y(), d.corners[k].x() - pr.x(), d.corners[k].y() - pr.y());
      }
    }
  }
  TakeFigures t;
  t.r = *r;
  t.refined = r->refined;
  t.pnp_mm = (best->world_from_camera.translation - gt.translation).norm() * 1e3;
  t.pnp_deg = RotationErrorDeg(best->world_from_camera.rotation, gt.rotation);
  t.pnp_shift_mm = SceneShiftMm(best->world_from_camera, gt, objects);
  t.ref_mm = (r->pose.world_from_camera.translation - gt.translation).norm() * 1e3;
  t.ref_deg = RotationErrorDeg(r->pose.world_from_camera.rotation, gt.rotation);
  t.ref_shift_mm = SceneShiftMm(r->pose.world_from_camera, gt, objects);
  std::printf(
      "[ measured ] %s %s markers %zu  PnP %.2f mm %.3f deg shift %.2f mm | floor %.2f mm %.3f deg shift %.2f mm | "
      "refined %d%s%s  pts %d/%d rms %.2f mm  pnp floor h %.2f mm tilt %.3f deg  corr %.2f mm %.3f deg  corners "
      "%.3f -> %.3f px\n",
      session.c_str(), take.c_str(), best->marker_ids.size(), t.pnp_mm, t.pnp_deg, t.pnp_shift_mm, t.ref_mm,
      t.ref_deg, t.ref_shift_mm, r->refined, r->refined ? "" : " ", r->fallback_reason.c_str(), r->floor_points,
      r->floor_candidates, r->plane_rms_m * 1e3, r->pnp_floor_height_m * 1e3, r->pnp_floor_tilt_rad * 180 / M_PI,
      r->correction_mm, r->correction_deg, r->corner_rms_px_pnp, r->pose.rms_px);
  return t;
}

bool HaveSamples() { return fs::exists(kSource / "sample_sessions" / "s02" / "kinect" / "t01" / "frames.csv"); }

}  // namespace

TEST(FloorRefinementSamples, AllTakes) {
  if (!HaveSamples()) GTEST_SKIP() << "sample_sessions missing under " << kSource;
  for (const char* s : {"s01", "s02"})
    for (const char* t : {"t01", "t02", "t03"}) {
      auto f = RunTake(s, t);
      ASSERT_TRUE(f.has_value()) << s << " " << t;
    }
}
