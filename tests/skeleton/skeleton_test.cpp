// Skeleton loading, forward kinematics, limits and marker-set placement,
// checked against poses computed by hand.
#include <gtest/gtest.h>

#include <random>
#include <set>

#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "tests/skeleton/test_util.h"

namespace closecap::skeleton {
namespace {

using testing::Adult;
using testing::ConfigPath;
constexpr double kDeg = M_PI / 180.0;

void ExpectNear(const Vec3& a, const Vec3& b, double tol, const std::string& what = "") {
  EXPECT_LT((a - b).norm(), tol) << what << ": got " << a.transpose() << " expected " << b.transpose();
}

TEST(Skeleton, AdultHasTheHumanIkJointsAndEndSites) {
  Skeleton sk = Adult();
  std::vector<std::string> names = {"Hips", "Spine", "Spine1", "Neck", "Head", "LeftUpLeg", "LeftLeg", "LeftFoot",
                                    "RightUpLeg", "RightLeg", "RightFoot"};
  for (const char* side : {"Left", "Right"}) {
    for (const char* j : {"Shoulder", "Arm", "ForeArm", "Hand"}) names.push_back(std::string(side) + j);
    for (const char* f : {"Thumb", "Index", "Middle", "Ring", "Pinky"}) {
      for (int k = 1; k <= 3; ++k) names.push_back(std::string(side) + "Hand" + f + std::to_string(k));
      names.push_back(std::string(side) + "Hand" + f + "Tip");
    }
  }
  for (const std::string& n : names) EXPECT_GE(sk.Find(n), 0) << n;
  int ends = 0;
  for (const Joint& j : sk.joints) ends += j.end_site;
  EXPECT_EQ(ends, 13);  // 10 fingertips, head top, 2 toes
  EXPECT_EQ(sk.joints[0].name, "Hips");
  for (size_t i = 1; i < sk.joints.size(); ++i) EXPECT_LT(sk.joints[i].parent, static_cast<int>(i));
}

TEST(Skeleton, AdultDimensionsAreRealistic) {
  Skeleton sk = Adult();
  Rigid3 root = StandingRootPose(sk, Vec3::Zero(), Vec3::UnitY(), Vec3::UnitZ());
  auto fk = ForwardKinematics(sk, root, sk.ZeroAngles());
  auto p = [&](const char* n) { return fk[sk.Find(n)].translation; };
  EXPECT_NEAR(std::min(p("LeftToeEnd").z(), p("RightToeEnd").z()), 0.0, 1e-12);
  EXPECT_NEAR(p("HeadTop").z(), 1.73, 0.05);        // body height without hair
  EXPECT_NEAR(p("RightArm").z(), 1.42, 0.04);       // shoulder height
  const double span = (p("LeftHandMiddleTip") - p("RightHandMiddleTip")).norm();
  EXPECT_NEAR(span, 1.78, 0.06);                   // arm span ~ body height
  const double hand = (p("RightHandMiddleTip") - p("RightHand")).norm();
  EXPECT_NEAR(hand, 0.19, 0.015);                   // wrist crease to middle fingertip
  // Facing +y: the right hand is at +x (the actor's right).
  EXPECT_GT(p("RightHand").x(), 0.6);
  EXPECT_LT(p("LeftHand").x(), -0.6);
}

TEST(Skeleton, SmallHandsScaleTheHandsOnly) {
  auto small = LoadSkeleton(ConfigPath("skeletons/small_hands.yaml"));
  ASSERT_TRUE(small.ok()) << small.status().ToString();
  Skeleton sk = Adult();
  auto a = ForwardKinematics(sk, Rigid3(), sk.ZeroAngles());
  auto b = ForwardKinematics(*small, Rigid3(), small->ZeroAngles());
  auto len = [](const Skeleton& s, const std::vector<Rigid3>& fk, const char* from, const char* to) {
    return (fk[s.Find(to)].translation - fk[s.Find(from)].translation).norm();
  };
  EXPECT_NEAR(len(*small, b, "RightHand", "RightHandMiddleTip") / len(sk, a, "RightHand", "RightHandMiddleTip"), 0.85,
              1e-6);
  EXPECT_NEAR(len(*small, b, "RightArm", "RightHand"), len(sk, a, "RightArm", "RightHand"), 1e-12);
}

TEST(Skeleton, LoadErrorsNameFileAndKey) {
  auto missing = LoadSkeleton("/nonexistent/skeleton.yaml");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("/nonexistent/skeleton.yaml"), std::string::npos);

  const std::string head = "name: t\njoints:\n  - name: Root\n    parent: ~\n    offset: [0, 0, 0]\n"
                           "    rotation_order: ZYX\n    limits: {x: [-10, 10], y: [0, 0], z: [0, 0]}\n";
  struct Case {
    std::string yaml;
    std::vector<std::string> expect;
  };
  std::vector<Case> cases = {
      {head + "  - name: A\n    parent: Root\n    rotation_order: ZYX\n    limits: {x: [0,0], y: [0,0], z: [0,0]}\n",
       {"t.yaml", "joints[1] (A)", "offset"}},
      {head + "  - name: A\n    parent: Nope\n    offset: [1,0,0]\n    rotation_order: ZYX\n"
              "    limits: {x: [0,0], y: [0,0], z: [0,0]}\n",
       {"joints[1] (A)", "Nope"}},
      {head + "  - name: A\n    parent: Root\n    offset: [1,0,0]\n    rotation_order: ZZX\n"
              "    limits: {x: [0,0], y: [0,0], z: [0,0]}\n",
       {"joints[1] (A).rotation_order", "repeats"}},
      {head + "  - name: A\n    parent: Root\n    offset: [1,0,0]\n    rotation_order: ZYX\n"
              "    limits: {x: [10,0], y: [0,0], z: [0,0]}\n",
       {"limits.x", "min"}},
      {head + "  - name: A\n    parent: Root\n    offset: [1,0]\n    rotation_order: ZYX\n"
              "    limits: {x: [0,0], y: [0,0], z: [0,0]}\n",
       {"offset", "3 numbers"}},
      {head + "  - name: A\n    parent: Root\n    offset: [1,0,0]\n    rotation_order: ZYX\n"
              "    orient: [2, 0, 0, 0]\n    limits: {x: [0,0], y: [0,0], z: [0,0]}\n",
       {"orient", "norm"}},
      {head + "  - name: Root\n    parent: Root\n    offset: [1,0,0]\n    rotation_order: ZYX\n"
              "    limits: {x: [0,0], y: [0,0], z: [0,0]}\n",
       {"duplicate"}},
      {"name: t\njoints: [\n", {"t.yaml", "line"}},
      {head + "end_sites:\n  - {name: E, parent: Missing, offset: [0, 0, 1]}\n", {"end_sites[0] (E)", "Missing"}},
  };
  for (const Case& c : cases) {
    auto r = ParseSkeleton(c.yaml, "t.yaml");
    ASSERT_FALSE(r.ok()) << c.yaml;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    for (const std::string& e : c.expect)
      EXPECT_NE(r.status().message().find(e), std::string::npos) << "'" << e << "' not in: " << r.status().message();
  }
}

TEST(Skeleton, EulerRoundTripsForAllOrders) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> outer(-3.0, 3.0), middle(-1.5, 1.5);
  for (const char* o : {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"}) {
    auto order = ParseRotationOrder(o);
    ASSERT_TRUE(order.ok());
    // Composition is left to right in the listed order.
    Vec3 a(0.3, -0.5, 0.7);
    Mat3 expect = Mat3::Identity();
    for (int ax : *order) expect = expect * Eigen::AngleAxisd(a[ax], Vec3::Unit(ax)).toRotationMatrix();
    EXPECT_LT((EulerToRotation(a, *order) - expect).norm(), 1e-12) << o;
    for (int i = 0; i < 200; ++i) {
      Vec3 v;
      v[(*order)[0]] = outer(rng);
      v[(*order)[1]] = middle(rng);
      v[(*order)[2]] = outer(rng);
      Vec3 back = RotationToEuler(EulerToRotation(v, *order), *order);
      EXPECT_LT((back - v).norm(), 1e-9) << o << " " << v.transpose();
    }
  }
  EXPECT_FALSE(ParseRotationOrder("XY").ok());
  EXPECT_FALSE(ParseRotationOrder("XYW").ok());
}

// A three-joint chain whose poses are easy to compute by hand.
const char* kChain = R"(name: chain
joints:
  - {name: A, parent: ~, offset: [0, 0, 0], rotation_order: ZYX, limits: {x: [-90, 90], y: [-90, 90], z: [-90, 90]}}
  - {name: B, parent: A, offset: [1, 0, 0], rotation_order: XYZ, limits: {x: [-90, 90], y: [0, 0], z: [0, 0]}}
  - {name: C, parent: B, offset: [0, 2, 0], rotation_order: ZYX, orient: [0.7071067811865476, 0, 0.7071067811865476, 0],
     limits: {x: [0, 0], y: [0, 0], z: [-45, 45]}}
end_sites:
  - {name: D, parent: C, offset: [0, 0, 3]}
)";

TEST(ForwardKinematics, MatchesHandComputedChain) {
  auto sk = ParseSkeleton(kChain, "chain");
  ASSERT_TRUE(sk.ok()) << sk.status().ToString();
  JointAngles q = sk->ZeroAngles();
  q[0].z() = 90 * kDeg;  // A: Rz(90)
  q[1].x() = 90 * kDeg;  // B: Rx(90)
  const Rigid3 root(Quat::Identity(), Vec3(10, 0, 0));
  auto fk = ForwardKinematics(*sk, root, q);
  // B = root + Rz90 (1,0,0) = (10, 1, 0)
  ExpectNear(fk[1].translation, Vec3(10, 1, 0), 1e-12, "B");
  // C = B + Rz90 Rx90 (0,2,0) = B + Rz90 (0,0,2) = (10, 1, 2)
  ExpectNear(fk[2].translation, Vec3(10, 1, 2), 1e-12, "C");
  // C's frame = Rz90 Rx90 Ry90 (orient); D = C + R (0,0,3):
  // Ry90 (0,0,3) = (3,0,0); Rx90 (3,0,0) = (3,0,0); Rz90 (3,0,0) = (0,3,0).
  ExpectNear(fk[3].translation, Vec3(10, 4, 2), 1e-12, "D");
  // Rotating C by z = 45 deg: D = C + Rz90 Rx90 Ry90 Rz45 (0,0,3) - Rz45 leaves z alone.
  q[2].z() = 45 * kDeg;
  ExpectNear(ForwardKinematics(*sk, root, q)[3].translation, Vec3(10, 4, 2), 1e-12, "D, C twisted");
  // World rotation composes root * local.
  const Rigid3 turned(Quat(Eigen::AngleAxisd(M_PI, Vec3::UnitX())), Vec3::Zero());
  q[2].z() = 0;
  ExpectNear(ForwardKinematics(*sk, turned, q)[3].translation, Vec3(0, -4, -2), 1e-12, "D, root turned");
}

TEST(ForwardKinematics, AdultArmPostures) {
  Skeleton sk = Adult();
  JointAngles q = sk.ZeroAngles();
  auto fk0 = ForwardKinematics(sk, Rigid3(), q);
  const int arm = sk.Find("RightArm"), fore = sk.Find("RightForeArm"), hand = sk.Find("RightHand");
  const Vec3 shoulder = fk0[arm].translation;
  // Arm hanging down (z = +90 for the right arm): elbow and wrist straight below the shoulder.
  q[arm].z() = 90 * kDeg;
  auto fk1 = ForwardKinematics(sk, Rigid3(), q);
  ExpectNear(fk1[fore].translation, shoulder + Vec3(0, -0.28, 0), 1e-12, "elbow");
  ExpectNear(fk1[hand].translation, shoulder + Vec3(0, -0.53, 0), 1e-12, "wrist");
  // Elbow flexed 90 deg (y = +90 for the right forearm) with the arm in the T-pose: forearm points forward.
  q = sk.ZeroAngles();
  q[fore].y() = 90 * kDeg;
  auto fk2 = ForwardKinematics(sk, Rigid3(), q);
  ExpectNear(fk2[hand].translation, shoulder + Vec3(-0.28, 0, 0.25), 1e-12, "wrist, elbow flexed");
  // Index fully curled at the MCP (z = +90): the finger points down (palm side).
  q = sk.ZeroAngles();
  const int mcp = sk.Find("RightHandIndex1");
  q[mcp].z() = 90 * kDeg;
  auto fk3 = ForwardKinematics(sk, Rigid3(), q);
  ExpectNear(fk3[sk.Find("RightHandIndexTip")].translation, fk3[mcp].translation + Vec3(0, -0.083, 0), 1e-12,
             "index tip");
}

TEST(Skeleton, ClampToLimits) {
  Skeleton sk = Adult();
  JointAngles q = sk.ZeroAngles();
  const int pip = sk.Find("RightHandIndex2");
  q[pip] = Vec3(0.5, 0, 3.0);  // x is locked, z beyond 110 deg
  EXPECT_NEAR(MaxLimitViolation(sk, q), 3.0 - 110 * kDeg, 1e-12);
  ClampToLimits(sk, &q);
  EXPECT_EQ(q[pip].x(), 0.0);
  EXPECT_NEAR(q[pip].z(), 110 * kDeg, 1e-12);
  EXPECT_EQ(MaxLimitViolation(sk, q), 0.0);
}

TEST(MarkerSet, BothSetsLoadWithTwelveSensors) {
  Skeleton sk = Adult();
  for (const char* f : {"marker_sets/intricate_two_hand.yaml", "marker_sets/full_body.yaml"}) {
    auto ms = LoadMarkerSet(ConfigPath(f));
    ASSERT_TRUE(ms.ok()) << ms.status().ToString();
    ASSERT_TRUE(BindMarkerSet(sk, &*ms).ok());
    EXPECT_EQ(ms->sensors.size(), 12u) << f;
    std::set<int> st;
    for (const auto& s : ms->sensors) st.insert(s.station);
    EXPECT_EQ(st.size(), 12u);
    EXPECT_EQ(*st.begin(), 1);
    EXPECT_EQ(*st.rbegin(), 12);  // stations 13..16 stay free for objects
  }
}

TEST(MarkerSet, FingertipSensorsSitOnTheNail) {
  Skeleton sk = Adult();
  auto ms = LoadMarkerSet(ConfigPath("marker_sets/intricate_two_hand.yaml"));
  ASSERT_TRUE(ms.ok());
  ASSERT_TRUE(BindMarkerSet(sk, &*ms).ok());
  JointAngles q = sk.ZeroAngles();
  auto fk = ForwardKinematics(sk, Rigid3(), q);
  auto poses = SensorPoses(*ms, fk);
  int tips = 0;
  for (size_t i = 0; i < ms->sensors.size(); ++i) {
    const SensorPlacement& s = ms->sensors[i];
    const Joint& seg = sk.joints[s.joint];
    if (seg.name.find("3") == std::string::npos) continue;  // distal phalanges only
    ++tips;
    const Rigid3& w_seg = fk[s.joint];
    const Vec3 tip = fk[seg.children[0]].translation;
    // On the nail side: the segment's +y ("back of the finger") and the sensor's z agree.
    const Vec3 nail = w_seg.rotation * Vec3::UnitY();
    EXPECT_GT(nail.dot(poses[i].rotation * Vec3::UnitZ()), 0.99) << s.name;
    // Over the distal phalanx: between the DIP joint and the fingertip along the bone, 8-11 mm above it.
    const Vec3 rel = poses[i].translation - w_seg.translation;
    const Vec3 bone = tip - w_seg.translation;
    const double along = rel.dot(bone.normalized()) / bone.norm();
    EXPECT_GT(along, 0.3) << s.name;
    EXPECT_LT(along, 0.9) << s.name;
    EXPECT_NEAR(rel.dot(nail), 0.009, 0.002) << s.name;
    // Sensor x points to the fingertip.
    EXPECT_GT((poses[i].rotation * Vec3::UnitX()).dot(bone.normalized()), 0.99) << s.name;
  }
  EXPECT_EQ(tips, 10);
  // T-pose, palms down: finger nails face up.
  const int idx = ms->FindStation(2);
  ASSERT_GE(idx, 0);
  EXPECT_EQ(ms->sensors[idx].segment, "RightHandIndex3");
  EXPECT_GT((poses[idx].rotation * Vec3::UnitZ()).y(), 0.99);
}

TEST(MarkerSet, SensorPoseForAKnownPosture) {
  Skeleton sk = Adult();
  auto ms = LoadMarkerSet(ConfigPath("marker_sets/intricate_two_hand.yaml"));
  ASSERT_TRUE(ms.ok());
  ASSERT_TRUE(BindMarkerSet(sk, &*ms).ok());
  const int idx = ms->FindStation(2);  // right index tip: segment_from_sensor translation (-0.011, 0.009, 0)
  ASSERT_GE(idx, 0);
  ExpectNear(ms->sensors[idx].segment_from_sensor.translation, Vec3(-0.011, 0.009, 0), 1e-12, "yaml");
  JointAngles q = sk.ZeroAngles();
  const int dip = sk.Find("RightHandIndex3");
  q[dip].z() = 90 * kDeg;  // distal phalanx bent straight down
  const Rigid3 root(Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitX())), Vec3(1, 2, 3));  // Y-up -> Z-up
  auto fk = ForwardKinematics(sk, root, q);
  auto poses = SensorPoses(*ms, fk);
  // In the skeleton frame: sensor = DIP + Rz(90) (-0.011, 0.009, 0) = DIP + (-0.009, -0.011, 0).
  const Vec3 dip_skel = root.Inverse() * fk[dip].translation;
  ExpectNear(root.Inverse() * poses[idx].translation, dip_skel + Vec3(-0.009, -0.011, 0), 1e-12, "sensor");
  // Sensor z (out of the nail) now points along skeleton -x... Rz(90) (0,1,0) = (-1,0,0).
  const Vec3 z_skel = root.rotation.conjugate() * (poses[idx].rotation * Vec3::UnitZ());
  ExpectNear(z_skel, Vec3(-1, 0, 0), 1e-12, "sensor z");
}

TEST(MarkerSet, LoadErrors) {
  Skeleton sk = Adult();
  const std::string s1 = "name: m\nsensors:\n  - station: 1\n    segment: RightHand\n"
                         "    segment_from_sensor: {translation: [0, 0, 0], rotation: [1, 0, 0, 0]}\n";
  ASSERT_TRUE(ParseMarkerSet(s1, "m.yaml").ok());
  struct Case {
    std::string yaml;
    std::string expect;
  };
  std::vector<Case> cases = {
      {"name: m\nsensors:\n  - station: 17\n    segment: RightHand\n"
       "    segment_from_sensor: {translation: [0, 0, 0], rotation: [1, 0, 0, 0]}\n",
       "1..16"},
      {s1 + "  - station: 1\n    segment: LeftHand\n"
            "    segment_from_sensor: {translation: [0, 0, 0], rotation: [1, 0, 0, 0]}\n",
       "used twice"},
      {"name: m\nsensors:\n  - station: 3\n    segment: RightHand\n    segment_from_sensor: {translation: [0, 0, 0]}\n",
       "sensors[0] (station 3).segment_from_sensor.rotation"},
      {"name: m\nsensors:\n  - station: 3\n    segment_from_sensor: {translation: [0, 0, 0], rotation: [1, 0, 0, 0]}\n",
       "segment"},
      {"name: m\nsensors: []\n", "non-empty"},
  };
  for (const Case& c : cases) {
    auto r = ParseMarkerSet(c.yaml, "m.yaml");
    ASSERT_FALSE(r.ok()) << c.yaml;
    EXPECT_NE(r.status().message().find(c.expect), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find("m.yaml"), std::string::npos) << r.status().message();
  }
  auto ms = ParseMarkerSet("name: m\nsensors:\n  - station: 5\n    segment: RightTail\n"
                           "    segment_from_sensor: {translation: [0, 0, 0], rotation: [1, 0, 0, 0]}\n",
                           "m.yaml");
  ASSERT_TRUE(ms.ok());
  Status st = BindMarkerSet(sk, &*ms);
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_NE(st.message().find("station 5"), std::string::npos);
  EXPECT_NE(st.message().find("RightTail"), std::string::npos);
}

}  // namespace
}  // namespace closecap::skeleton
