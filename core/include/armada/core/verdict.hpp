// Why a run ended as it did, from what core::RunMonitor kept: the first line of every run's
// report and summary.json's `verdict`. In order of precedence when a run did not converge:
//   diverged           a state not finite, or a joint faster than kDivergedSpeedRadS at the end;
//   energy pumping     U = K_P V + kinetic rose by more than kPumpingRise of its value at the
//                      revision's start above its running minimum: the sampled-data loop feeds
//                      energy in (the continuous-time law only takes it out);
//   sampling           the sampled-data loop, not the integration: a joint turned more than
//                      kMaxTurnPerPeriodRad in one control period with the torque held;
//   inaccurate         a conserved quantity drifted: a PA arm's |q1 − f(q2)| beyond
//                      kLemmaDriftRad, or a free joint 1's momentum beyond kMomentumDrift; or a
//                      period's energy balance off by more than kEnergyBalanceFraction of U;
//   stalled            at rest (kinetic energy below kRestFraction of U at the start) with the
//                      distance error no longer falling: an equilibrium that is not the
//                      formation (distance-based gradient laws have such equilibria);
//   still converging   the distance error still falling at the end: with the rate of its last
//                      fifth, the time it would take to reach the tolerance;
//   not converged      none of these (moving, but not towards the formation).
// A converged run is `converged`; an inaccurate integration or an energy rise then is a warning.
// These are what the run's monitors saw; core/explain.hpp confirms the cause by rerunning, and a
// remedy appears in a text only once a rerun showed it changes the outcome.
// Thresholds and their reasons are in docs/verdicts.md; the paper's cases sit orders of
// magnitude inside each.
// Before all of these, `no data`: every link of one kind (the states to the agents, the
// positions between neighbours, or the commands to the plant) delivered nothing in the run
// (all lost, or a delay longer than the run): the control law never got what it acts on, and
// whatever the arms did follows from that.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "armada/core/monitor.hpp"
#include "armada/core/network.hpp"
#include "armada/core/system.hpp"

namespace armada::core {

enum class Verdict {
  kConverged, kStillConverging, kStalled, kEnergyPumping, kInaccurate, kDiverged, kNotConverged, kNoData, kHeld,
  kSampling
};

// "converged", "still-converging", "stalled", "energy-pumping", "inaccurate", "diverged",
// "not-converged", "no-data", "held", "sampling": what summary.json and sweep rows carry.
[[nodiscard]] const char* verdict_name(Verdict verdict);

inline constexpr double kPumpingRise = 0.01;      // paper cases: ≤ 1e-5 of U(0) (the zero-order hold)
inline constexpr double kLemmaDriftRad = 1e-6;    // paper cases: ≤ 1e-12 rad with RK4 at 1 ms
inline constexpr double kMomentumDrift = 1e-6;    // kg m²/s; paper cases: ≤ 1e-13
inline constexpr double kRestFraction = 1e-9;     // kinetic energy "at rest" against U at the start
inline constexpr double kMaxTurnPerPeriodRad = 0.1;  // paper cases: ≤ 3e-4 rad (0.3 rad/s at 1 ms)
// A period's energy balance |ΔKE − τᵀΔq| against U at the start: paper cases ≤ 1e-13 of it.
inline constexpr double kEnergyBalanceFraction = 1e-6;
inline constexpr double kStillFallingRatio = 0.99;  // error over the last fifth fell by more than 1 %
// An arm on the plant's watchdog torque (no fresh command) for this share of the run or more
// explains a run that did not converge: its agent stopped, or its command link was cut. Paper
// cases: 0; a real-time run here: a step now and then (under 0.1 %).
inline constexpr double kHeldFraction = 0.1;
inline constexpr double kHeldWarningFraction = 0.01;  // beside any verdict, worth a look

// What an energy-pumping text says of the period until a rerun has tried one (core/explain.hpp
// takes it out once one has).
inline constexpr const char* kPeriodNotTried =
    "; a shorter control period is not tried by a rerun (armada analyze --delay gives the critical one)";

struct VerdictReport {
  Verdict verdict = Verdict::kNotConverged;
  std::string text;  // one line: the cause and the number that shows it
  std::optional<double> time_left_s;          // still converging: estimated time to the tolerance
  std::optional<double> suggested_period_s;   // energy pumping: a period that would hold it (if known)
  std::vector<std::string> warnings;          // for a converged run: what still deserves a look
  std::vector<std::string> reruns;            // what the confirming reruns gave (core/explain.hpp)
  // What the reruns made of the verdict: "confirmed by rerun", "checked by rerun (neither rerun
  // converges)", "not confirmed (a rerun not tried)", "not needed"; empty before any rerun.
  std::string check;
};

// What the no-data verdict reads of a link: the run's own LinkStats, or the records a distributed
// run merges from its processes (each agent keeps the links into it).
struct LinkCount {
  LinkKind kind = LinkKind::kNeighbour;
  std::string name;  // "agent 1 -> agent 2"
  std::uint64_t sent = 0, delivered = 0, dropped = 0, in_flight_at_end = 0;
};
[[nodiscard]] std::vector<LinkCount> link_counts(const std::vector<LinkStats>& links);
// The no-data verdict's line when every link of one kind sent and delivered nothing, else nothing.
[[nodiscard]] std::optional<std::string> no_data_cause(const std::vector<LinkCount>& links);
// The warning for single links that delivered nothing, else nothing.
[[nodiscard]] std::optional<std::string> silent_links_warning(const std::vector<LinkCount>& links);

// `critical_period_s`: the control period below which the loop is stable where a run settles,
// when the caller computed it (settled_critical_period); the pumping verdict names it.
// `accuracy_monitors` false: the verdict without the sampling and inaccurate monitors (when
// reruns showed that what they saw changed nothing).
[[nodiscard]] VerdictReport judge(const SystemSpec& spec, const RunStats& stats,
                                  std::optional<double> critical_period_s = std::nullopt, bool accuracy_monitors = true);
// The monitors' findings alone, or nothing: the turn per period (sampling), a conserved
// quantity's drift (integration).
[[nodiscard]] std::optional<std::string> sampling_cause(const SystemSpec& spec, const RunStats& stats);
[[nodiscard]] std::optional<std::string> integration_drift(const SystemSpec& spec, const RunStats& stats);
// "RK4 x 4", "DORMAND_PRINCE_45", "SEMI_IMPLICIT_EULER x 8": how the run integrates.
[[nodiscard]] std::string integration_name(const SystemSpec& spec);
// "1 ms", "0.1 ms".
[[nodiscard]] std::string period_name(double period_s);

}  // namespace armada::core
