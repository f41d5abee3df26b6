#include "armada/core/closed_loop.hpp"

namespace armada::core {

ClosedLoop::ClosedLoop(const SystemSpec& spec)
    : spec_(spec),
      tau_applied_(spec.arms.size(), Vec2::Zero()),
      p_published_(Eigen::VectorXd::Zero(2 * spec.arm_count())) {
  for (const ArmSpec& arm : spec.arms) {
    controllers_.emplace_back(arm.model, arm.actuation, arm.gains, arm.joint1_encoder,
                              arm.initial.q);
    states_.push_back(arm.initial);
  }
}

void ClosedLoop::compute_commands() {
  for (std::size_t i = 0; i < states_.size(); ++i) {
    p_published_.segment<2>(2 * static_cast<Eigen::Index>(i)) =
        controllers_[i].ee_position(states_[i].q);
  }
  const Formation graph(spec_.arm_count(), formation().edges);
  for (std::size_t i = 0; i < states_.size(); ++i) {
    const std::vector<NeighbourTerm> terms =
        graph.neighbour_terms(static_cast<int>(i), p_published_);
    const Vec2 tau = controllers_[i].torque(states_[i].q, states_[i].q_dot, terms);
    tau_applied_[i] = applied_torque(spec_.arms[i].actuation, tau);
  }
}

void ClosedLoop::advance() {
  for (std::size_t i = 0; i < states_.size(); ++i) {
    states_[i] = integrate(spec_.arms[i].model, states_[i], tau_applied_[i], spec_.control_period_s,
                           spec_.substeps, spec_.integrator);
  }
  ++step_;
}

Eigen::VectorXd ClosedLoop::p_world_true() const {
  Eigen::VectorXd p(2 * spec_.arm_count());
  for (std::size_t i = 0; i < states_.size(); ++i) {
    p.segment<2>(2 * static_cast<Eigen::Index>(i)) = ee_position(spec_.arms[i].model, states_[i].q);
  }
  return p;
}

RunStats simulate(const SystemSpec& spec, const std::function<void(const ClosedLoop&)>& on_sample) {
  ClosedLoop loop(spec);
  RunMonitor monitor(spec);
  const std::int64_t steps = spec.step_count();
  for (std::int64_t k = 0; k <= steps; ++k) {
    loop.compute_commands();
    monitor.observe(k, loop.time_s(), loop.states(), loop.tau_applied(), loop.p_world_true(),
                    loop.formation());
    if (on_sample) on_sample(loop);
    if (k < steps) loop.advance();
  }
  return monitor.finish();
}

}  // namespace armada::core
