// The actor's range-of-motion (ROM) recording (scene key actor_calibration):
// what an operator asks an actor to do once per session, wearing the take rig,
// so the actor_calibration stage can estimate bone lengths and sensor
// placements. Driven on the TRUE actor (LoadTrueActor), root fixed where the
// actor stands for the takes, hands held in front over the table:
//   1. each finger on its own (both hands at once): every axis of its joints
//      swept over most of its range, axes at different rates so the poses
//      fill the range instead of tracing one curve (the thumb's circle
//      included);
//   2. all fingers together (fist and spread) while the wrists turn (flexion,
//      deviation, pronation of the forearm);
//   3. full-body actors only: each arm swept (shoulder, elbow), the spine and
//      neck bent and turned, each leg lifted and turned (hip, knee, ankle).
// Every angle is an envelope (0 at the segment's ends) times a sweep within
// the limits, so the pose is continuous and always within the limits (rest 0
// is inside every range).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"

namespace closecap::synth {

class RomMotion {
 public:
  // `world_from_root`: the standing root (Hips) pose; `hands_at_m` the world point the hands are held around
  // (between the two wrists), `forward` the horizontal direction the actor faces.
  static Result<RomMotion> Create(const skeleton::Skeleton& skeleton, const Rigid3& world_from_root,
                                  const Vec3& hands_at_m, const Vec3& forward, double duration_s, bool full_body);
  // Joint angles at t seconds from the recording's start (clamped to [0, duration]).
  skeleton::JointAngles At(double t) const;
  const Rigid3& world_from_root() const { return world_from_root_; }
  // Segment names and start times (s), for gt info.json.
  const std::vector<std::pair<std::string, double>>& phases() const { return phases_; }

 private:
  struct Sweep {
    int joint = -1, axis = 0;
    double centre = 0, amplitude = 0, cycles = 1, phase = 0;  // centre + amplitude * sin(2 pi (cycles u + phase))
  };
  struct Segment {
    double start = 0, length = 1;
    std::vector<Sweep> sweeps;
  };
  skeleton::Skeleton skeleton_;
  Rigid3 world_from_root_;
  skeleton::JointAngles base_;  // hands in front (arm IK), fingers straight
  std::vector<Segment> segments_;
  std::vector<std::pair<std::string, double>> phases_;
};

}  // namespace closecap::synth
