// armada run --hosts against real OpenSSH servers: three network namespaces as hosts, each with
// sshd on its own address (deploy/ssh-hosts.sh, one fixture for all of these tests, made and
// removed by ctest: tests/CMakeLists.txt). The launcher runs inside host 0, as a user's
// workstation would be one of the hosts. Case 1 runs with the plant and the coordinator on h0,
// agents 1–2 on h1 and 3–4 on h2. After every run no armada process may be left in any of the
// namespaces, and the hosts' run directories must be gone.
#include <algorithm>
#include <filesystem>
#include <functional>
#include <regex>
#include <set>

#include <gtest/gtest.h>
#include <sys/stat.h>

#include "process_helpers.hpp"
#include "sweep.pb.h"

namespace armada::test {
namespace {

namespace fs = std::filesystem;
using std::chrono::seconds;

const std::string kFixture = ARMADA_SSH_HOSTS_DIR;
const std::string kPrefix = "armssh";

std::string script(const std::string& name) { return std::string(ARMADA_SOURCE_DIR) + "/deploy/" + name; }

struct HostAddress {
  std::string name, address, ns;
};

std::vector<HostAddress> fixture_hosts() {
  std::vector<HostAddress> out;
  std::stringstream lines(slurp(kFixture + "/hosts"));
  for (HostAddress h; lines >> h.name >> h.address >> h.ns;) out.push_back(h);
  return out;
}

// Processes whose name starts with "armada" in any of the fixture's namespaces (armada tether
// is "armada" too), but `launcher`: armada run itself, which may still be copying files back.
std::vector<std::string> armada_processes_on_hosts(pid_t launcher = -1) {
  std::vector<std::string> found;
  for (const HostAddress& h : fixture_hosts()) {
    const std::string log = kFixture + "/pids-" + h.ns;
    const Process p = spawn("/usr/sbin/ip", {"netns", "pids", h.ns}, log);
    (void)wait_for(p, seconds(10));
    std::stringstream pids(slurp(log));
    for (std::string pid; pids >> pid;) {
      std::string comm = slurp("/proc/" + pid + "/comm");
      if (!comm.empty() && comm.back() == '\n') comm.pop_back();
      const std::string stat = slurp("/proc/" + pid + "/stat");
      const bool zombie = stat.find(") Z") != std::string::npos;
      if (comm.rfind("armada", 0) == 0 && !zombie && std::stoi(pid) != launcher) {
        found.push_back(h.name + ": " + comm + " (pid " + pid + ")");
      }
    }
  }
  return found;
}

// Waits until no armada process (but `launcher`) is left on any host, at most `limit`; what is left.
std::vector<std::string> left_after(seconds limit, pid_t launcher = -1) {
  const auto until = std::chrono::steady_clock::now() + limit;
  std::vector<std::string> left = armada_processes_on_hosts(launcher);
  while (!left.empty() && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    left = armada_processes_on_hosts(launcher);
  }
  return left;
}

std::string joined(const std::vector<std::string>& v) {
  std::string out;
  for (const std::string& s : v) out += s + "\n";
  return out;
}

class SshHosts : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kFixture + "/hosts")) {
      GTEST_SKIP() << "no namespaced ssh hosts here: " << slurp(kFixture + ".log");
    }
    hosts_ = fixture_hosts();
    ASSERT_EQ(hosts_.size(), 3u) << slurp(kFixture + "/hosts");
    dir_ = fresh_dir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    remote_parent_ = dir_ + "/remote";
    fs::create_directories(remote_parent_);
    ASSERT_TRUE(left_after(seconds(5)).empty()) << "armada processes left by an earlier test:\n"
                                                << joined(armada_processes_on_hosts());
  }
  void TearDown() override {
    if (hosts_.empty()) return;
    EXPECT_TRUE(left_after(seconds(8)).empty()) << "armada processes left on the hosts:\n"
                                                << joined(armada_processes_on_hosts());
  }

  // The standard placement; `extra[i]` is added to host i's entry, `options[i]` (the items of a
  // list) replaces its ssh_option.
  std::string write_hosts(const std::vector<std::string>& extra = {"", "", ""}, const std::string& name = "hosts.txtpb",
                          const std::vector<std::string>& options = {"", "", ""}) {
    const std::vector<std::string> roles = {"plant: true coordinator: true", "agents: [1, 2]", "agents: [3, 4]"};
    std::string text;
    for (std::size_t i = 0; i < hosts_.size(); ++i) {
      const std::string ssh_option = options[i].empty() ? "\"-F\", \"" + kFixture + "/ssh_config\"" : options[i];
      text += "host { name: \"" + hosts_[i].name + "\" ssh: \"" + hosts_[i].name + "\" address: \"" + hosts_[i].address +
              "\" ssh_option: [" + ssh_option + "] workdir: \"" + remote_parent_ + "\" " + roles[i] + " " + extra[i] +
              " }\n";
    }
    const std::string path = dir_ + "/" + name;
    std::ofstream(path) << text;
    return path;
  }

  // armada with these arguments, run from inside host 0.
  Process on_h0(const std::vector<std::string>& args, const std::string& log) {
    std::vector<std::string> all = {script("netns-hosts.sh"), "exec", "--prefix", kPrefix, "h0", binary("armada")};
    all.insert(all.end(), args.begin(), args.end());
    return spawn("/bin/bash", all, log);
  }

  // Until every agent has said it is ready (their logs come back live over ssh).
  bool wait_until_running(const std::string& out, seconds limit) {
    const auto until = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < until) {
      bool all = true;
      for (const auto& [host, id] : {std::pair{"h1", 1}, {"h1", 2}, {"h2", 3}, {"h2", 4}}) {
        all = all && slurp(out + "/logs/" + host + "/agent-" + std::to_string(id) + ".log").find("ready:") != std::string::npos;
      }
      if (all) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }

  std::string sim(double duration) {
    const std::string out = dir_ + "/sim";
    const Process p = spawn(binary("armada"), {"sim", scenario_file("paper-case1"), "--duration", core_number(duration),
                                               "--out", out, "--quiet"},
                            dir_ + "/sim.log");
    (void)wait_for(p, seconds(120));
    return slurp(out + "/trajectory.csv");
  }
  static std::string core_number(double x) {
    std::ostringstream s;
    s << x;
    return s.str();
  }

  bool remote_dirs_gone() const { return fs::is_empty(remote_parent_); }

  std::vector<HostAddress> hosts_;
  std::string dir_, remote_parent_;
};

TEST_F(SshHosts, LockstepCase1OnThreeHostsEqualsSimBitForBitWithOneHostsFiles) {
  const std::string out = dir_ + "/run";
  const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", write_hosts(), "--duration", "4", "--out",
                             out, "--record"},
                            dir_ + "/run.log");
  // 4 s of Case 1 has not converged yet: exit 1, a result.
  ASSERT_EQ(exit_code(wait_for(run, seconds(180))), 1) << slurp(dir_ + "/run.log");
  EXPECT_EQ(slurp(out + "/trajectory.csv"), sim(4));
  // What a run on one host writes, in the same places.
  for (const char* f : {"summary.json", "trajectory.csv", "scenario.txtpb", "record.mcap", "links/agent-1.json",
                        "links/agent-2.json", "links/agent-3.json", "links/agent-4.json", "logs/h0/plant.log",
                        "logs/h0/coordinator.log", "logs/h0/recorder.log", "logs/h1/agent-1.log", "logs/h2/agent-4.log"}) {
    EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
  }
  EXPECT_FALSE(fs::exists(out + "/.hosts"));  // the staging area, with its copies of credentials, is gone
  const record::RunSummary summary = read_summary(out);
  ASSERT_EQ(summary.hosts_size(), 3);
  EXPECT_EQ(summary.hosts(2).host(), "h2");
  EXPECT_EQ(std::vector<std::string>(summary.hosts(2).processes().begin(), summary.hosts(2).processes().end()),
            (std::vector<std::string>{"agent 3", "agent 4"}));
  for (const auto& h : summary.hosts()) {
    // One machine's clock seen through ssh: the offset is within the measurement's own bound.
    EXPECT_LE(std::abs(h.clock_offset_s()), 0.5 * h.round_trip_s() + 1e-3) << h.host();
  }
  EXPECT_EQ(summary.links_size(), read_summary(dir_ + "/sim").links_size());  // every agent's link record merged
  EXPECT_TRUE(remote_dirs_gone());
  // armada report works on it as on a one-host run.
  const Process report = spawn(binary("armada"), {"report", out, "--quiet"}, dir_ + "/report.log");
  EXPECT_EQ(exit_code(wait_for(report, seconds(120))), 0) << slurp(dir_ + "/report.log");
}

TEST_F(SshHosts, ScheduledProcessFaultsAreCarriedOutAcrossHostsAndTheRunStillEqualsSim) {
  // Agent 2 (host 1) killed at 3 s and back 2 s later, agent 4 (host 2) at 6 s, the coordinator
  // (host 0) at 8 s: the launcher follows the plant's time over DDS as one of host 0's processes.
  const std::string scenario = std::string(ARMADA_SOURCE_DIR) + "/scenarios/faults/case1-restarts.txtpb";
  const std::string out = dir_ + "/run";
  // 30 s: the coordinator's restart, 1 s of wall time after its kill at t = 8 s, falls inside the
  // run (the coordinator is not in the loop: nothing waits for it, and 10 s ended first).
  const Process run = on_h0({"run", scenario, "--hosts", write_hosts(), "--duration", "30", "--out", out},
                            dir_ + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(180))), 0) << slurp(dir_ + "/run.log");  // 30 s: converged
  const Process reference = spawn(binary("armada"), {"sim", scenario, "--duration", "30", "--out", dir_ + "/sim", "--quiet"},
                                  dir_ + "/sim.log");
  (void)wait_for(reference, seconds(120));
  EXPECT_EQ(slurp(out + "/trajectory.csv"), slurp(dir_ + "/sim/trajectory.csv"));
  const record::RunSummary summary = read_summary(out);
  std::vector<std::string> events;
  for (const auto& e : summary.process_events()) events.push_back(e.process() + " " + e.event());
  EXPECT_EQ(events, (std::vector<std::string>{"agent 2 killed (SIGKILL)", "agent 2 restarted", "agent 4 killed (SIGKILL)",
                                              "agent 4 restarted", "coordinator killed (SIGKILL)",
                                              "coordinator restarted"}))
      << slurp(dir_ + "/run.log");
}

TEST_F(SshHosts, RealTimeCase1OnThreeHostsConverges) {
  const std::string out = dir_ + "/run";
  const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", write_hosts(), "--mode", "realtime",
                             "--duration", "16", "--out", out},
                            dir_ + "/run.log");
  // Case 1 settles at 13.8 s; 16 s leaves room for the late commands of a loaded machine.
  ASSERT_EQ(exit_code(wait_for(run, seconds(180))), 0) << slurp(dir_ + "/run.log");
  const record::RunSummary summary = read_summary(out);
  EXPECT_TRUE(summary.converged());
  EXPECT_EQ(summary.timing().mode(), "realtime");
  EXPECT_EQ(summary.hosts_size(), 3);
  EXPECT_TRUE(remote_dirs_gone());
}

TEST_F(SshHosts, SecuredRunEqualsSimAndEachHostHoldsOnlyItsOwnProcessesKeys) {
  const std::string credentials = dir_ + "/credentials";
  const Process init = spawn("/bin/bash", {script("security-init.sh"), credentials, "--agents", "1,2,3,4"},
                             dir_ + "/init.log");
  ASSERT_EQ(exit_code(wait_for(init, seconds(120))), 0) << slurp(dir_ + "/init.log");
  const std::string out = dir_ + "/run";
  const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", write_hosts(), "--duration", "3", "--out",
                             out, "--security", credentials, "--keep-remote"},
                            dir_ + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(180))), 1) << slurp(dir_ + "/run.log");
  EXPECT_EQ(slurp(out + "/trajectory.csv"), sim(3));
  const std::map<std::string, std::set<std::string>> own = {
      {"h0", {"coordinator.key", "plant.key"}}, {"h1", {"agent-1.key", "agent-2.key"}}, {"h2", {"agent-3.key", "agent-4.key"}}};
  int workdirs = 0;
  for (const auto& entry : fs::directory_iterator(remote_parent_)) {
    ++workdirs;
    const std::string name = entry.path().filename().string();
    const std::string host = name.substr(name.rfind('-') + 1);
    std::set<std::string> keys;
    for (const auto& f : fs::recursive_directory_iterator(entry.path())) {
      const std::string file = f.path().filename().string();
      if (f.path().extension() == ".key") {
        keys.insert(file);
        struct stat st {};
        ASSERT_EQ(::stat(f.path().c_str(), &st), 0);
        EXPECT_EQ(st.st_mode & 0777, 0600u) << f.path();
      }
    }
    EXPECT_EQ(keys, own.at(host)) << name;  // never another host's process's key, never a CA's
  }
  EXPECT_EQ(workdirs, 3);
}

TEST_F(SshHosts, EachBrokenHostIsRefusedBeforeAnythingStartsNamingTheHost) {
  // A second client key the hosts do not know, and a config that offers only it.
  const std::string stranger = dir_ + "/stranger";
  const Process keygen = spawn("/usr/bin/ssh-keygen", {"-q", "-t", "ed25519", "-N", "", "-f", stranger}, dir_ + "/keygen.log");
  ASSERT_EQ(exit_code(wait_for(keygen, seconds(30))), 0);
  std::string config = slurp(kFixture + "/ssh_config");
  config = std::regex_replace(config, std::regex("IdentityFile \\S+"), "IdentityFile " + stranger);
  std::ofstream(dir_ + "/stranger_config") << config;
  // Another build: every binary but the agent copied as they are, the agent another program.
  const std::string other_build = dir_ + "/other-build";
  fs::create_directories(other_build);
  for (const char* p : {"armada", "armada-plant", "armada-coordinator", "armada-recorder"}) {
    fs::copy_file(binary(p), other_build + "/" + p);
  }
  fs::copy_file(binary("armada-coordinator"), other_build + "/armada-agent");

  const std::string fixture_config = "\"-F\", \"" + kFixture + "/ssh_config\"";
  struct Case {
    std::string what;
    std::vector<std::string> extra, options;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"unreachable", {"", "", ""}, {"", "", "\"-o\", \"Port=2\", " + fixture_config},
       "host h2 (ssh h2): cannot be reached by ssh"},
      {"refused key", {"", "", ""}, {"", "\"-F\", \"" + dir_ + "/stranger_config\"", ""},
       "host h1 (ssh h1): ssh refused the login"},
      {"missing binary", {"", "bin_dir: \"/nonexistent/bin\"", ""}, {"", "", ""},
       "host h1: /nonexistent/bin/armada is missing"},
      {"other build", {"", "", "bin_dir: \"" + other_build + "\""}, {"", "", ""},
       "host h2: " + other_build + "/armada-agent is another build"},
  };
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const Case& c = cases[k];
    SCOPED_TRACE(c.what);
    const std::string path = write_hosts(c.extra, "hosts-" + std::to_string(k) + ".txtpb", c.options);
    const std::string out = dir_ + "/out-" + std::to_string(k);
    const std::string& expected = c.expected;
    const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", path, "--duration", "2", "--out", out},
                              out + ".log");
    EXPECT_EQ(exit_code(wait_for(run, seconds(120))), 2) << slurp(out + ".log");
    const std::string said = slurp(out + ".log");
    EXPECT_NE(said.find("armada run: error: " + expected), std::string::npos) << said;
    std::size_t errors = 0;
    for (std::size_t at = said.find("error:"); at != std::string::npos; at = said.find("error:", at + 1)) ++errors;
    EXPECT_EQ(errors, 1u) << said;  // one line, for the one broken host
    EXPECT_FALSE(fs::exists(out + "/logs/h0/plant.log")) << "a process was started";
    EXPECT_TRUE(remote_dirs_gone());
  }
  // The same check without running anything, and on the good file.
  const Process check = on_h0({"hosts", write_hosts(), scenario_file("paper-case1")}, dir_ + "/check.log");
  EXPECT_EQ(exit_code(wait_for(check, seconds(120))), 0) << slurp(dir_ + "/check.log");
  EXPECT_NE(slurp(dir_ + "/check.log").find("every host is reachable and ready"), std::string::npos) << slurp(dir_ + "/check.log");
}

TEST_F(SshHosts, AKilledRemoteAgentEndsTheRunNamingItsHostAndArm) {
  const std::string out = dir_ + "/run";
  const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", write_hosts(), "--duration", "120", "--out",
                             out},
                            dir_ + "/run.log");
  ASSERT_TRUE(wait_until_running(out, seconds(90))) << slurp(dir_ + "/run.log");
  // The agent of arm 3, on host 2: its pid is in its log (armada tether's first line).
  const std::smatch m = [&] {
    static std::string log;
    log = slurp(out + "/logs/h2/agent-3.log");
    std::smatch found;
    std::regex_search(log, found, std::regex("runs as pid (\\d+)"));
    return found;
  }();
  ASSERT_EQ(m.size(), 2u) << slurp(out + "/logs/h2/agent-3.log");
  ASSERT_EQ(::kill(std::stoi(m[1].str()), SIGKILL), 0);
  EXPECT_EQ(exit_code(wait_for(run, seconds(60))), 3);
  EXPECT_NE(slurp(dir_ + "/run.log").find("armada run: error: agent 3 on host h2 killed by signal 9"), std::string::npos)
      << slurp(dir_ + "/run.log");
  EXPECT_TRUE(remote_dirs_gone());
}

// Supervision across hosts, asked for per role in the hosts file (issue 24): a remote agent and
// then the remote plant, kill -9'd, start again on their hosts (the plant resuming from its
// checkpoint there), and the lockstep run is still sim's, bit for bit.
TEST_F(SshHosts, RespawnFromTheHostsFileBringsBackAKilledRemoteAgentAndPlantAndTheRunStillEqualsSim) {
  const std::string out = dir_ + "/run";
  const std::string hosts = write_hosts();
  std::ofstream(hosts, std::ios::app) << "respawn: [\"plant\", \"agent\"]\n";
  // 90 s of Case 1: several seconds of lockstep across hosts, time for both deaths.
  const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", hosts, "--duration", "90", "--out", out},
                            dir_ + "/run.log");
  ASSERT_TRUE(wait_until_running(out, seconds(90))) << slurp(dir_ + "/run.log");
  const auto remote_pid = [&](const std::string& log) {
    const std::string text = slurp(out + "/logs/" + log);
    std::smatch found;
    return std::regex_search(text, found, std::regex("runs as pid (\\d+)")) ? std::stoi(found[1].str()) : -1;
  };
  const auto said = [&] { return slurp(dir_ + "/run.log"); };
  const auto wait_until = [&](const std::function<bool()>& done) {
    const auto until = std::chrono::steady_clock::now() + seconds(60);
    while (!done() && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return done();
  };
  // The plant is stepping: its trajectory is open in its run directory on h0.
  ASSERT_TRUE(wait_until([&] {
    std::error_code ignored;  // a directory may come and go while it is walked
    for (auto it = fs::recursive_directory_iterator(remote_parent_, ignored); it != fs::recursive_directory_iterator();
         it.increment(ignored)) {
      if (it->path().filename() == "trajectory.csv.partial") return true;
    }
    return false;
  })) << said();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int agent = remote_pid("h2/agent-3.log");
  ASSERT_GT(agent, 0);
  ASSERT_EQ(::kill(agent, SIGKILL), 0);
  ASSERT_TRUE(wait_until([&] { return said().find("agent 3 started again") != std::string::npos; })) << said();
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  const int plant = remote_pid("h0/plant.log");
  ASSERT_GT(plant, 0);
  ASSERT_EQ(::kill(plant, SIGKILL), 0);
  ASSERT_EQ(exit_code(wait_for(run, seconds(180))), 0) << said();  // converged
  EXPECT_NE(said().find("plant started again"), std::string::npos) << said();
  const record::RunSummary summary = read_summary(out);
  ASSERT_EQ(summary.restarts_size(), 2) << said();
  EXPECT_EQ(summary.plant_resumes_size(), 1);
  EXPECT_EQ(slurp(out + "/trajectory.csv"), sim(90));
  EXPECT_TRUE(remote_dirs_gone());
}

TEST_F(SshHosts, AnInterruptOrALostConnectionLeavesNothingOnAnyHost) {
  {
    SCOPED_TRACE("SIGINT of armada run");
    const std::string out = dir_ + "/interrupted";
    const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", write_hosts(), "--duration", "120",
                               "--out", out},
                              dir_ + "/interrupted.log");
    ASSERT_TRUE(wait_until_running(out, seconds(90))) << slurp(dir_ + "/interrupted.log");
    ::kill(run.pid, SIGINT);
    // Every process on every host within seconds; armada run itself then copies back what they
    // wrote and removes their directories, and is waited for below.
    EXPECT_TRUE(left_after(seconds(5), run.pid).empty()) << joined(armada_processes_on_hosts(run.pid));
    EXPECT_EQ(exit_code(wait_for(run, seconds(60))), 128 + SIGINT) << slurp(dir_ + "/interrupted.log");
    EXPECT_TRUE(remote_dirs_gone());
  }
  {
    SCOPED_TRACE("kill -9 of the ssh client to host 1");
    const std::string out = dir_ + "/lost";
    const Process run = on_h0({"run", scenario_file("paper-case1"), "--hosts", write_hosts(), "--duration", "120",
                               "--out", out},
                              dir_ + "/lost.log");
    ASSERT_TRUE(wait_until_running(out, seconds(90))) << slurp(dir_ + "/lost.log");
    // The ssh that carries agent 1: an ssh process whose command line runs armada-agent --id 1.
    pid_t ssh = -1;
    for (const auto& entry : fs::directory_iterator("/proc")) {
      const std::string cmdline = slurp(entry.path().string() + "/cmdline");
      if (slurp(entry.path().string() + "/comm") == "ssh\n" && cmdline.find("armada-agent") != std::string::npos &&
          cmdline.find("--id 1 ") != std::string::npos) {
        ssh = std::stoi(entry.path().filename().string());
      }
    }
    ASSERT_GT(ssh, 0);
    ASSERT_EQ(::kill(ssh, SIGKILL), 0);
    EXPECT_TRUE(left_after(seconds(10), run.pid).empty()) << joined(armada_processes_on_hosts(run.pid));
    EXPECT_EQ(exit_code(wait_for(run, seconds(60))), 3);
    EXPECT_NE(slurp(dir_ + "/lost.log").find("agent 1 on host h1: its ssh connection was lost"), std::string::npos)
        << slurp(dir_ + "/lost.log");
    EXPECT_TRUE(remote_dirs_gone());
  }
}

// armada sweep --hosts: GNU parallel sends the grid's points to h1 (2 at once) and h2 (1 at
// once) over the fixture's sshd, each host running its own bin_dir's armada (a wrapper that
// says where it ran, and fails point 1 while told to); the runs come back, and the rows are the
// local pool's byte for byte once the failed point has been run again, alone.
TEST_F(SshHosts, SweepOverTheHostsWithGnuParallelGivesThePoolsRowsAndRerunsOnlyAFailedPoint) {
  const std::string grid = dir_ + "/grid.txtpb";
  std::ofstream(grid) << "scenario: \"" << scenario_file("paper-case1") << "\"\n"
                      << "axes { parameter: \"state_delay_s\" values: [0, 0.001] }\nseeds: 2\nduration_s: 2\n";
  const Process pool = spawn(binary("armada"), {"sweep", grid, "--out", dir_ + "/pool", "--quiet"}, dir_ + "/pool.log");
  ASSERT_EQ(exit_code(wait_for(pool, seconds(120))), 0) << slurp(dir_ + "/pool.log");

  std::string text;
  for (const std::string host : {"h1", "h2"}) {
    const std::string bin = dir_ + "/bin-" + host;
    fs::create_directories(bin);
    std::ofstream(bin + "/armada") << "#!/bin/sh\n"
                                   << "[ \"$1\" != sim ] || echo " << host << " >>" << dir_ << "/ran-on\n"
                                   << "case \"$*\" in *runs/0001/*) [ ! -e " << dir_ << "/fail ] || exit 3;; esac\n"
                                   << "exec " << binary("armada") << " \"$@\"\n";
    fs::permissions(bin + "/armada", fs::perms::owner_all);
    const HostAddress& h = hosts_[host == "h1" ? 1 : 2];
    text += "host { name: \"" + h.name + "\" ssh: \"" + h.name + "\" address: \"" + h.address + "\" ssh_option: [\"-F\", \"" +
            kFixture + "/ssh_config\"] workdir: \"" + remote_parent_ + "\" bin_dir: \"" + bin + "\" jobs: " +
            (host == "h1" ? "2" : "1") + " }\n";
  }
  const std::string hosts = dir_ + "/sweep-hosts.txtpb";
  std::ofstream(hosts) << text;

  const std::string out = dir_ + "/hosts";
  std::ofstream(dir_ + "/fail") << "";
  const Process first = on_h0({"sweep", grid, "--hosts", hosts, "--out", out}, dir_ + "/first.log");
  ASSERT_EQ(exit_code(wait_for(first, seconds(120))), 3) << slurp(dir_ + "/first.log");  // a row failed
  sweep::SweepResults failed, expected;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(out + "/results.json"), &failed).ok());
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(dir_ + "/pool/results.json"), &expected).ok());
  ASSERT_EQ(failed.rows_size(), 4);
  EXPECT_EQ(failed.rows(1).status(), "failed");
  EXPECT_TRUE(std::regex_search(failed.rows(1).error(), std::regex("GNU parallel job 2 on h[12]: exited 3")))
      << failed.rows(1).error();
  for (const int i : {0, 2, 3}) {
    std::string got, want;
    (void)google::protobuf::util::MessageToJsonString(failed.rows(i), &got);
    (void)google::protobuf::util::MessageToJsonString(expected.rows(i), &want);
    EXPECT_EQ(got, want) << i;
  }
  const std::string ran_on = slurp(dir_ + "/ran-on");
  EXPECT_NE(ran_on.find("h1"), std::string::npos) << ran_on;  // each host ran points, with its own bin_dir
  EXPECT_NE(ran_on.find("h2"), std::string::npos) << ran_on;
  EXPECT_EQ(std::count(ran_on.begin(), ran_on.end(), '\n'), 4) << ran_on;
  EXPECT_TRUE(remote_dirs_gone());

  fs::remove(dir_ + "/fail");
  const Process again = on_h0({"sweep", grid, "--hosts", hosts, "--out", out}, dir_ + "/again.log");
  ASSERT_EQ(exit_code(wait_for(again, seconds(120))), 0) << slurp(dir_ + "/again.log");
  EXPECT_NE(slurp(dir_ + "/again.log").find("1 point(s) over 2 host(s)"), std::string::npos) << slurp(dir_ + "/again.log");
  EXPECT_NE(slurp(dir_ + "/again.log").find("4 runs (3 resumed)"), std::string::npos) << slurp(dir_ + "/again.log");
  const std::string ran_again = slurp(dir_ + "/ran-on");
  EXPECT_EQ(std::count(ran_again.begin(), ran_again.end(), '\n'), 5) << ran_again;  // one more sim: point 1's
  EXPECT_EQ(slurp(out + "/results.json"), slurp(dir_ + "/pool/results.json"));
  EXPECT_TRUE(remote_dirs_gone());
}

}  // namespace
}  // namespace armada::test
