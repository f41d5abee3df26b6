#include <cmath>
#include <numbers>
#include <random>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "armada/core/arm.hpp"
#include "armada/core/integrator.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

using test::paper_arm;

// Central differences with step 1e-6 have truncation error ~1e-12 and round-off ~1e-10 on O(1)
// values; 1e-8 leaves margin and still catches any wrong term (those are O(0.1) or larger).
constexpr double kFdStep = 1e-6;
constexpr double kFdTolerance = 1e-8;

std::vector<Vec2> sample_configurations(int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> angle(-4.0, 4.0);
  std::vector<Vec2> out;
  for (int i = 0; i < count; ++i) out.emplace_back(angle(rng), angle(rng));
  return out;
}

TEST(ArmModel, InertiaParametersMatchEquation2) {
  const InertiaParams a = paper_arm().inertia();
  // Hand calculation: 1.2·0.75² + 1.0·1.5² + 0.225 = 3.15; 1.0·0.75² + 0.1875; 1.0·1.5·0.75.
  EXPECT_DOUBLE_EQ(a.alpha1, 3.15);
  EXPECT_DOUBLE_EQ(a.alpha2, 0.75);
  EXPECT_DOUBLE_EQ(a.alpha3, 1.125);
}

TEST(ArmModel, ForwardKinematicsAtKnownPoses) {
  const ArmModel arm = paper_arm(Vec2(5.0, 0.0));
  // Straight up: both links along +y from the base.
  EXPECT_TRUE(ee_position(arm, Vec2(0.0, 0.0)).isApprox(Vec2(5.0, 3.0)));
  // Paper arm 2 at q = [π/6, π/3] ends at (2.75, 1.299): computed by hand from h(q).
  const Vec2 p = ee_position(arm, Vec2(std::numbers::pi / 6.0, std::numbers::pi / 3.0));
  EXPECT_NEAR(p.x(), 2.75, 1e-12);  // exact trigonometry, only round-off
  EXPECT_NEAR(p.y(), 1.5 * std::sqrt(3.0) / 2.0, 1e-12);
}

TEST(ArmModel, JacobianMatchesFiniteDifferencesOfH) {
  const ArmModel arm = paper_arm(Vec2(1.0, -2.0));
  for (const Vec2& q : sample_configurations(50, 7)) {
    Mat2 fd;
    for (int j = 0; j < 2; ++j) {
      Vec2 dq = Vec2::Zero();
      dq[j] = kFdStep;
      fd.col(j) = (ee_offset(arm, q + dq) - ee_offset(arm, q - dq)) / (2.0 * kFdStep);
    }
    EXPECT_LT((fd - jacobian(arm, q)).cwiseAbs().maxCoeff(), kFdTolerance) << "q = " << q.transpose();
  }
}

TEST(ArmModel, MassMatrixIsSymmetricPositiveDefinite) {
  const ArmModel arm = paper_arm();
  for (int i = 0; i <= 360; ++i) {
    const double q2 = -std::numbers::pi + i * std::numbers::pi / 180.0;
    const Mat2 m = mass_matrix(arm, Vec2(0.3, q2));
    EXPECT_EQ(m(0, 1), m(1, 0));
    const Eigen::SelfAdjointEigenSolver<Mat2> eig(m);
    // Property P1; the smallest eigenvalue for these links is ≈ 0.16 (at q2 = 0): 0.1 still proves definiteness.
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.1) << "q2 = " << q2;
  }
}

TEST(ArmModel, MassMatrixRateMatchesFiniteDifferences) {
  const ArmModel arm = paper_arm();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> rate(-5.0, 5.0);
  for (const Vec2& q : sample_configurations(30, 11)) {
    const Vec2 q_dot(rate(rng), rate(rng));
    const Mat2 fd = (mass_matrix(arm, q + kFdStep * q_dot) - mass_matrix(arm, q - kFdStep * q_dot)) /
                    (2.0 * kFdStep);
    EXPECT_LT((fd - mass_matrix_rate(arm, q, q_dot)).cwiseAbs().maxCoeff(), 1e-7);  // |q̇| ≤ 5 scales the FD error
  }
}

TEST(ArmModel, MdotMinusTwoCIsSkewSymmetric) {
  const ArmModel arm = paper_arm();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> rate(-10.0, 10.0);
  for (const Vec2& q : sample_configurations(100, 13)) {
    const Vec2 q_dot(rate(rng), rate(rng));
    const Mat2 n = mass_matrix_rate(arm, q, q_dot) - 2.0 * coriolis_matrix(arm, q, q_dot);
    // Property P2, exact in the algebra; only round-off of O(10) entries remains.
    EXPECT_LT((n + n.transpose()).cwiseAbs().maxCoeff(), 1e-12);
    const Vec2 x(rate(rng), rate(rng));
    EXPECT_NEAR(x.dot(n * x), 0.0, 1e-10);  // xᵀ N x = 0 for any x, entries up to 1e3
  }
}

TEST(ArmModel, ForwardDynamicsSolvesTheEquationOfMotion) {
  const ArmModel arm = paper_arm();
  const Vec2 q(0.4, -1.1), q_dot(2.0, -3.0), tau(5.0, -7.0);
  const Vec2 q_ddot = forward_dynamics(arm, q, q_dot, tau);
  const Vec2 lhs = mass_matrix(arm, q) * q_ddot + coriolis_matrix(arm, q, q_dot) * q_dot;
  EXPECT_LT((lhs - tau).norm(), 1e-12);  // a 2×2 solve: round-off only
}

TEST(PaArm, PaJacobianMatchesFiniteDifferenceOfLemmaCurve) {
  const ArmModel arm = paper_arm(Vec2(0.0, 3.0));
  const PaLemmaCurve curve(arm, test::paper_q4_initial());
  for (int i = -300; i <= 300; ++i) {
    const double q2 = i * 0.01;
    const Vec2 fd = (curve.ee_position(q2 + kFdStep) - curve.ee_position(q2 - kFdStep)) / (2.0 * kFdStep);
    EXPECT_LT((fd - curve.pa_jacobian(q2)).norm(), kFdTolerance) << "q2 = " << q2;  // Remark 2.2
  }
}

TEST(PaArm, LemmaCurvePassesThroughInitialState) {
  const ArmModel arm = paper_arm();
  const Vec2 q0 = test::paper_q4_initial();
  const PaLemmaCurve curve(arm, q0);
  EXPECT_NEAR(curve.q1_of(q0[1]), q0[0], 1e-15);  // η is defined so; round-off only
  // The paper's η formula: q2(0)/2 + q1(0) + γ atan(ρ tan(q2(0)/2)).
  const double eta_paper = q0[1] / 2.0 + q0[0] + curve.gamma() * std::atan(curve.rho() * std::tan(q0[1] / 2.0));
  EXPECT_NEAR(curve.eta(), eta_paper, 1e-15);
}

// Integrates dq1/dq2 = −M12/M11 (equation (6) rearranged) with RK4 in q2 and compares with f.
TEST(PaArm, LemmaMatchesIntegratedConstraintIncludingBranches) {
  const ArmModel arm = paper_arm();
  const Vec2 q0(0.7, 2.5);
  const PaLemmaCurve curve(arm, q0);
  auto slope = [&](double q2) {
    const Mat2 m = mass_matrix(arm, Vec2(0.0, q2));
    return -m(0, 1) / m(0, 0);
  };
  for (double direction : {+1.0, -1.0}) {
    double q1 = q0[0];
    double q2 = q0[1];
    const double h = direction * 1e-3;
    // Out to |q2| ≈ 12 rad: crosses ±π, ±3π, so the branch term −γkπ is exercised.
    for (int i = 0; i < 10000; ++i) {
      const double k1 = slope(q2), k2 = slope(q2 + h / 2), k4 = slope(q2 + h);
      q1 += h / 6.0 * (k1 + 4.0 * k2 + k4);
      q2 += h;
      if (i % 500 == 0) {
        // RK4 (Simpson for a quadrature) at h = 1e-3 over 10 rad: error ≪ 1e-9.
        EXPECT_NEAR(curve.q1_of(q2), q1, 1e-9) << "q2 = " << q2;
        EXPECT_NEAR(curve.slope(q2), slope(q2), 1e-15);
      }
    }
  }
}

TEST(PaArm, LemmaIsContinuousAtBranchEnds) {
  const PaLemmaCurve curve(paper_arm(), Vec2(0.0, 0.0));
  for (int k = -2; k <= 2; ++k) {
    const double edge = (2 * k + 1) * std::numbers::pi;
    // Across the end of a branch f moves by slope·2ε with slope ≤ 1: 1e-8 apart at ε = 1e-9 is a jump.
    EXPECT_NEAR(curve.q1_of(edge - 1e-9), curve.q1_of(edge + 1e-9), 1e-8) << "k = " << k;
    EXPECT_TRUE(std::isfinite(curve.q1_of(edge)));
  }
}

TEST(PaArm, Joint1MomentumConservedAndLemmaHeldUnderSimulation) {
  const ArmModel arm = paper_arm();
  const Vec2 q0 = test::paper_q4_initial();
  const PaLemmaCurve curve(arm, q0);
  ArmState s{.q = q0, .q_dot = Vec2::Zero()};
  double max_momentum = 0.0;
  double max_deviation = 0.0;
  for (int k = 0; k < 5000; ++k) {
    // An arbitrary active torque; the passive joint gets none.
    const Vec2 tau(0.0, 3.0 * std::sin(0.01 * k) + 1.0);
    s = integrate(arm, s, tau, 1e-3, 4, Integrator::kRk4);
    max_momentum = std::max(max_momentum, std::abs(joint1_momentum(arm, s.q, s.q_dot)));
    max_deviation = std::max(max_deviation, std::abs(s.q[0] - curve.q1_of(s.q[1])));
  }
  EXPECT_GT(std::abs(s.q[1] - q0[1]), 1.0);  // the arm really moved
  // RK4 at h = 0.25 ms conserves p1 to its local error, ~1e-12 per step over 5000 steps.
  EXPECT_LT(max_momentum, 1e-8);
  EXPECT_LT(max_deviation, 1e-8);
}

}  // namespace
}  // namespace armada::core
