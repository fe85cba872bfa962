// Motion of a take: the true pose of every rig sensor and every object at any
// time of the take.
//
// With an actor (scene actor.skeleton + actor.marker_set), the take is driven by
// the skeleton motion generator (pipeline/skeleton/motion.h): the take's first
// object is grasped by its hand (reach, grasp, lift/rotate/tilt, place, release,
// return), sensors follow the skeleton by forward kinematics and the marker
// set, joint angles are ground truth. Other objects stay where they rest.
// A `two_hand` take (hands actor) grasps both of its objects, each with its own
// hand: two grasp motions from the same stance, the second hand's arm and
// fingers taken from the second motion; the stance/seed is retried until the
// objects, the hands and the other object stay apart all take.
//
// Scripted motion (used until/unless a skeleton-driven actor is plugged in):
// each object is manipulated by one hand in the phases reach, grasp,
// manipulate (lift, tilt, move), place, release, retract; sensors on the hand
// (roles "<side>_wrist", "<side>_<finger>_tip", ...) follow the hand with a
// grasp aperture; body sensors (full_body actors) follow a swaying pelvis and
// lean towards the reaching hand. Roles are matched by the words in their
// names (left/right, wrist/hand/back, thumb/index/middle/ring/little/pinky,
// pelvis/hip, chest/spine/torso, head, shoulder/upper_arm, elbow/forearm,
// thigh/knee, shank/ankle/foot).
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"
#include "tools/synth/mesh.h"
#include "tools/synth/scene.h"

namespace closecap::skeleton {
struct Skeleton;
}

namespace closecap::synth {

struct MotionSample {
  std::map<int, Rigid3> world_from_sensor;          // station -> pose (rig sensors and object sensors)
  std::map<std::string, Rigid3> world_from_object;  // object id -> pose
  std::map<std::string, double> joints;             // named joint angles (radians), when the model has them
  bool has_root = false;
  Rigid3 world_from_root;                           // skeleton root (Hips) pose, with an actor
  std::vector<Rigid3> world_from_joint;             // forward kinematics of every skeleton joint, with an actor
};

// What one hand of the actor did in a take (ground truth for gt/.../info.json).
struct GraspReport {
  std::string hand;    // left | right
  std::string object;
  std::vector<std::pair<std::string, double>> phases;  // phase name, start time (s from the take's start)
  struct Contact {
    std::string tip;
    double closure = 0, signed_distance_m = 0;
    bool touching = false;
  };
  std::vector<Contact> contacts;  // fingertips at the grasp (generator's report)
  double manipulation_scale = 1.0;
};

class TakeMotion {
 public:
  // `object_from_marker`: this take's sensor mounting per object (after slip).
  static Result<TakeMotion> Create(const Scene& scene, const TakeOptions& take,
                                   const std::map<std::string, Mesh>& meshes,
                                   const std::map<std::string, Rigid3>& object_from_marker);
  MotionSample At(double t) const;  // seconds from the take's start

  struct ActorState;
  bool HasActor() const { return actor_ != nullptr; }
  // "actor" or "scripted".
  std::string Kind() const { return actor_ ? "actor" : "scripted"; }
  // With an actor: its skeleton, whether it is full body, the grasps of the take.
  const skeleton::Skeleton* ActorSkeleton() const;
  bool FullBody() const;
  std::vector<GraspReport> Grasps() const;
  // Signed distance functions (world point -> metres) of the take's objects at sample `s`.
  std::vector<std::function<double(const Vec3&)>> Obstacles(const MotionSample& s) const;

  struct HandPlan {
    std::string side;        // left | right
    std::string object;      // empty = idle hand
    Rigid3 rest, pre, grasp; // world_from_hand keyframes
    Rigid3 hand_from_object;
    Rigid3 world_from_object_rest;
    Vec3 place_offset = Vec3::Zero();
    double object_radius = 0.03;
  };

 private:
  // Two-hand takes: objects, hands and the other hand's object stay apart.
  Status CheckTwoHandClearance(const std::map<std::string, Mesh>& meshes) const;
  Rigid3 HandAt(const HandPlan& h, double u, double* aperture, Rigid3* world_from_object) const;
  const Scene* scene_ = nullptr;
  TakeOptions take_;
  std::vector<HandPlan> hands_;
  std::map<std::string, Rigid3> object_from_marker_;
  std::map<std::string, Rigid3> object_rest_;  // objects nobody holds
  Rigid3 world_from_pelvis_;
  std::shared_ptr<const ActorState> actor_;
};

// Loads actor.skeleton / actor.marker_set (paths relative to the scene file)
// and fills scene->actor.rig from the marker set. No-op without a skeleton.
Status ResolveActor(Scene* scene);

// The simulated (TRUE) actor (helper S): the nominal actor.skeleton / actor.marker_set files with
// actor.morphology applied (every joint offset, end sites included, scaled by 1 +- u per bone; every
// segment_from_sensor moved within a ball of sensor_offset_m and turned by up to sensor_rotation_deg about a
// random axis). The texts are what gt/skeleton.yaml and gt/marker_set.yaml hold (the nominal files verbatim
// without morphology); `skeleton` and `marker_set` are parsed back from them, so the motion, the rendering and
// eval all use exactly the written actor.
struct TrueActor {
  skeleton::Skeleton skeleton;
  skeleton::MarkerSet marker_set;  // bound to `skeleton`
  std::string skeleton_yaml, marker_set_yaml;
  std::map<std::string, double> bone_scale;  // joint -> length factor (morphology on)
  struct SensorChange {
    int station = 0;
    Vec3 offset_m = Vec3::Zero();  // segment frame
    double rotation_deg = 0;
  };
  std::vector<SensorChange> sensor_changes;  // morphology on
};
Result<TrueActor> LoadTrueActor(const Scene& scene);

// World pose of a take's object at rest (helper S: rest_face base = upright as RestPose; side = turned 90 deg
// about its x axis, then yawed, lying on the floor).
Rigid3 TakeObjectRestPose(const Mesh& mesh, double floor_z, const TakeObject& object);

// The scene's floor is a table top this high above the ground the actor stands on.
inline constexpr double kTableHeightM = 0.95;

// Where the actor stands: world_from_pelvis at rest (facing -x, towards the
// transmitter side of the floor).
Rigid3 ActorPelvis(const Scene& scene);

}  // namespace closecap::synth
