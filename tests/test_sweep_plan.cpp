// armada sweep's decisions without its processes: the parameter table, the grid, each point's
// scenario, resuming, the result rows and files, the progress line. Milliseconds: no run starts.
#include <cmath>
#include <csignal>
#include <limits>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/files.hpp"
#include "armada/io/parameters.hpp"
#include "armada/io/summary.hpp"
#include "armada/io/sweep_plan.hpp"

namespace armada::io {
namespace {

using armada::scenario::Scenario;

std::string source_path(const std::string& relative) { return std::string(ARMADA_SOURCE_DIR) + "/" + relative; }

// A sweep file over `body` for the scenario at `scenario` (relative to the source tree).
SweepPlan plan_of(const std::string& body, const std::string& scenario = "scenarios/paper-case1.txtpb") {
  return parse_sweep("scenario: \"" + source_path(scenario) + "\"\n" + body, "study.txtpb");
}

Scenario parsed(const std::string& text) {
  Scenario s;
  EXPECT_TRUE(google::protobuf::TextFormat::ParseFromString(text, &s));
  return s;
}

const ScenarioParameter* row(std::string_view name) {
  const ScenarioParameter* p = find_parameter(name);
  EXPECT_NE(p, nullptr) << name;
  return p;
}

Scenario with(const std::vector<std::pair<std::string, double>>& settings, Scenario s = {}) {
  std::vector<const ScenarioParameter*> parameters;
  std::vector<double> values;
  for (const auto& [name, value] : settings) {
    parameters.push_back(row(name));
    values.push_back(value);
  }
  apply_parameters(s, parameters, values);
  return s;
}

std::string temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("armada-sweep-plan-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

// Asserts the sweep file body is refused with a message containing `needle`.
void expect_refused(const std::string& body, const std::string& needle) {
  try {
    (void)plan_of(body);
    ADD_FAILURE() << "accepted: " << body;
  } catch (const ScenarioError& e) {
    const std::string message = e.what();
    EXPECT_EQ(message.rfind("study.txtpb: ", 0), 0u) << message;
    EXPECT_NE(message.find(needle), std::string::npos) << message;
  }
}

TEST(SweepPlan, OneTableNamesEverySweepAxisAndCommandLineOverride) {
  std::vector<std::string> names, flags;
  for (const ScenarioParameter& p : scenario_parameters()) {
    names.emplace_back(p.name);
    if (!p.flag.empty()) flags.emplace_back(std::string(p.flag) + "=" + std::string(p.name));
    EXPECT_NE(p.set, nullptr) << p.name;
    EXPECT_FALSE(p.help.empty()) << p.name;
  }
  EXPECT_EQ(names, (std::vector<std::string>{"neighbour_delay_s", "neighbour_loss", "neighbour_burst_steps", "state_delay_s",
                                             "state_loss", "command_delay_s", "command_loss", "kp", "kd", "control_period_s",
                                             "pa_arms", "actuator_fault_t_s", "watchdog_timeout_s"}));
  EXPECT_EQ(flags, (std::vector<std::string>{"--neighbour-delay=neighbour_delay_s", "--neighbour-loss=neighbour_loss",
                                             "--state-delay=state_delay_s", "--state-loss=state_loss",
                                             "--command-delay=command_delay_s", "--command-loss=command_loss"}));
  EXPECT_EQ(row("neighbour_loss")->flag_high, 1.0);  // a probability
  EXPECT_TRUE(std::isinf(row("state_delay_s")->flag_high));
  EXPECT_EQ(find_parameter("warp"), nullptr);
}

TEST(SweepPlan, EachRowSetsItsScenarioField) {
  Scenario base;
  base.mutable_faults()->add_actuators()->set_t_s(3.0);
  const Scenario s = with({{"neighbour_delay_s", 0.01}, {"neighbour_loss", 0.2}, {"state_delay_s", 0.002},
                           {"state_loss", 0.05}, {"command_delay_s", 0.003}, {"command_loss", 0.1}, {"kp", 800},
                           {"kd", 40}, {"control_period_s", 0.0005}, {"actuator_fault_t_s", 1.5},
                           {"watchdog_timeout_s", 0.2}},
                          base);
  EXPECT_EQ(s.network().neighbour().delay_s(), 0.01);
  EXPECT_EQ(s.network().neighbour().loss(), 0.2);
  EXPECT_EQ(s.network().plant_to_agent().delay_s(), 0.002);
  EXPECT_EQ(s.network().plant_to_agent().loss(), 0.05);
  EXPECT_EQ(s.network().agent_to_plant().delay_s(), 0.003);
  EXPECT_EQ(s.network().agent_to_plant().loss(), 0.1);
  EXPECT_EQ(s.gains().kp(), 800);
  EXPECT_EQ(s.gains().kd(), 40);
  EXPECT_EQ(s.timing().control_period_s(), 0.0005);
  EXPECT_EQ(s.faults().actuators(0).t_s(), 1.5);
  EXPECT_EQ(s.faults().watchdog().command_timeout_s(), 0.2);
  EXPECT_FALSE(s.network().neighbour().has_p_bad_to_good());  // no burst axis: i.i.d. loss stays
}

TEST(SweepPlan, BurstTurnsTheLossIntoAGilbertElliottChannelInEitherAxisOrder) {
  for (const bool burst_first : {true, false}) {
    const Scenario s = burst_first ? with({{"neighbour_burst_steps", 4}, {"neighbour_loss", 0.2}})
                                   : with({{"neighbour_loss", 0.2}, {"neighbour_burst_steps", 4}});
    const auto& n = s.network().neighbour();
    EXPECT_FALSE(n.has_loss()) << burst_first;  // all the loss is in the bad state
    EXPECT_EQ(n.p_bad_to_good(), 0.25) << burst_first;  // mean burst 1/p_bg = 4 steps
    EXPECT_EQ(n.loss_bad(), 1.0) << burst_first;
    // The chain's long-run loss, its stationary bad-state share, is the axis's loss; a few
    // roundings of numbers near 0.2 (p_gb = 0.0625 is computed, not exact) allow 1e-15.
    EXPECT_NEAR(n.p_good_to_bad() / (n.p_good_to_bad() + n.p_bad_to_good()) * n.loss_bad(), 0.2, 1e-15);
  }
  // A one-step burst leaves the bad state at once; a link that always loses stays in it.
  EXPECT_EQ(with({{"neighbour_loss", 0.5}, {"neighbour_burst_steps", 1}}).network().neighbour().p_bad_to_good(), 1.0);
  EXPECT_EQ(with({{"neighbour_loss", 1.0}, {"neighbour_burst_steps", 3}}).network().neighbour().p_good_to_bad(), 1.0);
  // A burst shorter than a step, or none at all, is no mean burst length: the sweep file is refused.
  for (const char* value : {"0.5", "0", "-1", "1e7"}) {
    expect_refused(std::string("axes { parameter: \"neighbour_burst_steps\" values: [") + value + "] }\n",
                   "axis neighbour_burst_steps value " + std::string(value == std::string("1e7") ? "1e+07" : value) +
                       " must be a mean burst length in [1, 1e6] steps");
  }
}

TEST(SweepPlan, PaArmsMakesTheLastArmsPassiveActive) {
  Scenario base;
  for (int a = 0; a < 4; ++a) base.add_arms()->set_actuation(scenario::PASSIVE_ACTIVE);
  const auto actuations = [](const Scenario& s) {
    std::vector<int> out;
    for (const auto& arm : s.arms()) out.push_back(arm.actuation());
    return out;
  };
  constexpr int FA = scenario::FULLY_ACTUATED, PA = scenario::PASSIVE_ACTIVE;
  EXPECT_EQ(actuations(with({{"pa_arms", 0}}, base)), (std::vector<int>{FA, FA, FA, FA}));
  EXPECT_EQ(actuations(with({{"pa_arms", 2}}, base)), (std::vector<int>{FA, FA, PA, PA}));
  EXPECT_EQ(actuations(with({{"pa_arms", 4}}, base)), (std::vector<int>{PA, PA, PA, PA}));
  // A fraction of an arm, a negative count or more arms than the scenario has: refused, not rounded.
  for (const char* value : {"0.6", "-5", "5"}) {
    expect_refused(std::string("axes { parameter: \"pa_arms\" values: [1, ") + value + "] }\n",
                   "axis pa_arms value " + std::string(value) + " must be a whole number of arms from 0 to 4");
  }
}

TEST(SweepPlan, ActuatorFaultAxisNeedsExactlyOneFault) {
  try {
    (void)plan_of("axes { parameter: \"actuator_fault_t_s\" values: [1] }\n");
    ADD_FAILURE() << "paper-case1 has no actuator fault";
  } catch (const ScenarioError& e) {
    EXPECT_EQ(std::string(e.what()), "study.txtpb: axis actuator_fault_t_s needs a scenario with exactly one "
                                     "faults.actuators entry, " +
                                         source_path("scenarios/paper-case1.txtpb") + " has 0");
  }
  const SweepPlan plan =
      plan_of("axes { parameter: \"actuator_fault_t_s\" values: [0, 1] }\n", "scenarios/faults/case1-actuator-at-rest.txtpb");
  const std::vector<SweepRun> runs = expand_grid(plan, "out");
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(parsed(runs[1].scenario_text).faults().actuators(0).t_s(), 1.0);
  EXPECT_TRUE(runs[1].invalid.empty()) << runs[1].invalid;
  // The command-line path refuses it the same way.
  NetworkOverrides o;
  o.values["actuator_fault_t_s"] = 1.0;
  EXPECT_THROW((void)with_overrides(load_scenario(source_path("scenarios/paper-case1.txtpb")), o), ScenarioError);
}

TEST(SweepPlan, OverridesGoThroughTheTable) {
  const LoadedScenario base = load_scenario(source_path("scenarios/paper-case1.txtpb"));
  NetworkOverrides o;
  EXPECT_FALSE(o.any());
  o.values["neighbour_loss"] = 0.2;
  o.values["neighbour_burst_steps"] = 4;  // after the loss, though the map holds it first
  o.seed = 9;
  EXPECT_TRUE(o.any());
  std::string text;
  const LoadedScenario changed = with_overrides(base, o, &text);
  EXPECT_TRUE(changed.spec.network.neighbour.bursty);
  EXPECT_EQ(changed.spec.network.neighbour.p_bad_to_good, 0.25);
  EXPECT_EQ(changed.spec.network.neighbour.loss, 0.0);
  EXPECT_EQ(changed.spec.network.seed, 9u);
  EXPECT_EQ(parsed(text).network().neighbour().p_bad_to_good(), 0.25);  // the text every process reads
  o.values["no_such_parameter"] = 1;
  EXPECT_THROW((void)with_overrides(base, o), std::invalid_argument);
}

TEST(SweepPlan, GridIsRowMajorWithSeedsInnermost) {
  const SweepPlan plan = plan_of(
      "axes { parameter: \"kp\" values: [800, -5] }\n"
      "axes { parameter: \"control_period_s\" values: [0.001, 0.0005, 0.00025] }\nseeds: 2\nduration_s: 2\n");
  EXPECT_EQ(plan.runs_per_point, 2u);
  ASSERT_TRUE(plan.duration_s.has_value());
  EXPECT_EQ(*plan.duration_s, 2.0);
  const std::vector<SweepRun> runs = expand_grid(plan, "OUT");
  ASSERT_EQ(runs.size(), 12u);
  const double kp[] = {800, -5};
  const double period[] = {0.001, 0.0005, 0.00025};
  for (std::uint32_t i = 0; i < 12; ++i) {
    const SweepRun& r = runs[i];
    EXPECT_EQ(r.index, i);
    EXPECT_EQ(r.values, (std::vector<double>{kp[i / 6], period[i / 2 % 3]})) << i;
    EXPECT_EQ(r.seed, i % 2 + 1) << i;
    EXPECT_EQ(r.draw, 0u) << i;
    const Scenario s = parsed(r.scenario_text);
    EXPECT_EQ(s.network().seed(), r.seed) << i;
    EXPECT_EQ(s.gains().kp(), kp[i / 6]) << i;
    EXPECT_EQ(s.timing().control_period_s(), period[i / 2 % 3]) << i;
    EXPECT_EQ(s.timing().duration_s(), 2.0) << i;
    // A negative gain is the scenario checks' to refuse: the row stays, marked.
    EXPECT_EQ(r.invalid.empty(), i < 6) << i << ": " << r.invalid;
  }
  EXPECT_EQ(runs[5].dir, "OUT/runs/0005");
  EXPECT_NE(runs[6].invalid.find("grid point"), std::string::npos) << runs[6].invalid;
}

TEST(SweepPlan, BasinDrawsTheSameSeededStartsAtEveryGridPoint) {
  const SweepPlan plan =
      plan_of("axes { parameter: \"control_period_s\" values: [0.001, 0.0005] }\nbasin { draws: 5 seed: 3 }\n");
  const std::vector<SweepRun> runs = expand_grid(plan, "out");
  ASSERT_EQ(runs.size(), 10u);
  for (std::size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(runs[i].draw, i + 1);
    EXPECT_EQ(runs[i].seed, 1u);  // the network seed stays: only the starts vary
    Scenario a = parsed(runs[i].scenario_text), b = parsed(runs[i + 5].scenario_text);
    for (int arm = 0; arm < a.arms_size(); ++arm) {
      ASSERT_EQ(a.arms(arm).q0_rad_size(), 2);
      EXPECT_EQ(a.arms(arm).q_dot0_rad_s_size(), 0);  // at rest
      EXPECT_GE(a.arms(arm).q0_rad(0), -std::numbers::pi);
      EXPECT_LT(a.arms(arm).q0_rad(0), std::numbers::pi);
      EXPECT_GE(std::abs(a.arms(arm).q0_rad(1)), 0.3);  // the default band, clear of q2 = 0 and ±π
      EXPECT_LE(std::abs(a.arms(arm).q0_rad(1)), 2.8);
    }
    b.mutable_timing()->set_control_period_s(a.timing().control_period_s());
    EXPECT_EQ(a.SerializeAsString(), b.SerializeAsString()) << "draw " << i + 1;
  }
  EXPECT_NE(parsed(runs[0].scenario_text).arms(0).q0_rad(0), parsed(runs[1].scenario_text).arms(0).q0_rad(0));
  // Pinned: a resumed basin study finds its runs by their scenario text, so a change of draws
  // would run every one again (the values of libstdc++'s distributions, seed 3, draw 1).
  EXPECT_EQ(parsed(runs[0].scenario_text).arms(0).q0_rad(0), 0.57474241617762889);
  EXPECT_EQ(parsed(runs[0].scenario_text).arms(0).q0_rad(1), 1.82399896626541);

  // A local basin: each joint within ± around_start_rad of the scenario's q(0).
  const Scenario start = plan.scenario.proto;
  sweep::Basin local;
  local.set_draws(1);
  local.set_around_start_rad(0.01);
  Scenario s = start;
  apply_draw(s, local, 1);
  for (int arm = 0; arm < s.arms_size(); ++arm) {
    for (int j = 0; j < 2; ++j) {
      EXPECT_LE(std::abs(s.arms(arm).q0_rad(j) - start.arms(arm).q0_rad(j)), 0.01) << arm << " " << j;
      EXPECT_NE(s.arms(arm).q0_rad(j), start.arms(arm).q0_rad(j)) << arm << " " << j;
    }
  }
}

TEST(SweepPlan, RefusesBadSweepFiles) {
  const std::string kp = "axes { parameter: \"kp\" values: [800] }\n";
  expect_refused("axes { parameter: \"warp\" values: [1] }\n", "unknown parameter 'warp'");
  expect_refused("", "no axes");
  expect_refused("axes { parameter: \"kp\" }\n", "axis kp has no values");
  expect_refused(kp + kp, "axis kp appears twice (one axis per parameter)");
  expect_refused(kp + "frobnicate: 1\n", "not a valid sweep file: line 3:11: Message type \"armada.sweep.Sweep\" has no field named \"frobnicate\"");
  expect_refused("axes { parameter: \"neighbour_loss\" values: [0.1, nan] }\n",
                 "axis neighbour_loss value nan is not a finite number");
  expect_refused(kp + "seeds: 0\n", "seeds must be at least 1");
  // The grid is laid out in memory before any run: 4e9 runs would exhaust it, not start.
  expect_refused(kp + "seeds: 4000000000\n", "the grid is 4e+09 runs (axes x seeds), more than the limit of 1e+06");
  expect_refused("axes { parameter: \"kp\" values: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11] }\nbasin { draws: 100000 }\n",
                 "the grid is 1.1e+06 runs (axes x draws), more than the limit of 1e+06");
  expect_refused(kp + "seeds: 2\nbasin { draws: 2 }\n", "basin and seeds together");
  expect_refused(kp + "basin { draws: 0 }\n", "basin.draws must be 1 to 100000");
  expect_refused(kp + "basin { draws: 100001 }\n", "basin.draws must be 1 to 100000");
  expect_refused(kp + "basin { draws: 1 q2_min_abs_rad: 2 q2_max_abs_rad: 1 }\n", "need 0 <= q2_min_abs_rad");
  expect_refused(kp + "basin { draws: 1 q2_max_abs_rad: 3.2 }\n", "need 0 <= q2_min_abs_rad");
  expect_refused(kp + "basin { draws: 1 around_start_rad: 0 }\n", "basin.around_start_rad must be in (0, pi]");
  expect_refused(kp + "duration_s: -1\n", "duration_s: the duration -1 s is not a finite time > 0");
  // jobs: 0 would start nothing and mark every run failed; a huge count would fork every run at once.
  expect_refused(kp + "jobs: 0\n", "jobs must be 1 to 256, not 0");
  expect_refused(kp + "jobs: 4294967295\n", "jobs must be 1 to 256, not 4294967295");
  try {
    (void)parse_sweep(kp, "study.txtpb");
    ADD_FAILURE() << "no scenario accepted";
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("no scenario (scenario: \"FILE\""), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)read_sweep("/nonexistent/study.txtpb"), ScenarioError);
  try {
    (void)read_sweep(source_path("scenarios"));
    ADD_FAILURE() << "a directory accepted as a sweep file";
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("scenarios: is a directory, not a sweep file"), std::string::npos) << e.what();
  }
}

TEST(SweepPlan, ErrorTextsAreQuotedAsCsvFields) {
  EXPECT_EQ(csv_quoted("plain"), "\"plain\"");
  EXPECT_EQ(csv_quoted("a, \"b\" c"), "\"a, \"\"b\"\" c\"");  // quote inside doubled, comma kept
  EXPECT_EQ(csv_quoted(""), "\"\"");
}

TEST(SweepPlan, JobsFromTheCommandLineThenTheFileThenTheCores) {
  SweepPlan plan;
  EXPECT_EQ(sweep_jobs(plan, 0, 8), 8u);
  EXPECT_EQ(sweep_jobs(plan, 0, 0), 1u);  // an unknown core count
  plan.spec.set_jobs(3);
  EXPECT_EQ(sweep_jobs(plan, 0, 8), 3u);
  EXPECT_EQ(sweep_jobs(plan, 5, 8), 5u);
}

SweepRun run_at(std::uint32_t index, std::vector<double> values, std::uint32_t seed = 1) {
  SweepRun r;
  r.index = index;
  r.values = std::move(values);
  r.seed = seed;
  r.dir = "out/runs/000" + std::to_string(index);
  return r;
}

record::RunSummary summary_of(bool converged, double error_m, const std::string& verdict) {
  record::RunSummary s;
  s.set_scenario("paper-case1");
  s.set_steps(20001);
  s.set_converged(converged);
  s.set_max_distance_error_m(error_m);
  s.set_settle_time_s(12.5);
  s.set_verdict(verdict);
  s.add_links()->set_dropped(3);
  s.add_links()->set_dropped(4);
  return s;
}

TEST(SweepPlan, ResultRowsSayWhatEachRunCameTo) {
  const SweepResult converged = result_of(run_at(0, {800}), summary_of(true, 4e-4, "converged"));
  EXPECT_EQ(converged.status, SweepStatus::kConverged);
  EXPECT_EQ(converged.row.status(), "converged");
  EXPECT_EQ(converged.row.settle_time_s(), 12.5);
  EXPECT_EQ(converged.row.messages_dropped(), 7u);  // over every link
  EXPECT_EQ(converged.row.max_distance_error_m(), 4e-4);

  const SweepResult slow = result_of(run_at(1, {800}), summary_of(false, 0.05, "still-converging"));
  EXPECT_EQ(slow.status, SweepStatus::kNotConverged);
  EXPECT_FALSE(slow.row.has_settle_time_s());  // a settle time only for a run that converged

  const SweepResult diverged = result_of(run_at(2, {800}), summary_of(false, std::numeric_limits<double>::infinity(), "diverged"));
  EXPECT_EQ(diverged.status, SweepStatus::kDiverged);
  EXPECT_EQ(diverged.row.max_distance_error_m(), 1e300);  // JSON has no infinity

  SweepRun refused = run_at(3, {-5});
  refused.invalid = "grid point: kp must be > 0";
  const SweepResult invalid = result_of(refused, std::nullopt);
  EXPECT_EQ(invalid.status, SweepStatus::kInvalid);
  EXPECT_EQ(invalid.row.verdict(), "refused");
  EXPECT_EQ(invalid.row.error(), refused.invalid);

  const SweepResult failed = result_of(run_at(4, {800}, 2), std::nullopt);
  EXPECT_EQ(failed.status, SweepStatus::kFailed);
  EXPECT_EQ(failed.row.status(), "failed");
  EXPECT_EQ(failed.row.error(), "no readable summary: see out/runs/0004/sim.log");
  EXPECT_EQ(failed.row.seed(), 2u);

  const std::vector<SweepResult> all = {converged, slow, diverged, invalid, failed};
  EXPECT_EQ(tally(all, 2), "5 runs (2 resumed), 1 converged (converged 1, diverged 1, failed 1, refused 1, "
                           "still-converging 1)");

  SweepPlan plan;
  plan.sweep_path = "study.txtpb";
  plan.parameters = {find_parameter("kp")};
  const sweep::SweepResults results = collect_results(plan, all);
  EXPECT_EQ(results.sweep(), "study.txtpb");
  ASSERT_EQ(results.parameters_size(), 1);
  EXPECT_EQ(results.parameters(0), "kp");
  ASSERT_EQ(results.rows_size(), 5);
  EXPECT_EQ(results.rows(4).index(), 4u);
  // The columns and number formats of results.csv as sweeps have always written them.
  EXPECT_EQ(results_csv(results),
            "index,kp,seed,status,settle_time_s,max_distance_error_m,messages_dropped,error,verdict,draw,verdict_check\n"
            "0,800,1,converged,12.5,0.0004,7,\"\",converged,0,\"\"\n"
            "1,800,1,not-converged,,0.05,7,\"\",still-converging,0,\"\"\n"
            "2,800,1,diverged,,1e+300,7,\"\",diverged,0,\"\"\n"
            "3,-5,1,invalid,,1e+300,0,\"grid point: kp must be > 0\",refused,0,\"\"\n"
            "4,800,2,failed,,1e+300,0,\"no readable summary: see out/runs/0004/sim.log\",,0,\"\"\n");
}

TEST(SweepPlan, ResumesOnlyARunWithTheSameScenarioAndAReadableSummary) {
  SweepRun r = run_at(0, {800});
  r.dir = temp_dir("resume");
  r.scenario_text = "name: \"a\"\n";
  EXPECT_FALSE(done_before(r));  // nothing there
  write_text_file(r.dir + "/scenario.txtpb", r.scenario_text);
  EXPECT_FALSE(done_before(r));  // no summary yet: interrupted
  write_text_file(r.dir + "/summary.json", "{ torn");
  EXPECT_FALSE(done_before(r));
  EXPECT_FALSE(read_summary(r.dir).has_value());
  // JSON that parses, but no run's: no scenario, steps or verdict; converged with no finite error.
  write_text_file(r.dir + "/summary.json", "{}");
  EXPECT_FALSE(done_before(r));
  record::RunSummary impossible = summary_of(true, std::numeric_limits<double>::quiet_NaN(), "converged");
  write_text_file(r.dir + "/summary.json", to_json(impossible));
  EXPECT_FALSE(done_before(r));
  write_text_file(r.dir + "/summary.json", to_json(summary_of(true, 4e-4, "converged")));
  EXPECT_TRUE(done_before(r));
  ASSERT_TRUE(read_summary(r.dir).has_value());
  EXPECT_EQ(read_summary(r.dir)->verdict(), "converged");
  r.scenario_text = "name: \"b\"\n";  // another point's scenario in that directory
  EXPECT_FALSE(done_before(r));
  std::filesystem::remove_all(r.dir);
}

TEST(SweepPlan, ReadTextFileGivesTheBytesOrNothing) {
  const std::string dir = temp_dir("read");
  const std::string text("line 1\r\nline 2\0 after a NUL\n", 28);
  write_text_file(dir + "/f.txt", text);
  EXPECT_EQ(read_text_file(dir + "/f.txt").value_or("?"), text);
  EXPECT_FALSE(read_text_file(dir + "/missing.txt").has_value());
  std::filesystem::remove_all(dir);
}

TEST(SweepPlan, OnlyExitZeroOrOneMeansTheSimRan) {
  EXPECT_TRUE(sim_ran(W_EXITCODE(0, 0)));
  EXPECT_TRUE(sim_ran(W_EXITCODE(1, 0)));  // not converged is a result
  EXPECT_FALSE(sim_ran(W_EXITCODE(2, 0)));
  EXPECT_FALSE(sim_ran(W_EXITCODE(3, 0)));
  EXPECT_FALSE(sim_ran(W_EXITCODE(0, SIGKILL)));
}

TEST(SweepPlan, ProgressLineAndEta) {
  EXPECT_EQ(format_eta(0), "0m00s");
  EXPECT_EQ(format_eta(65.4), "1m05s");
  EXPECT_EQ(format_eta(3599.6), "60m00s");
  // Nothing run yet in this sweep: no ETA, though resumed runs count as finished.
  EXPECT_EQ(progress_line({.total = 10, .finished = 4, .resumed = 4, .running = 2, .elapsed_s = 30}),
            "[############..................] 4/10 runs, 2 running, ETA --");
  // Two fresh runs in 20 s: 10 s each, 4 left.
  EXPECT_EQ(progress_line({.total = 10, .finished = 6, .resumed = 4, .running = 2, .elapsed_s = 20}),
            "[##################............] 6/10 runs, 2 running, ETA 0m40s");
  EXPECT_EQ(progress_line({.total = 0}), "[..............................] 0/0 runs, 0 running, ETA --");
}

}  // namespace
}  // namespace armada::io
