// DecideBeyondGate (stages/template_alignment/prior_decision.h) on the cases the sample sessions
// produced (figures from their qa.json, 2026-12-20) and on the edges of its rule.
#include <gtest/gtest.h>

#include "stages/template_alignment/prior_decision.h"

namespace closecap {
namespace {

GateEvidence Evidence(bool global, bool confident, double fitness, bool icp_within, bool icp_confident,
                      double icp_fitness) {
  GateEvidence e;
  e.result_is_global = global;
  e.result_confident = confident;
  e.result_fitness = fitness;
  e.icp_within_gate = icp_within;
  e.icp_confident = icp_confident;
  e.icp_fitness = icp_fitness;
  return e;
}

TEST(PriorDecision, ReattachedBottleIsRecoveredAndFlagged) {
  // s01 t03: the bottle's sensor was stuck back elsewhere; prior ICP matches nothing (0.000), RANSAC 1.000.
  EXPECT_EQ(DecideBeyondGate(Evidence(true, true, 1.0, false, false, 0.0)), BeyondGate::kMarkerMoved);
}

TEST(PriorDecision, ConfidentWrongGlobalPickOfABoxIsRefused) {
  // s02 t03: RANSAC's confident pose is 180 deg / 91 mm off (fitness 0.841); prior ICP explains 0.736.
  EXPECT_EQ(DecideBeyondGate(Evidence(true, true, 0.841, false, false, 0.736)), BeyondGate::kPrior);
}

TEST(PriorDecision, PriorIcpWithinTheGateWinsUnlessTheGlobalResultIsDecisive) {
  // A confident global result far away, prior ICP within the gate explaining most of it: prior ICP.
  EXPECT_EQ(DecideBeyondGate(Evidence(true, true, 0.95, true, false, 0.70)), BeyondGate::kPriorIcp);
  // Prior ICP confident within the gate always wins.
  EXPECT_EQ(DecideBeyondGate(Evidence(true, true, 1.0, true, true, 0.10)), BeyondGate::kPriorIcp);
  // Decisive (prior ICP < half of it) beats prior ICP that is not confident.
  EXPECT_EQ(DecideBeyondGate(Evidence(true, true, 0.95, true, false, 0.40)), BeyondGate::kMarkerMoved);
}

TEST(PriorDecision, NothingConfidentKeepsThePrior) {
  EXPECT_EQ(DecideBeyondGate(Evidence(true, false, 0.9, false, false, 0.1)), BeyondGate::kPrior);
  // Prior ICP itself beyond the gate (no global result): the prior as is.
  EXPECT_EQ(DecideBeyondGate(Evidence(false, true, 0.9, false, true, 0.9)), BeyondGate::kPrior);
  // The ratio is the rule's: at exactly half it is not decisive.
  EXPECT_EQ(DecideBeyondGate(Evidence(true, true, 0.8, false, false, 0.4)), BeyondGate::kPrior);
  EXPECT_EQ(DecideBeyondGate(Evidence(true, true, 0.8, false, false, 0.399)), BeyondGate::kMarkerMoved);
  EXPECT_STREQ(BeyondGateName(BeyondGate::kMarkerMoved), "marker_moved");
}

}  // namespace
}  // namespace closecap
