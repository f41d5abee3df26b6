// core::levenberg_marquardt on least-squares problems whose answers are known in closed form.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <vector>

#include "armada/core/levenberg_marquardt.hpp"

namespace armada::core {
namespace {

// A problem given by its residual and its analytic Jacobian (dense, converted).
class Problem final : public LeastSquaresProblem {
 public:
  Problem(std::function<Eigen::VectorXd(const Eigen::VectorXd&)> r,
          std::function<Eigen::MatrixXd(const Eigen::VectorXd&)> j)
      : r_(std::move(r)), j_(std::move(j)) {}
  [[nodiscard]] Eigen::VectorXd residual(const Eigen::VectorXd& x) const override { return r_(x); }
  [[nodiscard]] Eigen::SparseMatrix<double> jacobian(const Eigen::VectorXd& x) const override {
    return j_(x).sparseView();
  }

 private:
  std::function<Eigen::VectorXd(const Eigen::VectorXd&)> r_;
  std::function<Eigen::MatrixXd(const Eigen::VectorXd&)> j_;
};

TEST(LevenbergMarquardt, RosenbrockValleyReachesItsMinimum) {
  // r = (10 (y − x²), 1 − x): ‖r‖² is Rosenbrock's function, zero only at (1, 1), reached from
  // the classic start (−1.2, 1) along the curved valley y = x².
  const Problem rosenbrock(
      [](const Eigen::VectorXd& x) { return Eigen::Vector2d(10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]); },
      [](const Eigen::VectorXd& x) {
        Eigen::Matrix2d j;
        j << -20.0 * x[0], 10.0, -1.0, 0.0;
        return Eigen::MatrixXd(j);
      });
  const LevenbergMarquardtResult fit = levenberg_marquardt(rosenbrock, Eigen::Vector2d(-1.2, 1.0));
  // It stops below cost 1e-26, i.e. |1 − x| < 1e-13; 1e-9 leaves room for y = x² near 1.
  EXPECT_LT(fit.cost, 1e-26);
  EXPECT_NEAR(fit.x[0], 1.0, 1e-9);
  EXPECT_NEAR(fit.x[1], 1.0, 1e-9);
  EXPECT_LT(fit.iterations, 300);  // it converged, not ran out
}

TEST(LevenbergMarquardt, TwoCirclesMeetWhereGeometrySays) {
  // The point 5 from (0, 0) and 5 from (8, 0): (4, ±3); from above the axis, (4, 3).
  const Problem circles(
      [](const Eigen::VectorXd& x) {
        return Eigen::Vector2d(std::hypot(x[0], x[1]) - 5.0, std::hypot(x[0] - 8.0, x[1]) - 5.0);
      },
      [](const Eigen::VectorXd& x) {
        const double d0 = std::hypot(x[0], x[1]);
        const double d1 = std::hypot(x[0] - 8.0, x[1]);
        Eigen::Matrix2d j;
        j << x[0] / d0, x[1] / d0, (x[0] - 8.0) / d1, x[1] / d1;
        return Eigen::MatrixXd(j);
      });
  const LevenbergMarquardtResult fit = levenberg_marquardt(circles, Eigen::Vector2d(3.0, 1.0));
  // Residuals below 1e-13 m (cost 1e-26) on unit-slope distances: 1e-10 is round-off to spare.
  EXPECT_NEAR(fit.x[0], 4.0, 1e-10);
  EXPECT_NEAR(fit.x[1], 3.0, 1e-10);
}

TEST(LevenbergMarquardt, ManyUnknownsTakeTheSparseStepsToTheSameAnswer) {
  // r_i = x_i² − (i + 1), 100 unknowns (past the 64 solved densely): x_i = √(i + 1) from x = 1.
  constexpr int kUnknowns = 100;
  const Problem roots(
      [](const Eigen::VectorXd& x) {
        Eigen::VectorXd r(x.size());
        for (Eigen::Index i = 0; i < x.size(); ++i) r[i] = x[i] * x[i] - static_cast<double>(i + 1);
        return r;
      },
      [](const Eigen::VectorXd& x) { return Eigen::MatrixXd((2.0 * x).asDiagonal()); });
  const LevenbergMarquardtResult fit = levenberg_marquardt(roots, Eigen::VectorXd::Ones(kUnknowns));
  EXPECT_LT(fit.cost, 1e-26);
  for (int i = 0; i < kUnknowns; ++i) {
    // |x_i² − (i+1)| < 1e-13 with ∂/∂x = 2x ≥ 2: x_i is off by under 1e-13; 1e-10 for round-off.
    EXPECT_NEAR(fit.x[i], std::sqrt(static_cast<double>(i + 1)), 1e-10) << "unknown " << i;
  }
}

TEST(LevenbergMarquardt, LeavesAStartThatNoLongerGains) {
  // r = (x − 1, x + 1) has no zero: the least-squares answer is x = 0 with cost 2. Once there no
  // step gains, and the search stops long before its 300 iterations.
  const Problem inconsistent([](const Eigen::VectorXd& x) { return Eigen::Vector2d(x[0] - 1.0, x[0] + 1.0); },
                             [](const Eigen::VectorXd&) { return Eigen::MatrixXd(Eigen::Vector2d(1.0, 1.0)); });
  const LevenbergMarquardtResult fit = levenberg_marquardt(inconsistent, Eigen::VectorXd::Constant(1, 5.0));
  EXPECT_NEAR(fit.x[0], 0.0, 1e-12);  // linear: each step cuts the error to λ/(1 + λ) of it, λ falling
  EXPECT_NEAR(fit.cost, 2.0, 1e-12);  // (0 − 1)² + (0 + 1)², to round-off
  EXPECT_LE(fit.iterations, 2 * LevenbergMarquardtOptions{}.window);  // one window of gains, one of none
}

}  // namespace
}  // namespace armada::core
