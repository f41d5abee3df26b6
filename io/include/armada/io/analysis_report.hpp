// `armada analyze`: the checks of a scenario before anything runs (core/analysis.hpp: rigidity,
// assumptions A1, A2 and 1, singular points, reachability; with --delay, core/delay_analysis.hpp:
// the loop's stability under sampling and delay), as record.proto's Analysis and as text.
#pragma once

#include <string>

#include "armada/io/scenario.hpp"
#include "record.pb.h"

namespace armada::io {

// The largest eigenproblem `analyze --delay` solves: 2,500 dimensions (50 MB, tens of seconds);
// the paper's cases searched to 300 steps of neighbour delay are 2,416.
inline constexpr int kMaxDelayDimension = 2500;

struct DelayOptions {
  bool enabled = false;
  int max_own_delay_steps = 10;
  int max_neighbour_delay_steps = 200;
  int motion_points = 10;  // configurations along the fine run where the loop is linearised
  int set_points = 6;      // other points of the equilibrium set near where it settles
};

// How far the delay searches go for `arm_count` arms: as asked, but never to an eigenproblem over
// kMaxDelayDimension (own delay d: 4N(d + 1) dimensions; neighbour delay d: 4N + 2N·d).
struct DelaySearchLimits {
  int own_steps;
  int neighbour_steps;
};
[[nodiscard]] DelaySearchLimits delay_search_limits(int arm_count, const DelayOptions& delay);

[[nodiscard]] armada::record::Analysis analyze(const LoadedScenario& scenario, const DelayOptions& delay = {});

// The report for the terminal: what was found, then the warnings and problems.
[[nodiscard]] std::string describe(const armada::record::Analysis& analysis);

}  // namespace armada::io
