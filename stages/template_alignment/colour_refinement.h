// Colour refinement of a resting pose: after resting (planar, 3-DOF) ICP, the turn about the world's
// vertical and the shift along the floor are searched again in image space, against the object's
// silhouette in the take's first colour frame (registered to depth).
//
// Why: a thin object lying on the floor (the sample pen, 11-14 mm thick) leaves depth only a strip a few
// pixels wide, 2.7 mm noisy with 4.5 mm disparity steps at 1.3 m; ICP fixes its position across the strip
// to ~2-4 mm. In colour the silhouette is sharp (1 px = 2.5 mm at 1.3 m, and the anti-aliased template
// footprint moves sub-pixel).
//
// Method: the visible template points (at the ICP pose) are projected and splatted as anti-aliased disks
// into a predicted coverage C in [0, 1] over a region around the object. The image gives an object
// probability P per pixel from two colour samples taken at the ICP pose: "object" = pixels deep inside
// the predicted silhouette, "background" = pixels well outside it (nearest-sample ratio in RGB), so no
// colour match between the scan and the take is needed. Cost = sum (C - P)^2 over the region, pixels of
// removed scene points (hands) masked out. A grid over (yaw, x, y) around the ICP pose, coarse then fine,
// keeps the lowest cost; the result is kept only when it lowers the cost by min_relative_gain, lies
// inside the search box and the colours separate (see ColourRefinement::reason).
// Deterministic: no random choice; ties keep the first grid pose in a fixed order.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"
#include "stages/template_alignment/template_alignment.h"
#include "stages/world_alignment/camera.h"

namespace closecap {

struct ColourRefinementOptions {
  double search_m = 0.005;          // +- shift along each floor axis (or across the ray) around the ICP pose, metres
  double search_deg = 3.0;          // +- turn about the vertical, degrees (ignored when !refine_yaw)
  double coarse_step_m = 0.001;     // coarse grid steps
  double coarse_step_deg = 1.0;
  double fine_step_m = 0.00025;     // fine grid (+- one coarse step around the coarse best)
  double fine_step_deg = 0.25;
  // Shift only across the viewing ray (horizontal, perpendicular to camera -> object), ICP's range kept:
  // depth measures the range well, and the silhouette's near/far edges move with the template's height
  // errors (the fused sample pen's top is 1.6-2.7 mm low: its far edge pulled the pen ~2 mm away).
  bool lateral_only = true;
  bool refine_yaw = true;           // false: shift only (a symmetric object's turn comes from its prior)
  double splat_radius_px = 0.5;     // each template point covers a disk of this radius (+0.5 px ramp) ...
  int close_px = 1;                 // ... then a closing of this radius fills the gaps between points (a 2 mm
                                    // scan at 1.3 m: ~0.8 px) without growing the silhouette
  int roi_margin_px = 12;           // region = predicted silhouette's box grown by this
  // Object probability of a pixel: its colour's place between the nearest background and object samples
  // (true), or the nearest-sample distance ratio (false).
  bool alpha_matting = true;
  int interior_erode_px = 1;        // object colour samples: silhouette pixels this far inside
  int background_gap_px = 4;        // background samples: at least this far outside the silhouette
  double mask_radius_px = 2.0;      // pixels within this of a projected removed point are ignored ...
  double occluder_margin_m = 0.01;  // ... unless the point lies under the template's pixels and not this much nearer
  double min_colour_separation = 0.08;  // median RGB distance object -> nearest background sample, [0,1] units
  double min_relative_gain = 0.02;  // keep the result only when it lowers the cost by this fraction
  int max_points = 3000;            // visible points used (evenly subsampled beyond)
  double weight = 1.0;              // fraction of the found turn and shift applied (1 = the colour pose)
  Status Check() const;
};

// An 8-bit RGB image, row-major, 3 bytes per pixel (not owned).
struct RgbImageView {
  int width = 0;
  int height = 0;
  const uint8_t* rgb = nullptr;
};

struct ColourRefinement {
  Rigid3 world_from_object;      // refined; the input pose when !applied
  bool applied = false;
  std::string reason;            // why it was not applied, or "applied"
  double cost_before = 0.0;      // at the ICP pose
  double cost_after = 0.0;       // at the best grid pose
  double shift_m = 0.0;          // of the visible points' centroid, along the floor
  double yaw_deg = 0.0;          // turn about the vertical
  double shift_x_m = 0.0, shift_y_m = 0.0;
  int points = 0;                // visible template points projected
  int region_pixels = 0;         // pixels scored (region less masked)
  int object_samples = 0, background_samples = 0;
  double colour_separation = 0.0;
};

// template_cloud: object frame; visible: indices into it (VisibleTemplatePoints at world_from_object);
// world_from_camera: the camera's pose (camera looks along +z, x right, y down); removed_points: world
// points removed from the scene (hands), masked out of the cost where they are not behind the template. The
// caller's visible list should hide template points only behind occluders in the view, not near them. Errors: bad options, empty image or
// intrinsics that do not match it.
Result<ColourRefinement> RefineRestingPoseWithColour(const PointCloudData& template_cloud, const std::vector<int>& visible,
                                                     const Rigid3& world_from_object, const Rigid3& world_from_camera,
                                                     const world::CameraIntrinsics& intrinsics, const RgbImageView& image,
                                                     const std::vector<Eigen::Vector3f>& removed_points,
                                                     const ColourRefinementOptions& options);

}  // namespace closecap
