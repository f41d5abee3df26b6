// How a run steps: lockstep (every step waits for every message; equals armada sim) or real time
// (wall-clock ticks).
#pragma once

namespace armada::runtime {

enum class Mode { kLockstep, kRealtime };

}  // namespace armada::runtime
