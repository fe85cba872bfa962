#include "stages/world_alignment/qa_image.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>

#include "stages/world_alignment/aruco_internal.h"

namespace closecap::world {
namespace {

constexpr int kShift = 4;  // sub-pixel drawing: coordinates x 16
cv::Point Fixed(double x, double y, double scale) {
  // Pixel centres at integers (OpenCV), so a pixel spans [x - 0.5, x + 0.5].
  return cv::Point(static_cast<int>(std::lround((x + 0.5) * scale * (1 << kShift) - 0.5 * (1 << kShift))),
                   static_cast<int>(std::lround((y + 0.5) * scale * (1 << kShift) - 0.5 * (1 << kShift))));
}

void Text(cv::Mat* img, const std::string& s, cv::Point at, const cv::Scalar& colour, double size = 0.5) {
  cv::putText(*img, s, at, cv::FONT_HERSHEY_SIMPLEX, size, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(*img, s, at, cv::FONT_HERSHEY_SIMPLEX, size, colour, 1, cv::LINE_AA);
}

}  // namespace

Status ContactSheetOptions::Check() const {
  if (columns < 1 || columns > 16) return InvalidArgument("contact sheet: columns must be in [1, 16]");
  if (!(tile_scale >= 0.25 && tile_scale <= 2)) return InvalidArgument("contact sheet: tile_scale must be in [0.25, 2]");
  return Status::Ok();
}

std::vector<MarkerReprojection> ReprojectionPerMarker(const FrameQaInput& frame, const MarkerLayout& layout,
                                                      const CameraIntrinsics& intrinsics) {
  std::vector<MarkerReprojection> out;
  if (!frame.pose) return out;
  const std::set<int> used(frame.pose->marker_ids.begin(), frame.pose->marker_ids.end());
  for (const auto& d : frame.detections) {
    if (!used.count(d.id)) continue;
    const auto& world = layout.corners_world.at(d.id);
    MarkerReprojection r;
    r.id = d.id;
    double sum = 0;
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d p;
      if (!ProjectPoint(intrinsics, frame.pose->world_from_camera, world[k], &p)) continue;
      const double e = (p - d.corners[k]).norm();
      sum += e * e;
      r.max_px = std::max(r.max_px, e);
    }
    r.rms_px = std::sqrt(sum / 4);
    out.push_back(r);
  }
  return out;
}

Result<std::string> RenderContactSheetPng(const std::vector<FrameQaInput>& frames, const MarkerLayout& layout,
                                          const CameraIntrinsics& intrinsics, const ContactSheetOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  if (frames.empty()) return InvalidArgument("contact sheet: no frames");
  const double s = options.tile_scale;
  const int tw = static_cast<int>(std::lround(intrinsics.width * s));
  const int th = static_cast<int>(std::lround(intrinsics.height * s));
  const int cols = std::min<int>(options.columns, static_cast<int>(frames.size()));
  const int rows = (static_cast<int>(frames.size()) + cols - 1) / cols;
  cv::Mat sheet(rows * th, cols * tw, CV_8UC3, cv::Scalar(40, 40, 40));
  const cv::Scalar green(60, 220, 60), grey(170, 170, 170), orange(0, 140, 255), red(40, 40, 255),
      white(255, 255, 255);
  try {
    for (size_t f = 0; f < frames.size(); ++f) {
      const FrameQaInput& fr = frames[f];
      cv::Mat tile(th, tw, CV_8UC3, cv::Scalar(40, 40, 40));
      if (fr.image.width > 0 && fr.image.height > 0) {
        cv::Mat g = internal::AsMat(fr.image), bgr, scaled;
        cv::cvtColor(g, bgr, cv::COLOR_GRAY2BGR);
        cv::resize(bgr, scaled, cv::Size(static_cast<int>(std::lround(fr.image.width * s)),
                                         static_cast<int>(std::lround(fr.image.height * s))),
                   0, 0, cv::INTER_AREA);
        scaled(cv::Rect(0, 0, std::min(tw, scaled.cols), std::min(th, scaled.rows)))
            .copyTo(tile(cv::Rect(0, 0, std::min(tw, scaled.cols), std::min(th, scaled.rows))));
      }
      std::set<int> used, rejected;
      if (fr.pose) {
        used.insert(fr.pose->marker_ids.begin(), fr.pose->marker_ids.end());
        rejected.insert(fr.pose->rejected_ids.begin(), fr.pose->rejected_ids.end());
      }
      for (const auto& d : fr.detections) {
        const bool in_layout = layout.corners_world.count(d.id) > 0;
        const cv::Scalar c = rejected.count(d.id) ? orange : (in_layout ? green : grey);
        std::vector<cv::Point> poly;
        for (const auto& p : d.corners) poly.push_back(Fixed(p.x(), p.y(), s));
        cv::polylines(tile, poly, true, c, 1, cv::LINE_AA, kShift);
        for (int k = 0; k < 4; ++k) cv::circle(tile, poly[k], (k == 0 ? 4 : 2) << kShift, c, 1, cv::LINE_AA, kShift);
        Eigen::Vector2d ctr = 0.25 * (d.corners[0] + d.corners[1] + d.corners[2] + d.corners[3]);
        Text(&tile, std::to_string(d.id), cv::Point(static_cast<int>(ctr.x() * s) - 6, static_cast<int>(ctr.y() * s) + 5),
             c, 0.45);
      }
      // The layout reprojected with the final pose: every layout marker in front of the camera.
      if (fr.pose) {
        for (const auto& [id, corners] : layout.corners_world) {
          std::vector<cv::Point> poly;
          for (const auto& w : corners) {
            Eigen::Vector2d p;
            if (!ProjectPoint(intrinsics, fr.pose->world_from_camera, w, &p)) break;
            poly.push_back(Fixed(p.x(), p.y(), s));
          }
          if (poly.size() != 4) continue;
          const int arm = 4 << kShift;
          for (const auto& p : poly) {
            cv::line(tile, p - cv::Point(arm, arm), p + cv::Point(arm, arm), red, 1, cv::LINE_AA, kShift);
            cv::line(tile, p - cv::Point(arm, -arm), p + cv::Point(arm, -arm), red, 1, cv::LINE_AA, kShift);
          }
          if (!used.count(id)) cv::polylines(tile, poly, true, red, 1, cv::LINE_AA, kShift);  // not seen / not used
        }
      }
      Text(&tile, fr.title, cv::Point(8, 20), white);
      char buf[256];
      if (fr.pose) {
        std::snprintf(buf, sizeof(buf), "%zu markers, reprojection RMS %.3f px, max %.3f px%s", fr.pose->marker_ids.size(),
                      fr.pose->rms_px, fr.pose->max_px, rejected.empty() ? "" : " (rejected: see world.json)");
        Text(&tile, buf, cv::Point(8, 42), fr.pose->rms_px <= 1.0 ? green : orange);
      } else {
        Text(&tile, "no pose: " + fr.error.substr(0, 90), cv::Point(8, 42), red, 0.4);
      }
      Text(&tile, "green: detected, red x: layout reprojected", cv::Point(8, th - 10), grey, 0.4);
      const int r = static_cast<int>(f) / cols, c = static_cast<int>(f) % cols;
      tile.copyTo(sheet(cv::Rect(c * tw, r * th, tw, th)));
      if (c > 0) cv::line(sheet, cv::Point(c * tw, r * th), cv::Point(c * tw, (r + 1) * th - 1), white, 1);
      if (r > 0) cv::line(sheet, cv::Point(c * tw, r * th), cv::Point((c + 1) * tw - 1, r * th), white, 1);
    }
    std::vector<uchar> png;
    if (!cv::imencode(".png", sheet, png)) return Internal("contact sheet: PNG encoding failed");
    return std::string(png.begin(), png.end());
  } catch (const cv::Exception& e) {
    return Internal(std::string("contact sheet: OpenCV failed: ") + e.what());
  }
}

}  // namespace closecap::world
