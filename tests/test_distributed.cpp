// The distributed system as processes: plant, coordinator and one agent per arm over DDS
// (loopback, a domain no other test holds). These are the slow tests: each runs the whole loop.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <thread>

#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>

#include <gtest/gtest.h>

#include "armada/runtime/shared/domain_lease.hpp"
#include "armada/runtime/shared/rejections.hpp"
#include "process_helpers.hpp"
#include "record.pb.h"

namespace armada::test {
namespace {

using std::chrono::seconds;

class Distributed : public ::testing::Test {
 protected:
  runtime::DomainLease lease_{1 + static_cast<int>(::getpid() % 200)};
  bool compare_links_ = true;  // false when agents restart: their link records cover their own lives
  int domain() const { return lease_.domain_id(); }
  std::string domain_arg() const { return std::to_string(domain()); }

  // armada sim and armada run (lockstep) of one scenario must agree bit for bit.
  // `during` runs once the distributed run has started (e.g. a rogue participant beside it).
  void expect_run_equals_sim(const std::string& scenario, seconds limit, record::RunSummary* run_summary = nullptr,
                             const std::vector<std::string>& extra = {},
                             const std::function<void(const std::string& dir)>& during = {}) {
    // A shipped scenario's name, or an absolute path.
    const std::string path = scenario.front() == '/' ? scenario : scenario_file(scenario);
    const std::string dir = fresh_dir(std::filesystem::path(scenario).stem().string());
    std::vector<std::string> sim_args = {"sim", path, "--out", dir + "/sim", "--quiet"};
    std::vector<std::string> run_args = {"run", path, "--out", dir + "/run", "--domain", domain_arg()};
    sim_args.insert(sim_args.end(), extra.begin(), extra.end());
    run_args.insert(run_args.end(), extra.begin(), extra.end());
    const Process sim = spawn(binary("armada"), sim_args, dir + "/sim.log");
    ASSERT_EQ(exit_code(wait_for(sim, limit)), 0) << slurp(dir + "/sim.log");
    const Process run = spawn(binary("armada"), run_args, dir + "/run.log");
    if (during) during(dir);
    ASSERT_EQ(exit_code(wait_for(run, limit)), 0) << slurp(dir + "/run.log");

    record::RunSummary from_sim = read_summary(dir + "/sim");
    record::RunSummary from_run = read_summary(dir + "/run");
    if (run_summary) *run_summary = from_run;
    EXPECT_TRUE(from_run.converged());
    EXPECT_EQ(from_run.timing().mode(), "lockstep");
    EXPECT_EQ(from_run.timing().ticks(), from_run.steps());
    EXPECT_EQ(from_run.timing().late_commands(), 0u);
    if (!during) {
      EXPECT_EQ(from_run.timing().rejected_samples(), 0u);
      EXPECT_EQ(from_run.rejections_size(), 0);
    }
    // Bit-identical: the same law on the same doubles in the same order, only carried by DDS.
    from_sim.clear_source();
    from_run.clear_source();
    from_run.clear_timing();
    from_run.clear_rejections();      // what the processes refused: nothing of it was used
    from_run.clear_process_events();  // kills and restarts: the simulator has no processes
    for (auto& arm : *from_run.mutable_arms()) arm.clear_invalid_commands();  // counted, not used
    if (!compare_links_) {
      from_sim.clear_links();
      from_run.clear_links();
    }
    std::string diff;
    google::protobuf::util::MessageDifferencer differencer;
    differencer.ReportDifferencesToString(&diff);
    EXPECT_TRUE(differencer.Compare(from_sim, from_run)) << diff;
    EXPECT_EQ(slurp(dir + "/sim/trajectory.csv"), slurp(dir + "/run/trajectory.csv"));
    EXPECT_TRUE(processes_on_domain(domain()).empty());
  }
};

// Horizons: the scenario files' durations (Case 1 and 2: 20 s, Case 3: 200 s, see
// test_scenario.cpp); a lockstep step costs ≈ 0.5 ms of wall time here, so the limits leave 3×.
// The plant judges with the links into it; the agents keep the others. Once armada run has merged
// their records, the verdict is judged on every link again: positions that never arrive make a
// run no-data in sim and in run alike (the plant alone had called it stalled).
TEST_F(Distributed, ARunWhoseNeighbourLinksDeliverNothingIsJudgedAsInSim) {
  const std::string dir = fresh_dir("no-data");
  const std::vector<std::string> extra = {"--duration", "0.3", "--neighbour-loss", "1"};
  const Process sim = spawn(binary("armada"), concat({"sim", scenario_file("paper-case1"), "--out", dir + "/sim", "--quiet"}, extra),
                            dir + "/sim.log");
  ASSERT_EQ(exit_code(wait_for(sim, seconds(60))), 1) << slurp(dir + "/sim.log");
  const Process run = spawn(binary("armada"),
                            concat({"run", scenario_file("paper-case1"), "--out", dir + "/run", "--domain", domain_arg()}, extra),
                            dir + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(120))), 1) << slurp(dir + "/run.log");
  const record::RunSummary from_sim = read_summary(dir + "/sim"), from_run = read_summary(dir + "/run");
  EXPECT_EQ(from_sim.verdict(), "no-data") << from_sim.verdict_text();
  EXPECT_EQ(from_run.verdict(), from_sim.verdict()) << from_run.verdict_text();
  EXPECT_EQ(from_run.verdict_text(), from_sim.verdict_text());
}

// A lockstep run that fails gets its verdict confirmed by rerun as sim's does, by armada run after
// the run (the plant ends at once on its DONE, with the others): the far start that stalls, whose
// monitors had said sampling. The same verdict, text, notes and reruns as sim's.
TEST_F(Distributed, ALockstepRunsVerdictIsConfirmedByRerunAsSimsIs) {
  const std::string dir = fresh_dir("confirmed");
  const std::string scenario = scenario_file("verdicts/case1-far-stall");
  const Process sim = spawn(binary("armada"), {"sim", scenario, "--out", dir + "/sim", "--quiet"}, dir + "/sim.log");
  ASSERT_EQ(exit_code(wait_for(sim, seconds(120))), 1) << slurp(dir + "/sim.log");
  const Process run = spawn(binary("armada"), {"run", scenario, "--out", dir + "/run", "--domain", domain_arg(), "--quiet"},
                            dir + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(240))), 1) << slurp(dir + "/run.log");
  const record::RunSummary from_sim = read_summary(dir + "/sim"), from_run = read_summary(dir + "/run");
  EXPECT_EQ(from_sim.verdict(), "stalled") << from_sim.verdict_text();
  EXPECT_EQ(from_sim.verdict_check(), "confirmed by rerun");
  EXPECT_EQ(from_run.verdict(), from_sim.verdict()) << from_run.verdict_text();
  EXPECT_EQ(from_run.verdict_text(), from_sim.verdict_text());
  EXPECT_EQ(from_run.verdict_check(), from_sim.verdict_check());
  ASSERT_EQ(from_run.verdict_reruns_size(), 2);
  EXPECT_EQ(from_run.verdict_reruns(1), from_sim.verdict_reruns(1));
  ASSERT_GE(from_run.verdict_warnings_size(), 1);
  EXPECT_EQ(from_run.verdict_warnings(0), from_sim.verdict_warnings(0));
}

// The benchmark's anchor (bench/pattern_floor.cpp): lockstep's messages with no work in them.
// A run that ends has moved every message of every step (a missing one stalls the next step);
// the count is the pattern's: 3 states, 3 commands and 2 positions per edge of the triangle.
TEST_F(Distributed, ThePatternFloorMovesLockstepsMessagesAndEnds) {
  const std::string dir = fresh_dir("pattern-floor");
  const Process floor = spawn(binary("armada_pattern_floor"),
                              {scenario_file("triangle3"), "--steps", "300", "--warmup", "30", "--domain", domain_arg()},
                              dir + "/floor.log");
  ASSERT_EQ(exit_code(wait_for(floor, seconds(120))), 0) << slurp(dir + "/floor.log");
  const std::string out = slurp(dir + "/floor.log");
  EXPECT_NE(out.find("\"arms\": 3, \"edges\": 3, \"messages_per_step\": 12, \"steps\": 300,"), std::string::npos) << out;
  EXPECT_NE(out.find("\"steps_per_s\": "), std::string::npos) << out;
  EXPECT_TRUE(processes_on_domain(domain()).empty());

  const Process bad = spawn(binary("armada_pattern_floor"), {dir + "/missing.txtpb", "--domain", domain_arg()},
                            dir + "/bad.log");
  EXPECT_EQ(exit_code(wait_for(bad, seconds(30))), 2);
  EXPECT_NE(slurp(dir + "/bad.log").find("missing.txtpb: cannot open scenario file"), std::string::npos)
      << slurp(dir + "/bad.log");
}

TEST_F(Distributed, LockstepCase1EqualsSimBitForBit) { expect_run_equals_sim("paper-case1", seconds(120)); }
TEST_F(Distributed, LockstepCase2EqualsSimBitForBit) { expect_run_equals_sim("paper-case2", seconds(120)); }
TEST_F(Distributed, LockstepCase3EqualsSimBitForBit) { expect_run_equals_sim("paper-case3", seconds(600)); }

TEST_F(Distributed, LockstepWithImpairedLinksEqualsSim) {
  // 10 ms and 20 % loss on neighbour links, 10 % loss on commands: the same
  // seeded decisions in every process as in the simulator.
  record::RunSummary s;
  ASSERT_NO_FATAL_FAILURE(expect_run_equals_sim("paper-case1", seconds(120), &s,
                                                 {"--neighbour-delay", "0.01", "--neighbour-loss", "0.2", "--command-loss", "0.1"}));
  ASSERT_EQ(s.links_size(), 18);
  std::uint64_t dropped = 0;
  for (const auto& l : s.links()) dropped += l.dropped();
  EXPECT_GT(dropped, 10000u);  // ≈ 0.2 · 10 links · 20001 + 0.1 · 4 · 20001
}

TEST_F(Distributed, FormationChangeMidRunIsFollowed) {
  record::RunSummary s;
  ASSERT_NO_FATAL_FAILURE(expect_run_equals_sim("paper-case1-resize", seconds(240), &s));
  ASSERT_EQ(s.revisions_size(), 2);
  EXPECT_TRUE(s.revisions(0).converged());
  EXPECT_TRUE(s.revisions(1).converged());
  EXPECT_GT(s.revisions(1).settle_time_s(), 20.0);  // revision 2 takes effect at t = 20 s
  for (const auto& e : s.edges()) {
    // Scale 1.25 of the 0.4 m square: sides 0.5 m, the diagonal (1, 3) 0.5·√2 m (round-off only).
    const double expected = e.tail() == 1 && e.head() == 3 ? 0.5 * std::sqrt(2.0) : 0.5;
    EXPECT_NEAR(e.distance_desired_m(), expected, 1e-12);
    EXPECT_NEAR(e.distance_final_m(), expected, s.tolerance_m());
  }
}

TEST_F(Distributed, MissingAgentIsNamed) {
  const std::string dir = fresh_dir("missing");
  const std::string s = scenario_file("paper-case1");
  const std::vector<std::string> common = {s, "--domain", domain_arg(), "--start-timeout", "4"};
  std::vector<Process> others;
  others.push_back(spawn(binary("armada-coordinator"), common, dir + "/coordinator.log"));
  for (const char* id : {"1", "2", "3"}) {
    others.push_back(spawn(binary("armada-agent"), concat(common, {"--id", id}), dir + "/agent" + id + ".log"));
  }
  const Process plant = spawn(binary("armada-plant"), concat(common, {"--out", dir}), dir + "/plant.log");
  EXPECT_EQ(exit_code(wait_for(plant, seconds(30))), 3);
  const std::string log = slurp(dir + "/plant.log");
  EXPECT_NE(log.find("agent 4 did not report ready within 4 s"), std::string::npos) << log;
  for (const Process& p : others) {
    ::kill(p.pid, SIGTERM);
    (void)wait_for(p, seconds(15));
  }
  EXPECT_TRUE(processes_on_domain(domain()).empty());
}

TEST_F(Distributed, DuplicateAgentIdIsRefused) {
  const std::string dir = fresh_dir("duplicate");
  const std::vector<std::string> args = {scenario_file("paper-case1"), "--domain", domain_arg(), "--id", "2",
                                         "--start-timeout", "15"};
  const Process first = spawn(binary("armada-agent"), args, dir + "/first.log");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // the first one is up and heard
  const Process second = spawn(binary("armada-agent"), args, dir + "/second.log");
  EXPECT_EQ(exit_code(wait_for(second, seconds(10))), 2);
  const std::string log = slurp(dir + "/second.log");
  EXPECT_NE(log.find("arm 2 already has an agent (pid " + std::to_string(first.pid)), std::string::npos) << log;
  EXPECT_EQ(::waitpid(first.pid, nullptr, WNOHANG), 0);  // the first one is unaffected
  ::kill(first.pid, SIGTERM);
  EXPECT_EQ(exit_code(wait_for(first, seconds(10))), 3);  // stopped before any formation came
}

// The start-up waits (the plant's for another plant and for its peers, the agent's for a
// duplicate and for the formation) block on the waitset. A loop that left the coordinator's
// formation in its reader spun instead, a core for a second per process; at SCHED_FIFO
// (real time, as the test showed first, and now lockstep too), a restarted agent's spin kept the running arms' threads off that core long enough
// for the plant's watchdog to engage on arms whose agents never left.
TEST_F(Distributed, StartUpWaitsBlockInsteadOfSpinning) {
  const std::string dir = fresh_dir("start-up-cpu");
  const std::vector<std::string> common = {scenario_file("paper-case1"), "--domain", domain_arg()};
  const Process coordinator = spawn(binary("armada-coordinator"), common, dir + "/coordinator.log");
  const Process plant = spawn(binary("armada-plant"), concat(common, {"--out", dir}), dir + "/plant.log");
  const Process agent = spawn(binary("armada-agent"), concat(common, {"--id", "2"}), dir + "/agent.log");
  // Past both 1 s listening phases, with the formation published: the plant now waits for the
  // missing agents, the agent for the plant's start.
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const auto cpu_seconds = [](pid_t pid) {
    std::istringstream stat(slurp("/proc/" + std::to_string(pid) + "/stat"));
    std::string field;
    double ticks = 0.0;
    for (int i = 1; i <= 15 && stat >> field; ++i) {
      if (i >= 14) ticks += std::stod(field);  // utime, stime
    }
    return ticks / static_cast<double>(::sysconf(_SC_CLK_TCK));
  };
  // Still waiting, not ended early (which would read as little CPU too).
  for (const Process* p : {&plant, &agent, &coordinator}) ASSERT_EQ(::waitpid(p->pid, nullptr, WNOHANG), 0) << p->log_path;
  // Blocking, each takes some 10 ms of CPU; the spin this guards against took the whole 1 s
  // listening phase (1.0 s of CPU measured), and over 0.3 s even on a core shared with a parallel
  // test. Under the sanitizers a process's start-up alone took 0.30-0.36 s on a slow host: there
  // the bound only catches a spin on a core of its own, and the plain build guards the rest.
  const double bound = kSanitized ? 0.8 : 0.3;
  EXPECT_LT(cpu_seconds(plant.pid), bound) << slurp(dir + "/plant.log");
  EXPECT_LT(cpu_seconds(agent.pid), bound) << slurp(dir + "/agent.log");
  EXPECT_LT(cpu_seconds(coordinator.pid), bound) << slurp(dir + "/coordinator.log");
  for (const Process* p : {&agent, &plant, &coordinator}) {
    ::kill(p->pid, SIGTERM);
    (void)wait_for(*p, seconds(10));
  }
}

TEST_F(Distributed, KilledAgentIsReportedAndNothingIsLeftBehind) {
  const std::string dir = fresh_dir("kill");
  const Process run = spawn(binary("armada"), {"run", scenario_file("paper-case1"), "--out", dir, "--domain", domain_arg()},
                            dir + "/run.log");
  // Wait until the run is under way (the plant writes its trajectory once it runs).
  const auto until = std::chrono::steady_clock::now() + seconds(30);
  while (!std::filesystem::exists(dir + "/trajectory.csv.partial") && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  pid_t victim = -1;
  for (pid_t p : processes_on_domain(domain())) {
    const std::string cmdline = slurp("/proc/" + std::to_string(p) + "/cmdline");
    if (cmdline.find("armada-agent") != std::string::npos && cmdline.find(std::string("--id") + '\0' + "3" + '\0') != std::string::npos) {
      victim = p;
    }
  }
  ASSERT_GT(victim, 0) << slurp(dir + "/run.log");
  ::kill(victim, SIGKILL);
  EXPECT_EQ(exit_code(wait_for(run, seconds(30))), 3);
  const std::string log = slurp(dir + "/run.log");
  EXPECT_NE(log.find("agent 3 (pid " + std::to_string(victim) + ") killed by signal 9"), std::string::npos) << log;
  EXPECT_TRUE(processes_on_domain(domain()).empty());
}

TEST_F(Distributed, InterruptStopsEveryProcess) {
  const std::string dir = fresh_dir("interrupt");
  const Process run = spawn(binary("armada"), {"run", scenario_file("paper-case1"), "--out", dir, "--domain", domain_arg()},
                            dir + "/run.log");
  const auto until = std::chrono::steady_clock::now() + seconds(30);
  while (!std::filesystem::exists(dir + "/trajectory.csv.partial") && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ::kill(run.pid, SIGINT);
  EXPECT_EQ(exit_code(wait_for(run, seconds(20))), 128 + SIGINT);
  EXPECT_TRUE(processes_on_domain(domain()).empty());
}

// A second run on a domain in use is refused at once — through armada run (the domain's lease)
// and by hand (the plant sees the other run's plant) — and the first run finishes untouched.
TEST_F(Distributed, ASecondRunOnAHeldDomainIsRefusedAndTheFirstFinishesUntouched) {
  const std::string dir = fresh_dir("held-domain");
  // 60 s of Case 1: several seconds of lockstep on a fast day, so the first run still runs when the
  // second comes (20 s took under 3 s here).
  const Process first = spawn(binary("armada"), {"run", scenario_file("paper-case1"), "--out", dir + "/first",
                                                  "--domain", domain_arg(), "--csv-every", "100", "--duration", "60"},
                              dir + "/first.log");
  std::this_thread::sleep_for(seconds(3));  // the first run's processes are up and running
  const Process second = spawn(binary("armada"), {"run", scenario_file("paper-case1"), "--out", dir + "/second",
                                                   "--domain", domain_arg()},
                               dir + "/second.log");
  // The test holds the domain's lease for its runs; the first run holds the run lock inside it.
  // Refused at once (about 1 s); the limits leave room for a sanitizer build's slow exit.
  EXPECT_EQ(exit_code(wait_for(second, seconds(30))), 2) << slurp(dir + "/second.log");
  EXPECT_NE(slurp(dir + "/second.log").find("is in use by another armada run"), std::string::npos)
      << slurp(dir + "/second.log");
  const Process plant = spawn(binary("armada-plant"), {scenario_file("paper-case1"), "--domain", domain_arg(),
                                                        "--out", dir + "/by-hand"},
                              dir + "/plant.log");
  EXPECT_EQ(exit_code(wait_for(plant, seconds(30))), 2) << slurp(dir + "/plant.log");
  EXPECT_NE(slurp(dir + "/plant.log").find("already has a running plant"), std::string::npos) << slurp(dir + "/plant.log");
  EXPECT_FALSE(std::filesystem::exists(dir + "/by-hand/summary.json"));
  ASSERT_EQ(exit_code(wait_for(first, seconds(120))), 0) << slurp(dir + "/first.log");
  const record::RunSummary s = read_summary(dir + "/first");
  EXPECT_TRUE(s.converged());
  EXPECT_EQ(s.timing().ticks(), 60001u);
}

// The coordinator is not in the loop: killed without a schedule, the run goes on to its end
// (every process already holds the formation), and armada run says what happened.
TEST_F(Distributed, AnUnscheduledCoordinatorKillDoesNotStopTheRun) {
  const std::string dir = fresh_dir("coordinator-kill");
  // 60 s of Case 1: the run must outlast the 3 s armada run waits before it calls a coordinator's
  // end a death (it may have seen the plant's DONE), which 20 s of lockstep did not on a fast day.
  const Process run = spawn(binary("armada"), {"run", scenario_file("paper-case1"), "--out", dir, "--domain",
                                                domain_arg(), "--csv-every", "100", "--duration", "60"},
                            dir + "/run.log");
  const auto until = std::chrono::steady_clock::now() + seconds(30);
  while (!std::filesystem::exists(dir + "/trajectory.csv.partial") && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  bool killed = false;
  for (const pid_t pid : processes_on_domain(domain())) {
    if (slurp("/proc/" + std::to_string(pid) + "/cmdline").find("armada-coordinator") != std::string::npos) {
      killed = ::kill(pid, SIGKILL) == 0;
    }
  }
  EXPECT_TRUE(killed);
  ASSERT_EQ(exit_code(wait_for(run, seconds(60))), 0) << slurp(dir + "/run.log");
  EXPECT_NE(slurp(dir + "/run.log").find("coordinator (pid"), std::string::npos) << slurp(dir + "/run.log");
  EXPECT_NE(slurp(dir + "/run.log").find("the run goes on without it"), std::string::npos);
  EXPECT_TRUE(read_summary(dir).converged());
}

// A coordinator ends with its run: here the plant fails at start-up (no agents came) and says so.
TEST_F(Distributed, TheCoordinatorEndsWhenThePlantFailsAtStartUp) {
  const std::string dir = fresh_dir("coordinator-ends");
  const Process coordinator = spawn(binary("armada-coordinator"), {scenario_file("paper-case1"), "--domain",
                                                                    domain_arg()},
                                    dir + "/coordinator.log");
  const Process plant = spawn(binary("armada-plant"), {scenario_file("paper-case1"), "--domain", domain_arg(), "--out",
                                                        dir + "/out", "--start-timeout", "2"},
                              dir + "/plant.log");
  EXPECT_EQ(exit_code(wait_for(plant, seconds(20))), 3) << slurp(dir + "/plant.log");
  // The plant's FAILED reaches it within a heartbeat; 20 s also covers the 5 s silence rule
  // and a sanitizer build's slow exit.
  EXPECT_EQ(exit_code(wait_for(coordinator, seconds(20))), 3) << slurp(dir + "/coordinator.log");
  EXPECT_NE(slurp(dir + "/coordinator.log").find("did not report ready"), std::string::npos)
      << slurp(dir + "/coordinator.log");
}

// Processes started by hand with different scenario files: the plant refuses to start (exit 2),
// naming the process and the part that differs, and the others end with it.
TEST_F(Distributed, APlantRefusesAgentsStartedWithAnotherScenario) {
  const std::string dir = fresh_dir("other-scenario");
  std::string text = slurp(scenario_file("paper-case1"));
  const std::string pa = "arms { id: 4 actuation: PASSIVE_ACTIVE";
  text.replace(text.find(pa), pa.size(), "arms { id: 4 actuation: FULLY_ACTUATED");
  std::ofstream(dir + "/other.txtpb") << text;
  std::vector<Process> others;
  others.push_back(spawn(binary("armada-coordinator"), {scenario_file("paper-case1"), "--domain", domain_arg()},
                         dir + "/coordinator.log"));
  for (int id = 1; id <= 4; ++id) {
    others.push_back(spawn(binary("armada-agent"), {id == 4 ? dir + "/other.txtpb" : scenario_file("paper-case1"),
                                                    "--domain", domain_arg(), "--id", std::to_string(id)},
                           dir + "/agent-" + std::to_string(id) + ".log"));
  }
  const Process plant = spawn(binary("armada-plant"), {scenario_file("paper-case1"), "--domain", domain_arg(), "--out",
                                                        dir + "/out"},
                              dir + "/plant.log");
  EXPECT_EQ(exit_code(wait_for(plant, seconds(30))), 2) << slurp(dir + "/plant.log");
  EXPECT_NE(slurp(dir + "/plant.log").find("agent 4 (pid"), std::string::npos) << slurp(dir + "/plant.log");
  EXPECT_NE(slurp(dir + "/plant.log").find("its arm's actuation (FA/PA, joint-1 encoder) differ"), std::string::npos);
  for (const Process& p : others) EXPECT_NE(exit_code(wait_for(p, seconds(30))), 0);  // they end with the run
}

// Case 1 with every mass, inertia and gain scaled by 10⁴: the same motion, torques up to
// 1.4·10⁶ N m. The plant applies what the law computes (no size limit), so lockstep still
// equals sim (before, a 10⁶ N m plausibility limit rejected the genuine commands).
TEST_F(Distributed, LargeTorquesOfTheLawAreAppliedAndTheRunEqualsSim) {
  const std::string dir = fresh_dir("heavy-scenario");  // not the run's own: it makes that afresh
  std::string text = slurp(scenario_file("paper-case1"));
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"mass_kg: 1.2 inertia_kg_m2: 0.2250", "mass_kg: 12000 inertia_kg_m2: 2250"},
           {"mass_kg: 1.0 inertia_kg_m2: 0.1875", "mass_kg: 10000 inertia_kg_m2: 1875"},
           {"gains { kp: 800 kd: 600 }", "gains { kp: 8000000 kd: 6000000 }"}}) {
    text.replace(text.find(from), from.size(), to);
  }
  std::ofstream(dir + "/heavy.txtpb") << text;
  record::RunSummary s;
  ASSERT_NO_FATAL_FAILURE(expect_run_equals_sim(dir + "/heavy.txtpb", seconds(120), &s));
  EXPECT_TRUE(s.converged());
  EXPECT_EQ(s.timing().rejected_samples(), 0u);
}

// Two rogue participants write malformed samples on the plant's, agent 1's and agent 2's topics
// and the formation topic. One writes from the moment the run starts, through its start-up, with
// writers that say nothing of whose they are: every sample is refused as a foreign writer's, even
// the well-formed ones of step 0 that step order alone would have used. The other claims to be
// each topic's process and starts once the run is under way: its samples reach the content
// checks, each is rejected and counted by reason. Nothing of either is used — the run still
// equals armada sim bit for bit.
TEST_F(Distributed, RogueSamplesAreRejectedCountedAndNeverUsed) {
  record::RunSummary s;
  Process foreign, impersonator;
  ASSERT_NO_FATAL_FAILURE(expect_run_equals_sim("paper-case1", seconds(120), &s, {}, [&](const std::string& dir) {
    // 8 s: past a slow start-up (sanitizers, a loaded host) into the run.
    foreign = spawn(ARMADA_INJECT, {"--domain", domain_arg(), "--after", "0", "--for", "8"}, dir + "/foreign.log");
    const auto until = std::chrono::steady_clock::now() + seconds(60);
    while (!std::filesystem::exists(dir + "/run/trajectory.csv.partial") && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    // The plant writes the file before step 0; 0.3 s more is hundreds of steps at any speed seen.
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    impersonator = spawn(ARMADA_INJECT, {"--domain", domain_arg(), "--as-owner", "--after", "0", "--for", "2"},
                         dir + "/impersonator.log");
  }));
  EXPECT_EQ(exit_code(wait_for(foreign, seconds(30))), 0);
  EXPECT_EQ(exit_code(wait_for(impersonator, seconds(30))), 0);
  std::map<std::string, std::map<std::string, std::uint64_t>> counts;  // process → reason → count
  for (const auto& r : s.rejections()) counts[r.process()][r.reason()] += r.count();
  for (const char* process : {"plant", "agent 1", "agent 3"}) {  // commands 1; states 1; positions 2 (agents 1, 3)
    EXPECT_GT(counts[process][runtime::kForeignWriter], 0u) << process;
  }
  // No "value out of range": a torque is never refused for its size, which the same law in
  // `armada sim` may compute (a limit, if any, would come from the scenario).
  for (const char* reason : {"non-finite value", "claims another arm's id",
                             "step ahead of the plant", "step went backwards", "formation revision refused"}) {
    EXPECT_GT(counts["plant"][reason], 0u) << "plant: " << reason;
  }
  for (const char* reason : {"non-finite value", "claims another arm's id", "formation revision refused"}) {
    EXPECT_GT(counts["agent 1"][reason], 0u) << "agent 1: " << reason;  // joint states on its topic
  }
  for (const char* agent : {"agent 1", "agent 3"}) {  // arm 2's neighbours read armada_ee_2
    for (const char* reason : {"non-finite value", "claims another arm's id", "step went backwards"}) {
      EXPECT_GT(counts[agent][reason], 0u) << agent << ": " << reason;
    }
  }
  EXPECT_EQ(s.timing().rejected_samples(), [&] {
    std::uint64_t n = 0;
    for (const auto& [reason, c] : counts["plant"]) n += c;
    return n;
  }());
  EXPECT_GT(s.arms(0).invalid_commands(), 0u);  // the plant's per-arm count of malformed commands
}

// SIGKILLed processes started again by armada run (the scenario's schedule): in lockstep the
// restarted agent answers the step the plant waits at, with the same numbers.
TEST_F(Distributed, KilledAndRestartedProcessesRejoinAndTheRunEqualsSim) {
  record::RunSummary s;
  compare_links_ = false;
  ASSERT_NO_FATAL_FAILURE(expect_run_equals_sim("faults/case1-restarts", seconds(180), &s));
  ASSERT_EQ(s.process_events_size(), 6) << s.DebugString();
  EXPECT_EQ(s.process_events(0).process(), "agent 2");
  EXPECT_EQ(s.process_events(1).event(), "restarted");
  EXPECT_EQ(s.process_events(4).process(), "coordinator");
  // The plant announces its time at the fault's step and the launcher polls every 10 ms, so the
  // kill is decided at 3.000 s; 0.3 s more is a later heartbeat, read only if a loaded host
  // delayed all 20 polls of a heartbeat period. The run then waits for the killed agent, so the
  // restart is seen at most a heartbeat's worth of steps later.
  EXPECT_GE(s.process_events(0).t_s(), 3.0);
  EXPECT_LT(s.process_events(0).t_s(), 3.3);
  EXPECT_GE(s.process_events(1).t_s(), s.process_events(0).t_s());
  EXPECT_LT(s.process_events(1).t_s() - s.process_events(0).t_s(), 0.4);
}

// Restarted at once (as a supervisor would): the dead agent's last heartbeat is fresh, but on
// this host its pid is gone, so the new agent is not refused as a duplicate.
TEST_F(Distributed, AgentRestartedAtOnceIsNotTakenForADuplicate) {
  const std::string path = fresh_dir("restart-at-once") + "/case1-restart-at-once.txtpb";
  {
    std::ofstream out(path);
    out << slurp(scenario_file("paper-case1")) << "\nfaults { processes { kind: KILL_AGENT arm: 3 t_s: 2 restart_after_s: 0 } }\n";
  }
  record::RunSummary s;
  compare_links_ = false;
  ASSERT_NO_FATAL_FAILURE(expect_run_equals_sim(path, seconds(120), &s));
  ASSERT_EQ(s.process_events_size(), 2);
  EXPECT_EQ(s.process_events(1).event(), "restarted");
}

TEST_F(Distributed, ActuatorFaultAtRestConvergesOverDdsAsInSim) {
  record::RunSummary s;
  ASSERT_NO_FATAL_FAILURE(expect_run_equals_sim("faults/case1-actuator-at-rest", seconds(180), &s));
  EXPECT_TRUE(s.arms(1).has_joint1_failed_at_s());
  EXPECT_LT(std::abs(s.arms(1).joint1_momentum_final()), 1e-12);  // started at rest: stays 0
}

// Two processes of two agents each (--id 1,3 and --id 2,4) are four agents to the plant.
TEST_F(Distributed, SeveralAgentsPerProcessEqualSim) {
  const std::string dir = fresh_dir("multi");
  const std::string s = scenario_file("paper-case1");
  const std::vector<std::string> common = {s, "--domain", domain_arg(), "--start-timeout", "20"};
  const Process sim = spawn(binary("armada"), {"sim", s, "--out", dir + "/sim", "--quiet", "--duration", "5"}, dir + "/sim.log");
  std::vector<Process> others;
  others.push_back(spawn(binary("armada-coordinator"), common, dir + "/coordinator.log"));
  others.push_back(spawn(binary("armada-agent"), concat(common, {"--id", "1,3", "--stats-file", dir + "/agent-{id}.json"}),
                         dir + "/agents-1-3.log"));
  others.push_back(spawn(binary("armada-agent"), concat(common, {"--id", "2,4"}), dir + "/agents-2-4.log"));
  const Process plant = spawn(binary("armada-plant"), concat(common, {"--out", dir + "/run", "--duration", "5"}), dir + "/plant.log");
  EXPECT_EQ(exit_code(wait_for(plant, seconds(60))), 1) << slurp(dir + "/plant.log");  // 5 s: not yet converged
  for (const Process& p : others) EXPECT_EQ(exit_code(wait_for(p, seconds(15))), 0) << p.log_path << "\n" << slurp(p.log_path);
  EXPECT_EQ(exit_code(wait_for(sim, seconds(60))), 1);
  EXPECT_EQ(slurp(dir + "/sim/trajectory.csv"), slurp(dir + "/run/trajectory.csv"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/agent-1.json"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/agent-3.json"));
  const std::string log = slurp(dir + "/agents-1-3.log");
  EXPECT_NE(log.find("[agent 1]"), std::string::npos) << log;  // each agent logs under its own name
  EXPECT_NE(log.find("[agent 3]"), std::string::npos) << log;
}

// The plant frozen (SIGSTOP) for 3 s, as a starved host or a partition would look: the agents
// count it lost, stop commanding, and when it returns they answer the very step it waits at —
// the run completes exactly as armada sim.
TEST_F(Distributed, AgentsResumeWhenTheSamePlantReturns) {
  const std::string dir = fresh_dir("plant-back");
  const std::string s = scenario_file("paper-case1");
  const std::vector<std::string> common = {s, "--domain", domain_arg(), "--start-timeout", "20"};
  const Process sim = spawn(binary("armada"), {"sim", s, "--out", dir + "/sim", "--quiet", "--duration", "4"}, dir + "/sim.log");
  const Process coordinator = spawn(binary("armada-coordinator"), common, dir + "/coordinator.log");
  std::vector<Process> agents;
  for (const char* id : {"1", "2", "3", "4"}) {
    agents.push_back(spawn(binary("armada-agent"), concat(common, {"--id", id, "--plant-lost-timeout", "15"}),
                           dir + "/agent" + id + ".log"));
  }
  const Process plant = spawn(binary("armada-plant"), concat(common, {"--out", dir + "/run", "--duration", "4"}),
                              dir + "/plant.log");
  const auto until = std::chrono::steady_clock::now() + seconds(30);
  while (!std::filesystem::exists(dir + "/run/trajectory.csv.partial") && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  // Stopped early: the whole 4 s take under a second of wall time at SCHED_FIFO.
  ::kill(plant.pid, SIGSTOP);
  std::this_thread::sleep_for(seconds(3));  // > the 1 s lease and the 1.5 s heartbeat silence
  ::kill(plant.pid, SIGCONT);
  EXPECT_EQ(exit_code(wait_for(plant, seconds(60))), 1) << slurp(dir + "/plant.log");  // 4 s: not yet converged
  for (const Process& a : agents) {
    EXPECT_EQ(exit_code(wait_for(a, seconds(15))), 0) << slurp(a.log_path);
    const std::string log = slurp(a.log_path);
    EXPECT_NE(log.find("lost the plant"), std::string::npos) << log;
    EXPECT_NE(log.find("the plant is back"), std::string::npos) << log;
  }
  EXPECT_EQ(exit_code(wait_for(sim, seconds(60))), 1);
  EXPECT_EQ(slurp(dir + "/sim/trajectory.csv"), slurp(dir + "/run/trajectory.csv"));
  ::kill(coordinator.pid, SIGTERM);
  (void)wait_for(coordinator, seconds(15));
}

TEST_F(Distributed, AgentsDetectALostPlantStopCommandingAndSaySo) {
  const std::string dir = fresh_dir("lost-plant");
  const std::string s = scenario_file("paper-case1");
  const std::vector<std::string> common = {s, "--domain", domain_arg(), "--start-timeout", "20"};
  const Process coordinator = spawn(binary("armada-coordinator"), common, dir + "/coordinator.log");
  std::vector<Process> agents;
  for (const char* id : {"1", "2", "3", "4"}) {
    agents.push_back(spawn(binary("armada-agent"), concat(common, {"--id", id, "--plant-lost-timeout", "2"}),
                           dir + "/agent" + id + ".log"));
  }
  const Process plant = spawn(binary("armada-plant"), concat(common, {"--out", dir}), dir + "/plant.log");
  const auto until = std::chrono::steady_clock::now() + seconds(30);
  while (!std::filesystem::exists(dir + "/trajectory.csv.partial") && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  ::kill(plant.pid, SIGKILL);
  (void)wait_for(plant, seconds(5));
  const auto killed = std::chrono::steady_clock::now();
  for (const Process& a : agents) {
    // Lost within the 1 s liveliness lease (or the 1.5 s heartbeat silence), then 2 s of waiting.
    EXPECT_EQ(exit_code(wait_for(a, seconds(15))), 3) << slurp(a.log_path);
    const std::string log = slurp(a.log_path);
    EXPECT_NE(log.find("lost the plant"), std::string::npos) << log;
    EXPECT_NE(log.find("stopped commanding"), std::string::npos) << log;
  }
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  EXPECT_LT(took, 10.0);  // detection (≤ 1.5 s) + the 2 s timeout, with room for a loaded host
  ::kill(coordinator.pid, SIGTERM);
  (void)wait_for(coordinator, seconds(15));
  EXPECT_TRUE(processes_on_domain(domain()).empty());
}

}  // namespace
}  // namespace armada::test
