#include "armada/runtime/agent/agent_step.hpp"

namespace armada::runtime {

AgentStep::AgentStep(const core::ArmSpec& arm, const core::NetworkSpec& network, double period_s,
                     const std::vector<std::uint32_t>& neighbours, std::optional<core::ActuatorFault> fault,
                     const AgentStepConfig& config)
    : id_(arm.id),
      config_(config),
      fault_(fault),
      core_(arm, network, period_s, neighbours,
            config.mode == Mode::kRealtime ? core::LinkClock::kWallClock : core::LinkClock::kSteps) {
  if (fault_) core_.set_actuator_fault(*fault_);
  for (std::uint32_t n : neighbours) neighbour_step_[n] = -1;
}

StepOrder AgentStep::take_state(const armada_wire_JointState& s, std::int64_t now_ns) {
  const auto step = static_cast<std::int64_t>(s.step);
  const StepOrder order = step_order(step, last_received_step_);
  if (order != StepOrder::kNew) return order;
  last_received_step_ = step;
  core_.receive_state(step, from_wire(s), now_ns);
  if (realtime()) {
    in_flight_[s.step] = s;  // answered once its emulated delay has passed
  } else {
    answer(s, now_ns);
  }
  return order;
}

StepOrder AgentStep::take_neighbour(std::uint32_t neighbour, const armada_wire_EePosition& p, std::int64_t now_ns) {
  std::int64_t& newest = neighbour_step_.at(neighbour);
  const auto step = static_cast<std::int64_t>(p.step);
  const StepOrder order = step_order(step, newest);
  if (order != StepOrder::kNew) return order;
  newest = step;
  core_.receive_neighbour(neighbour, step, position_from_wire(p), now_ns);
  return order;
}

void AgentStep::answer(const armada_wire_JointState& s, std::int64_t now_ns) {
  state_ = s;
  state_received_ns_ = now_ns;
  pending_ = true;
  ee_published_ = false;
}

void AgentStep::answer_delivered_state(std::int64_t now_ns) {
  if (!realtime() || in_flight_.empty()) return;
  const std::int64_t delivered = core_.delivered_state_step(now_ns);
  if (delivered < 0 || (state_ && delivered <= static_cast<std::int64_t>(state_->step))) return;
  const auto it = in_flight_.find(static_cast<std::uint64_t>(delivered));
  if (it == in_flight_.end()) return;
  answer(it->second, now_ns);
  in_flight_.erase(in_flight_.begin(), std::next(it));  // older ones can no longer be answered
}

bool AgentStep::neighbours_ready(std::int64_t now_ns) const {
  if (realtime() && now_ns - state_received_ns_ >= config_.neighbour_wait.count()) return true;
  for (const core::IncidentEdge& e : edges_) {
    const auto it = neighbour_step_.find(e.neighbour);
    if (it == neighbour_step_.end() || it->second < static_cast<std::int64_t>(state_->step)) return false;
  }
  return true;
}

void AgentStep::fill_watch(std::int64_t k, std::uint32_t revision, std::int64_t stamp_ns, AgentOutbox& out) const {
  armada_wire_ArmWatch w{};
  w.arm_id = id_;
  w.step = static_cast<std::uint64_t>(k);
  w.t_s = state_->t_s;
  w.q_rad[0] = state_->q_rad[0];
  w.q_rad[1] = state_->q_rad[1];
  w.p_world_m[0] = position_sent_.x();
  w.p_world_m[1] = position_sent_.y();
  w.formation_revision = revision;
  w.stamp_ns = stamp_ns;
  out.watch_neighbours.clear();
  // The ages of the data the command just computed used (after any emulated link delay).
  for (const auto& [neighbour, age] : core_.neighbour_ages()) out.watch_neighbours.push_back({neighbour, age});
  w.neighbours._buffer = out.watch_neighbours.data();
  w.neighbours._length = w.neighbours._maximum = static_cast<std::uint32_t>(out.watch_neighbours.size());
  w.neighbours._release = false;
  out.watch = w;
}

std::optional<std::int64_t> AgentStep::next_deadline_ns() const {
  if (!realtime()) return std::nullopt;  // lockstep's link delays count in steps, not time
  std::optional<std::int64_t> next = core_.next_state_arrival();
  if (pending_ && !plant_lost_ && config_.neighbour_wait.count() > 0) {
    const std::int64_t wait_end = state_received_ns_ + config_.neighbour_wait.count();
    next = next ? std::min(*next, wait_end) : wait_end;
  }
  return next;
}

void AgentStep::step(const FormationBook& book, std::int64_t now_ns, std::int64_t stamp_ns, AgentOutbox& out) {
  answer_delivered_state(now_ns);
  if (!pending_ || plant_lost_) return;
  answered_any_ = true;
  last_progress_ns_ = now_ns;
  const auto k = static_cast<std::int64_t>(state_->step);
  if (!ee_published_) {
    position_sent_ = core_.position(k, now_ns);
    out.ee = to_wire(id_, k, position_sent_, stamp_ns);
    ee_published_ = true;
  }
  const WireRevision* revision = book.at(state_->t_s);
  if (revision == nullptr) return;
  incident_edges(*revision, id_, edges_);  // a reused vector: no allocation once it has its size
  if (!neighbours_ready(now_ns)) return;
  const core::Vec2 tau = core_.command(k, edges_, now_ns);
  out.command = to_wire(id_, k, tau, revision->revision, state_->stamp_ns, stamp_ns);
  if (k % config_.watch_every == 0) fill_watch(k, revision->revision, stamp_ns, out);
  if (fault_ && !degraded_logged_ && state_->t_s >= fault_->t_s + fault_->detection_delay_s) {
    degraded_logged_ = true;
    out.degraded_now = true;
  }
  pending_ = false;
  last_step_ = state_->step;
  revision_ = revision->revision;
  ++steps_;
}

}  // namespace armada::runtime
