#include "armada/core/integrator.hpp"

#include <algorithm>
#include <cmath>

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

// y = (q, q̇): ẏ = (q̇, M⁻¹(τ − C q̇)).
using Vec4 = Eigen::Matrix<double, 4, 1>;

Vec4 derivative(const ArmModel& arm, const Vec4& y, const Vec2& tau) {
  Vec4 d;
  d.head<2>() = y.tail<2>();
  d.tail<2>() = forward_dynamics(arm, y.head<2>(), y.tail<2>(), tau);
  return d;
}

// One Dormand–Prince step of size h from y (with its derivative k1, first same as last): the
// 5th-order result, its derivative there, and the embedded error estimate.
struct DopriStep {
  Vec4 y, k7, error;
};

DopriStep dopri_step(const ArmModel& arm, const Vec4& y, const Vec4& k1, const Vec2& tau, double h) {
  const Vec4 k2 = derivative(arm, y + h * (1.0 / 5.0) * k1, tau);
  const Vec4 k3 = derivative(arm, y + h * (3.0 / 40.0 * k1 + 9.0 / 40.0 * k2), tau);
  const Vec4 k4 = derivative(arm, y + h * (44.0 / 45.0 * k1 - 56.0 / 15.0 * k2 + 32.0 / 9.0 * k3), tau);
  const Vec4 k5 = derivative(
      arm, y + h * (19372.0 / 6561.0 * k1 - 25360.0 / 2187.0 * k2 + 64448.0 / 6561.0 * k3 - 212.0 / 729.0 * k4), tau);
  const Vec4 k6 = derivative(arm,
                             y + h * (9017.0 / 3168.0 * k1 - 355.0 / 33.0 * k2 + 46732.0 / 5247.0 * k3 +
                                      49.0 / 176.0 * k4 - 5103.0 / 18656.0 * k5),
                             tau);
  const Vec4 y5 = y + h * (35.0 / 384.0 * k1 + 500.0 / 1113.0 * k3 + 125.0 / 192.0 * k4 - 2187.0 / 6784.0 * k5 +
                           11.0 / 84.0 * k6);
  const Vec4 k7 = derivative(arm, y5, tau);
  // 5th minus 4th order weights.
  const Vec4 error = h * ((35.0 / 384.0 - 5179.0 / 57600.0) * k1 + (500.0 / 1113.0 - 7571.0 / 16695.0) * k3 +
                          (125.0 / 192.0 - 393.0 / 640.0) * k4 + (-2187.0 / 6784.0 + 92097.0 / 339200.0) * k5 +
                          (11.0 / 84.0 - 187.0 / 2100.0) * k6 - (1.0 / 40.0) * k7);
  return {y5, k7, error};
}

ArmState dopri_period(const ArmModel& arm, const ArmState& state, const Vec2& tau, double period_s, int substeps) {
  Vec4 y;
  y << state.q, state.q_dot;
  Vec4 k1 = derivative(arm, y, tau);
  double t = 0.0;
  double h = period_s / std::max(1, substeps);
  for (int steps = 0; t < period_s && steps < kDopriMaxSteps; ++steps) {
    const bool last = t + h >= period_s * (1.0 - 1e-12);
    const double step = last ? period_s - t : h;
    const DopriStep s = dopri_step(arm, y, k1, tau, step);
    double norm = 0.0;
    for (int i = 0; i < 4; ++i) {
      const double scale = kDopriAbsTol + kDopriRelTol * std::max(std::abs(y[i]), std::abs(s.y[i]));
      norm = std::max(norm, std::abs(s.error[i]) / scale);
    }
    if (!std::isfinite(norm)) norm = 1e10;
    if (norm <= 1.0) {
      y = s.y;
      k1 = s.k7;
      t = last ? period_s : t + step;
    }
    // The usual controller: 0.9 (1/err)^(1/5), within [0.2, 5] of the step.
    const double factor = norm == 0.0 ? 5.0 : std::clamp(0.9 * std::pow(norm, -0.2), 0.2, 5.0);
    h = step * factor;
  }
  if (t < period_s) {
    // Out of steps: finish in one, so a period always ends where it must.
    y = dopri_step(arm, y, k1, tau, period_s - t).y;
  }
  return ArmState{.q = y.head<2>(), .q_dot = y.tail<2>()};
}

}  // namespace

std::string_view integrator_name(Integrator integrator) {
  switch (integrator) {
    case Integrator::kRk4: return "rk4";
    case Integrator::kSemiImplicitEuler: return "semi-implicit-euler";
    case Integrator::kDormandPrince45: return "dormand-prince-45";
  }
  return "unknown";
}

ArmState integrate(const ArmModel& arm, const ArmState& state, const Vec2& tau, double period_s,
                   int substeps, Integrator integrator) {
  if (integrator == Integrator::kDormandPrince45) return dopri_period(arm, state, tau, period_s, substeps);
  const double h = period_s / substeps;
  ArmState s = state;
  for (int i = 0; i < substeps; ++i) {
    s = integrator == Integrator::kRk4 ? rk4_step(arm, s, tau, h)
                                       : semi_implicit_euler_step(arm, s, tau, h);
  }
  return s;
}

}  // namespace armada::core
