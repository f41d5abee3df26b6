#include "armada/core/analysis.hpp"
#include "armada/core/format.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

namespace armada::core {

namespace {

double singular_product(const PaLemmaCurve& curve, double q2) {
  const Vec2 jbar = curve.pa_jacobian(q2);
  return jbar[0] * jbar[1];
}

struct ArmUnknowns {
  int offset = 0;  // first column in the stacked parameter vector
  int count = 0;   // 2 for FA, 1 for PA
};

}  // namespace

std::vector<double> pa_singular_points(const PaLemmaCurve& curve) {
  // A scan fine enough to separate roots (the product varies on the scale of the link angles),
  // then bisection to machine precision.
  constexpr int kScanPoints = 20000;
  const double lo = -std::numbers::pi;
  const double step = 2.0 * std::numbers::pi / kScanPoints;
  std::vector<double> roots;
  double a = lo + 0.5 * step;
  double fa = singular_product(curve, a);
  for (int i = 1; i < kScanPoints; ++i) {
    const double b = lo + (i + 0.5) * step;
    const double fb = singular_product(curve, b);
    if (fa == 0.0) {
      roots.push_back(a);
    } else if (fa * fb < 0.0) {
      double x0 = a;
      double x1 = b;
      double f0 = fa;
      for (int it = 0; it < 200 && x1 - x0 > 1e-15; ++it) {
        const double mid = 0.5 * (x0 + x1);
        const double fm = singular_product(curve, mid);
        if (f0 * fm <= 0.0) {
          x1 = mid;
        } else {
          x0 = mid;
          f0 = fm;
        }
      }
      roots.push_back(0.5 * (x0 + x1));
    }
    a = b;
    fa = fb;
  }
  return roots;
}

double fa_singularity_margin(const Vec2& q) { return std::abs(std::sin(q[1])); }

double pa_singularity_margin(const ArmModel& arm, const Vec2& q) {
  const Vec2 jbar = pa_jacobian(arm, q);
  const double norm2 = jbar.squaredNorm();
  if (norm2 == 0.0) return 0.0;
  return std::abs(jbar[0] * jbar[1]) / norm2;
}

Annulus workspace_annulus(const ArmModel& arm) {
  return Annulus{.r_min_m = std::abs(arm.link1.length_m - arm.link2.length_m),
                 .r_max_m = arm.link1.length_m + arm.link2.length_m};
}

ReachResult find_reachable_configuration(const SystemSpec& spec, const std::vector<Edge>& edges,
                                         double tolerance_m, unsigned seed,
                                         const std::vector<Vec2>& first_try) {
  ReachResult result;
  const int n = spec.arm_count();
  if (!first_try.empty() && first_try.size() != static_cast<std::size_t>(n)) {
    throw std::invalid_argument("find_reachable_configuration: first_try has " + std::to_string(first_try.size()) +
                                " joint pairs for " + std::to_string(n) + " arms");
  }

  // Necessary condition per edge: the distance lies between the closest and farthest points of
  // the two workspace annuli.
  for (const Edge& e : edges) {
    const ArmSpec& a = spec.arms[static_cast<std::size_t>(e.tail)];
    const ArmSpec& b = spec.arms[static_cast<std::size_t>(e.head)];
    const Annulus wa = workspace_annulus(a.model);
    const Annulus wb = workspace_annulus(b.model);
    const double base_gap = (a.model.p_world_base - b.model.p_world_base).norm();
    const double farthest = base_gap + wa.r_max_m + wb.r_max_m;
    const double closest =
        std::max({0.0, base_gap - wa.r_max_m - wb.r_max_m, wa.r_min_m - base_gap - wb.r_max_m,
                  wb.r_min_m - base_gap - wa.r_max_m});
    if (e.distance_m > farthest || e.distance_m < closest) {
      result.reason = "edge (" + std::to_string(a.id) + ", " + std::to_string(b.id) +
                      ") wants " + format_number(e.distance_m) +
                      " m but the two workspaces only allow " + format_number(closest) + " to " +
                      format_number(farthest) + " m";
      return result;
    }
  }

  std::vector<ArmUnknowns> unknowns;
  std::vector<std::optional<PaLemmaCurve>> curves;
  int total = 0;
  for (const ArmSpec& arm : spec.arms) {
    const bool pa = arm.actuation == Actuation::kPassiveActive;
    unknowns.push_back({total, pa ? 1 : 2});
    total += pa ? 1 : 2;
    if (pa) {
      curves.emplace_back(PaLemmaCurve(arm.model, arm.initial.q));
    } else {
      curves.emplace_back(std::nullopt);
    }
  }

  auto joints_of = [&](const Eigen::VectorXd& theta, int i) {
    const ArmUnknowns& u = unknowns[static_cast<std::size_t>(i)];
    if (curves[static_cast<std::size_t>(i)]) {
      const double q2 = theta[u.offset];
      return Vec2(curves[static_cast<std::size_t>(i)]->q1_of(q2), q2);
    }
    return Vec2(theta[u.offset], theta[u.offset + 1]);
  };
  auto positions_of = [&](const Eigen::VectorXd& theta) {
    Eigen::VectorXd p(2 * n);
    for (int i = 0; i < n; ++i) {
      p.segment<2>(2 * i) = ee_position(spec.arms[static_cast<std::size_t>(i)].model,
                                        joints_of(theta, i));
    }
    return p;
  };
  const Formation graph(n, edges);
  auto residual_of = [&](const Eigen::VectorXd& theta) { return graph.distance_errors(positions_of(theta)); };
  // Each edge's row has at most four entries (two arms, two joints each): sparse, so a search
  // over 1000 arms costs seconds where dense products and factorisations took minutes.
  auto jacobian_of = [&](const Eigen::VectorXd& theta) {
    const Eigen::VectorXd p = positions_of(theta);
    std::vector<Eigen::Triplet<double>> entries;
    entries.reserve(4 * edges.size());
    for (std::size_t k = 0; k < edges.size(); ++k) {
      const Vec2 z = p.segment<2>(2 * edges[k].tail) - p.segment<2>(2 * edges[k].head);
      const double len = std::max(z.norm(), 1e-12);
      const Vec2 dir = z / len;
      for (const auto& [arm, sign] : {std::pair{edges[k].tail, 1.0}, std::pair{edges[k].head, -1.0}}) {
        const ArmUnknowns& u = unknowns[static_cast<std::size_t>(arm)];
        const Vec2 q = joints_of(theta, arm);
        const ArmModel& model = spec.arms[static_cast<std::size_t>(arm)].model;
        const auto row = static_cast<Eigen::Index>(k);
        if (u.count == 1) {
          entries.emplace_back(row, u.offset, sign * dir.dot(pa_jacobian(model, q)));
        } else {
          const Eigen::RowVector2d d = sign * dir.transpose() * jacobian(model, q);
          entries.emplace_back(row, u.offset, d[0]);
          entries.emplace_back(row, u.offset + 1, d[1]);
        }
      }
    }
    Eigen::SparseMatrix<double> jac(static_cast<Eigen::Index>(edges.size()), total);
    jac.setFromTriplets(entries.begin(), entries.end());  // duplicates (none: an edge joins two arms) summed
    return jac;
  };

  auto unknowns_of = [&](auto joints_of_arm) {
    Eigen::VectorXd theta(total);
    for (int i = 0; i < n; ++i) {
      const ArmUnknowns& u = unknowns[static_cast<std::size_t>(i)];
      const Vec2 q = joints_of_arm(static_cast<std::size_t>(i));
      if (u.count == 1) {
        theta[u.offset] = q[1];
      } else {
        theta.segment<2>(u.offset) = q;
      }
    }
    return theta;
  };
  const Eigen::VectorXd start = unknowns_of([&](std::size_t i) { return spec.arms[i].initial.q; });

  // The Levenberg–Marquardt step: (JᵀJ + λ diag(JᵀJ)) δ = −g by Cholesky, or nothing when that is
  // not positive definite in floating point. Up to kDenseUpTo unknowns (32 FA arms) a dense
  // factorisation costs less than the sparse one, whose ordering and symbolic analysis are done
  // again for every factorisation (an unreachable 6-arm formation: 0.9 s under the fuzzer's
  // sanitizers, most of it in the sparse machinery); past it only the sparse one scales.
  constexpr Eigen::Index kDenseUpTo = 64;
  const bool dense = total <= kDenseUpTo;
  struct NormalEquations {
    Eigen::SparseMatrix<double> jtj;
    Eigen::MatrixXd jtj_dense;  // the same, when the step is solved densely
    Eigen::VectorXd g;          // Jᵀ r
  };
  auto normal_equations_at = [&](const Eigen::VectorXd& theta, const Eigen::VectorXd& r) {
    NormalEquations eq;
    const Eigen::SparseMatrix<double> jac = jacobian_of(theta);
    eq.jtj = jac.transpose() * jac;
    if (dense) eq.jtj_dense = Eigen::MatrixXd(eq.jtj);
    eq.g = jac.transpose() * r;
    return eq;
  };
  auto damped_step = [&](const NormalEquations& eq, double lambda) -> std::optional<Eigen::VectorXd> {
    if (dense) {
      Eigen::MatrixXd damped = eq.jtj_dense;
      for (Eigen::Index j = 0; j < total; ++j) damped(j, j) += lambda * std::max(eq.jtj_dense(j, j), 1e-9);
      const Eigen::LLT<Eigen::MatrixXd> factor(damped);
      if (factor.info() != Eigen::Success) return std::nullopt;
      return factor.solve(-eq.g);
    }
    Eigen::SparseMatrix<double> damped = eq.jtj;
    for (Eigen::Index j = 0; j < total; ++j) damped.coeffRef(j, j) += lambda * std::max(eq.jtj.coeff(j, j), 1e-9);
    const Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> factor(damped);
    if (factor.info() != Eigen::Success) return std::nullopt;
    return factor.solve(-eq.g);
  };

  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(-std::numbers::pi, std::numbers::pi);
  constexpr int kStarts = 24;
  constexpr int kMaxIterations = 300;
  constexpr int kWindow = 20;
  constexpr double kMinWindowGain = 0.05;
  Eigen::VectorXd best = start;
  double best_cost = residual_of(start).squaredNorm();
  // Attempts: first_try if given, the initial state, then kStarts − 1 random starts (the same
  // ones for a seed whether or not first_try was given).
  const int fixed_starts = first_try.empty() ? 1 : 2;
  for (int attempt = 0; attempt < kStarts + fixed_starts - 1 && std::sqrt(best_cost) >= 0.1 * tolerance_m;
       ++attempt) {
    Eigen::VectorXd theta = start;
    if (attempt == 0 && fixed_starts == 2) {
      theta = unknowns_of([&](std::size_t i) { return first_try[i]; });
    } else if (attempt >= fixed_starts) {
      for (Eigen::Index j = 0; j < theta.size(); ++j) theta[j] = angle(rng);
    }
    double lambda = 1e-3;
    Eigen::VectorXd r = residual_of(theta);
    double cost = r.squaredNorm();
    // The normal equations change only when a step is taken; a refused step only damps more.
    NormalEquations eq;
    bool moved = true;
    double window_cost = cost;
    ++result.starts;
    for (int it = 0; it < kMaxIterations; ++it) {
      ++result.iterations;
      // A start that has not cut its cost by kMinWindowGain in kWindow iterations sits in a local
      // minimum or crawls along a curved valley (seen: 2.28 → 2.15 over 270 iterations); a fresh
      // random start does better. A start that converges gains orders of magnitude per window.
      if (it > 0 && it % kWindow == 0) {
        if (cost > (1.0 - kMinWindowGain) * window_cost) break;
        window_cost = cost;
      }
      if (moved) {
        eq = normal_equations_at(theta, r);
        moved = false;
      }
      const std::optional<Eigen::VectorXd> step = damped_step(eq, lambda);
      if (!step) {  // not positive definite in floating point: damp more
        lambda *= 10.0;
        if (lambda > 1e12) break;
        continue;
      }
      const Eigen::VectorXd& delta = *step;
      const Eigen::VectorXd trial = theta + delta;
      const Eigen::VectorXd r_trial = residual_of(trial);
      const double trial_cost = r_trial.squaredNorm();
      if (trial_cost < cost) {
        theta = trial;
        r = r_trial;
        cost = trial_cost;
        moved = true;
        lambda = std::max(lambda * 0.3, 1e-12);
        if (cost < 1e-26) break;
      } else {
        lambda *= 10.0;
        if (lambda > 1e12) break;
      }
    }
    if (cost < best_cost) {
      best_cost = cost;
      best = theta;
    }
  }

  const Eigen::VectorXd residual = residual_of(best);
  result.residual_max_m = residual.size() ? residual.cwiseAbs().maxCoeff() : 0.0;
  for (int i = 0; i < n; ++i) result.q_solution.push_back(joints_of(best, i));
  result.p_world_solution = positions_of(best);
  const Formation::RigidityAt at_solution = graph.rigidity_at(result.p_world_solution);  // one SVD for both
  result.rigid_at_solution = at_solution.infinitesimally_rigid;
  result.rigidity_margin = at_solution.margin;
  // Reachable when the distances are met well inside the run's convergence tolerance.
  result.reachable = result.residual_max_m < 0.1 * tolerance_m;
  if (!result.reachable) {
    result.reason = "no configuration within the arms' workspaces realises the distances (best "
                    "residual " + format_number(result.residual_max_m) + " m)";
  }
  return result;
}

double min_rigidity_margin(int arms) {
  constexpr double kFullBoundUpTo = 16.0;
  const double n = std::max(1.0, static_cast<double>(arms));
  return kMinRigidityMargin * std::min(1.0, (kFullBoundUpTo / n) * (kFullBoundUpTo / n));
}

}  // namespace armada::core
