#include <random>

#include <gtest/gtest.h>

#include "armada/core/formation.hpp"

namespace armada::core {
namespace {

// The paper's graph (0-based): columns of B are (1,2), (2,3), (3,4), (4,1), (1,3).
Formation paper_square(double side = 0.4) {
  return Formation(4, {{0, 1, side}, {1, 2, side}, {2, 3, side}, {3, 0, side}, {0, 2, side * std::sqrt(2.0)}});
}

Eigen::VectorXd random_positions(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> c(-2.0, 2.0);
  Eigen::VectorXd x(2 * n);
  for (Eigen::Index i = 0; i < x.size(); ++i) x[i] = c(rng);
  return x;
}

TEST(Formation, IncidenceMatrixIsThePapers) {
  Eigen::MatrixXd expected(4, 5);
  expected << 1, 0, 0, -1, 1,  //
      -1, 1, 0, 0, 0,          //
      0, -1, 1, 0, -1,         //
      0, 0, -1, 1, 0;
  EXPECT_EQ(paper_square().incidence(), expected);
}

TEST(Formation, LocalGradientEqualsGlobalGradientEqualsFiniteDifferenceOfV) {
  const Formation f = paper_square();
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const Eigen::VectorXd x = random_positions(4, seed);
    const Eigen::VectorXd grad = f.gradient(x);
    // ê = B̄ D(z) e in matrix form, built independently of the edge loop.
    const Eigen::MatrixXd b = f.incidence();
    const Eigen::VectorXd e = f.edge_errors(x);
    Eigen::VectorXd grad_matrix = Eigen::VectorXd::Zero(8);
    for (Eigen::Index k = 0; k < b.cols(); ++k) {
      Vec2 z = Vec2::Zero();
      for (int i = 0; i < 4; ++i) z += b(i, k) * x.segment<2>(2 * i);
      for (int i = 0; i < 4; ++i) grad_matrix.segment<2>(2 * i) += b(i, k) * 2.0 * z * e[k];
    }
    EXPECT_LT((grad - grad_matrix).cwiseAbs().maxCoeff(), 1e-12);  // same sums, other order
    constexpr double h = 1e-6;
    for (int i = 0; i < 4; ++i) {
      const Vec2 local = local_gradient(x.segment<2>(2 * i), f.neighbour_terms(i, x));
      EXPECT_LT((local - grad.segment<2>(2 * i)).norm(), 1e-12);  // same terms, local data only
      for (int c = 0; c < 2; ++c) {
        Eigen::VectorXd xp = x, xm = x;
        xp[2 * i + c] += h;
        xm[2 * i + c] -= h;
        const double fd = (f.potential(xp) - f.potential(xm)) / (2.0 * h);
        // V is a quartic with O(10²) coefficients at |x| ≤ 2: central-difference error ≲ 1e-6.
        EXPECT_NEAR(fd, grad[2 * i + c], 1e-5);
      }
    }
  }
}

TEST(Formation, ZeroErrorAtTheDesiredSquare) {
  const Formation f = paper_square();
  Eigen::VectorXd x(8);
  x << 0, 0, 0.4, 0, 0.4, 0.4, 0, 0.4;
  EXPECT_LT(f.edge_errors(x).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_LT(f.gradient(x).norm(), 1e-15);
}

TEST(Formation, PaperGraphIsMinimallyAndInfinitesimallyRigid) {
  const Formation f = paper_square();
  EXPECT_TRUE(f.generically_rigid());
  EXPECT_TRUE(f.minimally_rigid());
  Eigen::VectorXd square(8);
  square << 0, 0, 0.4, 0, 0.4, 0.4, 0, 0.4;
  EXPECT_EQ(f.rigidity_rank(square), 5);
  EXPECT_TRUE(f.infinitesimally_rigid(square));
}

TEST(Formation, SquareWithoutDiagonalFlexes) {
  const Formation ring(4, {{0, 1, 0.4}, {1, 2, 0.4}, {2, 3, 0.4}, {3, 0, 0.4}});
  EXPECT_FALSE(ring.generically_rigid());
  EXPECT_EQ(ring.rigidity_rank(random_positions(4, 3)), 4);
}

TEST(Formation, CollinearPlacementIsNotInfinitesimallyRigid) {
  const Formation triangle(3, {{0, 1, 1.0}, {1, 2, 1.0}, {0, 2, 2.0}});
  EXPECT_TRUE(triangle.generically_rigid());
  Eigen::VectorXd line(6);
  line << 0, 0, 1, 0, 2, 0;
  EXPECT_FALSE(triangle.infinitesimally_rigid(line));
}

TEST(Formation, CompleteGraphIsRigidButNotMinimal) {
  const Formation k4(4, {{0, 1, 1}, {1, 2, 1}, {2, 3, 1}, {3, 0, 1}, {0, 2, 1.4}, {1, 3, 1.4}});
  EXPECT_TRUE(k4.generically_rigid());
  EXPECT_FALSE(k4.minimally_rigid());
}

TEST(Formation, RejectsEdgesThatDoNotJoinTwoArms) {
  EXPECT_THROW(Formation(3, {{0, 3, 1.0}}), std::invalid_argument);
  EXPECT_THROW(Formation(3, {{1, 1, 1.0}}), std::invalid_argument);
}

}  // namespace
}  // namespace armada::core
