// The paper's Section V arm and Case 1 initial state, shared by the core tests.
#pragma once

#include <numbers>

#include <cmath>

#include "armada/core/system.hpp"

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

// The paper's Section V system: 4 arms, the last `pa_count` passive-active.

// The paper's Case 1 built in code (the scenario files are tested through the loader).
inline core::SystemSpec paper_case(int pa_count, double period_s = 1e-3, double duration_s = 20.0) {
  constexpr double kPi = std::numbers::pi;
  const core::Vec2 bases[4] = {{0, 0}, {5, 0}, {5, 3}, {0, 3}};
  const core::Vec2 q0[4] = {{-kPi / 2, kPi / 3}, {kPi / 6, kPi / 3}, {kPi / 2, kPi / 3}, {-kPi / 2, -kPi / 3}};
  core::SystemSpec spec;
  for (int i = 0; i < 4; ++i) {
    core::ArmSpec arm;
    arm.id = static_cast<std::uint32_t>(i + 1);
    arm.model = paper_arm(bases[i]);
    arm.actuation = i >= 4 - pa_count ? core::Actuation::kPassiveActive : core::Actuation::kFullyActuated;
    arm.gains = {.kp = 800.0, .kd = 600.0};
    arm.initial.q = q0[i];
    spec.arms.push_back(arm);
  }
  spec.formations.push_back(
      {.revision = 1, .t_effective_s = 0.0,
       .edges = {{0, 1, 0.4}, {1, 2, 0.4}, {2, 3, 0.4}, {3, 0, 0.4}, {0, 2, 0.4 * std::sqrt(2.0)}}});
  spec.control_period_s = period_s;
  spec.duration_s = duration_s;
  return spec;
}

}  // namespace armada::test
