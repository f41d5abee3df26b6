#include "armada/core/control.hpp"

namespace armada::core {

Vec2 control_torque(const ArmModel& arm, Actuation actuation, const Gains& gains, const Vec2& q,
                    const Vec2& q_dot, const Vec2& grad_ee) {
  if (actuation == Actuation::kFullyActuated) {
    return -gains.kp * jacobian(arm, q).transpose() * grad_ee - gains.kd * q_dot;
  }
  const double tau2 = -gains.kp * pa_jacobian(arm, q).dot(grad_ee) - gains.kd * q_dot[1];
  return Vec2(0.0, tau2);
}

ArmController::ArmController(const ArmModel& arm, Actuation actuation, const Gains& gains,
                             bool joint1_encoder, const Vec2& q_initial)
    : arm_(arm), actuation_(actuation), gains_(gains) {
  if (actuation == Actuation::kPassiveActive && !joint1_encoder) {
    rebuilt_joint1_.emplace(arm, q_initial);
  }
}

Vec2 ArmController::joint_estimate(const Vec2& q_measured) const {
  if (!rebuilt_joint1_) return q_measured;
  return Vec2(rebuilt_joint1_->q1_of(q_measured[1]), q_measured[1]);
}

Vec2 ArmController::ee_position(const Vec2& q_measured) const {
  return core::ee_position(arm_, joint_estimate(q_measured));
}

Vec2 ArmController::torque(const Vec2& q_measured, const Vec2& q_dot_measured,
                           std::span<const NeighbourTerm> terms) const {
  const Vec2 q = joint_estimate(q_measured);
  const Vec2 grad = local_gradient(core::ee_position(arm_, q), terms);
  return control_torque(arm_, actuation_, gains_, q, q_dot_measured, grad);
}

}  // namespace armada::core
