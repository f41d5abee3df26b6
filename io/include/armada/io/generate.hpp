// Scenarios of any size for larger studies and the benchmark: N arms whose end-effectors are to
// form a triangulated strip (equilateral triangles of side `side_m`, arms i–i+1 and i–i+2
// joined: 2N − 3 edges, minimally rigid), with K of them passive-active.
//
// Layout: the strip's even-numbered points on a lower row, odd ones on an upper row; each arm's
// base sits `reach_m` below (lower row) or above (upper row) its point, so every point is in
// reach and the formation needs no rotation to be reached. Each FA arm starts with its
// end-effector a seeded few cm off its point; each PA arm starts at rest, elbow a seeded
// fraction of a radian off, on the Lemma 2.1 curve through its point (so the formation stays
// reachable whatever K). The paper's links, gains and timing; PA arms are spread along the strip.
#pragma once

#include <cstdint>
#include <string>

namespace armada::io {

struct StripOptions {
  int arms = 8;            // N >= 3
  int passive_active = 0;  // K in [0, N]
  double side_m = 0.4;     // the paper's square side
  double reach_m = 1.8;    // base to point: mid-range of the paper's 3 m reach
  double offset_m = 0.05;  // FA start: at most this far off the point
  std::uint64_t seed = 1;
  double duration_s = 20.0;
};

// The scenario as protobuf text (commented, loadable with load_scenario). Throws
// std::invalid_argument naming a bad option.
[[nodiscard]] std::string strip_scenario_text(const StripOptions& options);

}  // namespace armada::io
