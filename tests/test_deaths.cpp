// armada run when one of its processes dies or is signalled, unscheduled (docs/operations.md,
// "When a process dies"): an agent that ends for any reason before the run's end is named as the
// cause, SIGTERM as kill -9 and in real time as in lockstep; an observer (recorder, view) that
// dies is warned of and the experiment goes on, its record cut short and named so; a terminal's
// Ctrl-C (SIGINT to the whole process group) ends a run as cleanly as SIGINT to armada alone.
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <gtest/gtest.h>

#include "armada/runtime/shared/domain_lease.hpp"
#include "armada/runtime/observe/tcp_listen.hpp"
#include "process_helpers.hpp"

namespace armada::test {
namespace {

namespace fs = std::filesystem;
using std::chrono::seconds;

class ProcessDeaths : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = fresh_dir(::testing::UnitTest::GetInstance()->current_test_info()->name()); }

  Process run(std::vector<std::string> args, const std::string& program = "") {
    args.insert(args.begin(), {"run", scenario_file("paper-case1"), "--out", dir_ + "/run", "--domain",
                               std::to_string(lease_.domain_id())});
    if (!program.empty()) {
      args.insert(args.begin(), binary("armada"));
      return spawn(program, args, dir_ + "/run.log");
    }
    return spawn(binary("armada"), args, dir_ + "/run.log");
  }

  // Until every agent has said it is ready.
  bool wait_until_running(seconds limit) {
    const auto until = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < until) {
      bool all = true;
      for (int id = 1; id <= 4; ++id) {
        all = all && slurp(dir_ + "/run/logs/agent-" + std::to_string(id) + ".log").find("ready:") != std::string::npos;
      }
      if (all) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  // The pid of the run's process whose command line has all of `parts`.
  pid_t pid_of(const std::vector<std::string>& parts) {
    for (const pid_t pid : processes_on_domain(lease_.domain_id())) {
      const std::string cmdline = slurp("/proc/" + std::to_string(pid) + "/cmdline");
      bool all = true;
      for (const std::string& p : parts) all = all && cmdline.find(p) != std::string::npos;
      if (all) return pid;
    }
    return -1;
  }
  pid_t agent(int id) { return pid_of({"armada-agent", std::string("--id") + '\0' + std::to_string(id) + '\0'}); }

  std::string said() { return slurp(dir_ + "/run.log"); }

  // Until the plant has begun stepping (its trajectory is open): a death before that is a
  // start-up failure, another case.
  bool wait_until_stepping(seconds limit = seconds(60)) {
    const auto until = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < until) {
      if (fs::exists(dir_ + "/run/trajectory.csv.partial")) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  // Until armada run has said `text`.
  bool wait_for_text(const std::string& text, seconds limit) {
    const auto until = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < until) {
      if (said().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  runtime::DomainLease lease_{1 + static_cast<int>(::getpid() % 200)};
  std::string dir_;
};

TEST_F(ProcessDeaths, AnAgentEndedBySigtermMidRunIsNamedAsTheCause) {
  const Process p = run({"--duration", "60"});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  const pid_t four = agent(4);
  ASSERT_GT(four, 0);
  ASSERT_EQ(::kill(four, SIGTERM), 0);  // the agent ends cleanly, exit 0
  EXPECT_EQ(exit_code(wait_for(p, seconds(60))), 3) << said();
  EXPECT_NE(said().find("armada run: error: agent 4 (pid " + std::to_string(four) + ") ended before the run did"),
            std::string::npos)
      << said();
  EXPECT_TRUE(processes_on_domain(lease_.domain_id()).empty());
}

TEST_F(ProcessDeaths, InRealTimeSigtermAndKill9OfAnAgentEndTheRunAlike) {
  for (const int sig : {SIGTERM, SIGKILL}) {
    SCOPED_TRACE(strsignal(sig));
    const Process p = run({"--duration", "30", "--mode", "realtime"});
    ASSERT_TRUE(wait_until_running(seconds(60))) << said();
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    const pid_t two = agent(2);
    ASSERT_GT(two, 0);
    ASSERT_EQ(::kill(two, sig), 0);
    // Before, the real-time plant went on with arm 2 held on the watchdog's torque to a verdict
    // of "still converging" after SIGTERM, and stopped only after kill -9.
    EXPECT_EQ(exit_code(wait_for(p, seconds(60))), 3) << said();
    EXPECT_NE(said().find("armada run: error: agent 2 (pid " + std::to_string(two) + ")"), std::string::npos) << said();
    EXPECT_FALSE(fs::exists(dir_ + "/run/summary.json"));
  }
}

TEST_F(ProcessDeaths, AKilledRecorderCutsItsRecordShortButNotTheRun) {
  const auto started = std::chrono::steady_clock::now();
  const Process p = run({"--duration", "20", "--record"});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  const pid_t recorder = pid_of({"armada-recorder"});
  ASSERT_GT(recorder, 0);
  ASSERT_EQ(::kill(recorder, SIGKILL), 0);
  // The run ends with its result; the record asked for is not whole, so the exit says so (3), as
  // armada sim --record does when it cannot write its record.
  EXPECT_EQ(exit_code(wait_for(p, seconds(120))), 3) << said();
  EXPECT_NE(said().find("warning: recorder (pid " + std::to_string(recorder) + ") killed by signal 9"), std::string::npos)
      << said();
  EXPECT_NE(said().find("the run goes on without it"), std::string::npos) << said();
  EXPECT_NE(said().find("armada run: error: no complete record"), std::string::npos) << said();
  const record::RunSummary summary = read_summary(dir_ + "/run");
  EXPECT_TRUE(summary.converged());  // 20 s of Case 1
  ASSERT_GE(summary.verdict_warnings_size(), 1);
  EXPECT_NE(summary.verdict_warnings(0).find("recorder"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir_ + "/run/record.mcap"));
  EXPECT_TRUE(fs::exists(dir_ + "/run/record.mcap.partial"));
  EXPECT_FALSE(fs::exists(dir_ + "/run/trajectory.csv.partial"));
  // The plant ended on its own, not by the launcher's SIGKILL after a hang in writer deletion.
  EXPECT_NE(slurp(dir_ + "/run/logs/plant.log").find("done:"), std::string::npos) << slurp(dir_ + "/run/logs/plant.log");
  for (int id = 1; id <= 4; ++id) EXPECT_TRUE(fs::exists(dir_ + "/run/links/agent-" + std::to_string(id) + ".json")) << id;
  EXPECT_LT(std::chrono::steady_clock::now() - started, seconds(kSanitized ? 120 : 60));  // no process waited out a grace
}

TEST_F(ProcessDeaths, AKilledViewIsWarnedOfAndTheRunEndsWithItsOwnResult) {
  int port = 18765 + static_cast<int>(::getpid() % 1000);
  while (runtime::tcp_listen_problem("127.0.0.1", port)) ++port;
  const Process p = run({"--duration", "10", "--view", "--view-port", std::to_string(port)});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  const pid_t view = pid_of({"armada-view"});
  ASSERT_GT(view, 0);
  ASSERT_EQ(::kill(view, SIGKILL), 0);
  EXPECT_EQ(exit_code(wait_for(p, seconds(120))), 1) << said();  // 10 s of Case 1: not converged yet
  EXPECT_NE(said().find("warning: view (pid " + std::to_string(view) + ") killed by signal 9"), std::string::npos) << said();
  EXPECT_TRUE(fs::exists(dir_ + "/run/summary.json"));
}

TEST_F(ProcessDeaths, CtrlCToTheWholeProcessGroupEndsTheRunCleanly) {
  // setsid: armada leads a process group of its own, as a shell's foreground job; SIGINT to the
  // group is what a terminal's Ctrl-C sends.
  const Process p = run({"--duration", "60", "--record"}, "/usr/bin/setsid");
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  // Mid-run: the agents are ready a moment before the plant opens its trajectory and steps.
  for (int i = 0; i < 3000 && !fs::exists(dir_ + "/run/trajectory.csv.partial"); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ASSERT_EQ(::kill(-p.pid, SIGINT), 0);
  EXPECT_EQ(exit_code(wait_for(p, seconds(60))), 128 + SIGINT) << said();
  // Every agent wrote its link record, the logs end with the processes' own last words, and the
  // record, cut short, is readable and named as the trajectory is.
  for (int id = 1; id <= 4; ++id) {
    EXPECT_TRUE(fs::exists(dir_ + "/run/links/agent-" + std::to_string(id) + ".json")) << id;
    EXPECT_NE(slurp(dir_ + "/run/logs/agent-" + std::to_string(id) + ".log").find("done:"), std::string::npos) << id;
  }
  EXPECT_TRUE(fs::exists(dir_ + "/run/trajectory.csv.partial"));
  EXPECT_FALSE(fs::exists(dir_ + "/run/record.mcap"));
  const std::string record = slurp(dir_ + "/run/record.mcap.partial");
  ASSERT_GT(record.size(), 16u);
  EXPECT_EQ(record.substr(record.size() - 8), std::string("\x89MCAP0\r\n", 8));  // finished: footer and magic
  EXPECT_NE(record.find("the run did not finish; this record is cut short"), std::string::npos);
  EXPECT_NE(slurp(dir_ + "/run/logs/recorder.log").find("stopped by signal 15"), std::string::npos)
      << slurp(dir_ + "/run/logs/recorder.log");  // one signal, the launcher's: not the terminal's then another
}

// --respawn (issue 24): a killed agent starts again and rejoins, a killed plant starts again and
// resumes from its checkpoint; in lockstep the run is then still sim's, bit for bit, and the
// summary lists both deaths and the plant's resume.
TEST_F(ProcessDeaths, WithRespawnAKilledAgentAndAKilledPlantStartAgainAndTheLockstepRunStillEqualsSim) {
  const Process p = run({"--duration", "60", "--respawn", "--record"});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  ASSERT_TRUE(wait_until_stepping()) << said();
  std::this_thread::sleep_for(std::chrono::milliseconds(700));  // its heartbeats heard: the death has a time
  const pid_t two = agent(2);
  ASSERT_GT(two, 0);
  ASSERT_EQ(::kill(two, SIGKILL), 0);
  ASSERT_TRUE(wait_for_text("agent 2 started again", seconds(30))) << said();
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));  // well into the run again
  const pid_t plant = pid_of({"armada-plant"});
  ASSERT_GT(plant, 0);
  ASSERT_EQ(::kill(plant, SIGKILL), 0);
  EXPECT_EQ(exit_code(wait_for(p, seconds(240))), 0) << said();  // 60 s of Case 1: converged
  EXPECT_NE(said().find("agent 2 (pid " + std::to_string(two) + ") killed by signal 9 (Killed); starting it again"),
            std::string::npos)
      << said();
  EXPECT_NE(said().find("plant (pid " + std::to_string(plant) + ") killed by signal 9 (Killed); starting it again"),
            std::string::npos)
      << said();
  EXPECT_NE(said().find("plant started again"), std::string::npos) << said();
  const record::RunSummary summary = read_summary(dir_ + "/run");
  ASSERT_EQ(summary.restarts_size(), 2) << said();
  EXPECT_EQ(summary.restarts(0).process(), "agent 2");
  EXPECT_EQ(summary.restarts(0).cause(), "killed by signal 9 (Killed)");
  EXPECT_GT(summary.restarts(0).t_s(), 0.0);  // the plant's time at the death, from its heartbeat
  EXPECT_EQ(summary.restarts(1).process(), "plant");
  ASSERT_EQ(summary.plant_resumes_size(), 1);
  EXPECT_GT(summary.plant_resumes(0).step(), 0u);
  EXPECT_GT(summary.plant_resumes(0).down_s(), 0.0);
  EXPECT_EQ(summary.timing().ticks(), 60001u);  // every step once
  EXPECT_FALSE(fs::exists(dir_ + "/run/plant.journal"));  // complete: nothing left to resume
  // The record's events name both deaths and starts again (its strings are stored as they are).
  const std::string record = slurp(dir_ + "/run/record.mcap");
  EXPECT_NE(record.find("agent 2 started again as pid "), std::string::npos);
  EXPECT_NE(record.find("plant started again as pid "), std::string::npos);
  EXPECT_NE(record.find("resuming the run from its checkpoint"), std::string::npos);
  const Process sim = spawn(binary("armada"), {"sim", scenario_file("paper-case1"), "--duration", "60", "--out",
                                               dir_ + "/sim", "--quiet"},
                            dir_ + "/sim.log");
  EXPECT_EQ(exit_code(wait_for(sim, seconds(120))), 0);
  EXPECT_EQ(slurp(dir_ + "/run/trajectory.csv"), slurp(dir_ + "/sim/trajectory.csv"));
}

// Without --respawn the plant's death ends the run, naming it, as before.
TEST_F(ProcessDeaths, WithoutRespawnAKilledPlantEndsTheRunNamingIt) {
  const Process p = run({"--duration", "60"});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  ASSERT_TRUE(wait_until_stepping()) << said();
  const pid_t plant = pid_of({"armada-plant"});
  ASSERT_GT(plant, 0);
  ASSERT_EQ(::kill(plant, SIGKILL), 0);
  EXPECT_EQ(exit_code(wait_for(p, seconds(60))), 3) << said();
  EXPECT_NE(said().find("plant (pid " + std::to_string(plant) + ") killed by signal 9 (Killed)"), std::string::npos)
      << said();
  EXPECT_TRUE(processes_on_domain(lease_.domain_id()).empty());
}

// Real time: the plant killed mid-run starts again from its checkpoint, its clock anchored
// again; the run completes with every step in its trajectory once, and says how long no plant
// stepped.
TEST_F(ProcessDeaths, WithRespawnARealtimeRunWhosePlantIsKilledCompletesWithEveryStepOnce) {
  const Process p = run({"--mode", "realtime", "--duration", "5", "--respawn"});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  ASSERT_TRUE(wait_until_stepping()) << said();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const pid_t plant = pid_of({"armada-plant"});
  ASSERT_GT(plant, 0);
  ASSERT_EQ(::kill(plant, SIGKILL), 0);
  const int code = exit_code(wait_for(p, seconds(120)));
  EXPECT_TRUE(code == 0 || code == 1) << said();  // 5 s of Case 1 may not have converged yet
  const record::RunSummary summary = read_summary(dir_ + "/run");
  ASSERT_EQ(summary.plant_resumes_size(), 1) << said();
  EXPECT_GT(summary.plant_resumes(0).down_s(), 0.1);  // at least the --respawn-delay
  EXPECT_EQ(summary.timing().ticks(), 5001u);
  std::istringstream csv(slurp(dir_ + "/run/trajectory.csv"));
  std::string line;
  std::getline(csv, line);
  std::int64_t k = 0;
  while (std::getline(csv, line)) {
    // t is printed to 1e-6 s: exact for whole milliseconds, so a repeat or a gap is off by 1e-3.
    EXPECT_NEAR(std::stod(line.substr(0, line.find(','))), 1e-3 * static_cast<double>(k), 1e-9) << "row " << k;
    ++k;
  }
  EXPECT_EQ(k, 5001);
}

// A killed recorder started again goes on with its record: one readable MCAP (checked by an
// MCAP reader that shares no code with armada's writer, through its indexes and front to back),
// with what it missed named as a gap in its events.
TEST_F(ProcessDeaths, WithRespawnAKilledRecorderGoesOnWithItsRecordAndMarksTheGap) {
  const Process p = run({"--duration", "60", "--record", "--respawn"});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  ASSERT_TRUE(wait_until_stepping()) << said();
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // a few chunks of the record written
  const pid_t recorder = pid_of({"armada-recorder"});
  ASSERT_GT(recorder, 0);
  ASSERT_EQ(::kill(recorder, SIGKILL), 0);
  EXPECT_EQ(exit_code(wait_for(p, seconds(240))), 0) << said();
  EXPECT_NE(said().find("recorder started again"), std::string::npos) << said();
  const std::string record_path = dir_ + "/run/record.mcap";
  ASSERT_TRUE(fs::exists(record_path)) << said();  // whole: the run finished
  EXPECT_FALSE(fs::exists(record_path + ".partial"));
  const std::string record = slurp(record_path);
  EXPECT_NE(record.find("recorder started again: nothing recorded from t = "), std::string::npos);
  // Every arm's channels, each message decoded; the floors are the first and last parts alone
  // (a lockstep run records every step but those in the gap).
  std::string channels;
  for (int id = 1; id <= 4; ++id) {
    const std::string arm = "/arm" + std::to_string(id);
    channels += "\"" + arm + "/joint_state\": {\"schema\": \"armada.telemetry.JointState\", \"min_messages\": 1000}, ";
    channels += "\"" + arm + "/command\": {\"schema\": \"armada.telemetry.TorqueCommand\", \"min_messages\": 1000}, ";
  }
  std::ofstream(dir_ + "/expect.json") << "{\"channels\": {" << channels
                                       << "\"/events\": {\"schema\": \"armada.telemetry.Event\", \"min_messages\": 1}}}";
  const std::string check = "node " + std::string(ARMADA_SOURCE_DIR) + "/tests/js/check_mcap.mjs " + record_path +
                            " --expect " + dir_ + "/expect.json > " + dir_ + "/check.log 2>&1";
  EXPECT_EQ(std::system(check.c_str()), 0) << slurp(dir_ + "/check.log");
}

// A process that dies at every start is started again at most --respawn-limit times within
// --respawn-window; then the run ends, naming it and how often it died.
TEST_F(ProcessDeaths, RespawnStopsAtItsLimitNamingTheProcessAndItsDeaths) {
  const Process p = run({"--duration", "120", "--respawn", "--respawn-limit", "2", "--respawn-window", "60"});
  ASSERT_TRUE(wait_until_running(seconds(60))) << said();
  // Kill every agent 3 that appears, until the run gives up.
  std::set<pid_t> killed;
  const auto until = std::chrono::steady_clock::now() + seconds(90);
  int status = -1;
  while (std::chrono::steady_clock::now() < until) {
    if (::waitpid(p.pid, &status, WNOHANG) == p.pid) break;
    const pid_t three = agent(3);
    if (three > 0 && !killed.contains(three)) {
      ::kill(three, SIGKILL);
      killed.insert(three);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(WIFEXITED(status)) << said();
  EXPECT_EQ(WEXITSTATUS(status), 3) << said();
  EXPECT_EQ(killed.size(), 3u) << said();  // the first start and the two allowed again
  EXPECT_NE(said().find("armada run: error: agent 3 died 3 times in 60 s, the last time killed by signal 9 (Killed): "
                        "past --respawn-limit 2"),
            std::string::npos)
      << said();
  EXPECT_TRUE(processes_on_domain(lease_.domain_id()).empty());
}

}  // namespace
}  // namespace armada::test
