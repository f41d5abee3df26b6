// core::PlantCore, the plant's step shared by `armada sim` and armada-plant: which commands it
// takes, what an arm gets when its command is late (real time), and that stepping it by hand
// equals the in-process closed loop.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "armada/core/closed_loop.hpp"
#include "armada/core/plant_core.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

TEST(PlantCore, TakesEachStepsCommandOnceAndRefusesTheRest) {
  const SystemSpec spec = test::paper_case(1);
  PlantCore plant(spec);
  plant.begin_step(0);
  EXPECT_EQ(plant.receive_command(0, 1, Vec2(1, 1)), CommandOutcome::kStepAhead);
  EXPECT_EQ(plant.receive_command(0, 0, Vec2(kNan, 1)), CommandOutcome::kNonFinite);
  EXPECT_FALSE(plant.arrived(0));
  EXPECT_EQ(plant.receive_command(0, 0, Vec2(1, 2)), CommandOutcome::kAccepted);
  EXPECT_EQ(plant.receive_command(0, 0, Vec2(5, 5)), CommandOutcome::kRepeat);
  EXPECT_TRUE(plant.arrived(0));
  EXPECT_FALSE(plant.all_arrived());
  for (std::size_t i = 1; i < 4; ++i) EXPECT_EQ(plant.receive_command(i, 0, Vec2(1, 2)), CommandOutcome::kAccepted);
  EXPECT_TRUE(plant.all_arrived());
  EXPECT_TRUE(plant.all_fresh());  // lockstep: fresh on arrival (ideal links)
  plant.apply();
  EXPECT_EQ(plant.tau_applied()[0], Vec2(1, 2));     // the first valid one, not the repeat
  EXPECT_EQ(plant.tau_applied()[3], Vec2(0, 2));     // arm 4 is PA: no torque on joint 1
  EXPECT_EQ(plant.watchdog_stats()[0].invalid_commands, 1u);
  plant.advance();
  plant.begin_step(1);
  EXPECT_EQ(plant.receive_command(0, 0, Vec2(1, 2)), CommandOutcome::kRepeat);
  EXPECT_EQ(plant.receive_command(1, 1, Vec2(1, 2)), CommandOutcome::kAccepted);
  EXPECT_EQ(plant.receive_command(1, 0, Vec2(1, 2)), CommandOutcome::kStepBackwards);
}

TEST(PlantCore, HugeFiniteTorquesAreTheLawsAndAreApplied) {
  // A formation started far from its target asks for large torques; the plant must apply what
  // `armada sim` applies, so size alone never makes a command invalid.
  const SystemSpec spec = test::paper_case(0);
  PlantCore plant(spec);
  plant.begin_step(0);
  EXPECT_EQ(plant.receive_command(0, 0, Vec2(3e7, -2e8)), CommandOutcome::kAccepted);
  plant.apply();
  EXPECT_EQ(plant.tau_applied()[0], Vec2(3e7, -2e8));
}

TEST(PlantCore, RealTimeLatePolicyZeroCoastsAndHoldKeepsTheLastCommand) {
  const SystemSpec spec = test::paper_case(0);
  for (const LatePolicy policy : {LatePolicy::kZero, LatePolicy::kHold}) {
    PlantCore plant(spec, LinkClock::kWallClock, policy);
    plant.begin_step(0);
    for (std::size_t i = 0; i < 4; ++i) (void)plant.receive_command(i, 0, Vec2(1, 2), 1000);
    plant.apply(1000);
    plant.advance();
    plant.begin_step(1);  // arm 1 answers this tick, the others are late
    (void)plant.receive_command(0, 1, Vec2(3, 4), 2000);
    EXPECT_FALSE(plant.all_fresh());
    plant.apply(2000);
    EXPECT_EQ(plant.tau_applied()[0], Vec2(3, 4));
    EXPECT_EQ(plant.tau_applied()[1], policy == LatePolicy::kZero ? Vec2(0, 0) : Vec2(1, 2));
    EXPECT_EQ(plant.missing_commands_held(), 3u);
    // The late answer still comes in: used from now on, and counted late.
    EXPECT_EQ(plant.receive_command(1, 1, Vec2(5, 6), 2500), CommandOutcome::kAccepted);
    plant.advance();
    plant.begin_step(2);
    EXPECT_EQ(plant.receive_command(2, 1, Vec2(5, 6), 3000), CommandOutcome::kLate);
    EXPECT_EQ(plant.late_commands(), 1u);
  }
}

TEST(PlantCore, RealTimeMalformedAnswerGetsTheSafeTorqueNotAnOldCommand) {
  const SystemSpec spec = test::paper_case(0);
  PlantCore plant(spec, LinkClock::kWallClock, LatePolicy::kHold);
  plant.begin_step(0);
  for (std::size_t i = 0; i < 4; ++i) (void)plant.receive_command(i, 0, Vec2(1, 2), 1000);
  plant.apply(1000);
  plant.advance();
  plant.begin_step(1);
  EXPECT_EQ(plant.receive_command(0, 1, Vec2(kNan, 0), 2000), CommandOutcome::kNonFinite);
  plant.apply(2000);
  // The damping torque −K_D q̇ of the state it is in, not the held (1, 2).
  const Vec2 damping = -spec.arms[0].gains.kd * plant.states()[0].q_dot;
  EXPECT_EQ(plant.tau_applied()[0], damping);
  EXPECT_EQ(plant.tau_applied()[1], Vec2(1, 2));  // held: late, not malformed
}

TEST(PlantCore, RealTimeCommandIsFreshOnlyOnceItsEmulatedDelayHasPassed) {
  SystemSpec spec = test::paper_case(0);
  spec.network.agent_to_plant.delay_s = 0.0002;  // 200 µs on every agent → plant link
  PlantCore plant(spec, LinkClock::kWallClock);
  plant.begin_step(0);
  (void)plant.receive_command(0, 0, Vec2(1, 2), 1'000'000);
  EXPECT_TRUE(plant.arrived(0));
  plant.refresh(1'100'000);
  EXPECT_FALSE(plant.all_fresh());
  ASSERT_TRUE(plant.next_arrival().has_value());
  EXPECT_EQ(*plant.next_arrival(), 1'200'000);
  for (std::size_t i = 1; i < 4; ++i) (void)plant.receive_command(i, 0, Vec2(1, 2), 1'000'000);
  plant.refresh(1'200'000);
  EXPECT_TRUE(plant.all_fresh());
}

// An older step's command whose emulated delay has run out is delivered by refresh() even when
// its arm's own command for this step is not in: left in flight, it stayed the earliest
// next_arrival(), in the past, and the tick thread woke for it at once until the deadline.
TEST(PlantCore, RealTimeRefreshLeavesNoArrivalInThePast) {
  SystemSpec spec = test::paper_case(0);
  spec.network.agent_to_plant.delay_s = 0.002;  // two ticks on every agent → plant link
  PlantCore plant(spec, LinkClock::kWallClock);
  plant.begin_step(0);
  for (std::size_t i = 0; i < 4; ++i) (void)plant.receive_command(i, 0, Vec2(1, 2), 100'000);  // due at 2.1 ms
  plant.apply(600'000);
  plant.advance();
  plant.begin_step(1);
  plant.apply(1'600'000);
  plant.advance();
  plant.begin_step(2);  // no command of step 2 is in yet; step 0's fall due at 2.1 ms
  plant.refresh(2'200'000);
  const std::optional<std::int64_t> next = plant.next_arrival();
  EXPECT_TRUE(!next.has_value() || *next > 2'200'000) << *next;
}

// Stepped by hand with the agents' commands, PlantCore is the simulator's plant: same states,
// bit for bit (the distributed lockstep run relies on exactly this).
TEST(PlantCore, SteppedByHandEqualsTheClosedLoop) {
  const SystemSpec spec = test::paper_case(2);
  ClosedLoop loop(spec);
  PlantCore plant(spec);
  std::vector<AgentCore> agents;
  for (const ArmSpec& arm : spec.arms) agents.emplace_back(arm, spec.network, spec.control_period_s, all_neighbours(spec, arm.id));
  for (std::int64_t k = 0; k < 300; ++k) {
    plant.begin_step(k);
    std::vector<Vec2> p;
    for (std::size_t i = 0; i < agents.size(); ++i) {
      agents[i].receive_state(k, plant.states()[i]);
      p.push_back(agents[i].position(k));
    }
    for (std::size_t i = 0; i < agents.size(); ++i) {
      for (std::uint32_t j : all_neighbours(spec, spec.arms[i].id)) {
        agents[i].receive_neighbour(j, k, p[static_cast<std::size_t>(spec.index_of_id(j))]);
      }
    }
    for (std::size_t i = 0; i < agents.size(); ++i) {
      const auto edges = incident_edges(spec, spec.revision_at(spec.time_of_step(k)), spec.arms[i].id);
      ASSERT_EQ(plant.receive_command(i, k, agents[i].command(k, edges)), CommandOutcome::kAccepted);
    }
    plant.apply();
    loop.compute_commands();
    for (std::size_t i = 0; i < agents.size(); ++i) {
      ASSERT_EQ(plant.tau_applied()[i], loop.tau_applied()[i]) << "step " << k << " arm " << i;
    }
    plant.advance();
    loop.advance();
  }
  for (std::size_t i = 0; i < agents.size(); ++i) {
    EXPECT_EQ(plant.states()[i].q, loop.states()[i].q);
    EXPECT_EQ(plant.states()[i].q_dot, loop.states()[i].q_dot);
  }
}

}  // namespace
}  // namespace armada::core
