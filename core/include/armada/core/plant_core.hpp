// The plant's step logic, shared by the in-process simulator (ClosedLoop, so `armada sim`) and
// armada-plant: the arms' states, the command inbox (the emulated agent → plant links), the late
// policy, the command watchdog, actuator faults, the passive joint's zero torque and the
// zero-order-hold integration of one period. The distributed lockstep run equals `sim` because
// both call this class with the same commands in the same order.
//
// Step k:
//   begin_step(k);
//   receive_command(i, step, τ) for every command that comes in (any order, late ones included);
//   lockstep: until all_arrived();  real time: until all_fresh() or the deadline, calling
//   refresh(now) to let emulated delays pass;
//   apply(now) — the torque each arm holds over [t_k, t_k+1]; then advance() integrates it.
// Real time (LinkClock::kWallClock) differs only in what an arm whose step-k command is not in
// at apply() gets: LatePolicy::kZero coasts it, kHold keeps the newest delivered command; a
// step-k command that was malformed gives the watchdog's safe torque. The watchdog then replaces
// any command older than its timeout.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "armada/core/network.hpp"
#include "armada/core/faults.hpp"
#include "armada/core/system.hpp"

namespace armada::core {

// The plant's end of the agent → plant links: the torque each arm holds at step k is the newest
// command delivered by then (zero before the first).
class CommandInbox {
 public:
  CommandInbox(const std::vector<ArmSpec>& arms, const NetworkSpec& network, double period_s,
               LinkClock clock = LinkClock::kSteps);

  void receive(std::size_t arm, std::int64_t step, const Vec2& tau, std::int64_t now_ns = 0);
  // `sent_step` (optional) gets the step of that command, −1 before the first.
  [[nodiscard]] Vec2 current(std::size_t arm, std::int64_t step, std::int64_t now_ns = 0,
                             std::int64_t* sent_step = nullptr);
  // Real time: the step of the newest command delivered by now (−1 before any), and the next
  // arrival still in flight on any link.
  [[nodiscard]] std::int64_t delivered_step(std::size_t arm, std::int64_t now_ns);
  [[nodiscard]] std::optional<std::int64_t> next_arrival() const;
  [[nodiscard]] std::vector<LinkStats> link_stats() const;

 private:
  struct Link {
    LinkChannel channel;
    Inbox<Vec2> inbox;
  };
  LinkClock clock_;
  std::vector<Link> links_;
};

enum class LatePolicy { kZero, kHold };

enum class CommandOutcome {
  kAccepted,       // this step's command
  kLate,           // an answer to an earlier step, after it was given up on: used, counted late
  kRepeat,         // a step already taken: ignored
  kNonFinite,      // malformed: never used (counted on the arm's watchdog record)
  kStepAhead,      // for a step the plant has not reached: never used
  kStepBackwards,  // older than one already taken: never used
};

[[nodiscard]] constexpr bool used(CommandOutcome o) {
  return o == CommandOutcome::kAccepted || o == CommandOutcome::kLate;
}

// What apply() noticed, for the process to log.
struct PlantEvent {
  enum class Kind { kWatchdogEngaged, kWatchdogReleased, kJoint1Failed };
  Kind kind;
  std::size_t arm;
  std::int64_t command_step;  // kWatchdogEngaged: the newest command's step (−1: none yet)
};

class PlantCore {
 public:
  explicit PlantCore(const SystemSpec& spec, LinkClock clock = LinkClock::kSteps,
                     LatePolicy late_policy = LatePolicy::kZero);

  void begin_step(std::int64_t k);
  // A command for arm `arm` (index in spec.arms), answering the state of step `step`.
  CommandOutcome receive_command(std::size_t arm, std::int64_t step, const Vec2& tau, std::int64_t now_ns = 0);
  // Real time: marks the arms whose step-k command has passed its emulated link by now.
  void refresh(std::int64_t now_ns);
  [[nodiscard]] bool all_arrived() const { return arrived_count_ == arrived_.size(); }
  [[nodiscard]] bool all_fresh() const { return fresh_count_ == fresh_.size(); }
  [[nodiscard]] bool arrived(std::size_t arm) const { return arrived_[arm]; }
  // The earliest emulated arrival still in flight on any agent → plant link.
  [[nodiscard]] std::optional<std::int64_t> next_arrival() const { return inbox_.next_arrival(); }

  // Decides the torques held over this step; `events` (optional) gets what changed.
  void apply(std::int64_t now_ns = 0, std::vector<PlantEvent>* events = nullptr);
  // Integrates one control period with the applied torques; the next step begins.
  void advance();

  [[nodiscard]] std::int64_t step() const { return step_; }
  [[nodiscard]] double time_s() const { return spec_.time_of_step(step_); }
  [[nodiscard]] const std::vector<ArmState>& states() const { return states_; }
  [[nodiscard]] const std::vector<Vec2>& tau_applied() const { return tau_applied_; }
  [[nodiscard]] Eigen::VectorXd p_world() const;
  void p_world(Eigen::VectorXd& out) const;  // the same into out, reusing its storage
  [[nodiscard]] std::vector<LinkStats> link_stats() const { return inbox_.link_stats(); }
  [[nodiscard]] const std::vector<WatchdogStats>& watchdog_stats() const { return watchdog_.stats(); }
  [[nodiscard]] const CommandWatchdog& watchdog() const { return watchdog_; }
  [[nodiscard]] std::uint64_t late_commands() const { return late_; }
  [[nodiscard]] std::uint64_t missing_commands_held() const { return held_; }

 private:
  void mark_fresh(std::size_t arm);

  const SystemSpec& spec_;
  LinkClock clock_;
  LatePolicy late_policy_;
  CommandInbox inbox_;
  CommandWatchdog watchdog_;
  std::vector<ArmState> states_;
  std::vector<Vec2> tau_applied_;
  std::vector<std::int64_t> last_command_step_;
  std::vector<bool> arrived_;      // this step's command came in
  std::vector<bool> fresh_;        // ... and has passed its emulated link
  std::vector<bool> invalid_now_;  // this step's only answer so far was malformed
  std::vector<bool> joint1_failure_reported_;
  std::size_t arrived_count_ = 0, fresh_count_ = 0;
  std::uint64_t late_ = 0, held_ = 0;
  std::int64_t step_ = 0;
};

}  // namespace armada::core
