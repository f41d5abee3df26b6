// Fixed-step integration of one arm over one control period with the torque held constant
// (zero-order hold), split into substeps. Kept apart from the model so methods can be compared.
#pragma once

#include <string_view>

#include "armada/core/arm.hpp"

namespace armada::core {

struct ArmState {
  Vec2 q = Vec2::Zero();      // rad
  Vec2 q_dot = Vec2::Zero();  // rad/s
};

enum class Integrator {
  kRk4,                // classical 4th order, the default
  kSemiImplicitEuler,  // symplectic Euler: q̇ first, then q with the new q̇; 1st order, cheap
};

[[nodiscard]] std::string_view integrator_name(Integrator integrator);

// Advances the state by period_s with tau held, in `substeps` equal steps.
[[nodiscard]] ArmState integrate(const ArmModel& arm, const ArmState& state, const Vec2& tau,
                                 double period_s, int substeps, Integrator integrator);

}  // namespace armada::core
