#include "armada/core/plant_core.hpp"

#include <cmath>

namespace armada::core {

CommandInbox::CommandInbox(const std::vector<ArmSpec>& arms, const NetworkSpec& network, double period_s,
                           LinkClock clock)
    : clock_(clock) {
  for (const ArmSpec& arm : arms) {
    const LinkId link{LinkKind::kAgentToPlant, arm.id, 0};
    links_.push_back(Link{LinkChannel(link, network.impairment_of(link), network.seed, period_s), {}});
  }
}

void CommandInbox::receive(std::size_t arm, std::int64_t step, const Vec2& tau, std::int64_t now_ns) {
  Link& link = links_[arm];
  const Fate fate = link.channel.decide(step);
  if (!fate.dropped) link.inbox.push(step, arrival_key(clock_, fate, step, now_ns), tau);
}

std::int64_t CommandInbox::delivered_step(std::size_t arm, std::int64_t now_ns) {
  const auto* newest = links_[arm].inbox.at(now_ns);
  return newest ? newest->sent_step : -1;
}

std::optional<std::int64_t> CommandInbox::next_arrival() const {
  std::optional<std::int64_t> first;
  for (const Link& l : links_) {
    const auto a = l.inbox.next_arrival();
    if (a && (!first || *a < *first)) first = a;
  }
  return first;
}

Vec2 CommandInbox::current(std::size_t arm, std::int64_t step, std::int64_t now_ns, std::int64_t* sent_step) {
  Link& link = links_[arm];
  const auto* newest = link.inbox.at(clock_ == LinkClock::kSteps ? step : now_ns);
  if (sent_step != nullptr) *sent_step = newest ? newest->sent_step : -1;
  if (newest == nullptr) return Vec2::Zero();
  link.channel.record_use(step - newest->sent_step);
  return newest->payload;
}

std::vector<LinkStats> CommandInbox::link_stats() const {
  std::vector<LinkStats> out;
  for (const Link& l : links_) out.push_back(stats_at_end(l.channel.stats(), l.inbox));
  return out;
}

PlantCore::PlantCore(const SystemSpec& spec, LinkClock clock, LatePolicy late_policy)
    : spec_(spec),
      clock_(clock),
      late_policy_(late_policy),
      inbox_(spec.arms, spec.network, spec.control_period_s, clock),
      watchdog_(spec.arms, spec.faults.watchdog, spec.control_period_s),
      tau_applied_(spec.arms.size(), Vec2::Zero()),
      last_command_step_(spec.arms.size(), -1),
      arrived_(spec.arms.size(), false),
      fresh_(spec.arms.size(), false),
      invalid_now_(spec.arms.size(), false),
      joint1_failure_reported_(spec.arms.size(), false) {
  for (const ArmSpec& arm : spec.arms) states_.push_back(arm.initial);
}

void PlantCore::begin_step(std::int64_t k) {
  step_ = k;
  std::fill(arrived_.begin(), arrived_.end(), false);
  std::fill(fresh_.begin(), fresh_.end(), false);
  std::fill(invalid_now_.begin(), invalid_now_.end(), false);
  arrived_count_ = fresh_count_ = 0;
}

void PlantCore::mark_fresh(std::size_t arm) {
  if (!fresh_[arm]) {
    fresh_[arm] = true;
    ++fresh_count_;
  }
}

CommandOutcome PlantCore::receive_command(std::size_t arm, std::int64_t step, const Vec2& tau, std::int64_t now_ns) {
  if (!std::isfinite(tau[0]) || !std::isfinite(tau[1])) {
    watchdog_.count_invalid(arm);
    // Real time: this tick's answer was unusable, so the arm gets the safe torque now rather
    // than an old command. Lockstep waits on for a valid one.
    if (step == step_) invalid_now_[arm] = true;
    return CommandOutcome::kNonFinite;
  }
  if (step > step_) return CommandOutcome::kStepAhead;
  if (step < last_command_step_[arm]) return CommandOutcome::kStepBackwards;
  if (step == last_command_step_[arm]) return CommandOutcome::kRepeat;
  last_command_step_[arm] = step;
  inbox_.receive(arm, step, tau, now_ns);
  if (step < step_) {
    ++late_;
    return CommandOutcome::kLate;
  }
  arrived_[arm] = true;
  ++arrived_count_;
  if (clock_ == LinkClock::kSteps) {
    mark_fresh(arm);  // the emulated link's verdict is taken at apply(), by step
  } else if (inbox_.delivered_step(arm, now_ns) == step_) {
    mark_fresh(arm);
  }
  return CommandOutcome::kAccepted;
}

void PlantCore::refresh(std::int64_t now_ns) {
  if (clock_ != LinkClock::kWallClock) return;
  // Every link is brought up to now, not only those waited for: a message of another step whose
  // emulated delay has run out would otherwise stay the earliest next_arrival(), in the past, and
  // the tick thread would wake for it at once, again and again, until the deadline (a spin at
  // SCHED_FIFO). What apply() reads is the same: the newest delivered by then, either way.
  for (std::size_t i = 0; i < fresh_.size(); ++i) {
    const std::int64_t delivered = inbox_.delivered_step(i, now_ns);
    if (!fresh_[i] && arrived_[i] && delivered == step_) mark_fresh(i);
  }
}

void PlantCore::apply(std::int64_t now_ns, std::vector<PlantEvent>* events) {
  const double t = time_s();
  const bool realtime = clock_ == LinkClock::kWallClock;
  for (std::size_t i = 0; i < states_.size(); ++i) {
    // The link's newest delivered command (with ideal links: this step's); then, in real time,
    // the late policy for an arm whose command is not in; then the watchdog.
    std::int64_t command_step = -1;
    Vec2 command = inbox_.current(i, step_, now_ns, &command_step);
    if (realtime && !fresh_[i]) {
      ++held_;
      if (invalid_now_[i]) {
        command = watchdog_.safe_torque(i, states_[i]);  // a malformed sample never beats a valid one
      } else if (late_policy_ == LatePolicy::kZero) {
        // The arm coasts this tick: a held damping torque answers an old velocity and, at
        // K_D T / I ≈ 1.5, can pump energy.
        command = Vec2::Zero();
      }
    }
    CommandWatchdog::Change change = CommandWatchdog::Change::kNone;
    command = watchdog_.filter(i, step_, command_step, command, states_[i], &change);
    if (events != nullptr && change == CommandWatchdog::Change::kEngaged) {
      events->push_back({PlantEvent::Kind::kWatchdogEngaged, i, command_step});
    } else if (events != nullptr && change == CommandWatchdog::Change::kReleased) {
      events->push_back({PlantEvent::Kind::kWatchdogReleased, i, command_step});
    }
    tau_applied_[i] = physical_torque(spec_.arms[i], spec_.faults, t, command);
    if (!joint1_failure_reported_[i] && spec_.faults.joint1_failed(spec_.arms[i].id, t)) {
      joint1_failure_reported_[i] = true;
      if (events != nullptr) events->push_back({PlantEvent::Kind::kJoint1Failed, i, command_step});
    }
  }
}

void PlantCore::advance() {
  for (std::size_t i = 0; i < states_.size(); ++i) {
    states_[i] = integrate(spec_.arms[i].model, states_[i], tau_applied_[i], spec_.control_period_s, spec_.substeps,
                           spec_.integrator);
  }
  ++step_;
}

Eigen::VectorXd PlantCore::p_world() const {
  Eigen::VectorXd p;
  p_world(p);
  return p;
}

void PlantCore::p_world(Eigen::VectorXd& out) const {
  out.resize(2 * spec_.arm_count());  // a no-op when the size is already right
  for (std::size_t i = 0; i < states_.size(); ++i) {
    out.segment<2>(2 * static_cast<Eigen::Index>(i)) = ee_position(spec_.arms[i].model, states_[i].q);
  }
}

}  // namespace armada::core
