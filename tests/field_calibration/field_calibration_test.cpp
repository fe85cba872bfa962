// Field calibration against a synthetic distortion field with known truth.
#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "stages/field_calibration/field_calibration.h"
#include "tests/field_calibration/synthetic_field.h"

namespace closecap::field_calibration {
namespace {

using testing::Grid;
using testing::Noise;
using testing::RotVec;
using testing::SyntheticField;

constexpr double kDeg = M_PI / 180.0;

struct Eval {
  double raw_pos = 0, raw_rot = 0, pos = 0, rot = 0;
  int n = 0;
};

// Held-out random test points inside the calibrated volume (never at
// calibration points), with raw position error in [lo_mm, hi_mm].
struct TestPoint {
  Rigid3 truth, measured;
};
std::vector<TestPoint> HeldOutPoints(const SyntheticField& field, const Grid& grid, int count, double lo_mm,
                                     double hi_mm, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<TestPoint> out;
  const Vec3 lo = grid.Lo(), hi = grid.Hi();
  while (static_cast<int>(out.size()) < count) {
    const Vec3 p = lo + (hi - lo).cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
    const Quat qr = Quat(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized();
    TestPoint t{Rigid3(qr, p), Rigid3()};
    t.measured = field.Distort(t.truth);
    const double e = (t.measured.translation - p).norm() * 1e3;
    if (e >= lo_mm && e <= hi_mm) out.push_back(t);
  }
  return out;
}

Eval Evaluate(const FieldCorrection& fc, const std::vector<TestPoint>& pts) {
  Eval e;
  for (const auto& t : pts) {
    const CorrectedPose c = fc.Apply(t.measured);
    e.raw_pos += (t.measured.translation - t.truth.translation).squaredNorm();
    e.raw_rot += std::pow(RotationErrorDeg(t.measured.rotation, t.truth.rotation) * kDeg, 2);
    e.pos += (c.pose.translation - t.truth.translation).squaredNorm();
    e.rot += std::pow(RotationErrorDeg(c.pose.rotation, t.truth.rotation) * kDeg, 2);
    ++e.n;
  }
  e.raw_pos = std::sqrt(e.raw_pos / e.n);
  e.raw_rot = std::sqrt(e.raw_rot / e.n);
  e.pos = std::sqrt(e.pos / e.n);
  e.rot = std::sqrt(e.rot / e.n);
  return e;
}

class SyntheticFieldTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    pts_ = new std::vector<CalibrationPoint>(
        testing::SimulateCalibration(field_, grid_, Noise{}, /*seed=*/20121114, &rejected_, &glitches_));
  }
  static void TearDownTestSuite() { delete pts_; }
  static Result<FieldCorrection> FitModel(const std::string& model, FitReport* report = nullptr) {
    FieldCorrectionOptions o;
    o.model = model;
    return FieldCorrection::Fit(*pts_, o, report);
  }
  static inline SyntheticField field_;
  static inline Grid grid_;
  static inline std::vector<CalibrationPoint>* pts_ = nullptr;
  static inline int rejected_ = 0, glitches_ = 0;
};

TEST_F(SyntheticFieldTest, AveragingRejectedTheInjectedGlitches) {
  ASSERT_EQ(pts_->size(), 125u);
  // Glitches are 3 cm / 11 deg jumps: nearly all must go; clean samples beyond
  // 4 robust sigmas on 6 axes are rare (~0.04 %).
  EXPECT_GE(rejected_, 0.9 * glitches_);
  EXPECT_LE(rejected_, glitches_ + 0.005 * 125 * 240);
  std::printf("averaging: %d glitches injected, %d samples rejected\n", glitches_, rejected_);
}

TEST_F(SyntheticFieldTest, BestModelBeatsRawAndLinearBaseline) {
  FitReport report;
  auto best = FitModel("auto", &report);
  ASSERT_TRUE(best.ok()) << best.status().ToString();
  auto linear = FitModel("linear");
  ASSERT_TRUE(linear.ok()) << linear.status().ToString();

  const auto pts = HeldOutPoints(field_, grid_, 2000, 10.0, 40.0, 7);
  const Eval eb = Evaluate(*best, pts), el = Evaluate(*linear, pts);
  std::printf("held-out points with raw error 10-40 mm (n=%d):\n", eb.n);
  std::printf("  raw      %7.3f mm  %6.3f deg\n", eb.raw_pos * 1e3, eb.raw_rot / kDeg);
  std::printf("  linear   %7.3f mm  %6.3f deg\n", el.pos * 1e3, el.rot / kDeg);
  std::printf("  %-8s %7.3f mm  %6.3f deg  (%s)\n", best->model_name().c_str(), eb.pos * 1e3, eb.rot / kDeg,
              report.Chosen()->parameters.c_str());
  std::printf("  best/linear: position %.2f, orientation %.2f\n", eb.pos / el.pos, eb.rot / el.rot);
  for (const auto& m : report.models)
    std::printf("  LOPO %-7s %7.3f mm %6.3f deg score %.2f\n", m.name.c_str(), m.lopo_position_rms_m * 1e3,
                m.lopo_orientation_rms_rad / kDeg, m.score);

  EXPECT_NE(best->model_name(), "linear");
  // The brief: position RMS reduced >= 5x and to <= 2 mm, orientation >= 3x.
  EXPECT_LE(eb.pos, eb.raw_pos / 5.0);
  EXPECT_LE(eb.pos, 2e-3);
  EXPECT_LE(eb.rot, eb.raw_rot / 3.0);
  // Better than the paper's linear baseline by a clear margin: at least 25 %
  // lower position RMS and 10 % lower orientation RMS (the worst over 4 noise
  // draws is 0.62 / 0.76, see MarginHoldsAcrossNoiseSeeds).
  EXPECT_LE(eb.pos, 0.75 * el.pos);
  EXPECT_LE(eb.rot, 0.90 * el.rot);
  // The baseline itself must help (else the comparison is meaningless).
  EXPECT_LE(el.pos, eb.raw_pos / 3.0);
}

// The margin over the baseline is not an accident of one noise draw. With a
// coarser pole survey (0.5 mm / 0.1 deg per axis) the survey error sets a
// floor of ~0.7-0.9 mm for every model: the brief's absolute targets still
// hold, but the margin over the baseline shrinks (printed, not asserted beyond
// "not worse").
TEST_F(SyntheticFieldTest, MarginHoldsAcrossNoiseSeeds) {
  const auto pts = HeldOutPoints(field_, grid_, 1000, 10.0, 40.0, 13);
  for (double survey_mm : {0.2, 0.5}) {
    Noise noise;
    noise.placement_sigma_m = survey_mm * 1e-3;
    noise.placement_rot_sigma_rad = (survey_mm == 0.2 ? 0.05 : 0.1) * kDeg;
    for (uint64_t seed : {1u, 2u, 3u}) {
      int rejected = 0, glitches = 0;
      const auto cal = testing::SimulateCalibration(field_, grid_, noise, seed, &rejected, &glitches);
      ASSERT_EQ(cal.size(), 125u);
      FieldCorrectionOptions o;
      auto best = FieldCorrection::Fit(cal, o);
      o.model = "linear";
      auto linear = FieldCorrection::Fit(cal, o);
      ASSERT_TRUE(best.ok() && linear.ok());
      const Eval eb = Evaluate(*best, pts), el = Evaluate(*linear, pts);
      std::printf("survey %.1f mm, seed %d: raw %.3f mm %.3f deg, linear %.3f mm %.3f deg, %s %.3f mm %.3f deg "
                  "(best/linear %.2f / %.2f)\n",
                  survey_mm, static_cast<int>(seed), eb.raw_pos * 1e3, eb.raw_rot / kDeg, el.pos * 1e3,
                  el.rot / kDeg, best->model_name().c_str(), eb.pos * 1e3, eb.rot / kDeg, eb.pos / el.pos,
                  eb.rot / el.rot);
      EXPECT_LE(eb.pos, eb.raw_pos / 5.0);
      EXPECT_LE(eb.pos, 2e-3);
      EXPECT_LE(eb.rot, eb.raw_rot / 3.0);
      if (survey_mm == 0.2) {
        EXPECT_LE(eb.pos, 0.75 * el.pos);
        EXPECT_LE(eb.rot, 0.90 * el.rot);
      } else {
        EXPECT_LE(eb.pos, 1.0 * el.pos);
        EXPECT_LE(eb.rot, 1.0 * el.rot);
      }
    }
  }
}

TEST_F(SyntheticFieldTest, WholeVolumeAndEveryModelImprove) {
  const auto pts = HeldOutPoints(field_, grid_, 2000, 0.0, 1e9, 11);
  for (const char* model : {"linear", "rbf", "poly"}) {
    auto fc = FitModel(model);
    ASSERT_TRUE(fc.ok()) << model << ": " << fc.status().ToString();
    const Eval e = Evaluate(*fc, pts);
    std::printf("whole volume %-6s raw %.3f mm %.3f deg -> %.3f mm %.3f deg\n", model, e.raw_pos * 1e3,
                e.raw_rot / kDeg, e.pos * 1e3, e.rot / kDeg);
    EXPECT_LE(e.pos, e.raw_pos / 3.0) << model;
    EXPECT_LE(e.rot, e.raw_rot / 2.0) << model;
  }
}

TEST_F(SyntheticFieldTest, ReportsEveryModelAndAutoPicksLowestScore) {
  FitReport report;
  auto fc = FitModel("auto", &report);
  ASSERT_TRUE(fc.ok());
  ASSERT_GE(report.models.size(), 3u);
  EXPECT_EQ(report.models[0].name, "linear");
  EXPECT_EQ(report.models[1].name, "rbf");
  EXPECT_EQ(report.models[2].name, "poly");
  // auto takes position and orientation from the best family for each.
  double best_pos = 1e300, best_rot = 1e300;
  for (int i = 0; i < 3; ++i) {
    best_pos = std::min(best_pos, report.models[i].lopo_position_rms_m);
    best_rot = std::min(best_rot, report.models[i].lopo_orientation_rms_rad);
  }
  EXPECT_EQ(report.Chosen()->lopo_position_rms_m, best_pos);
  EXPECT_EQ(report.Chosen()->lopo_orientation_rms_rad, best_rot);
  EXPECT_EQ(report.num_points, 125);
  EXPECT_EQ(report.num_positions, 25);
  double best = 1e300;
  std::string best_name;
  for (const auto& m : report.models) {
    ASSERT_TRUE(m.ok) << m.name << ": " << m.failure;
    EXPECT_GT(m.lopo_position_rms_m, 0.0);
    if (m.score < best) best = m.score, best_name = m.name;
  }
  EXPECT_EQ(report.chosen, best_name);
  EXPECT_EQ(fc->model_name(), best_name);
  // LOPO residuals of the chosen model reproduce its reported RMS.
  double s = 0;
  for (const Vec3& r : report.lopo_position_residual_m) s += r.squaredNorm();
  EXPECT_NEAR(std::sqrt(s / 125), report.Chosen()->lopo_position_rms_m, 1e-12);
  // Raw RMS of the calibration points is in the realistic range.
  EXPECT_GT(report.raw_position_rms_m, 8e-3);
  EXPECT_LT(report.raw_position_rms_m, 30e-3);
}

TEST_F(SyntheticFieldTest, ExtrapolationIsFlaggedAndBounded) {
  for (const char* model : {"linear", "rbf", "poly"}) {
    auto fc = FitModel(model);
    ASSERT_TRUE(fc.ok());
    // Well inside: not flagged.
    const Rigid3 inside = field_.Distort(Rigid3(Quat::Identity(), Vec3(1.0, 0.0, 0.0)));
    EXPECT_FALSE(fc->Apply(inside).extrapolated) << model;
    // Outside (beyond the grid in x, above the top sensor): flagged.
    for (const Vec3& p : {Vec3(1.8, 0.0, 0.0), Vec3(1.0, 0.0, 0.45), Vec3(0.2, -0.7, 0.0)}) {
      const Rigid3 m = field_.Distort(Rigid3(Quat::Identity(), p));
      const CorrectedPose c = fc->Apply(m);
      EXPECT_TRUE(c.extrapolated) << model << " at " << p.transpose();
      // Bounded: the correction stays within the largest calibration error.
      EXPECT_LT((c.pose.translation - m.translation).norm(), 0.06) << model;
    }
    // Far outside, the correction is the one at the grown box boundary: moving
    // further out along the same line changes nothing.
    const Rigid3 a(Quat::Identity(), Vec3(3.0, 0.1, 0.05)), b(Quat::Identity(), Vec3(4.0, 0.1, 0.05));
    const Vec3 da = fc->Apply(a).pose.translation - a.translation;
    const Vec3 db = fc->Apply(b).pose.translation - b.translation;
    EXPECT_LT((da - db).norm(), 1e-12) << model;
  }
}

TEST_F(SyntheticFieldTest, ContinuousAcrossTheCalibratedBoundary) {
  auto fc = FitModel("rbf");
  ASSERT_TRUE(fc.ok());
  // Walk out along +x through the box face and the margin: the correction
  // changes by less than 0.2 mm per mm of travel everywhere (no jumps).
  Vec3 prev = Vec3::Zero();
  bool flagged = false;
  for (int i = 0; i <= 400; ++i) {
    const Rigid3 m(Quat::Identity(), Vec3(1.40 + i * 0.001, 0.1, 0.05));
    const CorrectedPose c = fc->Apply(m);
    const Vec3 d = c.pose.translation - m.translation;
    if (i > 0) EXPECT_LT((d - prev).norm(), 0.2e-3) << "at x = " << m.translation.x();
    prev = d;
    flagged = flagged || c.extrapolated;
  }
  EXPECT_TRUE(flagged);
}

TEST_F(SyntheticFieldTest, SerialisationRoundTripIsBitIdentical) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.2, 1.0);
  for (const char* model : {"linear", "rbf", "poly", "auto"}) {
    FitReport report;
    auto fc = FitModel(model, &report);
    ASSERT_TRUE(fc.ok());
    const std::string json = fc->ToJson();
    auto back = FieldCorrection::FromJson(json, "mem.json");
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    EXPECT_EQ(back->model_name(), fc->model_name());
    if (std::string(model) != "auto") EXPECT_EQ(back->model_name(), model);
    EXPECT_EQ(back->ToJson(), json);
    for (int i = 0; i < 2000; ++i) {
      const Rigid3 m(Quat(u(rng), u(rng), u(rng), u(rng)).normalized(),
                     Vec3(0.3 + 1.6 * (u(rng) + 0.2) / 1.2, u(rng) - 0.4, u(rng) - 0.4));
      const CorrectedPose a = fc->Apply(m), b = back->Apply(m);
      ASSERT_EQ(std::memcmp(a.pose.translation.data(), b.pose.translation.data(), 3 * sizeof(double)), 0);
      ASSERT_EQ(std::memcmp(a.pose.rotation.coeffs().data(), b.pose.rotation.coeffs().data(), 4 * sizeof(double)),
                0);
      ASSERT_EQ(a.extrapolated, b.extrapolated);
    }
    // The report is embedded on request and does not change the model.
    const std::string with_report = fc->ToJson(&report);
    EXPECT_NE(with_report.find("\"report\""), std::string::npos);
    auto back2 = FieldCorrection::FromJson(with_report, "mem.json");
    ASSERT_TRUE(back2.ok());
    EXPECT_EQ(back2->ToJson(), json);
  }
}

TEST_F(SyntheticFieldTest, CompositeTakesPositionAndOrientationFromItsParts) {
  auto rbf = FitModel("rbf");
  auto poly = FitModel("poly");
  ASSERT_TRUE(rbf.ok() && poly.ok());
  // Assemble the document auto writes when position and orientation favour
  // different families (the volume is the same: same calibration points).
  const std::string a = rbf->ToJson(), b = poly->ToJson();
  auto params_of = [](const std::string& doc) {
    const size_t p = doc.find("\"params\":");
    const size_t v = doc.find("\"version\":");
    return doc.substr(p + 9, doc.rfind(',', v) - (p + 9));
  };
  const size_t vol = a.find("\"volume\":");
  const std::string doc = "{\"format\": \"closecap.field_correction\", \"version\": 1, \"model\": \"composite\", "
                          "\"params\": {\"position\": {\"model\": \"rbf\", \"params\": " + params_of(a) +
                          "}, \"orientation\": {\"model\": \"poly\", \"params\": " + params_of(b) + "}}, " +
                          a.substr(vol, a.rfind('}') - vol) + "}";
  auto comp = FieldCorrection::FromJson(doc, "composite.json");
  ASSERT_TRUE(comp.ok()) << comp.status().ToString() << "\n" << doc.substr(0, 300);
  EXPECT_EQ(comp->model_name(), "rbf+poly");
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    const Rigid3 m(Quat(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized(),
                   grid_.Lo() + (grid_.Hi() - grid_.Lo()).cwiseProduct(Vec3(u(rng), u(rng), u(rng))));
    const CorrectedPose c = comp->Apply(m), p = rbf->Apply(m), o = poly->Apply(m);
    EXPECT_EQ(c.pose.translation, p.pose.translation);
    EXPECT_EQ(c.pose.rotation.coeffs(), o.pose.rotation.coeffs());
  }
  auto again = FieldCorrection::FromJson(comp->ToJson(), "composite.json");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->ToJson(), comp->ToJson());
}

TEST_F(SyntheticFieldTest, JsonBytesAreDeterministic) {
  FitReport r1, r2;
  auto a = FitModel("auto", &r1);
  auto b = FitModel("auto", &r2);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->ToJson(&r1), b->ToJson(&r2));
  // Same for the QA plot.
  EXPECT_EQ(RenderQaSvg(*pts_, r1), RenderQaSvg(*pts_, r2));
}

TEST_F(SyntheticFieldTest, QaSvgHasVectorsScaleBarAndRms) {
  FitReport report;
  auto fc = FitModel("auto", &report);
  ASSERT_TRUE(fc.ok());
  const std::string svg = RenderQaSvg(*pts_, report);
  EXPECT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  char raw[32];
  std::snprintf(raw, sizeof raw, "raw RMS %.2f mm", report.raw_position_rms_m * 1e3);
  EXPECT_NE(svg.find(raw), std::string::npos) << svg.substr(0, 600);
  EXPECT_NE(svg.find("error scale "), std::string::npos);
  EXPECT_NE(svg.find("pole sensor 4"), std::string::npos);
  // One red arrow per calibration point (all raw errors are visible) plus the
  // row's scale bar; blue residual arrows drawn at their own, larger scale.
  auto count = [&](const std::string& what) {
    size_t n = 0;
    for (size_t p = svg.find(what); p != std::string::npos; p = svg.find(what, p + 1)) ++n;
    return n;
  };
  EXPECT_EQ(count("stroke=\"red\""), 125u + 1u);
  EXPECT_GE(count("stroke=\"blue\""), 100u);
  EXPECT_NE(svg.find("after correction"), std::string::npos);
}

TEST_F(SyntheticFieldTest, LinearNeedsACompleteGrid) {
  std::vector<CalibrationPoint> fewer;
  for (const auto& p : *pts_)
    if (p.position != "r2c2") fewer.push_back(p);  // a hole in the middle
  FieldCorrectionOptions o;
  FitReport report;
  auto fc = FieldCorrection::Fit(fewer, o, &report);
  ASSERT_TRUE(fc.ok()) << fc.status().ToString();
  EXPECT_FALSE(report.models[0].ok);
  EXPECT_NE(report.models[0].failure.find("complete"), std::string::npos) << report.models[0].failure;
  o.model = "linear";
  auto lin = FieldCorrection::Fit(fewer, o);
  ASSERT_FALSE(lin.ok());
  EXPECT_NE(lin.status().message().find("linear"), std::string::npos) << lin.status().message();
}

// ---------------------------------------------------------------------------

TEST(AveragePoses, RejectsOutliersAndReportsThem) {
  std::mt19937_64 rng(42);
  std::normal_distribution<double> g(0.0, 1.0);
  const Rigid3 truth(Quat(Eigen::AngleAxisd(2.0, Vec3(0.3, -1, 0.2).normalized())), Vec3(0.8, -0.2, 0.1));
  std::vector<Rigid3> s;
  const int clean = 480, bad = 40;
  for (int i = 0; i < clean + bad; ++i) {
    Rigid3 m(RotVec(Vec3(g(rng), g(rng), g(rng)) * 0.15 * kDeg) * truth.rotation,
             truth.translation + Vec3(g(rng), g(rng), g(rng)) * 0.71e-3);
    if (i % 13 == 5 && i / 13 < bad / 2) m.translation += Vec3(0.05, -0.02, 0.03);  // position glitches
    if (i % 13 == 9 && i / 13 < bad / 2) m.rotation = RotVec(Vec3(0, 0.3, 0)) * m.rotation;  // orientation glitches
    if (i % 2) m.rotation.coeffs() = -m.rotation.coeffs();  // q and -q: the same rotation, not outliers
    s.push_back(m);
  }
  auto avg = AveragePoses(s);
  ASSERT_TRUE(avg.ok()) << avg.status().ToString();
  EXPECT_EQ(avg->num_samples, clean + bad);
  EXPECT_GE(avg->num_rejected, bad);
  EXPECT_LE(avg->num_rejected, bad + 3);  // at most a few clean samples beyond 4 sigma
  // Averaging 480 samples of 0.71 mm noise: ~0.03 mm per axis.
  EXPECT_LT((avg->pose.translation - truth.translation).norm(), 0.15e-3);
  EXPECT_LT(RotationErrorDeg(avg->pose.rotation, truth.rotation), 0.03);
  EXPECT_NEAR(avg->position_spread_m, 0.71e-3 * std::sqrt(3.0), 0.2e-3);
  // Without rejection the glitches would bias the mean by ~1.7 mm.
  Vec3 mean = Vec3::Zero();
  for (const auto& m : s) mean += m.translation;
  mean /= s.size();
  EXPECT_GT((mean - truth.translation).norm(), 1e-3);
}

TEST(AveragePoses, FailsOnMostlyOutliersAndTooFewSamples) {
  std::vector<Rigid3> s;
  for (int i = 0; i < 10; ++i) s.emplace_back(Quat::Identity(), Vec3(0, 0, 0.001 * (i % 2)));
  for (int i = 0; i < 30; ++i) s.emplace_back(Quat::Identity(), Vec3(1.0 + 0.2 * i, 0, 0));
  // The median lies among the spread-out "outliers": rejection would keep too few.
  AveragingOptions o;
  o.min_inlier_fraction = 0.9;
  auto r = AveragePoses(s, o);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("outliers"), std::string::npos) << r.status().message();
  auto few = AveragePoses({Rigid3()});
  EXPECT_FALSE(few.ok());
  EXPECT_NE(few.status().message().find("need at least"), std::string::npos);
}

TEST(FieldCorrectionOptions, CheckNamesTheViolatedConstraint) {
  FieldCorrectionOptions o;
  EXPECT_TRUE(o.Check().ok());
  o.model = "spline";
  EXPECT_NE(o.Check().message().find("spline"), std::string::npos);
  o = {};
  o.extrapolation_margin_m = -1;
  EXPECT_NE(o.Check().message().find("extrapolation_margin_m"), std::string::npos);
  o = {};
  o.rbf_smoothing.clear();
  EXPECT_FALSE(o.Check().ok());
  o = {};
  o.poly_degrees = {9};
  EXPECT_FALSE(o.Check().ok());
  AveragingOptions a;
  EXPECT_TRUE(a.Check().ok());
  a.trim_fraction = 0.5;
  EXPECT_NE(a.Check().message().find("trim_fraction"), std::string::npos);
}

TEST(FieldCorrection, FromJsonRejectsBadInput) {
  for (const char* bad : {"", "{", "[]", "{\"format\":\"other\"}",
                          "{\"format\":\"closecap.field_correction\",\"version\":2}",
                          "{\"format\":\"closecap.field_correction\",\"version\":1,\"model\":\"rbf\"}"}) {
    auto r = FieldCorrection::FromJson(bad, "corr.json");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.status().message().find("corr.json"), std::string::npos) << r.status().message();
  }
}

TEST(FieldCorrection, FitRejectsTooFewPositionsAndNonFinite) {
  std::vector<CalibrationPoint> p(2);
  p[0].position = "a";
  p[1].position = "b";
  auto r = FieldCorrection::Fit(p, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("at least 3 pole positions"), std::string::npos);
  p.push_back(p[0]);
  p[2].position = "c";
  p[2].measured_pose.translation.x() = std::nan("");
  r = FieldCorrection::Fit(p, {});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("not finite"), std::string::npos);
  // An unfitted correction passes samples through, flagged.
  FieldCorrection none;
  const Rigid3 m(Quat::Identity(), Vec3(1, 2, 3));
  EXPECT_TRUE(none.Apply(m).extrapolated);
  EXPECT_EQ(none.Apply(m).pose.translation, m.translation);
}

}  // namespace
}  // namespace closecap::field_calibration
