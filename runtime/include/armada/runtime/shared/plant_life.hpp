// How a process of a run other than the plant follows the plant's life, with time passed in (so
// a test drives it without DDS or waiting). Every such process runs its loop around one of these
// (the agent inside runtime::AgentHousekeeping, the coordinator, the recorder, the view):
//
//   start-up:  a plant must appear within `appear_within` (the start timeout), else the process
//              ends: there is no run to take part in;
//   gone:      a plant heard once and then silent for `gone_after` ended without a word (killed,
//              or failed before it could say so): the run is over;
//   the end:   its DONE or FAILED ends the process (FAILED with the plant's reason).
//
// Unset limits are not judged here: the agent's start is gated by the plant (it waits for the
// agents) and its judgement of a lost plant is runtime::PlantPresence's; the view waits and
// serves however long.
#pragma once

#include <chrono>
#include <optional>
#include <string>

#include "armada/runtime/shared/peers.hpp"

namespace armada::runtime {

// How long a plant heard once may be silent before it counts as gone: its heartbeat comes every
// 200 ms and counts as lost after 1.5 s, so this leaves a killed plant time to be resumed. The
// agents' --plant-lost-timeout default and the coordinator's limit.
inline constexpr std::chrono::seconds kPlantGoneAfter{5};

class PlantLife {
 public:
  struct Limits {
    std::optional<std::chrono::duration<double>> appear_within;
    std::optional<std::chrono::duration<double>> gone_after;
  };
  enum class End { kNone, kDone, kFailed, kNeverAppeared, kGone };

  PlantLife(Limits limits, SteadyClock::time_point start) : limits_(limits), start_(start) {}

  // `plant`: what the status board holds of it now (StatusBoard::plant(): null when it has not
  // been heard for kPresenceTimeout). Once an end is returned, it is returned again.
  End update(SteadyClock::time_point now, const PeerStatus* plant);

  [[nodiscard]] End end() const { return end_; }
  [[nodiscard]] bool seen() const { return seen_; }
  // The end in one line for the log: "the plant failed: <its reason>", "no plant appeared
  // within 20 s", "the plant has been silent for 5 s: the run is over"; empty for DONE.
  [[nodiscard]] const std::string& why() const { return why_; }
  // What the process exits with at this end: 0 on DONE (and before any end), else kExitRuntime.
  [[nodiscard]] int exit_code() const;

 private:
  Limits limits_;
  SteadyClock::time_point start_;
  SteadyClock::time_point last_heard_{};
  bool seen_ = false;
  End end_ = End::kNone;
  std::string why_;
};

}  // namespace armada::runtime
