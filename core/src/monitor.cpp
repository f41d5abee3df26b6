#include "armada/core/monitor.hpp"

#include <algorithm>
#include <cmath>

namespace armada::core {

namespace {
// Increases below this fraction of the run's first value are round-off, not growth.
constexpr double kMonotoneRelativeSlack = 1e-9;
}  // namespace

RunMonitor::RunMonitor(const SystemSpec& spec) : spec_(spec) {
  for (const ArmSpec& arm : spec.arms) {
    if (arm.actuation == Actuation::kPassiveActive) {
      lemma_curves_.emplace_back(PaLemmaCurve(arm.model, arm.initial.q));
    } else {
      lemma_curves_.emplace_back(std::nullopt);
    }
    ArmStats a;
    a.id = arm.id;
    stats_.arms.push_back(a);
  }
  if (!spec.arms.empty()) {
    const double kp = spec.arms.front().gains.kp;
    const bool equal = std::all_of(spec.arms.begin(), spec.arms.end(),
                                   [kp](const ArmSpec& a) { return a.gains.kp == kp; });
    if (equal) common_kp_ = kp;
  }
  stats_.lyapunov_applicable = common_kp_.has_value();
  for (const ArmSpec& arm : spec.arms) energy_kp_ += arm.gains.kp / static_cast<double>(spec.arms.size());
  if (common_kp_) energy_kp_ = *common_kp_;
  joint1_momentum_start_.assign(spec.arms.size(), 0.0);
  joint1_free_.assign(spec.arms.size(), false);
  trend_every_ = std::max<std::int64_t>(1, spec.step_count() / 100);
}

void RunMonitor::close_revision() {
  if (!have_revision_) return;
  current_.converged = all_below_;
  if (!all_below_) current_.settle_time_s.reset();
  current_.max_error_final_m = last_errors_.size() ? last_errors_.cwiseAbs().maxCoeff() : 0.0;
  stats_.revisions.push_back(current_);
}

bool RunMonitor::start_revision_if_new(double t_s, const FormationRevision& formation) {
  if (have_revision_ && formation.revision == current_.revision) return false;
  // Built once per revision: observe() runs every control step of the plant.
  graph_.emplace(spec_.arm_count(), formation.edges);
  close_revision();
  current_ = RevisionStats{};
  current_.revision = formation.revision;
  current_.t_start_s = t_s;
  have_revision_ = true;
  all_below_ = false;
  current_edges_ = formation.edges;
  return true;
}

void RunMonitor::track_errors(double t_s, const Eigen::VectorXd& errors, const FormationRevision& formation) {
  const bool below = errors.size() == 0 || errors.cwiseAbs().maxCoeff() < spec_.tolerance_m;
  if (below && !all_below_) current_.settle_time_s = t_s;
  all_below_ = below;
  last_errors_ = errors;
  last_distances_ = errors;
  for (std::size_t k = 0; k < formation.edges.size(); ++k) {
    last_distances_[static_cast<Eigen::Index>(k)] += formation.edges[k].distance_m;
  }
}

double RunMonitor::track_arms(std::span<const ArmState> states, std::span<const Vec2> tau_applied,
                              const Eigen::VectorXd& p_world_ee) {
  double kinetic = 0.0;
  kinetic_now_.resize(states.size());
  for (std::size_t i = 0; i < states.size(); ++i) {
    const ArmSpec& arm = spec_.arms[i];
    const ArmState& s = states[i];
    kinetic_now_[i] = 0.5 * s.q_dot.dot(mass_matrix(arm.model, s.q) * s.q_dot);
    kinetic += kinetic_now_[i];
    ArmStats& a = stats_.arms[i];
    a.final_state = s;
    a.p_world_ee_final = p_world_ee.segment<2>(2 * static_cast<Eigen::Index>(i));
    a.tau_final = tau_applied[i];
    a.q2_min_rad = std::min(a.q2_min_rad, s.q[1]);
    a.q2_max_rad = std::max(a.q2_max_rad, s.q[1]);
    if (lemma_curves_[i]) {
      const double deviation = std::abs(s.q[0] - lemma_curves_[i]->q1_of(s.q[1]));
      a.lemma_deviation_max_rad = std::max(a.lemma_deviation_max_rad.value_or(0.0), deviation);
    }
  }
  return kinetic;
}

void RunMonitor::track_energy(double t_s, double energy, double kinetic, bool new_revision) {
  if (new_revision || !have_previous_) {
    revision_energy_start_ = energy;
    energy_min_ = energy;
    energy_min_t_ = t_s;
    stats_.energy_initial = energy;
  }
  if (energy < energy_min_) {
    energy_min_ = energy;
    energy_min_t_ = t_s;
  } else if (energy - energy_min_ > stats_.energy_rise) {
    stats_.energy_rise = energy - energy_min_;
    stats_.energy_rise_from_s = energy_min_t_;
    stats_.energy_rise_to_s = t_s;
    stats_.energy_rise_base = revision_energy_start_;
  }
  stats_.energy_final = energy;
  stats_.energy_min_last = energy_min_;
  stats_.kinetic_final_j = kinetic;
}

void RunMonitor::track_energy_balance(double t_s, std::span<const ArmState> states, std::span<const Vec2> tau_applied) {
  if (!last_states_.empty()) {
    double imbalance = 0.0;
    for (std::size_t i = 0; i < states.size(); ++i) {
      const double work = last_tau_[i].dot(states[i].q - last_states_[i].q);
      imbalance += std::abs(kinetic_now_[i] - last_kinetic_[i] - work);
    }
    if (std::isfinite(imbalance) && imbalance > stats_.energy_balance_error_j) {
      stats_.energy_balance_error_j = imbalance;
      stats_.energy_balance_error_at_s = t_s;
    }
  }
  last_states_.assign(states.begin(), states.end());
  last_tau_.assign(tau_applied.begin(), tau_applied.end());
  last_kinetic_ = kinetic_now_;
}

void RunMonitor::track_divergence_and_momentum(double t_s, std::span<const ArmState> states) {
  for (std::size_t i = 0; i < states.size(); ++i) {
    const ArmState& s = states[i];
    const bool finite = s.q.allFinite() && s.q_dot.allFinite();
    if (!stats_.diverged_at_s && !finite) stats_.diverged_at_s = t_s;
    if (finite && s.q_dot.cwiseAbs().maxCoeff() > stats_.max_joint_speed_rad_s) {
      stats_.max_joint_speed_rad_s = s.q_dot.cwiseAbs().maxCoeff();
      stats_.max_joint_speed_at_s = t_s;
    }
    const ArmSpec& arm = spec_.arms[i];
    const bool free = arm.actuation == Actuation::kPassiveActive || spec_.faults.joint1_failed(arm.id, t_s);
    if (!free || !finite) continue;
    const double p1 = joint1_momentum(arm.model, s.q, s.q_dot);
    if (!joint1_free_[i]) {
      joint1_free_[i] = true;
      joint1_momentum_start_[i] = p1;
    }
    ArmStats& a = stats_.arms[i];
    a.joint1_momentum_drift = std::max(a.joint1_momentum_drift.value_or(0.0), std::abs(p1 - joint1_momentum_start_[i]));
  }
}

void RunMonitor::track_monotonicity(double potential, double lyapunov, bool new_revision) {
  if (!have_previous_) {
    stats_.potential_initial = potential;
    first_lyapunov_ = lyapunov;
  } else if (!new_revision) {
    // A new revision changes V by definition; monotonicity is judged within a revision.
    const double dv = potential - last_potential_;
    stats_.potential_max_increase = std::max(stats_.potential_max_increase, dv);
    if (dv > kMonotoneRelativeSlack * stats_.potential_initial) stats_.potential_monotone = false;
    if (common_kp_) {
      const double du = lyapunov - last_lyapunov_;
      stats_.lyapunov_max_increase = std::max(stats_.lyapunov_max_increase, du);
      if (du > kMonotoneRelativeSlack * first_lyapunov_) stats_.lyapunov_monotone = false;
    }
  }
}

void RunMonitor::observe(std::int64_t step, double t_s, std::span<const ArmState> states,
                         std::span<const Vec2> tau_applied, const Eigen::VectorXd& p_world_ee,
                         const FormationRevision& formation) {
  const bool new_revision = start_revision_if_new(t_s, formation);
  const Eigen::VectorXd errors = graph_->distance_errors(p_world_ee);
  track_errors(t_s, errors, formation);
  const double potential = graph_->potential(p_world_ee);
  const double kinetic = track_arms(states, tau_applied, p_world_ee);
  const double lyapunov = common_kp_ ? *common_kp_ * potential + kinetic : 0.0;
  // The verdict's energy: its rise above the running minimum, within a revision.
  const double energy = energy_kp_ * potential + kinetic;
  track_energy(t_s, energy, kinetic, new_revision);
  // The energy balance of the period that just ended (the physical torque was held over it).
  track_energy_balance(t_s, states, tau_applied);
  // Divergence and the conserved joint-1 momentum of arms whose joint 1 runs free.
  track_divergence_and_momentum(t_s, states);
  if (step % trend_every_ == 0 || step == spec_.step_count()) {
    TrendSample sample{.t_s = t_s,
                       .potential = potential,
                       .energy = energy,
                       .kinetic_j = kinetic,
                       .max_error_m = errors.size() ? errors.cwiseAbs().maxCoeff() : 0.0,
                       .revision = formation.revision,
                       .q = {}};
    for (const ArmState& s : states) sample.q.push_back(s.q);
    stats_.trend.push_back(std::move(sample));
  }
  track_monotonicity(potential, lyapunov, new_revision);
  have_previous_ = true;
  last_potential_ = potential;
  last_lyapunov_ = lyapunov;
  stats_.potential_final = potential;
  stats_.steps = step + 1;
  stats_.duration_s = t_s;
}

RunStats RunMonitor::finish() const {
  RunMonitor copy = *this;
  copy.close_revision();
  RunStats out = copy.stats_;
  if (!out.revisions.empty()) {
    const RevisionStats& last = out.revisions.back();
    out.converged = last.converged;
    out.settle_time_s = last.settle_time_s;
    out.max_distance_error_m = last.max_error_final_m;
  }
  for (std::size_t k = 0; k < current_edges_.size(); ++k) {
    out.edges.push_back(EdgeStats{.edge = current_edges_[k],
                                  .distance_final_m = last_distances_[static_cast<Eigen::Index>(k)],
                                  .error_final_m = last_errors_[static_cast<Eigen::Index>(k)]});
  }
  return out;
}

}  // namespace armada::core
