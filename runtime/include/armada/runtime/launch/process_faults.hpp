// The scenario's scheduled process faults (faults.processes): when a kill or a restart is due,
// carried out through the supervisor, and the plant's simulated time they are timed by, followed
// over DDS (PlantClock: a participant of the launcher's own).
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "armada/core/faults.hpp"
#include "armada/core/system.hpp"
#include "armada/dds/dds.hpp"
#include "armada/runtime/launch/supervise.hpp"
#include "record.pb.h"

namespace armada::runtime {

// The scenario's process faults in time: a kill falls due at the plant's simulated time t_s, the
// restart restart_after_s of wall time after the kill. Holds no process and no clock.
struct FaultAction {
  enum class Kind { kKill, kRestart };
  Kind kind = Kind::kKill;
  std::string process;  // "agent 3", "coordinator"

  friend bool operator==(const FaultAction&, const FaultAction&) = default;
};

// While faults are scheduled the launcher polls this often; the plant announces its time at each
// fault's step (core::process_fault_steps), so a kill lands within about this much wall time
// of its step, at any rate of stepping.
inline constexpr std::chrono::milliseconds kFaultPoll{10};

class FaultSchedule {
 public:
  explicit FaultSchedule(std::vector<core::ProcessFault> faults);

  // Whether a process runs now; nothing if the run has no such process.
  using RunningQuery = std::function<std::optional<bool>(const std::string& process)>;
  // What is due at simulated time t_s and wall time now, in the scenario's order, each once: a
  // kill of a running process once t_s reaches its time; its restart once it has ended and its
  // delay has passed since the kill.
  [[nodiscard]] std::vector<FaultAction> due(double t_s, SteadyClock::time_point now, const RunningQuery& running);
  [[nodiscard]] bool restart_pending() const;

 private:
  struct Pending {
    core::ProcessFault fault;
    bool killed = false;
    std::optional<SteadyClock::time_point> restart_at;
  };
  std::vector<Pending> pending_;
};

// The process a fault is about: "coordinator" or "agent <id>".
[[nodiscard]] std::string fault_target(const core::ProcessFault& fault);

// Carries out what is due (SIGKILL, restart), each as a process event at t_s in `events` and one
// stderr line.
void carry_out(const std::vector<FaultAction>& actions, double t_s, Supervisor& supervisor,
               record::RunSummary& events);

// The plant's simulated time, followed from its status heartbeats (every 200 ms of wall time) by
// a participant of the launcher's own on the run's domain.
class PlantClock {
 public:
  // `dds_config`: dds::default_config's, with the launcher's scheduling overlay.
  PlantClock(const core::SystemSpec& spec, int domain, std::optional<std::string> dds_config = dds::default_config());
  ~PlantClock();
  // The time of the plant's latest RUNNING heartbeat (0 before one).
  double poll();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};


}  // namespace armada::runtime
