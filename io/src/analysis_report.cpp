#include "armada/io/analysis_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <vector>

#include "armada/core/analysis.hpp"
#include "armada/core/delay_analysis.hpp"
#include "armada/core/format.hpp"

namespace armada::io {

namespace {

using core::format_significant;

// Above this spectral radius the sampled-data loop is unstable (1, and round-off of the
// eigensolver).
constexpr double kUnstableRadius = 1.0 + 1e-9;

[[nodiscard]] bool unstable(double spectral_radius) { return spectral_radius > kUnstableRadius; }

// The first revision's graph: rigid, minimally rigid, and its rank where the arms start.
void add_rigidity(armada::record::Analysis& a, const core::SystemSpec& spec) {
  const std::vector<core::Edge>& edges = spec.formations.front().edges;
  a.set_edge_count(static_cast<std::uint32_t>(edges.size()));
  const core::Formation graph(spec.arm_count(), edges);
  a.set_generically_rigid(graph.generically_rigid());
  a.set_minimally_rigid(graph.minimally_rigid());
  Eigen::VectorXd p0(2 * spec.arm_count());
  for (int i = 0; i < spec.arm_count(); ++i) {
    const core::ArmSpec& arm = spec.arms[static_cast<std::size_t>(i)];
    p0.segment<2>(2 * i) = core::ee_position(arm.model, arm.initial.q);
  }
  a.set_rigidity_rank_initial(static_cast<std::uint32_t>(graph.rigidity_rank(p0)));
}

// The configuration the reachability search finds for the first revision, and its rigidity.
core::ReachResult add_reach(armada::record::Analysis& a, const LoadedScenario& scenario) {
  const core::SystemSpec& spec = scenario.spec;
  const core::ReachResult reach = core::find_reachable_configuration(spec, spec.formations.front().edges,
                                                                     spec.tolerance_m,
                                                                     static_cast<unsigned>(scenario.seed));
  a.set_reachable(reach.reachable);
  a.set_reach_reason(reach.reason);
  a.set_reach_residual_m(reach.residual_max_m);
  a.set_infinitesimally_rigid_target(reach.rigid_at_solution);
  a.set_rigidity_margin_target(reach.rigidity_margin);
  return reach;
}

// The problems with the graph and the configuration found; false when there are any.
bool judge_rigidity_and_reach(armada::record::Analysis& a, const core::SystemSpec& spec,
                              const core::ReachResult& reach) {
  bool ok = a.generically_rigid() && reach.reachable && reach.rigid_at_solution;
  const double min_margin = core::min_rigidity_margin(spec.arm_count());
  if (reach.reachable && reach.rigidity_margin < min_margin) {
    ok = false;
    a.add_problems("the formation is degenerate where it is reached (rigidity margin " +
                   core::format_number(reach.rigidity_margin) + " < " + core::format_number(min_margin) +
                   ", e.g. a triangle close to collinear): not infinitesimally rigid in practice, the law cannot hold it");
  }
  if (!a.minimally_rigid()) a.add_problems("graph is not minimally rigid");
  if (!reach.reachable) a.add_problems("unreachable: " + reach.reason);
  return ok;
}

// Per arm: its singularity margins at the start and at the configuration found, and for a PA arm
// its lemma curve and singular points; false when a PA arm does not start at rest.
bool add_arms(armada::record::Analysis& a, const core::SystemSpec& spec, const core::ReachResult& reach) {
  bool ok = true;
  for (int i = 0; i < spec.arm_count(); ++i) {
    const core::ArmSpec& arm = spec.arms[static_cast<std::size_t>(i)];
    auto* out = a.add_arms();
    out->set_id(arm.id);
    out->set_actuation(actuation_label(arm.actuation));
    out->set_at_rest(arm.initial.q_dot.norm() == 0.0);
    const bool pa = arm.actuation == core::Actuation::kPassiveActive;
    out->set_singularity_margin_initial(pa ? core::pa_singularity_margin(arm.model, arm.initial.q)
                                           : core::fa_singularity_margin(arm.initial.q));
    if (!reach.q_solution.empty()) {
      const core::Vec2& q = reach.q_solution[static_cast<std::size_t>(i)];
      out->add_q_target_rad(q[0]);
      out->add_q_target_rad(q[1]);
      out->set_singularity_margin_target(pa ? core::pa_singularity_margin(arm.model, q)
                                            : core::fa_singularity_margin(q));
    }
    if (pa) {
      const core::PaLemmaCurve curve(arm.model, arm.initial.q);
      out->set_lemma_gamma(curve.gamma());
      out->set_lemma_rho(curve.rho());
      out->set_lemma_eta(curve.eta());
      double nearest = std::numeric_limits<double>::infinity();
      for (double root : core::pa_singular_points(curve)) {
        out->add_singular_points_q2_rad(root);
        nearest = std::min(nearest, std::abs(root - arm.initial.q[1]));
      }
      out->set_nearest_singular_point_rad(nearest);
      if (!out->at_rest()) {
        ok = false;
        a.add_problems("arm " + std::to_string(arm.id) + " is PA and not at rest (Assumption 1)");
      }
    }
  }
  return ok;
}

// Where the delay searches stop short of what was asked, and why.
void warn_delay_search_limits(armada::record::Analysis& a, int arm_count, const DelayOptions& delay,
                              const DelaySearchLimits& limits) {
  // Each evaluation is a dense eigenproblem of 4N + 2N·(neighbour delay) or 4N·(own delay + 1)
  // dimensions: its memory grows with the square, its time with the cube. The searches stop
  // where it would pass kMaxDelayDimension, and say so.
  if (limits.neighbour_steps < delay.max_neighbour_delay_steps) {
    a.add_warnings("the neighbour-delay search stops at " + std::to_string(limits.neighbour_steps) + " steps, not " +
                   std::to_string(delay.max_neighbour_delay_steps) + ": with " + std::to_string(arm_count) +
                   " arms a longer delay makes an eigenproblem of over " + std::to_string(kMaxDelayDimension) +
                   " dimensions");
  }
  if (limits.own_steps < delay.max_own_delay_steps) {
    a.add_warnings("the plant<->agent delay search stops at " + std::to_string(limits.own_steps) + " steps, not " +
                   std::to_string(delay.max_own_delay_steps) + ": with " + std::to_string(arm_count) +
                   " arms a longer delay makes an eigenproblem of over " + std::to_string(kMaxDelayDimension) +
                   " dimensions");
  }
}

// The loop linearised at the configuration found: its critical period, and at the scenario's
// period and half of it, its spectral radius and the delays it stands.
void add_delay_rates(armada::record::DelayReport& report, const core::DelayAnalysis& lin, const core::SystemSpec& spec,
                     const DelaySearchLimits& limits) {
  report.set_structural_modes(static_cast<std::uint32_t>(lin.evaluate(spec.control_period_s, 0, 0).structural_modes));
  report.set_critical_period_s(lin.critical_period(16.0 * spec.control_period_s));
  for (double period : {spec.control_period_s, 0.5 * spec.control_period_s}) {
    auto* rate = report.add_rates();
    rate->set_period_s(period);
    rate->set_spectral_radius(lin.evaluate(period, 0, 0).spectral_radius);
    const int own = lin.critical_own_delay(period, limits.own_steps);
    rate->set_critical_own_delay_steps(static_cast<std::uint32_t>(own));
    rate->set_critical_own_delay_s(own * period);
    const int nb = lin.critical_neighbour_delay(period, limits.neighbour_steps);
    rate->set_neighbour_boundary_found(nb <= limits.neighbour_steps);
    const int shown = std::min(nb, limits.neighbour_steps);
    rate->set_critical_neighbour_delay_steps(static_cast<std::uint32_t>(shown));
    rate->set_critical_neighbour_delay_s(shown * period);
  }
}

// The loop unstable where the search put the arms, or where a run from q(0) settles: a problem
// when a run settles where it is unstable, else a warning. False when it is a problem.
bool judge_settled_stability(armada::record::Analysis& a, const core::SystemSpec& spec, double radius_at_found,
                             const core::SettledStability& settled) {
  const double period_ms = spec.control_period_s * 1e3;
  const bool settled_unstable = unstable(settled.spectral_radius);
  if (unstable(radius_at_found)) {
    const std::string at_found = "the sampled-data loop linearised at the formation the reachability search found is "
                                 "unstable at the scenario's control period " +
                                 core::format_number(period_ms) + " ms (spectral radius " +
                                 core::format_number(radius_at_found) + ")";
    if (!settled.fine_run_converged || settled_unstable) {
      a.add_problems(at_found + ", and so it is where a run from q(0) settles (spectral radius " +
                     core::format_number(settled.spectral_radius) + "): shorten the period below the critical " +
                     core::format_number(settled.critical_period_s * 1e3) + " ms");
      return false;
    }
    a.add_warnings(at_found + "; where a run from q(0) settles it is stable (spectral radius " +
                   core::format_number(settled.spectral_radius) + ", critical period " +
                   core::format_number(settled.critical_period_s * 1e3) +
                   " ms): other starts may settle where it is not");
  } else if (settled.fine_run_converged && settled_unstable) {
    a.add_problems("the sampled-data loop is unstable at the scenario's control period " + core::format_number(period_ms) +
                   " ms where a run from q(0) settles (spectral radius " + core::format_number(settled.spectral_radius) +
                   "): shorten the period below the critical " + core::format_number(settled.critical_period_s * 1e3) + " ms");
    return false;
  }
  return true;
}

// On the way: the frozen loop unstable at some configurations the run passes (a warning, when it
// is stable where it settles).
void warn_unstable_on_the_way(armada::record::Analysis& a, const core::SystemSpec& spec,
                              const core::SettledStability& settled) {
  double first = -1.0, last = -1.0, worst = 1e300;
  for (const core::PointStability& p : settled.along_motion) {
    worst = std::min(worst, p.critical_period_s);
    if (unstable(p.spectral_radius)) {
      if (first < 0) first = p.t_s;
      last = p.t_s;
    }
  }
  if (first >= 0 && !unstable(settled.spectral_radius)) {
    a.add_warnings("on the way to where it settles the loop, frozen at the configurations a run passes, is unstable at " +
                   core::format_number(spec.control_period_s * 1e3) + " ms from t = " + core::format_number(first) +
                   " to " + core::format_number(last) + " s (critical period down to " +
                   core::format_number(worst * 1e3) + " ms there): a transient, but a slower one could pump energy");
  }
}

// Other points of the equilibrium set near where the run settles, unstable at the period: a
// disturbed run may not settle (a warning, when it is stable where it settles).
void warn_unstable_around(armada::record::Analysis& a, const core::SystemSpec& spec,
                          const core::SettledStability& settled, const std::vector<core::PointStability>& around) {
  if (around.empty()) return;
  double low = 1e300, high = 0.0;
  int unstable_points = 0;
  for (const core::PointStability& p : around) {
    low = std::min(low, p.critical_period_s);
    high = std::max(high, p.critical_period_s);
    unstable_points += unstable(p.spectral_radius);
  }
  if (unstable_points > 0 && !unstable(settled.spectral_radius)) {
    a.add_warnings("near where a run from q(0) settles, " + std::to_string(unstable_points) + " of " +
                   std::to_string(around.size()) + " other points of the formation's equilibrium set are unstable at " +
                   core::format_number(spec.control_period_s * 1e3) + " ms (critical period " +
                   core::format_number(low * 1e3) + " to " + core::format_number(high * 1e3) +
                   " ms over them): a disturbed run may not settle");
  }
}

// `--delay`: the loop's stability under sampling and delay at the configuration found, and where
// a run really settles. False when that shows a problem.
bool add_delay_analysis(armada::record::Analysis& a, const core::SystemSpec& spec, const core::ReachResult& reach,
                        const DelayOptions& delay) {
  const DelaySearchLimits limits = delay_search_limits(spec.arm_count(), delay);
  warn_delay_search_limits(a, spec.arm_count(), delay, limits);
  const core::DelayAnalysis lin(spec, reach.q_solution);
  auto* report = a.mutable_delay();
  add_delay_rates(*report, lin, spec, limits);
  // The formation's equilibria form a set, and the loop's stability differs over it: what
  // counts is where a run really settles (a run at a tenth of the period, which the
  // continuous-time law approaches), the way there, and the set around that point.
  //   unstable where the run settles: it cannot settle there — a problem;
  //   unstable at the configuration the search found, on the way, or elsewhere on the set
  //   near where it settles: a warning (other starts or disturbances may go there).
  const double radius = report->rates(0).spectral_radius();
  const core::SettledStability settled = core::settled_stability(spec, delay.motion_points);
  report->set_settled_run_converged(settled.fine_run_converged);
  report->set_settled_spectral_radius(settled.spectral_radius);
  report->set_settled_critical_period_s(settled.critical_period_s);
  for (const core::PointStability& p : settled.along_motion) {
    auto* out = report->add_along_motion();
    out->set_t_s(p.t_s);
    out->set_spectral_radius(p.spectral_radius);
    out->set_critical_period_s(p.critical_period_s);
  }
  const std::vector<core::PointStability> around =
      settled.fine_run_converged ? core::equilibrium_set_stability(spec, settled.q_settled, delay.set_points)
                                 : std::vector<core::PointStability>{};
  for (const core::PointStability& p : around) {
    auto* out = report->add_equilibrium_set();
    out->set_spectral_radius(p.spectral_radius);
    out->set_critical_period_s(p.critical_period_s);
  }
  const bool ok = judge_settled_stability(a, spec, radius, settled);
  warn_unstable_on_the_way(a, spec, settled);
  warn_unstable_around(a, spec, settled, around);
  return ok;
}

}  // namespace

DelaySearchLimits delay_search_limits(int arm_count, const DelayOptions& delay) {
  const int n = std::max(arm_count, 1);
  return {.own_steps = std::clamp(kMaxDelayDimension / (4 * n) - 1, 0, delay.max_own_delay_steps),
          .neighbour_steps = std::clamp((kMaxDelayDimension - 4 * n) / (2 * n), 0, delay.max_neighbour_delay_steps)};
}

armada::record::Analysis analyze(const LoadedScenario& scenario, const DelayOptions& delay) {
  const core::SystemSpec& spec = scenario.spec;
  if (delay.enabled && 6 * spec.arm_count() > kMaxDelayDimension) {
    throw ScenarioError(scenario.path + ": --delay handles up to " + std::to_string(kMaxDelayDimension / 6) +
                        " arms (its eigenproblems have 4N + 2N·delay dimensions), not " +
                        std::to_string(spec.arm_count()));
  }
  armada::record::Analysis a;
  a.set_scenario(scenario.proto.name().empty() ? scenario.path : scenario.proto.name());
  a.set_arm_count(static_cast<std::uint32_t>(spec.arm_count()));
  add_rigidity(a, spec);
  const core::ReachResult reach = add_reach(a, scenario);
  bool ok = judge_rigidity_and_reach(a, spec, reach);
  const bool arms_ok = add_arms(a, spec, reach);
  ok = ok && arms_ok;
  if (delay.enabled && reach.reachable) {
    const bool delay_ok = add_delay_analysis(a, spec, reach, delay);
    ok = ok && delay_ok;
  }
  a.set_ok(ok);
  return a;
}

std::string describe(const armada::record::Analysis& a) {
  std::ostringstream out;
  out << a.scenario() << ": " << a.arm_count() << " arms, " << a.edge_count() << " edges\n";
  out << "  rigidity: " << (a.generically_rigid() ? "rigid" : "NOT rigid")
      << (a.minimally_rigid() ? ", minimally rigid" : ", not minimally rigid")
      << "; rank at the initial configuration " << a.rigidity_rank_initial() << " (need "
      << (2 * a.arm_count() - 3) << ")\n";
  out << "  reachable: " << (a.reachable() ? "yes" : "NO") << " (residual "
      << format_significant(a.reach_residual_m(), 3) << " m"
      << (a.infinitesimally_rigid_target() ? ", infinitesimally rigid there" : ", NOT rigid there")
      << ")" << (a.reach_reason().empty() ? "" : ": " + a.reach_reason()) << "\n";
  for (const auto& arm : a.arms()) {
    out << "  arm " << arm.id() << " (" << arm.actuation() << "): "
        << (arm.actuation() == "PA" ? "A2" : "A1") << " margin at start "
        << format_significant(arm.singularity_margin_initial(), 4) << ", at target "
        << format_significant(arm.singularity_margin_target(), 4)
        << (arm.at_rest() ? ", at rest" : ", moving at start");
    if (arm.actuation() == "PA") {
      out << "\n    lemma: gamma " << format_significant(arm.lemma_gamma(), 6) << ", rho "
          << format_significant(arm.lemma_rho(), 6) << ", eta " << format_significant(arm.lemma_eta(), 6)
          << "\n    singular points q2 (J1bar*J2bar = 0):";
      for (double r : arm.singular_points_q2_rad()) out << " " << format_significant(r, 5);
      out << "; nearest to q2(0): " << format_significant(arm.nearest_singular_point_rad(), 4) << " rad";
    }
    out << "\n";
  }
  if (a.has_delay()) {
    const auto& d = a.delay();
    out << "  delay stability (loop linearised at that configuration; " << d.structural_modes()
        << " structural modes at 1 left out):\n"
        << "    control period, no delay: unstable above T = " << format_significant(d.critical_period_s() * 1e3, 4)
        << " ms\n";
    for (const auto& r : d.rates()) {
      out << "    at T = " << format_significant(r.period_s() * 1e3, 4) << " ms: spectral radius "
          << format_significant(r.spectral_radius(), 8) << "; plant<->agent delay unstable from "
          << r.critical_own_delay_steps() << " steps (" << format_significant(r.critical_own_delay_s() * 1e3, 4)
          << " ms); neighbour-link delay ";
      if (r.neighbour_boundary_found()) {
        out << "unstable from " << r.critical_neighbour_delay_steps() << " steps ("
            << format_significant(r.critical_neighbour_delay_s() * 1e3, 4) << " ms)\n";
      } else {
        out << "stable up to the " << r.critical_neighbour_delay_steps() << "-step search limit ("
            << format_significant(r.critical_neighbour_delay_s() * 1e3, 4) << " ms)\n";
      }
    }
    // Where a run really goes: the fine run's way, where it settles, the set around it.
    const auto range = [](const auto& points) {
      double low = 1e300, high = 0.0;
      for (const auto& p : points) {
        low = std::min(low, p.critical_period_s());
        high = std::max(high, p.critical_period_s());
      }
      return format_significant(low * 1e3, 4) + " to " + format_significant(high * 1e3, 4) + " ms";
    };
    if (d.along_motion_size() > 0) {
      out << "    along the motion (a run at T/10, the loop frozen at " << d.along_motion_size()
          << " of its configurations): critical period " << range(d.along_motion()) << "\n";
    }
    if (d.has_settled_critical_period_s()) {
      out << "    where that run settles" << (d.settled_run_converged() ? "" : " (it had not settled at its end)")
          << ": critical period " << format_significant(d.settled_critical_period_s() * 1e3, 4) << " ms, spectral radius "
          << format_significant(d.settled_spectral_radius(), 8) << " at T\n";
    }
    if (d.equilibrium_set_size() > 0) {
      out << "    over " << d.equilibrium_set_size() << " other points of the equilibrium set near it: critical period "
          << range(d.equilibrium_set()) << "\n";
    }
  }
  for (const auto& w : a.warnings()) out << "  warning: " << w << "\n";
  for (const auto& p : a.problems()) out << "  problem: " << p << "\n";
  out << (a.ok() ? "OK" : "PROBLEMS FOUND") << "\n";
  return out.str();
}

}  // namespace armada::io
