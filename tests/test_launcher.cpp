// armada run's decisions without a run: the shared option descriptors, each child's arguments
// and environment, the refusals, the fault schedule in given time, how a child's end counts,
// supervision of tiny shell children, and the merge of the agents' link reports.
#include <algorithm>
#include <set>
#include <string_view>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/files.hpp"
#include "armada/io/summary.hpp"
#include "armada/runtime/launch/link_reports.hpp"
#include "armada/runtime/launch/plan.hpp"
#include "armada/runtime/launch/process_faults.hpp"
#include "armada/runtime/launch/supervise.hpp"
#include "armada/runtime/shared/options.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/realtime.hpp"

namespace armada::runtime {
namespace {

using namespace std::chrono_literals;
using Args = std::vector<std::string>;

core::SystemSpec three_arms() {
  core::SystemSpec spec;
  for (std::uint32_t id : {1u, 2u, 3u}) {
    core::ArmSpec arm;
    arm.id = id;
    spec.arms.push_back(arm);
  }
  return spec;
}

std::string temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("armada-launcher-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

// Parses `args` (after the program name) as armada run does.
RunOptions parse_run(Args args) {
  CLI::App app;
  RunOptions o;
  add_run_options(app, o);
  std::reverse(args.begin(), args.end());  // CLI11 takes them last first
  app.parse(args);
  return o;
}

RunLayout layout_for_tests() {
  return {.bin_dir = "/bin", .scenario_path = "s.txtpb", .out_dir = "o", .logs_dir = "o/logs",
          .links_dir = "o/links", .domain = 7, .security_dir = "", .profile = ""};
}

const ChildPlan& plan_named(const std::vector<ChildPlan>& plans, const std::string& name) {
  for (const ChildPlan& p : plans) {
    if (p.name == name) return p;
  }
  throw std::runtime_error("no child " + name);
}

Args concat(Args head, const Args& tail) {
  head.insert(head.end(), tail.begin(), tail.end());
  return head;
}

// Parses `args` (after the scenario) as the process `who` does.
std::string parse_child(CommonOptions& c, options::Process who, Args args) {
  CLI::App child;
  add_common_options(child, c, who, "armada-test");
  args.insert(args.begin(), "s.txtpb");
  std::reverse(args.begin(), args.end());
  try {
    child.parse(args);
  } catch (const CLI::ParseError& e) {
    return std::string(e.what());
  }
  return std::string();
}

TEST(Options, ChildrenStartAtTheDefaultsAndRefuseWhatTheCheckRefuses) {
  CommonOptions common;
  ASSERT_EQ(parse_child(common, options::kPlant, {}), "");
  EXPECT_EQ(common.mode_name(), "lockstep");
  EXPECT_EQ(common.domain_id(), 0);
  EXPECT_EQ(common.start_timeout_s(), 20.0);
  EXPECT_EQ(common.rt_priority(), -1);
  EXPECT_EQ(options::kLatePolicy.of(common.shared), "zero");
  EXPECT_EQ(options::kCommandDeadline.of(common.shared), 0.6);
  EXPECT_EQ(options::kStepTimeout.of(common.shared), 10.0);
  EXPECT_FALSE(common.shared.command_deadline_fraction.has_value());  // unset: armada run would not pass it

  const auto refusal = [](Args args) {
    CommonOptions c;
    return parse_child(c, options::kPlant, std::move(args));
  };
  EXPECT_NE(refusal({"--mode", "realtime", "--command-deadline", "2"}).find("2 is not in [0.05, 0.95]"), std::string::npos);
  EXPECT_NE(refusal({"--domain", "231"}).find("231 is not in [0, 230]"), std::string::npos);
  EXPECT_NE(refusal({"--start-timeout", "0"}).find("0 is not in (0, 1e+06]"), std::string::npos);
  EXPECT_NE(refusal({"--start-timeout", "1e10"}).find("1e10 is not in (0, 1e+06]"), std::string::npos);  // overflows ns
  EXPECT_NE(refusal({"--mode", "fast"}).find("fast"), std::string::npos);
  EXPECT_EQ(refusal({"--domain", "230", "--mode", "realtime", "--command-deadline", "0.05"}), "");
  // An option of the other mode, and one this process does not take, are refused by name.
  EXPECT_NE(refusal({"--command-deadline", "0.5"}).find("--command-deadline: applies to --mode realtime only"),
            std::string::npos);
  EXPECT_NE(refusal({"--mode", "realtime", "--step-timeout", "3"}).find("--step-timeout: applies to --mode lockstep only"),
            std::string::npos);
  EXPECT_NE(refusal({"--neighbour-wait", "0.1"}).find("--neighbour-wait: does nothing for armada-test"),
            std::string::npos);
}

// Each field of Values has one descriptor in for_each: a field added without one is found here
// (the fields' sizes add up to the struct's only when every one is visited once).
TEST(Options, EveryValueHasADescriptor) {
  std::size_t visited = 0;
  std::set<std::string_view> names;
  options::for_each([&](const auto& option) {
    visited += sizeof(options::Values{}.*(option.field));
    names.insert(option.name);
  });
  EXPECT_EQ(visited, sizeof(options::Values));
  std::size_t count = 0;
  options::for_each([&](const auto&) { ++count; });
  EXPECT_EQ(names.size(), count);  // no name twice
}

// --rt-priority's help names the priorities in force (deploy/bench.py reads the plant's from it):
// the text must follow the constants.
TEST(Options, TheRtPriorityHelpSaysThePrioritiesInForce) {
  const std::string help(options::kRtPriority.help);
  EXPECT_NE(help.find("default " + std::to_string(kDefaultRealtimePriority) + " in realtime"), std::string::npos) << help;
  EXPECT_NE(help.find(std::to_string(kDefaultLockstepPriority) + " in lockstep"), std::string::npos) << help;
  EXPECT_NE(help.find("(" + std::to_string(kSuggestedLockstepPriority) + " runs it faster"), std::string::npos) << help;
}

// armada run refuses what only a child takes, and its --help shows no default its own text
// gives otherwise (its --domain is a leased one).
TEST(Options, ArmadaRunRefusesWhatOnlyAChildTakes) {
  const auto refusal = [](Args args) {
    try {
      (void)parse_run(std::move(args));
    } catch (const CLI::ParseError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(refusal({"s.txtpb", "--step-timeout", "60"}), "--step-timeout: does nothing for armada run");
  EXPECT_EQ(refusal({"s.txtpb", "--domain", "3"}), "");
  CLI::App app;
  RunOptions o;
  add_run_options(app, o);
  EXPECT_EQ(app.get_option("--domain")->get_default_str(), "");
  EXPECT_EQ(app.get_option("--start-timeout")->get_default_str(), "20");
}

TEST(Options, NumbersReachAChildAsTheVeryDoubleTheParentHolds) {
  options::Values given;
  given.neighbour_wait_s = 5e-7;
  EXPECT_EQ(options::kNeighbourWait.arg(given), (Args{"--neighbour-wait", "5e-07"}));  // to_string: 0.000000
  EXPECT_EQ(options::kCommandDeadline.arg(given), Args{});  // not given: not passed
  given.domain_id = 12;
  EXPECT_EQ(options::kDomain.arg(given), (Args{"--domain", "12"}));
  for (const double x : {0.1, 1.0 / 3.0, 5e-7, 0.95, 0.75}) {
    options::Values parent;
    parent.mode = "realtime";
    parent.neighbour_wait_s = x;
    CommonOptions child;
    ASSERT_EQ(parse_child(child, options::kAgent, options::args_for(parent, options::kAgent)), "");
    EXPECT_EQ(options::kNeighbourWait.of(child.shared), x) << options::kNeighbourWait.arg(parent)[1];  // exact: bit for bit, no tolerance
  }
}

TEST(Launcher, EachChildGetsTheSharedArgumentsAndItsOwnByDefault) {
  const RunOptions o = parse_run({"s.txtpb"});
  EXPECT_FALSE(o.shared.domain_id.has_value());
  const std::vector<ChildPlan> plans = plan_children(o, three_arms(), layout_for_tests());
  std::vector<std::string> names;
  for (const ChildPlan& p : plans) names.push_back(p.name);
  EXPECT_EQ(names, (Args{"coordinator", "plant", "agent 1", "agent 2", "agent 3"}));
  // Only what was given is passed (a child's defaults are the same descriptors'), and the
  // leased domain.
  const Args common = {"s.txtpb", "--domain", "7"};
  EXPECT_EQ(plan_named(plans, "coordinator").spec.args, common);
  EXPECT_EQ(plan_named(plans, "coordinator").spec.binary, "/bin/armada-coordinator");
  EXPECT_EQ(plan_named(plans, "plant").spec.args, concat(common, {"--out", "o"}));
  EXPECT_EQ(plan_named(plans, "agent 2").spec.args, concat(common, {"--id", "2", "--stats-file", "o/links/agent-2.json"}));
  EXPECT_EQ(plan_named(plans, "agent 2").spec.log_path, "o/logs/agent-2.log");
  for (const ChildPlan& p : plans) EXPECT_TRUE(p.spec.env.empty()) << p.name;
}

TEST(Launcher, WhatWasGivenReachesTheChildrenThatUseIt) {
  const RunOptions o = parse_run({"s.txtpb", "--mode", "realtime", "--neighbour-wait", "5e-7", "--command-deadline",
                                  "0.35", "--late-policy", "hold", "--rt-priority", "0", "--duration", "2.5",
                                  "--start-timeout", "7.25", "--cpu-affinity", "0", "--record", "--view",
                                  "--view-port", "9000", "--domain", "9"});
  ASSERT_EQ(o.shared.domain_id, 9);
  const std::vector<ChildPlan> plans = plan_children(o, three_arms(), layout_for_tests());
  ASSERT_EQ(plans.size(), 7u);
  EXPECT_EQ(plans[0].name, "recorder");  // observers first: they hear the others from the start
  EXPECT_EQ(plans[1].name, "view");
  const Args common = {"s.txtpb", "--mode", "realtime", "--domain", "7", "--start-timeout", "7.25",
                       "--cpu-affinity", "0"};
  EXPECT_EQ(plans[0].spec.args, concat(common, {"--out", "o/record.mcap"}));  // real time: no --rt-priority
  // The view waits for no one and reads either mode: it takes neither --mode nor --start-timeout.
  EXPECT_EQ(plans[1].spec.args, Args({"s.txtpb", "--domain", "7", "--cpu-affinity", "0", "--port", "9000"}));
  EXPECT_EQ(plan_named(plans, "plant").spec.args,
            concat(common, {"--rt-priority", "0", "--duration", "2.5", "--command-deadline", "0.35", "--late-policy",
                            "hold", "--out", "o", "--wait-for-recorder"}));
  EXPECT_EQ(plan_named(plans, "agent 3").spec.args,
            concat(common, {"--rt-priority", "0", "--neighbour-wait", "5e-07", "--id", "3", "--stats-file",
                            "o/links/agent-3.json"}));

  // The agent reads back exactly what armada run was given.
  CLI::App agent;
  agent.allow_extras();
  CommonOptions common_options;
  add_common_options(agent, common_options, options::kAgent, "armada-agent");
  Args args = plan_named(plans, "agent 3").spec.args;
  std::reverse(args.begin(), args.end());
  agent.parse(args);
  EXPECT_EQ(options::kNeighbourWait.of(common_options.shared), 5e-7);
  EXPECT_EQ(common_options.start_timeout_s(), 7.25);
  EXPECT_EQ(common_options.mode(), Mode::kRealtime);
  EXPECT_EQ(common_options.rt_priority(), 0);
}

// The recorder keeps the loop's pace in lockstep at the loop's priority: an explicit one reaches
// it there, never in real time (where it stays below the loop).
TEST(Launcher, TheRecorderGetsAnExplicitPriorityInLockstepOnly) {
  const auto recorder_args = [](const Args& given) {
    const std::vector<ChildPlan> plans = plan_children(parse_run(given), three_arms(), layout_for_tests());
    return plan_named(plans, "recorder").spec.args;
  };
  const Args common = {"s.txtpb", "--domain", "7"};
  EXPECT_EQ(recorder_args({"s.txtpb", "--record"}), concat(common, {"--out", "o/record.mcap"}));
  EXPECT_EQ(recorder_args({"s.txtpb", "--record", "--rt-priority", "30"}),
            concat(common, {"--rt-priority", "30", "--out", "o/record.mcap"}));
  EXPECT_EQ(recorder_args({"s.txtpb", "--record", "--rt-priority", "0"}),
            concat(common, {"--rt-priority", "0", "--out", "o/record.mcap"}));
  const Args realtime = {"s.txtpb", "--mode", "realtime", "--domain", "7"};
  EXPECT_EQ(recorder_args({"s.txtpb", "--mode", "realtime", "--record", "--rt-priority", "30"}),
            concat(realtime, {"--out", "o/record.mcap"}));
}

TEST(Launcher, RefusalsAreOneLineBadInput) {
  core::SystemSpec spec = three_arms();
  RunOptions o;
  o.security_dir = "/nowhere";
  EXPECT_NO_THROW(check_run(o, spec));
  const auto message = [&](const RunOptions& options) {
    try {
      check_run(options, spec);
    } catch (const BadInput& e) {
      return std::string(e.what());
    }
    return std::string("not refused");
  };
  o.view = true;
  EXPECT_EQ(message(o), "--security with --record or --view is not supported: the recorder and the view have no "
                        "credentials of their own");
  o.view = false;
  o.record = true;
  EXPECT_NE(message(o).find("--security with --record or --view"), std::string::npos);
  o.record = false;
  spec.faults.processes.push_back({.kind = core::ProcessFaultKind::kKillAgent, .arm_id = 2, .t_s = 1.0, .restart_after_s = 0.5});
  EXPECT_EQ(message(o), "--security with process faults is not supported: the launcher follows the plant over DDS "
                        "and has no credentials of its own");
  o.security_dir.clear();
  o.record = o.view = true;
  EXPECT_NO_THROW(check_run(o, spec));  // without security both are fine
  // The real-time options in lockstep would do nothing: refused, named.
  o.record = o.view = false;
  o.shared.late_policy = "hold";
  EXPECT_EQ(message(o), "--late-policy applies to --mode realtime only: lockstep has no deadline, waits for every "
                        "message and holds no late command");
  o.shared.mode = "realtime";
  EXPECT_NO_THROW(check_run(o, spec));
  // An agent killed for good: real time goes on without it, lockstep would wait for it for ever.
  o.shared.late_policy.reset();
  spec.faults.processes[0].restart_after_s.reset();
  EXPECT_NO_THROW(check_run(o, spec));
  o.shared.mode = "lockstep";
  EXPECT_EQ(message(o), "faults: agent 2 is killed at t = 1 s and never restarted, and a lockstep run cannot step "
                        "without it (every step waits for every agent): give restart_after_s, or run --mode realtime");
}

TEST(Launcher, UnderSecurityEachChildGetsItsOwnIdentityAndAMissingOneIsRefusedFirst) {
  const std::string dir = temp_dir("security");
  for (const char* who : {"coordinator", "plant", "agent-1", "agent-3"}) std::ofstream(dir + "/" + who + ".xml") << "<x/>";
  RunOptions o;
  RunLayout layout = layout_for_tests();
  layout.security_dir = dir;
  layout.profile = "/o/cyclonedds-loopback.xml";
  try {
    (void)plan_children(o, three_arms(), layout);
    ADD_FAILURE() << "agent 2 has no credentials";
  } catch (const BadInput& e) {
    EXPECT_EQ(std::string(e.what()), "--security " + dir + ": no credentials for agent-2 (" + dir +
                                         "/agent-2.xml); create them with deploy/security-init.sh");
  }
  std::ofstream(dir + "/agent-2.xml") << "<x/>";
  const std::vector<ChildPlan> plans = plan_children(o, three_arms(), layout);
  EXPECT_EQ(plan_named(plans, "plant").spec.env,
            Args{"CYCLONEDDS_URI=file:///o/cyclonedds-loopback.xml,file://" + dir + "/plant.xml"});
  EXPECT_EQ(plan_named(plans, "agent 2").spec.env,
            Args{"CYCLONEDDS_URI=file:///o/cyclonedds-loopback.xml,file://" + dir + "/agent-2.xml"});
  std::filesystem::remove_all(dir);
}

TEST(FaultSchedule, KillsAtTheSimulatedTimeAndRestartsAfterTheWallDelayOnceEnded) {
  const std::vector<core::ProcessFault> faults = {
      {.kind = core::ProcessFaultKind::kKillAgent, .arm_id = 2, .t_s = 1.0, .restart_after_s = 0.5},
      {.kind = core::ProcessFaultKind::kKillCoordinator, .arm_id = 0, .t_s = 2.0, .restart_after_s = {}},
      {.kind = core::ProcessFaultKind::kKillAgent, .arm_id = 9, .t_s = 0.0, .restart_after_s = {}}};  // no such agent
  FaultSchedule schedule(faults);
  std::map<std::string, bool> running = {{"agent 2", true}, {"coordinator", true}};
  const FaultSchedule::RunningQuery query = [&](const std::string& name) -> std::optional<bool> {
    const auto it = running.find(name);
    return it == running.end() ? std::nullopt : std::optional<bool>(it->second);
  };
  using K = FaultAction::Kind;
  const auto t0 = SteadyClock::now();
  EXPECT_TRUE(schedule.due(0.999, t0, query).empty());
  EXPECT_EQ(schedule.due(1.0, t0, query), (std::vector<FaultAction>{{K::kKill, "agent 2"}}));
  EXPECT_TRUE(schedule.restart_pending());
  EXPECT_TRUE(schedule.due(1.1, t0 + 600ms, query).empty());  // due, but not reaped yet: still running
  running["agent 2"] = false;
  EXPECT_TRUE(schedule.due(1.1, t0 + 499ms, query).empty());  // ended, but not 0.5 s after the kill yet
  EXPECT_EQ(schedule.due(1.2, t0 + 500ms, query), (std::vector<FaultAction>{{K::kRestart, "agent 2"}}));
  EXPECT_FALSE(schedule.restart_pending());
  running["agent 2"] = true;
  EXPECT_TRUE(schedule.due(1.9, t0 + 1s, query).empty());  // each fault once
  EXPECT_EQ(schedule.due(2.5, t0 + 1s, query), (std::vector<FaultAction>{{K::kKill, "coordinator"}}));
  EXPECT_FALSE(schedule.restart_pending());  // the coordinator is not started again
  running["coordinator"] = false;
  EXPECT_TRUE(schedule.due(100.0, t0 + 100s, query).empty());
}

TEST(FaultSchedule, AProcessNotRunningAtItsTimeIsKilledOnceItRuns) {
  FaultSchedule schedule(
      std::vector<core::ProcessFault>{{.kind = core::ProcessFaultKind::kKillAgent, .arm_id = 1, .t_s = 1.0, .restart_after_s = {}}});
  bool runs = false;
  const auto query = [&](const std::string&) -> std::optional<bool> { return runs; };
  EXPECT_TRUE(schedule.due(5.0, SteadyClock::now(), query).empty());
  runs = true;
  EXPECT_EQ(schedule.due(5.0, SteadyClock::now(), query).size(), 1u);
}

// The plant announces its time at the first step whose time reaches each fault's t_s, as
// FaultSchedule::due decides it, whatever the division rounds to: step 1001's time is
// 1001 × 0.001 = 1.0010000000000001, whose quotient by 0.001 rounds up past 1001.
TEST(FaultSchedule, ThePlantAnnouncesAtTheFirstStepWhereAFaultIsDue) {
  core::SystemSpec spec = three_arms();
  spec.control_period_s = 0.001;
  spec.duration_s = 20.0;
  const auto kill = [](std::uint32_t arm, double t_s) {
    return core::ProcessFault{.kind = core::ProcessFaultKind::kKillAgent, .arm_id = arm, .t_s = t_s, .restart_after_s = {}};
  };
  spec.faults.processes = {kill(1, 6.0),         kill(2, 1001 * 0.001), kill(3, 3.0005),
                           kill(1, 0.0),         kill(2, 25.0),         kill(3, 1.001)};
  const std::vector<std::uint64_t> steps = core::process_fault_steps(spec);
  EXPECT_EQ(steps, (std::vector<std::uint64_t>{0, 1001, 1001, 3001, 6000}));  // sorted; 25 s is after the run
  FaultSchedule schedule(spec.faults.processes);
  const auto running = [](const std::string&) -> std::optional<bool> { return true; };
  for (const std::uint64_t k : {0u, 1001u, 3001u, 6000u}) {
    const auto step = static_cast<std::int64_t>(k);
    if (step > 0) {
      EXPECT_TRUE(schedule.due(spec.time_of_step(step - 1), SteadyClock::now(), running).empty()) << k;
    }
    const auto announced_here = static_cast<std::size_t>(std::count(steps.begin(), steps.end(), k));
    EXPECT_EQ(schedule.due(spec.time_of_step(step), SteadyClock::now(), running).size(), announced_here) << k;
  }
}

Child ended(const std::string& name, int status, bool killed_by_fault = false) {
  Child c;
  c.name = name;
  c.status = status;
  c.killed_by_fault = killed_by_fault;
  return c;
}

// armada run may run at SCHED_FIFO (it carries out the faults); the coordinator, recorder and
// view it starts must not inherit that, so each child starts at normal scheduling.
TEST(Supervision, ChildrenStartAtNormalSchedulingWhateverTheLauncherRunsAt) {
  if (const auto refusal = realtime_refusal(10)) GTEST_SKIP() << *refusal;
  const std::string log = ::testing::TempDir() + "armada-child-policy.log";
  pid_t pid = -1;
  int launcher_policy = -1;
  int status = -1;
  std::thread launcher([&] {  // a thread of its own, so the test process keeps its scheduling
    sched_param fifo{};
    fifo.sched_priority = 10;
    ASSERT_EQ(pthread_setschedparam(pthread_self(), SCHED_FIFO, &fifo), 0);
    launcher_policy = sched_getscheduler(0);
    // Field 41 of /proc/PID/stat is the scheduling policy (0 = SCHED_OTHER, 1 = SCHED_FIFO).
    pid = start_child({.binary = "/bin/sh", .args = {"-c", "cut -d' ' -f41 /proc/$$/stat"}, .env = {},
                       .log_path = log, .append_log = false, .stdin_path = {},
                       .control_socket = false, .stdout_path = {}, .own_process_group = false});
    // Waited for on this thread: a child's parent-death signal (SIGTERM) fires when the thread
    // that forked it ends, which would kill a slow child before it answered.
    if (pid > 0) (void)::waitpid(pid, &status, 0);
  });
  launcher.join();
  ASSERT_EQ(launcher_policy, SCHED_FIFO);
  ASSERT_GT(pid, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  std::ifstream in(log);
  std::string policy;
  in >> policy;
  EXPECT_EQ(policy, "0");
}

TEST(Supervision, HowEachEndCounts) {
  const int exit0 = W_EXITCODE(0, 0), exit1 = W_EXITCODE(1, 0), exit3 = W_EXITCODE(3, 0), sigkill = SIGKILL;
  EXPECT_EQ(classify_end(ended("plant", exit0), false), EndKind::kPlantResult);
  EXPECT_EQ(classify_end(ended("plant", exit1), false), EndKind::kPlantResult);  // not converged is a result
  EXPECT_EQ(classify_end(ended("plant", exit3), false), EndKind::kFailure);
  EXPECT_EQ(classify_end(ended("plant", sigkill), false), EndKind::kFailure);
  EXPECT_EQ(classify_end(ended("agent 2", sigkill, true), false), EndKind::kFaultKill);
  EXPECT_EQ(classify_end(ended("agent 2", exit3, true), false), EndKind::kFailure);  // failed before the kill
  EXPECT_EQ(classify_end(ended("agent 2", sigkill), false), EndKind::kFailure);
  // Exit 0 before the plant's end: it saw the plant's DONE first, or it was stopped mid-run.
  EXPECT_EQ(classify_end(ended("agent 2", exit0), false), EndKind::kAgentEndedEarly);
  EXPECT_EQ(classify_end(ended("agent 2", exit0), true), EndKind::kFine);
  EXPECT_EQ(classify_end(ended("recorder", SIGKILL), false), EndKind::kObserverDown);
  EXPECT_EQ(classify_end(ended("view", exit0), false), EndKind::kObserverDown);
  EXPECT_EQ(classify_end(ended("recorder", exit3), true), EndKind::kFine);
  EXPECT_EQ(classify_end(ended("agent 2", exit3), true), EndKind::kFine);  // after the plant's DONE
  EXPECT_EQ(classify_end(ended("coordinator", exit3), false), EndKind::kCoordinatorDown);
  EXPECT_EQ(classify_end(ended("coordinator", exit3), true), EndKind::kFine);

  const Child a1 = ended("agent 1", exit3), plant = ended("plant", exit3), a2 = ended("agent 2", exit3);
  EXPECT_EQ(cause_of({&a1, &plant, &a2}), &plant);  // the others follow from the plant's
  EXPECT_EQ(cause_of({&a2, &a1}), &a2);
}

ChildPlan shell(const std::string& name, const std::string& script, const std::string& dir) {
  return {.name = name,
          .spec = {.binary = "/bin/sh", .args = {"-c", script}, .env = {}, .log_path = dir + "/" + name + ".log",
                   .append_log = false, .stdin_path = {}, .control_socket = false, .stdout_path = {},
                   .own_process_group = false},
          .host = {}};
}

SupervisionHooks quick_hooks(const std::string& logs_dir) {
  SupervisionHooks hooks;
  hooks.poll = std::chrono::milliseconds(10);
  hooks.logs_dir = logs_dir;
  return hooks;
}

sigset_t no_signals() {
  sigset_t none;
  sigemptyset(&none);
  return none;
}

TEST(Supervisor, StopAllTermsAndKillsWhoeverOutlivesTheGrace) {
  const std::string dir = temp_dir("stop");
  Supervisor supervisor(no_signals());
  supervisor.spawn(shell("stubborn", "trap '' TERM; echo ready; while :; do :; done", dir));
  supervisor.spawn(shell("polite", "exec sleep 10", dir));
  const auto until = SteadyClock::now() + 5s;  // a loaded machine may take a while to start a shell
  while (std::ifstream(dir + "/stubborn.log").peek() == EOF && SteadyClock::now() < until) std::this_thread::sleep_for(5ms);
  const auto started = SteadyClock::now();
  supervisor.stop_all(300ms);
  EXPECT_GE(SteadyClock::now() - started, 300ms);  // the stubborn one was given its grace
  EXPECT_FALSE(supervisor.any_running());
  const int polite = supervisor.find("polite")->status, stubborn = supervisor.find("stubborn")->status;
  EXPECT_TRUE(WIFSIGNALED(polite) && WTERMSIG(polite) == SIGTERM) << describe_exit(polite);
  EXPECT_TRUE(WIFSIGNALED(stubborn) && WTERMSIG(stubborn) == SIGKILL) << describe_exit(stubborn);
  std::filesystem::remove_all(dir);
}

TEST(Supervisor, RestartAppendsToTheLog) {
  const std::string dir = temp_dir("restart");
  Supervisor supervisor(no_signals());
  Child& child = supervisor.spawn(shell("agent 1", "echo run", dir));
  for (int round = 0; round < 2; ++round) {
    while (supervisor.any_running()) {
      (void)supervisor.wait_event(5ms);
      (void)supervisor.reap();
    }
    if (round == 0) supervisor.restart(child);
  }
  std::ifstream log(dir + "/agent 1.log");
  std::stringstream text;
  text << log.rdbuf();
  EXPECT_EQ(text.str(), "run\nrun\n");
  std::filesystem::remove_all(dir);
}

TEST(Supervision, ThePlantsResultEndsTheRun) {
  const std::string dir = temp_dir("result");
  Supervisor supervisor(no_signals());
  supervisor.spawn(shell("plant", "exit 1", dir));
  supervisor.spawn(shell("agent 1", "exit 0", dir));
  const SupervisionEnd end = supervise(supervisor, quick_hooks(dir));
  EXPECT_TRUE(end.plant_finished);
  EXPECT_EQ(end.code, kExitNotConverged);
  std::filesystem::remove_all(dir);
}

TEST(Supervision, AFailureIsNamedWithItsLastLogLinesAndEveryoneIsStopped) {
  const std::string dir = temp_dir("failure");
  Supervisor supervisor(no_signals());
  supervisor.spawn(shell("agent 1", "echo the agent ends; exit 3", dir));
  supervisor.spawn(shell("plant", "sleep 0.2; echo agent 1 went silent; exit 3", dir));
  supervisor.spawn(shell("agent 2", "exec sleep 10", dir));
  testing::internal::CaptureStderr();
  const SupervisionEnd end = supervise(supervisor, quick_hooks(dir));
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_FALSE(end.plant_finished);
  EXPECT_EQ(end.code, kExitRuntime);
  EXPECT_FALSE(supervisor.any_running());
  const pid_t plant = supervisor.find("plant")->pid;
  EXPECT_NE(err.find("armada run: error: plant (pid " + std::to_string(plant) +
                     ") exited with code 3\n    agent 1 went silent\n"),
            std::string::npos)
      << err;
  EXPECT_NE(err.find("armada run: then also ended: agent 1\n"), std::string::npos) << err;
  EXPECT_NE(err.find("armada run: stopped every process; logs in " + dir), std::string::npos) << err;
  std::filesystem::remove_all(dir);
}

// A hosts file's `respawn: ["plant"]`: the plant, dead, starts again by its restart spec (as
// --resume OUT resumes it) and finishes the run; an agent's death is not supervised then.
TEST(Supervision, OnlyTheRolesAskedForStartAgainAndThePlantByItsRestartSpec) {
  const std::string dir = temp_dir("respawn-roles");
  SupervisionHooks hooks = quick_hooks(dir);
  hooks.respawn = {.enabled = true, .roles = {"plant"}, .delay = 10ms, .limit = 5, .window = 10000ms};
  {
    Supervisor supervisor(no_signals());
    ChildPlan plant = shell("plant", "sleep 0.1; echo first start; exit 3", dir);
    plant.restart_spec = shell("plant", "echo resumed; exit 0", dir).spec;
    supervisor.spawn(plant);
    supervisor.spawn(shell("agent 1", "sleep 0.5; exit 0", dir));  // ends on the plant's DONE, as agents do
    testing::internal::CaptureStderr();
    const SupervisionEnd end = supervise(supervisor, hooks);
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_TRUE(end.plant_finished) << err;
    EXPECT_EQ(end.code, 0) << err;
    EXPECT_NE(err.find("plant started again"), std::string::npos) << err;
    std::ifstream log(dir + "/plant.log");
    std::stringstream text;
    text << log.rdbuf();
    EXPECT_EQ(text.str(), "first start\nresumed\n");
  }
  {
    Supervisor supervisor(no_signals());
    supervisor.spawn(shell("plant", "exec sleep 10", dir));
    supervisor.spawn(shell("agent 1", "sleep 0.1; exit 3", dir));
    testing::internal::CaptureStderr();
    const SupervisionEnd end = supervise(supervisor, hooks);
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_FALSE(end.plant_finished);
    EXPECT_EQ(end.code, kExitRuntime) << err;
    EXPECT_EQ(err.find("starting it again"), std::string::npos) << err;
  }
  // Exit 2 (bad input, a refused start) is not started again: that cannot mend it.
  {
    Supervisor supervisor(no_signals());
    SupervisionHooks every_role = hooks;
    every_role.respawn.roles.clear();
    supervisor.spawn(shell("plant", "exec sleep 10", dir));
    supervisor.spawn(shell("agent 1", "sleep 0.1; exit 2", dir));
    testing::internal::CaptureStderr();
    const SupervisionEnd end = supervise(supervisor, every_role);
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_EQ(end.code, kExitRuntime) << err;
    EXPECT_EQ(err.find("starting it again"), std::string::npos) << err;
  }
  // A plant without a restart spec (--no-checkpoint) is not started again, even when asked.
  {
    Supervisor supervisor(no_signals());
    supervisor.spawn(shell("plant", "sleep 0.1; exit 3", dir));
    testing::internal::CaptureStderr();
    const SupervisionEnd end = supervise(supervisor, hooks);
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_EQ(end.code, kExitRuntime) << err;
    EXPECT_EQ(err.find("starting it again"), std::string::npos) << err;
  }
  std::filesystem::remove_all(dir);
}

TEST(MergeLinkReports, AgentsLinksInArmOrderThenThePlantsWithRejectionsAndDroppedTerms) {
  const std::string dir = temp_dir("links");
  for (std::uint32_t id : {2u, 1u}) {
    record::LinkReport report;
    report.add_links()->set_name("agent " + std::to_string(3 - id) + " -> agent " + std::to_string(id));
    report.set_edge_terms_dropped(id * 10);
    record::Rejection* r = report.add_rejections();
    r->set_process("agent " + std::to_string(id));
    r->set_count(id);
    io::write_text_file(dir + "/agent-" + std::to_string(id) + ".json", io::to_json(report));
  }
  record::RunSummary summary;
  summary.add_links()->set_name("agent 1 -> plant");
  summary.add_rejections()->set_process("plant");
  testing::internal::CaptureStderr();
  merge_link_reports(summary, three_arms(), dir);
  const std::string err = testing::internal::GetCapturedStderr();
  ASSERT_EQ(summary.links_size(), 3);
  EXPECT_EQ(summary.links(0).name(), "agent 2 -> agent 1");
  EXPECT_EQ(summary.links(1).name(), "agent 1 -> agent 2");
  EXPECT_EQ(summary.links(2).name(), "agent 1 -> plant");
  EXPECT_EQ(summary.edge_terms_dropped(), 30u);
  ASSERT_EQ(summary.rejections_size(), 3);
  EXPECT_EQ(summary.rejections(1).process(), "agent 1");
  EXPECT_NE(err.find("armada run: warning: no link records from agent 3"), std::string::npos) << err;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace armada::runtime
