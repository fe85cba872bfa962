// `closecap ik` on plain files, driving build/bin/closecap: a synthetic grasp
// take written by `closecap actor-motion --sensors`, with the LIBERTY noise
// model added, solved back to fingertip positions against the generator's
// truth; and every bad-input case with its named error or warning and exit code.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <sstream>

#include <nlohmann/json.hpp>

#include "pipeline/fs.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/motion.h"
#include "pipeline/skeleton/skeleton.h"
#include "tests/common/child_process.h"

namespace closecap {
namespace {

const std::string kBin = std::string(CLOSECAP_BIN_DIR) + "/closecap";
const std::string kSkeleton = std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml";
const std::string kMarkerSet = std::string(CLOSECAP_SOURCE_DIR) + "/configs/marker_sets/intricate_two_hand.yaml";
// LIBERTY noise per axis (docs/ground_truth.md, FIELD_NOTES): 0.71 mm, 0.15 deg.
constexpr double kPosSigmaM = 0.71e-3;
constexpr double kRotSigmaRad = 0.15 * M_PI / 180.0;

const fs::path kTestRoot = fs::temp_directory_path() / ("closecap_ik_command_test_" + std::to_string(::getpid()));
// Removes the test's folder when the program ends (defined after kTestRoot, so destroyed before it).
struct CleanUp {
  ~CleanUp() {
    std::error_code ec;
    fs::remove_all(kTestRoot, ec);
  }
} clean_up;

fs::path TestDir(const std::string& name) {
  const fs::path d = kTestRoot / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::vector<std::string> Cells(const std::string& line) {
  std::vector<std::string> c;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) c.push_back(cell);
  return c;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> l;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) l.push_back(line);
  return l;
}

std::string Join(const std::vector<std::string>& c) {
  std::string s;
  for (size_t i = 0; i < c.size(); ++i) s += (i ? "," : "") + c[i];
  return s;
}

// The take `closecap actor-motion --sensors` writes with its defaults (adult, intricate_two_hand, a
// cylinder at (0.12, 0.32, 1.05), seed 1), shared by the tests: written once per process.
struct Take {
  fs::path csv;
  std::vector<std::string> lines;  // header first
};
const Take& SyntheticTake() {
  static Take t = [] {
    Take k;
    k.csv = TestDir("take") / "take.csv";
    auto [rc, out] = testing::Sh(kBin + " actor-motion --skeleton " + kSkeleton + " --marker-set " + kMarkerSet +
                                 " --sensors " + k.csv.string());
    EXPECT_EQ(rc, 0) << out;
    auto text = ReadFile(k.csv);
    EXPECT_TRUE(text.ok());
    if (text.ok()) k.lines = Lines(*text);
    return k;
  }();
  return t;
}

// The first `frames` frames of the take (header kept), each row passed through `edit` (return false to drop it).
std::string TakePrefix(int frames, const std::function<bool(std::vector<std::string>&)>& edit = nullptr) {
  const Take& t = SyntheticTake();
  std::string out = t.lines.at(0) + "\n";
  for (size_t i = 1; i < t.lines.size(); ++i) {
    auto c = Cells(t.lines[i]);
    if (std::stoi(c[0]) >= frames) break;
    if (edit && !edit(c)) continue;
    out += Join(c) + "\n";
  }
  return out;
}

struct IkRun {
  int rc = -1;
  std::string out;
  nlohmann::json qa;
};
IkRun RunIk(const fs::path& csv, const fs::path& out_dir, const std::string& extra = "") {
  IkRun r;
  std::tie(r.rc, r.out) = testing::Sh(kBin + " ik " + csv.string() + " --skeleton " + kSkeleton + " --marker-set " +
                                      kMarkerSet + " -o " + out_dir.string() + " " + extra);
  if (auto q = ReadFile(out_dir / "qa.json"); q.ok()) r.qa = nlohmann::json::parse(*q, nullptr, false);
  return r;
}

// joints.csv back to poses: <Joint>_<x|y|z> columns and root_x..root_qz.
struct SolvedPose {
  Rigid3 world_from_root;
  skeleton::JointAngles angles;
};
std::map<uint64_t, SolvedPose> ReadJoints(const fs::path& path, const skeleton::Skeleton& sk) {
  std::map<uint64_t, SolvedPose> out;
  auto text = ReadFile(path);
  EXPECT_TRUE(text.ok());
  if (!text.ok()) return out;
  const auto lines = Lines(*text);
  const auto header = Cells(lines.at(0));
  for (size_t l = 1; l < lines.size(); ++l) {
    const auto c = Cells(lines[l]);
    SolvedPose p;
    p.angles = sk.ZeroAngles();
    double root[7] = {0, 0, 0, 1, 0, 0, 0};
    for (size_t i = 2; i < header.size(); ++i) {
      const std::string& h = header[i];
      const double v = std::stod(c[i]);
      static const std::vector<std::string> kRoot = {"root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz"};
      auto it = std::find(kRoot.begin(), kRoot.end(), h);
      if (it != kRoot.end()) {
        root[it - kRoot.begin()] = v;
        continue;
      }
      const int j = sk.Find(h.substr(0, h.size() - 2));
      EXPECT_GE(j, 0) << h;
      if (j >= 0) p.angles[j][h.back() - 'x'] = v;
    }
    p.world_from_root = Rigid3(Quat(root[3], root[4], root[5], root[6]).normalized(), Vec3(root[0], root[1], root[2]));
    out[std::stoull(c[0])] = p;
  }
  return out;
}

// Fingertip (end site "*Tip") RMS against the generator's truth, metres, over the frames of `solved`.
double FingertipRms(const skeleton::Skeleton& sk, const skeleton::Motion& truth,
                    const std::map<uint64_t, SolvedPose>& solved) {
  double s2 = 0;
  int n = 0;
  for (const auto& [f, p] : solved) {
    const auto est = skeleton::ForwardKinematics(sk, p.world_from_root, p.angles);
    const auto& tf = truth.frames.at(f);
    const auto tru = skeleton::ForwardKinematics(sk, tf.world_from_root, tf.angles);
    for (size_t j = 0; j < sk.joints.size(); ++j) {
      const auto& name = sk.joints[j].name;
      if (!sk.joints[j].end_site || name.size() < 3 || name.compare(name.size() - 3, 3, "Tip") != 0) continue;
      if (name.rfind("Right", 0) != 0) continue;  // the rig's sensors are on the right hand's fingers
      s2 += (est[j].translation - tru[j].translation).squaredNorm();
      ++n;
    }
  }
  return std::sqrt(s2 / std::max(n, 1));
}

TEST(IkCommand, SolvesASyntheticTakeToItsFingertips) {
  const Take& take = SyntheticTake();
  ASSERT_GT(take.lines.size(), 100u);
  // The truth: the same generator call as `closecap actor-motion` with its defaults.
  auto sk = skeleton::LoadSkeleton(kSkeleton);
  ASSERT_TRUE(sk.ok());
  auto ms = skeleton::LoadMarkerSet(kMarkerSet);
  ASSERT_TRUE(ms.ok());
  ASSERT_TRUE(skeleton::BindMarkerSet(*sk, &*ms).ok());
  skeleton::GraspObject obj;
  obj.name = "cylinder";
  obj.signed_distance = skeleton::CylinderSdf(0.035, 0.08);
  obj.world_from_object = Rigid3(Quat::Identity(), Vec3(0.12, 0.32, 1.05));
  auto truth = skeleton::GenerateGraspMotion(*sk, skeleton::StandingRootPose(*sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ()),
                                             obj, skeleton::MotionOptions{});
  ASSERT_TRUE(truth.ok()) << truth.status().ToString();
  // That it is the command's take: every sensor row agrees with the truth's FK (9 digits written).
  const auto traj = skeleton::SensorTrajectories(*sk, *ms, *truth);
  double worst = 0;
  for (size_t i = 1; i < take.lines.size(); ++i) {
    const auto c = Cells(take.lines[i]);
    const int s = ms->FindStation(std::stoi(c[4]));
    if (s < 0) continue;  // the object's row
    worst = std::max(worst, (traj.at(std::stoul(c[0]))[s].translation -
                             Vec3(std::stod(c[5]), std::stod(c[6]), std::stod(c[7]))).norm());
  }
  ASSERT_LT(worst, 1e-6);

  // Noise-free first: what the solve itself costs (priors' bias on a real grasp motion).
  const fs::path clean_out = TestDir("clean");
  IkRun clean = RunIk(take.csv, clean_out);
  ASSERT_EQ(clean.rc, 0) << clean.out;
  for (const char* f : {"joints.csv", "motion.bvh", "qa.json", "qa.svg", "skeleton.yaml"})
    EXPECT_TRUE(fs::exists(clean_out / f)) << f;
  EXPECT_EQ(clean.qa.at("frames").get<size_t>(), truth->frames.size());
  EXPECT_EQ(clean.qa.at("object_rows_ignored").get<size_t>(), truth->frames.size());
  const auto clean_poses = ReadJoints(clean_out / "joints.csv", *sk);
  ASSERT_EQ(clean_poses.size(), truth->frames.size());
  const double clean_rms = FingertipRms(*sk, *truth, clean_poses);

  // Then with the LIBERTY noise model on every sensor sample (seeded).
  std::mt19937_64 rng(15);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::string noisy = take.lines[0] + "\n";
  for (size_t i = 1; i < take.lines.size(); ++i) {
    auto c = Cells(take.lines[i]);
    if (c[4] != "0") {
      Vec3 p(std::stod(c[5]), std::stod(c[6]), std::stod(c[7]));
      Quat q(std::stod(c[8]), std::stod(c[9]), std::stod(c[10]), std::stod(c[11]));
      p += kPosSigmaM * Vec3(n01(rng), n01(rng), n01(rng));
      Vec3 dr = kRotSigmaRad * Vec3(n01(rng), n01(rng), n01(rng));
      q = (Quat(Eigen::AngleAxisd(dr.norm(), dr.normalized())) * q).normalized();
      char buf[200];
      std::snprintf(buf, sizeof buf, "%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f", p.x(), p.y(), p.z(), q.w(), q.x(), q.y(), q.z());
      c.resize(5);
      c.push_back(buf);
    }
    noisy += Join(c) + "\n";
  }
  const fs::path noisy_dir = TestDir("noisy");
  ASSERT_TRUE(WriteFileAtomic(noisy_dir / "take.csv", noisy).ok());
  IkRun run = RunIk(noisy_dir / "take.csv", noisy_dir / "out");
  ASSERT_EQ(run.rc, 0) << run.out;
  const auto poses = ReadJoints(noisy_dir / "out" / "joints.csv", *sk);
  ASSERT_EQ(poses.size(), truth->frames.size());
  const double rms = FingertipRms(*sk, *truth, poses);
  // The same without the offline smoother (--raw): per-frame IK on the noisy samples.
  IkRun raw = RunIk(noisy_dir / "take.csv", noisy_dir / "raw", "--raw");
  ASSERT_EQ(raw.rc, 0) << raw.out;
  EXPECT_EQ(raw.qa.at("smoothed"), false);
  EXPECT_EQ(run.qa.at("smoothed"), true);
  const double raw_rms = FingertipRms(*sk, *truth, ReadJoints(noisy_dir / "raw" / "joints.csv", *sk));
  std::printf("closecap ik on actor-motion's take (%zu frames): fingertip rms %.3f mm noise-free, %.3f mm with "
              "LIBERTY noise (%.3f mm --raw)\n", poses.size(), clean_rms * 1e3, rms * 1e3, raw_rms * 1e3);
  // Noise-free: the fingertip sensors fix the fingers exactly; what is left is the priors' bias and the
  // smoother's attenuation of the fastest motion (measured 0.06 mm).
  EXPECT_LT(clean_rms, 0.1e-3);
  // With noise: a fingertip read off its own sensor alone would be off by the sensor's 3-D position noise,
  // sqrt(3) * 0.71 = 1.23 mm RMS (the 0.15 deg orientation noise adds 0.05 mm over the ~1.5 cm lever to the
  // tip). The solve may not do worse than trusting each sensor alone: the bound is that figure plus the
  // noise-free bias.
  EXPECT_LT(rms, std::sqrt(3.0) * kPosSigmaM + 0.05e-3 + clean_rms);
  EXPECT_LT(raw_rms, std::sqrt(3.0) * kPosSigmaM + 0.05e-3 + clean_rms);
  // Smoothing over past and future frames must not cost accuracy against the per-frame solve.
  EXPECT_LE(rms, raw_rms);
}

TEST(IkCommand, SensorNamingNoMarkerSetSensorIsAnError) {
  const fs::path d = TestDir("unknown_sensor");
  ASSERT_TRUE(WriteFileAtomic(d / "take.csv", TakePrefix(20, [](std::vector<std::string>& c) {
                if (c[0] == "3" && c[3] == "right_index_tip") c[3] = "right_idx_tip";
                return true;
              })).ok());
  IkRun r = RunIk(d / "take.csv", d / "out");
  EXPECT_EQ(r.rc, 2) << r.out;
  // File and line, the column, the name and the marker set's sensors.
  EXPECT_NE(r.out.find((d / "take.csv").string() + ":"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("column name: 'right_idx_tip' (station 2) names no sensor of marker set intricate_two_hand"),
            std::string::npos) << r.out;
  EXPECT_NE(r.out.find("sensors: right_thumb_tip, right_index_tip,"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(d / "out" / "joints.csv"));

  // A known name on another station: the file and the marker set disagree about the rig.
  ASSERT_TRUE(WriteFileAtomic(d / "station.csv", TakePrefix(20, [](std::vector<std::string>& c) {
                if (c[0] == "4" && c[3] == "right_hand_back") c[4] = "9";
                return true;
              })).ok());
  IkRun st = RunIk(d / "station.csv", d / "out");
  EXPECT_EQ(st.rc, 2) << st.out;
  EXPECT_NE(st.out.find("column station: sensor right_hand_back is station 6 in marker set intricate_two_hand, the "
                        "file says 9"), std::string::npos) << st.out;

  // No skeleton or marker set at all: a usage error, not a crash.
  auto [rc, out] = testing::Sh(kBin + " ik " + (d / "station.csv").string() + " -o " + (d / "out").string());
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("give --skeleton and --marker-set, or --actor"), std::string::npos) << out;
}

TEST(IkCommand, NanValueDropsTheSensorFromThatFrame) {
  const fs::path d = TestDir("nan");
  ASSERT_TRUE(WriteFileAtomic(d / "take.csv", TakePrefix(30, [](std::vector<std::string>& c) {
                if (c[0] == "5" && c[3] == "right_ring_tip") c[6] = "nan";
                return true;
              })).ok());
  IkRun r = RunIk(d / "take.csv", d / "out");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("warning: " + (d / "take.csv").string() +
                       ": 1 sensor samples with NaN values dropped from their frame (right_ring_tip 1; first in frame 5)"),
            std::string::npos) << r.out;
  EXPECT_EQ(r.qa.at("nan_samples_dropped").get<int>(), 1);
  EXPECT_EQ(r.qa.at("frames").get<int>(), 30);  // the frame stays, solved from its other sensors
  for (const auto& s : r.qa.at("sensors"))
    if (s.at("name") == "right_ring_tip") EXPECT_EQ(s.at("samples").get<int>(), 29);
}

TEST(IkCommand, FrameWithEverySensorNanIsSkipped) {
  const fs::path d = TestDir("all_nan");
  ASSERT_TRUE(WriteFileAtomic(d / "take.csv", TakePrefix(30, [](std::vector<std::string>& c) {
                if (c[0] == "7" && c[4] != "0")
                  for (int k = 5; k < 12; ++k) c[k] = "NaN";
                return true;
              })).ok());
  IkRun r = RunIk(d / "take.csv", d / "out");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("12 sensor samples with NaN values dropped"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("frame 7 (line "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(") skipped: every sensor in it is NaN"), std::string::npos) << r.out;
  EXPECT_EQ(r.qa.at("frames_skipped").get<int>(), 1);
  EXPECT_EQ(r.qa.at("frames").get<int>(), 29);
  // A skipped frame is a hole in the output, not a gap in the input's time.
  EXPECT_EQ(r.qa.at("time_gaps").get<int>(), 0);
}

TEST(IkCommand, GapInTimeIsAWarningNamingTheFrames) {
  const fs::path d = TestDir("gap");
  ASSERT_TRUE(WriteFileAtomic(d / "take.csv", TakePrefix(40, [](std::vector<std::string>& c) {
                const int f = std::stoi(c[0]);
                return f < 10 || f > 14;
              })).ok());
  IkRun r = RunIk(d / "take.csv", d / "out");
  ASSERT_EQ(r.rc, 0) << r.out;
  // 6 frame steps of 1/240 s between frames 9 and 15.
  EXPECT_NE(r.out.find("gap in time between frames 9 and 15: 25.0 ms (5 frames missing; a frame is 4.17 ms)"),
            std::string::npos) << r.out;
  EXPECT_EQ(r.qa.at("time_gaps").get<int>(), 1);
  EXPECT_EQ(r.qa.at("frames").get<int>(), 35);
}

TEST(IkCommand, EmptyAndMissingFilesAreErrors) {
  const fs::path d = TestDir("empty");
  ASSERT_TRUE(WriteFileAtomic(d / "take.csv", "").ok());
  IkRun empty = RunIk(d / "take.csv", d / "out");
  EXPECT_EQ(empty.rc, 2) << empty.out;
  EXPECT_NE(empty.out.find((d / "take.csv").string() + ": empty file"), std::string::npos) << empty.out;

  ASSERT_TRUE(WriteFileAtomic(d / "header_only.csv", SyntheticTake().lines.at(0) + "\n").ok());
  IkRun header = RunIk(d / "header_only.csv", d / "out");
  EXPECT_EQ(header.rc, 2) << header.out;
  EXPECT_NE(header.out.find("header_only.csv: no data rows after the header"), std::string::npos) << header.out;

  IkRun missing = RunIk(d / "nope.csv", d / "out");
  EXPECT_EQ(missing.rc, 2) << missing.out;
  EXPECT_NE(missing.out.find((d / "nope.csv").string() + ": no such file"), std::string::npos) << missing.out;

  ASSERT_TRUE(WriteFileAtomic(d / "garbage.csv", TakePrefix(5, [](std::vector<std::string>& c) {
                if (c[0] == "2" && c[3] == "right_hand_back") c[9] = "0.1x";
                return true;
              })).ok());
  IkRun garbage = RunIk(d / "garbage.csv", d / "out");
  EXPECT_EQ(garbage.rc, 2) << garbage.out;
  EXPECT_NE(garbage.out.find("column qx: not a number: \"0.1x\""), std::string::npos) << garbage.out;
  EXPECT_FALSE(fs::exists(d / "out" / "joints.csv"));
}

TEST(IkCommand, ActorCalibrationOverridesTheFiles) {
  const fs::path d = TestDir("actor");
  ASSERT_TRUE(WriteFileAtomic(d / "take.csv", TakePrefix(20)).ok());
  // A calibration directory missing its marker set: named.
  fs::create_directories(d / "calib");
  fs::copy_file(kSkeleton, d / "calib" / "skeleton.yaml");
  IkRun incomplete = RunIk(d / "take.csv", d / "out", "--actor " + (d / "calib").string());
  EXPECT_EQ(incomplete.rc, 2) << incomplete.out;
  EXPECT_NE(incomplete.out.find("no marker_set.yaml in " + (d / "calib").string()), std::string::npos)
      << incomplete.out;
  // Complete: used instead of --skeleton/--marker-set, given as the directory or a file in it. The
  // --skeleton given (small_hands) would not be used.
  fs::copy_file(kMarkerSet, d / "calib" / "marker_set.yaml");
  for (const fs::path& actor : {d / "calib", d / "calib" / "skeleton.yaml"}) {
    auto [rc, out] = testing::Sh(kBin + " ik " + (d / "take.csv").string() + " --skeleton " + CLOSECAP_SOURCE_DIR +
                                 "/configs/skeletons/small_hands.yaml --marker-set " + kMarkerSet + " --actor " +
                                 actor.string() + " -o " + (d / "out").string());
    ASSERT_EQ(rc, 0) << out;
    auto qa = nlohmann::json::parse(*ReadFile(d / "out" / "qa.json"));
    EXPECT_EQ(qa.at("skeleton"), "adult");
    EXPECT_EQ(qa.at("actor"), actor.string());
    EXPECT_EQ(*ReadFile(d / "out" / "skeleton.yaml"), *ReadFile(kSkeleton));
  }
}

}  // namespace
}  // namespace closecap
