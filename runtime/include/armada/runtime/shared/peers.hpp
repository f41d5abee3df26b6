// What a process knows of the others of a run from their status (runtime/shared/status.hpp
// publishes and gathers it over DDS): who they are, their life-cycle state, when each was last
// heard. Nothing here needs DDS (the functions are defined in status.cpp, beside the publisher).
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include "armada.h"

namespace armada::runtime {

using SteadyClock = std::chrono::steady_clock;

// The monotonic clock in ns: what emulated link delays run on in real time.
[[nodiscard]] inline std::int64_t steady_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(SteadyClock::now().time_since_epoch()).count();
}

// Heartbeat period and the silence after which a peer counts as gone (3 heartbeats lost).
inline constexpr std::chrono::milliseconds kHeartbeatPeriod{200};
inline constexpr std::chrono::milliseconds kPresenceTimeout{1500};

struct Identity {
  std::uint32_t role = 0;  // armada_wire_ROLE_*
  std::uint32_t arm_id = 0;
  std::uint64_t nonce = 0;
  std::int64_t started_ns = 0;
};

// A new process's identity; `nonce` given: a process that goes on with an earlier one's run (a
// plant resumed from its checkpoint), whom the others take for the same plant come back.
[[nodiscard]] Identity make_identity(std::uint32_t role, std::uint32_t arm_id,
                                     std::optional<std::uint64_t> nonce = std::nullopt);
[[nodiscard]] std::string role_name(std::uint32_t role, std::uint32_t arm_id);
// "plant", "agent", "coordinator", "recorder": the role alone.
[[nodiscard]] const char* role_label(std::uint32_t role);
// "STARTING", "READY", "RUNNING", "DONE", "FAILED" (STATE_*).
[[nodiscard]] const char* state_name(std::uint32_t state);

struct PeerStatus {
  armada_wire_Status status{};
  SteadyClock::time_point heard{};
};

// Whether `p` is another live agent serving `self.arm_id` that started before `self` (the older
// one keeps the id): the decision behind StatusBoard::older_agent_with_same_id, time passed in.
[[nodiscard]] bool is_older_agent_with_same_id(const PeerStatus& p, const Identity& self, SteadyClock::time_point now);

}  // namespace armada::runtime
