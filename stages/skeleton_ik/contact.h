// Contact-aware IK for skeleton_ik (issue 15): fingers in contact must rest on
// the object's surface instead of inside it.
//
// The hand model is one capsule per phalanx (proximal, middle, distal) around
// the skeleton's bone line, the objects are signed distance fields of their
// Poisson meshes (eval::MeshSignedDistance, the same one eval measures with)
// placed at object_motion's world_from_object of each frame. The per-frame IK
// (actor_ik.h) knows nothing of the objects, so sensor noise, the object's pose
// error and the nominal bone lengths can leave a finger inside an object.
// ResolveContacts is a post-pass over the solved take: for each (frame, finger)
// whose capsules penetrate, only that finger's chain angles are re-solved
// (Levenberg-Marquardt over its 4-6 DOFs within the joint limits; the chain's
// FK differentiated numerically, the distance field through the direction to
// its closest surface point) minimising the finger's sensor residuals plus a
// hinge penalty on signed distance minus radius. The hand, the arm and every finger not in
// contact keep the IK solution, but for the temporal smoothing of the
// corrections (ContactOptions::smoothing_frames), which eases a finger into
// and out of its correction over a few frames around the contact. A re-solve
// that would raise the finger's sensor residuals by more than the sensor noise
// is repeated with a weaker penalty (the strongest that stays within it), and
// a smoothed correction that does is scaled back: the data then disagree with
// the object (its pose, its mesh or the hand model is off) and what is left
// is reported and warned about, not hidden.
//
// Radii. The skeleton's finger joints sit on the bone axis, the LIBERTY sensor
// 9 mm above it on the nail (marker_sets/*.yaml). A real finger's skin is
// 7-11.5 mm from that axis (tools/synth/actor_mesh.cpp FingerRadius, the adult
// hand the simulator renders), but the pulp is soft and flattens on what it
// holds; what cannot enter the object is the phalanx bone, 3-5 mm around the
// axis. The defaults are 0 (the bone line itself) because that is the contact
// model of the data this project has: the simulator closes every finger until
// its bone line meets the surface (pipeline/skeleton/motion.cpp, the distal
// bone sinking up to 1.5 mm) and renders the skin pushed out of the object,
// and eval measures bone lines against the true mesh. On those data a radius
// r > 0 contradicts the sensors by r in every contact frame (the pass then
// stops at the noise limit and warns). For real actors set the radii to the
// bone (3-5 mm); the contact figures are then those of the capsules.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/eval/metrics.h"
#include "pipeline/eval/triangle_tree.h"
#include "pipeline/geometry.h"
#include "pipeline/stage.h"
#include "pipeline/status.h"
#include "stages/skeleton_ik/actor_ik.h"

namespace closecap::actor {

struct ContactOptions {
  // Run the measurement and the post-pass when the take has objects with
  // motion and meshes (false: skeleton_ik as before, no contact figures).
  bool enabled = true;
  // Capsule radius around the bone line per phalanx, metres: proximal, middle,
  // distal. 0 = the bone line, the simulator's contact model (file comment);
  // real actors: 0.003-0.005, the phalanx bone (the pulp around it yields).
  double proximal_radius_m = 0.0;
  double middle_radius_m = 0.0;
  double distal_radius_m = 0.0;
  // Points sampled along each capsule's axis (both ends included) for the
  // distance queries; 5 = every quarter (what eval samples).
  int samples_per_segment = 5;
  // A finger is in contact in a frame when a capsule's surface is within this
  // of the object surface, metres: 3 x the LIBERTY's 0.71 mm position noise,
  // the gap a sensor cannot tell from touching.
  double contact_distance_m = 0.0021;
  // Only (frame, finger) pairs penetrating deeper than this are re-solved, metres.
  double resolve_above_m = 0.0001;
  // The post-pass aims this far outside the surface so that the result is not
  // left a hair inside it after the solve's tolerance, metres.
  double target_clearance_m = 0.0002;
  // Weight of one metre of penetration against one metre of sensor residual.
  double penetration_weight = 30.0;
  // Pull of the re-solved angles towards the IK solution, metres per radian:
  // keeps the directions neither the sensor nor the contact fixes where IK had them.
  double prior_m_per_rad = 0.001;
  // Levenberg-Marquardt iterations per (frame, finger) at most (most converge in 3-5).
  int max_iterations = 10;
  // Re-solve + smoothing rounds: the second re-solves, from the smoothed
  // angles, what the smoothing of the first left inside.
  int rounds = 2;
  // Gaussian (sigma, tracker frames) over which the per-frame corrections are
  // smoothed: independent re-solves jump from frame to frame by a fraction of
  // a millimetre, more than the truth's 0.1 mm of frame-to-frame jitter.
  // 4 frames = 17 ms at 240 Hz, shorter than a finger's closing (~100 ms).
  double smoothing_frames = 4.0;
  // A re-solve may raise any of the finger's sensor position residuals by at most
  // this, metres (3 x 0.71 mm: within the sensor noise), ...
  double max_position_increase_m = 0.0021;
  // ... and its orientation residual by at most this, radians (3 x 0.15 deg).
  double max_orientation_increase_rad = 3 * 0.15 * M_PI / 180;
  // Warn when the take's deepest penetration after the pass exceeds this,
  // metres: issue 15's target; beyond it a finger visibly sits in the object.
  double warn_penetration_m = 0.002;
  Status Check() const;
};

// Options <-> the stage's "contacts" options map (lengths in mm, angles in deg).
nlohmann::json ContactOptionsToJson(const ContactOptions& options);
Result<ContactOptions> ContactOptionsFromJson(const nlohmann::json& json);

struct FingerCapsule {
  int from_joint = -1, to_joint = -1;  // bone from joint to child joint (or tip end site)
  double radius_m = 0.0;
  bool distal = false;  // ends on the fingertip: the capsule stops `radius_m` short of it
};

struct FingerModel {
  std::string name;                  // e.g. "RightHandIndex"
  int base_parent = -1;              // the hand joint the chain hangs from
  std::vector<int> joints;           // chain joints proximal to distal (the angles the pass may move)
  std::vector<FingerCapsule> capsules;
  std::vector<int> sensors;          // marker-set sensors on the chain's segments
};

struct HandModel {
  std::vector<FingerModel> fingers;  // both hands, the skeleton's order
};

// Every finger chain <Side>Hand<Thumb|Index|Middle|Ring|Pinky><1..3> + Tip of
// the skeleton; fingers the skeleton lacks are left out. InvalidArgument when
// a chain is incomplete.
Result<HandModel> BuildHandModel(const skeleton::Skeleton& skeleton, const skeleton::MarkerSet& marker_set,
                                 const ContactOptions& options);

// An object of the take: its mesh as a distance field in the object frame
// (the frame of object_motion's world_from_object: the template cloud's, which
// the Poisson mesh shares) and its pose per tracker frame.
struct ContactObject {
  std::string id;
  std::shared_ptr<const eval::MeshSignedDistance> sdf;
  std::shared_ptr<const eval::TriangleTree> tree;  // closest points: the field's gradient for the post-pass
  Vec3 centre = Vec3::Zero();  // bounding sphere in the object frame, for culling
  double bound_radius_m = 0.0;
  std::map<uint64_t, Rigid3> world_from_object;
};
Result<ContactObject> MakeContactObject(const std::string& id, const eval::TriangleMesh& mesh_in_object);

// objects.csv of object_motion -> per object, frame -> world_from_object.
// Columns are found by name (frame, object, x, y, z, qw, qx, qy, qz; others,
// e.g. flags, are ignored); a missing column or a bad cell is DataLoss naming
// file and line.
Result<std::map<std::string, std::map<uint64_t, Rigid3>>> ParseObjectPoses(const std::string& text,
                                                                           const std::string& source);

// Penetration figures of a take. Depth of a capsule = radius - signed distance
// of its axis (0 when outside); per (frame, finger) the deepest capsule.
struct ContactFigures {
  int frames_with_objects = 0;     // frames where some object has a pose
  int penetrating_frames = 0;      // frames where some finger penetrates (depth > 0)
  double max_penetration_m = 0.0;
  double p95_penetration_m = 0.0;  // over frames with a contact: that frame's deepest finger
  std::string deepest;             // "frame F, finger RightHandIndex, object cup"
  std::map<std::string, int> contact_frames;  // finger -> frames within contact_distance_m
  nlohmann::json ToJson() const;
};
ContactFigures MeasureContacts(const skeleton::Skeleton& skeleton, const HandModel& hand,
                               const std::vector<ContactObject>& objects, const std::vector<TakeFrame>& frames,
                               const std::vector<ActorPose>& poses, const ContactOptions& options);

struct ContactPassReport {
  int candidates = 0;   // (frame, finger) pairs penetrating deeper than resolve_above_m
  int resolved = 0;     // re-solved at the full penetration weight
  int weakened = 0;     // re-solved at a weaker weight (down to 1/1000) to stay within the sensor noise
  int rejected = 0;     // left as IK had them: not even the weakest penalty stays within the noise,
                        // or the re-solve would not make the finger's deepest point shallower
  int scaled_back = 0;  // (frame, finger) corrections scaled back after the smoothing to stay within the noise
  // (counts summed over the rounds; the increases and angle change: the final result vs the IK's)
  double max_position_increase_m = 0.0;     // over the accepted re-solves
  double max_orientation_increase_rad = 0.0;
  double max_angle_change_rad = 0.0;
  nlohmann::json ToJson() const;
};
// The post-pass (see the file comment). `poses` are SolveTake's, changed in place.
ContactPassReport ResolveContacts(const ActorSolver& solver, const HandModel& hand,
                                  const std::vector<ContactObject>& objects, const std::vector<TakeFrame>& frames,
                                  const ContactOptions& options, std::vector<ActorPose>* poses);

// skeleton_ik's use of all of the above: reads the optional inputs
// object_motion/objects.csv and poisson_mesh/mesh.ply of ctx, measures,
// resolves, measures again, warns (ctx.Warn) when the deepest penetration
// after the pass exceeds options.warn_penetration_m, and returns the "contacts"
// block of qa.json ({"status": "no_objects"} and no change when the take has
// no object with both a motion and a mesh).
Result<nlohmann::json> ContactPostPass(const StageContext& ctx, const ActorSolver& solver,
                                       const std::vector<TakeFrame>& frames, std::vector<ActorPose>* poses);

}  // namespace closecap::actor
