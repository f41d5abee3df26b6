#include <gtest/gtest.h>

#include <stdexcept>

#include "armada/core/analysis.hpp"
#include "paper_model.hpp"

namespace armada::core {
namespace {

TEST(Analysis, PaperCase1Arm4SingularPoints) {
  const PaLemmaCurve curve(test::paper_arm(Vec2(0.0, 3.0)), test::paper_q4_initial());
  const std::vector<double> roots = pa_singular_points(curve);
  ASSERT_EQ(roots.size(), 3u);  // the paper also finds three in (−π, π)
  for (double r : roots) {
    const Vec2 jbar = curve.pa_jacobian(r);
    EXPECT_LT(std::abs(jbar[0] * jbar[1]), 1e-12);  // bisection to machine precision
  }
  // From first principles, checked independently (plain Python, same equations); the paper
  // reports −1.3098, 0.2137, 2.2972 — see docs/paper-reproduction.md for the difference.
  EXPECT_NEAR(roots[0], -1.3464, 1e-4);  // 4 printed digits
  EXPECT_NEAR(roots[1], 0.2113, 1e-4);
  EXPECT_NEAR(roots[2], 2.4011, 1e-4);
}

TEST(Analysis, SingularityMargins) {
  EXPECT_NEAR(fa_singularity_margin(Vec2(0.2, 0.0)), 0.0, 1e-15);
  EXPECT_NEAR(fa_singularity_margin(Vec2(0.2, std::numbers::pi / 2)), 1.0, 1e-15);
  const ArmModel arm = test::paper_arm();
  const PaLemmaCurve curve(arm, test::paper_q4_initial());
  const double root = pa_singular_points(curve).front();
  EXPECT_LT(pa_singularity_margin(arm, Vec2(curve.q1_of(root), root)), 1e-12);
  EXPECT_GT(pa_singularity_margin(arm, test::paper_q4_initial()), 0.1);
}

SystemSpec two_fa_arms(double distance) {
  SystemSpec spec;
  for (int i = 0; i < 2; ++i) {
    ArmSpec arm;
    arm.id = static_cast<std::uint32_t>(i + 1);
    arm.model = test::paper_arm(Vec2(4.0 * i, 0.0));
    arm.initial.q = Vec2(0.1, 1.0);
    spec.arms.push_back(arm);
  }
  spec.formations.push_back({.revision = 1, .t_effective_s = 0.0, .edges = {{0, 1, distance}}});
  return spec;
}

TEST(Analysis, ReachabilityFindsAConfigurationOrSaysWhyNot) {
  const ReachResult ok = find_reachable_configuration(two_fa_arms(1.0), {{0, 1, 1.0}}, 1e-3, 1);
  EXPECT_TRUE(ok.reachable);
  EXPECT_LT(ok.residual_max_m, 1e-4);
  const Vec2 p0 = ok.p_world_solution.segment<2>(0), p1 = ok.p_world_solution.segment<2>(2);
  EXPECT_NEAR((p0 - p1).norm(), 1.0, 1e-4);  // the solution really realises the distance

  // Bases 4 m apart with 3 m of reach each: 11 m is beyond any pair of workspace points.
  const ReachResult far = find_reachable_configuration(two_fa_arms(11.0), {{0, 1, 11.0}}, 1e-3, 1);
  EXPECT_FALSE(far.reachable);
  EXPECT_NE(far.reason.find("workspaces only allow"), std::string::npos) << far.reason;
}

TEST(Analysis, AGivenFirstTryIsSearchedFirst) {
  const SystemSpec spec = two_fa_arms(1.0);
  const ReachResult solved = find_reachable_configuration(spec, {{0, 1, 1.0}}, 1e-3, 1);
  ASSERT_TRUE(solved.reachable);
  // The paper's links are equally long, so (q1 + q2, −q2) puts the end-effector where (q1, q2)
  // does with the elbow on the other side: another exact solution, which a search from the
  // initial state would not return. Given as first_try, it is where the search stays (a step
  // from a solution lowers nothing, so Levenberg–Marquardt refuses it) and no other start runs.
  std::vector<Vec2> other_elbow;
  for (const Vec2& q : solved.q_solution) other_elbow.emplace_back(q[0] + q[1], -q[1]);
  const ReachResult again = find_reachable_configuration(spec, {{0, 1, 1.0}}, 1e-3, 1, other_elbow);
  EXPECT_TRUE(again.reachable);
  EXPECT_EQ(again.starts, 1);
  for (std::size_t i = 0; i < again.q_solution.size(); ++i) {
    EXPECT_LT((again.q_solution[i] - other_elbow[i]).norm(), 1e-9) << "arm " << i;  // a few ulps of steps
    EXPECT_GT((again.q_solution[i] - solved.q_solution[i]).norm(), 0.5) << "arm " << i;  // 2|q2|, q2 near 1 rad
  }
  EXPECT_THROW((void)find_reachable_configuration(spec, {{0, 1, 1.0}}, 1e-3, 1, {Vec2(0.0, 1.0)}),
               std::invalid_argument);  // one joint pair for two arms
}

TEST(Analysis, AnUnreachableTriangleIsDecidedWithoutRunningEveryStartToItsLimit) {
  // Each pair of distances is within the two workspaces, but 3 m > 1 m + 1 m: no triangle in the
  // plane has these sides, so only the numerical search can say so, and every start fails.
  SystemSpec spec;
  const Vec2 bases[] = {Vec2(0.0, 0.0), Vec2(4.0, 0.0), Vec2(2.0, 3.0)};
  for (int i = 0; i < 3; ++i) {
    ArmSpec arm;
    arm.id = static_cast<std::uint32_t>(i + 1);
    arm.model = test::paper_arm(bases[i]);
    arm.initial.q = Vec2(0.3 * i, 1.0);
    spec.arms.push_back(arm);
  }
  const std::vector<Edge> edges = {{0, 1, 1.0}, {1, 2, 1.0}, {0, 2, 3.0}};
  const ReachResult reach = find_reachable_configuration(spec, edges, 1e-3, 1);
  EXPECT_FALSE(reach.reachable);
  EXPECT_GT(reach.residual_max_m, 0.1);  // the best triangle misses a side by a good part of 1 m
  EXPECT_EQ(reach.starts, 24);
  // A start in a local minimum gains under 5 % in 20 iterations and is left for the next one.
  // Without that rule 1,881 iterations (most starts end when the damping passes 1e12), with it
  // 1,058: the bound lies between.
  EXPECT_LT(reach.iterations, 1400) << reach.iterations << " iterations";
}

}  // namespace
}  // namespace armada::core
