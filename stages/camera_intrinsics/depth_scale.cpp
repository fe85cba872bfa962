#include "stages/camera_intrinsics/depth_scale.h"

#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>

#include "stages/scan_fusion/lens.h"
#include "stages/world_alignment/aruco_internal.h"

namespace closecap::world {

Status DepthScaleOptions::Check() const {
  if (!(depth_unit_m > 0)) return InvalidArgument("depth scale: depth_unit_m must be > 0");
  if (min_corners < 4 || min_pixels_per_frame < 10 || min_frames < 1)
    return InvalidArgument("depth scale: min_corners >= 4, min_pixels_per_frame >= 10, min_frames >= 1");
  if (!(outlier_mm > 0)) return InvalidArgument("depth scale: outlier_mm must be > 0");
  return Status::Ok();
}

namespace {

struct Sample {
  double z_board, z_rep, gx, gy;  // metres, metres, metres per px
  int frame;
};

}  // namespace

Result<DepthScaleEstimate> EstimateDepthScale(const std::vector<GrayImage>& colour,
                                              const std::vector<std::vector<uint16_t>>& depth,
                                              const CameraIntrinsics& k, const CharucoBoardSpec& board,
                                              const MarkerDetectorOptions& detector, const DepthScaleOptions& o) {
  CLOSECAP_RETURN_IF_ERROR(o.Check());
  CLOSECAP_RETURN_IF_ERROR(board.Check());
  CLOSECAP_RETURN_IF_ERROR(k.Check());
  if (colour.size() != depth.size()) return InvalidArgument("depth scale: colour and depth frame counts differ");
  CLOSECAP_ASSIGN_OR_RETURN(auto dict, internal::LoadDictionary(board.dictionary, board.dictionary_file));
  auto cboard = cv::aruco::CharucoBoard::create(board.squares_x, board.squares_y, static_cast<float>(board.square_length_m),
                                                static_cast<float>(board.marker_length_m), dict);
  auto params = internal::MakeDetectorParameters(detector);
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
  cv::Mat K = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  cv::Mat dist = cv::Mat::zeros(1, 5, CV_64F);
  for (size_t i = 0; i < k.distortion.size() && i < 5; ++i) dist.at<double>(0, static_cast<int>(i)) = k.distortion[i];
  const int w = k.width, h = k.height;
  struct Detected {
    int frame;
    cv::Mat corners, ids;
    cv::Mat mask;
  };
  std::vector<Detected> detected;
  try {
    for (size_t f = 0; f < colour.size(); ++f) {
      const GrayImage& g = colour[f];
      if (g.width != w || g.height != h || depth[f].size() != static_cast<size_t>(w) * h)
        return InvalidArgument("depth scale: frame " + std::to_string(f) + " does not match the intrinsics' size");
      cv::Mat ch_corners, ch_ids;
      const int n = internal::DetectCharucoCorners(internal::AsMat(g), dict, params, cboard, board, detector,
                                                   o.min_corners, &ch_corners, &ch_ids);
      if (n < o.min_corners) continue;
      // Pixels inside the convex hull of the detected corners.
      std::vector<cv::Point2f> pts(ch_corners.begin<cv::Point2f>(), ch_corners.end<cv::Point2f>()), hull;
      cv::convexHull(pts, hull);
      cv::Mat mask = cv::Mat::zeros(h, w, CV_8U);
      std::vector<cv::Point> hull_i;
      for (const auto& p : hull) hull_i.emplace_back(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)));
      cv::fillConvexPoly(mask, hull_i, cv::Scalar(255));
      detected.push_back({static_cast<int>(f), ch_corners.clone(), ch_ids.clone(), mask});
    }
  } catch (const cv::Exception& e) {
    return Internal(std::string("depth scale: OpenCV failed: ") + e.what());
  }
  // Samples for a focal length factor phi (fx, fy x phi): board poses by PnP with those intrinsics.
  // colour_ss: the board corners' squared reprojection error (px^2) under those intrinsics.
  auto collect = [&](double phi, std::vector<Sample>* samples, std::vector<int>* frames, double* colour_ss = nullptr,
                     int* colour_n = nullptr) -> Status {
    samples->clear();
    frames->clear();
    if (colour_ss) *colour_ss = 0;
    if (colour_n) *colour_n = 0;
    const double fx = k.fx * phi, fy = k.fy * phi;
    cv::Mat Kp = (cv::Mat_<double>(3, 3) << fx, 0, k.cx, 0, fy, k.cy, 0, 0, 1);
    const std::vector<Eigen::Vector2d> rays = lens::RayTable(fx, fy, k.cx, k.cy, k.distortion, w, h);
    try {
    for (const Detected& det : detected) {
      const size_t f = static_cast<size_t>(det.frame);
      const cv::Mat& mask = det.mask;
      cv::Vec3d rvec, tvec;
      if (!cv::aruco::estimatePoseCharucoBoard(det.corners, det.ids, cboard, Kp, dist, rvec, tvec)) continue;
      if (colour_ss) {
        std::vector<cv::Point3f> obj;
        for (int i = 0; i < det.ids.rows; ++i) obj.push_back(cboard->chessboardCorners[det.ids.at<int>(i)]);
        std::vector<cv::Point2f> proj;
        cv::projectPoints(obj, rvec, tvec, Kp, dist, proj);
        for (int i = 0; i < det.ids.rows; ++i) {
          const cv::Point2f e = proj[i] - det.corners.at<cv::Point2f>(i);
          *colour_ss += e.x * e.x + e.y * e.y;
        }
        *colour_n += det.ids.rows;
      }
      cv::Mat R;
      cv::Rodrigues(rvec, R);
      const Eigen::Vector3d nrm(R.at<double>(0, 2), R.at<double>(1, 2), R.at<double>(2, 2));
      const Eigen::Vector3d t(tvec[0], tvec[1], tvec[2]);
      const double d = nrm.dot(t);  // board plane: n . p = d (camera frame)
      auto z_board = [&](int x, int y) {
        const Eigen::Vector2d& r = rays[static_cast<size_t>(y) * w + x];
        const double den = nrm.dot(Eigen::Vector3d(r.x(), r.y(), 1.0));
        return std::abs(den) < 1e-9 ? 0.0 : d / den;
      };
      std::vector<Sample> fs;
      for (int y = 1; y + 1 < h; ++y)
        for (int x = 1; x + 1 < w; ++x) {
          if (!mask.at<uint8_t>(y, x)) continue;
          const uint16_t raw = depth[f][static_cast<size_t>(y) * w + x];
          if (raw == 0) continue;
          const double zb = z_board(x, y);
          if (!(zb > 0)) continue;
          fs.push_back({zb, raw * o.depth_unit_m, 0.5 * (z_board(x + 1, y) - z_board(x - 1, y)),
                        0.5 * (z_board(x, y + 1) - z_board(x, y - 1)), static_cast<int>(frames->size())});
        }
      if (static_cast<int>(fs.size()) < o.min_pixels_per_frame) continue;
      frames->push_back(static_cast<int>(f));
      samples->insert(samples->end(), fs.begin(), fs.end());
    }
    } catch (const cv::Exception& e) {
      return Internal(std::string("depth scale: OpenCV failed: ") + e.what());
    }
    return Status::Ok();
  };
  std::vector<Sample> samples;
  std::vector<int> frames;
  CLOSECAP_RETURN_IF_ERROR(collect(1.0, &samples, &frames));
  if (static_cast<int>(frames.size()) < o.min_frames)
    return FailedPrecondition("depth scale: only " + std::to_string(frames.size()) + " of " +
                              std::to_string(colour.size()) + " frames have a board pose and >= " +
                              std::to_string(o.min_pixels_per_frame) + " depth pixels on the board, need " +
                              std::to_string(o.min_frames));
  // Least squares z_board = a z_rep + gx dx + gy dy, three passes (outliers dropped after each).
  const int nu = o.estimate_registration ? 3 : 1;
  struct Fit {
    Eigen::VectorXd sol;
    std::vector<char> use;
    double rms = 0;
    double cost = 0;  // truncated squares (outliers count outlier_mm^2): comparable between focal factors
  };
  auto fit = [&](const std::vector<Sample>& samples) {
    Fit r;
    r.sol = Eigen::VectorXd::Zero(nu);
    r.sol[0] = 1.0;
    r.use.assign(samples.size(), 1);
    const double cap = o.outlier_mm * 1e-3;
    for (int pass = 0; pass < 3; ++pass) {
      Eigen::MatrixXd ata = Eigen::MatrixXd::Zero(nu, nu);
      Eigen::VectorXd atb = Eigen::VectorXd::Zero(nu);
      for (size_t i = 0; i < samples.size(); ++i) {
        if (!r.use[i]) continue;
        const Sample& s = samples[i];
        Eigen::VectorXd row(nu);
        row[0] = s.z_rep;
        if (nu == 3) row[1] = s.gx, row[2] = s.gy;
        ata += row * row.transpose();
        atb += row * s.z_board;
      }
      r.sol = ata.ldlt().solve(atb);
      double ss = 0;
      int cnt = 0;
      r.cost = 0;
      for (size_t i = 0; i < samples.size(); ++i) {
        const Sample& s = samples[i];
        const double e = s.z_board - r.sol[0] * s.z_rep - (nu == 3 ? r.sol[1] * s.gx + r.sol[2] * s.gy : 0.0);
        r.use[i] = std::abs(e) <= cap;
        if (r.use[i]) ss += e * e, ++cnt;
        r.cost += std::min(e * e, cap * cap);
      }
      r.rms = cnt ? std::sqrt(ss / cnt) : 0;
    }
    return r;
  };
  Fit best = fit(samples);
  double colour_ss0 = 0;
  int colour_n0 = 0;
  if (o.refine_focal) {
    std::vector<Sample> sm;
    std::vector<int> fr;
    CLOSECAP_RETURN_IF_ERROR(collect(1.0, &sm, &fr, &colour_ss0, &colour_n0));
  }
  // Weights of the combined cost: depth residuals are correlated over depth_noise_cell_px^2 pixels;
  // the colour term keeps the corners' reprojection (the calibration's own evidence on the focal
  // length, with its other parameters held) in the balance.
  const double depth_var = std::max(1e-12, best.rms * best.rms) * o.depth_correlation_px * o.depth_correlation_px;
  const double colour_var = std::max(1e-6, colour_n0 > 0 ? colour_ss0 / (2.0 * colour_n0) : 0.01);
  double phi = 1.0;
  if (o.refine_focal) {
    // A wrong focal length moves every board farther or nearer by about the same factor, but not
    // exactly: the PnP compromise depends on the board's tilt, and the plane's depth gradient
    // scales with it. The focal factor whose board planes the depth images agree with best
    // (golden-section search on the fit's cost).
    const double gr = 0.5 * (std::sqrt(5.0) - 1.0);
    double lo = 1.0 - o.focal_search, hi = 1.0 + o.focal_search;
    auto cost_at = [&](double p, Fit* out_fit) -> Result<double> {
      std::vector<Sample> sm;
      std::vector<int> fr;
      double css = 0;
      int cn = 0;
      CLOSECAP_RETURN_IF_ERROR(collect(p, &sm, &fr, &css, &cn));
      if (fr.size() != frames.size()) return std::numeric_limits<double>::infinity();
      *out_fit = fit(sm);
      // In the reported depth's units (/ a^2): the board distances scale with the focal factor, and
      // residuals in their units would favour a smaller world.
      const double a = out_fit->sol[0];
      return out_fit->cost / (a * a) / depth_var + (o.focal_colour_term ? css / colour_var : 0.0);
    };
    Fit f1, f2;
    double x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo);
    CLOSECAP_ASSIGN_OR_RETURN(double c1, cost_at(x1, &f1));
    CLOSECAP_ASSIGN_OR_RETURN(double c2, cost_at(x2, &f2));
    while (hi - lo > 1e-5) {
      if (c1 < c2) {
        hi = x2, x2 = x1, c2 = c1;
        x1 = hi - gr * (hi - lo);
        CLOSECAP_ASSIGN_OR_RETURN(c1, cost_at(x1, &f1));
      } else {
        lo = x1, x1 = x2, c1 = c2;
        x2 = lo + gr * (hi - lo);
        CLOSECAP_ASSIGN_OR_RETURN(c2, cost_at(x2, &f2));
      }
    }
    phi = 0.5 * (lo + hi);
    CLOSECAP_RETURN_IF_ERROR(collect(phi, &samples, &frames));
    best = fit(samples);
  }
  const Eigen::VectorXd& sol = best.sol;
  const std::vector<char>& use = best.use;
  const double rms = best.rms;
  DepthScaleEstimate out;
  out.scale = sol[0];
  out.focal_factor = phi;
  if (nu == 3) out.registration_px = Eigen::Vector2d(sol[1], sol[2]);
  out.frames = frames;
  out.frames_used = static_cast<int>(frames.size());
  out.residual_rms_mm = rms * 1e3;
  // Per-frame scales with the global registration.
  std::vector<double> num(frames.size(), 0), den(frames.size(), 0);
  for (size_t i = 0; i < samples.size(); ++i) {
    if (!use[i]) continue;
    const Sample& s = samples[i];
    ++out.pixels_used;
    const double zb = s.z_board - out.registration_px.x() * s.gx - out.registration_px.y() * s.gy;
    num[s.frame] += s.z_rep * zb;
    den[s.frame] += s.z_rep * s.z_rep;
  }
  double mean = 0;
  for (size_t f = 0; f < frames.size(); ++f) {
    out.frame_scales.push_back(den[f] > 0 ? num[f] / den[f] : out.scale);
    mean += out.frame_scales.back() / frames.size();
  }
  double var = 0;
  for (double a : out.frame_scales) var += (a - mean) * (a - mean);
  const size_t nf = out.frame_scales.size();
  out.scale_sigma = nf > 1 ? std::sqrt(var / (nf - 1) / nf) : 0.0;
  out.depth_scale = o.depth_unit_m * out.scale;
  out.depth_scale_sigma = o.depth_unit_m * out.scale_sigma;
  return out;
}

}  // namespace closecap::world
