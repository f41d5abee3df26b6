#include "armada/core/integrator.hpp"

namespace armada::core {

namespace {

ArmState rk4_step(const ArmModel& arm, const ArmState& s, const Vec2& tau, double h) {
  const Vec2 k1_q = s.q_dot;
  const Vec2 k1_v = forward_dynamics(arm, s.q, s.q_dot, tau);
  const Vec2 q2 = s.q + 0.5 * h * k1_q;
  const Vec2 v2 = s.q_dot + 0.5 * h * k1_v;
  const Vec2 k2_v = forward_dynamics(arm, q2, v2, tau);
  const Vec2 q3 = s.q + 0.5 * h * v2;
  const Vec2 v3 = s.q_dot + 0.5 * h * k2_v;
  const Vec2 k3_v = forward_dynamics(arm, q3, v3, tau);
  const Vec2 q4 = s.q + h * v3;
  const Vec2 v4 = s.q_dot + h * k3_v;
  const Vec2 k4_v = forward_dynamics(arm, q4, v4, tau);
  return ArmState{
      .q = s.q + (h / 6.0) * (k1_q + 2.0 * v2 + 2.0 * v3 + v4),
      .q_dot = s.q_dot + (h / 6.0) * (k1_v + 2.0 * k2_v + 2.0 * k3_v + k4_v),
  };
}

ArmState semi_implicit_euler_step(const ArmModel& arm, const ArmState& s, const Vec2& tau,
                                  double h) {
  const Vec2 q_dot = s.q_dot + h * forward_dynamics(arm, s.q, s.q_dot, tau);
  return ArmState{.q = s.q + h * q_dot, .q_dot = q_dot};
}

}  // namespace

std::string_view integrator_name(Integrator integrator) {
  switch (integrator) {
    case Integrator::kRk4: return "rk4";
    case Integrator::kSemiImplicitEuler: return "semi-implicit-euler";
  }
  return "unknown";
}

ArmState integrate(const ArmModel& arm, const ArmState& state, const Vec2& tau, double period_s,
                   int substeps, Integrator integrator) {
  const double h = period_s / substeps;
  ArmState s = state;
  for (int i = 0; i < substeps; ++i) {
    s = integrator == Integrator::kRk4 ? rk4_step(arm, s, tau, h)
                                       : semi_implicit_euler_step(arm, s, tau, h);
  }
  return s;
}

}  // namespace armada::core
