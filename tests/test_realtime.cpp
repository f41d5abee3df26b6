// A real-time run of the paper's Case 1: the plant ticks on the wall clock at 1 kHz. Runs alone
// (RUN_SERIAL): its timing is what it tests, and a parallel test would steal its cores.
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include "armada/runtime/domain_lease.hpp"
#include "process_helpers.hpp"
#include "record.pb.h"

namespace armada::test {
namespace {

using std::chrono::seconds;

TEST(Realtime, Case1ConvergesWithSaneTiming) {
  const runtime::DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  const std::string dir = fresh_dir("realtime");
  const Process run = spawn(binary("armada"),
                            {"run", scenario_file("paper-case1"), "--mode", "realtime", "--out", dir, "--domain",
                             std::to_string(lease.domain_id()), "--csv-every", "100"},
                            dir + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(90))), 0) << slurp(dir + "/run.log");
  const record::RunSummary s = read_summary(dir);
  EXPECT_TRUE(s.converged());
  const record::TimingSummary& t = s.timing();
  EXPECT_EQ(t.mode(), "realtime");
  EXPECT_EQ(t.ticks(), 20001u);
  // Wall clock follows simulated time: 20 s, plus re-anchoring after overruns (each < a few ms).
  EXPECT_GE(t.wall_time_s(), 20.0);
  EXPECT_LT(t.wall_time_s(), 30.0);
  const auto& rtt = t.command_round_trip();
  EXPECT_GT(rtt.count(), 0.5 * 4 * 20001);      // most commands arrive at all
  EXPECT_GT(rtt.p50_us(), 1.0);                 // a DDS round trip takes microseconds, not zero
  EXPECT_LT(rtt.p50_us(), 1000.0);              // the median command is in within its 1 ms tick
  EXPECT_LE(rtt.p50_us(), rtt.p99_us());
  EXPECT_LE(rtt.p99_us(), rtt.max_us());
  // On a shared 2-core host a share of commands misses the 0.6 ms deadline; the run must still
  // converge, and the misses must be a minority.
  EXPECT_LT(t.missing_commands_held(), 4u * 20001u / 4);
  EXPECT_EQ(t.rejected_samples(), 0u);
}

}  // namespace
}  // namespace armada::test
