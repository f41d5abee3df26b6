#include "armada/core/faults.hpp"

#include <cmath>

#include "armada/core/arm_spec.hpp"

namespace armada::core {

const ActuatorFault* FaultSpec::actuator_fault(std::uint32_t arm_id) const {
  for (const ActuatorFault& f : actuators) {
    if (f.arm_id == arm_id) return &f;
  }
  return nullptr;
}

bool FaultSpec::joint1_failed(std::uint32_t arm_id, double t_s) const {
  const ActuatorFault* f = actuator_fault(arm_id);
  return f != nullptr && t_s >= f->t_s;
}

bool FaultSpec::agent_degraded(std::uint32_t arm_id, double t_s) const {
  const ActuatorFault* f = actuator_fault(arm_id);
  return f != nullptr && t_s >= f->t_s + f->detection_delay_s;
}

Vec2 physical_torque(const ArmSpec& arm, const FaultSpec& faults, double t_s, const Vec2& tau_commanded) {
  Vec2 tau = applied_torque(arm.actuation, tau_commanded);
  if (faults.joint1_failed(arm.id, t_s)) tau[0] = 0.0;
  return tau;
}

CommandWatchdog::CommandWatchdog(const std::vector<ArmSpec>& arms, const WatchdogSpec& spec, double period_s)
    : spec_(spec),
      // A command exactly timeout_s old is still used: the limit is inclusive, in whole periods.
      timeout_steps_(static_cast<std::int64_t>(std::floor(spec.timeout_s / period_s + 1e-9))),
      engaged_(arms.size(), false) {
  for (const ArmSpec& arm : arms) {
    kd_.push_back(arm.gains.kd);
    stats_.push_back(WatchdogStats{.arm_id = arm.id});
  }
}

Vec2 CommandWatchdog::safe_torque(std::size_t arm, const ArmState& state) const {
  if (spec_.safe == SafeTorque::kZero) return Vec2::Zero();
  return -kd_[arm] * state.q_dot;
}

Vec2 CommandWatchdog::filter(std::size_t arm, std::int64_t step, std::int64_t command_step, const Vec2& tau_command,
                             const ArmState& state, Change* change) {
  const std::int64_t age = step - command_step;  // command_step −1: none yet, age step + 1
  const bool stale = age > timeout_steps_;
  Change c = Change::kNone;
  if (stale && !engaged_[arm]) {
    engaged_[arm] = true;
    ++stats_[arm].engagements;
    c = Change::kEngaged;
  } else if (!stale && engaged_[arm]) {
    engaged_[arm] = false;
    c = Change::kReleased;
  }
  if (change != nullptr) *change = c;
  if (!stale) return tau_command;
  ++stats_[arm].safe_steps;
  return safe_torque(arm, state);
}

}  // namespace armada::core
