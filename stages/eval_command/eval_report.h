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
};

struct WorldAlignmentEval {
  Figure translation_error_mm, rotation_error_deg;
};

struct ObjectEval {
  Figure cloud_median_mm, cloud_p95_mm, cloud_completeness, mesh_chamfer_mm, mesh_hausdorff_mm;
  std::optional<bool> watertight;
};

struct TakeEval {
  Figure object_translation_error_mm, object_rotation_error_deg, offset_error_mm, fingertip_rms_mm,
      joint_position_rms_mm, joint_angle_rms_deg, max_penetration_mm;
};

// template_alignment figures of one object in one take (see EvalTemplateAlignment).
struct TakeObjectPoseEval {
  Figure translation_error_mm, rotation_error_deg, offset_error_mm, offset_rotation_error_deg;
  std::string method, prior;
  bool confident = false;
};

struct SessionEval {
  std::string id;
  FieldCalibrationEval field_calibration;
  WorldAlignmentEval world_alignment;
  std::map<std::string, ObjectEval> objects;
  std::map<std::string, TakeEval> takes;
  // take -> object -> template_alignment figures (the take row holds the worst object).
  std::map<std::string, std::map<std::string, TakeObjectPoseEval>> take_object_poses;
};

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
// Human-readable table, "missing" for absent figures.
std::string FormatTable(const std::vector<SessionEval>& sessions);

}  // namespace closecap::evalreport
