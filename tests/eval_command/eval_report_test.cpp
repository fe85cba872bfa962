// Known-answer tests of the evaluation pieces behind `closecap eval`.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>

#include "pipeline/fs.h"
#include "stages/eval_command/eval_report.h"

namespace closecap::evalreport {
namespace {

using field_calibration::CalibrationPoint;
using field_calibration::FieldCorrection;
using field_calibration::FieldCorrectionOptions;

const fs::path kGt = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / "s01" / "gt";

fs::path TempDir(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("cc_eval_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A complete 3x3 pole lattice with 3 sensors; measured = true + offset.
std::vector<CalibrationPoint> LatticePoints(const Vec3& offset) {
  std::vector<CalibrationPoint> pts;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) {
        CalibrationPoint p;
        p.position = "p" + std::to_string(r) + std::to_string(c);
        p.sensor = k;
        p.true_pose = Rigid3(Quat::Identity(), Vec3(0.2 + 0.2 * c, -0.2 + 0.2 * r, -0.2 * k));
        p.measured_pose = Rigid3(Quat::Identity(), p.true_pose.translation + offset);
        pts.push_back(p);
      }
  return pts;
}

std::vector<FieldTruthSample> SamplesInside(const Vec3& d, const Vec3& w) {
  std::vector<FieldTruthSample> s;
  Quat err(Eigen::AngleAxisd(w.norm(), w.normalized()));
  for (double x : {0.25, 0.35, 0.5}) {
    FieldTruthSample t;
    t.true_pose = Rigid3(Quat::Identity(), Vec3(x, 0.05, -0.15));
    t.distorted_pose = Rigid3(err, t.true_pose.translation + d);
    s.push_back(t);
  }
  FieldTruthSample far;  // outside the calibrated volume: not counted
  far.true_pose = Rigid3(Quat::Identity(), Vec3(3, 3, 3));
  far.distorted_pose = Rigid3(Quat::Identity(), Vec3(3.1, 3, 3));
  s.push_back(far);
  return s;
}

TEST(MeasureCorrection, IdentityCorrectionLeavesRawErrors) {
  FieldCorrectionOptions o;
  o.model = "linear";
  auto corr = FieldCorrection::Fit(LatticePoints(Vec3::Zero()), o);
  ASSERT_TRUE(corr.ok()) << corr.status().ToString();
  const Vec3 d(0.003, -0.004, 0.0);        // 5 mm
  const Vec3 w(0.0, 0.0, 2.0 * M_PI / 180); // 2 deg
  auto e = MeasureCorrection(*corr, SamplesInside(d, w));
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->count, 3);
  EXPECT_EQ(e->outside, 1);
  EXPECT_NEAR(e->position_rms_m_raw, 0.005, 1e-9);
  EXPECT_NEAR(e->orientation_rms_deg_raw, 2.0, 1e-6);
  EXPECT_NEAR(e->position_rms_m_corrected, e->position_rms_m_raw, 1e-9);
  EXPECT_NEAR(e->orientation_rms_deg_corrected, e->orientation_rms_deg_raw, 1e-6);
}

TEST(MeasureCorrection, ConstantOffsetIsRemoved) {
  const Vec3 d(0.003, -0.004, 0.0);
  FieldCorrectionOptions o;
  o.model = "linear";
  auto corr = FieldCorrection::Fit(LatticePoints(d), o);
  ASSERT_TRUE(corr.ok()) << corr.status().ToString();
  auto e = MeasureCorrection(*corr, SamplesInside(d, Vec3(0, 0, 1e-9)));
  ASSERT_TRUE(e.ok());
  EXPECT_NEAR(e->position_rms_m_raw, 0.005, 1e-9);
  EXPECT_LT(e->position_rms_m_corrected, 1e-6);
}

TEST(MeasureCorrection, NothingInsideIsAnError) {
  FieldCorrectionOptions o;
  o.model = "linear";
  auto corr = FieldCorrection::Fit(LatticePoints(Vec3::Zero()), o);
  ASSERT_TRUE(corr.ok());
  auto s = SamplesInside(Vec3::Zero(), Vec3(0, 0, 0.01));
  s.erase(s.begin(), s.begin() + 3);
  EXPECT_FALSE(MeasureCorrection(*corr, s).ok());
}

TEST(ReadDistortionGrid, KnownRow) {
  fs::path d = TempDir("grid");
  std::ofstream(d / "g.csv") << "world_x,world_y,world_z,x,y,z,dx,dy,dz,rx,ry,rz,position_error_mm,rotation_error_deg\n"
                                "0,0,0,0.5,0.1,-0.2,0.003,0.0,0.004,0.0,0.0174532925,0.0,5.0,1.0\n";
  auto g = ReadDistortionGrid(d / "g.csv");
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  ASSERT_EQ(g->size(), 1u);
  EXPECT_NEAR(((*g)[0].distorted_pose.translation - (*g)[0].true_pose.translation).norm(), 0.005, 1e-12);
  EXPECT_NEAR(RotationErrorDeg((*g)[0].distorted_pose.rotation, (*g)[0].true_pose.rotation), 1.0, 1e-6);

  std::ofstream(d / "bad.csv") << "x,y,z\n1,2,3\n";
  auto bad = ReadDistortionGrid(d / "bad.csv");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("bad.csv"), std::string::npos) << bad.status().message();
  EXPECT_NE(bad.status().message().find("dx"), std::string::npos);
  fs::remove_all(d);
}

TEST(EvaluateSession, MissingStagesAreNullAndShapeIsExact) {
  ASSERT_TRUE(fs::exists(kGt / "scene.json")) << "sample session gt missing at " << kGt;
  fs::path out = TempDir("empty");
  fs::create_directories(out / "database" / "s01");
  auto s = EvaluateSession(out, kGt, "s01");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  auto j = nlohmann::json::parse(ToJson({*s}));
  ASSERT_EQ(j.size(), 1u);
  ASSERT_TRUE(j.contains("sessions"));
  ASSERT_EQ(j["sessions"].size(), 1u);
  const auto& js = j["sessions"]["s01"];
  auto keys = [](const nlohmann::json& o) {
    std::vector<std::string> k;
    for (auto it = o.begin(); it != o.end(); ++it) k.push_back(it.key());
    std::sort(k.begin(), k.end());
    return k;
  };
  using V = std::vector<std::string>;
  EXPECT_EQ(keys(js), (V{"field_calibration", "objects", "takes", "world_alignment"}));
  EXPECT_EQ(keys(js["field_calibration"]),
            (V{"linear_baseline_position_rms_mm", "orientation_rms_deg_corrected",
               "orientation_rms_deg_corrected_takes", "orientation_rms_deg_raw", "orientation_rms_deg_raw_takes",
               "position_rms_mm_corrected", "position_rms_mm_corrected_takes", "position_rms_mm_raw",
               "position_rms_mm_raw_takes"}));
  EXPECT_EQ(keys(js["world_alignment"]), (V{"rotation_error_deg", "translation_error_mm"}));
  EXPECT_EQ(keys(js["objects"]), (V{"bottle", "cup"}));
  EXPECT_EQ(keys(js["objects"]["cup"]), (V{"cloud_completeness", "cloud_median_mm", "cloud_p95_mm",
                                           "mesh_chamfer_mm", "mesh_hausdorff_mm", "watertight"}));
  EXPECT_EQ(keys(js["takes"]), (V{"t01", "t02", "t03"}));
  EXPECT_EQ(keys(js["takes"]["t01"]),
            (V{"fingertip_rms_mm", "joint_angle_rms_deg", "joint_position_rms_mm", "max_penetration_mm",
               "object_rotation_error_deg", "object_translation_error_mm", "offset_error_mm"}));
  for (const auto* group : {&js["field_calibration"], &js["world_alignment"], &js["objects"]["cup"],
                            &js["objects"]["bottle"], &js["takes"]["t02"]})
    for (auto it = group->begin(); it != group->end(); ++it) EXPECT_TRUE(it->is_null()) << it.key();
  const std::string table = FormatTable({*s});
  EXPECT_NE(table.find("missing"), std::string::npos);
  EXPECT_EQ(table.find(" 0.000"), std::string::npos) << table;
  fs::remove_all(out);
}

TEST(EvaluateSession, WorldAlignmentErrorsAgainstTruth) {
  ASSERT_TRUE(fs::exists(kGt / "scene.json")) << "sample session gt missing at " << kGt;
  auto scene = nlohmann::json::parse(*ReadFile(kGt / "scene.json"));
  auto p = scene["world_from_transmitter"]["position_m"];
  auto q = scene["world_from_transmitter"]["quaternion_wxyz"];
  Quat truth(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>());
  Quat est = truth * Quat(Eigen::AngleAxisd(1.5 * M_PI / 180, Vec3(0.6, 0.0, 0.8)));
  fs::path out = TempDir("world");
  fs::create_directories(out / "database" / "s01" / "world_alignment");
  nlohmann::json w = {{"world_from_magnetic",
                       {{"scale", 1.0},
                        {"rotation", {est.w(), est.x(), est.y(), est.z()}},
                        {"translation", {p[0].get<double>() + 0.003, p[1].get<double>() - 0.004, p[2]}}}}};
  std::ofstream(out / "database" / "s01" / "world_alignment" / "world.json") << w.dump();
  auto s = EvaluateSession(out, kGt, "s01");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_TRUE(s->world_alignment.translation_error_mm.has_value());
  EXPECT_NEAR(*s->world_alignment.translation_error_mm, 5.0, 1e-6);
  EXPECT_NEAR(*s->world_alignment.rotation_error_deg, 1.5, 1e-6);

  std::ofstream(out / "database" / "s01" / "world_alignment" / "world.json") << "{\"nope\": 1}";
  auto bad = EvaluateSession(out, kGt, "s01");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("world.json"), std::string::npos) << bad.status().message();
  fs::remove_all(out);
}

// Two overlapping closed parts like the simulator's bottle: a 10 cm cube and a 4 cm cube sitting
// half inside it on its top face. The part of the small cube inside the big one (and the big
// cube's top inside the small one) is hidden; a mesh of the union's outer surface must measure ~0
// against the outer surface while the plain Hausdorff sees the hidden faces.
TEST(OuterSurface, HiddenFacesOfOverlappingPartsAreNotCounted) {
  eval::TriangleMesh big = eval::MakeBox(Vec3(0.05, 0.05, 0.05));
  eval::TriangleMesh small = eval::MakeBox(Vec3(0.02, 0.02, 0.02)).Transformed(Rigid3(Quat::Identity(), Vec3(0, 0, 0.05)));
  eval::TriangleMesh truth = big;
  const int off = static_cast<int>(truth.vertices.size());
  truth.vertices.insert(truth.vertices.end(), small.vertices.begin(), small.vertices.end());
  for (auto f : small.faces) truth.faces.push_back(f + Eigen::Vector3i::Constant(off));
  OuterSurfaceOptions o;
  o.samples = 4000;
  int hidden = 0;
  auto outer = OuterSurfaceSamples(truth, o, &hidden);
  // Hidden area: the small cube's lower half (4 sides 4x2 + bottom 4x4 = 48 cm2) and the big cube's
  // top under it (16 cm2), out of 600 + 96 cm2.
  const double hidden_fraction = static_cast<double>(hidden) / o.samples;
  EXPECT_NEAR(hidden_fraction, 64.0 / 696.0, 0.02);
  for (const auto& p : outer) {
    const bool inside_big = (p.cwiseAbs().array() < 0.05 - 1e-9).all();
    const bool inside_small = ((p - Vec3(0, 0, 0.05)).cwiseAbs().array() < 0.02 - 1e-9).all();
    EXPECT_FALSE(inside_big || inside_small) << p.transpose();
  }
  // The truth itself against its outer surface: 0.
  auto self = CompareWithOuterSurface(truth, truth, o);
  ASSERT_TRUE(self.ok()) << self.status().ToString();
  EXPECT_LT(self->hausdorff, 1e-9);
  // The big cube alone as the "mesh": it misses the small cube's outer half (its top is 2 cm above).
  auto part = CompareWithOuterSurface(big, truth, o);
  ASSERT_TRUE(part.ok());
  EXPECT_NEAR(part->b_to_a.max, 0.02, 0.001);
  EXPECT_LT(part->a_to_b.max, 1e-9);
}

}  // namespace
}  // namespace closecap::evalreport
