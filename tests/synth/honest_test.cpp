// Honest ground truth (issue 12, helper S): the simulator draws the truth around the scene's nominal
// (operator) values and writes it only to gt/. A small session with every helper-S key switched on is
// generated next to the same scene with the keys off; the tests measure the drawn truth in gt/ against the
// configured bounds, check that gt is self-consistent (sensors.csv = forward kinematics of gt/skeleton.yaml +
// gt/marker_set.yaml with gt joints.csv) and that the operator-visible files do not change.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/aruco.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "tools/synth/motion.h"
#include "tools/synth/render.h"
#include "tools/synth/synth.h"

namespace closecap::synth {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// {HONEST_*} are replaced by the honest keys (or nothing).
const char* kScene = R"(
seed: 11
session_id: honest
floor:
  {HONEST_FLOOR}
  markers:
    - {id: 0, center_m: [0.22, -0.28, 0.0]}
    - {id: 1, center_m: [0.78, -0.28, 0.0], yaw_deg: 30}
    - {id: 2, center_m: [0.78, 0.28, 0.0], yaw_deg: 90}
    - {id: 3, center_m: [0.22, 0.28, 0.0], yaw_deg: -45}
transmitter:
  position_m: [-0.15, 0.0, 0.05]
  rotation_zyx_deg: [0, 0, 180]
  {HONEST_TX}
liberty: {stations: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]}
objects:
  - {id: cup, kind: cup, size_m: [0.04, 0.09, 0.004], station: 13,
     object_from_marker: {position_m: [0.0, -0.044, 0.045], rotation_zyx_deg: [90, 0, 0]} {HONEST_REATTACH}}
  - {id: box, kind: box, size_m: [0.08, 0.05, 0.04], station: 14,
     object_from_marker: {position_m: [0.0, 0.0, 0.044]}}
actor:
  kind: hands
  skeleton: {SRC}/configs/skeletons/adult.yaml
  marker_set: {SRC}/configs/marker_sets/intricate_two_hand.yaml
  {HONEST_ACTOR}
field_calibration:
  stations: [1, 2, 3, 4, 5]
  pole_spacing_m: 0.18
  base_height_m: 0.05
  grid_origin_m: [0.0, -0.5]
  grid_spacing_m: 0.5
  grid_size: 3
  duration_s: 0.1
  {HONEST_FC}
landmarks:
  duration_s: 0.2
  sensors:
    - {station: 1, marker: 0, corner: 0}
    - {station: 2, marker: 1, corner: 2}
    - {station: 3, marker: 2, corner: 1}
    - {station: 4, marker: 3, corner: 3}
  {HONEST_LM}
world_scan:
  views: [{eye_m: [-0.2, -0.5, 0.9], target_m: [0.5, 0.0, 0.0]}]
object_scans:
  - {object: cup, views: 2}
takes:
  - id: t01
    duration_s: 3.0
    kinect_s: 0.1
    kinect_start_s: 1.0
    camera: {eye_m: [-0.3, 0.35, 0.8], target_m: [0.55, 0.0, 0.05]}
    objects:
      - {id: cup, rest_xy_yaw: [0.5, -0.1, 0.0], hand: right}
      - {id: box, rest_xy_yaw: [0.5, 0.15, 30.0], hand: left {HONEST_SIDE}}
  - id: t02
    duration_s: 3.0
    kinect_s: 0.0
    camera: {eye_m: [-0.3, 0.35, 0.8], target_m: [0.55, 0.0, 0.05]}
    objects:
      - {id: cup, rest_xy_yaw: [0.5, -0.1, 0.0], hand: right}
)";

std::string Replace(std::string s, const std::string& key, const std::string& value) {
  for (size_t p; (p = s.find(key)) != std::string::npos;) s.replace(p, key.size(), value);
  return s;
}

std::string SceneText(bool honest) {
  std::string s = Replace(kScene, "{SRC}", CLOSECAP_SOURCE_DIR);
  // The maximum layout error (the spec's 0.5 mm is below what a test image can tell): the rendered markers must
  // be the true ones.
  s = Replace(s, "{HONEST_FLOOR}", honest ? "layout_error_m: 0.02" : "");
  s = Replace(s, "{HONEST_TX}", honest ? "survey_error: {position_m: 0.002, rotation_deg: 0.5}" : "");
  s = Replace(s, "{HONEST_REATTACH}", honest ? ", reattach: {before_take: t02}" : "");
  s = Replace(s, "{HONEST_ACTOR}",
              honest ? "morphology: {bone_scale: [0.05, 0.10], sensor_offset_m: 0.003, sensor_rotation_deg: 5.0}" : "");
  s = Replace(s, "{HONEST_FC}", honest ? "placement_error_m: [0.0005, 0.002]\n  mount_tilt_deg: [0.5, 1.5]" : "");
  s = Replace(s, "{HONEST_LM}", honest ? "sensor_height_m: [0.003, 0.006]\n  sensor_turned: true" : "");
  s = Replace(s, "{HONEST_SIDE}", honest ? ", rest_face: side" : "");
  return s;
}

json ReadJson(const fs::path& p) {
  auto t = ReadFile(p);
  EXPECT_TRUE(t.ok()) << p;
  return t.ok() ? json::parse(*t) : json();
}
Vec3 V(const json& a) { return Vec3(a[0].get<double>(), a[1].get<double>(), a[2].get<double>()); }
Rigid3 Pose(const json& j) {
  const json& q = j["quaternion_wxyz"];
  return Rigid3(Quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()).normalized(),
                V(j["position_m"]));
}
double Deg(const Quat& a, const Quat& b) { return a.angularDistance(b) * 180.0 / M_PI; }

// station -> pose of sensors_static.csv (true, transmitter frame).
std::map<int, Rigid3> StaticSensors(const fs::path& csv) {
  std::map<int, Rigid3> out;
  std::istringstream in(*ReadFile(csv));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<double> v;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) v.push_back(std::stod(c));
    out[static_cast<int>(v[0])] = Rigid3(Quat(v[4], v[5], v[6], v[7]).normalized(), Vec3(v[1], v[2], v[3]));
  }
  return out;
}

class HonestTruth : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("cc_honest_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    for (bool honest : {false, true}) {
      // Same file name: session.yaml's notes name it.
      const fs::path file = dir_ / (honest ? "scene_honest" : "scene_nominal") / "scene.yaml";
      fs::create_directories(file.parent_path());
      std::ofstream(file) << SceneText(honest);
      auto scene = LoadScene(file);
      ASSERT_TRUE(scene.ok()) << scene.status().message();
      (honest ? honest_ : nominal_) = new Scene(*scene);
      auto r = GenerateSession(*scene, dir_ / (honest ? "honest" : "nominal"));
      ASSERT_TRUE(r.ok()) << r.status().message();
    }
  }
  static void TearDownTestSuite() {
    fs::remove_all(dir_);
    delete honest_;
    delete nominal_;
  }
  static fs::path Gt() { return dir_ / "honest" / "gt"; }
  static fs::path dir_;
  static Scene* honest_;
  static Scene* nominal_;
};
fs::path HonestTruth::dir_;
Scene* HonestTruth::honest_ = nullptr;
Scene* HonestTruth::nominal_ = nullptr;

TEST_F(HonestTruth, KeysOffGiveTheNominalValuesExactly) {
  ASSERT_FALSE(nominal_->HonestTruth());
  ASSERT_TRUE(honest_->HonestTruth());
  const Scene& s = *nominal_;
  const Rigid3 t = TrueWorldFromTransmitter(s);
  EXPECT_EQ(t.translation, s.world_from_transmitter.translation);
  EXPECT_EQ(t.rotation.coeffs(), s.world_from_transmitter.rotation.coeffs());
  const auto m = TrueMarkers(s);
  for (size_t i = 0; i < m.size(); ++i) {
    EXPECT_EQ(m[i].center_m, s.floor.markers[i].center_m);
    EXPECT_EQ(m[i].yaw_deg, s.floor.markers[i].yaw_deg);
  }
  const PolePlacement p = TruePolePlacement(s, 1, 2);
  EXPECT_EQ(p.base, p.base_nominal);
  EXPECT_EQ(PoleMountRotation(s, 3).coeffs(), Quat::Identity().coeffs());
  EXPECT_EQ(MountFor(s, s.objects[0], "t02").translation, s.objects[0].object_from_marker.translation);
  // gt without the keys carries none of the honest fields.
  const json scene = ReadJson(dir_ / "nominal" / "gt" / "scene.json");
  EXPECT_FALSE(scene.contains("world_from_transmitter_nominal"));
  EXPECT_FALSE(scene["markers"][0].contains("corners_nominal_m"));
}

TEST_F(HonestTruth, ParseErrorsNameTheKey) {
  const fs::path f = dir_ / "bad.yaml";
  std::ofstream(f) << Replace(SceneText(true), "placement_error_m: [0.0005, 0.002]", "placement_error_m: [0.002, 0.0005]");
  auto s = LoadScene(f);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("field_calibration.placement_error_m"), std::string::npos) << s.status().message();
  std::ofstream(f) << Replace(SceneText(true), "rest_face: side", "rest_face: top");
  s = LoadScene(f);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("rest_face"), std::string::npos) << s.status().message();
  std::ofstream(f) << Replace(SceneText(true), "before_take: t02", "before_take: t09");
  s = LoadScene(f);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("reattach"), std::string::npos) << s.status().message();
}

TEST_F(HonestTruth, TransmitterSurveyErrorWithinItsBounds) {
  const json scene = ReadJson(Gt() / "scene.json");
  const Rigid3 truth = Pose(scene["world_from_transmitter"]), nominal = Pose(scene["world_from_transmitter_nominal"]);
  const double dp = (truth.translation - nominal.translation).norm(), dr = Deg(truth.rotation, nominal.rotation);
  EXPECT_GT(dp, 0.0);
  EXPECT_LE(dp, 0.002 + 1e-9);
  EXPECT_GT(dr, 0.0);
  EXPECT_LE(dr, 0.5 + 1e-6);
  // The nominal one is the scene's (what the config generator writes).
  EXPECT_LT((nominal.translation - honest_->world_from_transmitter.translation).norm(), 1e-9);
  // The simulator used the truth: the landmark sensors of sensors_static.csv (transmitter frame) are the
  // world truth of info.json mapped through the TRUE transmitter.
  const json info = ReadJson(Gt() / "recordings/landmarks/info.json");
  const auto tx = StaticSensors(Gt() / "recordings/landmarks/sensors_static.csv");
  for (const auto& s : info["sensors"]) {
    const Rigid3 w = Pose(s["world_from_sensor"]);
    EXPECT_LT(((truth * tx.at(s["station"].get<int>())).translation - w.translation).norm(), 2e-6);
  }
}

TEST_F(HonestTruth, PolePlacementOffsetsAndMountTiltsWithinTheirRanges) {
  const json fc = ReadJson(Gt() / "field_calibration.json");
  const Rigid3 world_from_tx = Pose(ReadJson(Gt() / "scene.json")["world_from_transmitter"]);
  ASSERT_EQ(fc["cells"].size(), 9u);
  std::map<int, Quat> mount;
  for (const auto& m : fc["mount_rotations"]) {
    const json& q = m["pole_from_sensor_quaternion_wxyz"];
    mount[m["station"].get<int>()] = Quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
    EXPECT_GE(m["tilt_deg"].get<double>(), 0.5 - 1e-9);
    EXPECT_LE(m["tilt_deg"].get<double>(), 1.5 + 1e-9);
  }
  ASSERT_EQ(mount.size(), 5u);
  for (const auto& c : fc["cells"]) {
    const Vec3 base = V(c["base_sensor_world_m"]), nominal = V(c["base_sensor_world_nominal_m"]);
    const double d = (base - nominal).norm();
    EXPECT_GE(d, 0.0005 - 1e-9) << c["label"];
    EXPECT_LE(d, 0.002 + 1e-9) << c["label"];
    EXPECT_NEAR(base.z(), nominal.z(), 1e-12);  // horizontal
    // Measured from the truth the tracker was fed: each pole sensor's rotation is Rz(yaw) * M_k.
    const auto tx = StaticSensors(Gt() / "recordings" / c["label"].get<std::string>() / "sensors_static.csv");
    const Quat yaw(Eigen::AngleAxisd(c["pole_yaw_deg"].get<double>() * M_PI / 180.0, Vec3::UnitZ()));
    for (const auto& [st, m] : mount) {
      const Rigid3 w = world_from_tx * tx.at(st);
      const double tilt = Deg(yaw.inverse() * w.rotation, Quat::Identity());
      EXPECT_GE(tilt, 0.5 - 1e-3) << st;
      EXPECT_LE(tilt, 1.5 + 1e-3) << st;
      EXPECT_LT(Deg(yaw * m, w.rotation), 1e-3) << st;
      EXPECT_LT((w.translation - base).head<2>().norm(), 2e-6);  // on the pole's (true) axis
    }
  }
}

TEST_F(HonestTruth, LandmarkSensorsSitAboveTheirTrueCornersTurned) {
  const json scene = ReadJson(Gt() / "scene.json");
  for (const char* rec : {"landmarks", "world_scan"}) {
    const json info = ReadJson(Gt() / "recordings" / rec / "info.json");
    const json& list = std::string(rec) == "landmarks" ? info["sensors"] : info["landmark_sensors"];
    ASSERT_EQ(list.size(), 4u) << rec;
    const auto tx = StaticSensors(Gt() / "recordings" / rec / "sensors_static.csv");
    const Rigid3 world_from_tx = Pose(scene["world_from_transmitter"]);
    for (const auto& s : list) {
      const Rigid3 w = Pose(s["world_from_sensor"]);
      int marker = 0;
      for (size_t i = 0; i < scene["markers"].size(); ++i)
        if (scene["markers"][i]["id"] == s["marker_id"]) marker = static_cast<int>(i);
      const Vec3 corner = V(scene["markers"][marker]["corners_world_m"][s["corner"].get<int>()]);
      const Vec3 d = w.translation - corner;
      EXPECT_LT(d.head<2>().norm(), 1e-6);
      EXPECT_GE(d.z(), 0.003 - 1e-9);
      EXPECT_LE(d.z(), 0.006 + 1e-9);
      EXPECT_NEAR(s["height_m"].get<double>(), d.z(), 1e-9);
      const Quat wm = Pose(scene["markers"][marker]["world_from_marker"]).rotation;
      const Quat turn(Eigen::AngleAxisd(s["turn_deg"].get<double>() * M_PI / 180.0, Vec3::UnitZ()));
      EXPECT_LT(Deg(turn * wm, w.rotation), 1e-4);
      EXPECT_LT(((world_from_tx * tx.at(s["station"].get<int>())).translation - w.translation).norm(), 2e-6) << rec;
    }
  }
  // Both recordings use the same truth.
  const json a = ReadJson(Gt() / "recordings/landmarks/info.json")["sensors"];
  const json b = ReadJson(Gt() / "recordings/world_scan/info.json")["landmark_sensors"];
  EXPECT_EQ(a, b);
}

TEST_F(HonestTruth, MarkerLayoutErrorsWithinTheBound) {
  const json scene = ReadJson(Gt() / "scene.json");
  const double b = 0.02, h = 0.06;
  double worst = 0;
  for (size_t i = 0; i < scene["markers"].size(); ++i) {
    const json& m = scene["markers"][i];
    const auto nominal = NominalMarkerCorners(*honest_, static_cast<int>(i));
    for (int c = 0; c < 4; ++c) {
      EXPECT_LT((V(m["corners_nominal_m"][c]) - nominal[c]).norm(), 1e-9);
      const double e = (V(m["corners_world_m"][c]) - nominal[c]).norm();
      worst = std::max(worst, e);
      // translation up to b plus a rotation up to b / h rad at the corner's radius h * sqrt(2).
      EXPECT_LE(e, b + std::sqrt(2.0) * b + 1e-9);
    }
    const Rigid3 t = Pose(m["world_from_marker"]), n = Pose(m["world_from_marker_nominal"]);
    EXPECT_LE((t.translation - n.translation).norm(), b + 1e-9);
    EXPECT_LE(Deg(t.rotation, n.rotation), b / h * 180.0 / M_PI + 1e-6);
  }
  EXPECT_GT(worst, 0.0);
}

TEST_F(HonestTruth, TheKinectSeesTheTrueMarkers) {
  const json scene = ReadJson(Gt() / "scene.json");
  cv::Mat grey = cv::imread((dir_ / "honest/kinect/world_scan/color/000000.png").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(grey.empty());
  auto dict = cv::aruco::getPredefinedDictionary(cv::aruco::DICT_4X4_50);
  auto params = cv::aruco::DetectorParameters::create();
  params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_SUBPIX;
  params->cornerRefinementWinSize = 3;
  std::vector<std::vector<cv::Point2f>> corners;
  std::vector<int> ids;
  cv::aruco::detectMarkers(grey, dict, corners, ids, params);
  ASSERT_EQ(ids.size(), 4u);
  const Rigid3 cam = LookAt(honest_->world_scan.views[0].eye, honest_->world_scan.views[0].target);
  double worst_true = 0, max_nominal = 0;
  for (size_t i = 0; i < ids.size(); ++i)
    for (const auto& m : scene["markers"]) {
      if (m["id"].get<int>() != ids[i]) continue;
      double nominal_err = 0;
      for (int c = 0; c < 4; ++c) {
        const Eigen::Vector2d d(corners[i][c].x, corners[i][c].y);
        const double et = (KinectRenderer::Project(honest_->kinect, cam, V(m["corners_world_m"][c])) - d).norm();
        const double en = (KinectRenderer::Project(honest_->kinect, cam, V(m["corners_nominal_m"][c])) - d).norm();
        worst_true = std::max(worst_true, et);
        nominal_err = std::max(nominal_err, en);
      }
      max_nominal = std::max(max_nominal, nominal_err);
    }
  std::printf("detected corners: %.3f px from the true, up to %.2f px from the nominal\n", worst_true, max_nominal);
  EXPECT_LT(worst_true, 1.0);     // detected where the true corners project
  EXPECT_GT(max_nominal, 3.0);    // and visibly off the nominal plan
}

TEST_F(HonestTruth, TrueActorBonesScaledSensorsPerturbedAndGtSelfConsistent) {
  auto nominal_sk = skeleton::LoadSkeleton(std::string(CLOSECAP_SOURCE_DIR) + "/configs/skeletons/adult.yaml");
  auto nominal_ms = skeleton::LoadMarkerSet(std::string(CLOSECAP_SOURCE_DIR) + "/configs/marker_sets/intricate_two_hand.yaml");
  auto sk = skeleton::LoadSkeleton((Gt() / "skeleton.yaml").string());
  auto ms = skeleton::LoadMarkerSet((Gt() / "marker_set.yaml").string());
  ASSERT_TRUE(nominal_sk.ok() && nominal_ms.ok());
  ASSERT_TRUE(sk.ok()) << sk.status().message();
  ASSERT_TRUE(ms.ok()) << ms.status().message();
  ASSERT_EQ(sk->joints.size(), nominal_sk->joints.size());
  int scaled = 0;
  for (size_t j = 0; j < sk->joints.size(); ++j) {
    const auto &a = sk->joints[j], &n = nominal_sk->joints[j];
    EXPECT_EQ(a.name, n.name);
    EXPECT_EQ(a.parent, n.parent);
    EXPECT_LT((a.min_angle - n.min_angle).norm() + (a.max_angle - n.max_angle).norm(), 1e-9) << a.name;
    if (n.offset.norm() < 1e-9) continue;
    const double f = a.offset.norm() / n.offset.norm();
    EXPECT_GE(std::abs(f - 1), 0.05 - 1e-6) << a.name;
    EXPECT_LE(std::abs(f - 1), 0.10 + 1e-6) << a.name;
    EXPECT_LT((a.offset.normalized() - n.offset.normalized()).norm(), 1e-6) << a.name;  // along the bone
    ++scaled;
  }
  EXPECT_GT(scaled, 40);
  ASSERT_EQ(ms->sensors.size(), nominal_ms->sensors.size());
  for (size_t i = 0; i < ms->sensors.size(); ++i) {
    const auto &a = ms->sensors[i].segment_from_sensor, &n = nominal_ms->sensors[i].segment_from_sensor;
    EXPECT_LE((a.translation - n.translation).norm(), 0.003 + 1e-7);
    EXPECT_LE(Deg(a.rotation, n.rotation), 5.0 + 1e-4);
  }
  // The operator's configs point at the nominal files; gt holds the truth and eval's forward kinematics of
  // gt/skeleton.yaml + gt/marker_set.yaml with gt joints.csv reproduce gt sensors.csv (the tracker's truth).
  ASSERT_TRUE(skeleton::BindMarkerSet(*sk, &*ms).ok());
  std::istringstream jin(*ReadFile(Gt() / "recordings/t01/joints.csv"));
  std::string header, row;
  std::getline(jin, header);
  std::getline(jin, row);
  std::vector<std::string> cols;
  {
    std::stringstream ss(header);
    for (std::string c; std::getline(ss, c, ',');) cols.push_back(c);
  }
  std::vector<double> vals;
  {
    std::stringstream ss(row);
    for (std::string c; std::getline(ss, c, ',');) vals.push_back(std::stod(c));
  }
  ASSERT_EQ(cols.size(), vals.size());
  std::map<std::string, double> v;
  for (size_t i = 0; i < cols.size(); ++i) v[cols[i]] = vals[i];
  const Rigid3 root(Quat(v["root_qw"], v["root_qx"], v["root_qy"], v["root_qz"]).normalized(),
                    Vec3(v["root_x"], v["root_y"], v["root_z"]));
  skeleton::JointAngles angles = sk->ZeroAngles();
  for (size_t j = 0; j < sk->joints.size(); ++j)
    for (int ax = 0; ax < 3; ++ax)
      if (auto it = v.find(sk->joints[j].name + "_" + "xyz"[ax]); it != v.end()) angles[j][ax] = it->second;
  const auto fk = skeleton::ForwardKinematics(*sk, root, angles);
  const auto poses = skeleton::SensorPoses(*ms, fk);
  const Rigid3 world_from_tx = Pose(ReadJson(Gt() / "scene.json")["world_from_transmitter"]);
  std::istringstream sin(*ReadFile(Gt() / "recordings/t01/sensors.csv"));
  std::getline(sin, row);
  const int frame0 = static_cast<int>(vals[0]);
  int checked = 0;
  while (std::getline(sin, row)) {
    std::vector<double> c;
    std::stringstream ss(row);
    for (std::string x; std::getline(ss, x, ',');) c.push_back(std::stod(x));
    if (static_cast<int>(c[0]) != frame0) break;
    const int k = ms->FindStation(static_cast<int>(c[1]));
    if (k < 0) continue;
    const Vec3 w = world_from_tx * Vec3(c[2], c[3], c[4]);
    EXPECT_LT((w - poses[k].translation).norm(), 1e-3) << "station " << c[1];  // joints.csv prints 1e-4 rad
    ++checked;
  }
  EXPECT_EQ(checked, 12);
}

TEST_F(HonestTruth, ReattachedSensorOnTheSurfaceFarFromTheOldMount) {
  const ObjectOptions& cup = *honest_->FindObject("cup");
  const Rigid3 old = cup.object_from_marker, now = ReattachedObjectFromMarker(*honest_, cup);
  EXPECT_GE((now.translation - old.translation).norm(), 0.015);
  EXPECT_GE(Deg(now.rotation, old.rotation), 20.0);
  // Same standoff from the cup's wall as the nominal mount (4 mm), outside the handle.
  EXPECT_NEAR(now.translation.head<2>().norm(), old.translation.head<2>().norm(), 1e-9);
  EXPECT_GT(now.translation.z(), 0.0);
  EXPECT_LT(now.translation.z(), cup.size_m[1]);
  // Object scan and t01 use the old mount (plus slip), t02 the new one; gt/scene.json records it.
  const json scene = ReadJson(Gt() / "scene.json");
  EXPECT_EQ(scene["objects"][0]["reattach"]["before_take"], "t02");
  EXPECT_LT((Pose(scene["objects"][0]["reattach"]["object_from_marker"]).translation - now.translation).norm(), 1e-8);
  const Rigid3 scan = Pose(ReadJson(Gt() / "recordings/scan_cup/info.json")["object_from_marker"]);
  const json t01 = ReadJson(Gt() / "recordings/t01/info.json"), t02 = ReadJson(Gt() / "recordings/t02/info.json");
  EXPECT_LE((scan.translation - old.translation).norm(), 0.003 + 1e-6);
  EXPECT_LE((Pose(t01["object_from_marker"]["cup"]).translation - old.translation).norm(), 0.003 + 1e-6);
  EXPECT_LE((Pose(t02["object_from_marker"]["cup"]).translation - now.translation).norm(), 0.003 + 1e-6);
  EXPECT_EQ(t01["reattached_objects"].size(), 0u);
  ASSERT_EQ(t02["reattached_objects"].size(), 1u);
  EXPECT_EQ(t02["reattached_objects"][0], "cup");
}

TEST_F(HonestTruth, RestFaceSideLaysTheObjectOnItsSide) {
  const json info = ReadJson(Gt() / "recordings/t01/info.json");
  EXPECT_EQ(info["rest_face"]["box"], "side");
  EXPECT_EQ(info["rest_face"]["cup"], "base");
  std::istringstream in(*ReadFile(Gt() / "recordings/t01/objects.csv"));
  std::string row;
  std::getline(in, row);
  int checked = 0;
  while (std::getline(in, row) && checked < 5) {
    if (row.find(",box,") == std::string::npos) continue;
    std::vector<std::string> c;
    std::stringstream ss(row);
    for (std::string x; std::getline(ss, x, ',');) c.push_back(x);
    const Quat q(std::stod(c[5]), std::stod(c[6]), std::stod(c[7]), std::stod(c[8]));
    const Vec3 z = q.normalized() * Vec3::UnitZ();
    EXPECT_LT(std::abs(z.z()), 1e-4);  // the box's up axis lies horizontal
    // Box 0.08 x 0.05 x 0.04 on its -y face, whose dark band stands 1 mm proud: centre 0.026 m above the floor.
    const Vec3 centre = Rigid3(q.normalized(), Vec3(std::stod(c[2]), std::stod(c[3]), std::stod(c[4]))) * Vec3(0, 0, 0.02);
    EXPECT_NEAR(centre.z(), 0.026, 2e-5);
    ++checked;
  }
  EXPECT_EQ(checked, 5);
}

TEST_F(HonestTruth, OperatorVisibleFilesKeepTheNominalValues) {
  // session.yaml and kinect/intrinsics.yaml do not depend on the drawn truth.
  for (const char* f : {"session.yaml", "kinect/intrinsics.yaml"}) {
    auto a = ReadFile(dir_ / "nominal" / f), b = ReadFile(dir_ / "honest" / f);
    ASSERT_TRUE(a.ok() && b.ok()) << f;
    EXPECT_EQ(*a, *b) << f;
  }
}

}  // namespace
}  // namespace closecap::synth
