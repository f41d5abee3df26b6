#include "armada/core/agent_core.hpp"

#include <algorithm>
#include <set>

namespace armada::core {

AgentCore::AgentCore(const ArmSpec& arm, const NetworkSpec& network, double period_s,
                     const std::vector<std::uint32_t>& neighbours, LinkClock clock)
    : id_(arm.id),
      clock_(clock),
      controller_(arm.model, arm.actuation, arm.gains, arm.joint1_encoder, arm.initial.q),
      gains_(arm.gains),
      stale_(network.stale),
      period_s_(period_s),
      initial_(arm.initial),
      state_channel_(LinkId{LinkKind::kPlantToAgent, 0, arm.id},
                     network.impairment_of(LinkId{LinkKind::kPlantToAgent, 0, arm.id}), network.seed, period_s) {
  for (std::uint32_t n : neighbours) {
    const LinkId link{LinkKind::kNeighbour, n, arm.id};
    neighbours_.emplace(n, NeighbourLink{LinkChannel(link, network.impairment_of(link), network.seed, period_s), {}});
  }
}

void AgentCore::set_actuator_fault(const ActuatorFault& fault) {
  // The arm keeps its joint-1 encoder, so the PA law uses the measured q1 (no Lemma 2.1 rebuild).
  degraded_.emplace(controller_.arm(), Actuation::kPassiveActive, gains_, true, initial_.q);
  degraded_from_s_ = fault.t_s + fault.detection_delay_s;
}

void AgentCore::receive_state(std::int64_t step, const ArmState& state, std::int64_t now_ns) {
  const Fate fate = state_channel_.decide(step);
  if (!fate.dropped) state_inbox_.push(step, arrival_key(clock_, fate, step, now_ns), state);
}

void AgentCore::receive_neighbour(std::uint32_t neighbour, std::int64_t step, const Vec2& p_world,
                                  std::int64_t now_ns) {
  const auto it = neighbours_.find(neighbour);
  if (it == neighbours_.end()) return;
  const Fate fate = it->second.channel.decide(step);
  if (!fate.dropped) it->second.inbox.push(step, arrival_key(clock_, fate, step, now_ns), p_world);
}

Vec2 AgentCore::position(std::int64_t step, std::int64_t now_ns) {
  const auto* newest = state_inbox_.at(key(step, now_ns));
  return controller_.ee_position(newest ? newest->payload.q : initial_.q);
}

std::int64_t AgentCore::delivered_state_step(std::int64_t now_ns) {
  const auto* newest = state_inbox_.at(now_ns);
  return newest ? newest->sent_step : -1;
}

Vec2 AgentCore::command(std::int64_t step, std::span<const IncidentEdge> edges, std::int64_t now_ns) {
  const auto* newest_state = state_inbox_.at(key(step, now_ns));
  if (newest_state) state_channel_.record_use(step - newest_state->sent_step);
  const ArmState& state = newest_state ? newest_state->payload : initial_;
  terms_.clear();
  ages_.clear();
  for (const IncidentEdge& e : edges) {
    const auto it = neighbours_.find(e.neighbour);
    const auto* newest = it == neighbours_.end() ? nullptr : it->second.inbox.at(key(step, now_ns));
    if (newest == nullptr) {
      ++terms_dropped_;
      ages_.emplace_back(e.neighbour, -1);
      continue;
    }
    const std::int64_t age = step - newest->sent_step;
    ages_.emplace_back(e.neighbour, age);
    if (stale_.kind == StalePolicy::Kind::kDropAfterTimeout && static_cast<double>(age) * period_s_ > stale_.timeout_s) {
      ++terms_dropped_;
      continue;
    }
    it->second.channel.record_use(age);
    terms_.push_back({newest->payload, e.distance_m});
  }
  // t_k = k T as SystemSpec::time_of_step computes it, so the switch lands on the same step everywhere.
  const bool degraded = degraded_ && static_cast<double>(step) * period_s_ >= degraded_from_s_;
  return (degraded ? *degraded_ : controller_).torque(state.q, state.q_dot, terms_);
}

std::vector<LinkStats> AgentCore::link_stats() const {
  std::vector<LinkStats> out{stats_at_end(state_channel_.stats(), state_inbox_)};
  for (const auto& [id, link] : neighbours_) out.push_back(stats_at_end(link.channel.stats(), link.inbox));
  return out;
}

std::vector<std::uint32_t> all_neighbours(const SystemSpec& spec, std::uint32_t id) {
  const int self = spec.index_of_id(id);
  std::set<std::uint32_t> out;
  for (const FormationRevision& r : spec.formations) {
    for (const Edge& e : r.edges) {
      if (e.tail == self) out.insert(spec.arms[static_cast<std::size_t>(e.head)].id);
      if (e.head == self) out.insert(spec.arms[static_cast<std::size_t>(e.tail)].id);
    }
  }
  return {out.begin(), out.end()};
}

}  // namespace armada::core
