// Checks of the paper's assumptions on a concrete system, before anything runs:
//   A1 (FA: J full rank ⇔ q2 ≠ kπ), A2 (PA: J̄1·J̄2 ≠ 0 along the lemma curve), Assumption 1
//   (PA starts at rest), rigidity of the graph, and reachability of the desired distances.
#pragma once

#include <optional>
#include <vector>

#include "armada/core/system.hpp"

namespace armada::core {

// Roots of J̄1(q2)·J̄2(q2) on the arm's lemma curve for q2 ∈ (−π, π), sorted.
[[nodiscard]] std::vector<double> pa_singular_points(const PaLemmaCurve& curve);

// A1 margin: |sin q2| (0 at a singular configuration).
[[nodiscard]] double fa_singularity_margin(const Vec2& q);
// A2 margin: |J̄1 J̄2| / ‖J̄‖² = |sin 2φ|/2 for J̄ at angle φ; 0 at a singular point.
[[nodiscard]] double pa_singularity_margin(const ArmModel& arm, const Vec2& q);

// Below this rigidity margin (Formation::rigidity_margin) a target of up to 16 arms counts as
// degenerate: exactly degenerate shapes (a collinear triangle) reached within the search's
// tolerance come out near 1e-7; every shipped scenario and generated strip up to 32 arms is at
// 0.016 or more.
inline constexpr double kMinRigidityMargin = 1e-4;
// The bound for `arms` arms: kMinRigidityMargin up to 16, then falling as 1/N². A long formation
// is soft however well shaped: its softest mode bends like a beam, and its margin falls as 1/N²
// (the generated strips': 17.8/N², 1.8e-5 at 1000 arms, which the fixed bound refused as "a
// degenerate shape"). At any N the bound stays 700 times below a strip's margin.
[[nodiscard]] double min_rigidity_margin(int arms);

struct ReachResult {
  bool reachable = false;
  // Why not, when it is not: the first edge that no pair of workspace points can realise, or
  // that the numerical search could not satisfy.
  std::string reason;
  double residual_max_m = 0.0;       // max |‖z_k‖ − d_k| at the best configuration found
  std::vector<Vec2> q_solution;       // per arm; PA arms on their lemma curve
  Eigen::VectorXd p_world_solution;   // stacked end-effector positions there
  bool rigid_at_solution = false;     // infinitesimal rigidity at that configuration
  double rigidity_margin = 0.0;       // Formation::rigidity_margin there
  int starts = 0;                     // Levenberg–Marquardt starts tried
  int iterations = 0;                 // iterations over all starts: the search's cost
};

// Searches joint space (FA: q1, q2; PA: q2 with q1 = f(q2)) for a configuration that realises
// the distances, by Levenberg–Marquardt from the initial state and from seeded random starts.
// `first_try` (one joint pair per arm, PA arms' q1 ignored: they stay on their lemma curve), when
// given, is tried before the initial state (a warm start): for a scheduled change, the solution
// found for the formation before it, usually one short search away from the new one. The random
// starts are the seed's either way.
[[nodiscard]] ReachResult find_reachable_configuration(const SystemSpec& spec,
                                                       const std::vector<Edge>& edges,
                                                       double tolerance_m, unsigned seed,
                                                       const std::vector<Vec2>& first_try = {});

// Workspace radii of a two-link arm: |L1 − L2| ≤ ‖h‖ ≤ L1 + L2.
struct Annulus {
  double r_min_m = 0.0;
  double r_max_m = 0.0;
};
[[nodiscard]] Annulus workspace_annulus(const ArmModel& arm);

}  // namespace armada::core
