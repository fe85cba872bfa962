// Evaluation of a processed database against a simulated session's ground
// truth (docs/ground_truth.md): `closecap eval`.
//
// Every figure is optional: a figure whose stage output does not exist is
// "missing" (JSON null), never 0, so a report cannot pass for a stage that
// never ran.
//
// Field calibration is measured on the simulator's distortion grid
// (gt/distortion_grid.csv: exact field values at 0.15 m spacing, positions the
// pole calibration did not use), restricted to grid points whose distorted
// position lies inside the calibrated volume (FieldCorrection::Inside). The
// true orientation there is taken as the identity: the simulated error
// rotation does not depend on the sensor's orientation (reported = exp(r) *
// true), and neither does the correction model. The linear baseline is the
// library's "linear" model refitted on the same calibration points as the
// stage (the session's raw pole recordings imported and averaged with the
// stage's defaults, true poses from gt sensors_static.csv) and measured on the
// same grid points.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "pipeline/eval/metrics.h"
#include "stages/eval_command/eval_actor_calibration.h"
#include "stages/field_calibration/field_calibration.h"

namespace closecap::evalreport {

namespace fs = std::filesystem;
using Figure = std::optional<double>;

struct FieldCalibrationEval {
  Figure position_rms_mm_raw, position_rms_mm_corrected, linear_baseline_position_rms_mm;
  Figure orientation_rms_deg_raw, orientation_rms_deg_corrected;
  int num_points = 0;          // grid points measured (inside the calibrated volume)
  int num_outside = 0;         // grid points skipped (outside)
  std::string model;           // the stage's chosen model
  std::string baseline_source; // how the linear baseline was obtained
  Figure linear_lopo_position_rms_mm;  // qa.json's LOPO figure of the linear model (for the table)
  // The same correction measured along the takes (eval_actor.h, EvalFieldAlongTakes).
  Figure position_rms_mm_raw_takes, position_rms_mm_corrected_takes, orientation_rms_deg_raw_takes,
      orientation_rms_deg_corrected_takes;
  long takes_samples_inside = 0, takes_samples_outside = 0;
  // Frame gauge removed (issue 12): the corrected frame is the SURVEYED transmitter frame, off the true one
  // by the survey error (a rigid transform world_alignment absorbs from the landmarks). `gauge` is the
  // rigid fit (no scale) true <- corrected on the inside grid points; the *_gauge_free figures are the
  // errors after it. The raw poses are in the true transmitter frame; for a like-with-like ratio they get
  // their own best rigid fit true <- raw (raw_gauge) and raw *_gauge_free figures. The plain figures above
  // stay as they were (no fit).
  Figure gauge_translation_mm, gauge_rotation_deg, raw_gauge_translation_mm, raw_gauge_rotation_deg;
  Figure position_rms_mm_corrected_gauge_free, orientation_rms_deg_corrected_gauge_free;
  Figure position_rms_mm_raw_gauge_free, orientation_rms_deg_raw_gauge_free;
  std::optional<Rigid3> true_from_corrected;  // the gauge itself (for the world figure)
};

// world_from_magnetic against the truth of the frame it maps: with a field
// correction, the corrected (surveyed transmitter) frame, i.e. world_from_
// transmitter_true * true_from_corrected (the field's gauge); without one, the
// transmitter frame. World positions of the pipeline are W * corrected(p), so
// their error splits into this figure and the field's gauge-free residual.
struct WorldAlignmentEval {
  Figure translation_error_mm, rotation_error_deg;
  bool against_corrected_frame = false;
};

struct ObjectEval {
  Figure cloud_median_mm, cloud_p95_mm, cloud_completeness, mesh_chamfer_mm, mesh_hausdorff_mm;
  std::optional<bool> watertight;
};

struct TakeEval {
  Figure object_translation_error_mm, object_rotation_error_deg, offset_error_mm, fingertip_rms_mm,
      joint_position_rms_mm, joint_angle_rms_deg, max_penetration_mm, jitter_mm, gt_jitter_mm, jitter_ratio,
      fast_fingertip_rms_mm;
};

// template_alignment figures of one object in one take (see EvalTemplateAlignment).
struct TakeObjectPoseEval {
  Figure translation_error_mm, rotation_error_deg, offset_error_mm, offset_rotation_error_deg;
  std::string method, prior;
  bool confident = false;
  std::optional<Vec3> estimated_marker_in_template;  // est object_from_marker translation (template frame)
};

// A sensor the gt says was taken off and stuck back elsewhere before `take`: gt/recordings/<take>/info.json
// "reattached_objects" (tools/synth: cumulative, every take at or after the re-attachment lists the object; the
// re-attachment is at the first one) or "reattached" (ids at that take only; docs/eval.md). Found when the
// take's estimated marker position (template frame) is nearer the take's true object_from_marker than the
// previous mounting (`previous_take`: the latest earlier take holding the object, else its object scan, or
// the gt's own previous_object_from_marker).
struct ReattachEval {
  std::string take, object, previous_take;
  Figure distance_to_new_mm, distance_to_previous_mm;
  std::optional<bool> found;  // null: template_alignment did not run for this take/object
};

// Takes summary (issue 12 targets): take/object pairs of template_alignment within 5 mm / 3 deg, the worst
// marker offset error over every pair, the re-attached sensors.
struct TakesSummary {
  int pairs = 0, pairs_within = 0;
  Figure fraction_within;         // pairs_within / pairs; null without pairs
  Figure worst_offset_error_mm;   // max offset_error_mm over the pairs
  std::string worst_offset_at;    // "take object"
  std::vector<ReattachEval> reattached;
};
constexpr double kPairPositionMm = 5.0, kPairRotationDeg = 3.0, kPairFraction = 0.95, kOffsetMm = 3.0;
constexpr double kFieldPositionMm = 2.0, kFieldImprovement = 5.0, kWorldMm = 2.0, kWorldDeg = 0.3;

// camera_intrinsics/intrinsics.yaml against the simulated Kinect's truth (gt/scene.json kinect), and the
// nominal kinect/intrinsics.yaml's error for comparison (figures without targets: what matters downstream is
// the take and cloud figures).
struct CameraIntrinsicsEval {
  Figure focal_error_percent, focal_error_percent_nominal;      // worst of fx, fy
  Figure principal_point_error_px, principal_point_error_px_nominal;
  Figure k1_error, k1_error_nominal;                             // nominal: k1 = 0
  Figure depth_scale_error_percent, depth_scale_error_percent_nominal;
  Figure registration_error_px, registration_error_px_nominal;  // depth-to-colour shift
};

struct SessionEval {
  std::string id;
  FieldCalibrationEval field_calibration;
  WorldAlignmentEval world_alignment;
  CameraIntrinsicsEval camera_intrinsics;
  ActorCalibrationEval actor_calibration;
  std::map<std::string, ObjectEval> objects;
  std::map<std::string, TakeEval> takes;
  // take -> object -> template_alignment figures (the take row holds the worst object).
  std::map<std::string, std::map<std::string, TakeObjectPoseEval>> take_object_poses;
  TakesSummary takes_summary;
};

// One figure against its issue-12 target (docs/eval.md "Targets"); ok is null when the figure is missing.
struct TargetCheck {
  std::string item, metric;
  Figure value;
  std::string target;      // e.g. "<= 2", ">= 5 (raw/corrected, both gauge-free)"
  std::optional<bool> ok;
};
// The checks of one session, in table order. Eval reports; it does not gate (its exit code ignores them).
std::vector<TargetCheck> Checks(const SessionEval& s);

// Rigid fit (no scale) truth <- estimate on the positions (Umeyama/Kabsch), then the RMS position error
// and RMS orientation error (gauge.rotation * estimate.rotation vs truth.rotation) after it.
struct GaugeFreeErrors {
  Rigid3 gauge;  // truth_from_estimate
  double position_rms_m = 0, orientation_rms_deg = 0;
};
// InvalidArgument with fewer than 3 pairs or different sizes.
Result<GaugeFreeErrors> FitGaugeAndMeasure(const std::vector<Rigid3>& estimate, const std::vector<Rigid3>& truth);

// One truth sample of the distortion field: true and distorted (reported,
// before noise) transmitter_from_sensor.
struct FieldTruthSample {
  Rigid3 true_pose;
  Rigid3 distorted_pose;
};

// ---- Object meshes against the truth's outer surface ----
// The simulator builds some objects from overlapping closed parts (the bottle: body up to
// z = 0.2 m, cap from 0.196 m), so the truth mesh has faces inside the object that no scan can
// see (the body's top disc inside the cap, 16 mm from the outer surface). The truth -> mesh
// direction therefore uses only the OUTER surface: truth surface samples from which at least one
// of `rays` directions (the face normal both ways, then a Fibonacci sphere) leaves without
// hitting any truth face. Interior openings stay (a cup's inside is reachable through its
// mouth); nothing else (the floor, other objects) occludes. mesh -> truth uses the full truth.
struct OuterSurfaceOptions {
  int samples = 20000;  // surface samples on each mesh (as eval::MeshDistanceOptions)
  uint64_t seed = 1;    // mesh samples use seed, truth samples seed + 1
  int rays = 64;        // visibility directions per truth sample
  Status Check() const;
};
// The outer-surface samples of `truth` (count of dropped hidden samples in *hidden).
std::vector<Vec3> OuterSurfaceSamples(const eval::TriangleMesh& truth, const OuterSurfaceOptions& options,
                                      int* hidden = nullptr);
// Chamfer / Hausdorff of `mesh` against `truth`: a_to_b = mesh samples -> full truth, b_to_a =
// truth outer-surface samples -> mesh.
Result<eval::MeshDistance> CompareWithOuterSurface(const eval::TriangleMesh& mesh, const eval::TriangleMesh& truth,
                                                   const OuterSurfaceOptions& options = {});

// gt/distortion_grid.csv -> samples (identity true orientation).
Result<std::vector<FieldTruthSample>> ReadDistortionGrid(const fs::path& csv);

struct FieldErrors {
  int count = 0, outside = 0;
  double position_rms_m_raw = 0, position_rms_m_corrected = 0;
  double orientation_rms_deg_raw = 0, orientation_rms_deg_corrected = 0;
  // After each side's own rigid fit to the truth (FitGaugeAndMeasure); unset with < 3 inside points.
  std::optional<GaugeFreeErrors> raw_gauge_free, corrected_gauge_free;
};
// Applies `correction` to the distorted poses lying inside `volume_of`'s
// calibrated volume (the correction itself when null) and compares with the
// true poses. FailedPrecondition when no sample lies inside.
Result<FieldErrors> MeasureCorrection(const field_calibration::FieldCorrection& correction,
                                      const std::vector<FieldTruthSample>& samples,
                                      const field_calibration::FieldCorrection* volume_of = nullptr);

// The stage's calibration points rebuilt from the raw session (SESSION_DIR =
// the gt dir's parent): each gt/recordings/fieldcal_* recording's liberty file
// imported and averaged per station; true poses from its sensors_static.csv.
Result<std::vector<field_calibration::CalibrationPoint>> RebuildCalibrationPoints(const fs::path& gt_dir);

// template_alignment of one take: TAKE_DIR/template_alignment/poses.json against
// gt/recordings/<take>/objects.csv (world_from_object at the tracker frame
// nearest the mean exposure time of the Kinect frames used, gt/.../camera.csv),
// gt/recordings/<scan>/info.json (world_from_object during the object's scan:
// the template's coordinates are the scan's world frame) and
// gt/recordings/<take>/info.json object_from_marker. Frame-independent:
//   truth template->world = world_from_object_take * inverse(world_from_object_scan),
//   translation error = distance between where estimate and truth put the gt
//   object origin; rotation error = angle of estimate^-1 * truth;
//   offset error = distance between the estimated and true marker position in
//   the template frame (true: world_from_object_scan * object_from_marker_take).
// The take's figures are the worst object's. Figures stay missing (null) when
// poses.json does not exist.
Status EvalTemplateAlignment(const fs::path& take_dir, const fs::path& gt_dir, const std::string& take,
                             TakeEval* out, std::map<std::string, TakeObjectPoseEval>* objects);

// Evaluates one session of OUTPUT_DIR/database/<session>/ against GT_DIR.
Result<SessionEval> EvaluateSession(const fs::path& output_dir, const fs::path& gt_dir, const std::string& session);

// {"sessions": {...}} exactly as issue 4 specifies (nulls for missing figures).
std::string ToJson(const std::vector<SessionEval>& sessions);
// Human-readable table, "missing" for absent figures; every row has the columns `target` and `ok`
// (ok / MISS; "-" for a figure without a target, "n/a" for a missing figure that has one).
std::string FormatTable(const std::vector<SessionEval>& sessions);

}  // namespace closecap::evalreport
