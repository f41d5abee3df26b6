// Planar two-link manipulator moving in a horizontal plane (no gravity), Section II of the paper:
//   M(q) q̈ + C(q, q̇) q̇ = τ,   x_world_ee = h(q) + p_world_base.
// Angles in rad, lengths in m, masses in kg, inertias in kg m², torques in N m.
// Free functions over a constant model, no hidden state, no allocation (Pinocchio style).
#pragma once

#include <Eigen/Core>

namespace armada::core {

using Vec2 = Eigen::Vector2d;
using Mat2 = Eigen::Matrix2d;

// Link j of the arm: m_j, I_j (about its centre of mass), L_j, l_j (joint j to COM).
struct LinkParams {
  double mass_kg = 0.0;
  double inertia_kg_m2 = 0.0;
  double length_m = 0.0;
  double com_distance_m = 0.0;
};

// The lumped inertia parameters of equation (2).
struct InertiaParams {
  double alpha1 = 0.0;  // m1 l1² + m2 L1² + I1
  double alpha2 = 0.0;  // m2 l2² + I2
  double alpha3 = 0.0;  // m2 L1 l2
};

struct ArmModel {
  LinkParams link1;
  LinkParams link2;
  Vec2 p_world_base = Vec2::Zero();

  [[nodiscard]] InertiaParams inertia() const;
};

// Mass matrix M(q); depends on q2 only.
[[nodiscard]] Mat2 mass_matrix(const ArmModel& arm, const Vec2& q);
// Coriolis/centrifugal matrix C(q, q̇) in the paper's factorisation (Ṁ − 2C skew-symmetric).
[[nodiscard]] Mat2 coriolis_matrix(const ArmModel& arm, const Vec2& q, const Vec2& q_dot);
// dM/dt along q̇, used to check property P2.
[[nodiscard]] Mat2 mass_matrix_rate(const ArmModel& arm, const Vec2& q, const Vec2& q_dot);
// q̈ = M⁻¹(τ − C q̇), the forward dynamics of equation (3).
[[nodiscard]] Vec2 forward_dynamics(const ArmModel& arm, const Vec2& q, const Vec2& q_dot,
                                    const Vec2& tau);

// h(q): end-effector relative to the base (the paper's x = 0 when the arm points along +y).
[[nodiscard]] Vec2 ee_offset(const ArmModel& arm, const Vec2& q);
// x = h(q) + base, end-effector in the world frame.
[[nodiscard]] Vec2 ee_position(const ArmModel& arm, const Vec2& q);
// J(q) = ∂h/∂q, equation (5).
[[nodiscard]] Mat2 jacobian(const ArmModel& arm, const Vec2& q);

// ---- Passive-active (PA) arm: joint 1 unactuated ----

// J̄(q) = J(q) [−M12/M11, 1]ᵀ, equation (8): ẋ = J̄ q̇2 when M11 q̇1 + M12 q̇2 = 0.
[[nodiscard]] Vec2 pa_jacobian(const ArmModel& arm, const Vec2& q);
// Joint-1 generalised momentum p1 = M11 q̇1 + M12 q̇2; conserved when τ1 = 0 (q1 is cyclic).
[[nodiscard]] double joint1_momentum(const ArmModel& arm, const Vec2& q, const Vec2& q_dot);

// Lemma 2.1: started at rest, q1 = f(q2) = −q2/2 − γ atan(ρ tan(q2/2)) − γ k π + η,
// with k the branch of q2 ∈ [−π + 2kπ, π + 2kπ]. Built once from the initial state.
class PaLemmaCurve {
 public:
  PaLemmaCurve(const ArmModel& arm, const Vec2& q_initial);

  // q1 on the curve for this q2 (any real q2: the branch term keeps f continuous).
  [[nodiscard]] double q1_of(double q2) const;
  // df/dq2 = −M12/M11 evaluated on the curve (independent of q1).
  [[nodiscard]] double slope(double q2) const;
  // h̄(q2) + base: the end-effector on the curve, equation (7).
  [[nodiscard]] Vec2 ee_position(double q2) const;
  // J̄ as a function of q2 only (Remark 2.1).
  [[nodiscard]] Vec2 pa_jacobian(double q2) const;

  [[nodiscard]] double gamma() const { return gamma_; }
  [[nodiscard]] double rho() const { return rho_; }
  [[nodiscard]] double eta() const { return eta_; }

 private:
  // −q2/2 − γ (atan(ρ tan(q2/2)) + k π): the continuous antiderivative of −M12/M11.
  [[nodiscard]] double antiderivative(double q2) const;

  ArmModel arm_;
  double gamma_;
  double rho_;
  double eta_;
};

}  // namespace armada::core
