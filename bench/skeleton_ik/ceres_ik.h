// The skeleton_ik per-frame problem (actor_ik.h: sensor position and
// orientation residuals, rest priors, temporal prior towards the previous
// frame, root priors of a hands-only rig, joint limits) written for Ceres the
// way a user of Ceres would: automatic differentiation of a templated forward
// kinematics, one parameter block per moving joint (its free axes, bounded by
// the limits) plus one 6-vector for the root increment, Ceres' trust region.
// Bench only: the comparison point for the sparse solver (bench/skeleton_ik).
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "stages/skeleton_ik/actor_ik.h"

namespace closecap::actor::bench {

class CeresIk {
 public:
  // `nominal_root` as given to ActorSolver::Create (hands-only rig), `fixed_root` likewise.
  CeresIk(const skeleton::Skeleton& sk, const skeleton::MarkerSet& ms, const ActorIkOptions& options,
          const std::optional<Rigid3>& fixed_root, const std::optional<Rigid3>& nominal_root);
  ~CeresIk();
  // One frame from `initial` (the previous frame's solution), at most `max_iterations` Ceres iterations.
  // Every marker-set sensor must be in `goals` (the bench's takes have no gaps).
  ActorPose Solve(const std::vector<SensorGoal>& goals, const ActorPose& initial, int max_iterations);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace closecap::actor::bench
