// The beyond-the-gate decision (see the header).
#include "stages/template_alignment/prior_decision.h"

namespace closecap {

const char* BeyondGateName(BeyondGate d) {
  switch (d) {
    case BeyondGate::kPriorIcp: return "prior_icp";
    case BeyondGate::kMarkerMoved: return "marker_moved";
    case BeyondGate::kPrior: return "prior";
  }
  return "?";
}

BeyondGate DecideBeyondGate(const GateEvidence& e, double max_prior_fitness_ratio) {
  const bool decisive = e.result_is_global && e.result_confident &&
                        e.icp_fitness < max_prior_fitness_ratio * e.result_fitness;
  if (e.icp_within_gate && (e.icp_confident || !decisive)) return BeyondGate::kPriorIcp;
  if (decisive) return BeyondGate::kMarkerMoved;
  return BeyondGate::kPrior;
}

}  // namespace closecap
