#include "armada/core/delay_analysis.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <random>

#include <Eigen/Eigenvalues>

#include "armada/core/agent_core.hpp"
#include "armada/core/analysis.hpp"
#include "armada/core/closed_loop.hpp"

namespace armada::core {

namespace {
// Central differences of O(1) smooth maps: truncation ~h², round-off ~1e-16/h; 1e-6 balances.
constexpr double kFdStep = 1e-6;
// Structural modes sit at 1 up to finite-difference error (~1e-9 here); the slowest genuine
// mode of the paper's cases is 2e-5 away from 1 at 1 ms, so 1e-6 separates the two.
constexpr double kStructuralThreshold = 1e-6;
}  // namespace

struct DelayAnalysis::Blocks {
  Eigen::MatrixXd a;   // 4N × 4N: ∂Φ/∂x
  Eigen::MatrixXd b;   // 4N × 2N: ∂Φ/∂u (applied torque, passive joints masked)
  Eigen::MatrixXd kx;  // 2N × 4N: ∂u/∂x through the arm's own joints and own position
  Eigen::MatrixXd kp;  // 2N × 2N: ∂u/∂p through the neighbours' published positions
  Eigen::MatrixXd c;   // 2N × 4N: ∂p/∂x, the published end-effector positions
};

DelayAnalysis::DelayAnalysis(const SystemSpec& spec, std::vector<Vec2> q_equilibrium)
    : spec_(spec), q_eq_(std::move(q_equilibrium)) {}

DelayAnalysis::Blocks DelayAnalysis::linearise(double period_s) const {
  const int n = spec_.arm_count();
  Blocks blk{Eigen::MatrixXd::Zero(4 * n, 4 * n), Eigen::MatrixXd::Zero(4 * n, 2 * n),
             Eigen::MatrixXd::Zero(2 * n, 4 * n), Eigen::MatrixXd::Zero(2 * n, 2 * n),
             Eigen::MatrixXd::Zero(2 * n, 4 * n)};
  const FormationRevision& revision = spec_.formations.front();
  std::vector<ArmController> controllers;
  for (const ArmSpec& arm : spec_.arms) {
    controllers.emplace_back(arm.model, arm.actuation, arm.gains, arm.joint1_encoder, arm.initial.q);
  }
  std::vector<Vec2> p_eq;
  for (int i = 0; i < n; ++i) p_eq.push_back(controllers[static_cast<std::size_t>(i)].ee_position(q_eq_[static_cast<std::size_t>(i)]));

  auto torque = [&](int i, const Vec2& q, const Vec2& q_dot, const std::vector<Vec2>& p_neighbours) {
    const std::vector<IncidentEdge> edges = incident_edges(spec_, revision, spec_.arms[static_cast<std::size_t>(i)].id);
    std::vector<NeighbourTerm> terms;
    for (const IncidentEdge& e : edges) {
      terms.push_back({p_neighbours[static_cast<std::size_t>(spec_.index_of_id(e.neighbour))], e.distance_m});
    }
    return applied_torque(spec_.arms[static_cast<std::size_t>(i)].actuation,
                          controllers[static_cast<std::size_t>(i)].torque(q, q_dot, terms));
  };

  for (int i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const ArmSpec& arm = spec_.arms[ui];
    const Vec2 q0 = q_eq_[ui];
    auto step = [&](const Eigen::Vector4d& x, const Vec2& u) {
      const ArmState s = integrate(arm.model, ArmState{x.head<2>(), x.tail<2>()}, applied_torque(arm.actuation, u),
                                   period_s, spec_.substeps, spec_.integrator);
      Eigen::Vector4d out;
      out << s.q, s.q_dot;
      return out;
    };
    Eigen::Vector4d x0;
    x0 << q0, Vec2::Zero();
    for (int c = 0; c < 4; ++c) {
      Eigen::Vector4d dx = Eigen::Vector4d::Zero();
      dx[c] = kFdStep;
      blk.a.block<4, 1>(4 * i, 4 * i + c) = (step(x0 + dx, Vec2::Zero()) - step(x0 - dx, Vec2::Zero())) / (2 * kFdStep);
      if (c < 2) {
        Vec2 du = Vec2::Zero();
        du[c] = kFdStep;
        blk.b.block<4, 1>(4 * i, 2 * i + c) = (step(x0, du) - step(x0, -du)) / (2 * kFdStep);
      }
      // Own state → own torque (the agent's own published position moves with it, so the
      // gradient sees it too) and → published position.
      const Vec2 dq = c < 2 ? Vec2(dx.head<2>()) : Vec2(Vec2::Zero());
      const Vec2 dqd = c >= 2 ? Vec2(dx.tail<2>()) : Vec2(Vec2::Zero());
      blk.kx.block<2, 1>(2 * i, 4 * i + c) = (torque(i, q0 + dq, dqd, p_eq) - torque(i, q0 - dq, -dqd, p_eq)) / (2 * kFdStep);
      blk.c.block<2, 1>(2 * i, 4 * i + c) =
          (controllers[ui].ee_position(q0 + dq) - controllers[ui].ee_position(q0 - dq)) / (2 * kFdStep);
    }
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      for (int c = 0; c < 2; ++c) {
        std::vector<Vec2> plus = p_eq, minus = p_eq;
        plus[static_cast<std::size_t>(j)][c] += kFdStep;
        minus[static_cast<std::size_t>(j)][c] -= kFdStep;
        blk.kp.block<2, 1>(2 * i, 2 * j + c) =
            (torque(i, q0, Vec2::Zero(), plus) - torque(i, q0, Vec2::Zero(), minus)) / (2 * kFdStep);
      }
    }
  }
  return blk;
}

DelayStability DelayAnalysis::evaluate(double period_s, int own_delay, int neighbour_delay) const {
  const Blocks blk = linearise(period_s);
  const int nx = 4 * spec_.arm_count();
  const int np = 2 * spec_.arm_count();
  const int dim = nx * (own_delay + 1) + np * neighbour_delay;
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(dim, dim);
  auto x_block = [&](int lag) { return nx * lag; };                   // x(k − lag), lag ≤ own_delay
  auto p_block = [&](int extra) { return nx * (own_delay + 1) + np * (extra - 1); };  // p(k − own − extra)
  // x(k+1) = A x(k) + B (Kx x(k − d) + Kp p(k − d − d_nb)).
  m.block(0, 0, nx, nx) += blk.a;
  m.block(0, x_block(own_delay), nx, nx) += blk.b * blk.kx;
  if (neighbour_delay == 0) {
    m.block(0, x_block(own_delay), nx, nx) += blk.b * blk.kp * blk.c;
  } else {
    m.block(0, p_block(neighbour_delay), nx, np) += blk.b * blk.kp;
  }
  for (int lag = 1; lag <= own_delay; ++lag) {
    m.block(x_block(lag), x_block(lag - 1), nx, nx) = Eigen::MatrixXd::Identity(nx, nx);
  }
  if (neighbour_delay > 0) {
    // p(k + 1 − d − 1) = C x(k − d), then the neighbour buffer shifts.
    m.block(p_block(1), x_block(own_delay), np, nx) = blk.c;
    for (int extra = 2; extra <= neighbour_delay; ++extra) {
      m.block(p_block(extra), p_block(extra - 1), np, np) = Eigen::MatrixXd::Identity(np, np);
    }
  }
  const Eigen::EigenSolver<Eigen::MatrixXd> solver(m, false);
  DelayStability out;
  out.dimension = dim;
  for (Eigen::Index i = 0; i < solver.eigenvalues().size(); ++i) {
    const std::complex<double> lambda = solver.eigenvalues()[i];
    if (std::abs(lambda - 1.0) < kStructuralThreshold) {
      ++out.structural_modes;
    } else {
      out.spectral_radius = std::max(out.spectral_radius, std::abs(lambda));
    }
  }
  return out;
}

int DelayAnalysis::critical_own_delay(double period_s, int max_steps) const {
  for (int d = 0; d <= max_steps; ++d) {
    if (!evaluate(period_s, d, 0).stable()) return d;
  }
  return max_steps + 1;
}

int DelayAnalysis::critical_neighbour_delay(double period_s, int max_steps) const {
  // Stability is assumed to be lost once and for all as the delay grows (checked by the scan
  // in tests); bisection keeps large delays affordable.
  if (evaluate(period_s, 0, max_steps).stable()) return max_steps + 1;
  int stable = 0, unstable = max_steps;
  if (!evaluate(period_s, 0, 0).stable()) return 0;
  while (unstable - stable > 1) {
    const int mid = (stable + unstable) / 2;
    (evaluate(period_s, 0, mid).stable() ? stable : unstable) = mid;
  }
  return unstable;
}

double DelayAnalysis::critical_period(double max_period_s) const {
  double lo = spec_.control_period_s;
  double hi = max_period_s;
  if (!evaluate(lo, 0, 0).stable()) {
    // Already unstable at the scenario's period: search downwards.
    hi = lo;
    lo = lo / 16.0;
    if (!evaluate(lo, 0, 0).stable()) return lo;
  } else if (evaluate(hi, 0, 0).stable()) {
    return hi;
  }
  while (hi - lo > 1e-3 * lo) {
    const double mid = 0.5 * (lo + hi);
    (evaluate(mid, 0, 0).stable() ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

SettledStability settled_stability(const SystemSpec& spec, int motion_points) {
  SystemSpec fine = spec;
  fine.control_period_s = spec.control_period_s / 10;
  // At most 10^6 fine steps (seconds of CPU): a run that has not settled by then says so.
  fine.duration_s = std::min(spec.duration_s, 1e6 * fine.control_period_s);
  const RunStats run = simulate(fine);
  SettledStability out;
  out.fine_run_converged = run.converged;
  for (const ArmStats& arm : run.arms) out.q_settled.push_back(arm.final_state.q);
  const DelayAnalysis settled(spec, out.q_settled);
  out.spectral_radius = settled.evaluate(spec.control_period_s, 0, 0).spectral_radius;
  out.critical_period_s = settled.critical_period(16.0 * spec.control_period_s);
  if (motion_points > 0 && !run.trend.empty()) {
    const std::size_t every = std::max<std::size_t>(1, run.trend.size() / static_cast<std::size_t>(motion_points));
    for (std::size_t i = 0; i < run.trend.size(); i += every) {
      const DelayAnalysis at(spec, run.trend[i].q);
      out.along_motion.push_back({.t_s = run.trend[i].t_s,
                                  .spectral_radius = at.evaluate(spec.control_period_s, 0, 0).spectral_radius,
                                  .critical_period_s = at.critical_period(16.0 * spec.control_period_s)});
    }
  }
  return out;
}

std::vector<PointStability> equilibrium_set_stability(const SystemSpec& spec, const std::vector<Vec2>& q_settled,
                                                      int samples, unsigned seed) {
  std::vector<PointStability> out;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> offset(-0.2, 0.2);
  const std::vector<Edge>& edges = spec.formations.back().edges;
  for (int s = 0; s < samples; ++s) {
    SystemSpec moved = spec;
    for (std::size_t i = 0; i < moved.arms.size(); ++i) {
      ArmSpec& arm = moved.arms[i];
      if (arm.actuation == Actuation::kPassiveActive) {
        const PaLemmaCurve curve(spec.arms[i].model, spec.arms[i].initial.q);  // the run's own curve
        const double q2 = q_settled[i][1] + offset(rng);
        arm.initial.q = Vec2(curve.q1_of(q2), q2);
      } else {
        arm.initial.q = q_settled[i] + Vec2(offset(rng), offset(rng));
      }
    }
    const ReachResult reach = find_reachable_configuration(moved, edges, 0.1 * spec.tolerance_m, seed + static_cast<unsigned>(s));
    if (!reach.reachable) continue;
    const DelayAnalysis at(spec, reach.q_solution);
    out.push_back({.t_s = 0.0,
                   .spectral_radius = at.evaluate(spec.control_period_s, 0, 0).spectral_radius,
                   .critical_period_s = at.critical_period(16.0 * spec.control_period_s)});
  }
  return out;
}

}  // namespace armada::core
