#include "armada/core/levenberg_marquardt.hpp"

#include <algorithm>
#include <optional>

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>

namespace armada::core {

namespace {

// Up to this many unknowns (32 fully actuated arms in the formation search) a dense
// factorisation costs less than the sparse one, whose ordering and symbolic analysis are done
// again for every factorisation (an unreachable 6-arm formation: 0.9 s under the fuzzer's
// sanitizers, most of it in the sparse machinery); past it only the sparse one scales (a search
// over 1000 arms takes seconds where dense products and factorisations took minutes).
constexpr Eigen::Index kDenseUpTo = 64;
constexpr double kLambdaStart = 1e-3;
constexpr double kLambdaShrink = 0.3;   // after a step that lowered the cost
constexpr double kLambdaGrow = 10.0;    // after a refused step
constexpr double kLambdaMin = 1e-12;
constexpr double kLambdaMax = 1e12;     // damped this much, no step lowers the cost: give up
constexpr double kDiagonalFloor = 1e-9; // damps an unknown the residuals do not depend on

struct NormalEquations {
  Eigen::SparseMatrix<double> jtj;
  Eigen::MatrixXd jtj_dense;  // the same, when the step is solved densely
  Eigen::VectorXd g;          // Jᵀ r
};

NormalEquations normal_equations_at(const LeastSquaresProblem& problem, const Eigen::VectorXd& x,
                                    const Eigen::VectorXd& r, bool dense) {
  NormalEquations eq;
  const Eigen::SparseMatrix<double> jac = problem.jacobian(x);
  eq.jtj = jac.transpose() * jac;
  if (dense) eq.jtj_dense = Eigen::MatrixXd(eq.jtj);
  eq.g = jac.transpose() * r;
  return eq;
}

// (JᵀJ + λ diag(JᵀJ)) δ = −g by Cholesky, or nothing when that is not positive definite in
// floating point.
std::optional<Eigen::VectorXd> damped_step(const NormalEquations& eq, double lambda, bool dense) {
  const Eigen::Index n = eq.g.size();
  if (dense) {
    Eigen::MatrixXd damped = eq.jtj_dense;
    for (Eigen::Index j = 0; j < n; ++j) damped(j, j) += lambda * std::max(eq.jtj_dense(j, j), kDiagonalFloor);
    const Eigen::LLT<Eigen::MatrixXd> factor(damped);
    if (factor.info() != Eigen::Success) return std::nullopt;
    return factor.solve(-eq.g);
  }
  Eigen::SparseMatrix<double> damped = eq.jtj;
  for (Eigen::Index j = 0; j < n; ++j) damped.coeffRef(j, j) += lambda * std::max(eq.jtj.coeff(j, j), kDiagonalFloor);
  const Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> factor(damped);
  if (factor.info() != Eigen::Success) return std::nullopt;
  return factor.solve(-eq.g);
}

}  // namespace

LevenbergMarquardtResult levenberg_marquardt(const LeastSquaresProblem& problem, const Eigen::VectorXd& start,
                                             const LevenbergMarquardtOptions& options) {
  const bool dense = start.size() <= kDenseUpTo;
  LevenbergMarquardtResult out{.x = start, .cost = 0.0, .iterations = 0};
  Eigen::VectorXd& x = out.x;
  double lambda = kLambdaStart;
  Eigen::VectorXd r = problem.residual(x);
  double cost = r.squaredNorm();
  // The normal equations change only when a step is taken; a refused step only damps more.
  NormalEquations eq;
  bool moved = true;
  double window_cost = cost;
  for (int it = 0; it < options.max_iterations; ++it) {
    ++out.iterations;
    if (it > 0 && options.window > 0 && it % options.window == 0) {
      if (cost > (1.0 - options.min_window_gain) * window_cost) break;
      window_cost = cost;
    }
    if (moved) {
      eq = normal_equations_at(problem, x, r, dense);
      moved = false;
    }
    const std::optional<Eigen::VectorXd> step = damped_step(eq, lambda, dense);
    if (!step) {  // not positive definite in floating point: damp more
      lambda *= kLambdaGrow;
      if (lambda > kLambdaMax) break;
      continue;
    }
    const Eigen::VectorXd trial = x + *step;
    const Eigen::VectorXd r_trial = problem.residual(trial);
    const double trial_cost = r_trial.squaredNorm();
    if (trial_cost < cost) {
      x = trial;
      r = r_trial;
      cost = trial_cost;
      moved = true;
      lambda = std::max(lambda * kLambdaShrink, kLambdaMin);
      if (cost < options.cost_reached) break;
    } else {
      lambda *= kLambdaGrow;
      if (lambda > kLambdaMax) break;
    }
  }
  out.cost = cost;
  return out;
}

}  // namespace armada::core
