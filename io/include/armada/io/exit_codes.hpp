// Exit codes every armada executable uses, so scripts can rely on them.
#pragma once

namespace armada {

inline constexpr int kExitOk = 0;            // done; a run converged
inline constexpr int kExitNotConverged = 1;  // ran to the end but did not converge / problems found
inline constexpr int kExitBadInput = 2;      // bad scenario, arguments, or a refused start (duplicate id)
inline constexpr int kExitRuntime = 3;       // failed while running: missing peer, DDS error, a child died

}  // namespace armada
