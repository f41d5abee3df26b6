#include <gtest/gtest.h>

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

}  // namespace
}  // namespace armada::core
