// Watches a run step by step and keeps what its summary reports: convergence and settle time per
// formation revision, joint ranges, each PA arm's distance from its lemma curve, and whether the
// potential V and the Lyapunov function U = K_P V + ½ Σ q̇ᵀ M q̇ kept decreasing.
// Used unchanged by the in-process simulator and by the plant process.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <vector>

#include "armada/core/network.hpp"
#include "armada/core/system.hpp"

namespace armada::core {

struct ArmStats {
  std::uint32_t id = 0;
  ArmState final_state;
  Vec2 p_world_ee_final = Vec2::Zero();
  Vec2 tau_final = Vec2::Zero();
  double q2_min_rad = std::numeric_limits<double>::infinity();
  double q2_max_rad = -std::numeric_limits<double>::infinity();
  // PA arms only: max |q1 − f(q2)| over the run (Lemma 2.1 says 0 up to integration error).
  std::optional<double> lemma_deviation_max_rad;
};

struct EdgeStats {
  Edge edge;  // arm indices
  double distance_final_m = 0.0;
  double error_final_m = 0.0;  // ‖z_k‖ − d_k
};

struct RevisionStats {
  std::uint32_t revision = 0;
  double t_start_s = 0.0;
  bool converged = false;
  // First time from which every distance error stayed below the tolerance until the revision
  // ended (absolute run time); empty when that never happened.
  std::optional<double> settle_time_s;
  double max_error_final_m = 0.0;
};

struct RunStats {
  std::int64_t steps = 0;
  double duration_s = 0.0;
  bool converged = false;
  std::optional<double> settle_time_s;
  double max_distance_error_m = 0.0;  // at the end, over all edges of the last revision
  double potential_initial = 0.0;
  double potential_final = 0.0;
  bool potential_monotone = true;
  double potential_max_increase = 0.0;
  bool lyapunov_applicable = false;  // U is the paper's Lyapunov function only for equal K_P
  bool lyapunov_monotone = true;
  double lyapunov_max_increase = 0.0;
  std::vector<ArmStats> arms;
  std::vector<EdgeStats> edges;
  std::vector<RevisionStats> revisions;
  // Filled by whoever emulates the links (the simulator; the distributed run merges its own).
  std::vector<LinkStats> links;
  std::uint64_t edge_terms_dropped = 0;
  std::vector<WatchdogStats> watchdog;  // per arm, filled by whoever runs the plant
};

class RunMonitor {
 public:
  explicit RunMonitor(const SystemSpec& spec);

  // One sample at the start of a control period: states, the torques applied over it, true
  // end-effector positions (stacked), and the formation revision in force.
  void observe(std::int64_t step, double t_s, std::span<const ArmState> states,
               std::span<const Vec2> tau_applied, const Eigen::VectorXd& p_world_ee,
               const FormationRevision& formation);

  [[nodiscard]] RunStats finish() const;

 private:
  void close_revision();

  const SystemSpec& spec_;
  std::vector<std::optional<PaLemmaCurve>> lemma_curves_;
  std::optional<double> common_kp_;
  RunStats stats_;
  RevisionStats current_;
  bool have_revision_ = false;
  double last_potential_ = 0.0;
  double last_lyapunov_ = 0.0;
  double first_lyapunov_ = 0.0;
  bool have_previous_ = false;
  bool all_below_ = false;
  std::vector<Edge> current_edges_;
  std::optional<Formation> graph_;  // of the current revision
  Eigen::VectorXd last_distances_;
  Eigen::VectorXd last_errors_;
};

}  // namespace armada::core
