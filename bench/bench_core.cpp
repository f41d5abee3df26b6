// Costs of the hot path: what one agent computes per control step, and what the plant
// integrates per arm per step. Run: build/armada_bench (not part of the test suite's pass/fail).
#include <numbers>

#include <benchmark/benchmark.h>

#include "armada/core/closed_loop.hpp"
#include "armada/core/control.hpp"
#include "armada/core/integrator.hpp"

namespace {

using armada::core::Vec2;

armada::core::ArmModel paper_arm() {
  armada::core::ArmModel arm;
  arm.link1 = {.mass_kg = 1.2, .inertia_kg_m2 = 0.2250, .length_m = 1.5, .com_distance_m = 0.75};
  arm.link2 = {.mass_kg = 1.0, .inertia_kg_m2 = 0.1875, .length_m = 1.5, .com_distance_m = 0.75};
  return arm;
}

void BM_AgentControlStep(benchmark::State& state, armada::core::Actuation actuation, bool encoder) {
  const armada::core::ArmController controller(paper_arm(), actuation, {800.0, 600.0}, encoder,
                                               Vec2(-std::numbers::pi / 2, -std::numbers::pi / 3));
  const std::vector<armada::core::NeighbourTerm> terms = {{Vec2(2.7, 1.3), 0.4}, {Vec2(2.2, 1.8), 0.4},
                                                          {Vec2(2.7, 1.8), 0.5657}};
  Vec2 q(-1.5, -1.0), q_dot(0.01, -0.02);
  for (auto _ : state) {
    const Vec2 p = controller.ee_position(q);
    benchmark::DoNotOptimize(p);
    const Vec2 tau = controller.torque(q, q_dot, terms);
    benchmark::DoNotOptimize(tau);
  }
}
BENCHMARK_CAPTURE(BM_AgentControlStep, fa, armada::core::Actuation::kFullyActuated, true);
BENCHMARK_CAPTURE(BM_AgentControlStep, pa, armada::core::Actuation::kPassiveActive, true);
BENCHMARK_CAPTURE(BM_AgentControlStep, pa_without_encoder, armada::core::Actuation::kPassiveActive, false);

void BM_PlantArmPeriod(benchmark::State& state, armada::core::Integrator integrator) {
  const armada::core::ArmModel arm = paper_arm();
  armada::core::ArmState s{.q = Vec2(0.3, 1.0), .q_dot = Vec2(0.1, -0.2)};
  for (auto _ : state) {
    s = armada::core::integrate(arm, s, Vec2(1.0, -1.0), 1e-3, 4, integrator);
    benchmark::DoNotOptimize(s);
  }
}
BENCHMARK_CAPTURE(BM_PlantArmPeriod, rk4_4_substeps, armada::core::Integrator::kRk4);
BENCHMARK_CAPTURE(BM_PlantArmPeriod, semi_implicit_4_substeps, armada::core::Integrator::kSemiImplicitEuler);

}  // namespace

BENCHMARK_MAIN();
