// BVH export, so a generated or solved motion can be inspected in Blender
// (File > Import > Motion Capture (.bvh)). Degrees, per-joint Euler order as in
// the skeleton; joints with an `orient` get it baked into their channels (BVH
// has no rest rotations). The root carries 6 channels, every other joint 3,
// end sites none.
#pragma once

#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/motion.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"

namespace closecap::skeleton {

struct BvhOptions {
  // Applied in front of every root pose; e.g. a Z-up world to BVH's customary
  // Y-up: rotation of -90 deg about x. Identity = write world coordinates.
  Rigid3 bvh_from_world;
  // Length unit multiplier (1 = metres; 100 = centimetres).
  double length_scale = 1.0;
  // Digits after the decimal point.
  int precision = 6;
  Status Check() const;
};

// The whole file as text (frames use world_from_root and angles of each MotionFrame).
Result<std::string> FormatBvh(const Skeleton& skeleton, const std::vector<MotionFrame>& frames, double rate_hz,
                              const BvhOptions& options = {});
// FormatBvh + WriteFileAtomic.
Status WriteBvh(const std::string& path, const Skeleton& skeleton, const std::vector<MotionFrame>& frames,
                double rate_hz, const BvhOptions& options = {});

}  // namespace closecap::skeleton
