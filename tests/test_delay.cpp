// The delay analysis's predictions against simulations on both sides of each boundary.
#include <gtest/gtest.h>

#include "armada/core/analysis.hpp"
#include "armada/core/closed_loop.hpp"
#include "armada/core/delay_analysis.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

DelayAnalysis analysis_of(const SystemSpec& spec) {
  const ReachResult reach = find_reachable_configuration(spec, spec.formations.front().edges, 1e-3, 1);
  EXPECT_TRUE(reach.reachable);
  return DelayAnalysis(spec, reach.q_solution);
}

// A run "behaves stably" when it converges within the horizon; "unstably" when it does not
// (with these gains an unstable loop diverges within a second or two).
bool converges(SystemSpec spec) { return simulate(spec).converged; }

TEST(DelayAnalysis, PaperCase1IsStableWithoutDelay) {
  const SystemSpec spec = test::paper_case(1);
  const DelayStability s = analysis_of(spec).evaluate(1e-3, 0, 0);
  EXPECT_LT(s.spectral_radius, 1.0);
  EXPECT_GT(s.structural_modes, 0);  // the formation's equilibrium set and the PA momentum
}

TEST(DelayAnalysis, PlantAgentDelayBoundaryHoldsInSimulation) {
  for (double period : {1e-3, 5e-4}) {
    SystemSpec spec = test::paper_case(1, period, 20.0);
    const int critical = analysis_of(spec).critical_own_delay(period, 8);
    ASSERT_GE(critical, 1) << period;
    ASSERT_LE(critical, 8) << period;
    // The plant → agent link carries the whole delay; one step less must converge.
    spec.network.plant_to_agent.delay_s = (critical - 1) * period;
    EXPECT_TRUE(converges(spec)) << "T = " << period << ", " << critical - 1 << " steps";
    spec.network.plant_to_agent.delay_s = critical * period;
    EXPECT_FALSE(converges(spec)) << "T = " << period << ", " << critical << " steps";
  }
}

TEST(DelayAnalysis, ControlPeriodBoundaryHoldsInSimulation) {
  const SystemSpec spec = test::paper_case(1);
  const double critical = analysis_of(spec).critical_period(16e-3);
  ASSERT_GT(critical, 1e-3);  // the paper's gains are stable at 1 kHz
  ASSERT_LT(critical, 16e-3);
  // 10 % either side: the linearisation is local, the runs start 0.1 m from the formation.
  EXPECT_TRUE(converges(test::paper_case(1, 0.9 * critical, 20.0)));
  EXPECT_FALSE(converges(test::paper_case(1, 1.1 * critical, 20.0)));
}

TEST(DelayAnalysis, NeighbourDelaysAreFarLessCritical) {
  SystemSpec spec = test::paper_case(1, 1e-3, 20.0);
  const DelayAnalysis lin = analysis_of(spec);
  EXPECT_TRUE(lin.evaluate(1e-3, 0, 50).stable());  // 50 ms on every neighbour link
  spec.network.neighbour.delay_s = 0.05;
  EXPECT_TRUE(converges(spec));
}

}  // namespace
}  // namespace armada::core
