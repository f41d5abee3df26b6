// Levenberg–Marquardt for nonlinear least squares: x minimising ‖r(x)‖² from a start, by steps
// (JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr with J = ∂r/∂x, λ shrunk after a step that lowers the cost and
// grown after one that does not. Knows nothing of what r measures.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace armada::core {

// Residuals r(x) ∈ ℝᵐ of unknowns x ∈ ℝⁿ, and their Jacobian ∂r/∂x (m × n). Sparse, because the
// problems solved here couple few unknowns per residual: the formation search's Jacobian has at
// most four entries per edge.
class LeastSquaresProblem {
 public:
  virtual ~LeastSquaresProblem() = default;
  [[nodiscard]] virtual Eigen::VectorXd residual(const Eigen::VectorXd& x) const = 0;
  [[nodiscard]] virtual Eigen::SparseMatrix<double> jacobian(const Eigen::VectorXd& x) const = 0;

 protected:
  LeastSquaresProblem() = default;
  LeastSquaresProblem(const LeastSquaresProblem&) = default;
  LeastSquaresProblem& operator=(const LeastSquaresProblem&) = default;
};

struct LevenbergMarquardtOptions {
  int max_iterations = 300;
  // A start that has not cut its cost by min_window_gain (a fraction) in `window` iterations sits
  // in a local minimum or crawls along a curved valley (seen: 2.28 → 2.15 over 270 iterations),
  // and is left: a caller with other starts does better with a fresh one. A start that converges
  // gains orders of magnitude per window.
  int window = 20;  // 0: never left
  double min_window_gain = 0.05;
  double cost_reached = 1e-26;  // ‖r‖² at which x is taken as an exact solution
};

struct LevenbergMarquardtResult {
  Eigen::VectorXd x;    // the lowest-cost point reached
  double cost = 0.0;    // ‖r(x)‖²
  int iterations = 0;   // counting refused steps: the work done
};

// Up to 64 unknowns the damped normal equations are solved densely, past that sparsely.
[[nodiscard]] LevenbergMarquardtResult levenberg_marquardt(const LeastSquaresProblem& problem,
                                                           const Eigen::VectorXd& start,
                                                           const LevenbergMarquardtOptions& options = {});

}  // namespace armada::core
