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
  // Arms whose joint 1 gets no torque (PA arms, and from its fault on a failed joint 1): the
  // largest change of the joint-1 momentum p1 = M11 q̇1 + M12 q̇2, which is conserved then
  // [kg m²/s]; nothing for an arm whose joint 1 is driven throughout.
  std::optional<double> joint1_momentum_drift;
};

// A sample of the run's course, kept about every 1 % of the run, for the verdict's trends.
struct TrendSample {
  double t_s = 0.0;
  double potential = 0.0;      // V
  double energy = 0.0;         // U = K_P V + kinetic (K_P: the arms' mean if they differ)
  double kinetic_j = 0.0;
  double max_error_m = 0.0;
  std::uint32_t revision = 0;
  std::vector<Vec2> q;         // per arm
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

  // For the verdict (core/verdict.hpp). Energy U = K_P V + kinetic, with the arms' mean K_P when
  // they differ (then it is not the paper's Lyapunov function, only a measure of the motion).
  double energy_initial = 0.0;     // U at the start of the last revision
  double energy_final = 0.0;
  double kinetic_final_j = 0.0;
  // The largest rise of U above its running minimum within a revision (a revision changes U by
  // definition): by how much, from the time of that minimum to the time of the peak.
  double energy_rise = 0.0;
  double energy_rise_from_s = 0.0;
  double energy_rise_to_s = 0.0;
  double energy_rise_base = 0.0;  // U at the start of the revision the rise happened in
  double energy_min_last = 0.0;   // the lowest U of the last revision (to tell a rise that stayed)
  // The energy balance of each period, an integration error: with the torque held over a period
  // and no other force doing work, the kinetic energy changes by exactly τᵀ(q(k+1) − q(k)). The
  // largest |ΔKE − τᵀΔq| over the run, per arm summed [J], and when.
  double energy_balance_error_j = 0.0;
  double energy_balance_error_at_s = 0.0;
  // A state not finite: from when. And the fastest joint of the run, and when.
  std::optional<double> diverged_at_s;
  double max_joint_speed_rad_s = 0.0;
  double max_joint_speed_at_s = 0.0;
  std::vector<TrendSample> trend;
};

// A joint faster than this at the end is no motion these arms can make (the paper's arms move at
// < 1 rad/s): the run has blown up.
inline constexpr double kDivergedSpeedRadS = 1e3;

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
  // The parts of observe(), in its order. A new revision closes the one before it: true then.
  bool start_revision_if_new(double t_s, const FormationRevision& formation);
  void track_errors(double t_s, const Eigen::VectorXd& errors, const FormationRevision& formation);
  // Each arm's joint range, lemma deviation and final values; the kinetic energy, summed [J].
  double track_arms(std::span<const ArmState> states, std::span<const Vec2> tau_applied,
                    const Eigen::VectorXd& p_world_ee);
  void track_energy(double t_s, double energy, double kinetic, bool new_revision);
  void track_energy_balance(double t_s, std::span<const ArmState> states, std::span<const Vec2> tau_applied);
  void track_divergence_and_momentum(double t_s, std::span<const ArmState> states);
  void track_monotonicity(double potential, double lyapunov, bool new_revision);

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
  double energy_kp_ = 0.0;               // K_P in U: the common one, or the mean
  double energy_min_ = 0.0;              // running minimum of U in this revision
  double energy_min_t_ = 0.0;
  double revision_energy_start_ = 0.0;
  std::vector<double> joint1_momentum_start_;  // per arm, once its joint 1 runs free
  std::vector<ArmState> last_states_;          // the previous step's, for the energy balance
  std::vector<Vec2> last_tau_;                 // the torques held over the previous period
  std::vector<double> last_kinetic_;
  std::vector<double> kinetic_now_;            // per arm, this step's
  std::vector<bool> joint1_free_;
  std::int64_t trend_every_ = 1;
};

}  // namespace armada::core
