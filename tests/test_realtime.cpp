// A real-time run of the paper's Case 1: the plant ticks on the wall clock at 1 kHz. Runs alone
// (RUN_SERIAL): its timing is what it tests, and a parallel test would steal its cores.
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include <iostream>
#include <thread>

#include "armada/runtime/shared/domain_lease.hpp"
#include "armada/runtime/shared/process.hpp"
#include "process_helpers.hpp"
#include "record.pb.h"
#include "wakeup_floor.hpp"

namespace armada::test {
namespace {

using std::chrono::seconds;

TEST(Realtime, Case1ConvergesWithSaneTiming) {
  const runtime::DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  const std::string dir = fresh_dir("realtime");
  // The machine's floor over the same seconds: the 1 ms tick and its 0.6 ms command deadline.
  WakeupFloor floor_probe(std::chrono::microseconds(1000), std::chrono::microseconds(600),
                          runtime::kDefaultRealtimePriority + 1);
  const Process run = spawn(binary("armada"),
                            {"run", scenario_file("paper-case1"), "--mode", "realtime", "--out", dir, "--domain",
                             std::to_string(lease.domain_id()), "--csv-every", "100"},
                            dir + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(90))), 0) << slurp(dir + "/run.log");
  const WakeupCounts floor = floor_probe.stop();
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
  // Measured on this 2-core machine kind (docs/performance.md): at SCHED_FIFO, where permitted,
  // 0.01-0.06 % of commands miss the 0.6 ms deadline, alone or beside two busy loops, on hosts
  // where cyclictest missed no period; at normal priority 0.02 % alone, 5.7 % beside two busy
  // loops. Where the host itself wakes threads late, no program keeps those deadlines, and the
  // bounds add what the probe saw: 2 x its late fraction, since each tick four agents answer on
  // two CPUs where the probe's one token does (measured on a noisy host: armada's late fraction
  // 0.7-2.0 x the probe's, docs/performance.md), and 3 x its late timer wake-ups: the plant's tick meets those alike,
  // and, at the agents' priority where the probe is above them, also waits behind their backlog
  // when a stalled vCPU resumes (measured: 0.6-1.6 x the probe's, 2.3 x in a CI run where the
  // probe saw 124). A regression of the kind these bounds are for (a spin at SCHED_FIFO, a lost
  // wake-up) costs tens of percent of the ticks, far above them.
  // A probe that could not run above armada measures armada's own load, so it allows nothing; a
  // host that misses over 5 % of deadlines by itself cannot test real time, and says so.
  // Under AddressSanitizer every step's work (the agents' commands, DDS's copies) is 2-3 x slower,
  // so more of the tail crosses the deadline: measured on a noisy host, 1.0-2.6 % late (1.5-3.8 x
  // the probe's fraction) and 31-57 overruns where the probe saw 24-64 late wake-ups. The sanitized
  // suite checks this path's memory and behaviour; the plain build's bounds are the timing claim.
  const bool fifo = slurp(dir + "/logs/plant.log").find("SCHED_FIFO") != std::string::npos;
  const bool floor_measured = fifo && floor.fifo;
  if (floor_measured && floor.late_over_deadline_fraction() > 0.05) {
    GTEST_SKIP() << "this host misses real-time deadlines by itself: " << floor.describe();
  }
  const double missed = static_cast<double>(t.missing_commands_held()) / (4.0 * 20001.0);
  const double quiet_missed = kSanitized ? 0.03 : 0.01;
  const double floor_factor = kSanitized ? 4.0 : 2.0;
  const double allowed_missed = (fifo ? quiet_missed : 0.2) +
                                (floor_measured ? floor_factor * floor.late_over_deadline_fraction() : 0.0);
  EXPECT_LT(missed, allowed_missed) << (fifo ? "at SCHED_FIFO; " : "at normal priority; ") << floor.describe();
  const std::uint64_t quiet_overruns = kSanitized ? 60u : 20u;
  const std::uint64_t allowed_overruns =
      (fifo ? quiet_overruns : 400u) + (floor_measured ? floor.late_over_period_in(t.ticks()) * 3 : 0u);
  EXPECT_LT(t.tick_overruns(), allowed_overruns) << floor.describe();  // quiet host: ≤ 0.1 % / 2 % of ticks
  std::cout << floor.describe() << "; armada: " << missed * 100 << " % of commands late, " << t.tick_overruns()
            << " overruns\n";
  EXPECT_EQ(t.rejected_samples(), 0u);
}

// The probe the bounds above lean on counts as the plant does: a wake-up over a period late is one
// overrun however many periods it missed (the caller re-anchors), a hand-off back at or after the
// deadline is one late command.
TEST(Realtime, WakeupFloorCountsLikeThePlant) {
  constexpr std::int64_t period = 1'000'000, deadline = 600'000;  // ns
  WakeupCounts c;
  EXPECT_FALSE(c.count(period, deadline, 20'000, 80'000));     // on time
  EXPECT_FALSE(c.count(period, deadline, period, period + 1));  // exactly a period late: not an overrun
  EXPECT_EQ(c.late_over_period, 0u);
  EXPECT_EQ(c.late_over_deadline, 1u);                          // but its token came back too late
  EXPECT_TRUE(c.count(period, deadline, 5 * period, 5 * period + 50'000));  // a 5-period stall: one overrun
  EXPECT_EQ(c.late_over_period, 1u);
  EXPECT_EQ(c.late_over_deadline, 2u);
  EXPECT_FALSE(c.count(period, deadline, 10'000, deadline));    // answered at the deadline: late
  EXPECT_EQ(c.late_over_deadline, 3u);
  EXPECT_EQ(c.wakeups, 4u);
  EXPECT_EQ(c.max_latency_us, 5050);
  EXPECT_DOUBLE_EQ(c.late_over_deadline_fraction(), 0.75);
  EXPECT_EQ(c.late_over_period_in(2), 0u);  // 1 in 4 periods, scaled to a 2-period run: 0.5, rounded down
  EXPECT_EQ(c.late_over_period_in(100), 1u);
}

// The probe itself: one wake-up per period at most (fewer where the host stalls it), each answered
// by its second thread.
TEST(Realtime, WakeupFloorProbeWakesEachPeriod) {
  const auto started = std::chrono::steady_clock::now();
  WakeupFloor probe(std::chrono::microseconds(1000), std::chrono::microseconds(600),
                    runtime::kDefaultRealtimePriority + 1);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const WakeupCounts c = probe.stop();
  const auto elapsed_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                              std::chrono::steady_clock::now() - started).count();
  EXPECT_LE(c.wakeups, static_cast<std::uint64_t>(elapsed_ms) + 1);  // never more than one a period
  EXPECT_GE(c.wakeups, 100u);  // even a host stalling it two thirds of the time wakes it 100 times
  EXPECT_GT(c.max_latency_us, 0);  // a wake-up and two hand-offs take microseconds, not zero
  EXPECT_EQ(probe.stop().wakeups, c.wakeups);  // a second stop returns the same counts
}

TEST(Realtime, ImpairmentsAreAppliedInWallClockTime) {
  const runtime::DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  const std::string dir = fresh_dir("realtime-impaired");
  const Process run = spawn(binary("armada"),
                            {"run", scenario_file("paper-case1"), "--mode", "realtime", "--out", dir, "--domain",
                             std::to_string(lease.domain_id()), "--csv-every", "100", "--neighbour-delay", "0.05",
                             "--neighbour-loss", "0.2"},
                            dir + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(90))), 0) << slurp(dir + "/run.log");
  const record::RunSummary s = read_summary(dir);
  // The simulator with the same impairments settles at 14.14 s; neighbour delay is harmless.
  EXPECT_TRUE(s.converged());
  ASSERT_EQ(s.links_size(), 18);
  int neighbour_links = 0;
  for (const auto& l : s.links()) {
    if (l.name().find("plant") != std::string::npos) continue;
    ++neighbour_links;
    EXPECT_DOUBLE_EQ(l.delay_p50_s(), 0.05) << l.name();  // a fixed delay, no jitter
    // Counted over the messages that reached the receiver: ≈ 20 % of some 18 000.
    const double loss = static_cast<double>(l.dropped()) / static_cast<double>(l.sent());
    EXPECT_GT(loss, 0.15) << l.name();
    EXPECT_LT(loss, 0.25) << l.name();
    // Data is at least the delay old when used, and (20 % loss) seldom much older.
    EXPECT_GE(l.max_age_used_s(), 0.05) << l.name();
    EXPECT_LT(l.max_age_used_s(), 0.2) << l.name();
  }
  EXPECT_EQ(neighbour_links, 10);
}

// Agents 2 and 4 and the coordinator SIGKILLed and restarted in real time: the plant's watchdog
// brakes each orphaned arm (damping) until its agent is back, which then rejoins; the formation
// still converges within the 25 s run.
TEST(Realtime, KilledAgentsRejoinWhileTheWatchdogHoldsTheirArms) {
  const runtime::DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  const std::string dir = fresh_dir("realtime-restarts");
  const Process run = spawn(binary("armada"),
                            {"run", scenario_file("faults/case1-restarts"), "--mode", "realtime", "--out", dir,
                             "--domain", std::to_string(lease.domain_id()), "--csv-every", "100"},
                            dir + "/run.log");
  ASSERT_EQ(exit_code(wait_for(run, seconds(120))), 0) << slurp(dir + "/run.log");
  const record::RunSummary s = read_summary(dir);
  EXPECT_TRUE(s.converged());
  ASSERT_EQ(s.process_events_size(), 6);
  for (const int arm : {1, 3}) {  // arms 2 and 4: each down for 1.5-2 s of wall time
    EXPECT_EQ(s.arms(arm).watchdog_engagements(), 1u) << "arm " << s.arms(arm).id();
    // ≥ the restart delay less the 50 ms timeout, plus the restarted agent's start-up (≈ 1.5 s).
    EXPECT_GT(s.arms(arm).watchdog_safe_steps(), 1000u) << "arm " << s.arms(arm).id();
    EXPECT_LT(s.arms(arm).watchdog_safe_steps(), 10000u) << "arm " << s.arms(arm).id();
  }
  EXPECT_EQ(s.arms(0).watchdog_engagements(), 0u);  // arm 1's agent was never away
  const std::string plant_log = slurp(dir + "/logs/plant.log");
  EXPECT_NE(plant_log.find("arm 2: fresh commands again"), std::string::npos) << plant_log;
}

}  // namespace
}  // namespace armada::test
