// Integration of one arm over one control period with the torque held constant (zero-order
// hold): fixed steps (`substeps` of them), or error-controlled. Kept apart from the model so
// methods can be compared.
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
  // Dormand–Prince 5(4), the embedded pair, with step-size control inside each period: local
  // error per step below kDopriAbsTol + kDopriRelTol·|y| in every component; `substeps` sets the
  // first step's size. For motions fast against the period, where fixed steps lose accuracy.
  kDormandPrince45,
};

// Dormand–Prince tolerances: 1e-12 rad (and rad/s) absolute, 1e-10 relative — three orders
// below the 1e-9 m the paper's cases are reproduced to.
inline constexpr double kDopriAbsTol = 1e-12;
inline constexpr double kDopriRelTol = 1e-10;
// A period that would need more steps than this is integrated as far as it gets and the rest is
// taken in one step (reported by the verdict's accuracy checks, not hidden).
inline constexpr int kDopriMaxSteps = 100000;

[[nodiscard]] std::string_view integrator_name(Integrator integrator);

// Advances the state by period_s with tau held, in `substeps` equal steps.
[[nodiscard]] ArmState integrate(const ArmModel& arm, const ArmState& state, const Vec2& tau,
                                 double period_s, int substeps, Integrator integrator);

}  // namespace armada::core
