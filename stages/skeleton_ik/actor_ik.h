// Actor inverse kinematics for the skeleton_ik stage: per tracker frame, the
// skeleton pose (root + joint angles) whose sensor poses
// (ForwardKinematics * marker set, see pipeline/skeleton/marker_set.h) best
// match the measured world_from_sensor of every rig sensor, positions AND
// orientations (the seed paper: a 6-DOF sensor on each distal phalanx fixes
// the finger's three flexions from one sensor, because the distal segment's
// orientation gives the sum of the flexions and its position the split).
//
// Why a dedicated solver instead of pipeline/skeleton's SolveIk: that one
// differentiates numerically (one full FK per degree of freedom per
// iteration), fine for an arm, slow for ~80 DOFs x 1200 frames. This one
// differentiates analytically (each free Euler axis is a world rotation axis
// through the joint origin: dp = u x (p - o), dw = u), solves every DOF of the
// whole skeleton in one Levenberg-Marquardt problem (so the hand-back and the
// fingertip sensors agree on the wrist), keeps every angle within its limits
// (projection + active set: an axis on a limit that the step pushes outward is
// frozen for that step) and is warm-started from the previous frame.
//
// Priors (all residuals in metres): each body angle is pulled towards the rest
// pose with `body_prior_m_per_rad` (the spine with `spine_prior_m_per_rad`),
// so the redundant directions the sensors do not observe (the elbow swivel, a
// hands-only rig's spine) take the smallest bend instead of drifting; fingers
// carry a much weaker prior (their sensors fix them). The root is either free
// (6 DOF, when a body sensor observes it) or fixed (`world_from_root`); the
// root joint's (Hips) own angles are never solved: they would duplicate it.
// With the full-body rig the root is observed only through the torso sensor
// (each leg has 6 DOF for its foot's 6 numbers, the spine 6 between pelvis and
// torso), so the spine prior decides how a torso motion splits between pelvis
// and spine: the pelvis takes what the least spine bend cannot explain.
//
// Bone lengths come from the skeleton file as they are: nothing is calibrated
// per actor (docs/skeleton_ik.md says what that costs).
//
// Speed (issue 15): the normal equations are built per sensor (a sensor's 6
// rows touch only the DOFs on its chain to the root) and factored without
// fill-in: ordered root first, a DOF couples only with the DOFs of its own
// joint and its ancestors (a kinematic tree), so eliminating the deepest DOF
// first only updates entries that are already non-zero. That costs
// sum(chain depth^2) instead of DOFs^3 per factorisation (the fingers of a
// hand never couple with each other), so the active set can refactor freely;
// the FK of a trial step is kept and swapped in, never copied.
// `dense_reference` keeps the pre-issue-15 dense solver for the tests and the
// bench to compare against.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/marker_set.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"

namespace closecap::actor {

struct ActorIkOptions {
  // Levenberg-Marquardt iterations per frame at most (warm-started frames
  // converge in 2-6).
  int max_iterations = 10;
  // Iterations for a cold start (the first frame, from the rest pose).
  int first_frame_iterations = 400;
  // Metres of position residual worth one radian of orientation residual.
  // LIBERTY noise: 0.71 mm and 0.15 deg (2.6 mrad) per axis, ratio 0.27 m/rad
  // (measured on the sample takes: finger angles 4.7 deg RMS at 0.27, 5.0 at 0.1).
  double metres_per_radian = 0.27;
  // Weight of the sensors outside the arms (head, torso, feet, ...) relative to
  // the arm and hand sensors: they sit far from the transmitter, often outside
  // the calibrated volume, so they get residuals of 10+ mm that should not
  // pull on the hands through the spine.
  double body_sensor_weight = 1.0;
  // Use the sensors' orientations (false: positions only).
  bool use_orientations = true;
  // Pull of every body angle towards rest, metres per radian.
  double body_prior_m_per_rad = 0.003;
  // Pull of the Spine/Spine1 angles towards rest, metres per radian.
  double spine_prior_m_per_rad = 0.02;
  // Pull of finger angles towards rest, metres per radian.
  double finger_prior_m_per_rad = 0.00005;
  // Pull of every angle towards the previous frame's solution (warm-started
  // frames only), metres per radian: at 240 Hz a joint moves < 1 deg per frame,
  // while 0.71 mm of sensor noise 1 cm from a finger joint is 4 deg of it.
  double temporal_prior_m_per_rad = 0.002;
  // A warm-started frame whose worst sensor residual exceeds this is also
  // solved from a cold start, and the better solution kept, metres.
  double recovery_residual_m = 0.025;
  // The cold start replaces the warm one only when it lowers the cost by more than this squared (metres):
  // a warm start stuck in a wrong minimum leaves a sensor centimetres off, while two solutions of nearly
  // the same cost (an elbow swivel either way, sensors outside the calibrated volume that no pose fits)
  // are a tie, and switching between them frame to frame is a jump in the motion.
  double recovery_gain_m = 0.01;
  // After a cold start that lost, the next one waits this many frames (1 s at 240 Hz) unless the worst
  // residual jumps (1.5x the previous frame's): a sensor that fits no pose (outside the calibrated volume,
  // the sample takes' feet and torso at 25-40 mm) would otherwise cost a cold start every frame.
  int recovery_retry_frames = 240;
  // Initial Levenberg-Marquardt damping, metres per radian.
  double damping_m_per_rad = 0.001;
  // Converged when no angle moves more than this in a step, radians (after the
  // projection onto the limits) ...
  double step_tolerance_rad = 1e-4;
  // ... or when a step lowers the cost by less than this fraction of it (dense_reference: 1e-9). With noisy
  // sensors Gauss-Newton converges only linearly (ratio ~0.7 per iteration) along the directions the data
  // hardly fixes (a finger's flexion split, held by the weak priors): on a fixed-root rig 1e-6 stops after
  // 4-5 iterations instead of 10, leaving < 0.3 deg in those directions, a cost change 1e-6 of the noise's.
  // (The free or prior-held roots of the sample rigs creep along flatter valleys: most frames still
  // reach max_iterations.)
  double cost_tolerance = 1e-6;
  // Hands-only rig (no sensor fixes the root) without world_from_root: the
  // root's 6 DOF are solved with these pulls towards the per-take nominal
  // placement (EstimateNominalRoot). Much stronger than the arm priors, so the
  // root stays near it and the arms take the hands' motion; weak enough
  // against the hand sensors (weight 1 per metre) that a hand out of reach
  // moves the root rather than leaving a residual.
  double root_translation_prior = 0.1;       // metres of residual per metre of root offset
  double root_rotation_prior_m_per_rad = 0.05;  // metres per radian of root rotation
  // Solve with the pre-issue-15 dense Levenberg-Marquardt (dense Jacobian,
  // dense LDLT, its stop rule): the same cost, 4-5x slower; kept as the
  // reference the tests and bench/skeleton_ik compare the sparse solver with.
  bool dense_reference = false;
  Status Check() const;
};

// The measured pose of one marker-set sensor (index into MarkerSet::sensors).
struct SensorGoal {
  int sensor = -1;
  Rigid3 world_from_sensor;
};

struct ActorPose {
  Rigid3 world_from_root;
  skeleton::JointAngles angles;  // radians, within the limits
  int iterations = 0;
};

// Sensor residual after the solve: measured vs FK-predicted sensor pose.
struct SensorResidual {
  int sensor = -1;
  double position_m = 0.0;
  double orientation_rad = 0.0;
};

class ActorSolver {
 public:
  // `marker_set` must be bound to `skeleton` (BindMarkerSet). With a
  // `fixed_world_from_root` the root never moves; without it the root is solved
  // and the marker set must carry a sensor on the torso, pelvis or legs
  // (FailedPrecondition otherwise: a hand-only rig cannot observe it).
  // A marker set with no such sensor needs `nominal_world_from_root` instead
  // (EstimateNominalRoot): the root is then solved with the root priors
  // towards it.
  static Result<ActorSolver> Create(const skeleton::Skeleton& skeleton, const skeleton::MarkerSet& marker_set,
                                    const std::optional<Rigid3>& fixed_world_from_root,
                                    const ActorIkOptions& options,
                                    const std::optional<Rigid3>& nominal_world_from_root = std::nullopt);
  // True when no marker-set sensor lies outside the arms (the root is unobservable).
  static bool RootUnobservable(const skeleton::Skeleton& skeleton, const skeleton::MarkerSet& marker_set);

  // A cold-start pose: the rest pose, its root the fixed one or placed so the
  // sensor nearest the root in the hierarchy sits where it was measured.
  ActorPose InitialPose(const std::vector<SensorGoal>& goals) const;
  // A cold start: body sensors first (hand backs, torso, ...), from
  // InitialPose, then every sensor; avoids the local minima a far-off rest
  // pose falls into when the fingertip sensors pull on the wrist from the start.
  ActorPose SolveCold(const std::vector<SensorGoal>& goals) const;
  // Solves one frame from `initial`.
  // `temporal`: apply temporal_prior_m_per_rad towards `initial` (a previous frame).
  ActorPose Solve(const std::vector<SensorGoal>& goals, const ActorPose& initial, int max_iterations,
                  bool temporal = true) const;
  // Sum of squared residuals (orientation scaled to metres) plus the rest priors.
  double Cost(const std::vector<SensorGoal>& goals, const ActorPose& pose) const;
  // Residual of every goal at `pose`.
  std::vector<SensorResidual> Residuals(const std::vector<SensorGoal>& goals, const ActorPose& pose) const;

  const skeleton::Skeleton& skeleton() const { return skeleton_; }
  const skeleton::MarkerSet& marker_set() const { return marker_set_; }
  const ActorIkOptions& options() const { return options_; }
  // Names of the joints whose angles the solver moves ("<Joint>" list).
  std::vector<std::string> SolvedJoints() const;

 private:
  struct Dof {
    int joint = -1;  // -1: root
    int axis = 0;    // root: 0-2 translation, 3-5 rotation; joints: local axis
    double prior = 0.0;
    int slot = 0;    // joints: position of `axis` in the joint's rotation order
    int depth = 0;   // DOFs before this one on every sensor chain through it (its row length in the factor)
    int row = 0;     // offset of its row (depth + 1 entries, the diagonal last) in the packed factor
    int chain = -1;  // a marker-set sensor whose chain holds it (chains_[chain][0..depth) are its couplings)
  };
  struct FkState;
  ActorPose SolveDense(const std::vector<SensorGoal>& goals, const ActorPose& initial, int max_iterations,
                       bool temporal) const;
  skeleton::Skeleton skeleton_;
  skeleton::MarkerSet marker_set_;
  std::optional<Rigid3> fixed_root_;
  std::optional<Rigid3> nominal_root_;  // hands-only rig: the root priors pull towards it
  ActorIkOptions options_;
  std::vector<Dof> dofs_;
  std::vector<double> sensor_weight_;  // per marker-set sensor
  // affects_[k][s]: DOF k moves sensor s (its joint is the sensor's segment or an ancestor).
  std::vector<std::vector<char>> affects_;
  // chains_[s]: the DOFs that move marker-set sensor s, ascending (root first, then ancestors before descendants).
  std::vector<std::vector<int>> chains_;
  int packed_size_ = 0;          // entries of the packed lower-triangular factor
  std::vector<int> fk_joints_;   // joints FK must visit (ancestors of some sensor), ascending
  std::vector<int> joint_dof_;   // per joint: its first DOF (-1: none), DOFs of a joint are consecutive
  double RootPriorCost(const ActorPose& pose) const;
};

// One tracker frame of a take, in the world frame.
struct TakeFrame {
  uint64_t frame = 0;
  int64_t host_time_ns = 0;
  std::vector<SensorGoal> goals;  // the sensors measured in this frame
};

// Hands-only rig: a plausible per-take root (Hips) pose from the data alone.
// The actor faces the hands: forward (horizontal, world z up) from the mean
// left-minus-right hand-back offset (forward = left x up) plus the mean
// hand-back -> fingertip direction of both hands; the hands' mean position is
// put where the skeleton's wrists are in a nominal manipulation pose (upper
// arms hanging, elbows at the sides, forearms 45 deg above horizontal: reach
// and height from the skeleton's shoulder, upper-arm and forearm offsets). FailedPrecondition
// when no hand sensor is measured in any frame.
Result<Rigid3> EstimateNominalRoot(const skeleton::Skeleton& skeleton, const skeleton::MarkerSet& marker_set,
                                   const std::vector<TakeFrame>& frames);

// The root the solver needs for this rig: none when a body sensor observes the root (nullopt), else
// EstimateNominalRoot. One rule for the stage, `closecap ik`, actor_calibration and `closecap actor-calibrate`.
Result<std::optional<Rigid3>> NominalRootIfUnobservable(const skeleton::Skeleton& skeleton,
                                                        const skeleton::MarkerSet& marker_set,
                                                        const std::vector<TakeFrame>& frames);

// Solves every frame in order, each warm-started from the previous solution (the recovery: see
// recovery_residual_m, recovery_gain_m, recovery_retry_frames).
std::vector<ActorPose> SolveTake(const ActorSolver& solver, const std::vector<TakeFrame>& frames);

// Marker-set sensor index for each rig station: a station whose role names a
// marker-set sensor drives it. InvalidArgument when two stations name the same
// sensor. Stations whose role is not a marker-set sensor (objects) are left out.
Result<std::map<int, int>> StationsToSensors(const std::map<int, std::string>& rig,
                                             const skeleton::MarkerSet& marker_set, const std::string& where);

// joints.csv: frame,host_time_ns,<Joint>_<x|y|z> for every free axis the
// solver moves (skeleton order), root_x,root_y,root_z,root_qw,root_qx,root_qy,root_qz.
std::string FormatJointsCsv(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                            const std::vector<ActorPose>& poses);

// Per-sensor residual statistics over a take.
struct SensorQa {
  std::string name;
  int station = 0;
  int samples = 0;
  double position_rms_m = 0, position_max_m = 0, orientation_rms_rad = 0, orientation_max_rad = 0;
  std::vector<double> position_m;  // per frame (NaN when the sensor was not measured)
};
std::vector<SensorQa> TakeQa(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                             const std::vector<ActorPose>& poses, const std::map<int, int>& station_of_sensor);
// Residual position error over time, one line per sensor.
std::string RenderResidualSvg(const std::vector<SensorQa>& qa, const std::vector<TakeFrame>& frames,
                              const std::string& title);

}  // namespace closecap::actor
