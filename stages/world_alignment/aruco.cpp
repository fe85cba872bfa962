#include "stages/world_alignment/aruco.h"

#include <opencv2/aruco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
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

}  // namespace internal

Status MarkerDetectorOptions::Check() const {
  if (dictionary.empty() && dictionary_file.empty()) {
    return InvalidArgument("marker detector: set a dictionary name or a dictionary file");
  }
  if (subpix_window < 1 || subpix_window > 50) {
    return InvalidArgument("marker detector: subpix_window must be in [1, 50], got " + std::to_string(subpix_window));
  }
  if (refinement != "subpix" && refinement != "contour" && refinement != "none") {
    return InvalidArgument("marker detector: refinement must be subpix, contour or none, got \"" + refinement + "\"");
  }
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
    if (own_subpix || options.refinement == "none") params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
    if (options.refinement == "contour") params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_CONTOUR;
    cv::aruco::detectMarkers(grey, dict, corners, ids, params, rejected);
    if (own_subpix) internal::RefineCornersSubPix(grey, dict->markerSize, options, &corners);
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
