// Known-answer tests of the actor take figures (eval_actor.h): the truth
// evaluated against itself gives 0; one finger angle off by 0.1 rad gives the
// RMS that angle makes over the constrained finger axes.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>

#include "pipeline/fs.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "stages/eval_command/eval_actor.h"

namespace closecap::evalreport {
namespace {

namespace fs = std::filesystem;
const fs::path kGt = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / "s01" / "gt";

fs::path TakeDir(const std::string& name, const std::string& joints_csv) {
  fs::path d = fs::temp_directory_path() / ("cc_eval_actor_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d / "skeleton_ik");
  std::ofstream(d / "skeleton_ik" / "joints.csv") << joints_csv;
  fs::copy_file(kGt / "skeleton.yaml", d / "skeleton_ik" / "skeleton.yaml");
  return d;
}

// gt joints.csv with `delta` added to column `column` (added when absent).
std::string Perturbed(const std::string& text, const std::string& column, double delta) {
  std::stringstream in(text), out;
  std::string line;
  std::getline(in, line);
  std::vector<std::string> header;
  {
    std::stringstream ls(line);
    std::string c;
    while (std::getline(ls, c, ',')) header.push_back(c);
  }
  const auto it = std::find(header.begin(), header.end(), column);
  const bool absent = it == header.end();
  const size_t col = it - header.begin();
  out << line << (absent ? "," + column : "") << "\n";
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::stringstream ls(line);
    std::string c;
    std::vector<std::string> cells;
    while (std::getline(ls, c, ',')) cells.push_back(c);
    if (absent) cells.push_back(std::to_string(delta));
    else cells[col] = std::to_string(std::stod(cells[col]) + delta);
    for (size_t i = 0; i < cells.size(); ++i) out << (i ? "," : "") << cells[i];
    out << "\n";
  }
  return out.str();
}

TEST(EvalActor, TruthAgainstItselfIsZeroAndOneAngleOffIsMeasured) {
  const fs::path gt_joints = kGt / "recordings" / "t01" / "joints.csv";
  ASSERT_TRUE(fs::exists(gt_joints)) << "sample session s01 missing at " << kGt;
  auto text = ReadFile(gt_joints);
  ASSERT_TRUE(text.ok());

  fs::path same = TakeDir("same", *text);
  auto a = EvalTakeActor(same, kGt, "t01");
  ASSERT_TRUE(a.ok()) << a.status().message();
  ASSERT_TRUE(a->fingertip_rms_mm && a->joint_position_rms_mm && a->joint_angle_rms_deg);
  EXPECT_NEAR(*a->fingertip_rms_mm, 0.0, 1e-9);
  EXPECT_NEAR(*a->joint_position_rms_mm, 0.0, 1e-9);
  EXPECT_NEAR(*a->joint_angle_rms_deg, 0.0, 1e-9);
  EXPECT_FALSE(a->max_penetration_mm) << "no object_motion output: must be null";
  EXPECT_GT(a->frames, 1000);

  // The constrained finger axes: every free axis of each fingertip sensor's segment and its finger ancestors.
  auto sk = skeleton::LoadSkeleton((kGt / "skeleton.yaml").string());
  auto ms = skeleton::LoadMarkerSet((kGt / "marker_set.yaml").string());
  ASSERT_TRUE(sk.ok() && ms.ok());
  ASSERT_TRUE(skeleton::BindMarkerSet(*sk, &*ms).ok());
  std::set<int> joints;
  for (const auto& s : ms->sensors)
    for (int j = s.joint; j >= 0 && sk->joints[j].name.find("Hand") != std::string::npos &&
                          sk->joints[j].name != "RightHand" && sk->joints[j].name != "LeftHand";
         j = sk->joints[j].parent)
      joints.insert(j);
  int axes = 0;
  for (int j : joints)
    for (int k = 0; k < 3; ++k) axes += sk->joints[j].IsFree(k) ? 1 : 0;
  ASSERT_GT(axes, 20);

  fs::path off = TakeDir("off", Perturbed(*text, "RightHandIndex2_z", 0.1));
  auto b = EvalTakeActor(off, kGt, "t01");
  ASSERT_TRUE(b.ok()) << b.status().message();
  EXPECT_NEAR(*b->joint_angle_rms_deg, 0.1 * 180.0 / M_PI / std::sqrt(static_cast<double>(axes)), 1e-3);
  // Only the index tip moves: by 2 * sin(0.05) * |PIP->tip| over the tips' count.
  EXPECT_GT(*b->fingertip_rms_mm, 1.0);
  EXPECT_LT(*b->fingertip_rms_mm, 10.0);
  fs::remove_all(same);
  fs::remove_all(off);
}

// s01 is a hands-only rig: joint_position_rms_mm covers only both hands (LeftHand/RightHand and their finger
// joints, 32), not the arms, spine, pelvis and legs.
TEST(EvalActor, HandsOnlyRigScoresTheHandJointsOnly) {
  const fs::path gt_joints = kGt / "recordings" / "t01" / "joints.csv";
  ASSERT_TRUE(fs::exists(gt_joints)) << "sample session s01 missing at " << kGt;
  auto text = ReadFile(gt_joints);
  ASSERT_TRUE(text.ok());
  // Root 0.1 m along x: every joint 100 mm off, so 100 mm whatever the joint set.
  auto shifted = EvalTakeActor(TakeDir("shift", Perturbed(*text, "root_x", 0.1)), kGt, "t01");
  ASSERT_TRUE(shifted.ok()) << shifted.status().message();
  EXPECT_NEAR(*shifted->joint_position_rms_mm, 100.0, 0.01);
  // The left elbow bent by 0.2 rad moves the left hand (16 of the 32 hand joints, 5 of the 10 fingertips) and
  // nothing else. Over the hands the figure is then close to the fingertips' (measured 49.8 vs 55.5 mm: the
  // finger joints lie a little nearer the elbow); over all 51 joints it would be sqrt(32/51) of it (0.71x).
  auto bent = EvalTakeActor(TakeDir("elbow", Perturbed(*text, "LeftForeArm_y", 0.2)), kGt, "t01");
  ASSERT_TRUE(bent.ok()) << bent.status().message();
  ASSERT_TRUE(bent->joint_position_rms_mm && bent->fingertip_rms_mm);
  std::printf("left elbow +0.2 rad: hand joints %.2f mm, fingertips %.2f mm\n", *bent->joint_position_rms_mm,
              *bent->fingertip_rms_mm);
  EXPECT_GT(*bent->joint_position_rms_mm, 0.8 * *bent->fingertip_rms_mm);
  EXPECT_LT(*bent->joint_position_rms_mm, 1.0 * *bent->fingertip_rms_mm);
}

}  // namespace
}  // namespace closecap::evalreport
