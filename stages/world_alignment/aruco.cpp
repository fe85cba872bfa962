#include "stages/world_alignment/aruco.h"

#include <opencv2/aruco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <utility>

#include "stages/world_alignment/aruco_internal.h"

namespace closecap::world {
namespace {

const std::vector<std::pair<std::string, int>>& DictionaryTable() {
  using namespace cv::aruco;
  static const std::vector<std::pair<std::string, int>> table = {
      {"DICT_4X4_50", DICT_4X4_50},         {"DICT_4X4_100", DICT_4X4_100},
      {"DICT_4X4_250", DICT_4X4_250},       {"DICT_4X4_1000", DICT_4X4_1000},
      {"DICT_5X5_50", DICT_5X5_50},         {"DICT_5X5_100", DICT_5X5_100},
      {"DICT_5X5_250", DICT_5X5_250},       {"DICT_5X5_1000", DICT_5X5_1000},
      {"DICT_6X6_50", DICT_6X6_50},         {"DICT_6X6_100", DICT_6X6_100},
      {"DICT_6X6_250", DICT_6X6_250},       {"DICT_6X6_1000", DICT_6X6_1000},
      {"DICT_7X7_50", DICT_7X7_50},         {"DICT_7X7_100", DICT_7X7_100},
      {"DICT_7X7_250", DICT_7X7_250},       {"DICT_7X7_1000", DICT_7X7_1000},
      {"DICT_ARUCO_ORIGINAL", DICT_ARUCO_ORIGINAL},
      {"DICT_APRILTAG_16h5", DICT_APRILTAG_16h5},
      {"DICT_APRILTAG_25h9", DICT_APRILTAG_25h9},
      {"DICT_APRILTAG_36h10", DICT_APRILTAG_36h10},
      {"DICT_APRILTAG_36h11", DICT_APRILTAG_36h11},
  };
  return table;
}

}  // namespace

namespace internal {

Result<cv::Ptr<cv::aruco::Dictionary>> LoadDictionary(const std::string& name, const std::string& file) {
  if (!file.empty()) {
    cv::FileStorage fs;
    try {
      if (!fs.open(file, cv::FileStorage::READ)) {
        return NotFound("cannot open dictionary file " + file);
      }
      auto dict = cv::makePtr<cv::aruco::Dictionary>();
      // readDictionary (4.6) needs nmarkers, markersize and every marker_<i>;
      // maxCorrectionBits is optional and defaults to 0 (no bit correction).
      if (!dict->readDictionary(fs.root())) {
        return DataLoss("dictionary file " + file +
                        ": not an OpenCV aruco dictionary (needs nmarkers, markersize, marker_0..marker_<n-1>)");
      }
      if (dict->bytesList.rows == 0 || dict->markerSize < 2) {
        return DataLoss("dictionary file " + file + ": no markers");
      }
      const int bits = dict->markerSize * dict->markerSize;
      // readDictionary does not check the bit strings' length; a short one leaves
      // garbage bits, so check each entry ourselves.
      for (int i = 0; i < dict->bytesList.rows; ++i) {
        std::string s;
        fs.root()["marker_" + std::to_string(i)] >> s;
        if (static_cast<int>(s.size()) != bits || s.find_first_not_of("01") != std::string::npos) {
          return DataLoss("dictionary file " + file + ": marker_" + std::to_string(i) + " must be " +
                          std::to_string(bits) + " characters of 0/1, got \"" + s + "\"");
        }
      }
      return dict;
    } catch (const cv::Exception& e) {
      return DataLoss("dictionary file " + file + ": " + e.what());
    }
  }
  for (const auto& [n, id] : DictionaryTable()) {
    if (n == name) return cv::aruco::getPredefinedDictionary(id);
  }
  std::string known;
  for (const auto& [n, id] : DictionaryTable()) known += (known.empty() ? "" : ", ") + n;
  return InvalidArgument("unknown ArUco dictionary \"" + name + "\" (known: " + known + ")");
}

cv::Ptr<cv::aruco::DetectorParameters> MakeDetectorParameters(const MarkerDetectorOptions& options) {
  auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  params->cornerRefinementWinSize = options.subpix_window;
  params->cornerRefinementMaxIterations = options.subpix_max_iterations;
  params->cornerRefinementMinAccuracy = options.subpix_min_accuracy;
  return params;
}

void RefineCornersSubPix(const cv::Mat& grey, int marker_bits, const MarkerDetectorOptions& options,
                         std::vector<std::vector<cv::Point2f>>* corners) {
  const cv::TermCriteria criteria(cv::TermCriteria::MAX_ITER | cv::TermCriteria::EPS, options.subpix_max_iterations,
                                  options.subpix_min_accuracy);
  auto& c = *corners;
  for (size_t i = 0; i < c.size(); ++i) {
    double perimeter = 0;
    for (int k = 0; k < 4; ++k) perimeter += cv::norm(c[i][(k + 1) % 4] - c[i][k]);
    const double module_px = perimeter / 4.0 / (marker_bits + 2);  // markerBorderBits = 1
    double w = std::min<double>(options.subpix_window, options.relative_window * module_px);
    for (size_t j = 0; j < c.size(); ++j) {
      if (j == i) continue;
      for (int k = 0; k < 4; ++k)
        for (int l = 0; l < 4; ++l) w = std::min(w, 0.5 * cv::norm(c[i][k] - c[j][l]));
    }
    const int win = std::max(1, static_cast<int>(w));
    cv::cornerSubPix(grey, c[i], cv::Size(win, win), cv::Size(-1, -1), criteria);
  }
}

namespace {

// Bilinear sample of an 8-bit image; false outside.
bool SampleBilinear(const cv::Mat& g, double x, double y, double* v) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= g.cols || y0 + 1 >= g.rows) return false;
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = g.ptr<uint8_t>(y0);
  const uint8_t* r1 = g.ptr<uint8_t>(y0 + 1);
  *v = (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
  return true;
}

}  // namespace

bool RefineCornersByEdgeLines(const cv::Mat& grey, int marker_bits, const MarkerDetectorOptions& options,
                              std::vector<cv::Point2f>* corners) {
  auto& c = *corners;
  const double module_px = cv::arcLength(c, true) / 4.0 / (marker_bits + 2);
  // Search the edge within +-R of the contour: inside that the marker's black
  // border (1 module) and outside its white quiet zone, so no other edge.
  const double R = std::clamp(options.edge_search_modules * module_px, 1.5, 6.0);
  const double step = 0.25;
  const int m = static_cast<int>(R / step);
  cv::Point2d centre(0, 0);
  for (const auto& p : c) centre += 0.25 * cv::Point2d(p);
  cv::Vec3d lines[4];
  std::vector<double> v(2 * m + 1);
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d a = c[k], b = c[(k + 1) % 4];
    cv::Point2d d = b - a;
    const double len = std::hypot(d.x, d.y);
    if (len < 4) return false;
    d *= 1.0 / len;
    cv::Point2d n(-d.y, d.x);
    if ((a - centre).dot(n) < 0) n = -n;  // outward: dark border inside, white outside
    std::vector<cv::Point2f> pts;
    // Skip the ends: near a corner the profile crosses the other edge too.
    const double t0 = options.edge_skip_fraction * len;
    for (double t = t0; t <= len - t0; t += 0.5) {
      const cv::Point2d p = a + t * d;
      bool inside = true;
      for (int i = -m; i <= m && inside; ++i) inside = SampleBilinear(grey, p.x + n.x * i * step, p.y + n.y * i * step, &v[i + m]);
      if (!inside) continue;
      // Strongest dark -> bright step along the outward normal; parabolic peak.
      int best = -1;
      double best_g = 0;
      for (int i = 1; i + 1 < static_cast<int>(v.size()); ++i) {
        const double gr = v[i + 1] - v[i - 1];
        if (gr > best_g) {
          best_g = gr;
          best = i;
        }
      }
      if (best < 2 || best + 2 >= static_cast<int>(v.size())) continue;
      const double gm = v[best] - v[best - 2], g0 = v[best + 1] - v[best - 1], gp = v[best + 2] - v[best];
      const double den = gm - 2 * g0 + gp;
      const double off = den != 0 ? 0.5 * (gm - gp) / den : 0;
      if (std::abs(off) > 1) continue;
      const cv::Point2d e = p + n * ((best - m + off) * step);
      pts.emplace_back(static_cast<float>(e.x), static_cast<float>(e.y));
    }
    if (pts.size() < 4) return false;
    // Total least squares line, refitted once without points > 0.5 px off.
    for (int pass = 0; pass < 2; ++pass) {
      cv::Vec4f lf;
      cv::fitLine(pts, lf, cv::DIST_L2, 0, 0.01, 0.01);
      const cv::Point2d dir(lf[0], lf[1]), p0(lf[2], lf[3]), nn(-dir.y, dir.x);
      lines[k] = cv::Vec3d(nn.x, nn.y, -nn.dot(p0));
      if (pass == 0) {
        std::vector<cv::Point2f> keep;
        for (const auto& q : pts)
          if (std::abs(nn.dot(cv::Point2d(q) - p0)) < 0.5) keep.push_back(q);
        if (keep.size() < 4) break;
        pts.swap(keep);
      }
    }
  }
  std::vector<cv::Point2f> out(4);
  for (int k = 0; k < 4; ++k) {
    const cv::Vec3d x = lines[(k + 3) % 4].cross(lines[k]);
    if (std::abs(x[2]) < 1e-9) return false;
    out[k] = cv::Point2f(static_cast<float>(x[0] / x[2]), static_cast<float>(x[1] / x[2]));
    // A corner far from the contour's means a bad line (occlusion, clutter).
    if (cv::norm(out[k] - c[k]) > std::max(1.5, options.edge_max_move_modules * module_px)) return false;
  }
  c = out;
  return true;
}

}  // namespace internal

Status MarkerDetectorOptions::Check() const {
  if (dictionary.empty() && dictionary_file.empty()) {
    return InvalidArgument("marker detector: set a dictionary name or a dictionary file");
  }
  if (subpix_window < 1 || subpix_window > 50) {
    return InvalidArgument("marker detector: subpix_window must be in [1, 50], got " + std::to_string(subpix_window));
  }
  if (refinement != "subpix" && refinement != "contour" && refinement != "none" && refinement != "lines") {
    return InvalidArgument("marker detector: refinement must be subpix, lines, contour or none, got \"" + refinement +
                           "\"");
  }
  if (!(edge_search_modules > 0)) return InvalidArgument("marker detector: edge_search_modules must be > 0");
  if (!(edge_skip_fraction >= 0 && edge_skip_fraction < 0.4))
    return InvalidArgument("marker detector: edge_skip_fraction must be in [0, 0.4)");
  if (!(edge_max_move_modules > 0)) return InvalidArgument("marker detector: edge_max_move_modules must be > 0");
  if (!(relative_window >= 0)) return InvalidArgument("marker detector: relative_window must be >= 0");
  if (subpix_max_iterations < 1) return InvalidArgument("marker detector: subpix_max_iterations must be >= 1");
  if (!(subpix_min_accuracy > 0)) return InvalidArgument("marker detector: subpix_min_accuracy must be > 0");
  return Status::Ok();
}

std::vector<std::string> PredefinedDictionaryNames() {
  std::vector<std::string> names;
  for (const auto& [n, id] : DictionaryTable()) names.push_back(n);
  return names;
}

Result<GrayImage> ReadGrayImage(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return NotFound("image " + path.string() + " does not exist");
  cv::Mat img;
  try {
    img = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception& e) {
    return DataLoss("image " + path.string() + ": " + e.what());
  }
  if (img.empty()) return DataLoss("image " + path.string() + ": cannot decode (not an image OpenCV reads)");
  if (img.depth() != CV_8U) img.convertTo(img, CV_8U);
  GrayImage out;
  out.width = img.cols;
  out.height = img.rows;
  out.pixels.resize(static_cast<size_t>(img.cols) * img.rows);
  for (int r = 0; r < img.rows; ++r) std::copy_n(img.ptr<uint8_t>(r), img.cols, out.pixels.data() + r * img.cols);
  return out;
}

Result<std::vector<MarkerDetection>> DetectMarkers(const GrayImage& image, const MarkerDetectorOptions& options) {
  CLOSECAP_RETURN_IF_ERROR(options.Check());
  if (image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height) {
    return InvalidArgument("marker detector: image size " + std::to_string(image.width) + "x" +
                           std::to_string(image.height) + " does not match its " +
                           std::to_string(image.pixels.size()) + " bytes");
  }
  CLOSECAP_ASSIGN_OR_RETURN(auto dict, internal::LoadDictionary(options.dictionary, options.dictionary_file));
  std::vector<std::vector<cv::Point2f>> corners, rejected;
  std::vector<int> ids;
  try {
    const cv::Mat grey = internal::AsMat(image);
    auto params = internal::MakeDetectorParameters(options);
    const bool own_subpix = options.refinement == "subpix" && options.relative_window > 0;
    const bool lines = options.refinement == "lines";
    if (own_subpix || lines || options.refinement == "none")
      params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
    if (options.refinement == "contour") params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_CONTOUR;
    cv::aruco::detectMarkers(grey, dict, corners, ids, params, rejected);
    if (own_subpix) internal::RefineCornersSubPix(grey, dict->markerSize, options, &corners);
    if (lines) {
      // A marker whose edges do not fit (partly occluded, clutter at its
      // border) keeps its contour corners rather than a bad line intersection.
      for (auto& c : corners) internal::RefineCornersByEdgeLines(grey, dict->markerSize, options, &c);
    }
  } catch (const cv::Exception& e) {
    return Internal(std::string("aruco detectMarkers failed: ") + e.what());
  }
  std::vector<MarkerDetection> out(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    out[i].id = ids[i];
    for (int k = 0; k < 4; ++k) out[i].corners[k] = Eigen::Vector2d(corners[i][k].x, corners[i][k].y);
  }
  std::sort(out.begin(), out.end(), [](const MarkerDetection& a, const MarkerDetection& b) {
    if (a.id != b.id) return a.id < b.id;
    if (a.corners[0].y() != b.corners[0].y()) return a.corners[0].y() < b.corners[0].y();
    return a.corners[0].x() < b.corners[0].x();
  });
  return out;
}

Result<std::vector<MarkerDetection>> DetectMarkersInFile(const std::filesystem::path& image,
                                                         const MarkerDetectorOptions& options) {
  CLOSECAP_ASSIGN_OR_RETURN(GrayImage img, ReadGrayImage(image));
  auto r = DetectMarkers(img, options);
  if (!r.ok()) return r.status().WithContext("image " + image.string());
  return r;
}

std::string MarkersToCsv(const std::string& image_name, const std::vector<MarkerDetection>& markers,
                         bool with_header) {
  std::string out = with_header ? "image,id,corner,x,y\n" : "";
  std::string name = image_name;
  if (name.find_first_of(",\"\n") != std::string::npos) {  // RFC 4180 quoting
    std::string q = "\"";
    for (char c : name) q += (c == '"') ? std::string("\"\"") : std::string(1, c);
    name = q + "\"";
  }
  char buf[128];
  for (const auto& m : markers) {
    for (int k = 0; k < 4; ++k) {
      std::snprintf(buf, sizeof(buf), ",%d,%d,%.4f,%.4f\n", m.id, k, m.corners[k].x(), m.corners[k].y());
      out += name;
      out += buf;
    }
  }
  return out;
}

}  // namespace closecap::world
