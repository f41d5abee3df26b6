// The paper's Section V arm and Case 1 initial state, shared by the core tests.
#pragma once

#include <numbers>

#include "armada/core/arm.hpp"

namespace armada::test {

inline core::ArmModel paper_arm(core::Vec2 base = core::Vec2::Zero()) {
  core::ArmModel arm;
  arm.link1 = {.mass_kg = 1.2, .inertia_kg_m2 = 0.2250, .length_m = 1.5, .com_distance_m = 0.75};
  arm.link2 = {.mass_kg = 1.0, .inertia_kg_m2 = 0.1875, .length_m = 1.5, .com_distance_m = 0.75};
  arm.p_world_base = base;
  return arm;
}

// Arm 4 of the paper: base (0, 3), q(0) = [−π/2, −π/3].
inline core::Vec2 paper_q4_initial() {
  return core::Vec2(-std::numbers::pi / 2.0, -std::numbers::pi / 3.0);
}

}  // namespace armada::test
