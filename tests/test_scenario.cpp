#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "armada/core/analysis.hpp"
#include "armada/core/closed_loop.hpp"
#include "armada/io/generate.hpp"
#include "armada/io/scenario.hpp"

namespace armada::io {
namespace {

std::string source_path(const std::string& relative) {
  return std::string(ARMADA_SOURCE_DIR) + "/" + relative;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

const std::string& case1_text() {
  static const std::string text = read_file(source_path("scenarios/paper-case1.txtpb"));
  return text;
}

// Case 1 with one textual substitution; the substitution must apply.
std::string case1_with(const std::string& from, const std::string& to) {
  std::string text = case1_text();
  const auto pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) text.replace(pos, from.size(), to);
  return text;
}

// Asserts parsing fails with a single-line message containing `needle`.
void expect_rejected(const std::string& text, const std::string& needle) {
  try {
    (void)parse_scenario(text, "test.txtpb");
    ADD_FAILURE() << "accepted; expected an error containing: " << needle;
  } catch (const ScenarioError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(needle), std::string::npos) << message;
    EXPECT_EQ(message.find('\n'), std::string::npos) << "not one line: " << message;
    EXPECT_EQ(message.rfind("test.txtpb: ", 0), 0u) << "does not name the file: " << message;
  }
}

TEST(Scenario, PaperCase1LoadsAsSectionVGivesIt) {
  const LoadedScenario s = load_scenario(source_path("scenarios/paper-case1.txtpb"));
  ASSERT_EQ(s.spec.arm_count(), 4);
  EXPECT_EQ(s.spec.arms[3].actuation, core::Actuation::kPassiveActive);
  EXPECT_EQ(s.spec.arms[2].actuation, core::Actuation::kFullyActuated);
  EXPECT_DOUBLE_EQ(s.spec.arms[0].model.inertia().alpha1, 3.15);
  EXPECT_EQ(s.spec.arms[2].model.p_world_base, core::Vec2(5.0, 3.0));
  EXPECT_DOUBLE_EQ(s.spec.arms[0].gains.kp, 800.0);
  EXPECT_DOUBLE_EQ(s.spec.arms[0].gains.kd, 600.0);
  ASSERT_EQ(s.spec.formations.size(), 1u);
  EXPECT_EQ(s.spec.formations[0].edges.size(), 5u);
  EXPECT_TRUE(s.warnings.empty());
}

TEST(Scenario, EveryShippedScenarioLoads) {
  for (const char* name : {"paper-case1", "paper-case2", "paper-case3", "paper-case1-resize",
                           "triangle3", "hexa6-mixed"}) {
    EXPECT_NO_THROW((void)load_scenario(source_path(std::string("scenarios/") + name + ".txtpb")))
        << name;
  }
}

TEST(Scenario, ShapePointsGiveTheDistances) {
  const LoadedScenario s = load_scenario(source_path("scenarios/triangle3.txtpb"));
  for (const core::Edge& e : s.spec.formations[0].edges) {
    EXPECT_NEAR(e.distance_m, 0.5, 1e-12);  // unit equilateral triangle × scale 0.5
  }
}

TEST(Scenario, DefaultsAreThePapers) {
  // No link parameters, gains or timing at all: the paper's arm, K_P = 800, K_D = 600, 1 ms.
  const std::string text = R"(
    arms { id: 1 actuation: FULLY_ACTUATED base { x: 0 y: 0 } q0_rad: [-1.5707963267948966, 1.0471975511965976] }
    arms { id: 2 actuation: FULLY_ACTUATED base { x: 5 y: 0 } q0_rad: [0.5235987755982988, 1.0471975511965976] }
    formation { edges { tail: 1 head: 2 distance_m: 0.4 } })";
  const LoadedScenario s = parse_scenario(text, "defaults");
  EXPECT_DOUBLE_EQ(s.spec.arms[1].model.link2.inertia_kg_m2, 0.1875);
  EXPECT_DOUBLE_EQ(s.spec.arms[1].gains.kd, 600.0);
  EXPECT_DOUBLE_EQ(s.spec.control_period_s, 1e-3);
}

TEST(ScenarioValidation, UnknownArmInEdge) {
  expect_rejected(case1_with("tail: 3 head: 4", "tail: 3 head: 9"), "names unknown arm 9");
}

TEST(ScenarioValidation, DuplicateArmId) {
  expect_rejected(case1_with("arms { id: 2", "arms { id: 1"), "duplicate arm id 1");
}

TEST(ScenarioValidation, NonPositiveMassAndLength) {
  expect_rejected(case1_with("default_link1 { mass_kg: 1.2", "default_link1 { mass_kg: 0"),
                  "link1 mass_kg must be in (0, 1e6]");
  expect_rejected(case1_with("length_m: 1.5 com_distance_m: 0.75 }\ngains",
                             "length_m: -1.5 com_distance_m: 0.75 }\ngains"),
                  "link2 length_m must be in (0, 1000]");
  // Finite but absurd: the dynamics would overflow into NaN instead of failing visibly.
  expect_rejected(case1_with("default_link1 { mass_kg: 1.2", "default_link1 { mass_kg: 1e300"),
                  "link1 mass_kg must be in (0, 1e6]");
  expect_rejected(case1_with("gains { kp: 800", "gains { kp: 1e300"), "gain kp must be in (0, 1e9]");
}

TEST(ScenarioValidation, NonRigidGraph) {
  expect_rejected(case1_with("edges { tail: 1 head: 3 distance_m: 0.565685424949238 }", ""),
                  "graph is not rigid");
}

TEST(ScenarioValidation, UnreachableDistances) {
  expect_rejected(case1_with("tail: 1 head: 2 distance_m: 0.4", "tail: 1 head: 2 distance_m: 12"),
                  "unreachable");
  // Each edge alone is within the workspaces, but 0.4 + 0.4 < 2.0 breaks the triangle
  // inequality on (1, 2, 3): only the joint-space search can tell.
  expect_rejected(case1_with("tail: 1 head: 3 distance_m: 0.565685424949238", "tail: 1 head: 3 distance_m: 2.0"),
                  "no configuration within the arms' workspaces realises the distances");
}

// Found by the fuzzer: hexa6-mixed with arm 3's q2 at 81.459 rad (13 turns). The formation is
// reachable, but from most random starts Levenberg–Marquardt crawls along a curved valley (cost
// 2.28 -> 2.15 in 270 iterations) until the 300-iteration limit: 23 such starts made one load
// 1.2 s under the fuzzer's sanitizers, and a few revisions of 8 arms over its 10 s limit.
std::string hexa6_crawling(const std::string& schedule = "") {
  std::string text = read_file(source_path("scenarios/hexa6-mixed.txtpb"));
  const std::string from = "q0_rad: [0.287069, 1.459190]";
  EXPECT_NE(text.find(from), std::string::npos);
  if (text.find(from) != std::string::npos) text.replace(text.find(from), from.size(), "q0_rad: [0.287069, 81.459190]");
  return text + schedule;
}

TEST(ScenarioReach, AStartThatCrawlsIsLeftForTheNextOne) {
  const core::SystemSpec spec = parse_scenario(hexa6_crawling(), "crawl.txtpb", {.check_reachability = false}).spec;
  const core::ReachResult reach = core::find_reachable_configuration(
      spec, spec.formations.front().edges, spec.tolerance_m, 1);  // the loader's seed when none is given
  EXPECT_TRUE(reach.reachable) << reach.reason;
  // Without the rule that leaves a start gaining under 5 % in 20 iterations: 23 starts, 6,464
  // iterations; with it 1,868. 3,000 is the bound: a regression to the old crawl fails it, a change
  // of the search's arithmetic (another start converging) does not.
  EXPECT_LT(reach.iterations, 3000) << reach.starts << " starts, " << reach.iterations << " iterations";
}

// The loader searches a scheduled revision first from the solution found for the one before: for
// the crawling formation grown by 2 %, one start instead of the many a search from q(0) needs.
TEST(ScenarioReach, AScheduledRevisionIsSearchedFirstFromThePreviousSolution) {
  const core::SystemSpec spec = parse_scenario(hexa6_crawling("schedule { t_s: 10 scale: 1.02 }\n"), "crawl.txtpb",
                                               {.check_reachability = false}).spec;
  ASSERT_EQ(spec.formations.size(), 2u);
  const core::ReachResult first = core::find_reachable_configuration(spec, spec.formations[0].edges, spec.tolerance_m, 1);
  ASSERT_TRUE(first.reachable);
  const core::ReachResult cold = core::find_reachable_configuration(spec, spec.formations[1].edges, spec.tolerance_m, 1);
  const core::ReachResult warm =
      core::find_reachable_configuration(spec, spec.formations[1].edges, spec.tolerance_m, 1, first.q_solution);
  EXPECT_TRUE(warm.reachable);
  EXPECT_EQ(warm.starts, 1);
  EXPECT_GT(cold.starts, 1);  // the control: from q(0) the first start does not find it
  // And the loader itself passes the solution on: the scenario loads (both revisions searched).
  EXPECT_NO_THROW((void)parse_scenario(hexa6_crawling("schedule { t_s: 10 scale: 1.02 }\n"), "crawl.txtpb"));
}

TEST(ScenarioValidation, PaNotAtRestRefusedUnlessAllowed) {
  const std::string moving = case1_with("q0_rad: [-1.5707963267948966, -1.0471975511965976] }",
                                        "q0_rad: [-1.5707963267948966, -1.0471975511965976] "
                                        "q_dot0_rad_s: [0.1, 0] }");
  expect_rejected(moving, "does not start at rest (Assumption 1)");
  EXPECT_NO_THROW((void)parse_scenario(moving + "\nallow_pa_not_at_rest: true\n", "allowed"));
}

TEST(ScenarioValidation, SingularStart) {
  expect_rejected(case1_with("q0_rad: [0.5235987755982988, 1.0471975511965976]",
                             "q0_rad: [0.5235987755982988, 0]"),
                  "starts singular (q2 = kπ, Assumption A1)");
  // With q1 = −π/2, J̄ is axis-aligned (J̄1·J̄2 = 0) at q2 = −1.2501481759 (found by bisection).
  expect_rejected(case1_with("q0_rad: [-1.5707963267948966, -1.0471975511965976]",
                             "q0_rad: [-1.5707963267948966, -1.2501481759]"),
                  "starts at a singular point of J̄");
}

// Finite but far outside any manipulator: the numbers would overflow or lose their digits.
TEST(ScenarioValidation, PositionsAnglesAndRatesOutsideAnyArm) {
  expect_rejected(case1_with("base { x: 5 y: 3 }", "base { x: 1e300 y: 3 }"), "arm 3: base coordinates must be within ±1e6 m");
  expect_rejected(case1_with("q0_rad: [-1.5707963267948966, -1.0471975511965976]", "q0_rad: [1e300, -1.0471975511965976]"),
                  "q0_rad must be within ±1000 rad");
  expect_rejected(case1_with("q0_rad: [-1.5707963267948966, -1.0471975511965976]",
                             "q0_rad: [-1.5707963267948966, -1.0471975511965976] q_dot0_rad_s: [1e300, 0]"),
                  "q_dot0_rad_s must be within ±1000 rad/s");
}

TEST(ScenarioValidation, NonFiniteNumber) {
  expect_rejected(case1_with("base { x: 5 y: 3 }", "base { x: nan y: 3 }"), "arms[2].base.x is not a finite number");
  expect_rejected(case1_with("gains { kp: 800", "gains { kp: inf"), "gains.kp is not a finite number");
}

TEST(ScenarioValidation, UnknownFieldAndSyntax) {
  expect_rejected(case1_with("gains { kp: 800", "gains { k_p: 800"), "k_p");
  expect_rejected(case1_with("gains { kp: 800", "gains { kp: 800 }}"), "line ");
}

TEST(ScenarioValidation, BadTimingAndSchedule) {
  expect_rejected(case1_with("control_period_s: 0.001", "control_period_s: 0"),
                  "timing.control_period_s is 0 s: must be in [1e-06, 1] s");
  // Below 1 µs step counts and nanosecond clocks overflow; above 1 s a held torque controls nothing.
  expect_rejected(case1_with("control_period_s: 0.001", "control_period_s: 1e-300"), "must be in [1e-06, 1] s");
  expect_rejected(case1_with("control_period_s: 0.001", "control_period_s: 1e300"), "must be in [1e-06, 1] s");
  expect_rejected(case1_with("duration_s: 20", "duration_s: 0.0004"),
                  "the duration 0.0004 s is shorter than one control period (0.001 s): the run would take no step");
  // A tolerance near a desired distance would call a collapsed formation converged.
  expect_rejected(case1_with("convergence_tolerance_m: 0.001", "convergence_tolerance_m: 1e300"),
                  "convergence_tolerance_m = 1e+300 m is not below a tenth of the desired distance");
  expect_rejected(case1_text() + "\nschedule { t_s: 50 scale: 2 }\n", "is not inside the run");
  expect_rejected(case1_text() + "\nschedule { t_s: 5 }\n", "changes nothing");
}

TEST(ScenarioValidation, BadNetwork) {
  expect_rejected(case1_text() + "\nnetwork { neighbour { loss: 1.5 } }\n", "network.neighbour loss must be in [0, 1]");
  expect_rejected(case1_text() + "\nnetwork { plant_to_agent { delay_s: -0.001 } }\n",
                  "network.plant_to_agent delay_s must be in [0, 1e6] s");
  expect_rejected(case1_text() + "\nnetwork { neighbour { delay_s: 1e16 } }\n", "network.neighbour delay_s must be in [0, 1e6] s");
  expect_rejected(case1_text() + "\nnetwork { neighbour { jitter_s: 0.001 } }\n", "no jitter distribution");
  expect_rejected(case1_text() + "\nnetwork { links { kind: NEIGHBOUR from: 1 to: 9 } }\n",
                  "network.links[0] must join two different known arms");
  expect_rejected(case1_text() + "\nnetwork { stale_policy: DROP_AFTER_TIMEOUT }\n", "needs stale_timeout_s in (0, 1e6] s");
  expect_rejected(case1_text() + "\nnetwork { stale_policy: DROP_AFTER_TIMEOUT stale_timeout_s: 1e300 }\n",
                  "needs stale_timeout_s in (0, 1e6] s");
  expect_rejected(case1_text() + "\nnetwork { neighbour { outages { t_start_s: 2 t_end_s: 1 } } }\n",
                  "outage [2, 1) is empty or negative");
  // Fields that would do nothing where they are: refused, not ignored.
  expect_rejected(case1_text() + "\nnetwork { neighbour { jitter: EXPONENTIAL } }\n",
                  "network.neighbour has a jitter distribution but no jitter_s");
  expect_rejected(case1_text() + "\nnetwork { links { kind: NEIGHBOUR from: 2 to: 4 impairment { loss: 0.5 } } }\n",
                  "network.links[0] agent 2 -> agent 4 is not an edge of any formation revision");
  expect_rejected(case1_text() + "\nnetwork { links { kind: NEIGHBOUR from: 1 to: 2 impairment { loss: 0.5 } } "
                                 "links { kind: NEIGHBOUR from: 1 to: 2 impairment { loss: 0.1 } } }\n",
                  "network.links[1] overrides agent 1 -> agent 2 again (network.links[0] did)");
  expect_rejected(case1_text() + "\nnetwork { links { kind: PLANT_TO_AGENT from: 2 to: 3 } }\n",
                  "PLANT_TO_AGENT takes no from");
  expect_rejected(case1_text() + "\nnetwork { links { kind: AGENT_TO_PLANT from: 2 to: 3 } }\n",
                  "AGENT_TO_PLANT takes no to");
  expect_rejected(case1_text() + "\nnetwork { stale_timeout_s: 0.1 }\n",
                  "network.stale_timeout_s applies to stale_policy DROP_AFTER_TIMEOUT only");
  // Both directions of an edge may be overridden, each once.
  EXPECT_NO_THROW(parse_scenario(case1_text() + "\nnetwork { links { kind: NEIGHBOUR from: 1 to: 2 impairment { loss: 0.5 } } "
                                                "links { kind: NEIGHBOUR from: 2 to: 1 impairment { loss: 0.5 } } }\n",
                                 "both.txtpb"));
}

// An outage that starts after the run has ended cuts nothing: a warning, as a late fault gets
// (a --duration shorter than the file's is the usual cause). One within the run gets none.
TEST(ScenarioValidation, AnOutageAfterTheRunEndsIsWarnedOf) {
  const LoadedScenario late = parse_scenario(
      case1_text() + "\nnetwork { links { kind: AGENT_TO_PLANT from: 2 impairment { outages { t_start_s: 30 t_end_s: 31 } } } "
                     "neighbour { outages { t_start_s: 1 t_end_s: 2 } } }\n",
      "late.txtpb", {.check_reachability = false});
  ASSERT_EQ(late.warnings.size(), 1u);
  EXPECT_EQ(late.warnings[0], "network link agent 2 -> plant outage [30, 31) starts after the run ends (20 s): it cuts nothing");
  const LoadedScenario within = parse_scenario(
      case1_text() + "\nnetwork { neighbour { outages { t_start_s: 19.5 t_end_s: 40 } } }\n", "within.txtpb",
      {.check_reachability = false});
  EXPECT_TRUE(within.warnings.empty());
}

TEST(ScenarioValidation, BadFaults) {
  const auto with = [](const std::string& faults) { return case1_text() + "\nfaults { " + faults + " }\n"; };
  expect_rejected(with("actuators { arm: 4 t_s: 1 }"), "arm 4 is PASSIVE_ACTIVE: its joint 1 has no actuator to fail");
  expect_rejected(with("actuators { arm: 9 t_s: 1 }"), "faults.actuators[0] names unknown arm 9");
  expect_rejected(with("actuators { arm: 1 t_s: 1 } actuators { arm: 1 t_s: 2 }"), "arm 1 already has a fault");
  expect_rejected(with("actuators { arm: 1 t_s: -1 }"), "t_s must be >= 0");
  expect_rejected(with("actuators { arm: 1 t_s: 1 detection_delay_s: -0.1 }"), "detection_delay_s must be in [0, 1e6] s");
  expect_rejected(with("actuators { arm: 1 t_s: 1 detection_delay_s: 1e300 }"), "detection_delay_s must be in [0, 1e6] s");
  expect_rejected(with("processes { arm: 1 t_s: 1 }"), "needs kind KILL_AGENT or KILL_COORDINATOR");
  expect_rejected(with("processes { kind: KILL_AGENT arm: 7 t_s: 1 }"), "names unknown arm 7");
  expect_rejected(with("processes { kind: KILL_AGENT arm: 1 t_s: 25 }"), "t_s must be inside the run, in (0, 20)");
  expect_rejected(with("processes { kind: KILL_COORDINATOR arm: 2 t_s: 1 }"), "KILL_COORDINATOR takes no arm");
  expect_rejected(with("processes { kind: KILL_AGENT arm: 1 t_s: 1 restart_after_s: -2 }"), "restart_after_s must be in [0, 1e6] s");
  expect_rejected(with("processes { kind: KILL_AGENT arm: 1 t_s: 1 restart_after_s: 1e300 }"), "restart_after_s must be in [0, 1e6] s");
  // A process is killed only while it runs, and each one's kills come in time order.
  expect_rejected(with("processes { kind: KILL_AGENT arm: 1 t_s: 1 } processes { kind: KILL_AGENT arm: 1 t_s: 1 }"),
                  "faults.processes[1]: agent 1 is killed at t = 1 s while down from a kill at 1 s that is never restarted");
  expect_rejected(with("processes { kind: KILL_AGENT arm: 1 t_s: 1 restart_after_s: 2 } processes { kind: KILL_AGENT arm: 1 t_s: 1 }"),
                  "faults.processes[1]: agent 1 is killed at t = 1 s while down from a kill at 1 s");
  // Listed out of time order, the never-restarted kill first in time: refused all the same.
  expect_rejected(with("processes { kind: KILL_COORDINATOR t_s: 2 } processes { kind: KILL_COORDINATOR t_s: 1 }"),
                  "faults.processes[1]: the coordinator is killed at t = 2 s while down from a kill at 1 s that is never restarted");
  EXPECT_NO_THROW(parse_scenario(with("processes { kind: KILL_AGENT arm: 1 t_s: 1 restart_after_s: 2 } "
                                      "processes { kind: KILL_AGENT arm: 1 t_s: 1.5 } processes { kind: KILL_AGENT arm: 2 t_s: 1 } "
                                      "processes { kind: KILL_AGENT arm: 3 t_s: 2 } processes { kind: KILL_AGENT arm: 3 t_s: 1 restart_after_s: 0.5 }"),
                                 "kills.txtpb"));
  expect_rejected(with("watchdog { command_timeout_s: 1e300 }"), "command_timeout_s must be <= 1e6 s");
  expect_rejected(with("watchdog { command_timeout_s: 0 }"), "command_timeout_s must be > 0");
  expect_rejected(with("watchdog { command_timeout_s: 0.0005 }"), "shorter than the control period");
  expect_rejected(with("actuators { arm: 1 t_s: nan }"), "faults.actuators[0].t_s");
}

TEST(Scenario, FaultsLoad) {
  const LoadedScenario s = parse_scenario(case1_text() + R"(
faults {
  watchdog { command_timeout_s: 0.02 safe_torque: ZERO }
  actuators { arm: 2 t_s: 3 detection_delay_s: 0.1 }
  processes { kind: KILL_AGENT arm: 3 t_s: 5 restart_after_s: 1.5 }
  processes { kind: KILL_COORDINATOR t_s: 6 }
})", "faults.txtpb");
  const core::FaultSpec& f = s.spec.faults;
  EXPECT_DOUBLE_EQ(f.watchdog.timeout_s, 0.02);
  EXPECT_EQ(f.watchdog.safe, core::SafeTorque::kZero);
  ASSERT_NE(f.actuator_fault(2), nullptr);
  EXPECT_FALSE(f.joint1_failed(2, 2.999));
  EXPECT_TRUE(f.joint1_failed(2, 3.0));
  EXPECT_FALSE(f.agent_degraded(2, 3.05));
  EXPECT_TRUE(f.agent_degraded(2, 3.1));
  ASSERT_EQ(f.processes.size(), 2u);
  EXPECT_EQ(f.processes[0].kind, core::ProcessFaultKind::kKillAgent);
  EXPECT_EQ(f.processes[0].restart_after_s, 1.5);
  EXPECT_FALSE(f.processes[1].restart_after_s.has_value());
  // Defaults when the section is absent: a 50 ms watchdog with damping.
  const LoadedScenario plain = parse_scenario(case1_text(), "plain.txtpb");
  EXPECT_DOUBLE_EQ(plain.spec.faults.watchdog.timeout_s, 0.05);
  EXPECT_EQ(plain.spec.faults.watchdog.safe, core::SafeTorque::kDamping);
  // A slow loop without a faults section still loads: the default grows to 50 periods.
  const LoadedScenario slow = parse_scenario(
      case1_with("control_period_s: 0.001", "control_period_s: 0.1"), "slow.txtpb");
  EXPECT_DOUBLE_EQ(slow.spec.faults.watchdog.timeout_s, 5.0);
}

TEST(Scenario, NetworkOverridesApplyAndValidate) {
  const LoadedScenario base = load_scenario(source_path("scenarios/paper-case1.txtpb"));
  NetworkOverrides o;
  o.values["neighbour_delay_s"] = 0.02;
  o.values["command_loss"] = 0.1;
  const LoadedScenario changed = with_overrides(base, o);
  EXPECT_DOUBLE_EQ(changed.spec.network.neighbour.delay_s, 0.02);
  EXPECT_DOUBLE_EQ(changed.spec.network.agent_to_plant.loss, 0.1);
  EXPECT_TRUE(base.spec.network.ideal());
  o.values["command_loss"] = 2.0;
  EXPECT_THROW((void)with_overrides(base, o), ScenarioError);
}

TEST(ScenarioValidation, MissingFile) {
  EXPECT_THROW((void)load_scenario("/nonexistent/x.txtpb"), ScenarioError);
}

// Convergence of the paper's cases as shipped. Horizons are the files' durations: Case 1 settles
// at ≈ 13.8 s and Case 2 at ≈ 15.5 s (20 s given), Case 3 at ≈ 135 s (200 s given): three PA
// arms leave one slow, overdamped mode (K_D = 600). Tolerance is the file's 1 mm.
class PaperCase : public ::testing::TestWithParam<const char*> {};

TEST_P(PaperCase, ConvergesWithinItsHorizon) {
  const LoadedScenario s = load_scenario(source_path(std::string("scenarios/") + GetParam() + ".txtpb"));
  const core::RunStats stats = core::simulate(s.spec);
  EXPECT_TRUE(stats.converged) << "max error " << stats.max_distance_error_m;
  ASSERT_TRUE(stats.settle_time_s.has_value());
  EXPECT_LT(*stats.settle_time_s, 0.9 * s.spec.duration_s);
  EXPECT_TRUE(stats.potential_monotone);
  for (const core::ArmStats& arm : stats.arms) {
    EXPECT_LT(arm.final_state.q_dot.norm(), 1e-2);  // q̇ → 0 as well (Problem 2.1)
    if (arm.lemma_deviation_max_rad) {
      EXPECT_LT(*arm.lemma_deviation_max_rad, 1e-9);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Paper, PaperCase,
                         ::testing::Values("paper-case1", "paper-case2", "paper-case3"));

}  // namespace
}  // namespace armada::io

// Generated strips (armada scenario): loadable, the right size, reachable for any K, and the
// formation they describe is reached (the paper's law, 1 ms).
namespace armada::io {
namespace {

TEST(StripScenario, LoadsWithNArmsKPaAnd2NMinus3Edges) {
  for (const auto& [n, k] : std::vector<std::pair<int, int>>{{3, 0}, {8, 3}, {16, 0}, {32, 4}, {7, 7}}) {
    const LoadedScenario s = parse_scenario(strip_scenario_text({.arms = n, .passive_active = k}), "strip");
    EXPECT_EQ(s.spec.arm_count(), n);
    int pa = 0;
    for (const core::ArmSpec& a : s.spec.arms) pa += a.actuation == core::Actuation::kPassiveActive;
    EXPECT_EQ(pa, k) << n;
    EXPECT_EQ(s.spec.formations.front().edges.size(), static_cast<std::size_t>(2 * n - 3));
  }
}

// Size alone is not degeneracy: 600 arms (100 PA) load, though their rigidity margin (4.9e-5)
// is below the bound of small formations, which once refused every strip past 450 arms as "a
// degenerate shape". A collinear triangle is still refused (test_cli.cpp, collinear.txtpb).
TEST(StripScenario, ALongStripIsNotTakenForADegenerateShape) {
  const LoadedScenario s = parse_scenario(strip_scenario_text({.arms = 600, .passive_active = 100}), "strip");
  EXPECT_EQ(s.spec.arm_count(), 600);
  EXPECT_EQ(core::min_rigidity_margin(4), core::kMinRigidityMargin);
  EXPECT_EQ(core::min_rigidity_margin(16), core::kMinRigidityMargin);
  EXPECT_DOUBLE_EQ(core::min_rigidity_margin(32), core::kMinRigidityMargin / 4);  // (16/32)²
}

TEST(StripScenario, SixArmsTwoPassiveActiveConverge) {
  const LoadedScenario s = parse_scenario(strip_scenario_text({.arms = 6, .passive_active = 2}), "strip");
  EXPECT_TRUE(core::simulate(s.spec).converged);
}

TEST(StripScenario, BadOptionsAreNamed) {
  EXPECT_THROW((void)strip_scenario_text({.arms = 2}), std::invalid_argument);
  EXPECT_THROW((void)strip_scenario_text({.arms = 5, .passive_active = 6}), std::invalid_argument);
  EXPECT_THROW((void)strip_scenario_text({.arms = 5, .side_m = -1}), std::invalid_argument);
  try {
    (void)strip_scenario_text({.arms = 4, .passive_active = -1});
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("--pa -1"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace armada::io
