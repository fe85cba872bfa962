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
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "frame,host_time_ns,object,x,y,z,qw,qx,qy,qz");
  EXPECT_NE(csv.find("\n10,10000,bottle,0.500000,0.100000,0.020000,"), std::string::npos) << csv;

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

}  // namespace
}  // namespace closecap::objectmotion
