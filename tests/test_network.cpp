#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include "armada/core/closed_loop.hpp"
#include "armada/core/network.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

const LinkId kLink{LinkKind::kNeighbour, 1, 2};

TEST(LinkChannel, IidLossRateMatchesItsProbability) {
  LinkImpairment lossy;
  lossy.loss = 0.2;
  LinkChannel channel(kLink, lossy, 7, 1e-3);
  constexpr int kSteps = 100000;
  for (int k = 0; k < kSteps; ++k) (void)channel.decide(k);
  const double rate = static_cast<double>(channel.stats().dropped) / kSteps;
  // Binomial: σ = √(p(1−p)/n) ≈ 0.0013; 5σ keeps a false alarm below 1e-6.
  EXPECT_NEAR(rate, 0.2, 0.0065);
  EXPECT_EQ(channel.stats().sent, static_cast<std::uint64_t>(kSteps));
  EXPECT_EQ(channel.stats().delivered + channel.stats().dropped, channel.stats().sent);
}

TEST(LinkChannel, GilbertElliottBurstsHaveTheirMeanLengthAndLongRunRate) {
  LinkImpairment bursty;
  bursty.bursty = true;
  bursty.p_good_to_bad = 0.01;
  bursty.p_bad_to_good = 0.2;  // mean burst 5 steps
  LinkChannel channel(kLink, bursty, 3, 1e-3);
  constexpr int kSteps = 400000;
  int bursts = 0, lost = 0;
  bool previous = false;
  for (int k = 0; k < kSteps; ++k) {
    const bool dropped = channel.decide(k).dropped;
    if (dropped && !previous) ++bursts;
    lost += dropped;
    previous = dropped;
  }
  // Stationary bad share p_gb / (p_gb + p_bg) = 0.0476; the chain's correlation widens the
  // estimate's spread to ≈ 0.002 over this run, 0.006 leaves 3σ.
  EXPECT_NEAR(static_cast<double>(lost) / kSteps, 0.01 / 0.21, 0.006);
  EXPECT_NEAR(static_cast<double>(lost) / bursts, 5.0, 0.5);  // ≈ 1900 bursts: σ ≈ 0.1
}

TEST(LinkChannel, DecisionsDependOnlyOnSeedLinkAndStep) {
  LinkImpairment imp;
  imp.loss = 0.3;
  imp.bursty = true;
  imp.p_good_to_bad = 0.05;
  imp.p_bad_to_good = 0.3;
  imp.loss_bad = 0.9;
  imp.jitter = JitterKind::kExponential;
  imp.jitter_s = 0.003;
  LinkChannel every(kLink, imp, 11, 1e-3), sparse(kLink, imp, 11, 1e-3), other_link(LinkId{LinkKind::kNeighbour, 2, 1}, imp, 11, 1e-3);
  int differ = 0;
  for (int k = 0; k < 2000; ++k) {
    const Fate a = every.decide(k);
    if (k % 7 == 0) {  // a receiver that saw only every 7th message decides the same for those
      const Fate b = sparse.decide(k);
      EXPECT_EQ(a.dropped, b.dropped) << k;
      EXPECT_EQ(a.delay_steps, b.delay_steps) << k;
    }
    differ += other_link.decide(k).dropped != a.dropped;
  }
  EXPECT_GT(differ, 100);  // another link draws independently
}

TEST(LinkChannel, DelayJitterAndOutages) {
  LinkImpairment imp;
  imp.delay_s = 0.002;
  imp.jitter = JitterKind::kUniform;
  imp.jitter_s = 0.003;
  imp.outages = {{0.5, 0.6}};
  LinkChannel channel(kLink, imp, 5, 1e-3);
  for (int k = 0; k < 1000; ++k) {
    const Fate f = channel.decide(k);
    const bool in_outage = k >= 500 && k < 600;
    EXPECT_EQ(f.dropped, in_outage) << k;
    if (!f.dropped) {
      EXPECT_GE(f.delay_s, 0.002);
      EXPECT_LT(f.delay_s, 0.005);
      EXPECT_EQ(f.delay_steps, static_cast<std::int64_t>(std::ceil(f.delay_s / 1e-3 - 1e-9)));
    }
  }
  LinkImpairment exact;
  exact.delay_s = 0.002;
  EXPECT_EQ(LinkChannel(kLink, exact, 1, 1e-3).decide(0).delay_steps, 2);  // 2 periods, not 3
}

TEST(Inbox, DeliversTheNewestArrivedMessage) {
  Inbox<int> inbox;
  inbox.push(0, 3, 10);  // sent at 0, arrives at 3
  inbox.push(1, 2, 11);  // overtakes it
  inbox.push(2, 9, 12);
  EXPECT_EQ(inbox.at(1), nullptr);
  ASSERT_NE(inbox.at(2), nullptr);
  EXPECT_EQ(inbox.at(2)->payload, 11);
  EXPECT_EQ(inbox.at(5)->payload, 11);  // message 0 arrived at 3 but is older than message 1
  EXPECT_EQ(inbox.at(9)->payload, 12);
}

TEST(ImpairedLoop, SameSeedSameRunOtherSeedOtherRun) {
  SystemSpec spec = test::paper_case(1, 1e-3, 3.0);
  spec.network.neighbour.loss = 0.3;
  spec.network.neighbour.delay_s = 0.005;
  spec.network.plant_to_agent.loss = 0.05;
  const RunStats a = simulate(spec), b = simulate(spec);
  EXPECT_EQ(std::memcmp(a.arms[0].final_state.q.data(), b.arms[0].final_state.q.data(), 16), 0);
  spec.network.seed = 2;
  const RunStats c = simulate(spec);
  EXPECT_NE(a.arms[0].final_state.q, c.arms[0].final_state.q);
  ASSERT_EQ(a.links.size(), 18u);  // 4 plant → agent, 10 neighbour, 4 agent → plant
  EXPECT_GT(a.links[1].dropped, 0u);
}

TEST(ImpairedLoop, IdealLinksChangeNothing) {
  const SystemSpec spec = test::paper_case(1, 1e-3, 2.0);
  const RunStats stats = simulate(spec);
  for (const LinkStats& l : stats.links) {
    EXPECT_EQ(l.dropped, 0u) << l.link.name();
    EXPECT_EQ(l.max_age_steps, 0) << l.link.name();
  }
}

TEST(ImpairedLoop, DropAfterTimeoutLeavesOutAnEdgeDuringAnOutage) {
  SystemSpec spec = test::paper_case(1, 1e-3, 2.0);
  NetworkSpec::Override o;
  o.link = {LinkKind::kNeighbour, 2, 1};
  o.impairment.outages = {{0.5, 1.0}};
  spec.network.overrides.push_back(o);
  const RunStats hold = simulate(spec);
  EXPECT_EQ(hold.edge_terms_dropped, 0u);  // hold-last keeps using arm 2's last position
  spec.network.stale = {StalePolicy::Kind::kDropAfterTimeout, 0.05};
  const RunStats drop = simulate(spec);
  // Arm 1 uses arm 2's data no older than 50 ms: for the 0.45 s after that, its term is out.
  EXPECT_NEAR(static_cast<double>(drop.edge_terms_dropped), 450.0, 2.0);
}

}  // namespace
}  // namespace armada::core

namespace armada::core {
namespace {

TEST(SampleSummary, ExactWhileSmallBoundedAndUnbiasedWhenLarge) {
  SampleSummary small(100);
  for (int i = 1; i <= 99; ++i) small.add(i);
  EXPECT_DOUBLE_EQ(small.percentile(0.5), 50.0);
  EXPECT_DOUBLE_EQ(small.max(), 99.0);
  EXPECT_DOUBLE_EQ(small.mean(), 50.0);

  SampleSummary large(1000);
  for (int i = 0; i < 200000; ++i) large.add(i % 1000);  // uniform on 0..999
  EXPECT_EQ(large.count(), 200000u);
  EXPECT_DOUBLE_EQ(large.max(), 999.0);
  EXPECT_DOUBLE_EQ(large.mean(), 499.5);
  // A uniform sample of 1000: the median's standard error is ≈ 0.5·1000/√1000 ≈ 16; 80 is 5σ.
  EXPECT_NEAR(large.percentile(0.5), 500.0, 80.0);
}

}  // namespace
}  // namespace armada::core

namespace armada::core {
namespace {

// A delay far beyond the run saturates to "never" instead of overflowing into "no delay", and a
// message still due when the run ends is counted in flight, not delivered.
TEST(LinkChannel, HugeDelaysSaturateAndWhatIsDueAfterTheRunIsNotDelivered) {
  LinkImpairment slow;
  slow.delay_s = 1e16;  // 1e19 steps at 1 ms: more than an int64 holds
  LinkChannel channel({LinkKind::kNeighbour, 1, 2}, slow, 7, 1e-3);
  const Fate fate = channel.decide(5);
  EXPECT_FALSE(fate.dropped);
  EXPECT_EQ(fate.delay_steps, kNeverSteps);
  EXPECT_GT(arrival_key(LinkClock::kSteps, fate, 5, 0), 5);  // later, not wrapped into the past
  EXPECT_GT(arrival_key(LinkClock::kWallClock, fate, 5, 1'000), 1'000);

  SystemSpec spec = test::paper_case(0, 1e-3, 0.1);
  spec.network.neighbour.delay_s = 0.05;  // 50 steps of a 100-step run
  AgentCore agent(spec.arms[0], spec.network, spec.control_period_s, {2});
  for (std::int64_t k = 0; k <= 100; ++k) {
    agent.receive_state(k, spec.arms[0].initial);
    agent.receive_neighbour(2, k, Vec2(1, 1));
    (void)agent.command(k, std::vector<IncidentEdge>{{2, 0.4}});
  }
  const LinkStats neighbour = agent.link_stats()[1];
  EXPECT_EQ(neighbour.sent, 101u);
  EXPECT_EQ(neighbour.in_flight_at_end, 50u);  // sent at steps 51..100, due at 101..150
  EXPECT_EQ(neighbour.delivered, 51u);
  EXPECT_EQ(neighbour.sent, neighbour.delivered + neighbour.dropped + neighbour.in_flight_at_end);
}

}  // namespace
}  // namespace armada::core
