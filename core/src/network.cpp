#include "armada/core/network.hpp"

#include <algorithm>
#include <cmath>

namespace armada::core {

namespace {

// SplitMix64's finaliser: a bijective mix, so distinct (seed, link, step, stream) inputs give
// independent-looking outputs with no state to keep in step between processes.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Hash draws per (step, purpose); a purpose per decision keeps them independent.
constexpr std::uint64_t kStreamLoss = 1;
constexpr std::uint64_t kStreamJitter = 2;
constexpr std::uint64_t kStreamChain = 3;

}  // namespace

bool LinkImpairment::ideal() const {
  return delay_s == 0.0 && (jitter == JitterKind::kNone || jitter_s == 0.0) && loss == 0.0 && !bursty &&
         outages.empty();
}

std::string LinkId::name() const {
  switch (kind) {
    case LinkKind::kNeighbour: return "agent " + std::to_string(from) + " -> agent " + std::to_string(to);
    case LinkKind::kPlantToAgent: return "plant -> agent " + std::to_string(to);
    case LinkKind::kAgentToPlant: return "agent " + std::to_string(from) + " -> plant";
  }
  return "unknown link";
}

std::uint64_t LinkId::key() const {
  return (static_cast<std::uint64_t>(kind) << 56) ^ (static_cast<std::uint64_t>(from) << 28) ^ to;
}

LinkChannel::LinkChannel(LinkId link, const LinkImpairment& impairment, std::uint64_t seed, double period_s)
    : impairment_(impairment), seed_(seed), period_s_(period_s) {
  stats_.link = link;
}

double LinkChannel::uniform(std::int64_t step, std::uint64_t stream) const {
  const std::uint64_t h =
      mix(mix(mix(seed_) ^ stats_.link.key()) ^ (static_cast<std::uint64_t>(step) * 4 + stream));
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

Fate LinkChannel::decide(std::int64_t step) {
  ++stats_.sent;
  Fate fate;
  if (impairment_.bursty) {
    // Advance the chain through every step up to this one, each transition its own draw.
    for (std::int64_t s = chain_step_ + 1; s <= step; ++s) {
      const double u = uniform(s, kStreamChain);
      bad_ = bad_ ? !(u < impairment_.p_bad_to_good) : (u < impairment_.p_good_to_bad);
    }
    chain_step_ = std::max(chain_step_, step);
  }
  const double t_sent = static_cast<double>(step) * period_s_;
  for (const Outage& o : impairment_.outages) {
    if (t_sent >= o.t_start_s && t_sent < o.t_end_s) fate.dropped = true;
  }
  const double loss = impairment_.bursty && bad_ ? impairment_.loss_bad : impairment_.loss;
  if (!fate.dropped && loss > 0.0 && uniform(step, kStreamLoss) < loss) fate.dropped = true;
  if (fate.dropped) {
    ++stats_.dropped;
    return fate;
  }
  double delay = impairment_.delay_s;
  if (impairment_.jitter_s > 0.0) {
    const double u = uniform(step, kStreamJitter);
    if (impairment_.jitter == JitterKind::kUniform) delay += u * impairment_.jitter_s;
    if (impairment_.jitter == JitterKind::kExponential) delay += -impairment_.jitter_s * std::log1p(-u);
  }
  fate.delay_s = delay;
  // Delivered at the first step whose time is at or after arrival; the 1e-9 keeps an exact
  // multiple of the period (0.002 s at 1 ms) from rounding up to the next step.
  const double steps = std::ceil(delay / period_s_ - 1e-9);
  fate.delay_steps = steps < static_cast<double>(kNeverSteps) ? static_cast<std::int64_t>(steps) : kNeverSteps;
  ++stats_.delivered;
  stats_.delays_s.add(delay);
  return fate;
}

std::int64_t arrival_key(LinkClock clock, const Fate& fate, std::int64_t step, std::int64_t now_ns) {
  if (clock == LinkClock::kSteps) return step + fate.delay_steps;
  constexpr double kNeverNs = 1e18;  // 31 years: saturated, where ns since boot would overflow
  return now_ns + static_cast<std::int64_t>(std::llround(std::min(fate.delay_s * 1e9, kNeverNs)));
}

void LinkChannel::record_use(std::int64_t age_steps) {
  stats_.max_age_steps = std::max(stats_.max_age_steps, age_steps);
}

const LinkImpairment& NetworkSpec::impairment_of(const LinkId& link) const {
  for (const Override& o : overrides) {
    if (o.link.kind == link.kind && o.link.from == link.from && o.link.to == link.to) return o.impairment;
  }
  switch (link.kind) {
    case LinkKind::kNeighbour: return neighbour;
    case LinkKind::kPlantToAgent: return plant_to_agent;
    case LinkKind::kAgentToPlant: return agent_to_plant;
  }
  return neighbour;
}

bool NetworkSpec::ideal() const {
  return neighbour.ideal() && plant_to_agent.ideal() && agent_to_plant.ideal() &&
         std::all_of(overrides.begin(), overrides.end(), [](const Override& o) { return o.impairment.ideal(); });
}

LinkHealth link_health(std::int64_t steps_behind, std::int64_t lost_after_steps) {
  if (steps_behind < 0 || steps_behind > std::max(lost_after_steps, kLinkOkSteps + 1)) return LinkHealth::kLost;
  return steps_behind > kLinkOkSteps ? LinkHealth::kLate : LinkHealth::kOk;
}

const char* link_health_name(LinkHealth health) {
  switch (health) {
    case LinkHealth::kOk: return "ok";
    case LinkHealth::kLate: return "late";
    case LinkHealth::kLost: return "lost";
  }
  return "lost";
}

std::int64_t watch_every_steps(double control_period_s) {
  return std::max<std::int64_t>(1, std::llround(kWatchPeriodS / control_period_s));
}

}  // namespace armada::core
