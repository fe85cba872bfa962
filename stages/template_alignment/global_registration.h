// Global registration by feature correspondences and RANSAC (issue 16).
//
// What it decides: a handful of candidate poses target_from_source of one cloud
// in another, with no prior, from FPFH features alone. It does not refine or
// judge them: AlignTemplate refines every candidate with point-to-plane ICP and
// scores it on overlap-aware evidence (template_alignment.cpp, ScorePose).
//
// The recipe is Open3D's RANSAC (FIELD_NOTES.md, "Global registration"), which
// solves real partial scan pairs where PCL's SAC-IA and SampleConsensusPrerejective
// do not:
//   1. correspondences: every source feature's nearest target feature (L2 over
//      the 33 FPFH bins), kept only when mutual (the target feature's nearest
//      source feature is the same point) and, optionally, when the nearest is
//      clearly nearer than the second (Lowe's ratio test);
//   2. hypotheses: 3 correspondences drawn at random; cheap checks reject most
//      before any scoring: the three edge lengths agree in both clouds (a rigid
//      motion keeps lengths), the Kabsch pose maps each sample within the
//      inlier distance, and it turns each sample's normal onto its partner's;
//   3. each surviving hypothesis is scored by how many correspondences it maps
//      within the inlier distance (no nearest-neighbour search: cheap), the
//      loop stops when the best one is found with the requested confidence;
//   4. the best distinct hypotheses are refitted on their inliers (least squares).
//
// Determinism: the random draws come from std::mt19937 seeded with options.seed,
// mapped to indices by a plain modulo (std::uniform_int_distribution is not the
// same across standard libraries), and everything runs on one thread, so the
// same clouds and seed give the same poses on every platform. No global state:
// safe to call from several threads.
//
// This header uses Eigen/std types only; PCL stays in the .cpp.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/status.h"

namespace closecap {

// A downsampled cloud with unit normals and one FPFH signature per point.
struct FeatureCloud {
  std::vector<Eigen::Vector3f> points;
  std::vector<Eigen::Vector3f> normals;
  std::vector<std::array<float, 33>> features;
};

struct FeatureCorrespondence {
  int source = 0;
  int target = 0;
};

struct FeatureRansacOptions {
  // Keep a correspondence only when it is mutual (both points are each other's nearest feature).
  // When fewer than min_mutual correspondences are mutual, all one-way ones are used (a small
  // overlap of two scans can leave too few mutual pairs to draw from).
  bool mutual_filter = true;
  int min_mutual = 30;
  // Lowe's ratio test: keep when nearest / second-nearest feature distance <= this; 1 = off.
  double ratio = 1.0;
  // A correspondence is an inlier of a pose when the posed source point lies within this of its
  // target point (metres). Open3D's recipe: 1.5 x the feature voxel.
  double inlier_distance = 0.015;
  // Edge-length check: each of the sample's 3 edges, shorter / longer in the two clouds, >= this.
  double edge_similarity = 0.9;
  // Normal check: the pose turns each sample's source normal within this of its target normal
  // (degrees); 180 = off. Normals scatter by ~20 deg on noisy scans (PCA over a few voxels).
  double normal_angle_deg = 60.0;
  // Samples are refused when two of their points are nearer than this (metres): a degenerate
  // triangle fixes no rotation. Open3D uses none; 2 voxels costs nothing.
  double min_sample_distance = 0.02;
  int max_iterations = 100000;  // hypotheses drawn at most
  // Stop once the best hypothesis would have been drawn with this probability (standard RANSAC
  // bound from the best inlier ratio w: n = log(1 - p) / log(1 - w^3)) ...
  double confidence = 0.999;
  // ... but never before this many draws (a lucky early hypothesis on a few inliers must not stop
  // the search: w is then underestimated and the bound says "enough" too soon).
  int min_iterations = 1000;
  // Distinct hypotheses returned, best first: two are distinct when their poses differ by more
  // than distinct_deg or distinct_m. The caller refines and judges each (the best by inlier count is
  // not always right: a symmetric object gives several near-equal ones).
  int hypotheses = 5;
  double distinct_deg = 10.0;
  double distinct_m = 0.02;
  uint32_t seed = 1;

  Status Check() const;
};

struct RansacHypothesis {
  Mat4 target_from_source = Mat4::Identity();
  int inliers = 0;  // correspondences within inlier_distance after the least-squares refit
};

struct FeatureRansacResult {
  std::vector<RansacHypothesis> hypotheses;  // best first, distinct
  int correspondences = 0;
  bool mutual = false;  // the mutual filter's correspondences were used
  int iterations = 0;   // hypotheses drawn
  int checked = 0;      // hypotheses that passed the cheap checks and were scored
};

// Step 1: correspondences between source and target features (see the top of the file).
std::vector<FeatureCorrespondence> MatchFeatures(const FeatureCloud& source, const FeatureCloud& target,
                                                 const FeatureRansacOptions& options, bool* used_mutual = nullptr);

// Steps 1-4. Errors: bad options or clouds with fewer than 3 points or mismatched sizes. Finding no
// hypothesis is not an error (an empty list).
Result<FeatureRansacResult> FeatureRansac(const FeatureCloud& source, const FeatureCloud& target,
                                          const FeatureRansacOptions& options);

// Least-squares rigid motion (Kabsch/Umeyama without scale) mapping src[i] onto dst[i].
Mat4 FitRigid(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst);

}  // namespace closecap
