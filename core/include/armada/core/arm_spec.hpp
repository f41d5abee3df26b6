// One arm of a scenario in core types: its model, actuation, gains and start. Apart from
// system.hpp so that what needs an arm alone (faults.cpp: the torque its joints receive) need
// not include the whole system, which includes faults.hpp.
#pragma once

#include <cstdint>

#include "armada/core/arm.hpp"
#include "armada/core/control.hpp"
#include "armada/core/integrator.hpp"

namespace armada::core {

struct ArmSpec {
  std::uint32_t id = 0;
  ArmModel model;
  Actuation actuation = Actuation::kFullyActuated;
  Gains gains;
  bool joint1_encoder = true;
  ArmState initial;
};

// The torque the physical joint receives: a PA arm's passive joint has no actuator.
[[nodiscard]] inline Vec2 applied_torque(Actuation actuation, const Vec2& tau_commanded) {
  if (actuation == Actuation::kPassiveActive) return Vec2(0.0, tau_commanded[1]);
  return tau_commanded;
}

}  // namespace armada::core
