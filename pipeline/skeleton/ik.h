// Damped-least-squares inverse kinematics over a chosen set of joint axes.
// Used by the motion generator to place the hand at grasp poses and by tests;
// it is small and numeric (finite-difference Jacobian) because the chains are
// short (an arm + spine is ~12 axes) and FK costs a few microseconds.
#pragma once

#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/skeleton/skeleton.h"
#include "pipeline/status.h"

namespace closecap::skeleton {

struct IkOptions {
  // Gauss-Newton iterations at most.
  int max_iterations = 200;
  // Damping lambda of the least-squares step (metres); larger = slower but steadier.
  double damping = 0.02;
  // Stop when the position error of every goal is below this (metres)...
  double position_tolerance_m = 1e-5;
  // ...and the rotation error below this (radians).
  double rotation_tolerance_rad = 1e-4;
  // Metres of position error worth one radian of rotation error.
  double metres_per_radian = 0.1;
  Status Check() const;
};

// One free axis the solver may move; `weight` > 0 scales how readily it moves.
struct IkDof {
  int joint = -1;
  int axis = 0;  // 0 = x, 1 = y, 2 = z (local joint axis, see skeleton.h)
  double weight = 1.0;
};

// Bring `joint` (the point `joint_from_point`) to `world_from_target`.
struct IkGoal {
  int joint = -1;
  Rigid3 world_from_target;
  Rigid3 joint_from_point;     // identity = the joint frame itself
  bool use_rotation = true;    // false: position only
  double weight = 1.0;
};

struct IkResult {
  JointAngles angles;
  double position_error_m = 0.0;   // worst goal after solving
  double rotation_error_rad = 0.0;
  int iterations = 0;
  bool converged = false;
};

// Every free axis (max > min) of the named joints, weight 1.
Result<std::vector<IkDof>> FreeDofs(const Skeleton& skeleton, const std::vector<std::string>& joint_names);

// Solves from `initial` (clamped to limits first); the result always respects
// the limits. Not converging is not an error: check IkResult::converged and the
// residuals (a target out of reach ends at the closest reachable pose).
Result<IkResult> SolveIk(const Skeleton& skeleton, const Rigid3& world_from_root, const JointAngles& initial,
                         const std::vector<IkDof>& dofs, const std::vector<IkGoal>& goals,
                         const IkOptions& options = {});

}  // namespace closecap::skeleton
