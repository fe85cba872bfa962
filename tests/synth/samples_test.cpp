// The committed sample sessions are exactly what scripts/make_sample_sessions.sh
// generates from configs/scenes/ (same bytes), and each stays under 30 MB (25 MB until the actor's
// range-of-motion recording of issue 15 added 3-5 MB of LIBERTY text per session).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>

#include "pipeline/config.h"
#include "pipeline/eval/metrics.h"
#include "pipeline/fs.h"
#include "pipeline/hash.h"
#include "pipeline/ply/ply.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"

#include <nlohmann/json.hpp>
#include <sstream>

namespace closecap {
namespace {

namespace fs = std::filesystem;

std::map<std::string, std::string> Digests(const fs::path& root, int64_t* bytes) {
  std::map<std::string, std::string> out;
  *bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) {
      out[fs::relative(e.path(), root).string()] = *Sha256File(e.path());
      *bytes += static_cast<int64_t>(e.file_size());
    }
  return out;
}

TEST(SampleSessions, RegeneratedBytesEqualTheCommittedOnes) {
  const fs::path src(CLOSECAP_SOURCE_DIR);
  const fs::path committed = src / "sample_sessions";
  ASSERT_TRUE(fs::is_directory(committed / "s01")) << committed << " is missing: run scripts/make_sample_sessions.sh";
  const fs::path tmp = fs::temp_directory_path() / ("cc_samples_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  std::string cmd = "CLOSECAP_SYNTH='" + std::string(CLOSECAP_BIN_DIR) + "/closecap-synth' '" +
                    (src / "scripts/make_sample_sessions.sh").string() + "' '" + tmp.string() + "' > /dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  for (const char* s : {"s01", "s02", "s03"}) {
    int64_t a_bytes = 0, b_bytes = 0;
    auto a = Digests(committed / s, &a_bytes), b = Digests(tmp / s, &b_bytes);
    EXPECT_EQ(a.size(), b.size()) << s;
    for (const auto& [path, digest] : b) {
      auto it = a.find(path);
      if (it == a.end()) {
        ADD_FAILURE() << s << "/" << path << " is generated but not committed";
        continue;
      }
      EXPECT_EQ(it->second, digest) << s << "/" << path << " differs from the committed file";
    }
    std::printf("%s: %zu files, %.2f MB\n", s, b.size(), b_bytes / 1e6);
    EXPECT_LT(b_bytes, 30 * 1000 * 1000) << s << " exceeds 30 MB";
  }
  fs::remove_all(tmp);
}

std::vector<std::vector<std::string>> ReadCsv(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(*ReadFile(p));
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> r;
    std::istringstream ls(line);
    std::string f;
    while (std::getline(ls, f, ',')) r.push_back(f);
    rows.push_back(r);
  }
  return rows;
}

// The ground truth is self-consistent: forward kinematics of gt/skeleton.yaml
// with the angles and root of joints.csv, through gt/marker_set.yaml, lands on
// the sensor poses of sensors.csv (world = world_from_transmitter * sensors).
TEST(SampleSessions, GroundTruthSensorsAreForwardKinematicsOfTheJoints) {
  for (const char* sid : {"s01", "s02", "s03"}) {
    const fs::path gt = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / sid / "gt";
    auto sk = skeleton::LoadSkeleton((gt / "skeleton.yaml").string());
    ASSERT_TRUE(sk.ok()) << sk.status().message();
    auto ms = skeleton::LoadMarkerSet((gt / "marker_set.yaml").string());
    ASSERT_TRUE(ms.ok()) << ms.status().message();
    ASSERT_TRUE(skeleton::BindMarkerSet(*sk, &*ms).ok());
    auto scene = nlohmann::json::parse(*ReadFile(gt / "scene.json"));
    auto& wt = scene["world_from_transmitter"];
    Rigid3 world_from_tx(Quat(wt["quaternion_wxyz"][0], wt["quaternion_wxyz"][1], wt["quaternion_wxyz"][2], wt["quaternion_wxyz"][3]),
                         Vec3(wt["position_m"][0], wt["position_m"][1], wt["position_m"][2]));
  for (const char* take : {"t01", "t02"}) {  // s01/t02: the two-hand take
    if (!fs::exists(gt / "recordings" / take / "joints.csv")) continue;  // s03 has one take
    auto joints = ReadCsv(gt / "recordings" / take / "joints.csv");
    auto sensors = ReadCsv(gt / "recordings" / take / "sensors.csv");
    const auto& head = joints[0];
    std::map<std::string, Rigid3> truth;  // "frame/station"
    for (size_t i = 1; i < sensors.size(); ++i)
      truth[sensors[i][0] + "/" + sensors[i][1]] =
          world_from_tx * Rigid3(Quat(std::stod(sensors[i][5]), std::stod(sensors[i][6]), std::stod(sensors[i][7]), std::stod(sensors[i][8])),
                                 Vec3(std::stod(sensors[i][2]), std::stod(sensors[i][3]), std::stod(sensors[i][4])));
    double worst = 0;
    int checked = 0;
    for (size_t r = 1; r < joints.size(); r += 97) {
      skeleton::JointAngles angles = sk->ZeroAngles();
      std::map<std::string, double> root;
      for (size_t c = 1; c < head.size(); ++c) {
        double v = std::stod(joints[r][c]);
        if (head[c].rfind("root_", 0) == 0) { root[head[c].substr(5)] = v; continue; }
        size_t us = head[c].rfind('_');
        int j = sk->Find(head[c].substr(0, us));
        ASSERT_GE(j, 0) << head[c];
        angles[j][head[c][us + 1] - 'x'] = v;
      }
      Rigid3 world_from_root(Quat(root["qw"], root["qx"], root["qy"], root["qz"]), Vec3(root["x"], root["y"], root["z"]));
      auto poses = skeleton::SensorPoses(*ms, skeleton::ForwardKinematics(*sk, world_from_root, angles));
      for (size_t k = 0; k < poses.size(); ++k) {
        const Rigid3& t = truth.at(joints[r][0] + "/" + std::to_string(ms->sensors[k].station));
        double e = (poses[k].translation - t.translation).norm();
        worst = std::max(worst, e);
        ++checked;
        EXPECT_LT(e, 0.0005) << sid << "/" << take << " frame " << joints[r][0] << " station " << ms->sensors[k].station;
        EXPECT_LT(RotationErrorDeg(poses[k].rotation, t.rotation), 0.1);
      }
    }
    std::printf("%s/%s: FK of joints.csv vs sensors.csv: worst %.3f mm over %d sensor poses\n", sid, take, worst * 1e3, checked);
    EXPECT_GT(checked, 100);
  }
  }
}

Rigid3 PoseAt(const std::vector<std::string>& row, size_t first) {
  return Rigid3(Quat(std::stod(row[first + 3]), std::stod(row[first + 4]), std::stod(row[first + 5]), std::stod(row[first + 6])),
                Vec3(std::stod(row[first]), std::stod(row[first + 1]), std::stod(row[first + 2])));
}

// Every sensor of every recording of both sample sessions (static truth and
// every take frame) lies in the LIBERTY's tracked +X hemisphere of the
// transmitter, at least closecap-synth's default hemisphere margin (50 mm) in
// front of its plane: otherwise the device reports it mirrored (the synth3
// regression put s02's actor at transmitter x < 0).
TEST(SampleSessions, EverySensorIsInTheTrackedHemisphere) {
  for (const char* sid : {"s01", "s02"}) {
    const fs::path rec = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / sid / "gt" / "recordings";
    double min_x = 1e9;
    std::string where;
    int recordings = 0;
    for (const auto& e : fs::directory_iterator(rec)) {
      const bool take = fs::exists(e.path() / "sensors.csv");
      const auto rows = ReadCsv(e.path() / (take ? "sensors.csv" : "sensors_static.csv"));
      ASSERT_GT(rows.size(), 1u) << e.path();
      for (size_t i = 1; i < rows.size(); ++i) {
        const double x = std::stod(rows[i][take ? 2 : 1]);
        if (x < min_x) {
          min_x = x;
          where = e.path().filename().string() + (take ? " frame " + rows[i][0] + " station " + rows[i][1] : " station " + rows[i][0]);
        }
      }
      ++recordings;
    }
    std::printf("%s: %d recordings, nearest sensor to the hemisphere plane %.1f mm in front (%s)\n", sid, recordings, min_x * 1e3,
                where.c_str());
    EXPECT_EQ(recordings, 33) << sid;  // 32 + the actor's range of motion (rom)
    EXPECT_GT(min_x, 0.05) << sid << ": " << where;
  }
}

// s02: the full-body actor stands on the ground beside the table (its foot
// sensors outside the table's footprint, ~0.9 m below the top), and in t03 the
// right thumb, index and middle fingertips (forward kinematics of joints.csv)
// lie on the pen's surface (gt/objects/pen.ply posed by objects.csv) all the
// while the pen is held (lifted more than 5 mm above the table): the pinch grasp.
TEST(SampleSessions, S02ActorBesideTheTableAndPenPinchedByTheFingertips) {
  const fs::path gt = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions/s02/gt";
  auto sk = skeleton::LoadSkeleton((gt / "skeleton.yaml").string());
  ASSERT_TRUE(sk.ok()) << sk.status().message();
  auto scene = nlohmann::json::parse(*ReadFile(gt / "scene.json"));
  auto& wt = scene["world_from_transmitter"];
  const Rigid3 world_from_tx(Quat(wt["quaternion_wxyz"][0], wt["quaternion_wxyz"][1], wt["quaternion_wxyz"][2], wt["quaternion_wxyz"][3]),
                             Vec3(wt["position_m"][0], wt["position_m"][1], wt["position_m"][2]));
  const Vec3 c(scene["floor"]["center_m"][0], scene["floor"]["center_m"][1], scene["floor"]["center_m"][2]);
  const double hx = scene["floor"]["size_m"][0].get<double>() / 2, hy = scene["floor"]["size_m"][1].get<double>() / 2;
  for (const char* take : {"t01", "t02", "t03"}) {
    auto info = nlohmann::json::parse(*ReadFile(gt / "recordings" / take / "info.json"));
    std::vector<std::string> feet;
    for (auto& [st, role] : info["rig"].items())
      if (role.get<std::string>().find("foot") != std::string::npos) feet.push_back(st);
    ASSERT_EQ(feet.size(), 2u);
    double out_min = 1e9, below_min = 1e9;
    for (const auto& r : ReadCsv(gt / "recordings" / take / "sensors.csv"))
      if (r[1] == feet[0] || r[1] == feet[1]) {
        const Vec3 p = world_from_tx * PoseAt(r, 2).translation;
        out_min = std::min(out_min, std::max(std::abs(p.x() - c.x()) - hx, std::abs(p.y() - c.y()) - hy));
        below_min = std::min(below_min, c.z() - p.z());
      }
    std::printf("s02/%s: foot sensors >= %.0f mm outside the table's footprint, >= %.0f mm below its top\n", take,
                out_min * 1e3, below_min * 1e3);
    EXPECT_GT(out_min, 0.1) << take;
    EXPECT_GT(below_min, 0.8) << take;
  }

  auto ply = ReadPlyMesh(gt / "objects/pen.ply");
  ASSERT_TRUE(ply.ok()) << ply.status().message();
  eval::TriangleMesh pen_mesh;
  pen_mesh.vertices = ply->vertices;
  pen_mesh.faces = ply->faces;
  const eval::MeshSignedDistance pen(pen_mesh);
  auto joints = ReadCsv(gt / "recordings/t03/joints.csv");
  std::map<std::string, Rigid3> pen_at;  // frame -> world_from_pen
  for (const auto& r : ReadCsv(gt / "recordings/t03/objects.csv"))
    if (r[1] == "pen") pen_at[r[0]] = PoseAt(r, 2);
  const Rigid3 rest = pen_at.at(joints[1][0]);
  const auto& head = joints[0];
  const int tips[] = {sk->Find("RightHandThumbTip"), sk->Find("RightHandIndexTip"), sk->Find("RightHandMiddleTip")};
  for (int t : tips) ASSERT_GE(t, 0);
  double worst = 0;
  int held = 0;
  for (size_t r = 1; r < joints.size(); ++r) {
    const Rigid3& world_from_pen = pen_at.at(joints[r][0]);
    if (world_from_pen.translation.z() - rest.translation.z() < 0.005) continue;  // on the table (at rest or placed)
    ++held;
    skeleton::JointAngles angles = sk->ZeroAngles();
    std::map<std::string, double> root;
    for (size_t k = 1; k < head.size(); ++k) {
      const double v = std::stod(joints[r][k]);
      if (head[k].rfind("root_", 0) == 0) { root[head[k].substr(5)] = v; continue; }
      const size_t us = head[k].rfind('_');
      angles[sk->Find(head[k].substr(0, us))][head[k][us + 1] - 'x'] = v;
    }
    const auto fk = skeleton::ForwardKinematics(*sk, Rigid3(Quat(root["qw"], root["qx"], root["qy"], root["qz"]),
                                                            Vec3(root["x"], root["y"], root["z"])), angles);
    for (int t : tips) worst = std::max(worst, std::abs(pen(world_from_pen.Inverse() * fk[t].translation)));
  }
  std::printf("s02/t03: %d frames with the pen held; thumb, index, middle tips within %.2f mm of the pen surface\n", held, worst * 1e3);
  EXPECT_GT(held, 240);  // over a second of manipulation at 240 Hz
  EXPECT_LT(worst, 0.002);
}

TEST(SampleSessions, SampleDatabaseConfigDescribesEverySession) {
  auto db = LoadDatabaseConfig(fs::path(CLOSECAP_SOURCE_DIR) / "configs/sample.yaml");
  ASSERT_TRUE(db.ok()) << db.status().message();
  ASSERT_EQ(db->sessions.size(), 3u);
  for (const auto& s : db->sessions) {
    ASSERT_TRUE(s.field_calibration.has_value()) << s.id;
    EXPECT_EQ(s.field_calibration->positions.size(), 25u) << s.id;
    // The operator's floor-frame survey: no surveyed base positions (issue 12).
    ASSERT_TRUE(s.field_calibration->transmitter.has_value()) << s.id;
    for (const auto& p : s.field_calibration->positions) {
      EXPECT_FALSE(p.base_m.has_value());
      // Every labelled recording exists in the session.
      EXPECT_TRUE(fs::exists(s.path / "liberty" / (p.recording + ".txt"))) << p.recording;
    }
    ASSERT_TRUE(s.landmarks.has_value());
    EXPECT_EQ(s.landmarks->stations.size(), 8u);
    EXPECT_EQ(s.objects.size(), 2u);
    for (const auto& o : s.objects) EXPECT_TRUE(fs::exists(s.path / "kinect" / o.scan / "frames.csv")) << o.scan;
    EXPECT_EQ(s.takes.size(), s.id == "s03" ? 1u : 3u);  // s03: one take (its calibration recording's budget)
    EXPECT_EQ(s.rig.size(), 14u);
    EXPECT_FALSE(s.world_scan.empty());
  }
}

}  // namespace
}  // namespace closecap
