// Exit codes every armada executable uses, so scripts can rely on them, and the one error type
// that means "exit 2".
#pragma once

#include <stdexcept>

namespace armada {

inline constexpr int kExitOk = 0;            // done; a run converged
inline constexpr int kExitNotConverged = 1;  // ran to the end but did not converge / problems found
inline constexpr int kExitBadInput = 2;      // bad scenario, arguments, or a refused start (duplicate id)
inline constexpr int kExitRuntime = 3;       // failed while running: missing peer, DDS error, a child died

// Input the operator must fix before anything can run: a bad scenario or option, a refused
// start. Every main (runtime::run_process) turns it into one error line and kExitBadInput; the
// more specific kinds (io::ScenarioError, runtime::StartRefused, …) derive from it.
class BadInput : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace armada
