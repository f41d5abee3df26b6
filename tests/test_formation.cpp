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


// The pebble game against its definition: the rank of the rigidity matrix at a random
// placement, which equals the generic rank with probability 1. Random graphs of 2–10 arms,
// sparse to dense, duplicate edges included; every one must agree.
TEST(GenericRigidity, PebbleGameEqualsTheRankAtRandomPlacements) {
  std::mt19937 rng(7);
  int rigid = 0, flexible = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const int n = 2 + trial % 9;
    std::uniform_int_distribution<int> arm(0, n - 1);
    std::uniform_int_distribution<int> count(1, 3 * n);
    std::vector<Edge> edges;
    for (int k = count(rng); k > 0; --k) {
      const int a = arm(rng), b = arm(rng);
      if (a != b) edges.push_back({a, b, 1.0});
    }
    if (edges.empty()) continue;
    const Formation f(n, edges);
    ASSERT_EQ(f.generic_rigidity_rank(), f.rigidity_rank(random_positions(n, 1000 + trial))) << "trial " << trial;
    (f.generically_rigid() ? rigid : flexible) += 1;
  }
  EXPECT_GT(rigid, 50);  // both kinds were tried, not only one
  EXPECT_GT(flexible, 50);
}

// 2N − 3 edges are not enough when some of them are wasted: K4 (6 edges, one redundant) with a
// fifth arm hanging on one edge has 7 = 2·5 − 3 edges and flexes. Counting edges would call it
// minimally rigid; the pebble game finds rank 6.
TEST(GenericRigidity, EnoughEdgesInTheWrongPlaceFlex) {
  const Formation f(5, {{0, 1, 1}, {1, 2, 1}, {2, 3, 1}, {3, 0, 1}, {0, 2, 1.4}, {1, 3, 1.4}, {3, 4, 1}});
  EXPECT_EQ(f.generic_rigidity_rank(), 6);
  EXPECT_FALSE(f.generically_rigid());
  EXPECT_FALSE(f.minimally_rigid());
  // Two triangles sharing an arm turn about it.
  const Formation bowtie(5, {{0, 1, 1}, {1, 2, 1}, {2, 0, 1}, {2, 3, 1}, {3, 4, 1}, {4, 2, 1}});
  EXPECT_EQ(bowtie.generic_rigidity_rank(), 6);
  EXPECT_FALSE(bowtie.generically_rigid());
}

// A triangulated strip of 1000 arms (each arm tied to the two before it: 2N − 3 edges) is
// minimally rigid; without one edge it flexes. At this size the rank of a random placement was
// a dense SVD of a 1997 × 2000 matrix (seconds); the game is immediate.
TEST(GenericRigidity, ALargeTriangulatedStripIsMinimallyRigidAndFlexesWithoutAnEdge) {
  constexpr int n = 1000;
  std::vector<Edge> edges{{0, 1, 1}};
  for (int i = 2; i < n; ++i) {
    edges.push_back({i - 2, i, 1});
    edges.push_back({i - 1, i, 1});
  }
  ASSERT_EQ(static_cast<int>(edges.size()), 2 * n - 3);
  EXPECT_TRUE(Formation(n, edges).minimally_rigid());
  edges.erase(edges.begin() + n);
  EXPECT_EQ(Formation(n, edges).generic_rigidity_rank(), 2 * n - 4);
  EXPECT_FALSE(Formation(n, edges).generically_rigid());
}

// Rank and margin from one decomposition agree with the separate calls.
TEST(GenericRigidity, RigidityAtGivesTheRankAndTheMarginOfOneDecomposition) {
  const Formation triangle(3, {{0, 1, 1.0}, {1, 2, 1.0}, {0, 2, 1.0}});
  Eigen::VectorXd x(6);
  x << 0, 0, 1, 0, 0.5, 0.8;
  const Formation::RigidityAt at = triangle.rigidity_at(x);
  EXPECT_EQ(at.rank, 3);
  EXPECT_TRUE(at.infinitesimally_rigid);
  EXPECT_EQ(at.margin, triangle.rigidity_margin(x));
  EXPECT_GT(at.margin, 0.1);  // a well-shaped triangle: far from degenerate
  x << 0, 0, 1, 0, 2, 0;     // collinear
  EXPECT_FALSE(triangle.rigidity_at(x).infinitesimally_rigid);
  EXPECT_LT(triangle.rigidity_at(x).margin, 1e-12);  // the third singular value is 0 up to round-off
}

}  // namespace
}  // namespace armada::core
