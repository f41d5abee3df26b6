// The distributed control law of Theorem 3.1, equation (10):
//   FA:  τ = −K_P Jᵀ(q) ê_i − K_D q̇
//   PA:  τ = [0, −K_P J̄ᵀ(q) ê_i − K_D q̇2]
// Everything an agent needs is here; the agent process runs exactly this code.
#pragma once

#include <optional>
#include <span>

#include "armada/core/arm.hpp"
#include "armada/core/formation.hpp"

namespace armada::core {

enum class Actuation { kFullyActuated, kPassiveActive };

struct Gains {
  double kp = 0.0;  // K_P, N m per (m³) of gradient: ê has units m³
  double kd = 0.0;  // K_D, N m s / rad
};

// Pure law: torque from the arm's own q, q̇ and its formation gradient ê_i.
[[nodiscard]] Vec2 control_torque(const ArmModel& arm, Actuation actuation, const Gains& gains,
                                  const Vec2& q, const Vec2& q_dot, const Vec2& grad_ee);

// One arm's controller as an agent holds it: its own model, type and gains, nothing of others.
// Without a joint-1 encoder (Remark 2.1) a PA arm rebuilds q1 from q2 through Lemma 2.1, which
// needs the initial joint position (the arm must have started at rest there).
class ArmController {
 public:
  ArmController(const ArmModel& arm, Actuation actuation, const Gains& gains,
                bool joint1_encoder, const Vec2& q_initial);

  // The joint position the law uses: measured, or q1 rebuilt from q2.
  [[nodiscard]] Vec2 joint_estimate(const Vec2& q_measured) const;
  // The end-effector position this agent publishes to its neighbours.
  [[nodiscard]] Vec2 ee_position(const Vec2& q_measured) const;
  [[nodiscard]] Vec2 torque(const Vec2& q_measured, const Vec2& q_dot_measured,
                            std::span<const NeighbourTerm> terms) const;

  [[nodiscard]] Actuation actuation() const { return actuation_; }
  [[nodiscard]] const ArmModel& arm() const { return arm_; }

 private:
  ArmModel arm_;
  Actuation actuation_;
  Gains gains_;
  std::optional<PaLemmaCurve> rebuilt_joint1_;
};

}  // namespace armada::core
