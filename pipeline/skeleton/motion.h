// Synthetic actor motion for simulated takes: idle, reach towards an object,
// grasp (each finger flexes until its tip reaches the object surface),
// manipulate (lift, rotate, tilt, carry: the object follows the hand while
// held), place, release, retreat and return to idle. Sampled at 240 Hz like
// the LIBERTY, smooth (minimum-jerk between keyframes), inside the joint
// limits and deterministic for a given seed.
//
// The object is given as a signed distance function in its own frame, so any
// shape works (analytic primitives below, or a mesh through
// closecap::eval::MeshSignedDistance).
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"

namespace closecap::skeleton {

// Signed distance (metres) of a point given in the object frame; negative inside.
using SignedDistanceFn = std::function<double(const Vec3& point_in_object)>;

// Analytic shapes centred on the object origin.
SignedDistanceFn SphereSdf(double radius);
SignedDistanceFn BoxSdf(const Vec3& half_extents);
// Capped cylinder with its axis along the object z axis, from z = -half_height to +half_height.
SignedDistanceFn CylinderSdf(double radius, double half_height);

struct GraspObject {
  std::string name = "object";
  SignedDistanceFn signed_distance;
  // Where the object rests at the start of the take.
  Rigid3 world_from_object;
  // The point the hand closes around, in the object frame (must be inside the object).
  Vec3 grasp_center = Vec3::Zero();
  // An explicit grasp (hand joint frame in the object frame); when absent the
  // generator plans a side grasp: palm facing the object from the actor's side,
  // fingers horizontal, thumb up.
  std::optional<Rigid3> object_from_hand;
  // Precision (pinch) grasp from above, for a thin object lying on a surface
  // (a pen): palm down, fingers across `pinch_axis` (the object's long axis,
  // object frame), thumb, index and middle closing onto the surface, ring and
  // little finger curling until they meet the object or the support. The hand
  // placement is searched so that those three tips end on the surface.
  // Ignored with object_from_hand.
  bool pinch = false;
  Vec3 pinch_axis = Vec3::UnitZ();
  // Signed distance (metres, world point) of what the object rests on, e.g. the
  // table top; closing fingers stop on it as on the object. Empty = none.
  std::function<double(const Vec3& world)> world_support;
  // Other objects on the support (signed distance, world point): hands resting
  // on the support (MotionOptions::rest_hands_on_support) keep 10 cm from them,
  // so they neither touch nor crowd them.
  std::vector<std::function<double(const Vec3& world)>> keep_clear;
};

enum class MotionPhase { kIdle, kReach, kApproach, kGrasp, kManipulate, kPlace, kRelease, kRetreat, kReturn, kStep };
const char* MotionPhaseName(MotionPhase phase);

struct MotionFrame {
  double time_s = 0.0;
  MotionPhase phase = MotionPhase::kIdle;
  Rigid3 world_from_root;
  JointAngles angles;           // radians, inside the joint limits
  bool object_held = false;
  Rigid3 world_from_object;     // every frame (resting pose when not held)
};

// How each finger of the grasping hand ended up at the grasp.
struct FingerContact {
  std::string tip;              // end-site name, e.g. RightHandIndexTip
  double closure = 0.0;         // 0 = open, 1 = fully flexed
  double signed_distance_m = 0.0;  // tip to object surface at the grasp
  bool touching = false;        // reached the surface before full flexion
};

struct Motion {
  double rate_hz = 240.0;
  std::vector<MotionFrame> frames;
  std::string hand;                        // "Right" or "Left"
  Rigid3 object_from_hand;                 // the grasp used (hand joint in object frame)
  std::vector<FingerContact> contacts;     // thumb, index, middle, ring, pinky
  Rigid3 world_from_object_placed;         // object pose after release
  // 1 = the sampled lift/rotation/tilt/place offset were used as drawn; less
  // when they had to be scaled down to stay within reach and joint limits.
  double manipulation_scale = 1.0;
};

struct MotionOptions {
  // Sample rate of the output frames (the LIBERTY's 240 Hz).
  double rate_hz = 240.0;
  // Seeds durations, approach angle, lift/rotation amounts, place offset and idle sway.
  uint64_t seed = 1;
  // "Right" or "Left": the hand that grasps.
  std::string hand = "Right";
  // Full-body variant: the spine leans into the reach and the head looks at the object.
  bool full_body = false;
  // Full body only: before reaching, step forward this far (metres) with the
  // foot on the grasping side; the pelvis moves half as far and the actor
  // stays in that stance. 0 = no step.
  double step_length_m = 0.0;
  // Duration of the step, seconds (jittered like the others), and foot lift, metres.
  double step_s = 0.9;
  double step_height_m = 0.05;
  // Full body beside a support (GraspObject::world_support, a table top whose
  // edge is in front of the actor): at idle, before the reach and after the
  // return, both hands rest on the support near its edge in front of the body
  // (palm down, heel of the hand slightly raised, fingers flexed until they
  // lie on the surface) instead of hanging beside it; the hand that does not
  // grasp stays there the whole take. Placements that keep the hand 3 cm off
  // the object (at rest and where it is put down) are searched; without one
  // (or with a step) the arms hang as usual.
  bool rest_hands_on_support = false;
  // Nominal phase durations, seconds; each is scaled by 1 +- duration_jitter.
  double idle_s = 0.8;
  double reach_s = 1.0;
  double approach_s = 0.5;
  double grasp_s = 0.5;
  double lift_s = 0.9;
  double manipulate_s = 1.2;
  double place_s = 0.9;
  double release_s = 0.4;
  double retreat_s = 0.5;
  double return_s = 1.0;
  double end_idle_s = 0.5;
  // Relative random variation of every duration.
  double duration_jitter = 0.15;
  // Lift height above the resting pose, metres (scaled by 0.75..1.25).
  double lift_height_m = 0.15;
  // Rotation of the object about the vertical while lifted, degrees (scaled by 0.5..1, random sign).
  double rotate_deg = 40.0;
  // Tilt of the object while lifted (pouring-like), degrees (scaled by 0.5..1).
  double tilt_deg = 25.0;
  // The object is put down up to this far (horizontally) from where it was picked up, metres.
  double place_offset_m = 0.05;
  // The hand approaches the grasp along the palm normal from this far away, metres.
  double approach_distance_m = 0.08;
  // Gap between palm surface and object surface at the grasp, metres.
  double palm_clearance_m = 0.008;
  // Fingers close until the tip's signed distance reaches this level, metres.
  double fingertip_clearance_m = 0.0;
  // Side grasp direction: palm normal points from the actor's grasping side,
  // rotated this far towards the actor, degrees (+- approach_jitter_deg).
  double approach_angle_deg = 35.0;
  double approach_jitter_deg = 10.0;
  // Amplitude of the breathing/sway added during idle phases, degrees.
  double idle_sway_deg = 1.5;
  Status Check() const;
};

// Plans and samples one take. Fails with a clear message when the object is
// out of reach (IK residual above 5 mm / 3 deg) or the grasp centre is not
// inside the object.
Result<Motion> GenerateGraspMotion(const Skeleton& skeleton, const Rigid3& world_from_root,
                                   const GraspObject& object, const MotionOptions& options = {});

// The grasping hand's fingertip end sites (thumb, index, middle, ring, pinky)
// and the finger joints that flex them, for tests and the simulator.
struct FingerChain {
  std::string tip;
  std::vector<int> joints;  // proximal to distal
  int tip_joint = -1;
};
Result<std::vector<FingerChain>> HandFingerChains(const Skeleton& skeleton, const std::string& hand);

// World poses of every sensor of a (bound) marker set for every frame:
// result[frame][i] belongs to marker_set.sensors[i]. What a perfect LIBERTY
// would report (before any magnetic distortion or noise).
std::vector<std::vector<Rigid3>> SensorTrajectories(const Skeleton& skeleton, const MarkerSet& marker_set,
                                                    const Motion& motion);

// The same poses as a LIBERTY would report them without field distortion: Gaussian noise of
// `position_sigma_m` per axis on each position and a rotation of `rotation_sigma_rad` per axis (applied on the
// world side) on each orientation, drawn from std::mt19937_64(seed) frame by frame, sensor by sensor (3 position
// then 3 rotation draws). The device's spec: 0.71 mm and 0.15 deg (../shared/reference/FIELD_NOTES.md).
std::vector<std::vector<Rigid3>> AddSensorNoise(const std::vector<std::vector<Rigid3>>& tracks, double position_sigma_m,
                                                double rotation_sigma_rad, uint64_t seed);

}  // namespace closecap::skeleton
