// Refines a marker (PnP) camera pose with the floor plane seen in depth.
//
// Why: PnP on a few small floor markers 1-1.5 m away is weak in range (the
// distance along the viewing direction): on sample s02 t01 two of four markers
// are hidden and the pose is 5.5 mm off, shifting the back-projected scene ~5 mm
// along the view. The markers lie on the world plane z = 0 and the registered
// depth sees thousands of points of that plane, which pin the camera's height
// over it and its tilt; together with the marker bearings that fixes the range.
//
// Method:
//  1. Floor points: valid depth pixels (no depth edge) whose back-projection with
//     the current pose lies within `band_m` of z = 0 and, in x/y, within the
//     markers' circle (centroid of the layout markers' corners, radius = farthest
//     corner + `region_margin_m`): the floor the markers lie on, not a far-away
//     part of it or of another surface. Optionally restricted further to discs
//     around `region_points_world` (e.g. the objects' expected positions).
//  2. Robust plane fit in the camera frame (PCA, then repeatedly trimmed to
//     residuals within `trim_sigmas` robust sigmas): objects standing on the
//     floor, resting hands and mixed pixels at the floor's edges fall out.
//  3. Joint least squares over the 6 pose parameters (Ceres, one thread,
//     deterministic): every kept marker corner's reprojection error (the undistorted
//     detections, pinhole), weighted by the corner RMS, plus three floor
//     residuals: the world height of the floor points' centroid and the tilt of
//     the fitted normal from world +z along the plane's two principal axes, each
//     weighted by its standard error from the fit, floored at `min_offset_sigma_m`
//     / `min_tilt_sigma_rad` (depth noise is spatially correlated and a real
//     Kinect has a systematic depth error, so N points are not N measurements).
//     A marker whose corners cost the fit more than `marker_outlier_px` per corner
//     (and `marker_outlier_ratio` x the others' RMS) is dropped (leave-one-out); the
//     corner noise is then re-estimated from the kept corners and the solve run once more.
//  4. Steps 1-3 run `passes` times, re-selecting the floor with the refined pose.
// Falls back to the PnP pose (refined = false, fallback_reason set; not an error)
// when too few floor points are found (or they span too little to fix the tilt), or
// the floor and the markers disagree: the floor lies more than `max_pnp_floor_height_m`
// off z = 0 under the PnP pose, the correction exceeds `max_correction_m` / `_rad`, or
// the corner RMS rises by more than `max_corner_rms_increase_px`.
//
// Figures (tests/world_alignment/floor_refinement_samples_test.cpp, gt of the samples):
// s02 t01 camera 5.5 -> 0.6 mm, scene shift at the objects 5.9 -> 0.4-0.6 mm; s02 t03
// 3.6 -> 0.5-0.7 mm, 1.9 -> 0.6-0.8 mm; the takes where PnP is good stay within 0.1 mm.
// A depth scale error moves the refined camera with it (~1.2 mm per 0.1 %) but keeps the
// depth scene on the floor (floor_refinement_test.cpp, DepthScaleError...).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/world_alignment/aruco.h"
#include "stages/world_alignment/camera.h"

namespace closecap::world {

struct FloorRefinementOptions {
  // Floor candidates lie within this distance of z = 0 under the current pose, metres:
  // wide enough for a PnP range error of a centimetre at the floor's far side.
  double band_m = 0.02;
  // The floor region extends this far beyond the markers' bounding circle (x/y), metres.
  // Negative: no region restriction (any depth pixel in the band).
  double region_margin_m = 0.15;
  // Optional extra restriction: keep only floor points within region_radius_m (x/y)
  // of one of these world points (e.g. where the objects stand). Empty: unused.
  std::vector<Vec3> region_points_world;
  double region_radius_m = 0.3;
  // Depth range of usable pixels, metres (the Kinect v1 working range).
  double min_depth_m = 0.4;
  double max_depth_m = 4.0;
  // A pixel whose 4-neighbour depth differs by more than this fraction is a depth edge (mixed pixel).
  double depth_edge_ratio = 0.03;
  // Trim: plane residuals beyond this many robust sigmas (1.4826 MAD) are dropped; trim_iterations refits.
  double trim_sigmas = 2.5;
  int trim_iterations = 5;
  // Fewer floor points than this (after trimming): fall back to the PnP pose.
  int min_floor_points = 500;
  // The floor points' spread along the plane's shorter principal axis must reach this (RMS, metres),
  // or the tilt is not observable: fall back.
  double min_spread_m = 0.05;
  // Floors on the floor term's standard errors: centroid height (metres) and tilt (radians).
  // 0.3 mm and 0.03 deg: what a depth camera's systematic error leaves after averaging
  // thousands of points (the fit's own standard errors are 30-100x smaller). On the samples the
  // scene shift at the objects stays <= 1.05 mm (default: <= 0.77) for floors of 0.1-2 mm and 0.01-0.1 deg.
  double min_offset_sigma_m = 0.0003;
  double min_tilt_sigma_rad = 0.03 * M_PI / 180.0;
  // Floor on the corner noise (per image coordinate), pixels: the RMS of 8 corners can be tiny by chance.
  double min_corner_sigma_px = 0.05;
  // Outlier markers: each kept marker is left out in turn and the joint solve repeated; the marker
  // whose removal fits the rest best is dropped if keeping it costs more than this per corner
  // (sqrt of the rise in summed squared corner error / 4, pixels) AND more than marker_outlier_ratio
  // x the rest's RMS; repeated while more than min_markers_kept remain. The floor pins height and
  // tilt, so one marker suffices, and a partly covered or misdetected marker (s02 t01: marker 6,
  // corners 1-2.5 px off, excess 1.5 px; noise alone: <= 0.4 px) would otherwise drag the pose;
  // EstimateCameraPose cannot tell which of two markers is wrong.
  double marker_outlier_px = 0.6;
  // (ratio: in blurry views, where every marker's corners are ~0.5 px off, all markers stay)
  double marker_outlier_ratio = 4.0;
  int min_markers_kept = 1;
  // Select floor -> fit -> joint solve, this many times (the second pass re-selects with the refined pose).
  int passes = 2;
  // Sanity: a refinement that moves the camera more than this (metres / radians) or raises the
  // corner RMS by more than max_corner_rms_increase_px means the floor and markers disagree: fall back.
  double max_correction_m = 0.05;
  double max_correction_rad = 2.0 * M_PI / 180.0;
  double max_corner_rms_increase_px = 0.5;
  // Under the PnP pose the fitted floor's centroid must lie within this of z = 0, metres: PnP range
  // errors of a few mm move it ~1-3 mm (s02 t01: 1.7 mm); more means the depth sees another surface
  // than the markers' (a mat, a table below markers on a board) and the floor would drag the range.
  double max_pnp_floor_height_m = 0.008;
  Status Check() const;
};

struct FloorRefinement {
  CameraPose pose;              // refined pose (rms_px / max_px over the kept markers), or the PnP pose on fallback
  bool refined = false;         // false: fallback, see fallback_reason
  std::string fallback_reason;  // empty when refined
  int floor_candidates = 0;     // pixels in the band and region before trimming (last pass)
  int floor_points = 0;         // after trimming (last pass)
  double plane_rms_m = 0;       // RMS point-to-plane residual of the floor points
  double offset_sigma_m = 0;    // standard error used for the centroid height (after the floor)
  double tilt_sigma_rad = 0;    // larger of the two tilt standard errors used (after the floor)
  double floor_spread_m = 0;    // RMS spread of the floor points along the plane's shorter axis
  // The fitted floor under the PnP pose and under the result: the world height of the
  // floor points' centroid (metres) and the angle of its normal from world +z (radians).
  double pnp_floor_height_m = 0, pnp_floor_tilt_rad = 0;
  double floor_height_m = 0, floor_tilt_rad = 0;
  std::vector<std::pair<int, double>> marker_rms_px;  // (id, corner RMS px) under the result, dropped ones too
  std::vector<int> floor_rejected_ids;                // markers dropped here (also appended to pose.rejected_ids)
  // Outlier test figures, pixels: the excess of the most suspect marker kept (last pass; 0 when only
  // min_markers_kept were left to test) and the largest excess of a dropped one.
  double kept_excess_px = 0, dropped_excess_px = 0;
  double corner_rms_px_pnp = 0;  // corner RMS of all the PnP pose's markers under the PnP pose
  double correction_mm = 0;      // |translation change| of world_from_camera
  double correction_deg = 0;     // rotation change
};

// `depth_m`: width x height metres per pixel (0 = invalid), registered to the colour
// camera of `intrinsics` (e.g. the per-pixel fusion of a take's first frames).
// `pnp` must come from EstimateCameraPose on `detections` (its marker_ids say which are used).
// Errors only for bad input (sizes, options, intrinsics); weak data gives a fallback.
Result<FloorRefinement> RefineCameraPoseWithFloor(const CameraPose& pnp, const std::vector<MarkerDetection>& detections,
                                                  const MarkerLayout& layout, const CameraIntrinsics& intrinsics,
                                                  const std::vector<float>& depth_m, int width, int height,
                                                  const FloorRefinementOptions& options);

}  // namespace closecap::world
