#include "armada/runtime/shared/plant_life.hpp"

#include <fmt/format.h>

#include "armada/io/exit_codes.hpp"

namespace armada::runtime {

PlantLife::End PlantLife::update(SteadyClock::time_point now, const PeerStatus* plant) {
  if (end_ != End::kNone) return end_;
  if (plant != nullptr) {
    seen_ = true;
    last_heard_ = now;
    if (plant->status.state == armada_wire_STATE_DONE) {
      end_ = End::kDone;
    } else if (plant->status.state == armada_wire_STATE_FAILED) {
      end_ = End::kFailed;
      why_ = "the plant failed: " + std::string(plant->status.text, strnlen(plant->status.text, sizeof plant->status.text));
    }
  } else if (!seen_ && limits_.appear_within && now - start_ > *limits_.appear_within) {
    end_ = End::kNeverAppeared;
    why_ = fmt::format("no plant appeared within {:g} s", limits_.appear_within->count());
  } else if (seen_ && limits_.gone_after && now - last_heard_ > *limits_.gone_after) {
    end_ = End::kGone;
    why_ = fmt::format("the plant has been silent for {:g} s: the run is over", limits_.gone_after->count());
  }
  return end_;
}

int PlantLife::exit_code() const { return end_ == End::kNone || end_ == End::kDone ? kExitOk : kExitRuntime; }

}  // namespace armada::runtime
