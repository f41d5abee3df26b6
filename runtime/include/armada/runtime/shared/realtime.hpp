// Real-time scheduling for a process's step thread and Cyclone's threads, as ros2_control's
// real-time setups do it: SCHED_FIFO at a priority, memory locked (no page fault stalls a
// tick), optionally pinned to CPUs.
//
// Called on the main thread before any DDS entity exists: Cyclone's threads are created with
// the domain and inherit the caller's policy, priority and affinity; its receive threads (which
// run armada's listeners, i.e. the agents' control law and the plant's command intake) are also
// named in the Threads section of the DDS profile, so a profile of the user's cannot leave them
// behind. Where real-time scheduling is not permitted (no CAP_SYS_NICE, RLIMIT_RTPRIO below the
// priority, RT throttling at 0) nothing changes and the result says why in one line.
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace armada::runtime {

struct SchedulingRequest {
  int priority = 0;        // SCHED_FIFO priority 1..98; 0 = normal scheduling (SCHED_OTHER)
  std::vector<int> cpus;   // empty: any CPU
  bool lock_memory = true;  // mlockall, with real-time priority only
};

struct SchedulingResult {
  bool fifo = false;          // SCHED_FIFO in force
  bool memory_locked = false;
  bool pinned = false;
  std::string problem;        // why something asked for did not happen (one line); empty: none
  // With SCHED_FIFO: the DDS configuration overlay that gives Cyclone's threads the same
  // priority (thread_scheduling_xml), for dds::default_config of this process's participants.
  std::string dds_overlay;
  [[nodiscard]] std::string describe() const;
};

// Why SCHED_FIFO at `priority` would be refused here, or nothing if it is permitted (it tries
// on a short-lived thread, so the caller's own scheduling does not change).
[[nodiscard]] std::optional<std::string> realtime_refusal(int priority);

// Applies `request` to the calling thread (and so to the threads it creates from now on) and
// sets the DDS profile overlay for Cyclone's threads. Never throws for a refusal.
SchedulingResult apply_scheduling(const SchedulingRequest& request);

// "0,1" or "0-3" → CPU numbers; throws std::invalid_argument naming the bad part.
[[nodiscard]] std::vector<int> parse_cpu_list(const std::string& text);

// The Cyclone <Threads> section that runs the named threads at SCHED_FIFO `priority`.
[[nodiscard]] std::string thread_scheduling_xml(int priority);

}  // namespace armada::runtime
