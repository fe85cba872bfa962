// BVH round trip: write a generated motion, read it back with a minimal
// independent reader, and compare both the channel values and the joint
// positions that a BVH viewer would compute from them.
#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/skeleton/bvh.h"
#include "pipeline/skeleton/motion.h"
#include "tests/skeleton/test_util.h"

namespace closecap::skeleton {
namespace {

struct BvhJoint {
  std::string name;
  int parent = -1;
  Vec3 offset = Vec3::Zero();
  std::vector<std::string> channels;
  bool end_site = false;
};
struct BvhFile {
  std::vector<BvhJoint> joints;
  int frames = 0;
  double frame_time = 0;
  std::vector<std::vector<double>> values;
};

BvhFile ReadBvh(const std::string& text) {
  BvhFile f;
  std::istringstream in(text);
  std::string tok;
  std::vector<int> stack;
  int last = -1;
  in >> tok;
  EXPECT_EQ(tok, "HIERARCHY");
  while (in >> tok) {
    if (tok == "ROOT" || tok == "JOINT" || tok == "End") {
      BvhJoint j;
      in >> j.name;  // "Site" for end sites
      j.end_site = tok == "End";
      j.parent = stack.empty() ? -1 : stack.back();
      f.joints.push_back(j);
      last = static_cast<int>(f.joints.size()) - 1;
    } else if (tok == "{") {
      stack.push_back(last);
    } else if (tok == "}") {
      stack.pop_back();
    } else if (tok == "OFFSET") {
      Vec3& o = f.joints.back().offset;
      in >> o.x() >> o.y() >> o.z();
    } else if (tok == "CHANNELS") {
      int n;
      in >> n;
      for (int i = 0; i < n; ++i) {
        std::string c;
        in >> c;
        f.joints.back().channels.push_back(c);
      }
    } else if (tok == "MOTION") {
      break;
    }
  }
  in >> tok >> f.frames;        // Frames: N
  in >> tok >> tok >> f.frame_time;  // Frame Time: t
  size_t nch = 0;
  for (const BvhJoint& j : f.joints) nch += j.channels.size();
  for (int i = 0; i < f.frames; ++i) {
    std::vector<double> v(nch);
    for (double& x : v) in >> x;
    f.values.push_back(v);
  }
  return f;
}

// What a BVH viewer computes: world position of every BVH joint for one frame.
std::vector<Vec3> BvhPositions(const BvhFile& f, const std::vector<double>& v) {
  std::vector<Rigid3> w(f.joints.size());
  size_t at = 0;
  for (size_t i = 0; i < f.joints.size(); ++i) {
    const BvhJoint& j = f.joints[i];
    Vec3 pos = j.offset;
    Mat3 rot = Mat3::Identity();
    for (const std::string& c : j.channels) {
      const double x = v[at++];
      const int axis = c[0] - 'X';
      if (c.find("position") != std::string::npos) pos[axis] = x;
      else rot = rot * Eigen::AngleAxisd(x * M_PI / 180.0, Vec3::Unit(axis)).toRotationMatrix();
    }
    Rigid3 local(Quat(rot), pos);
    w[i] = j.parent < 0 ? local : w[j.parent] * local;
  }
  std::vector<Vec3> out;
  for (const Rigid3& r : w) out.push_back(r.translation);
  return out;
}

// Every `step`-th frame of a generated grasp of a cylinder (empty when the generator fails, which the test says).
std::vector<MotionFrame> GraspFrames(const Skeleton& sk, size_t step) {
  const Rigid3 root = StandingRootPose(sk, Vec3(0.5, -0.2, 0), Vec3::UnitY(), Vec3::UnitZ());
  GraspObject obj;
  obj.signed_distance = CylinderSdf(0.035, 0.08);
  obj.world_from_object = Rigid3(Quat::Identity(), Vec3(0.62, 0.12, 1.05));
  auto m = GenerateGraspMotion(sk, root, obj, {});
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  std::vector<MotionFrame> frames;
  if (m.ok())
    for (size_t i = 0; i < m->frames.size(); i += step) frames.push_back(m->frames[i]);
  return frames;
}

TEST(Bvh, RoundTripKeepsAnglesAndPositions) {
  Skeleton sk = testing::Adult();
  // Every 20th frame keeps the test fast.
  const std::vector<MotionFrame> frames = GraspFrames(sk, 20);
  ASSERT_FALSE(frames.empty());

  const std::string path = (std::filesystem::temp_directory_path() / "closecap_bvh_test.bvh").string();
  BvhOptions opt;
  opt.bvh_from_world = Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitX())), Vec3::Zero());  // Z-up -> Y-up
  ASSERT_TRUE(WriteBvh(path, sk, frames, 240.0 / 20, opt).ok());  // the generator samples at 240 Hz
  auto text = ReadFile(path);
  ASSERT_TRUE(text.ok());
  std::filesystem::remove(path);
  BvhFile f = ReadBvh(*text);

  ASSERT_EQ(f.frames, static_cast<int>(frames.size()));
  EXPECT_NEAR(f.frame_time, 20.0 / 240.0, 1e-9);
  ASSERT_EQ(f.joints.size(), sk.joints.size());  // same joints, end sites included
  size_t mapped = 0;
  std::vector<int> to_sk(f.joints.size(), -1);
  for (size_t i = 0; i < f.joints.size(); ++i) {
    if (f.joints[i].end_site) {
      // Match end sites by parent and offset.
      for (size_t k = 0; k < sk.joints.size(); ++k)
        if (sk.joints[k].end_site && to_sk[f.joints[i].parent] == sk.joints[k].parent) to_sk[i] = static_cast<int>(k);
    } else {
      to_sk[i] = sk.Find(f.joints[i].name);
      ASSERT_GE(to_sk[i], 0) << f.joints[i].name;
      EXPECT_EQ(f.joints[i].channels.size(), i == 0 ? 6u : 3u);
      // Rotation channels in the skeleton's order.
      std::string order;
      for (const std::string& c : f.joints[i].channels)
        if (c.find("rotation") != std::string::npos) order += c[0];
      EXPECT_EQ(order, sk.joints[to_sk[i]].RotationOrderString()) << f.joints[i].name;
    }
    mapped += to_sk[i] >= 0;
  }
  EXPECT_EQ(mapped, sk.joints.size());

  double worst_angle_deg = 0, worst_pos = 0;
  for (size_t fi = 0; fi < frames.size(); ++fi) {
    // Channels of joints without an orient are exactly the joint angles (degrees).
    size_t at = 0;
    for (size_t i = 0; i < f.joints.size(); ++i) {
      const BvhJoint& bj = f.joints[i];
      if (bj.channels.empty()) continue;
      const Joint& jt = sk.joints[to_sk[i]];
      const size_t rot_at = at + (bj.channels.size() == 6 ? 3 : 0);
      if (i != 0 && jt.orient.angularDistance(Quat::Identity()) < 1e-12) {
        for (int k = 0; k < 3; ++k) {
          const int axis = bj.channels[(rot_at - at) + k][0] - 'X';
          worst_angle_deg =
              std::max(worst_angle_deg, std::abs(f.values[fi][rot_at + k] - frames[fi].angles[to_sk[i]][axis] * 180 / M_PI));
        }
      }
      at += bj.channels.size();
    }
    // Positions: BVH viewer FK == our FK (mapped into the BVH frame).
    std::vector<Vec3> bvh = BvhPositions(f, f.values[fi]);
    std::vector<Rigid3> fk = ForwardKinematics(sk, frames[fi].world_from_root, frames[fi].angles);
    for (size_t i = 0; i < f.joints.size(); ++i)
      worst_pos = std::max(worst_pos, (bvh[i] - opt.bvh_from_world * fk[to_sk[i]].translation).norm());
  }
  std::printf("BVH round trip: worst angle %.2e deg, worst joint position %.2e m\n", worst_angle_deg, worst_pos);
  EXPECT_LT(worst_angle_deg, 1e-5);
  EXPECT_LT(worst_pos, 1e-5);
}

// The library's reader (ParseBvh, used on the CMU motion): what the writer wrote comes back, joint positions
// equal to our forward kinematics in the BVH frame; a cut file is an error naming it.
TEST(Bvh, ParseBvhReadsWhatTheWriterWrote) {
  Skeleton sk = testing::Adult();
  const std::vector<MotionFrame> frames = GraspFrames(sk, 40);
  ASSERT_FALSE(frames.empty());
  BvhOptions opt;
  opt.bvh_from_world = Rigid3(Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitX())), Vec3::Zero());
  auto text = FormatBvh(sk, frames, 6.0, opt);
  ASSERT_TRUE(text.ok()) << text.status().ToString();
  auto f = ParseBvh(*text, "written.bvh");
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  size_t joints = 0, ends = 0, end_sites = 0;
  for (const auto& j : sk.joints) (j.end_site ? ends : joints) += 1;
  for (const auto& j : f->joints) end_sites += j.has_end;
  ASSERT_EQ(f->joints.size(), joints);
  EXPECT_EQ(end_sites, ends);
  ASSERT_EQ(f->frames.size(), frames.size());
  EXPECT_NEAR(f->frame_time, 1.0 / 6.0, 1e-6);
  double worst = 0;
  for (size_t fi = 0; fi < frames.size(); ++fi) {
    const BvhPose pose = BvhFramePose(*f, f->frames[fi]);
    const auto x = BvhWorldPositions(*f, pose, BvhWorldRotations(*f, pose));
    const auto fk = ForwardKinematics(sk, frames[fi].world_from_root, frames[fi].angles);
    for (size_t i = 0; i < f->joints.size(); ++i) {
      const int k = sk.Find(f->joints[i].name);
      ASSERT_GE(k, 0) << f->joints[i].name;
      worst = std::max(worst, (x[i] - opt.bvh_from_world * fk[k].translation).norm());
    }
  }
  EXPECT_LT(worst, 1e-5);  // the writer's 6 decimals
  auto cut = ParseBvh(text->substr(0, text->size() - 40), "cut.bvh");
  ASSERT_FALSE(cut.ok());
  EXPECT_NE(cut.status().message().find("cut.bvh"), std::string::npos) << cut.status().message();
  EXPECT_FALSE(ParseBvh("MOTION\nFrames: 1\n", "nohierarchy.bvh").ok());
}

TEST(Bvh, RejectsMismatchedFrames) {
  Skeleton sk = testing::Adult();
  MotionFrame f;
  f.angles.resize(3);
  auto r = FormatBvh(sk, {f}, 240.0);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("frame 0"), std::string::npos);
  EXPECT_FALSE(FormatBvh(sk, {}, 0.0).ok());
}

}  // namespace
}  // namespace closecap::skeleton
