// The stage's decision when an alignment result lies beyond the prior gate (issue 16).
//
// What it decides: which pose a take keeps for an object whose alignment result is farther from the
// marker prior than the gate (max_prior_deviation_m / _deg): prior ICP's pose, the global result
// (the marker moved on the object), or the prior itself. From what evidence: the confidence and
// fitness of the result and of prior ICP on the same scene, and whether prior ICP's pose lies
// within the gate. Not from the distance alone: a sensor re-attached between takes puts the right
// pose far from the prior, and only the scene can say so.
//
// The rule:
//   1. prior ICP within the gate, and confident or the global result not decisive: prior ICP (the
//      prior explains the scene at least as well as anything the global search could prove);
//   2. a decisive global result: confident, and prior ICP explains less than `max_prior_fitness_ratio`
//      (0.5) of what it explains: the marker moved; the take is flagged for review;
//   3. otherwise the prior as is (not confident).
// Why half: a right pose explains >= min_fitness (0.8) of the visible template; a marker prior off by
// a re-attachment (>= 15 mm / 20 deg on a 10-20 cm object) leaves it overlapping well under half,
// while a wrong global pick of a box-like object (its faces match at a flipped place) still leaves a
// right prior most of the view (measured: the re-attached s02 box, a confident 180 deg / 91 mm wrong
// RANSAC pose at fitness 0.84 against the prior's 0.74; the re-attached s01 bottle, 1.00 against 0.00).
#pragma once

namespace closecap {

enum class BeyondGate {
  kPriorIcp,     // prior ICP's pose, not confident
  kMarkerMoved,  // the global result: the marker moved on the object (flag for review)
  kPrior,        // the prior itself, not confident
};
const char* BeyondGateName(BeyondGate d);  // "prior_icp", "marker_moved", "prior"

struct GateEvidence {
  bool result_is_global = false;  // the result came from a global search, not from prior ICP
  bool result_confident = false;
  double result_fitness = 0.0;
  bool icp_within_gate = false;   // prior ICP ran from the prior and its pose lies within the gate
  bool icp_confident = false;
  double icp_fitness = 0.0;
};

BeyondGate DecideBeyondGate(const GateEvidence& e, double max_prior_fitness_ratio = 0.5);

}  // namespace closecap
