// Faults a run can be put through, and the plant's answer to missing or bad commands.
//   Actuator faults: from t_s on, joint 1 of a fully actuated arm delivers no torque; from
//     t_s + detection_delay_s its agent runs the passive-active law (Theorem 3.1, PA case)
//     with its still-working joint-1 encoder. Whether that converges depends on the arm's
//     motion at t_s: with joint 1 free the arm conserves its generalized momentum
//     p1 = M11 q̇1 + M12 q̇2, so an arm at rest stays on a Lemma 2.1 curve and an arm in motion
//     keeps turning at q̇1 = p1 / M11 after its elbow stops (docs/operations.md).
//   The command watchdog: a command older than timeout_s (or none yet) is replaced by a safe
//     torque, damping only (−K_D q̇, the law with no formation term: it removes energy) or zero;
//     the arm takes fresh commands again as soon as they return.
//   Process faults (an agent or the coordinator killed, and restarted) are carried out by
//     `armada run`; the in-process simulator has no processes to kill. In lockstep with ideal
//     agent-side links a restarted agent answers the same step with the same numbers, so they
//     change nothing there; with delayed or lossy links it starts with empty link buffers
//     (what was in flight, and held neighbour positions, died with its predecessor).
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "armada/core/integrator.hpp"

namespace armada::core {

struct ArmSpec;

enum class SafeTorque { kDamping, kZero };

struct WatchdogSpec {
  double timeout_s = 0.05;  // 50 control periods at 1 kHz: far beyond any delay the loop survives
  SafeTorque safe = SafeTorque::kDamping;
};

struct ActuatorFault {
  std::uint32_t arm_id = 0;
  double t_s = 0.0;                // joint 1 delivers no torque from the first step at or after t_s
  double detection_delay_s = 0.0;  // the agent switches to the PA law this much later
};

enum class ProcessFaultKind { kKillAgent, kKillCoordinator };

struct ProcessFault {
  ProcessFaultKind kind = ProcessFaultKind::kKillAgent;
  std::uint32_t arm_id = 0;  // kKillAgent only
  double t_s = 0.0;          // simulated time at which the process is killed (SIGKILL)
  std::optional<double> restart_after_s;  // wall-clock seconds until it is started again; none: never
};

struct FaultSpec {
  WatchdogSpec watchdog;
  std::vector<ActuatorFault> actuators;  // at most one per arm
  std::vector<ProcessFault> processes;

  [[nodiscard]] const ActuatorFault* actuator_fault(std::uint32_t arm_id) const;
  // Whether joint 1 of the arm delivers no torque at time t_s.
  [[nodiscard]] bool joint1_failed(std::uint32_t arm_id, double t_s) const;
  // Whether the arm's agent runs the PA law at time t_s.
  [[nodiscard]] bool agent_degraded(std::uint32_t arm_id, double t_s) const;
};

// The torque the joints receive from a commanded one: a passive joint, or a failed joint 1,
// gives none.
[[nodiscard]] Vec2 physical_torque(const ArmSpec& arm, const FaultSpec& faults, double t_s, const Vec2& tau_commanded);

struct WatchdogStats {
  std::uint32_t arm_id = 0;
  std::uint64_t engagements = 0;  // times the arm went over to the safe torque
  std::uint64_t safe_steps = 0;   // control periods it spent on it
  std::uint64_t invalid_commands = 0;  // commands rejected as malformed (the process counts them)
};

// The plant's per-arm guard between the newest delivered command and the joints.
class CommandWatchdog {
 public:
  CommandWatchdog(const std::vector<ArmSpec>& arms, const WatchdogSpec& spec, double period_s);

  enum class Change { kNone, kEngaged, kReleased };

  // The torque to command arm `arm` at `step`, given the send step of the newest delivered
  // command (−1: none yet) and that command; `state` feeds the damping torque.
  Vec2 filter(std::size_t arm, std::int64_t step, std::int64_t command_step, const Vec2& tau_command,
              const ArmState& state, Change* change = nullptr);
  // A safe torque for this step whatever the command's age (the command was invalid).
  [[nodiscard]] Vec2 safe_torque(std::size_t arm, const ArmState& state) const;
  void count_invalid(std::size_t arm) { ++stats_[arm].invalid_commands; }

  [[nodiscard]] bool engaged(std::size_t arm) const { return engaged_[arm]; }
  [[nodiscard]] std::int64_t timeout_steps() const { return timeout_steps_; }
  [[nodiscard]] const std::vector<WatchdogStats>& stats() const { return stats_; }

 private:
  WatchdogSpec spec_;
  std::int64_t timeout_steps_;
  std::vector<double> kd_;
  std::vector<bool> engaged_;
  std::vector<WatchdogStats> stats_;
};

}  // namespace armada::core
