#include "armada/core/closed_loop.hpp"

namespace armada::core {

ClosedLoop::ClosedLoop(const SystemSpec& spec)
    : spec_(spec),
      commands_(spec.arms, spec.network, spec.control_period_s),
      watchdog_(spec.arms, spec.faults.watchdog, spec.control_period_s),
      tau_applied_(spec.arms.size(), Vec2::Zero()),
      p_published_(Eigen::VectorXd::Zero(2 * spec.arm_count())) {
  for (const ArmSpec& arm : spec.arms) {
    neighbours_.push_back(all_neighbours(spec, arm.id));
    agents_.emplace_back(arm, spec.network, spec.control_period_s, neighbours_.back());
    if (const ActuatorFault* fault = spec.faults.actuator_fault(arm.id)) agents_.back().set_actuator_fault(*fault);
    states_.push_back(arm.initial);
  }
}

void ClosedLoop::compute_commands() {
  const std::size_t n = states_.size();
  for (std::size_t i = 0; i < n; ++i) {
    agents_[i].receive_state(step_, states_[i]);
    p_published_.segment<2>(2 * static_cast<Eigen::Index>(i)) = agents_[i].position(step_);
  }
  for (std::size_t i = 0; i < n; ++i) {
    for (std::uint32_t j : neighbours_[i]) {
      const auto from = static_cast<Eigen::Index>(spec_.index_of_id(j));
      agents_[i].receive_neighbour(j, step_, p_published_.segment<2>(2 * from));
    }
  }
  const FormationRevision& revision = formation();
  for (std::size_t i = 0; i < n; ++i) {
    const std::vector<IncidentEdge> edges = incident_edges(spec_, revision, spec_.arms[i].id);
    commands_.receive(i, step_, agents_[i].command(step_, edges));
    std::int64_t command_step = -1;
    const Vec2 tau = commands_.current(i, step_, 0, &command_step);
    tau_applied_[i] = physical_torque(spec_.arms[i], spec_.faults, time_s(),
                                      watchdog_.filter(i, step_, command_step, tau, states_[i]));
  }
}

std::vector<LinkStats> ClosedLoop::link_stats() const {
  std::vector<LinkStats> out;
  for (const AgentCore& a : agents_) {
    for (LinkStats& s : a.link_stats()) out.push_back(std::move(s));
  }
  for (LinkStats& s : commands_.link_stats()) out.push_back(std::move(s));
  return out;
}

std::uint64_t ClosedLoop::terms_dropped() const {
  std::uint64_t total = 0;
  for (const AgentCore& a : agents_) total += a.terms_dropped();
  return total;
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
  RunStats stats = monitor.finish();
  stats.links = loop.link_stats();
  stats.edge_terms_dropped = loop.terms_dropped();
  stats.watchdog = loop.watchdog_stats();
  return stats;
}

}  // namespace armada::core
