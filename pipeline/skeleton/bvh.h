// BVH export, so a generated or solved motion can be inspected in Blender
// (and, at the end, a reader for mocap libraries' BVH files)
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

// Reading BVH (a mocap library's files, e.g. the CMU database): the hierarchy as written (joint names,
// offsets, channel lists, End Site offsets) and the channel values per frame. No mapping to a Skeleton: a
// file's joints, axes and units are its own (retargeting is the caller's).
struct BvhJoint {
  std::string name;
  int parent = -1;                     // index into BvhFile::joints, -1 for the root
  Vec3 offset = Vec3::Zero();          // in the parent frame, file units
  std::vector<std::string> channels;   // e.g. Xposition ... Zrotation, in file order
  Vec3 end_offset = Vec3::Zero();      // End Site offset, when the joint has one
  bool has_end = false;
};
struct BvhFile {
  std::vector<BvhJoint> joints;        // hierarchy order, parents first
  double frame_time = 0;               // seconds
  std::vector<std::vector<double>> frames;  // channel values per frame, joints' channels in hierarchy order
  int Find(const std::string& name) const;  // -1 when absent
};
// `source` names the file in errors (a missing section, a short frame, no motion).
Result<BvhFile> ParseBvh(const std::string& text, const std::string& source);
Result<BvhFile> ReadBvhFile(const std::string& path);

// One frame: every joint's local rotation (its rotation channels composed in file order, degrees) and the
// root position (file units).
struct BvhPose {
  std::vector<Quat> local;
  Vec3 root = Vec3::Zero();
};
BvhPose BvhFramePose(const BvhFile& file, const std::vector<double>& channel_values);
std::vector<Quat> BvhWorldRotations(const BvhFile& file, const BvhPose& pose);
std::vector<Vec3> BvhWorldPositions(const BvhFile& file, const BvhPose& pose, const std::vector<Quat>& world_rotations);

}  // namespace closecap::skeleton
