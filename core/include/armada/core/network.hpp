// Network impairments for robustness studies, emulated at the receiving end of each directed
// link: fixed delay, jitter, i.i.d. loss, bursty (Gilbert–Elliott) loss, scheduled outages.
// Every decision is a function of (seed, link, step) — a counter-based hash, not a stream — so a
// lockstep run replays exactly whatever the process scheduling, and the in-process simulator
// makes the same decisions as the distributed run.
#pragma once

#include <algorithm>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "armada/core/sample_summary.hpp"

namespace armada::core {

enum class JitterKind { kNone, kUniform, kExponential };

struct Outage {
  double t_start_s = 0.0;  // the link is down for messages sent in [t_start, t_end)
  double t_end_s = 0.0;
};

struct LinkImpairment {
  double delay_s = 0.0;   // fixed one-way delay
  double jitter_s = 0.0;  // uniform: extra delay in [0, jitter]; exponential: mean jitter
  JitterKind jitter = JitterKind::kNone;
  double loss = 0.0;  // i.i.d. drop probability (in the good state when bursty)
  // Gilbert–Elliott: a two-state chain advanced once per step; in the bad state messages drop
  // with probability loss_bad. Mean burst length is 1 / p_bad_to_good steps.
  bool bursty = false;
  double p_good_to_bad = 0.0;
  double p_bad_to_good = 1.0;
  double loss_bad = 1.0;
  std::vector<Outage> outages;

  [[nodiscard]] bool ideal() const;
};

enum class LinkKind : std::uint8_t { kNeighbour, kPlantToAgent, kAgentToPlant };

// A directed link. Neighbour links join two arm ids; plant links name the arm at the agent end.
struct LinkId {
  LinkKind kind = LinkKind::kNeighbour;
  std::uint32_t from = 0;  // sender's arm id (0 for the plant)
  std::uint32_t to = 0;    // receiver's arm id (0 for the plant)

  [[nodiscard]] std::string name() const;  // "agent 1 -> agent 2", "plant -> agent 3", …
  [[nodiscard]] std::uint64_t key() const;
};

// A delay this many steps or longer is "never" (it saturates here rather than overflow).
inline constexpr std::int64_t kNeverSteps = std::int64_t{1} << 50;

struct Fate {
  bool dropped = false;
  std::int64_t delay_steps = 0;  // delivered at step sent + delay_steps (≤ kNeverSteps)
  double delay_s = 0.0;          // the delay drawn, before rounding up to steps
};

struct LinkStats {
  LinkId link;
  std::uint64_t sent = 0;
  std::uint64_t delivered = 0;         // arrived within the run
  std::uint64_t dropped = 0;
  std::uint64_t in_flight_at_end = 0;  // not lost, but due after the run ended: not delivered
  SampleSummary delays_s;          // applied to each delivered message
  std::int64_t max_age_steps = 0;  // oldest data the receiver used (steps since it was sent)
};

// Decides each message's fate on one link. Calls must come in increasing step order (the
// Gilbert–Elliott state is advanced through any steps skipped in between, so the decision for a
// step does not depend on which earlier messages arrived).
class LinkChannel {
 public:
  LinkChannel(LinkId link, const LinkImpairment& impairment, std::uint64_t seed, double period_s);

  Fate decide(std::int64_t step);
  void record_use(std::int64_t age_steps);
  [[nodiscard]] const LinkStats& stats() const { return stats_; }
  [[nodiscard]] const LinkImpairment& impairment() const { return impairment_; }

 private:
  [[nodiscard]] double uniform(std::int64_t step, std::uint64_t stream) const;  // in [0, 1)

  LinkImpairment impairment_;
  std::uint64_t seed_;
  double period_s_;
  LinkStats stats_;
  bool bad_ = false;
  std::int64_t chain_step_ = -1;  // last step the Gilbert–Elliott chain was advanced to
};

// What arrival times count in: lockstep delivers by step (a delay is a whole number of steps),
// real time by the wall clock (a delay is added to the moment the message really arrived).
enum class LinkClock { kSteps, kWallClock };

// When a message with this fate, sent at `step` and received at `now_ns`, becomes visible.
[[nodiscard]] std::int64_t arrival_key(LinkClock clock, const Fate& fate, std::int64_t step, std::int64_t now_ns);

// Messages in flight on one link: at key k (a step, or a wall-clock time in ns) the receiver
// sees the newest message (by send step) whose arrival key is ≤ k.
template <typename Payload>
class Inbox {
 public:
  struct Item {
    std::int64_t sent_step = -1;
    Payload payload{};
  };

  void push(std::int64_t sent_step, std::int64_t arrival_step, const Payload& payload) {
    in_flight_.push_back({arrival_step, Item{sent_step, payload}});
  }

  // Newest delivered by step k (and keeps it for later steps).
  const Item* at(std::int64_t k) {
    for (std::size_t i = 0; i < in_flight_.size();) {
      if (in_flight_[i].first <= k) {
        if (!newest_ || in_flight_[i].second.sent_step > newest_->sent_step) newest_ = in_flight_[i].second;
        in_flight_[i] = in_flight_.back();
        in_flight_.pop_back();
      } else {
        ++i;
      }
    }
    return newest_ ? &*newest_ : nullptr;
  }

  [[nodiscard]] std::size_t in_flight() const { return in_flight_.size(); }

  // The earliest arrival key still in flight, to wake up for it.
  [[nodiscard]] std::optional<std::int64_t> next_arrival() const {
    std::optional<std::int64_t> first;
    for (const auto& [arrival, item] : in_flight_) {
      if (!first || arrival < *first) first = arrival;
    }
    return first;
  }

 private:
  std::vector<std::pair<std::int64_t, Item>> in_flight_;
  std::optional<Item> newest_;
};

// A link's stats at the end of a run: what is still in its inbox was due after the run (sent and
// not lost, but never delivered within it).
template <typename Payload>
[[nodiscard]] LinkStats stats_at_end(LinkStats stats, const Inbox<Payload>& inbox) {
  stats.in_flight_at_end = inbox.in_flight();
  stats.delivered -= std::min<std::uint64_t>(stats.delivered, stats.in_flight_at_end);
  return stats;
}

// How current the neighbour data an agent's command used was, for observers (the live view, the
// records' link events): ok at most kLinkOkSteps behind its own step (lockstep is 0, real time
// waits at most a tick); late beyond that but within `lost_after_steps` (the plant's command
// watchdog, in steps); lost beyond, or no data yet (steps_behind < 0).
enum class LinkHealth { kOk, kLate, kLost };
inline constexpr std::int64_t kLinkOkSteps = 2;
[[nodiscard]] LinkHealth link_health(std::int64_t steps_behind, std::int64_t lost_after_steps);
[[nodiscard]] const char* link_health_name(LinkHealth health);  // "ok", "late", "lost"

// Observers sample the formation every kWatchPeriodS of simulated time (50 Hz, as fast as a
// person follows), at the same steps in every agent and in armada sim.
inline constexpr double kWatchPeriodS = 0.02;
[[nodiscard]] std::int64_t watch_every_steps(double control_period_s);

// What an agent does with neighbour data that is old or missing.
struct StalePolicy {
  enum class Kind {
    kHoldLast,          // use the newest position received, however old
    kDropAfterTimeout,  // leave the edge's term out while the newest is older than timeout_s
  };
  Kind kind = Kind::kHoldLast;
  double timeout_s = 0.0;
};

struct NetworkSpec {
  std::uint64_t seed = 1;
  LinkImpairment neighbour;        // defaults by link kind
  LinkImpairment plant_to_agent;
  LinkImpairment agent_to_plant;
  struct Override {
    LinkId link;
    LinkImpairment impairment;
  };
  std::vector<Override> overrides;
  StalePolicy stale;

  [[nodiscard]] const LinkImpairment& impairment_of(const LinkId& link) const;
  [[nodiscard]] bool ideal() const;
};

}  // namespace armada::core
