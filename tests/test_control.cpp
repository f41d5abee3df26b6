// The control law of Theorem 3.1, equation (10), on its own: what each term does, the PA arm's
// passive joint, and the controller's joint-1 estimate from the lemma (Remark 2.1).
#include <array>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "armada/core/control.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

using test::paper_arm;

constexpr Gains kGains{.kp = 2.0, .kd = 3.0};
// The law is a handful of products of O(1) numbers: rounding is ~1e-15; 1e-12 only absorbs it.
constexpr double kRounding = 1e-12;

TEST(ControlLaw, AFullyActuatedTorqueDescendsTheFormationPotentialAndDampsTheJoints) {
  const ArmModel arm = paper_arm();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Vec2 q(u(rng), u(rng)), q_dot(u(rng), u(rng)), grad(u(rng), u(rng));
    // Potential only: the end-effector is pushed against the gradient, ê·J τ = −K_P ‖Jᵀ ê‖².
    const Vec2 spring = control_torque(arm, Actuation::kFullyActuated, kGains, q, Vec2::Zero(), grad);
    const Mat2 j = jacobian(arm, q);
    EXPECT_NEAR(grad.dot(j * spring), -kGains.kp * (j.transpose() * grad).squaredNorm(), kRounding);
    // Damping only: power −K_D ‖q̇‖², never positive.
    const Vec2 damper = control_torque(arm, Actuation::kFullyActuated, kGains, q, q_dot, Vec2::Zero());
    EXPECT_NEAR(q_dot.dot(damper), -kGains.kd * q_dot.squaredNorm(), kRounding);
    // The law is the sum of the two.
    const Vec2 both = control_torque(arm, Actuation::kFullyActuated, kGains, q, q_dot, grad);
    EXPECT_NEAR((both - spring - damper).norm(), 0.0, kRounding);
  }
}

TEST(ControlLaw, APassiveActiveArmGetsNoJoint1TorqueAndActsAlongItsLemmaCurve) {
  const ArmModel arm = paper_arm();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Vec2 q(u(rng), u(rng)), q_dot(u(rng), u(rng)), grad(u(rng), u(rng));
    const Vec2 tau = control_torque(arm, Actuation::kPassiveActive, kGains, q, q_dot, grad);
    EXPECT_EQ(tau[0], 0.0);  // exactly: joint 1 has no actuator
    // τ2 = −K_P J̄ᵀ ê − K_D q̇2: the end-effector moves along J̄ as q2 turns (equation (8)).
    EXPECT_NEAR(tau[1], -kGains.kp * pa_jacobian(arm, q).dot(grad) - kGains.kd * q_dot[1], kRounding);
    // Nothing of q̇1 enters: the passive joint is not damped by the law.
    const Vec2 other_q1_dot(q_dot[0] + 1.0, q_dot[1]);
    EXPECT_EQ(control_torque(arm, Actuation::kPassiveActive, kGains, q, other_q1_dot, grad), tau);
  }
}

// Without a joint-1 encoder the controller rebuilds q1 from q2 (Lemma 2.1) and runs the law
// there: a wrong measured q1 changes nothing; with an encoder it is used as measured.
TEST(ArmController, WithoutAnEncoderJoint1IsRebuiltFromJoint2) {
  const ArmModel arm = paper_arm(Vec2(0.0, 3.0));
  const Vec2 q0 = test::paper_q4_initial();
  const ArmController blind(arm, Actuation::kPassiveActive, kGains, /*joint1_encoder=*/false, q0);
  const ArmController seeing(arm, Actuation::kPassiveActive, kGains, /*joint1_encoder=*/true, q0);
  const PaLemmaCurve curve(arm, q0);
  const std::array<NeighbourTerm, 1> terms{NeighbourTerm{.p_world_neighbour = Vec2(2.0, 1.0), .distance_m = 1.5}};
  for (const double q2 : {-1.0, -0.3, 0.4, 1.2}) {
    const Vec2 measured(123.0, q2);  // joint 1's reading is garbage: no encoder
    const Vec2 on_curve(curve.q1_of(q2), q2);
    EXPECT_EQ(blind.joint_estimate(measured), on_curve);
    EXPECT_EQ(seeing.joint_estimate(measured), measured);
    const Vec2 q_dot(0.0, 0.5);
    const Vec2 grad = local_gradient(ee_position(arm, on_curve), terms);
    EXPECT_EQ(blind.torque(measured, q_dot, terms),
              control_torque(arm, Actuation::kPassiveActive, kGains, on_curve, q_dot, grad));
    EXPECT_EQ(blind.ee_position(measured), ee_position(arm, on_curve));
  }
}

}  // namespace
}  // namespace armada::core
