// Faults in the core: the plant's command watchdog, and a failed joint-1 actuator with the agent
// switching to the passive-active law — at rest (the arm stays on a Lemma 2.1 curve) and in
// motion (its joint-1 momentum is conserved, so it keeps turning).
#include <cmath>

#include <gtest/gtest.h>

#include "armada/core/closed_loop.hpp"
#include "armada/core/faults.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

// p1 = M11 q̇1 + M12 q̇2, the momentum conjugate to q1: with no torque on joint 1 (and no gravity
// in the horizontal plane) its rate is τ1 = 0, so it is a constant of the motion.
double joint1_momentum(const ArmModel& arm, const ArmState& s) { return mass_matrix(arm, s.q).row(0).dot(s.q_dot); }

TEST(CommandWatchdog, StaleAfterTheTimeoutInclusiveAndReleasedByAFreshCommand) {
  const SystemSpec spec = test::paper_case(0);
  CommandWatchdog dog(spec.arms, {.timeout_s = 0.005, .safe = SafeTorque::kDamping}, 1e-3);
  ASSERT_EQ(dog.timeout_steps(), 5);
  const ArmState moving{Vec2(0.1, 0.2), Vec2(0.5, -1.0)};
  const Vec2 command(3.0, 4.0);
  CommandWatchdog::Change change{};
  EXPECT_EQ(dog.filter(0, 105, 100, command, moving, &change), command);  // 5 steps old: still fresh
  EXPECT_EQ(change, CommandWatchdog::Change::kNone);
  const Vec2 safe = dog.filter(0, 106, 100, command, moving, &change);
  EXPECT_EQ(change, CommandWatchdog::Change::kEngaged);
  EXPECT_EQ(safe, Vec2(-600.0 * 0.5, 600.0 * 1.0));  // −K_D q̇ with the arm's own K_D
  (void)dog.filter(0, 107, 100, command, moving, &change);
  EXPECT_EQ(change, CommandWatchdog::Change::kNone);  // still engaged, not engaged again
  EXPECT_EQ(dog.filter(0, 108, 108, command, moving, &change), command);
  EXPECT_EQ(change, CommandWatchdog::Change::kReleased);
  EXPECT_EQ(dog.stats()[0].engagements, 1u);
  EXPECT_EQ(dog.stats()[0].safe_steps, 2u);
  EXPECT_EQ(dog.stats()[1].engagements, 0u);  // per arm

  CommandWatchdog zero(spec.arms, {.timeout_s = 0.005, .safe = SafeTorque::kZero}, 1e-3);
  EXPECT_EQ(zero.filter(0, 0, -1, command, moving), command);   // none yet, step 0: age 1
  EXPECT_EQ(zero.filter(0, 10, -1, command, moving), Vec2::Zero());  // none for 11 steps
}

TEST(CommandWatchdog, CoversACommandOutageExactlyAndTheFormationStillConverges) {
  SystemSpec spec = test::paper_case(1, 1e-3, 20.0);
  NetworkSpec::Override o;
  o.link = {LinkKind::kAgentToPlant, 2, 0};
  o.impairment.outages = {{2.0, 3.0}};  // arm 2's commands sent in [2 s, 3 s) are lost
  spec.network.overrides.push_back(o);
  bool checked_damping = false;
  const RunStats stats = simulate(spec, [&](const ClosedLoop& loop) {
    if (loop.step() == 2050) {  // the first step past the 50 ms timeout: damping only
      const ArmState& s = loop.states()[1];
      EXPECT_LT((loop.tau_applied()[1] + 600.0 * s.q_dot).norm(), 1e-12);
      EXPECT_GT(s.q_dot.norm(), 1e-6);  // the check is not vacuous: the arm is moving
      checked_damping = true;
    }
  });
  EXPECT_TRUE(checked_damping);
  ASSERT_EQ(stats.watchdog.size(), 4u);
  // The newest command is from step 1999; it is too old from step 2050 (age 51) to step 2999;
  // step 3000's command is delivered at once.
  EXPECT_EQ(stats.watchdog[1].engagements, 1u);
  EXPECT_EQ(stats.watchdog[1].safe_steps, 950u);
  EXPECT_EQ(stats.watchdog[0].safe_steps, 0u);
  EXPECT_TRUE(stats.converged);
}

TEST(CommandWatchdog, IdealLinksNeverEngageIt) {
  const RunStats stats = simulate(test::paper_case(1, 1e-3, 2.0));
  for (const WatchdogStats& w : stats.watchdog) EXPECT_EQ(w.engagements, 0u) << "arm " << w.arm_id;
}

TEST(ActuatorFault, AgentSwitchesToThePaLawAfterTheDetectionDelay) {
  const SystemSpec spec = test::paper_case(0);
  AgentCore agent(spec.arms[1], spec.network, 1e-3, {1, 3});
  agent.set_actuator_fault({.arm_id = 2, .t_s = 0.0, .detection_delay_s = 0.002});
  const ArmState s{spec.arms[1].initial.q, Vec2(0.3, -0.2)};
  const std::vector<IncidentEdge> edges = {{1, 0.4}, {3, 0.4}};
  auto command_at = [&](std::int64_t k) {
    agent.receive_state(k, s);
    agent.receive_neighbour(1, k, Vec2(0.0, 1.0));
    agent.receive_neighbour(3, k, Vec2(4.0, 2.0));
    return agent.command(k, edges);
  };
  EXPECT_NE(command_at(0)[0], 0.0);  // FA law until detection
  EXPECT_NE(command_at(1)[0], 0.0);
  EXPECT_EQ(command_at(2)[0], 0.0);  // PA law: nothing for joint 1
  EXPECT_NE(command_at(3)[1], 0.0);
}

TEST(ActuatorFault, AtRestTheArmStaysOnItsLemmaCurveAndTheFormationConverges) {
  SystemSpec spec = test::paper_case(1, 1e-3, 30.0);  // Case 1 with arm 2's joint 1 failing at t = 0
  spec.faults.actuators.push_back({.arm_id = 2, .t_s = 0.0});
  const PaLemmaCurve curve(spec.arms[1].model, spec.arms[1].initial.q);
  double worst_momentum = 0.0, worst_curve = 0.0;
  const RunStats stats = simulate(spec, [&](const ClosedLoop& loop) {
    const ArmState& s = loop.states()[1];
    EXPECT_EQ(loop.tau_applied()[1][0], 0.0);
    worst_momentum = std::max(worst_momentum, std::abs(joint1_momentum(spec.arms[1].model, s)));
    worst_curve = std::max(worst_curve, std::abs(s.q[0] - curve.q1_of(s.q[1])));
  });
  // Started at rest, p1 stays 0 up to rounding; the arm is on the curve up to RK4's error.
  EXPECT_LT(worst_momentum, 1e-12);
  EXPECT_LT(worst_curve, 1e-9);  // measured 3e-14; RK4 at 1 ms keeps it far below this
  EXPECT_TRUE(stats.converged);  // measured: settles at 17.4 s instead of 13.8 s
}

TEST(ActuatorFault, InMotionTheJoint1MomentumIsConservedAndTheArmKeepsTurning) {
  SystemSpec spec = test::paper_case(1, 1e-3, 40.0);
  spec.faults.actuators.push_back({.arm_id = 2, .t_s = 2.0});
  std::optional<double> p_at_fault;
  double worst_drift = 0.0;
  ArmState last{};
  (void)simulate(spec, [&](const ClosedLoop& loop) {
    const ArmState& s = loop.states()[1];
    last = s;
    if (loop.step() < 2000) return;
    const double p = joint1_momentum(spec.arms[1].model, s);
    if (!p_at_fault) p_at_fault = p;
    worst_drift = std::max(worst_drift, std::abs(p - *p_at_fault));
  });
  ASSERT_TRUE(p_at_fault.has_value());
  EXPECT_GT(std::abs(*p_at_fault), 1e-3);  // it was moving: measured 5.5e-3 kg m²/s
  // Conserved through 38 s of integration: RK4's error on a first integral, far below p itself.
  EXPECT_LT(worst_drift, 1e-9 * std::max(1.0, std::abs(*p_at_fault)) + 1e-10);
  // The elbow is damped to rest, but joint 1 keeps turning at p1 / M11: it never stops.
  const Mat2 m = mass_matrix(spec.arms[1].model, last.q);
  EXPECT_NEAR(last.q_dot[0], (*p_at_fault - m(0, 1) * last.q_dot[1]) / m(0, 0), 1e-9);
  EXPECT_GT(std::abs(last.q_dot[0]), 1e-4);
}

}  // namespace
}  // namespace armada::core
