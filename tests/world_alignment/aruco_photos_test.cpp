// `closecap markers` on real photos (opencv_contrib tutorial images) against the
// gold corners of opencv_contrib's own test (gt_corners.txt, +-1 px).
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "pipeline/fs.h"
#include "stages/world_alignment/aruco.h"

namespace fs = std::filesystem;

namespace {

const fs::path kData = fs::path(CLOSECAP_SHARED_DATA) / "aruco_photos";
const fs::path kBin = fs::path(CLOSECAP_BIN_DIR) / "closecap";

struct Gold {
  std::string dict;  // DICT_* name or a dictionary file name in kData
  std::map<int, std::array<Eigen::Vector2d, 4>> corners;
};

// gt_corners.txt: `image dictionary marker_id x0 y0 x1 y1 x2 y2 x3 y3`, # comments.
std::map<std::string, Gold> ReadGold() {
  std::map<std::string, Gold> gold;
  std::ifstream in(kData / "gt_corners.txt");
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    std::string image, dict;
    int id;
    std::array<Eigen::Vector2d, 4> c;
    ss >> image >> dict >> id;
    for (auto& p : c) ss >> p.x() >> p.y();
    EXPECT_FALSE(ss.fail()) << "bad gt line: " << line;
    gold[image].dict = dict;
    gold[image].corners[id] = c;
  }
  return gold;
}

// image,id,corner,x,y -> id -> corners
std::map<int, std::array<Eigen::Vector2d, 4>> ReadCsv(const fs::path& path, std::string* header) {
  std::map<int, std::array<Eigen::Vector2d, 4>> out;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  *header = line;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string tok;
    while (std::getline(ss, tok, ',')) f.push_back(tok);
    EXPECT_EQ(f.size(), 5u) << line;
    if (f.size() != 5) continue;
    const int id = std::stoi(f[1]), k = std::stoi(f[2]);
    EXPECT_TRUE(k >= 0 && k < 4) << line;
    out[id][k] = Eigen::Vector2d(std::stod(f[3]), std::stod(f[4]));
  }
  return out;
}

// Per-process names: ctest runs the cases of this binary in parallel processes.
fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() / ("closecap_world_" + std::to_string(::getpid()) + "_" + name);
}

int RunCommand(const std::string& cmd) {
  return std::system((cmd + " 2>" + TempPath("stderr.txt").string()).c_str());
}

std::string LastStderr() {
  auto r = closecap::ReadFile(TempPath("stderr.txt"));
  return r.ok() ? *r : "";
}

class ArucoPhotos : public ::testing::TestWithParam<std::string> {};

// The gold corners are opencv_contrib's test output with CORNER_REFINE_NONE:
// integer contour corners (the outermost dark pixels, so ~0.5 px inside the
// true edge corner). `--refine none` must reproduce them within the stated
// +-1 px; the default sub-pixel corners move outwards by 0.5 px on average and
// differ by up to ~1.9 px on these small (30-45 px), blurred markers, so they
// get 2 px here and their accuracy is measured by the board fit below.
void CheckAgainstGold(const std::string& image, const std::string& refine, double max_px, double max_mean_px) {
  auto gold = ReadGold();
  ASSERT_TRUE(gold.count(image)) << image << " not in gt_corners.txt";
  const Gold& g = gold[image];
  const bool custom = g.dict.rfind("DICT_", 0) != 0;
  const fs::path out = TempPath(image + "." + refine + ".csv");
  fs::remove(out);
  std::string cmd = kBin.string() + " markers " + (kData / image).string() +
                    (custom ? " --dict-file " + (kData / g.dict).string() : " --dict " + g.dict) + " --refine " +
                    refine + " -o " + out.string();
  ASSERT_EQ(RunCommand(cmd), 0) << cmd << "\n" << LastStderr();
  std::string header;
  auto found = ReadCsv(out, &header);
  EXPECT_EQ(header, "image,id,corner,x,y");
  double max_err = 0, sum = 0;
  int n = 0;
  for (const auto& [id, gc] : g.corners) {
    ASSERT_TRUE(found.count(id)) << image << ": marker " << id << " not found";
    for (int k = 0; k < 4; ++k) {
      const double e = (found[id][k] - gc[k]).norm();
      // Per coordinate, as in opencv_contrib's test (EXPECT_NEAR on x and y).
      EXPECT_LE((found[id][k] - gc[k]).cwiseAbs().maxCoeff(), max_px) << image << " (" << refine << ") marker " << id << " corner " << k << ": found " << found[id][k].transpose()
                        << ", gold " << gc[k].transpose();
      max_err = std::max(max_err, e);
      sum += e;
      ++n;
    }
  }
  // No extra markers either: these photos show exactly the gold set.
  EXPECT_EQ(found.size(), g.corners.size());
  EXPECT_LE(sum / n, max_mean_px);
  std::printf("[ measured ] %s --refine %s: %zu markers, corner difference to gold mean %.3f px, max %.3f px\n",
              image.c_str(), refine.c_str(), g.corners.size(), sum / n, max_err);
  fs::remove(out);
}

TEST_P(ArucoPhotos, UnrefinedCornersMatchGoldWithin1px) {
  ASSERT_TRUE(fs::exists(kData / "gt_corners.txt")) << "test data missing: " << kData;
  CheckAgainstGold(GetParam(), "none", 1.0, 0.2);
}

TEST_P(ArucoPhotos, SubpixCornersFindEveryGoldMarker) {
  ASSERT_TRUE(fs::exists(kData / "gt_corners.txt")) << "test data missing: " << kData;
  CheckAgainstGold(GetParam(), "subpix", 2.0, 0.8);
}

// The edge-line refinement against the gold. Measured per coordinate: max
// 0.96 px (singlemarkers), 1.53 px (gboriginal), mean 0.61 / 0.74 px, and on
// gboriginal the difference is systematic: 0.54 px outwards along the corner
// bisector on average, i.e. the gold (unrefined: outermost dark pixel,
// rounded to integers) sits inside the true edge corner, and the gold corners
// fit the flat board with 0.72 px RMS against 0.42 px for these (test below),
// so the gold cannot check refined corners to 1 px; the 1 px check against
// true corners is CameraPose.EveryRefinedCornerWithin1pxOfTruth.
TEST_P(ArucoPhotos, LinesCornersFindEveryGoldMarker) {
  ASSERT_TRUE(fs::exists(kData / "gt_corners.txt")) << "test data missing: " << kData;
  CheckAgainstGold(GetParam(), "lines", 1.6, 0.8);
}

// Accuracy on a real photo without exact ground truth: the 35 markers of
// gboriginal.png are a flat 5 x 7 grid board, so after undistortion (the
// tutorial's camera parameters) all 140 corners must fit one homography of the
// board plane. Board geometry: ours (ids row-major, marker side 1, gap `ratio`,
// fitted), not GridBoard's axes.
double BoardHomographyRms(const std::vector<closecap::world::MarkerDetection>& m, double* best_ratio) {
  const cv::Mat k = (cv::Mat_<double>(3, 3) << 628.158, 0, 324.099, 0, 628.156, 260.908, 0, 0, 1);
  const cv::Mat d = (cv::Mat_<double>(1, 5) << 0.0995485, -0.206384, 0.00754589, 0.00336531, 0);
  std::vector<cv::Point2f> img, und;
  for (const auto& x : m)
    for (const auto& c : x.corners) img.emplace_back(c.x(), c.y());
  cv::undistortPoints(img, und, k, d, cv::noArray(), k);
  double best = 1e9;
  for (double ratio = 0.05; ratio < 0.5; ratio += 0.001) {
    std::vector<cv::Point2f> obj;
    for (const auto& x : m) {
      const float u = (x.id % 5) * (1 + ratio), v = (x.id / 5) * (1 + ratio);
      obj.insert(obj.end(), {{u, v}, {u + 1, v}, {u + 1, v + 1}, {u, v + 1}});
    }
    const cv::Mat h = cv::findHomography(obj, und, 0);
    std::vector<cv::Point2f> proj;
    cv::perspectiveTransform(obj, proj, h);
    double s = 0;
    for (size_t i = 0; i < proj.size(); ++i) s += std::pow(cv::norm(proj[i] - und[i]), 2);
    s = std::sqrt(s / proj.size());
    if (s < best) {
      best = s;
      *best_ratio = ratio;
    }
  }
  return best;
}

TEST(ArucoPhotos, SubpixCornersFitTheFlatBoardBetterThanUnrefined) {
  ASSERT_TRUE(fs::exists(kData / "gboriginal.png")) << "test data missing: " << kData;
  closecap::world::MarkerDetectorOptions opt;
  opt.dictionary_file = (kData / "tutorial_dict.yml").string();
  std::map<std::string, double> rms;
  for (const std::string refine : {"none", "subpix", "contour", "lines"}) {
    opt.refinement = refine;
    auto m = closecap::world::DetectMarkersInFile(kData / "gboriginal.png", opt);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    ASSERT_EQ(m->size(), 35u);
    double ratio = 0;
    rms[refine] = BoardHomographyRms(*m, &ratio);
    std::printf("[ measured ] gboriginal.png --refine %-7s: board homography RMS %.3f px (gap/side %.3f)\n",
                refine.c_str(), rms[refine], ratio);
  }
  EXPECT_LT(rms["subpix"], rms["none"]);
  EXPECT_LT(rms["subpix"], 0.7);
  // Measured 0.417 px: the neighbours 6 px away cap cornerSubPix's window at
  // 1-2 px on this board; the edge lines use the whole side.
  EXPECT_LT(rms["lines"], 0.45);
  EXPECT_LT(rms["lines"], rms["contour"]);
  EXPECT_LT(rms["lines"], rms["subpix"]);
  // The gold corners themselves, for scale (not a bound on ours).
  std::vector<closecap::world::MarkerDetection> gold_m;
  auto gold = ReadGold();  // a named map: the loop must not iterate a temporary's member
  for (const auto& [id, c] : gold["gboriginal.png"].corners) gold_m.push_back({id, c});
  double ratio = 0;
  std::printf("[ measured ] gboriginal.png gold corners: board homography RMS %.3f px\n",
              BoardHomographyRms(gold_m, &ratio));
}

INSTANTIATE_TEST_SUITE_P(Photos, ArucoPhotos, ::testing::Values("singlemarkersoriginal.jpg", "gboriginal.png"),
                         [](const auto& info) { return info.param.substr(0, info.param.find('.')); });

TEST(ArucoPhotos, OutputIsDeterministic) {
  ASSERT_TRUE(fs::exists(kData / "singlemarkersoriginal.jpg")) << "test data missing: " << kData;
  closecap::world::MarkerDetectorOptions opt;
  auto a = closecap::world::DetectMarkersInFile(kData / "singlemarkersoriginal.jpg", opt);
  auto b = closecap::world::DetectMarkersInFile(kData / "singlemarkersoriginal.jpg", opt);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(closecap::world::MarkersToCsv("x", *a), closecap::world::MarkersToCsv("x", *b.operator->()));
}

TEST(ArucoCommand, BadInputsGiveClearErrors) {
  const fs::path out = TempPath("bad.csv");
  fs::remove(out);
  EXPECT_NE(RunCommand(kBin.string() + " markers /nonexistent/img.png -o " + out.string()), 0);
  EXPECT_NE(LastStderr().find("/nonexistent/img.png"), std::string::npos) << LastStderr();
  EXPECT_FALSE(fs::exists(out));

  const fs::path img = TempPath("not_image.png");
  ASSERT_TRUE(closecap::WriteFileAtomic(img, "not a png").ok());
  EXPECT_NE(RunCommand(kBin.string() + " markers " + img.string() + " -o " + out.string()), 0);
  EXPECT_NE(LastStderr().find("cannot decode"), std::string::npos) << LastStderr();

  if (fs::exists(kData / "gboriginal.png")) {
    EXPECT_NE(RunCommand(kBin.string() + " markers " + (kData / "gboriginal.png").string() + " --dict DICT_9X9_1 -o " +
                  out.string()),
              0);
    EXPECT_NE(LastStderr().find("unknown ArUco dictionary \"DICT_9X9_1\""), std::string::npos) << LastStderr();
    const fs::path bad_dict = TempPath("bad_dict.yml");
    ASSERT_TRUE(closecap::WriteFileAtomic(bad_dict, "%YAML:1.0\nnmarkers: 2\nmarkersize: 6\nmarker_0: \"0101\"\n"
                                                    "marker_1: \"101011111011111001001001101100000000\"\n")
                    .ok());
    EXPECT_NE(RunCommand(kBin.string() + " markers " + (kData / "gboriginal.png").string() + " --dict-file " +
                  bad_dict.string() + " -o " + out.string()),
              0);
    EXPECT_NE(LastStderr().find("marker_0 must be 36 characters"), std::string::npos) << LastStderr();
    fs::remove(bad_dict);
  }
  EXPECT_FALSE(fs::exists(out));
  fs::remove(img);
  fs::remove(TempPath("stderr.txt"));
}

}  // namespace
