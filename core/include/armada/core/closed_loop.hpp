// The whole closed loop in one process: the reference the distributed system must equal.
// One step k, in the order the distributed lockstep run follows:
//   1. the plant sends q_i(k), q̇_i(k) to each agent (through the emulated plant → agent link);
//   2. each agent publishes x_i(k) from the newest state it has, to its neighbours (links j → i);
//   3. each agent computes τ_i(k) from what it has and sends it (agent → plant link);
//   4. the plant applies the newest command it has, through its watchdog (a command too old is
//      replaced by a safe torque; passive and failed joints get 0), and integrates [t_k, t_k+1]
//      with it held.
// With ideal links every message is delivered in its own step, which is the paper's loop.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "armada/core/agent_core.hpp"
#include "armada/core/monitor.hpp"
#include "armada/core/plant_core.hpp"
#include "armada/core/system.hpp"

namespace armada::core {

class ClosedLoop {
 public:
  explicit ClosedLoop(const SystemSpec& spec);

  // Computes positions and torques for the current step (once; again only after advance()).
  void compute_commands();
  // Integrates one control period with the computed torques.
  void advance();

  [[nodiscard]] std::int64_t step() const { return plant_.step(); }
  [[nodiscard]] double time_s() const { return plant_.time_s(); }
  [[nodiscard]] const std::vector<ArmState>& states() const { return plant_.states(); }
  [[nodiscard]] const std::vector<Vec2>& tau_applied() const { return plant_.tau_applied(); }
  // What each agent commanded this step (before the plant's watchdog and the passive joint).
  [[nodiscard]] const std::vector<Vec2>& tau_commanded() const { return tau_commanded_; }
  // End-effector positions the agents published this step (stacked).
  [[nodiscard]] const Eigen::VectorXd& p_world_published() const { return p_published_; }
  // True end-effector positions from the plant's state (stacked).
  [[nodiscard]] Eigen::VectorXd p_world_true() const { return plant_.p_world(); }
  [[nodiscard]] const FormationRevision& formation() const { return spec_.revision_at(time_s()); }
  // Every emulated link's statistics (plant → agent, neighbour, agent → plant).
  [[nodiscard]] std::vector<LinkStats> link_stats() const;
  [[nodiscard]] std::uint64_t terms_dropped() const;
  [[nodiscard]] const AgentCore& agent(std::size_t i) const { return agents_[i]; }
  [[nodiscard]] const std::vector<WatchdogStats>& watchdog_stats() const { return plant_.watchdog_stats(); }

 private:
  const SystemSpec& spec_;
  std::vector<AgentCore> agents_;
  PlantCore plant_;  // the same step logic armada-plant runs
  std::vector<std::vector<std::uint32_t>> neighbours_;
  Eigen::VectorXd p_published_;
  std::vector<Vec2> tau_commanded_;
  bool computed_ = false;  // compute_commands() ran for this step
};

// Runs spec.step_count() periods and returns the monitor's statistics. `on_sample` sees the loop
// after the commands of each step are computed (steps 0..K, the last one is not integrated).
[[nodiscard]] RunStats simulate(const SystemSpec& spec,
                                const std::function<void(const ClosedLoop&)>& on_sample = {});

}  // namespace armada::core
