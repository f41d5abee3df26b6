// Stability of the sampled-data closed loop, linearised at a desired formation, with delays.
//
// With a delay of d_own steps between an arm's plant and its agent (plant → agent plus
// agent → plant) and d_nb further steps on neighbour links, the torque applied at step k is
//   u_i(k) = law_i(x_i(k − d_own), {p_j(k − d_own − d_nb)}),   p_j = end-effector of arm j,
// and the plant advances x(k+1) = Φ(x(k), u(k)) (the integrator over one held period). Stacking
// x(k), …, x(k − d_own) and p(k − d_own − 1), …, p(k − d_own − d_nb) gives a lifted linear map
// whose spectral radius decides local stability. The map's blocks are finite differences of the
// very functions the simulator runs (integrate, ArmController), so the prediction is about this
// code, not an idealised model.
//
// Modes at exactly 1 are structural, not instabilities: moving the whole formation along its
// equilibrium set, and each PA arm's conserved joint-1 momentum. They are counted apart.
#pragma once

#include <vector>

#include "armada/core/system.hpp"

namespace armada::core {

struct DelayStability {
  double spectral_radius = 0.0;  // largest |λ| over the non-structural modes
  int structural_modes = 0;      // |λ − 1| below the threshold
  int dimension = 0;
  [[nodiscard]] bool stable() const { return spectral_radius < 1.0; }
};

class DelayAnalysis {
 public:
  // `q_equilibrium`: per arm, a configuration realising the formation (PA arms on their curves).
  DelayAnalysis(const SystemSpec& spec, std::vector<Vec2> q_equilibrium);

  [[nodiscard]] DelayStability evaluate(double period_s, int own_delay_steps, int neighbour_delay_steps) const;

  // Smallest own delay (steps) that is unstable at this period; max_steps + 1 if none up to it.
  [[nodiscard]] int critical_own_delay(double period_s, int max_steps) const;
  // Smallest neighbour-link delay (steps, own delay 0) that is unstable; max_steps + 1 if none.
  [[nodiscard]] int critical_neighbour_delay(double period_s, int max_steps) const;
  // The control period (no delays) at which the loop loses stability, to 0.1 %; searched up to
  // max_period_s, which is returned if the loop is stable up to there.
  [[nodiscard]] double critical_period(double max_period_s) const;

 private:
  struct Blocks;
  [[nodiscard]] Blocks linearise(double period_s) const;

  const SystemSpec& spec_;
  std::vector<Vec2> q_eq_;
};

// Where a run from q(0) really settles, and how stable the loop is there: the formation's
// equilibria form a set, and the loop's stability differs over it. A run at a tenth of the
// scenario's period (which the continuous-time law approaches) gives the configuration; the
// loop is linearised there at the scenario's period.
// The loop linearised at one configuration (frozen there: along the motion the configuration is
// not an equilibrium, so this says how the loop behaves near it, not a proof).
struct PointStability {
  double t_s = 0.0;                // when the fine run passed it (0 for points of the set)
  double spectral_radius = 0.0;    // at the scenario's period, no delays
  double critical_period_s = 0.0;  // searched up to 16 periods
};

struct SettledStability {
  bool fine_run_converged = false;
  std::vector<Vec2> q_settled;
  double spectral_radius = 0.0;    // at the scenario's period, no delays
  double critical_period_s = 0.0;  // searched up to 16 periods
  std::vector<PointStability> along_motion;  // when asked: at about `motion_points` times
};
[[nodiscard]] SettledStability settled_stability(const SystemSpec& spec, int motion_points = 0);

// Other points of the formation's equilibrium set near `q_settled`: the reachability search
// started from `samples` seeded perturbations of it (FA joints by up to ±0.2 rad, PA arms moved
// along their own Lemma 2.1 curve, so it is the same set), each with the loop linearised there.
[[nodiscard]] std::vector<PointStability> equilibrium_set_stability(const SystemSpec& spec,
                                                                    const std::vector<Vec2>& q_settled,
                                                                    int samples, unsigned seed = 1);

}  // namespace armada::core
