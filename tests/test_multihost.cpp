// Several hosts, rehearsed on one machine: network namespaces made by deploy/netns-hosts.sh act
// as hosts (own stack, own address, joined by a bridge in a namespace of its own), DDS runs on
// the profile deploy/hosts-profile.sh writes (unicast peers, no multicast). Plant and
// coordinator run on host 0, agents 1 and 2 in one process on host 1, agents 3 and 4 as two
// processes on host 2. The lockstep run must equal armada sim bit for bit, as on one host.
// Skips where namespaces cannot be made (not root, no CAP_NET_ADMIN, no veth or bridge).
#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>

#include "armada/runtime/shared/domain_lease.hpp"
#include "process_helpers.hpp"

namespace armada::test {
namespace {

using std::chrono::seconds;

std::string script(const std::string& name) { return std::string(ARMADA_SOURCE_DIR) + "/deploy/" + name; }

// Runs a command to completion; its exit code, its output in `out`.
int run_command(const std::vector<std::string>& args, const std::string& log, std::string* out = nullptr) {
  const Process p = spawn(args.front(), {args.begin() + 1, args.end()}, log);
  const int code = exit_code(wait_for(p, seconds(60)));
  if (out) *out = slurp(log);
  return code;
}

class MultiHost : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fresh_dir("multihost");
    const int code = run_command({"/bin/bash", script("netns-hosts.sh"), "up", "--hosts", "3", "--prefix", prefix_,
                                  "--subnet", subnet_},
                                 dir_ + "/up.log", &up_log_);
    if (code == 77) GTEST_SKIP() << "network namespaces cannot be made here: " << up_log_;
    ASSERT_EQ(code, 0) << up_log_;
    up_ = true;
  }
  void TearDown() override {
    if (!up_) return;
    std::string log;
    EXPECT_EQ(run_command({"/bin/bash", script("netns-hosts.sh"), "down", "--prefix", prefix_}, dir_ + "/down.log", &log), 0)
        << log;
  }

  // A process on host `host` with the multi-host profile.
  Process on_host(int host, const std::string& program, std::vector<std::string> args, const std::string& log) {
    args.insert(args.begin(), {script("netns-hosts.sh"), "exec", "--prefix", prefix_, "h" + std::to_string(host),
                               "/usr/bin/env", "CYCLONEDDS_URI=file://" + dir_ + "/profile.xml", program});
    return spawn("/bin/bash", args, log);
  }

  runtime::DomainLease lease_{1 + static_cast<int>(::getpid() % 200)};
  // Names and a subnet of this test's own, so parallel or stale runs cannot collide.
  std::string prefix_ = "armt" + std::to_string(::getpid() % 100000);
  std::string subnet_ = "10.203." + std::to_string(::getpid() % 250) + ".0/24";
  std::string dir_, up_log_;
  bool up_ = false;
};

TEST_F(MultiHost, LockstepAcrossNamespacesEqualsSim) {
  std::string peers;
  ASSERT_EQ(run_command({"/bin/bash", script("netns-hosts.sh"), "peers", "--prefix", prefix_}, dir_ + "/peers.log", &peers), 0);
  while (!peers.empty() && (peers.back() == '\n' || peers.back() == ' ')) peers.pop_back();
  ASSERT_EQ(std::count(peers.begin(), peers.end(), ','), 2) << peers;  // three hosts
  std::string log;
  ASSERT_EQ(run_command({"/bin/bash", script("hosts-profile.sh"), "--interface", "eth0", "--peers", peers,
                         "--processes-per-host", "2", "--out", dir_ + "/profile.xml"},
                        dir_ + "/profile.log", &log),
            0)
      << log;
  const std::string profile = slurp(dir_ + "/profile.xml");
  EXPECT_NE(profile.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos) << profile;

  const std::string s = scenario_file("paper-case1");
  const std::vector<std::string> common = {s, "--domain", std::to_string(lease_.domain_id()), "--start-timeout", "30"};
  const Process sim = spawn(binary("armada"), {"sim", s, "--out", dir_ + "/sim", "--quiet", "--duration", "5"},
                            dir_ + "/sim.log");
  std::vector<Process> others;
  others.push_back(on_host(0, binary("armada-coordinator"), common, dir_ + "/coordinator.log"));
  others.push_back(on_host(1, binary("armada-agent"), concat(common, {"--id", "1,2"}), dir_ + "/agents-1-2.log"));
  others.push_back(on_host(2, binary("armada-agent"), concat(common, {"--id", "3"}), dir_ + "/agent-3.log"));
  others.push_back(on_host(2, binary("armada-agent"), concat(common, {"--id", "4"}), dir_ + "/agent-4.log"));
  const Process plant = on_host(0, binary("armada-plant"), concat(common, {"--out", dir_ + "/run", "--duration", "5"}),
                                dir_ + "/plant.log");
  EXPECT_EQ(exit_code(wait_for(plant, seconds(90))), 1) << slurp(dir_ + "/plant.log");  // 5 s: not yet converged
  for (const Process& p : others) EXPECT_EQ(exit_code(wait_for(p, seconds(20))), 0) << p.log_path << "\n" << slurp(p.log_path);
  EXPECT_EQ(exit_code(wait_for(sim, seconds(60))), 1);
  ASSERT_TRUE(std::filesystem::exists(dir_ + "/run/trajectory.csv")) << slurp(dir_ + "/plant.log");
  EXPECT_EQ(slurp(dir_ + "/sim/trajectory.csv"), slurp(dir_ + "/run/trajectory.csv"));
}

}  // namespace
}  // namespace armada::test
