// What a solved take becomes on disk, shared by the skeleton_ik stage and `closecap ik`: the tracker rate, the
// solve's QA (the keys both write; each caller adds where its input came from) and the files joints.csv,
// motion.bvh, qa.json, skeleton.yaml and qa.svg.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "stages/skeleton_ik/actor_ik.h"

namespace closecap::actor {

// Frames per second from the frame counter and host times; 240 when the take cannot tell (one frame).
double TrackerRateHz(const std::vector<TakeFrame>& frames);

// frames, rate_hz, skeleton, marker_set, solved_joints, mean/max iterations, max_limit_violation_deg, worst
// residuals, per-sensor residuals ("sensors") and, with a hands-only rig, nominal_root.
nlohmann::json SolveQaJson(const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                           const std::vector<ActorPose>& poses, const std::vector<SensorQa>& qa, double rate_hz,
                           const std::optional<Rigid3>& nominal_root);

// Writes dir/joints.csv, motion.bvh (z-up world turned y-up, at rate_hz), qa.json (`qa_json`), skeleton.yaml
// (`skeleton_text`: the skeleton the angles refer to, so the output is self-contained) and qa.svg (the residuals
// over time, titled `svg_title`), each atomically.
Status WriteSolvedTake(const std::filesystem::path& dir, const ActorSolver& solver, const std::vector<TakeFrame>& frames,
                       const std::vector<ActorPose>& poses, const std::vector<SensorQa>& qa, double rate_hz,
                       const nlohmann::json& qa_json, const std::string& skeleton_text, const std::string& svg_title);

}  // namespace closecap::actor
