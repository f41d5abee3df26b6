// DDS Security (deploy/security-init.sh, armada run --security): every process has its own
// identity and permissions; the run works as without security, a participant without valid
// credentials reaches nothing, and an agent's credentials let it write only its own command and
// position topics.
#include <filesystem>

#include <gtest/gtest.h>

#include "armada/runtime/shared/domain_lease.hpp"
#include "process_helpers.hpp"

namespace armada::test {
namespace {

using std::chrono::seconds;

class Security : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    credentials_ = fresh_dir("security-credentials") + "/sec";
    const Process init = spawn("/bin/bash",
                               {std::string(ARMADA_SOURCE_DIR) + "/deploy/security-init.sh", credentials_, "--agents",
                                "1,2,3,4", "--days", "2"},
                               credentials_ + ".log");
    ASSERT_EQ(exit_code(wait_for(init, seconds(60))), 0) << slurp(credentials_ + ".log");
  }

  // CYCLONEDDS_URI for a process with `identity`'s credentials on the loopback profile.
  static std::string secured(const std::string& identity) {
    return "CYCLONEDDS_URI=file://" + std::string(ARMADA_SOURCE_DIR) + "/deploy/cyclonedds-loopback.xml,file://" +
           credentials_ + "/" + identity + ".xml";
  }

  int try_writer(const std::string& identity, const std::string& topic, std::string* out) {
    const std::string log = dir_ + "/try-" + identity + "-" + topic + ".log";
    const Process p = spawn("/usr/bin/env", {secured(identity), ARMADA_INJECT, "--domain", domain_arg(), "--try-writer", topic}, log);
    const int code = exit_code(wait_for(p, seconds(30)));
    *out = slurp(log);
    return code;
  }

  std::string domain_arg() const { return std::to_string(lease_.domain_id()); }

  static std::string credentials_;
  runtime::DomainLease lease_{1 + static_cast<int>(::getpid() % 200)};
  std::string dir_ = fresh_dir("security");
};
std::string Security::credentials_;

TEST_F(Security, SecuredRunEqualsSimAndAnUnauthenticatedWriterReachesNothing) {
  const std::string s = scenario_file("paper-case1");
  const Process sim = spawn(binary("armada"), {"sim", s, "--out", dir_ + "/sim", "--quiet", "--duration", "5"}, dir_ + "/sim.log");
  const Process run = spawn(binary("armada"),
                            {"run", s, "--out", dir_ + "/run", "--duration", "5", "--domain", domain_arg(), "--security",
                             credentials_},
                            dir_ + "/run.log");
  // No credentials at all: the plain loopback profile, writing malformed samples on every topic.
  const Process rogue = spawn(ARMADA_INJECT, {"--domain", domain_arg(), "--after", "2", "--for", "3"}, dir_ + "/rogue.log");
  EXPECT_EQ(exit_code(wait_for(run, seconds(120))), 1) << slurp(dir_ + "/run.log");  // 5 s: not yet converged
  EXPECT_EQ(exit_code(wait_for(rogue, seconds(30))), 0);
  EXPECT_EQ(exit_code(wait_for(sim, seconds(60))), 1);
  EXPECT_EQ(slurp(dir_ + "/sim/trajectory.csv"), slurp(dir_ + "/run/trajectory.csv"));
  const record::RunSummary summary = read_summary(dir_ + "/run");
  // Nothing of the rogue's reached any process: not even as a rejected sample.
  EXPECT_EQ(summary.rejections_size(), 0) << summary.DebugString();
  EXPECT_EQ(summary.timing().rejected_samples(), 0u);
  EXPECT_TRUE(processes_on_domain(lease_.domain_id()).empty());
}

TEST_F(Security, AnAgentMayWriteOnlyItsOwnCommandAndPosition) {
  std::string out;
  EXPECT_EQ(try_writer("agent-2", "armada_command_1", &out), 4) << out;
  EXPECT_NE(out.find("Not Allowed By Security"), std::string::npos) << out;
  EXPECT_EQ(try_writer("agent-2", "armada_ee_1", &out), 4) << out;
  EXPECT_NE(out.find("Not Allowed By Security"), std::string::npos) << out;
  // The control: the same credentials on its own topics are allowed.
  EXPECT_EQ(try_writer("agent-2", "armada_command_2", &out), 0) << out;
  EXPECT_EQ(try_writer("agent-2", "armada_ee_2", &out), 0) << out;
  // And the coordinator, which only reads positions, may not write one.
  EXPECT_EQ(try_writer("coordinator", "armada_ee_3", &out), 4) << out;
}

TEST_F(Security, RunWithoutCredentialsForAnAgentIsRefusedUpFront) {
  const std::string s = std::string(ARMADA_SOURCE_DIR) + "/scenarios/hexa6-mixed.txtpb";  // arms 5, 6: none made
  const Process run = spawn(binary("armada"), {"run", s, "--out", dir_ + "/hexa", "--security", credentials_}, dir_ + "/hexa.log");
  EXPECT_EQ(exit_code(wait_for(run, seconds(30))), 2);
  const std::string log = slurp(dir_ + "/hexa.log");
  EXPECT_NE(log.find("no credentials for agent-5"), std::string::npos) << log;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/hexa/logs/coordinator.log"));  // refused before any start
}

}  // namespace
}  // namespace armada::test
