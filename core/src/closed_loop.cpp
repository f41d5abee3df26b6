#include "armada/core/closed_loop.hpp"

namespace armada::core {

ClosedLoop::ClosedLoop(const SystemSpec& spec)
    : spec_(spec),
      plant_(spec),
      p_published_(Eigen::VectorXd::Zero(2 * spec.arm_count())),
      tau_commanded_(spec.arms.size(), Vec2::Zero()) {
  for (const ArmSpec& arm : spec.arms) {
    neighbours_.push_back(all_neighbours(spec, arm.id));
    agents_.emplace_back(arm, spec.network, spec.control_period_s, neighbours_.back());
    if (const ActuatorFault* fault = spec.faults.actuator_fault(arm.id)) agents_.back().set_actuator_fault(*fault);
  }
  plant_.begin_step(0);
}

void ClosedLoop::compute_commands() {
  if (computed_) return;
  computed_ = true;
  const std::int64_t k = plant_.step();
  const std::size_t n = agents_.size();
  for (std::size_t i = 0; i < n; ++i) {
    agents_[i].receive_state(k, plant_.states()[i]);
    p_published_.segment<2>(2 * static_cast<Eigen::Index>(i)) = agents_[i].position(k);
  }
  for (std::size_t i = 0; i < n; ++i) {
    for (std::uint32_t j : neighbours_[i]) {
      const auto from = static_cast<Eigen::Index>(spec_.index_of_id(j));
      agents_[i].receive_neighbour(j, k, p_published_.segment<2>(2 * from));
    }
  }
  const FormationRevision& revision = formation();
  for (std::size_t i = 0; i < n; ++i) {
    const std::vector<IncidentEdge> edges = incident_edges(spec_, revision, spec_.arms[i].id);
    tau_commanded_[i] = agents_[i].command(k, edges);
    (void)plant_.receive_command(i, k, tau_commanded_[i]);
  }
  plant_.apply();
}

std::vector<LinkStats> ClosedLoop::link_stats() const {
  std::vector<LinkStats> out;
  for (const AgentCore& a : agents_) {
    for (LinkStats& s : a.link_stats()) out.push_back(std::move(s));
  }
  for (LinkStats& s : plant_.link_stats()) out.push_back(std::move(s));
  return out;
}

std::uint64_t ClosedLoop::terms_dropped() const {
  std::uint64_t total = 0;
  for (const AgentCore& a : agents_) total += a.terms_dropped();
  return total;
}

void ClosedLoop::advance() {
  compute_commands();
  plant_.advance();
  plant_.begin_step(plant_.step());
  computed_ = false;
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
