#include <cstring>
#include <numbers>

#include <gtest/gtest.h>

#include "armada/core/closed_loop.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

using test::paper_case;

TEST(ClosedLoop, PassiveJointNeverReceivesTorque) {
  const SystemSpec spec = paper_case(3, 1e-3, 0.5);
  ClosedLoop loop(spec);
  for (int k = 0; k < 500; ++k) {
    loop.compute_commands();
    for (int i = 1; i < 4; ++i) EXPECT_EQ(loop.tau_applied()[static_cast<std::size_t>(i)][0], 0.0);
    loop.advance();
  }
}

TEST(ClosedLoop, LyapunovFunctionDecreasesAsSampledDataVanishes) {
  // U̇ = −K_D‖ξ‖² holds for the continuous law; with a zero-order hold U can rise by a term that
  // vanishes with the period. At T = 0.1 ms the rise must be negligible against U(0) ≈ 9.8.
  const RunStats fine = simulate(paper_case(1, 1e-4, 2.0));
  ASSERT_TRUE(fine.lyapunov_applicable);
  EXPECT_TRUE(fine.lyapunov_monotone) << "max increase " << fine.lyapunov_max_increase;
  EXPECT_TRUE(fine.potential_monotone);
  EXPECT_LT(fine.potential_final, 0.5 * fine.potential_initial);
  const RunStats coarse = simulate(paper_case(1, 1e-3, 2.0));
  const RunStats half = simulate(paper_case(1, 5e-4, 2.0));
  // The hold error in U shrinks faster than linearly in T (measured ≈ T⁴).
  EXPECT_LT(half.lyapunov_max_increase, 0.25 * coarse.lyapunov_max_increase);
}

TEST(ClosedLoop, PaArmStaysOnItsLemmaCurve) {
  const RunStats stats = simulate(paper_case(3, 1e-3, 5.0));
  for (int i = 1; i < 4; ++i) {
    ASSERT_TRUE(stats.arms[static_cast<std::size_t>(i)].lemma_deviation_max_rad.has_value());
    // Only integration error moves it off the curve: RK4 at 0.25 ms keeps it ≪ 1e-9 rad.
    EXPECT_LT(*stats.arms[static_cast<std::size_t>(i)].lemma_deviation_max_rad, 1e-9);
  }
  EXPECT_FALSE(stats.arms[0].lemma_deviation_max_rad.has_value());
}

TEST(ClosedLoop, RebuiltJoint1GivesTheSameRunAsTheEncoder) {
  SystemSpec with_encoder = paper_case(1, 1e-3, 5.0);
  SystemSpec without = with_encoder;
  without.arms[3].joint1_encoder = false;
  const RunStats a = simulate(with_encoder);
  const RunStats b = simulate(without);
  // q1 rebuilt by Lemma 2.1 differs from the true q1 by the integration error (< 1e-9 rad).
  EXPECT_LT((a.arms[3].final_state.q - b.arms[3].final_state.q).norm(), 1e-8);
  EXPECT_LT((a.arms[0].p_world_ee_final - b.arms[0].p_world_ee_final).norm(), 1e-8);
}

TEST(ClosedLoop, RepeatedRunsAreBitIdentical) {
  const SystemSpec spec = paper_case(2, 1e-3, 3.0);
  const RunStats a = simulate(spec);
  const RunStats b = simulate(spec);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(std::memcmp(a.arms[i].final_state.q.data(), b.arms[i].final_state.q.data(), 16), 0);
    EXPECT_EQ(std::memcmp(a.arms[i].final_state.q_dot.data(), b.arms[i].final_state.q_dot.data(), 16), 0);
  }
}

TEST(ClosedLoop, FormationChangeIsFollowed) {
  SystemSpec spec = paper_case(1, 1e-3, 40.0);
  FormationRevision bigger = spec.formations.front();
  bigger.revision = 2;
  bigger.t_effective_s = 20.0;
  for (Edge& e : bigger.edges) e.distance_m *= 1.25;
  spec.formations.push_back(bigger);
  const RunStats stats = simulate(spec);
  ASSERT_EQ(stats.revisions.size(), 2u);
  EXPECT_TRUE(stats.revisions[0].converged);
  EXPECT_TRUE(stats.revisions[1].converged);
  EXPECT_GT(*stats.revisions[1].settle_time_s, 20.0);
  for (const EdgeStats& e : stats.edges) EXPECT_NEAR(e.distance_final_m, e.edge.distance_m, 1e-3);
}

}  // namespace
}  // namespace armada::core
