// An agent's judgement of whether the plant it serves is still there, with time passed in (so a
// test drives it without DDS or waiting).
//
// Lost: no heartbeat for 1.5 s (the status board no longer lists the plant), or its joint-state
// writer's liveliness gone (a SIGKILLed plant's writer drops within the 1 s lease, sooner than
// the heartbeat tells). Back: a heartbeat heard after the loss — the plant's own word; the
// writer's liveliness is then trusted again only once it is seen alive (it may lag the
// heartbeat). Gone: lost for longer than the timeout. Nothing is judged before the plant's
// writer was first seen alive (the start-up gate's job).
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>

#include "armada/runtime/shared/status.hpp"

namespace armada::runtime {

class PlantPresence {
 public:
  enum class Event { kNone, kLost, kBack, kGone };

  explicit PlantPresence(std::chrono::duration<double> lost_timeout) : lost_timeout_(lost_timeout) {}

  // `heartbeat_heard`: when the plant's latest heartbeat came, or nothing if the board no longer
  // lists it; `writer_alive`: its joint-state writer's liveliness.
  Event update(SteadyClock::time_point now, std::optional<SteadyClock::time_point> heartbeat_heard,
               bool writer_alive);

  [[nodiscard]] bool lost() const { return lost_; }
  [[nodiscard]] std::uint64_t times_lost() const { return times_lost_; }
  // Why it was last lost: true if its writer's liveliness went (else the heartbeats stopped).
  [[nodiscard]] bool lost_by_liveliness() const { return lost_by_liveliness_; }
  [[nodiscard]] SteadyClock::time_point lost_since() const { return lost_since_; }

 private:
  std::chrono::duration<double> lost_timeout_;
  bool watching_ = false;     // the writer was seen alive once: from then on it is watched
  bool writer_seen_ = false;  // its liveliness counts: seen alive since the plant last came back
  bool lost_ = false;
  bool lost_by_liveliness_ = false;
  std::uint64_t times_lost_ = 0;
  SteadyClock::time_point lost_since_{};
};

}  // namespace armada::runtime
