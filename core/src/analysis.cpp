#include "armada/core/analysis.hpp"
#include "armada/core/format.hpp"
#include "armada/core/levenberg_marquardt.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>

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

// The reachability search as least squares. The unknowns θ: each FA arm's (q1, q2) and each PA
// arm's q2 alone, its q1 = f(q2) on its lemma curve (Lemma 2.1: a PA arm at rest moves only along
// it). The residuals: each edge's ‖z_k‖ − d_k at the end-effector positions θ gives.
class FormationReachProblem final : public LeastSquaresProblem {
 public:
  FormationReachProblem(const SystemSpec& spec, const std::vector<Edge>& edges)
      : spec_(spec), edges_(edges), graph_(spec.arm_count(), edges) {
    for (const ArmSpec& arm : spec.arms) {
      const bool pa = arm.actuation == Actuation::kPassiveActive;
      unknowns_.push_back({total_, pa ? 1 : 2});
      total_ += pa ? 1 : 2;
      if (pa) {
        curves_.emplace_back(PaLemmaCurve(arm.model, arm.initial.q));
      } else {
        curves_.emplace_back(std::nullopt);
      }
    }
  }

  [[nodiscard]] Eigen::VectorXd residual(const Eigen::VectorXd& theta) const override {
    return graph_.distance_errors(positions(theta));
  }

  // Each edge's row has at most four entries (two arms, two joints each): sparse, so a search
  // over 1000 arms costs seconds where dense products and factorisations took minutes.
  [[nodiscard]] Eigen::SparseMatrix<double> jacobian(const Eigen::VectorXd& theta) const override {
    const Eigen::VectorXd p = positions(theta);
    std::vector<Eigen::Triplet<double>> entries;
    entries.reserve(4 * edges_.size());
    for (std::size_t k = 0; k < edges_.size(); ++k) {
      const Vec2 z = p.segment<2>(2 * edges_[k].tail) - p.segment<2>(2 * edges_[k].head);
      const double len = std::max(z.norm(), 1e-12);
      const Vec2 dir = z / len;
      for (const auto& [arm, sign] : {std::pair{edges_[k].tail, 1.0}, std::pair{edges_[k].head, -1.0}}) {
        const ArmUnknowns& u = unknowns_[static_cast<std::size_t>(arm)];
        const Vec2 q = joints(theta, arm);
        const ArmModel& model = spec_.arms[static_cast<std::size_t>(arm)].model;
        const auto row = static_cast<Eigen::Index>(k);
        if (u.count == 1) {
          entries.emplace_back(row, u.offset, sign * dir.dot(pa_jacobian(model, q)));
        } else {
          const Eigen::RowVector2d d = sign * dir.transpose() * core::jacobian(model, q);
          entries.emplace_back(row, u.offset, d[0]);
          entries.emplace_back(row, u.offset + 1, d[1]);
        }
      }
    }
    Eigen::SparseMatrix<double> jac(static_cast<Eigen::Index>(edges_.size()), total_);
    jac.setFromTriplets(entries.begin(), entries.end());  // duplicates (none: an edge joins two arms) summed
    return jac;
  }

  // Arm i's joints at θ.
  [[nodiscard]] Vec2 joints(const Eigen::VectorXd& theta, int i) const {
    const ArmUnknowns& u = unknowns_[static_cast<std::size_t>(i)];
    if (curves_[static_cast<std::size_t>(i)]) {
      const double q2 = theta[u.offset];
      return Vec2(curves_[static_cast<std::size_t>(i)]->q1_of(q2), q2);
    }
    return Vec2(theta[u.offset], theta[u.offset + 1]);
  }

  // The stacked end-effector positions at θ.
  [[nodiscard]] Eigen::VectorXd positions(const Eigen::VectorXd& theta) const {
    Eigen::VectorXd p(2 * spec_.arm_count());
    for (int i = 0; i < spec_.arm_count(); ++i) {
      p.segment<2>(2 * i) = ee_position(spec_.arms[static_cast<std::size_t>(i)].model, joints(theta, i));
    }
    return p;
  }

  // θ for one joint pair per arm (a PA arm's q1 left out: it follows from its q2).
  [[nodiscard]] Eigen::VectorXd unknowns_of(const std::vector<Vec2>& q) const {
    Eigen::VectorXd theta(total_);
    for (std::size_t i = 0; i < q.size(); ++i) {
      const ArmUnknowns& u = unknowns_[i];
      if (u.count == 1) {
        theta[u.offset] = q[i][1];
      } else {
        theta.segment<2>(u.offset) = q[i];
      }
    }
    return theta;
  }

  [[nodiscard]] const Formation& graph() const { return graph_; }

 private:
  const SystemSpec& spec_;
  const std::vector<Edge>& edges_;
  Formation graph_;
  std::vector<ArmUnknowns> unknowns_;  // per arm
  std::vector<std::optional<PaLemmaCurve>> curves_;  // per arm: a PA arm's lemma curve
  int total_ = 0;  // unknowns
};

// A necessary condition per edge: the distance lies between the closest and farthest points of
// the two workspace annuli. Why not, for the first edge that fails it.
std::optional<std::string> edge_outside_workspaces(const SystemSpec& spec, const std::vector<Edge>& edges) {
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
      return "edge (" + std::to_string(a.id) + ", " + std::to_string(b.id) + ") wants " +
             format_number(e.distance_m) + " m but the two workspaces only allow " + format_number(closest) + " to " +
             format_number(farthest) + " m";
    }
  }
  return std::nullopt;
}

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
  if (std::optional<std::string> outside = edge_outside_workspaces(spec, edges)) {
    result.reason = std::move(*outside);
    return result;
  }

  const FormationReachProblem problem(spec, edges);
  std::vector<Vec2> q_initial;
  for (const ArmSpec& arm : spec.arms) q_initial.push_back(arm.initial.q);
  const Eigen::VectorXd start = problem.unknowns_of(q_initial);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(-std::numbers::pi, std::numbers::pi);
  constexpr int kStarts = 24;
  Eigen::VectorXd best = start;
  double best_cost = problem.residual(start).squaredNorm();
  // Attempts: first_try if given, the initial state, then kStarts − 1 random starts (the same
  // ones for a seed whether or not first_try was given).
  const int fixed_starts = first_try.empty() ? 1 : 2;
  for (int attempt = 0; attempt < kStarts + fixed_starts - 1 && std::sqrt(best_cost) >= 0.1 * tolerance_m;
       ++attempt) {
    Eigen::VectorXd theta = start;
    if (attempt == 0 && fixed_starts == 2) {
      theta = problem.unknowns_of(first_try);
    } else if (attempt >= fixed_starts) {
      for (Eigen::Index j = 0; j < theta.size(); ++j) theta[j] = angle(rng);
    }
    ++result.starts;
    const LevenbergMarquardtResult fit = levenberg_marquardt(problem, theta);
    result.iterations += fit.iterations;
    if (fit.cost < best_cost) {
      best_cost = fit.cost;
      best = fit.x;
    }
  }

  const Eigen::VectorXd residual = problem.residual(best);
  result.residual_max_m = residual.size() ? residual.cwiseAbs().maxCoeff() : 0.0;
  for (int i = 0; i < n; ++i) result.q_solution.push_back(problem.joints(best, i));
  result.p_world_solution = problem.positions(best);
  const Formation::RigidityAt at_solution = problem.graph().rigidity_at(result.p_world_solution);  // one SVD for both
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
