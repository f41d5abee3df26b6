// armada run --hosts without ssh: the hosts file and its checks against a scenario, what a host's
// answers to the checks mean, the per-host DDS profile and credentials, the ssh command lines,
// and armada tether (the remote side) run here as a plain process: letters on its input are
// signals for its process, the input's end ends it, and it reports a death by signal as 128 + N.
#include <filesystem>
#include <fstream>
#include <regex>

#include <set>

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "armada/io/hosts.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/launch/hosts_launch.hpp"
#include "armada/runtime/launch/remote.hpp"
#include "armada/runtime/launch/supervise.hpp"
#include "process_helpers.hpp"

namespace armada::test {
namespace {

using io::HostsError;

constexpr const char* kThreeHosts = R"(
host { name: "h0" ssh: "root@10.0.0.1" address: "10.0.0.1" plant: true coordinator: true }
host { name: "h1" ssh: "lab1" address: "10.0.0.2" agents: [1, 2] ssh_option: ["-i", "/k ey"] }
host { name: "h2" ssh: "root@10.0.0.3" address: "10.0.0.3" agents: [3, 4] workdir: "/scratch/" bin_dir: "/opt/armada/bin" }
)";

core::SystemSpec case1() { return io::load_scenario(scenario_file("paper-case1")).spec; }

std::string error_of(const std::string& text, const core::SystemSpec* spec = nullptr) {
  try {
    const io::HostsFile f = io::parse_hosts(text, "hosts.txtpb");
    if (spec != nullptr) io::check_placement(f, *spec);
  } catch (const HostsError& e) {
    return e.what();
  }
  return "";
}

TEST(HostsFile, ParsesRolesDefaultsAndPlacesEveryProcess) {
  const io::HostsFile f = io::parse_hosts(kThreeHosts, "hosts.txtpb");
  ASSERT_EQ(f.hosts.size(), 3u);
  EXPECT_EQ(f.hosts[1].ssh_options, (std::vector<std::string>{"-i", "/k ey"}));
  EXPECT_EQ(f.hosts[0].workdir_parent, "/tmp");      // the default
  EXPECT_EQ(f.hosts[2].workdir_parent, "/scratch");  // a trailing slash dropped
  EXPECT_EQ(f.hosts[2].bin_dir, "/opt/armada/bin");
  EXPECT_NO_THROW(io::check_placement(f, case1()));
  EXPECT_EQ(io::processes_on(f, f.hosts[0], false), (std::vector<std::string>{"coordinator", "plant"}));
  // The recorder goes beside the plant unless a host asks for it.
  EXPECT_EQ(io::processes_on(f, f.hosts[0], true), (std::vector<std::string>{"recorder", "coordinator", "plant"}));
  EXPECT_EQ(io::processes_on(f, f.hosts[2], true), (std::vector<std::string>{"agent 3", "agent 4"}));
  EXPECT_EQ(io::host_of(f, "agent 2", false).name, "h1");
  EXPECT_TRUE(f.respawn_roles.empty());  // supervision only when asked
  const io::HostsFile supervised = io::parse_hosts(std::string(kThreeHosts) + R"( respawn: ["plant", "agent"])", "h");
  EXPECT_EQ(supervised.respawn_roles, (std::set<std::string>{"agent", "plant"}));
}

TEST(HostsFile, RefusesEachMistakeWithOneLineNamingIt) {
  const core::SystemSpec spec = case1();
  const std::string base = R"(host { name: "h0" ssh: "h0" address: "10.0.0.1" plant: true coordinator: true })";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"", "no host"},
      {"host { name: \"h0\" bogus: 1 }", "bogus"},
      {base + R"( host { name: "h0" ssh: "x" address: "10.0.0.2" agents: [1] })", "used by two hosts"},
      {base + R"( host { name: "a b" ssh: "x" address: "10.0.0.2" agents: [1] })", "name 'a b'"},
      {base + R"( host { name: "h1" ssh: "-oProxyCommand=x" address: "10.0.0.2" agents: [1] })", "not a destination"},
      {base + R"( host { name: "h1" ssh: "" address: "10.0.0.2" agents: [1] })", "ssh is empty"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.256" agents: [1] })", "not an IPv4 address"},
      {base + R"( host { name: "h1" ssh: "x" address: "010.0.0.2" agents: [1] })", "not an IPv4 address"},
      {base + R"( host { name: "h1" ssh: "x" address: "239.0.0.1" agents: [1] })", "not a unicast"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.1" agents: [1] })", "is host 'h0''s too"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" agents: [1] workdir: "tmp" })", "absolute"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" agents: [1] bin_dir: "/a/../b" })", "'..'"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" agents: [1] bin_dir: "/a,b" })", "commas"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" })", "runs nothing"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" plant: true })", "two hosts run the plant"},
      {R"(host { name: "h1" ssh: "x" address: "10.0.0.2" coordinator: true agents: [1] })", "no host runs the plant"},
      {R"(host { name: "h1" ssh: "x" address: "10.0.0.2" plant: true agents: [1] })", "no host runs the coordinator"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" recorder: true }
                  host { name: "h2" ssh: "y" address: "10.0.0.3" recorder: true })", "two hosts run the recorder"},
      {base + R"( respawn: ["plant", "agents"])", "respawn: 'agents' is not a role (plant, coordinator, recorder or agent)"},
  };
  for (const auto& [text, expected] : cases) {
    const std::string error = error_of(text);
    EXPECT_NE(error.find(expected), std::string::npos) << text << "\n  gave: " << error;
    EXPECT_EQ(error.find('\n'), std::string::npos) << error;  // one line
  }
  // Against the scenario's arms.
  const std::vector<std::pair<std::string, std::string>> placement = {
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" agents: [1, 2, 3] })", "arm(s) 4 placed on no host"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" agents: [1, 2, 3, 4, 9] })", "agent 9 is not an arm"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" agents: [1, 2, 3, 4, 2] })", "arm 2 is placed twice"},
      {base + R"( host { name: "h1" ssh: "x" address: "10.0.0.2" agents: [1, 2] }
                  host { name: "h2" ssh: "y" address: "10.0.0.3" agents: [2, 3, 4] })", "host 'h1' and host 'h2'"},
  };
  for (const auto& [text, expected] : placement) {
    const std::string error = error_of(text, &spec);
    EXPECT_NE(error.find(expected), std::string::npos) << text << "\n  gave: " << error;
  }
}

// armada sweep --hosts reads the same file for where the points go: no roles asked for, `jobs`
// points at once on a host (its cores when left out), and the same checks of everything else.
TEST(HostsFile, ASweepAsksForNoRolesAndBoundsEachHostsJobs) {
  const std::string two = R"(host { name: "w1" ssh: "w1" address: "10.0.0.2" jobs: 6 }
                             host { name: "w2" ssh: "w2" address: "10.0.0.3" })";
  const io::HostsFile f = io::parse_hosts(two, "hosts.txtpb", io::HostsUse::kSweep);
  ASSERT_EQ(f.hosts.size(), 2u);
  EXPECT_EQ(f.hosts[0].sweep_jobs, 6u);
  EXPECT_EQ(f.hosts[1].sweep_jobs, 0u);  // GNU parallel counts the host's cores
  EXPECT_NE(error_of(two).find("runs nothing"), std::string::npos);  // a run still needs its roles
  const auto sweep_error = [](const std::string& text) {
    try {
      (void)io::parse_hosts(text, "hosts.txtpb", io::HostsUse::kSweep);
    } catch (const HostsError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(sweep_error(R"(host { name: "w1" ssh: "w1" address: "10.0.0.2" jobs: 0 })").find("jobs 0 must be 1-"),
            std::string::npos);
  EXPECT_NE(sweep_error(R"(host { name: "w1" ssh: "w1" address: "10.0.0.2" jobs: 100000 })").find("jobs 100000 must be 1-"),
            std::string::npos);
  EXPECT_NE(sweep_error(R"(host { name: "w1" ssh: "-x" address: "10.0.0.2" })").find("not a destination"), std::string::npos);
}

runtime::RunOptions options_for(bool record, bool view) {
  runtime::RunOptions o;
  o.scenario_path = scenario_file("paper-case1");
  o.record = record;
  o.view = view;
  return o;
}

TEST(HostsPlan, WorkdirsPerRunAndHostAndParticipantIndicesForTheBusiestHost) {
  const io::HostsFile f = io::parse_hosts(kThreeHosts, "hosts.txtpb");
  const runtime::RemoteRun run =
      runtime::plan_remote_run(f, options_for(true, true), "RUN", {"127.0.0.1", "10.0.0.1"}, "/here/bin", false);
  ASSERT_EQ(run.hosts.size(), 3u);
  EXPECT_EQ(run.hosts[0].workdir, "/tmp/armada-RUN-h0");
  EXPECT_EQ(run.hosts[2].workdir, "/scratch/armada-RUN-h2");
  EXPECT_EQ(run.hosts[0].bin_dir, "/here/bin");  // default: the launcher's own directory
  EXPECT_EQ(run.hosts[2].bin_dir, "/opt/armada/bin");
  EXPECT_EQ(run.local_host, "h0");
  // h0: recorder, coordinator, plant, the launcher and the view = 5 processes, + 2 spare.
  EXPECT_EQ(run.max_participant_index, 7);
  const runtime::RemoteRun copied = runtime::plan_remote_run(f, options_for(false, false), "RUN", {}, "/here/bin", true);
  EXPECT_EQ(copied.hosts[2].bin_dir, "/scratch/armada-RUN-h2/bin");
  EXPECT_EQ(copied.local_host, "");
  EXPECT_EQ(copied.max_participant_index, 4);  // two agents, + 2
  EXPECT_EQ(runtime::programs_for(copied.hosts[0].processes),
            (std::vector<std::string>{"armada", "armada-coordinator", "armada-plant"}));
}

TEST(HostsPlan, EveryProcessRunsThroughSshAndTetherWithItsHostsProfileAndALocalLog) {
  const io::HostsFile f = io::parse_hosts(kThreeHosts, "hosts.txtpb");
  const core::SystemSpec spec = case1();
  const runtime::RunOptions o = options_for(false, false);
  const runtime::RemoteRun run = runtime::plan_remote_run(f, o, "RUN", {}, "/here/bin", false);
  const std::vector<runtime::ChildPlan> plans =
      runtime::plan_remote_children(o, spec, run, 17, "/out/logs", "", true, "/tmp/cm");
  std::vector<std::string> names;
  for (const auto& p : plans) names.push_back(p.name + "@" + p.host);
  EXPECT_EQ(names, (std::vector<std::string>{"coordinator@h0", "plant@h0", "agent 1@h1", "agent 2@h1", "agent 3@h2",
                                             "agent 4@h2"}));
  const runtime::ChildPlan& agent3 = plans[4];
  EXPECT_EQ(agent3.spec.binary, runtime::ssh_binary());
  EXPECT_TRUE(agent3.spec.control_socket);
  EXPECT_EQ(agent3.spec.log_path, "/out/logs/h2/agent-3.log");
  const std::vector<std::string>& a = agent3.spec.args;
  EXPECT_NE(std::find(a.begin(), a.end(), "BatchMode=yes"), a.end());
  EXPECT_NE(std::find(a.begin(), a.end(), "ControlPath=/tmp/cm/%C"), a.end());
  ASSERT_GE(a.size(), 2u);
  EXPECT_EQ(a[a.size() - 2], "root@10.0.0.3");
  const std::string& command = a.back();
  for (const char* part : {"/opt/armada/bin/armada tether", "--cd /scratch/armada-RUN-h2",
                           "CYCLONEDDS_URI=file:///scratch/armada-RUN-h2/cyclonedds.xml,file:///scratch/armada-RUN-h2/security/agent-3.xml",
                           "-- /opt/armada/bin/armada-agent /scratch/armada-RUN-h2/scenario.txtpb", "--domain 17",
                           "--id 3", "--stats-file /scratch/armada-RUN-h2/run/links/agent-3.json"}) {
    EXPECT_NE(command.find(part), std::string::npos) << part << " not in " << command;
  }
  // The user's ssh options come first: for ssh the first value of an option wins.
  const runtime::ChildPlan& agent1 = plans[2];
  EXPECT_EQ(agent1.spec.args[0], "-i");
  EXPECT_EQ(agent1.spec.args[1], "/k ey");
}

TEST(HostsPlan, ShellQuotingSurvivesEveryCharacter) {
  const std::vector<std::string> words = {"plain", "with space", "it's", "$HOME", "a\"b", "", "back\\slash", "*"};
  const std::string command = runtime::shell_command(words);
  // The shell itself reads it back.
  const std::string dir = fresh_dir("quote");
  const Process p = spawn("/bin/sh", {"-c", "for w in " + command + "; do printf '[%s]\\n' \"$w\"; done"}, dir + "/out");
  ASSERT_EQ(exit_code(wait_for(p, std::chrono::seconds(10))), 0);
  std::string expected;
  for (const std::string& w : words) expected += "[" + w + "]\n";
  EXPECT_EQ(slurp(dir + "/out"), expected);
}

TEST(HostsPreflight, ReadsEachAnswerAsTheProblemItShows) {
  const io::HostsFile f = io::parse_hosts(kThreeHosts, "hosts.txtpb");
  const runtime::RemoteRun run = runtime::plan_remote_run(f, options_for(false, false), "RUN", {}, "/b", false);
  const runtime::RemoteHost& h1 = run.hosts[1];
  const std::map<std::string, std::string> ids = {{"armada", "aa"}, {"armada-agent", "bb"}};
  const auto problem = [&](int code, const std::string& out) {
    return runtime::preflight_problem(h1, {.exit_code = code, .output = out}, ids).value_or("ok");
  };
  const std::string good =
      "armada-check: hello\narmada-check: build-id armada aa\narmada-check: build-id armada-agent bb\n"
      "armada-check: addr 127.0.0.1/8\narmada-check: addr 10.0.0.2/24\n";
  EXPECT_EQ(problem(0, good), "ok");
  EXPECT_NE(problem(255, "ssh: connect to host 10.0.0.2 port 22: Connection refused\n").find("cannot be reached"),
            std::string::npos);
  EXPECT_NE(problem(255, "root@10.0.0.2: Permission denied (publickey).\n").find("refused the login"), std::string::npos);
  EXPECT_NE(problem(255, "Host key verification failed.\n").find("host key"), std::string::npos);
  EXPECT_NE(problem(-1, "").find("no answer"), std::string::npos);
  EXPECT_NE(problem(0, "armada-check: hello\narmada-check: missing /b/armada-agent\n").find("/b/armada-agent is missing"),
            std::string::npos);
  EXPECT_NE(problem(0, "armada-check: hello\narmada-check: cannot-run /b/armada-agent: libddsc.so.0: cannot open\n")
                .find("runtime packages"),
            std::string::npos);
  std::string other = good;
  other.replace(other.find("armada-agent bb"), 15, "armada-agent cc");
  EXPECT_NE(problem(0, other).find("another build of armada (build id cc, here bb)"), std::string::npos);
  std::string elsewhere = good;
  elsewhere.replace(elsewhere.find("10.0.0.2/24"), 11, "10.9.9.9/24");
  EXPECT_NE(problem(0, elsewhere).find("10.0.0.2 is not one of its addresses (it has 127.0.0.1, 10.9.9.9)"),
            std::string::npos);
  // Every answer names the host, on one line.
  for (const std::string& p : {problem(255, "x"), problem(0, other), problem(0, elsewhere)}) {
    EXPECT_EQ(p.rfind("host h1", 0), 0u) << p;
    EXPECT_EQ(p.find('\n'), std::string::npos) << p;
  }
}

TEST(HostsProfile, OwnAddressEveryPeerNoMulticast) {
  const io::HostsFile f = io::parse_hosts(kThreeHosts, "hosts.txtpb");
  const std::string xml = runtime::hosts_profile(f, f.hosts[1], 6);
  EXPECT_NE(xml.find("<NetworkInterface address=\"10.0.0.2\"/>"), std::string::npos);
  EXPECT_NE(xml.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos);
  EXPECT_NE(xml.find("<MaxAutoParticipantIndex>6</MaxAutoParticipantIndex>"), std::string::npos);
  for (const char* peer : {"10.0.0.1", "10.0.0.2", "10.0.0.3"}) {
    EXPECT_NE(xml.find(std::string("<Peer address=\"") + peer + "\"/>"), std::string::npos) << peer;
  }
  EXPECT_EQ(xml.find("--"), xml.find("<!--") + 2);  // no double dash inside the XML comment
}

TEST(HostsSecurity, AHostGetsOnlyItsOwnProcessesCredentialsWithPrivateKeysUnreadableToOthers) {
  const std::string dir = fresh_dir("hosts-security");
  const std::string sec = dir + "/sec";
  for (const char* d : {"/ca", "/identities", "/permissions"}) std::filesystem::create_directories(sec + d);
  for (const char* f : {"ca/identity_ca.pem", "ca/permissions_ca.pem", "ca/identity_ca.key", "governance.p7s"}) {
    std::ofstream(sec + "/" + f) << f;
  }
  for (const char* p : {"plant", "coordinator", "agent-1", "agent-2", "agent-3", "agent-4"}) {
    std::ofstream(sec + "/identities/" + std::string(p) + ".pem") << p;
    std::ofstream(sec + "/identities/" + std::string(p) + ".key") << p;
    std::ofstream(sec + "/permissions/" + std::string(p) + ".p7s") << p;
    std::ofstream(sec + "/" + std::string(p) + ".xml")
        << "<IdentityCA>file:" << sec << "/ca/identity_ca.pem</IdentityCA><PrivateKey>file:" << sec << "/identities/"
        << p << ".key</PrivateKey><Governance>file:" << sec << "/governance.p7s</Governance>";
  }
  const io::HostsFile f = io::parse_hosts(kThreeHosts, "hosts.txtpb");
  const runtime::RemoteRun run = runtime::plan_remote_run(f, options_for(false, false), "RUN", {}, "/b", false);
  const std::string stage = dir + "/stage";
  runtime::stage_host_files(run.hosts[2], {.scenario_text = "s", .profile = "p", .security_dir = sec, .local_bin_dir = "/b",
                                           .copy_binaries = false},
                            stage);
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::recursive_directory_iterator(stage)) {
    if (e.is_regular_file()) files.push_back(std::filesystem::relative(e.path(), stage).string());
  }
  std::sort(files.begin(), files.end());
  EXPECT_EQ(files, (std::vector<std::string>{"cyclonedds.xml", "scenario.txtpb", "security/agent-3.xml",
                                             "security/agent-4.xml", "security/ca/identity_ca.pem",
                                             "security/ca/permissions_ca.pem", "security/governance.p7s",
                                             "security/identities/agent-3.key", "security/identities/agent-3.pem",
                                             "security/identities/agent-4.key", "security/identities/agent-4.pem",
                                             "security/permissions/agent-3.p7s", "security/permissions/agent-4.p7s"}));
  struct stat st {};
  ASSERT_EQ(::stat((stage + "/security/identities/agent-3.key").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  const std::string fragment = slurp(stage + "/security/agent-3.xml");
  EXPECT_NE(fragment.find("file:/scratch/armada-RUN-h2/security/identities/agent-3.key"), std::string::npos) << fragment;
  EXPECT_NE(fragment.find("file:/scratch/armada-RUN-h2/security/governance.p7s"), std::string::npos) << fragment;
  EXPECT_EQ(fragment.find(sec), std::string::npos) << fragment;  // no path of this machine's left
  std::filesystem::remove_all(dir);
}

TEST(RemoteStatus, TethersCodesReadAsTheProcessesDeathAndSshsOwnAsALostConnection) {
  bool lost = true;
  const int killed = runtime::remote_status(W_EXITCODE(128 + SIGKILL, 0), &lost);
  EXPECT_FALSE(lost);
  EXPECT_TRUE(WIFSIGNALED(killed));
  EXPECT_EQ(WTERMSIG(killed), SIGKILL);
  const int converged = runtime::remote_status(W_EXITCODE(0, 0), &lost);
  EXPECT_FALSE(lost);
  EXPECT_TRUE(WIFEXITED(converged) && WEXITSTATUS(converged) == 0);
  (void)runtime::remote_status(W_EXITCODE(255, 0), &lost);
  EXPECT_TRUE(lost);
  (void)runtime::remote_status(SIGKILL, &lost);  // the ssh client itself killed
  EXPECT_TRUE(lost);
  runtime::Child c;
  c.name = "agent 3";
  c.host = "lab2";
  c.status = killed;
  EXPECT_EQ(runtime::describe_end(c), "agent 3 on host lab2 killed by signal 9 (Killed)");
  c.connection_lost = true;
  c.status = W_EXITCODE(255, 0);
  EXPECT_EQ(runtime::describe_end(c), "agent 3 on host lab2: its ssh connection was lost (ssh exited with code 255)");
}

// armada tether with a socket as its input, as ssh would give it.
struct Tethered {
  pid_t pid = -1;
  int control = -1;
  std::string log;
};

Tethered tether(const std::string& dir, const std::string& script) {
  Tethered t;
  t.log = dir + "/tether.log";
  t.pid = runtime::start_child({.binary = binary("armada"),
                                .args = {"tether", "--grace", "1", "--", "/bin/sh", "-c", script},
                                .env = {},
                                .log_path = t.log,
                                .append_log = false,
                                .stdin_path = {},
                                .control_socket = true,
                                .stdout_path = {},
                                .own_process_group = false},
                               &t.control);
  return t;
}

int wait_status(pid_t pid) { return wait_for(Process{pid, ""}, std::chrono::seconds(20)); }

// The shell's pid, once it has written it.
pid_t pid_in(const std::string& pid_file) {
  for (int i = 0; i < 500 && !std::filesystem::exists(pid_file); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  return static_cast<pid_t>(std::stoi(slurp(pid_file)));
}

// Running, or stopped: not a zombie (a killed orphan waits for this machine's init to reap it).
bool alive(pid_t pid) {
  const std::string stat = slurp("/proc/" + std::to_string(pid) + "/stat");
  const std::size_t close = stat.rfind(')');
  return close != std::string::npos && close + 2 < stat.size() && stat[close + 2] != 'Z' && stat[close + 2] != 'X';
}

TEST(Tether, ALetterIsASignalAndTheExitSaysHowItsProcessEnded) {
  const std::string dir = fresh_dir("tether-letter");
  Tethered t = tether(dir, "echo $$ > " + dir + "/pid; while :; do sleep 0.05; done");
  const pid_t shell = pid_in(dir + "/pid");
  EXPECT_TRUE(alive(shell));
  ASSERT_EQ(::send(t.control, "K", 1, MSG_NOSIGNAL), 1);
  const int status = wait_status(t.pid);
  EXPECT_EQ(exit_code(status), 128 + SIGKILL) << slurp(t.log);
  EXPECT_NE(slurp(t.log).find("killed by signal 9"), std::string::npos) << slurp(t.log);
  EXPECT_FALSE(alive(shell));
  ::close(t.control);
}

TEST(Tether, TheEndOfItsInputEndsItsProcessGroupEvenWhenSigtermIsIgnored) {
  const std::string dir = fresh_dir("tether-eof");
  // The shell ignores SIGTERM and leaves a grandchild in its group: both must go within the grace.
  Tethered t = tether(dir, "trap '' TERM; sleep 60 & echo $! > " + dir + "/grandchild; echo $$ > " + dir +
                               "/pid; while :; do sleep 0.05; done");
  const pid_t shell = pid_in(dir + "/pid");
  const pid_t grandchild = pid_in(dir + "/grandchild");
  ::close(t.control);  // as when the launcher, its ssh or the connection is gone
  const auto start = std::chrono::steady_clock::now();
  const int status = wait_status(t.pid);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(exit_code(status), 128 + SIGKILL) << slurp(t.log);
  EXPECT_LT(took, 10.0);  // --grace 1 then SIGKILL; 10 s leaves room for a loaded machine
  EXPECT_NE(slurp(t.log).find("the launcher's connection ended"), std::string::npos) << slurp(t.log);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_FALSE(alive(shell));
  EXPECT_FALSE(alive(grandchild));
}

TEST(Tether, PassesItsProcessesExitCodeAndRefusesBadArguments) {
  const std::string dir = fresh_dir("tether-exit");
  Tethered t = tether(dir, "exit 3");
  EXPECT_EQ(exit_code(wait_status(t.pid)), 3);
  ::close(t.control);
  const Process bad = spawn(binary("armada"), {"tether", "--grace", "x", "--", "/bin/true"}, dir + "/bad.log");
  EXPECT_EQ(exit_code(wait_for(bad, std::chrono::seconds(10))), 2);
  EXPECT_NE(slurp(dir + "/bad.log").find("--grace takes"), std::string::npos);
  // Input /dev/null: ended at once, yet the failed start is what it reports.
  const Process missing = spawn("/bin/sh", {"-c", binary("armada") + " tether -- " + dir + "/nothing < /dev/null"},
                                dir + "/missing.log");
  EXPECT_EQ(exit_code(wait_for(missing, std::chrono::seconds(10))), 127);
  EXPECT_NE(slurp(dir + "/missing.log").find("cannot start " + dir + "/nothing: No such file"), std::string::npos)
      << slurp(dir + "/missing.log");
}

TEST(BuildId, EveryProgramSaysTheSameKindOfIdAndDifferentProgramsDiffer) {
  const std::string dir = fresh_dir("build-id");
  std::map<std::string, std::string> ids;
  for (const char* program : {"armada", "armada-plant", "armada-agent", "armada-coordinator", "armada-recorder"}) {
    const Process p = spawn(binary(program), {"--build-id"}, dir + "/" + program);
    ASSERT_EQ(exit_code(wait_for(p, std::chrono::seconds(20))), 0) << program << ": " << slurp(dir + "/" + program);
    ids[program] = slurp(dir + "/" + program);
    EXPECT_TRUE(std::regex_match(ids[program], std::regex("[0-9a-f]{16,64}\n"))) << program << ": " << ids[program];
  }
  EXPECT_NE(ids["armada-plant"], ids["armada-agent"]);
}

}  // namespace
}  // namespace armada::test
