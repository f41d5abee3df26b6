#include "armada/core/arm.hpp"

#include <cmath>
#include <numbers>

#include <Eigen/LU>

namespace armada::core {

InertiaParams ArmModel::inertia() const {
  return InertiaParams{
      .alpha1 = link1.mass_kg * link1.com_distance_m * link1.com_distance_m +
                link2.mass_kg * link1.length_m * link1.length_m + link1.inertia_kg_m2,
      .alpha2 = link2.mass_kg * link2.com_distance_m * link2.com_distance_m + link2.inertia_kg_m2,
      .alpha3 = link2.mass_kg * link1.length_m * link2.com_distance_m,
  };
}

Mat2 mass_matrix(const ArmModel& arm, const Vec2& q) {
  const InertiaParams a = arm.inertia();
  const double c2 = std::cos(q[1]);
  Mat2 m;
  m << a.alpha1 + a.alpha2 + 2.0 * a.alpha3 * c2, a.alpha2 + a.alpha3 * c2,
      a.alpha2 + a.alpha3 * c2, a.alpha2;
  return m;
}

Mat2 coriolis_matrix(const ArmModel& arm, const Vec2& q, const Vec2& q_dot) {
  const double s = arm.inertia().alpha3 * std::sin(q[1]);
  Mat2 c;
  c << -q_dot[1] * s, -(q_dot[0] + q_dot[1]) * s, q_dot[0] * s, 0.0;
  return c;
}

Mat2 mass_matrix_rate(const ArmModel& arm, const Vec2& q, const Vec2& q_dot) {
  const double ds = -arm.inertia().alpha3 * std::sin(q[1]) * q_dot[1];
  Mat2 m_dot;
  m_dot << 2.0 * ds, ds, ds, 0.0;
  return m_dot;
}

Vec2 forward_dynamics(const ArmModel& arm, const Vec2& q, const Vec2& q_dot, const Vec2& tau) {
  return mass_matrix(arm, q).inverse() * (tau - coriolis_matrix(arm, q, q_dot) * q_dot);
}

Vec2 ee_offset(const ArmModel& arm, const Vec2& q) {
  const double l1 = arm.link1.length_m;
  const double l2 = arm.link2.length_m;
  const double q12 = q[0] + q[1];
  return Vec2(-l1 * std::sin(q[0]) - l2 * std::sin(q12), l1 * std::cos(q[0]) + l2 * std::cos(q12));
}

Vec2 ee_position(const ArmModel& arm, const Vec2& q) { return ee_offset(arm, q) + arm.p_world_base; }

Mat2 jacobian(const ArmModel& arm, const Vec2& q) {
  const double l1 = arm.link1.length_m;
  const double l2 = arm.link2.length_m;
  const double q12 = q[0] + q[1];
  Mat2 j;
  j << -l1 * std::cos(q[0]) - l2 * std::cos(q12), -l2 * std::cos(q12),
      -l1 * std::sin(q[0]) - l2 * std::sin(q12), -l2 * std::sin(q12);
  return j;
}

Vec2 pa_jacobian(const ArmModel& arm, const Vec2& q) {
  const Mat2 m = mass_matrix(arm, q);
  const Mat2 j = jacobian(arm, q);
  const double ratio = m(0, 1) / m(0, 0);
  return Vec2(-j(0, 0) * ratio + j(0, 1), -j(1, 0) * ratio + j(1, 1));
}

double joint1_momentum(const ArmModel& arm, const Vec2& q, const Vec2& q_dot) {
  const Mat2 m = mass_matrix(arm, q);
  return m(0, 0) * q_dot[0] + m(0, 1) * q_dot[1];
}

PaLemmaCurve::PaLemmaCurve(const ArmModel& arm, const Vec2& q_initial) : arm_(arm) {
  const InertiaParams a = arm.inertia();
  const double sum = a.alpha1 + a.alpha2;
  gamma_ = (a.alpha2 - a.alpha1) / std::sqrt(sum * sum - 4.0 * a.alpha3 * a.alpha3);
  rho_ = std::sqrt((sum - 2.0 * a.alpha3) / (sum + 2.0 * a.alpha3));
  // η makes f pass through the initial state; the paper writes it for q2(0) ∈ [−π, π], the
  // branch term extends it to any q2(0).
  eta_ = q_initial[0] - antiderivative(q_initial[1]);
}

double PaLemmaCurve::antiderivative(double q2) const {
  // Branch k such that q2 ∈ [−π + 2kπ, π + 2kπ]: tan(q2/2) wraps every 2π, k π undoes the jump.
  // atan2 with the reduced angle equals atan(ρ tan(w/2)) inside the branch and stays finite at its
  // ends, where tan(w/2) overflows.
  const double k = std::round(q2 / (2.0 * std::numbers::pi));
  const double half_w = 0.5 * (q2 - 2.0 * std::numbers::pi * k);
  const double branch_angle = std::atan2(rho_ * std::sin(half_w), std::cos(half_w));
  return -0.5 * q2 - gamma_ * (branch_angle + k * std::numbers::pi);
}

double PaLemmaCurve::q1_of(double q2) const { return antiderivative(q2) + eta_; }

double PaLemmaCurve::slope(double q2) const {
  const Mat2 m = mass_matrix(arm_, Vec2(0.0, q2));
  return -m(0, 1) / m(0, 0);
}

Vec2 PaLemmaCurve::ee_position(double q2) const {
  return core::ee_position(arm_, Vec2(q1_of(q2), q2));
}

Vec2 PaLemmaCurve::pa_jacobian(double q2) const {
  return core::pa_jacobian(arm_, Vec2(q1_of(q2), q2));
}

}  // namespace armada::core
