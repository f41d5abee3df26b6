// libFuzzer target: arbitrary bytes as scenario text for armada::io::parse_scenario.
//
// parse_scenario's contract is that bad input is reported as a ScenarioError and nothing else.
// So only ScenarioError is caught here. Any other exception is left uncaught on purpose: it
// reaches std::terminate while the throwing frame is still on the stack (no handler, so nothing
// unwinds), and libFuzzer reports the abort as a crash, with the throw site in the stack, and
// saves the input. ASan and UBSan (built with -fno-sanitize-recover) make memory errors and
// undefined behaviour crashes too.
//
// Each input is loaded without the reachability search first, so that every check before it,
// and the rigidity checks of every formation revision, are reached even when an earlier
// revision would be unreachable. Only an input that passes is loaded again with the search, and
// only when it has at most kMaxArmsForReachability arms and kMaxRevisionsForReachability
// formation revisions: the loader searches every revision (up to 24 starts of Levenberg–Marquardt
// in 2 unknowns per arm), and a start costs about the cube of the arm count when it fails.
// Measured under ASan/UBSan before starts that stop improving were cut short: an unreachable
// 6-arm formation 0.5 s, 24 arms 5 s, 48 arms (8 KB of text) 39 s; and one CI run timed out
// (27 s) on an input of a few revisions, each found only by a late random start. Scenarios of the
// size the project uses (2 to 8 arms, up to 3 scheduled changes) still go through the search.
// ARMADA_FUZZ_REACHABILITY=0 in the environment skips the search altogether: about 18 times the
// executions per second, for the validation code alone.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include "armada/io/scenario.hpp"

namespace {
constexpr int kMaxArmsForReachability = 8;
constexpr std::size_t kMaxRevisionsForReachability = 4;

bool reachability_wanted() {
  const char* value = std::getenv("ARMADA_FUZZ_REACHABILITY");
  return value == nullptr || std::strcmp(value, "0") != 0;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  int arms = 0;
  std::size_t revisions = 0;
  try {
    const armada::core::SystemSpec spec =
        armada::io::parse_scenario(text, "fuzz-input", {.check_reachability = false}).spec;
    arms = spec.arm_count();
    revisions = spec.formations.size();
  } catch (const armada::io::ScenarioError&) {
    return 0;
  }
  static const bool reachability = reachability_wanted();
  if (!reachability || arms > kMaxArmsForReachability || revisions > kMaxRevisionsForReachability) return 0;
  try {
    (void)armada::io::parse_scenario(text, "fuzz-input", {.check_reachability = true});
  } catch (const armada::io::ScenarioError&) {
  }
  return 0;
}
