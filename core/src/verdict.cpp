#include "armada/core/verdict.hpp"

#include <algorithm>
#include <cmath>

#include "armada/core/format.hpp"

namespace armada::core {
namespace {

std::string ms(double s) { return format_number(std::round(s * 1e6) / 1e3) + " ms"; }
// Times to 10 ms, and below 1 s to 1 ms: a verdict's early times (U rose from t = 0.006 s to
// 0.012 s) must not read as one instant.
std::string seconds(double s) {
  const double per_s = std::fabs(s) < 1.0 ? 1000.0 : 100.0;
  return format_number(std::round(s * per_s) / per_s) + " s";
}
// "from t = A to B", in ms where seconds would print both alike.
std::string interval(double from_s, double to_s) {
  if (seconds(from_s) != seconds(to_s)) return "from t = " + seconds(from_s) + " to " + seconds(to_s);
  return "from t = " + ms(from_s) + " to " + ms(to_s);
}
std::string sci(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

}  // namespace

std::string integration_name(const SystemSpec& spec) {
  switch (spec.integrator) {
    case Integrator::kRk4: return "RK4 x " + std::to_string(spec.substeps);
    case Integrator::kSemiImplicitEuler: return "SEMI_IMPLICIT_EULER x " + std::to_string(spec.substeps);
    case Integrator::kDormandPrince45: return "DORMAND_PRINCE_45";
  }
  return "RK4";
}

std::string period_name(double period_s) { return ms(period_s); }

// The worst drift of a conserved quantity, named, or nothing within the bounds. No remedy: what
// would help is what a rerun shows (core/explain.hpp).
std::optional<std::string> integration_drift(const SystemSpec& spec, const RunStats& stats) {
  const std::string how = " with " + integration_name(spec) + " at " + ms(spec.control_period_s);
  for (std::size_t i = 0; i < stats.arms.size(); ++i) {
    const ArmStats& a = stats.arms[i];
    if (a.lemma_deviation_max_rad && *a.lemma_deviation_max_rad > kLemmaDriftRad) {
      return "arm " + std::to_string(a.id) + "'s |q1 - f(q2)| reached " + sci(*a.lemma_deviation_max_rad) +
             " rad (Lemma 2.1 keeps it 0; bound " + sci(kLemmaDriftRad) + ")" + how;
    }
    if (a.joint1_momentum_drift && *a.joint1_momentum_drift > kMomentumDrift) {
      return "arm " + std::to_string(a.id) + "'s joint-1 momentum, conserved while joint 1 gets no torque, drifted by " +
             sci(*a.joint1_momentum_drift) + " kg m^2/s (bound " + sci(kMomentumDrift) + ")" + how;
    }
  }
  if (stats.energy_balance_error_j > kEnergyBalanceFraction * std::max(stats.energy_initial, 1e-300)) {
    return "a period's energy balance (the kinetic energy must change by exactly the held torque's work) is off by " +
           sci(stats.energy_balance_error_j) + " J at t = " + seconds(stats.energy_balance_error_at_s) + " (bound " +
           sci(kEnergyBalanceFraction) + " of U at the start, " + sci(stats.energy_initial) + " J)" + how;
  }
  return std::nullopt;
}

// A joint turning a large angle while its torque is held for one period: the sampled-data loop
// cannot follow the motion, however finely it is integrated.
std::optional<std::string> sampling_cause(const SystemSpec& spec, const RunStats& stats) {
  const double turn = stats.max_joint_speed_rad_s * spec.control_period_s;
  if (turn <= kMaxTurnPerPeriodRad) return std::nullopt;
  return "a joint turned " + sci(turn) + " rad in one control period of " + ms(spec.control_period_s) +
         " with the torque held (" + sci(stats.max_joint_speed_rad_s) + " rad/s at t = " +
         seconds(stats.max_joint_speed_at_s) + "; bound " + format_number(kMaxTurnPerPeriodRad) + " rad)";
}

namespace {

// U rose by more than the bound above its running minimum at some time.
bool energy_rose(const RunStats& stats) {
  return stats.energy_rise > kPumpingRise * std::max(stats.energy_rise_base, 1e-300);
}

// And it stayed up: U at the end is still above the revision's lowest by more than the bound
// (a transient rise the damping then took out is a warning, the run is judged on what followed).
bool pumping(const RunStats& stats) {
  return energy_rose(stats) &&
         stats.energy_final - stats.energy_min_last > kPumpingRise * std::max(stats.energy_rise_base, 1e-300);
}

std::string pumping_text(const SystemSpec& spec, const RunStats& stats, std::optional<double> critical) {
  std::string text = "the sampled-data loop pumps energy: U rose by " + sci(stats.energy_rise) + " (" +
                     sci(stats.energy_rise / std::max(stats.energy_rise_base, 1e-300)) + " times its start value) " +
                     interval(stats.energy_rise_from_s, stats.energy_rise_to_s) + " at a control period of " +
                     ms(spec.control_period_s);
  if (critical && *critical < spec.control_period_s) {
    text += "; where a finer run settles the loop is stable below " + ms(*critical);
  }
  return text + kPeriodNotTried;
}

// The last fifth of the run's trend, within its last revision.
std::pair<const TrendSample*, const TrendSample*> last_fifth(const RunStats& stats) {
  if (stats.trend.size() < 2) return {nullptr, nullptr};
  const TrendSample& last = stats.trend.back();
  const double from = last.t_s - 0.2 * (last.t_s - stats.trend.front().t_s);
  const TrendSample* start = nullptr;
  for (const TrendSample& s : stats.trend) {
    if (s.revision == last.revision && s.t_s >= from) {
      start = &s;
      break;
    }
  }
  if (start == nullptr || start == &last) return {nullptr, nullptr};
  return {start, &last};
}

const char* kind_phrase(LinkKind kind) {
  switch (kind) {
    case LinkKind::kPlantToAgent: return "joint state from the plant to an agent";
    case LinkKind::kNeighbour: return "position between neighbours";
    case LinkKind::kAgentToPlant: return "command from an agent to the plant";
  }
  return "message";
}

// Why a link delivered nothing: "all 501 lost", "in flight at the end: a delay longer than the run".
std::string why_nothing(const LinkCount& l) {
  if (l.in_flight_at_end > 0) return "in flight at the end: a delay longer than the run";
  return "all " + std::to_string(l.dropped) + " lost";
}

}  // namespace

std::vector<LinkCount> link_counts(const std::vector<LinkStats>& links) {
  std::vector<LinkCount> out;
  out.reserve(links.size());
  for (const LinkStats& l : links) {
    out.push_back({.kind = l.link.kind, .name = l.link.name(), .sent = l.sent, .delivered = l.delivered,
                   .dropped = l.dropped, .in_flight_at_end = l.in_flight_at_end});
  }
  return out;
}

std::optional<std::string> no_data_cause(const std::vector<LinkCount>& links) {
  for (const LinkKind kind : {LinkKind::kPlantToAgent, LinkKind::kNeighbour, LinkKind::kAgentToPlant}) {
    std::size_t of_kind = 0, silent = 0;
    const LinkCount* example = nullptr;
    for (const LinkCount& l : links) {
      if (l.kind != kind) continue;
      ++of_kind;
      if (l.sent > 0 && l.delivered == 0) {
        ++silent;
        if (example == nullptr) example = &l;
      }
    }
    if (of_kind > 0 && silent == of_kind) {
      return std::string("no data: not one ") + kind_phrase(kind) + " was delivered in the run, on any of the " +
             std::to_string(of_kind) + " links (" + example->name + ": " + why_nothing(*example) +
             "); the control law never got what it acts on";
    }
  }
  return std::nullopt;
}

std::optional<std::string> silent_links_warning(const std::vector<LinkCount>& links) {
  std::string names;
  std::size_t count = 0;
  for (const LinkCount& l : links) {
    if (l.sent == 0 || l.delivered > 0) continue;
    if (++count <= 3) names += (names.empty() ? "" : ", ") + l.name + " (" + why_nothing(l) + ")";
  }
  if (count == 0) return std::nullopt;
  return std::to_string(count) + " link(s) delivered nothing in the run: " + names + (count > 3 ? ", ..." : "");
}

const char* verdict_name(Verdict verdict) {
  switch (verdict) {
    case Verdict::kConverged: return "converged";
    case Verdict::kStillConverging: return "still-converging";
    case Verdict::kStalled: return "stalled";
    case Verdict::kEnergyPumping: return "energy-pumping";
    case Verdict::kInaccurate: return "inaccurate";
    case Verdict::kDiverged: return "diverged";
    case Verdict::kNotConverged: return "not-converged";
    case Verdict::kNoData: return "no-data";
    case Verdict::kHeld: return "held";
    case Verdict::kSampling: return "sampling";
  }
  return "not-converged";
}

// The arm held longest on the watchdog's torque, and its share of the run.
struct Held {
  const WatchdogStats* arm = nullptr;
  double fraction = 0.0;
};
Held longest_held(const RunStats& stats) {
  Held h;
  for (const WatchdogStats& w : stats.watchdog) {
    const double fraction = static_cast<double>(w.safe_steps) / static_cast<double>(std::max<std::int64_t>(stats.steps, 1));
    if (fraction > h.fraction) h = {.arm = &w, .fraction = fraction};
  }
  return h;
}
std::string held_text(const RunStats& stats, const Held& h) {
  char share[32];
  std::snprintf(share, sizeof share, "%.3g %%", 100.0 * h.fraction);
  return "arm " + std::to_string(h.arm->arm_id) + " was held on the plant's watchdog torque for " +
         std::to_string(h.arm->safe_steps) + " of " + std::to_string(stats.steps) + " steps (" + share + ", " +
         std::to_string(h.arm->engagements) + " time(s)): no fresh command came from its agent (it stopped, or its "
         "command link was cut)";
}

VerdictReport judge(const SystemSpec& spec, const RunStats& stats, std::optional<double> critical_period_s,
                    bool accuracy_monitors) {
  VerdictReport r;
  const Held held = longest_held(stats);
  if (held.arm != nullptr && held.fraction >= kHeldWarningFraction && !(held.fraction >= kHeldFraction && !stats.converged)) {
    r.warnings.push_back(held_text(stats, held));
  }
  const std::optional<std::string> drift = accuracy_monitors ? integration_drift(spec, stats) : std::nullopt;
  const std::optional<std::string> sampled = accuracy_monitors ? sampling_cause(spec, stats) : std::nullopt;
  const bool blown_up = stats.diverged_at_s || (!stats.trend.empty() && stats.max_joint_speed_rad_s > kDivergedSpeedRadS &&
                                                 stats.trend.back().kinetic_j > stats.energy_initial);
  const std::vector<LinkCount> links = link_counts(stats.links);
  const std::optional<std::string> silent = silent_links_warning(links);
  if (stats.converged && !blown_up) {
    if (silent) r.warnings.push_back(*silent);
    r.verdict = Verdict::kConverged;
    r.text = "converged";
    if (sampled) r.warnings.push_back("sampling: " + *sampled);
    if (drift) r.warnings.push_back("integration inaccurate: " + *drift);
    if (energy_rose(stats)) r.warnings.push_back(pumping_text(spec, stats, critical_period_s));
    return r;
  }
  // Nothing ever came on one kind of link: that, not what the arms then did, is why.
  if (const std::optional<std::string> cut = no_data_cause(links)) {
    r.verdict = Verdict::kNoData;
    r.text = *cut;
    return r;
  }
  if (silent) r.warnings.push_back(*silent);
  // An arm left without commands for a tenth of the run: that, not what the others then did.
  if (!blown_up && held.arm != nullptr && held.fraction >= kHeldFraction) {
    r.verdict = Verdict::kHeld;
    r.text = held_text(stats, held) + ", so the arm could not take its place in the formation";
    return r;
  }
  // A rise that did not stay: said, and the run judged on what followed.
  if (!blown_up && energy_rose(stats) && !pumping(stats)) {
    r.warnings.push_back("a transient energy rise: " + pumping_text(spec, stats, critical_period_s));
  }
  if (blown_up) {
    r.verdict = Verdict::kDiverged;
    r.text = stats.diverged_at_s ? "diverged at t = " + seconds(*stats.diverged_at_s) + " (a state not finite)"
                                 : "diverged: a joint reached " + sci(stats.max_joint_speed_rad_s) + " rad/s and the arms "
                                   "end with more kinetic energy than they started with potential energy";
    if (pumping(stats)) r.text += "; before it, " + pumping_text(spec, stats, critical_period_s);
    if (pumping(stats) && critical_period_s && *critical_period_s < spec.control_period_s) {
      r.suggested_period_s = critical_period_s;
    }
    if (sampled) r.warnings.push_back("sampling too: " + *sampled);
    if (drift) r.warnings.push_back("integration inaccurate too: " + *drift);
    return r;
  }
  if (pumping(stats)) {
    r.verdict = Verdict::kEnergyPumping;
    r.text = pumping_text(spec, stats, critical_period_s);
    if (critical_period_s && *critical_period_s < spec.control_period_s) r.suggested_period_s = critical_period_s;
    if (sampled) r.warnings.push_back("sampling too: " + *sampled);
    if (drift) r.warnings.push_back("integration inaccurate too: " + *drift);
    return r;
  }
  if (sampled) {
    r.verdict = Verdict::kSampling;
    r.text = "sampling: " + *sampled;
    if (drift) r.warnings.push_back("integration inaccurate too: " + *drift);
    return r;
  }
  if (drift) {
    r.verdict = Verdict::kInaccurate;
    r.text = "integration inaccurate: " + *drift;
    return r;
  }
  const auto [start, last] = last_fifth(stats);
  if (start != nullptr && last->max_error_m < kStillFallingRatio * start->max_error_m && last->max_error_m > 0) {
    // Exponential decay at the last fifth's rate.
    const double rate = std::log(start->max_error_m / last->max_error_m) / (last->t_s - start->t_s);
    r.verdict = Verdict::kStillConverging;
    r.time_left_s = std::log(last->max_error_m / spec.tolerance_m) / rate;
    r.text = "still converging: the largest distance error fell from " + sci(start->max_error_m) + " to " +
             sci(last->max_error_m) + " m over the last " + seconds(last->t_s - start->t_s) + "; at that rate about " +
             seconds(*r.time_left_s) + " more to the tolerance";
    return r;
  }
  if (stats.kinetic_final_j <= kRestFraction * std::max(stats.energy_initial, 1e-300)) {
    r.verdict = Verdict::kStalled;
    r.text = "stalled at an equilibrium that is not the formation: at rest (kinetic energy " + sci(stats.kinetic_final_j) +
             " J) with the largest distance error " + sci(stats.max_distance_error_m) + " m, V = " +
             sci(stats.potential_final) + " (a critical point of the distance potential; other starts avoid it)";
    return r;
  }
  r.verdict = Verdict::kNotConverged;
  r.text = "not converged: still moving (kinetic energy " + sci(stats.kinetic_final_j) +
           " J) without the distance error falling; largest error " + sci(stats.max_distance_error_m) + " m";
  return r;
}

}  // namespace armada::core
