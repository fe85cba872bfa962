// RefineCameraPoseWithFloor on the sample sessions' Kinect takes (s01, s02: t01-t03),
// against the simulator's gt camera: camera error and the scene shift at the objects,
// PnP (as the template_alignment stage does it) vs refined with the floor.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "gt_camera.h"
#include "pipeline/fs.h"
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
// Depth fusion over the first 12 frames (all the sample takes hold): the per-pixel median, or the
// template_alignment stage's (valid in more than half, the mean of the depths within 1 % of the median).
enum class Fusion { kMedian, kStageMean };

std::optional<TakeFigures> RunTake(const std::string& session, const std::string& take, Fusion fusion) {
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
      std::sort(vals.begin(), vals.end());
      const double med = vals[vals.size() / 2];
      double z = med;
      if (fusion == Fusion::kStageMean) {
        double sum = 0;
        int cnt = 0;
        for (uint16_t v : vals)
          if (std::abs(v - med) <= 0.01 * med) sum += v, ++cnt;
        z = sum / cnt;
      }
      depth[static_cast<size_t>(y) * w + x] = static_cast<float>(z * 1e-3);
    }
  const auto t0 = std::chrono::steady_clock::now();
  auto r = RefineCameraPoseWithFloor(*best, best_det, *layout, *intr, depth, w, h, FloorRefinementOptions{});
  const double refine_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  if (!r.ok()) return std::nullopt;
  const auto it = truth.find(best_frame);
  EXPECT_NE(it, truth.end()) << "gt camera.csv has no row " << best_frame;
  if (it == truth.end()) return std::nullopt;
  const Rigid3& gt = it->second;
  TakeFigures t;
  t.r = *r;
  t.refined = r->refined;
  t.pnp_mm = (best->world_from_camera.translation - gt.translation).norm() * 1e3;
  t.pnp_deg = RotationErrorDeg(best->world_from_camera.rotation, gt.rotation);
  t.pnp_shift_mm = SceneShiftMm(best->world_from_camera, gt, objects);
  t.ref_mm = (r->pose.world_from_camera.translation - gt.translation).norm() * 1e3;
  t.ref_deg = RotationErrorDeg(r->pose.world_from_camera.rotation, gt.rotation);
  t.ref_shift_mm = SceneShiftMm(r->pose.world_from_camera, gt, objects);
  std::string per_marker;
  for (const auto& [id, e] : r->marker_rms_px)
    per_marker += " " + std::to_string(id) + ":" + std::to_string(e).substr(0, 4);
  std::string dropped = "-";
  for (int id : r->floor_rejected_ids) dropped = (dropped == "-" ? "" : dropped + ",") + std::to_string(id);
  std::printf(
      "[ measured ] %s %s %s markers %zu  PnP %.2f mm %.3f deg shift %.2f mm | floor %.2f mm %.3f deg shift %.2f mm | "
      "refined %d%s%s  dropped %s (marker rms px%s; excess kept %.2f dropped %.2f)  pts %d/%d rms %.2f mm  pnp floor h "
      "%.2f mm tilt %.3f deg  corr %.2f mm %.3f deg  "
      "corners "
      "%.3f -> %.3f px  (%.0f ms)\n",
      session.c_str(), take.c_str(), fusion == Fusion::kMedian ? "median" : "stagemean", best->marker_ids.size(),
      t.pnp_mm, t.pnp_deg, t.pnp_shift_mm, t.ref_mm, t.ref_deg, t.ref_shift_mm, r->refined, r->refined ? "" : " ",
      r->fallback_reason.c_str(), dropped.c_str(), per_marker.c_str(), r->kept_excess_px, r->dropped_excess_px,
      r->floor_points, r->floor_candidates, r->plane_rms_m * 1e3, r->pnp_floor_height_m * 1e3,
      r->pnp_floor_tilt_rad * 180 / M_PI, r->correction_mm, r->correction_deg, r->corner_rms_px_pnp, r->pose.rms_px,
      refine_ms);
  return t;
}

bool HaveSamples() { return fs::exists(kSource / "sample_sessions" / "s02" / "kinect" / "t01" / "frames.csv"); }

}  // namespace

// Measured (PnP -> refined; median depth | stage-mean depth): camera mm / scene shift at the objects mm
//   s01 t01 0.31/0.16 -> 0.29/0.17 | 0.26/0.14   t02 0.60/0.21 -> 0.45/0.20 | 0.42/0.17
//   s01 t03 0.64/0.46 -> 0.50/0.38 | 0.50/0.41   s02 t02 0.36/0.20 -> 0.24/0.10 | 0.25/0.13
//   s02 t01 5.48/5.87 -> 0.63/0.63 | 0.59/0.38 (marker 6 dropped, excess 1.50 px)
//   s02 t03 3.60/1.90 -> 0.73/0.77 | 0.46/0.61
// Without dropping marker 6 (marker_outlier_px large), s02 t01 ends at 4.3 mm / 2.8 mm shift.
TEST(FloorRefinementSamples, CameraAndSceneShiftAgainstGt) {
  ASSERT_TRUE(HaveSamples()) << "sample_sessions missing under " << kSource;
  for (Fusion fusion : {Fusion::kMedian, Fusion::kStageMean})
    for (const char* s : {"s01", "s02"})
      for (const char* t : {"t01", "t02", "t03"}) {
        SCOPED_TRACE(std::string(s) + " " + t + (fusion == Fusion::kMedian ? " median" : " stage mean"));
        auto f = RunTake(s, t, fusion);
        ASSERT_TRUE(f.has_value());
        ASSERT_TRUE(f->refined) << f->r.fallback_reason;
        // Thousands of table points, fitted down to the depth noise (objects, hands, edges trimmed).
        EXPECT_GT(f->r.floor_points, 20000);
        EXPECT_LT(f->r.plane_rms_m, 0.002);
        // Never worse than PnP by more than 0.3 mm, and within 1.2 mm / 0.06 deg of the truth everywhere.
        EXPECT_LT(f->ref_shift_mm, f->pnp_shift_mm + 0.3);
        EXPECT_LT(f->ref_mm, f->pnp_mm + 0.3);
        EXPECT_LT(f->ref_shift_mm, 1.2);
        EXPECT_LT(f->ref_mm, 1.2);
        EXPECT_LT(f->ref_deg, 0.06);
        if (std::string(s) == "s02" && std::string(t) == "t01") {
          // Two markers visible, marker 6's corners 1-2.5 px off (partly covered): dropped; the rest is marker 7 +
          // floor.
          EXPECT_EQ(f->r.floor_rejected_ids, std::vector<int>{6});
          EXPECT_GT(f->r.dropped_excess_px, 1.0);  // measured 1.50 px (the limit is 0.6; noise gives <= 0.4)
          EXPECT_LT(f->ref_shift_mm, 1.0);
        } else {
          EXPECT_TRUE(f->r.floor_rejected_ids.empty());
        }
      }
}
