#include "armada/runtime/shared/plant_presence.hpp"

namespace armada::runtime {

PlantPresence::Event PlantPresence::update(SteadyClock::time_point now,
                                           std::optional<SteadyClock::time_point> heartbeat_heard, bool writer_alive) {
  if (writer_alive) writer_seen_ = watching_ = true;
  if (!watching_) return Event::kNone;
  const bool heartbeat_present = heartbeat_heard.has_value();
  const bool present = heartbeat_present && (writer_alive || !writer_seen_);
  if (!present && !lost_) {
    lost_ = true;
    lost_by_liveliness_ = !writer_alive;
    lost_since_ = now;
    ++times_lost_;
    return Event::kLost;
  }
  if (lost_ && heartbeat_present && *heartbeat_heard > lost_since_) {
    lost_ = false;
    writer_seen_ = writer_alive;
    return Event::kBack;
  }
  if (lost_ && now - lost_since_ > lost_timeout_) return Event::kGone;
  return Event::kNone;
}

}  // namespace armada::runtime
