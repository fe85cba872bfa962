// object_motion library: world_from_object = world_from_marker * inverse(object_from_marker), poses.json parsing.
#include <gtest/gtest.h>

#include "stages/object_motion/object_motion.h"

namespace closecap::objectmotion {
namespace {

TEST(ObjectMotion, ComposesWorldMarkerAndObjectOffset) {
  Sim3 world_from_magnetic;
  world_from_magnetic.rotation = Quat(Eigen::AngleAxisd(0.3, Vec3::UnitZ()));
  world_from_magnetic.translation = Vec3(0.1, -0.2, 0.05);
  const Rigid3 object_from_marker(Quat(Eigen::AngleAxisd(0.5, Vec3(1, 1, 0).normalized())), Vec3(0.04, 0, 0.07));
  const Rigid3 world_from_object_true(Quat(Eigen::AngleAxisd(-0.7, Vec3::UnitY())), Vec3(0.5, 0.1, 0.02));
  // The sample the sensor would report: magnetic_from_marker = inv(world_from_magnetic) * world_from_object * object_from_marker.
  const Rigid3 world_from_marker = world_from_object_true * object_from_marker;
  const Rigid3 magnetic_from_world(world_from_magnetic.rotation.conjugate(),
                                   -(world_from_magnetic.rotation.conjugate() * world_from_magnetic.translation));
  const Rigid3 magnetic_from_marker = magnetic_from_world * world_from_marker;
  std::vector<tracker::TrackerSample> samples(3);
  for (int i = 0; i < 3; ++i) {
    samples[i].frame = 10 + (2 - i);  // out of order on purpose
    samples[i].station = i == 1 ? 5 : 13;
    samples[i].host_time_ns = 1000 * samples[i].frame;
    samples[i].position_m = magnetic_from_marker.translation;
    samples[i].orientation = magnetic_from_marker.rotation;
  }
  auto tracks = TrackObjects(samples, {{"bottle", 13}}, {{"bottle", object_from_marker}}, nullptr, world_from_magnetic,
                             true, "session s, take t");
  ASSERT_TRUE(tracks.ok()) << tracks.status().message();
  ASSERT_EQ(tracks->size(), 1u);
  const ObjectTrack& t = (*tracks)[0];
  ASSERT_EQ(t.frames, (std::vector<uint64_t>{10, 12}));
  for (const Rigid3& p : t.world_from_object) {
    EXPECT_LT((p.translation - world_from_object_true.translation).norm(), 1e-12);
    EXPECT_LT(RotationErrorDeg(p.rotation, world_from_object_true.rotation), 1e-6);
  }
  const std::string csv = FormatObjectsCsv(*tracks);
  EXPECT_EQ(csv.substr(0, csv.find('\n')),
            "frame,host_time_ns,object,x,y,z,qw,qx,qy,qz,offset_method,offset_confident,flag");
  EXPECT_NE(csv.find("\n10,10000,bottle,0.500000,0.100000,0.020000,"), std::string::npos) << csv;
  // No offset source given: every row says so.
  EXPECT_NE(csv.find(",unknown,0,unknown\n"), std::string::npos) << csv;

  // A station without samples names the object and the station.
  auto missing = TrackObjects(samples, {{"cup", 14}}, {{"cup", object_from_marker}}, nullptr, world_from_magnetic, true,
                              "session s, take t");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("session s, take t: object cup: station 14"), std::string::npos)
      << missing.status().message();
}

TEST(ObjectMotion, ParsesPosesJson) {
  auto poses = nlohmann::json::parse(R"({"session": "s01", "take": "t01", "objects": {
      "bottle": {"object_from_marker": {"quaternion_wxyz": [1, 0, 0, 0], "translation_m": [0.01, 0.02, 0.03]}},
      "cup": {"object_from_marker": null},
      "pen": {"object_from_marker": {"quaternion_wxyz": [1, 0], "translation_m": [0, 0, 0]}}}})");
  auto b = ParseObjectFromMarker(poses, "bottle", "poses.json");
  ASSERT_TRUE(b.ok());
  EXPECT_LT((b->translation - Vec3(0.01, 0.02, 0.03)).norm(), 1e-15);
  EXPECT_EQ(ParseObjectFromMarker(poses, "cup", "poses.json").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ParseObjectFromMarker(poses, "box", "poses.json").status().code(), StatusCode::kNotFound);
  auto pen = ParseObjectFromMarker(poses, "pen", "poses.json");
  EXPECT_EQ(pen.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(pen.status().message().find("poses.json"), std::string::npos);
}

TEST(ObjectMotion, RowsFlagLowConfidenceAndManualOffsets) {
  // Three objects as template_alignment leaves them: a confident RANSAC offset, a low-confidence ICP one and a
  // manual one (only scored; confident or not), plus one from a file that carries no confidence at all.
  auto poses = nlohmann::json::parse(R"({"objects": {
      "bottle": {"method": "ransac", "confident": true},
      "cup": {"method": "prior_icp", "confident": false},
      "pen": {"method": "manual", "confident": true},
      "box": {}}})");
  std::map<std::string, std::string> flag;
  std::vector<ObjectTrack> tracks;
  for (const char* id : {"bottle", "cup", "pen", "box"}) {
    auto src = ParseOffsetSource(poses, id, "poses.json");
    ASSERT_TRUE(src.ok()) << src.status().ToString();
    flag[id] = OffsetFlag(*src);
    ObjectTrack t;
    t.id = id;
    t.offset = *src;
    for (uint64_t f : {7, 8}) {
      t.frames.push_back(f);
      t.host_time_ns.push_back(static_cast<int64_t>(f) * 1000);
      t.world_from_object.push_back(Rigid3(Quat::Identity(), Vec3(0.1, 0.2, 0.3)));
    }
    tracks.push_back(t);
  }
  EXPECT_EQ(flag["bottle"], "ok");
  EXPECT_EQ(flag["cup"], "low_confidence");
  EXPECT_EQ(flag["pen"], "manual");
  EXPECT_EQ(flag["box"], "unknown");

  // Every row of every frame carries its object's source: 4 objects x 2 frames.
  const std::string csv = FormatObjectsCsv(tracks);
  for (const char* f : {"7", "8"}) {
    const std::string pre = std::string("\n") + f + "," + f + "000,";
    EXPECT_NE(csv.find(pre + "bottle,0.100000,0.200000,0.300000,1.0000000,0.0000000,0.0000000,0.0000000,ransac,1,ok\n"),
              std::string::npos) << csv;
    EXPECT_NE(csv.find(pre + "cup,0.100000,0.200000,0.300000,1.0000000,0.0000000,0.0000000,0.0000000,prior_icp,0,"
                             "low_confidence\n"), std::string::npos) << csv;
    EXPECT_NE(csv.find(pre + "pen,0.100000,0.200000,0.300000,1.0000000,0.0000000,0.0000000,0.0000000,manual,1,manual\n"),
              std::string::npos) << csv;
    EXPECT_NE(csv.find(pre + "box,0.100000,0.200000,0.300000,1.0000000,0.0000000,0.0000000,0.0000000,unknown,0,"
                             "unknown\n"), std::string::npos) << csv;
  }

  // A mistyped source is an error naming the file and key, not a silently "ok" row.
  auto bad = ParseOffsetSource(nlohmann::json::parse(R"({"objects": {"cup": {"confident": "yes"}}})"), "cup",
                               "t01/poses.json");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("t01/poses.json: objects.cup.confident"), std::string::npos)
      << bad.status().message();
  auto comma = ParseOffsetSource(nlohmann::json::parse(R"({"objects": {"cup": {"method": "a,b"}}})"), "cup", "p.json");
  EXPECT_EQ(comma.status().code(), StatusCode::kDataLoss);
}

}  // namespace
}  // namespace closecap::objectmotion
