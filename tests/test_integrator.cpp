#include <cmath>
#include <cstring>

#include <gtest/gtest.h>

#include "armada/core/integrator.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

using test::paper_arm;

const ArmState kStart{.q = Vec2(0.3, 1.0), .q_dot = Vec2(2.0, -3.0)};
const Vec2 kTau(4.0, -2.0);

double error_with(Integrator integrator, int substeps) {
  const ArmModel arm = paper_arm();
  const ArmState reference = integrate(arm, kStart, kTau, 0.5, 8192, Integrator::kRk4);
  const ArmState s = integrate(arm, kStart, kTau, 0.5, substeps, integrator);
  return (s.q - reference.q).norm() + (s.q_dot - reference.q_dot).norm();
}

TEST(Integrator, Rk4IsFourthOrder) {
  for (int n : {32, 64, 128}) {
    const double ratio = error_with(Integrator::kRk4, n) / error_with(Integrator::kRk4, 2 * n);
    // Halving h divides a 4th-order error by 2⁴ = 16; 12..20 allows the next-order term.
    EXPECT_GT(ratio, 12.0) << "n = " << n;
    EXPECT_LT(ratio, 20.0) << "n = " << n;
  }
}

TEST(Integrator, SemiImplicitEulerIsFirstOrder) {
  for (int n : {256, 512, 1024}) {
    const double ratio =
        error_with(Integrator::kSemiImplicitEuler, n) / error_with(Integrator::kSemiImplicitEuler, 2 * n);
    EXPECT_GT(ratio, 1.7) << "n = " << n;  // 2¹ = 2 in the limit
    EXPECT_LT(ratio, 2.3) << "n = " << n;
  }
}

TEST(Integrator, EnergyDriftRanksTheMethods) {
  const ArmModel arm = paper_arm();
  auto energy = [&](const ArmState& s) { return 0.5 * s.q_dot.dot(mass_matrix(arm, s.q) * s.q_dot); };
  const double e0 = energy(kStart);
  ArmState rk4 = kStart, euler = kStart;
  double drift_rk4 = 0.0, drift_euler = 0.0;
  for (int k = 0; k < 2000; ++k) {  // 2 s of free motion, no torque: energy is conserved
    rk4 = integrate(arm, rk4, Vec2::Zero(), 1e-3, 4, Integrator::kRk4);
    euler = integrate(arm, euler, Vec2::Zero(), 1e-3, 4, Integrator::kSemiImplicitEuler);
    drift_rk4 = std::max(drift_rk4, std::abs(energy(rk4) - e0) / e0);
    drift_euler = std::max(drift_euler, std::abs(energy(euler) - e0) / e0);
  }
  EXPECT_LT(drift_rk4, 1e-9);        // 4th order at h = 0.25 ms on rates of a few rad/s
  EXPECT_LT(drift_euler, 1e-2);      // symplectic: bounded oscillation of order h, no growth
  EXPECT_LT(drift_rk4, drift_euler);
}

TEST(Integrator, DormandPrinceMeetsItsToleranceWhereFixedStepsDoNot) {
  // Half a second with the torque held, from a fast state: the 8192-step RK4 reference.
  const double dopri = error_with(Integrator::kDormandPrince45, 1);
  EXPECT_LT(dopri, 1e-8);  // the local tolerances (1e-12 abs, 1e-10 rel) summed over its steps
  EXPECT_GT(error_with(Integrator::kRk4, 4), 100 * dopri);  // 4 fixed substeps over 0.5 s cannot
  // A fast free motion at a 1 ms period: energy held as well as by RK4's 4 substeps, or better.
  const ArmModel arm = paper_arm();
  auto energy = [&](const ArmState& s) { return 0.5 * s.q_dot.dot(mass_matrix(arm, s.q) * s.q_dot); };
  ArmState fast{.q = Vec2(0.3, 1.0), .q_dot = Vec2(40.0, -60.0)};
  const double e0 = energy(fast);
  ArmState rk4 = fast;
  double drift_dopri = 0.0, drift_rk4 = 0.0;
  for (int k = 0; k < 500; ++k) {
    fast = integrate(arm, fast, Vec2::Zero(), 1e-3, 4, Integrator::kDormandPrince45);
    rk4 = integrate(arm, rk4, Vec2::Zero(), 1e-3, 4, Integrator::kRk4);
    drift_dopri = std::max(drift_dopri, std::abs(energy(fast) - e0) / e0);
    drift_rk4 = std::max(drift_rk4, std::abs(energy(rk4) - e0) / e0);
  }
  EXPECT_LT(drift_dopri, 1e-8);  // relative tolerance 1e-10 per step, 500 periods of a few steps
  EXPECT_LE(drift_dopri, drift_rk4);
}

TEST(Integrator, RepeatedRunsAreBitIdentical) {
  const ArmModel arm = paper_arm();
  const ArmState a = integrate(arm, kStart, kTau, 1.0, 1000, Integrator::kRk4);
  const ArmState b = integrate(arm, kStart, kTau, 1.0, 1000, Integrator::kRk4);
  EXPECT_EQ(std::memcmp(a.q.data(), b.q.data(), sizeof(double) * 2), 0);
  EXPECT_EQ(std::memcmp(a.q_dot.data(), b.q_dot.data(), sizeof(double) * 2), 0);
}

}  // namespace
}  // namespace armada::core
