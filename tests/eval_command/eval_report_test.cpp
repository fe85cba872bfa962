// Known-answer tests of the evaluation pieces behind `closecap eval`.
#include <gtest/gtest.h>

#include <fstream>
#include <set>

#include <nlohmann/json.hpp>

#include "pipeline/fs.h"
#include "stages/eval_command/eval_io.h"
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
  EXPECT_EQ(keys(js), (V{"actor_calibration", "camera_intrinsics", "field_calibration", "objects", "takes",
                         "takes_summary", "targets", "world_alignment"}));
  // No actor_calibration output: every figure null, counts 0.
  for (const auto& [k, v] : js["actor_calibration"].items())
    if (k == "bones" || k == "observed_bones") EXPECT_EQ(v, 0) << k;
    else EXPECT_TRUE(v.is_null()) << k;
  EXPECT_EQ(js["actor_calibration"].size(), 10u);
  // No camera_intrinsics output: every figure null.
  for (const auto& [k, v] : js["camera_intrinsics"].items()) EXPECT_TRUE(v.is_null()) << k;
  EXPECT_EQ(js["camera_intrinsics"].size(), 10u);
  EXPECT_EQ(keys(js["field_calibration"]),
            (V{"gauge_rotation_deg", "gauge_translation_mm", "linear_baseline_position_rms_mm",
               "orientation_rms_deg_corrected", "orientation_rms_deg_corrected_gauge_free",
               "orientation_rms_deg_corrected_takes", "orientation_rms_deg_raw", "orientation_rms_deg_raw_gauge_free",
               "orientation_rms_deg_raw_takes", "position_rms_mm_corrected", "position_rms_mm_corrected_gauge_free",
               "position_rms_mm_corrected_takes", "position_rms_mm_raw", "position_rms_mm_raw_gauge_free",
               "position_rms_mm_raw_takes", "raw_gauge_rotation_deg", "raw_gauge_translation_mm"}));
  EXPECT_EQ(keys(js["takes_summary"]), (V{"fraction_within_5mm_3deg", "pairs", "pairs_within_5mm_3deg", "reattached",
                                          "worst_offset_at", "worst_offset_error_mm"}));
  EXPECT_TRUE(js["takes_summary"]["fraction_within_5mm_3deg"].is_null());
  EXPECT_EQ(js["takes_summary"]["pairs"], 0);
  // Every target is listed even when its figure is missing: value null, ok null.
  ASSERT_TRUE(js["targets"].is_array());
  std::set<std::string> targeted;
  for (const auto& t : js["targets"]) {
    EXPECT_EQ(keys(t), (V{"item", "metric", "ok", "target", "value"}));
    EXPECT_TRUE(t["value"].is_null()) << t.dump();
    EXPECT_TRUE(t["ok"].is_null()) << t.dump();
    targeted.insert(t["item"].get<std::string>() + "/" + t["metric"].get<std::string>());
  }
  EXPECT_EQ(targeted, (std::set<std::string>{"field_calibration/position_rms_mm_corrected_gauge_free",
                                              "field_calibration/orientation_rms_deg_corrected_gauge_free",
                                              "world_alignment/translation_error_mm",
                                              "world_alignment/rotation_error_deg",
                                              "takes/fraction_within_5mm_3deg", "takes/worst_offset_error_mm",
                                              // the sample s01 re-attaches its bottle's sensor before t03
                                              "take t03 bottle/reattached_sensor_found"}));
  EXPECT_EQ(keys(js["world_alignment"]), (V{"rotation_error_deg", "translation_error_mm"}));
  EXPECT_EQ(keys(js["objects"]), (V{"bottle", "cup"}));
  EXPECT_EQ(keys(js["objects"]["cup"]), (V{"cloud_completeness", "cloud_median_mm", "cloud_p95_mm",
                                           "mesh_chamfer_mm", "mesh_hausdorff_mm", "watertight"}));
  EXPECT_EQ(keys(js["takes"]), (V{"t01", "t02", "t03"}));
  EXPECT_EQ(keys(js["takes"]["t01"]),
            (V{"fast_fingertip_rms_mm", "fingertip_rms_mm", "gt_jitter_mm", "jitter_mm", "jitter_ratio",
               "joint_angle_rms_deg", "joint_position_rms_mm", "max_penetration_mm", "object_rotation_error_deg",
               "object_translation_error_mm", "offset_error_mm"}));
  for (const auto* group : {&js["field_calibration"], &js["world_alignment"], &js["objects"]["cup"],
                            &js["objects"]["bottle"], &js["takes"]["t02"]})
    for (auto it = group->begin(); it != group->end(); ++it) EXPECT_TRUE(it->is_null()) << it.key();
  const std::string table = FormatTable({*s});
  EXPECT_NE(table.find("missing"), std::string::npos);
  EXPECT_EQ(table.find(" 0.000"), std::string::npos) << table;
  EXPECT_NE(table.find("target"), std::string::npos) << table;
  EXPECT_EQ(table.find(" MISS\n"), std::string::npos) << table;  // nothing measured, nothing missed
  EXPECT_NE(table.find("0 MISS of 0 figures with a target"), std::string::npos) << table;
  fs::remove_all(out);
}

// The frame gauge: a corrected field that is exact up to a rigid transform (the surveyed transmitter frame
// off the true one) has ~0 gauge-free error, and the fit reports that transform.
TEST(FitGaugeAndMeasure, RecoversARigidOffsetAndMeasuresTheRest) {
  const Rigid3 gauge(Quat(Eigen::AngleAxisd(0.5 * M_PI / 180, Vec3(0.3, -0.2, 0.9).normalized())), Vec3(0.002, -0.001, 0.0015));
  std::vector<Rigid3> truth, estimate;
  for (double x : {0.1, 0.4, 0.7})
    for (double y : {-0.3, 0.0, 0.3})
      for (double z : {-0.2, 0.1}) {
        truth.push_back(Rigid3(Quat::Identity(), Vec3(x, y, z)));
        estimate.push_back(gauge.Inverse() * truth.back());
      }
  auto g = FitGaugeAndMeasure(estimate, truth);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_LT(g->position_rms_m, 1e-12);
  EXPECT_LT(g->orientation_rms_deg, 1e-6);
  EXPECT_LT((g->gauge.translation - gauge.translation).norm(), 1e-12);
  EXPECT_LT(RotationErrorDeg(g->gauge.rotation, gauge.rotation), 1e-6);
  // A non-rigid error stays: one point 3 mm off along z.
  estimate[0].translation.z() += 0.003;
  auto g2 = FitGaugeAndMeasure(estimate, truth);
  ASSERT_TRUE(g2.ok());
  EXPECT_GT(g2->position_rms_m, 0.0003);
  EXPECT_FALSE(FitGaugeAndMeasure({Rigid3(), Rigid3()}, {Rigid3(), Rigid3()}).ok());
}

TEST(MeasureCorrection, GaugeFreeRawRemovesARigidDistortion) {
  // Raw = true moved by a constant 5 mm: 5 mm raw, 0 gauge-free (a rigid offset is a gauge, not a field error).
  FieldCorrectionOptions o;
  o.model = "linear";
  auto corr = FieldCorrection::Fit(LatticePoints(Vec3::Zero()), o);
  ASSERT_TRUE(corr.ok()) << corr.status().ToString();
  std::vector<FieldTruthSample> s;
  for (double x : {0.25, 0.35, 0.5})
    for (double y : {-0.1, 0.05})
      for (double z : {-0.3, -0.15}) {
        FieldTruthSample t;
        t.true_pose = Rigid3(Quat::Identity(), Vec3(x, y, z));
        t.distorted_pose = Rigid3(Quat::Identity(), t.true_pose.translation + Vec3(0.003, 0.004, 0.0));
        s.push_back(t);
      }
  auto e = MeasureCorrection(*corr, s);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  ASSERT_TRUE(e->raw_gauge_free.has_value());
  EXPECT_NEAR(e->position_rms_m_raw, 0.005, 1e-9);
  EXPECT_LT(e->raw_gauge_free->position_rms_m, 1e-9);
  EXPECT_NEAR(e->raw_gauge_free->gauge.translation.norm(), 0.005, 1e-9);
}

// Targets: ok / MISS per figure, in the table and the JSON; the re-attached check.
TEST(Checks, TargetsMarkMisses) {
  SessionEval s;
  s.id = "s09";
  auto& f = s.field_calibration;
  f.position_rms_mm_raw_gauge_free = 10.0;
  f.position_rms_mm_corrected_gauge_free = 2.5;  // <= 2 fails (and <= 10/5 = 2)
  f.orientation_rms_deg_raw_gauge_free = 1.0;
  f.orientation_rms_deg_corrected_gauge_free = 0.5;
  s.world_alignment.translation_error_mm = 1.0;
  s.world_alignment.rotation_error_deg = 0.4;  // > 0.3
  TakeObjectPoseEval good, bad;
  good.translation_error_mm = 1.0, good.rotation_error_deg = 1.0, good.offset_error_mm = 1.0, good.method = "icp";
  bad.translation_error_mm = 6.0, bad.rotation_error_deg = 1.0, bad.offset_error_mm = 3.5, bad.method = "icp";
  s.takes["t01"] = TakeEval{};
  s.take_object_poses["t01"]["a"] = good;
  s.take_object_poses["t01"]["b"] = bad;
  s.takes_summary.pairs = 2, s.takes_summary.pairs_within = 1, s.takes_summary.fraction_within = 0.5;
  s.takes_summary.worst_offset_error_mm = 3.5, s.takes_summary.worst_offset_at = "t01 b";
  ReattachEval r;
  r.take = "t01", r.object = "a", r.previous_take = "t00", r.found = true;
  r.distance_to_new_mm = 1.0, r.distance_to_previous_mm = 20.0;
  s.takes_summary.reattached.push_back(r);
  std::map<std::string, std::optional<bool>> ok;
  for (const auto& c : Checks(s)) ok[c.item + "/" + c.metric] = c.ok;
  EXPECT_EQ(ok["field_calibration/position_rms_mm_corrected_gauge_free"], false);
  EXPECT_EQ(ok["field_calibration/orientation_rms_deg_corrected_gauge_free"], true);
  EXPECT_EQ(ok["world_alignment/translation_error_mm"], true);
  EXPECT_EQ(ok["world_alignment/rotation_error_deg"], false);
  EXPECT_EQ(ok["take t01 a/translation_error_mm"], true);
  EXPECT_EQ(ok["take t01 b/translation_error_mm"], false);
  EXPECT_EQ(ok["take t01 b/offset_error_mm"], false);
  EXPECT_EQ(ok["takes/fraction_within_5mm_3deg"], false);
  EXPECT_EQ(ok["takes/worst_offset_error_mm"], false);
  EXPECT_EQ(ok["take t01 a/reattached_sensor_found"], true);
  const std::string table = FormatTable({s});
  EXPECT_NE(table.find("<= 2.000 (min(2, raw_gauge_free/5))"), std::string::npos) << table;
  EXPECT_NE(table.find("MISS"), std::string::npos) << table;
  EXPECT_NE(table.find("reattached_sensor_found"), std::string::npos) << table;
  EXPECT_NE(table.find("6 MISS of 13 figures with a target"), std::string::npos) << table;
  auto j = nlohmann::json::parse(ToJson({s}));
  int misses = 0;
  for (const auto& t : j["sessions"]["s09"]["targets"]) misses += t["ok"] == false;
  EXPECT_EQ(misses, 6);
  EXPECT_EQ(j["sessions"]["s09"]["takes_summary"]["reattached"][0]["found"], true);
}

// gt "reattached" on a take: found when the take's estimated marker is the new one, not the previous take's.
TEST(EvaluateSession, ReattachedSensorFoundOrNot) {
  ASSERT_TRUE(fs::exists(kGt / "scene.json")) << "sample session gt missing at " << kGt;
  fs::path root = TempDir("reattach");
  const fs::path gt = root / "s01" / "gt";
  fs::create_directories(gt.parent_path());
  fs::copy(kGt, gt, fs::copy_options::recursive);
  // The sample's own re-attachment (its bottle, before t03) is taken out: this test plants its own.
  for (const char* t : {"t01", "t02", "t03"}) {
    const fs::path p = gt / "recordings" / t / "info.json";
    auto j = nlohmann::json::parse(*ReadFile(p));
    j.erase("reattached_objects");
    std::ofstream(p) << j.dump(2);
  }
  const fs::path info_path = gt / "recordings" / "t03" / "info.json";
  auto info = nlohmann::json::parse(*ReadFile(info_path));
  auto prev = nlohmann::json::parse(*ReadFile(gt / "recordings" / "t02" / "info.json"));
  info["reattached"] = nlohmann::json::array({"cup"});  // previous pose: t02's
  std::ofstream(info_path) << info.dump(2);
  auto pose = [](const nlohmann::json& j) {
    auto p = j["position_m"];
    auto q = j["quaternion_wxyz"];
    return Rigid3(Quat(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()),
                  Vec3(p[0].get<double>(), p[1].get<double>(), p[2].get<double>()));
  };
  auto scan = GtScanWorldFromObject(gt, "cup");
  ASSERT_TRUE(scan.ok());
  auto write_poses = [&](const Rigid3& object_from_marker) {
    const Rigid3 template_from_marker = *scan * object_from_marker;
    auto pj = [](const Rigid3& r) {
      return nlohmann::json{{"quaternion_wxyz", {r.rotation.w(), r.rotation.x(), r.rotation.y(), r.rotation.z()}},
                            {"translation_m", {r.translation.x(), r.translation.y(), r.translation.z()}}};
    };
    nlohmann::json poses = {{"objects", {{"cup", {{"kinect_frames", {0}}, {"world_from_object", pj(Rigid3())},
                                                   {"object_from_marker", pj(template_from_marker)},
                                                   {"method", "test"}}}}}};
    const fs::path d = root / "out" / "database" / "s01" / "takes" / "t03" / "template_alignment";
    fs::create_directories(d);
    std::ofstream(d / "poses.json") << poses.dump();
  };
  // Nothing ran: listed, not measured.
  fs::create_directories(root / "out" / "database" / "s01");
  auto none = EvaluateSession(root / "out", gt, "s01");
  ASSERT_TRUE(none.ok()) << none.status().ToString();
  ASSERT_EQ(none->takes_summary.reattached.size(), 1u);
  EXPECT_EQ(none->takes_summary.reattached[0].previous_take, "t02");
  EXPECT_FALSE(none->takes_summary.reattached[0].found.has_value());

  write_poses(pose(info["object_from_marker"]["cup"]));  // the new mounting
  auto found = EvaluateSession(root / "out", gt, "s01");
  ASSERT_TRUE(found.ok()) << found.status().ToString();
  ASSERT_EQ(found->takes_summary.reattached.size(), 1u);
  EXPECT_EQ(found->takes_summary.reattached[0].found, std::optional<bool>(true));
  EXPECT_LT(*found->takes_summary.reattached[0].distance_to_new_mm, 1e-6);
  EXPECT_NE(FormatTable({*found}).find("reattached_sensor_found"), std::string::npos);

  write_poses(pose(prev["object_from_marker"]["cup"]));  // still the previous take's mounting
  auto missed = EvaluateSession(root / "out", gt, "s01");
  ASSERT_TRUE(missed.ok()) << missed.status().ToString();
  EXPECT_EQ(missed->takes_summary.reattached[0].found, std::optional<bool>(false));

  // The gt may give the previous mounting itself.
  Rigid3 far = pose(info["object_from_marker"]["cup"]);
  far.translation += Vec3(0.02, 0, 0);
  info["reattached"] = {{"cup", {{"previous_object_from_marker",
                                  {{"position_m", {far.translation.x(), far.translation.y(), far.translation.z()}},
                                   {"quaternion_wxyz", {far.rotation.w(), far.rotation.x(), far.rotation.y(),
                                                        far.rotation.z()}}}}}}};
  std::ofstream(info_path) << info.dump(2);
  auto own = EvaluateSession(root / "out", gt, "s01");
  ASSERT_TRUE(own.ok()) << own.status().ToString();
  EXPECT_EQ(own->takes_summary.reattached[0].found, std::optional<bool>(true));  // t02's pose is nearer t03's
  EXPECT_NEAR(*own->takes_summary.reattached[0].distance_to_previous_mm,
              (pose(prev["object_from_marker"]["cup"]).translation - far.translation).norm() * 1e3, 1e-6);

  // tools/synth's cumulative reattached_objects (every take at or after the re-attachment lists the object):
  // the re-attachment is at the first take that lists it, compared with the take before.
  info.erase("reattached");
  info["reattached_objects"] = nlohmann::json::array({"cup"});
  std::ofstream(info_path) << info.dump(2);
  prev["reattached_objects"] = nlohmann::json::array({"cup"});
  std::ofstream(gt / "recordings" / "t02" / "info.json") << prev.dump(2);
  auto cumulative = EvaluateSession(root / "out", gt, "s01");
  ASSERT_TRUE(cumulative.ok()) << cumulative.status().ToString();
  ASSERT_EQ(cumulative->takes_summary.reattached.size(), 1u);
  EXPECT_EQ(cumulative->takes_summary.reattached[0].take, "t02");
  EXPECT_EQ(cumulative->takes_summary.reattached[0].previous_take, "t01");
  EXPECT_FALSE(cumulative->takes_summary.reattached[0].found.has_value());  // no t02 poses.json
  fs::remove_all(root);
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

namespace closecap::evalreport {
namespace {

// camera_intrinsics against the simulated Kinect's truth (sample s03: a Kinect off its nominal intrinsics):
// an intrinsics.yaml planted with the truth and a focal length 1 % off measures exactly that; the nominal
// file's errors are the drawn ones.
TEST(EvaluateSession, CameraIntrinsicsAgainstTheTrueKinect) {
  const fs::path gt = fs::path(CLOSECAP_SOURCE_DIR) / "sample_sessions" / "s03" / "gt";
  ASSERT_TRUE(fs::exists(gt / "scene.json")) << "sample session s03 missing at " << gt;
  const auto k = nlohmann::json::parse(*ReadFile(gt / "scene.json"))["kinect"];
  ASSERT_TRUE(k.contains("nominal")) << "s03's Kinect should be off its nominal intrinsics";
  fs::path out = TempDir("intrinsics");
  const fs::path d = out / "database" / "s03" / "camera_intrinsics";
  fs::create_directories(d);
  std::ofstream(d / "intrinsics.yaml") << "fx: " << k["fx"].get<double>() * 1.01 << "\nfy: " << k["fy"].get<double>()
                                       << "\ncx: " << k["cx"].get<double>() << "\ncy: " << k["cy"].get<double>()
                                       << "\nwidth: 640\nheight: 480\ndistortion: [" << k["distortion"][0].get<double>()
                                       << ", 0, 0, 0, 0]\ndepth_scale: " << k["depth_scale"].get<double>()
                                       << "\ndepth_registration_px: [" << k["registration_px"][0].get<double>() << ", "
                                       << k["registration_px"][1].get<double>() << "]\n";
  auto s = EvaluateSession(out, gt, "s03");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  const auto& c = s->camera_intrinsics;
  ASSERT_TRUE(c.focal_error_percent.has_value());
  EXPECT_NEAR(*c.focal_error_percent, 1.0, 1e-3);
  EXPECT_NEAR(*c.principal_point_error_px, 0.0, 1e-3);
  EXPECT_NEAR(*c.k1_error, 0.0, 1e-5);
  EXPECT_NEAR(*c.depth_scale_error_percent, 0.0, 1e-3);
  EXPECT_NEAR(*c.registration_error_px, 0.0, 1e-3);
  const double nominal_focal = 100.0 * std::max(std::abs(k["nominal"]["fx"].get<double>() / k["fx"].get<double>() - 1),
                                                std::abs(k["nominal"]["fy"].get<double>() / k["fy"].get<double>() - 1));
  EXPECT_NEAR(*c.focal_error_percent_nominal, nominal_focal, 1e-9);
  EXPECT_NEAR(*c.k1_error_nominal, std::abs(k["distortion"][0].get<double>()), 1e-12);
  EXPECT_GT(*c.depth_scale_error_percent_nominal, 0.49);  // the scene draws 0.5-1 %
  EXPECT_NE(FormatTable({*s}).find("depth_scale_error_percent_nominal"), std::string::npos);
  fs::remove_all(out);
}

}  // namespace
}  // namespace closecap::evalreport
