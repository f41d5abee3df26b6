#include "armada/core/explain.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "armada/core/closed_loop.hpp"
#include "armada/core/format.hpp"

namespace armada::core {
namespace {

// Arm-substeps a run of this spec integrates (Dormand–Prince's own steps are not known ahead:
// its first step's count stands for them).
double work_of(const SystemSpec& spec) {
  // Dormand–Prince adapts its steps: counted at kDopriWorkFactor times its first step's count,
  // as in a fast transient (a smooth run takes fewer).
  const double per_period = spec.integrator == Integrator::kDormandPrince45 ? kDopriWorkFactor * spec.substeps : spec.substeps;
  return static_cast<double>(spec.arm_count()) * static_cast<double>(spec.step_count()) * per_period;
}

std::string sci_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2g", v);
  return buf;
}

std::string seconds_text(double s) { return format_number(std::round(s * 10.0) / 10.0) + " s"; }

Rerun run(const SystemSpec& spec, std::string setting) {
  Rerun r;
  r.setting = std::move(setting);
  if (work_of(spec) > kRerunWork) {
    r.not_tried = "it would integrate " + format_number(std::round(work_of(spec) / 1e6)) + "e6 arm-substeps, more than the " +
                  format_number(kRerunWork / 1e6) + "e6 a rerun may";
    return r;
  }
  const RunStats stats = simulate(spec);
  r.tried = true;
  r.converged = stats.converged;
  r.settle_time_s = stats.settle_time_s;
  r.max_error_final_m = stats.max_distance_error_m;
  r.verdict = judge(spec, stats).verdict;
  for (const ArmStats& a : stats.arms) r.ee_final.push_back(a.p_world_ee_final);
  return r;
}

bool converged(const Rerun& r) { return r.tried && r.converged; }

}  // namespace

double motion_difference_m(const SystemSpec& spec) { return 0.1 * spec.tolerance_m; }

double ends_apart_m(const RunStats& stats, const Rerun& rerun) {
  double apart = 0.0;
  for (std::size_t i = 0; i < stats.arms.size() && i < rerun.ee_final.size(); ++i) {
    const double d = (stats.arms[i].p_world_ee_final - rerun.ee_final[i]).norm();
    if (!std::isfinite(d)) return std::numeric_limits<double>::infinity();  // one of them blew up
    apart = std::max(apart, d);
  }
  return apart;
}

SystemSpec finer_spec(const SystemSpec& spec) {
  SystemSpec finer = spec;
  finer.integrator = Integrator::kRk4;
  finer.substeps = std::max(kFinerMinSubsteps, kFinerFactor * spec.substeps);
  return finer;
}

SystemSpec shorter_spec(const SystemSpec& spec) {
  SystemSpec shorter = spec;
  shorter.control_period_s = spec.control_period_s / kShorterDivisor;
  return shorter;
}

Explanation rerun_finer_and_shorter(const SystemSpec& spec) {
  Explanation e;
  const SystemSpec finer = finer_spec(spec);
  if (spec.integrator == Integrator::kDormandPrince45) {
    // Error-controlled already, at 1e-10 relative: a fixed-step rerun would not be finer.
    e.finer.setting = integration_name(spec);
    e.finer.not_tried = "the run is error-controlled already (DORMAND_PRINCE_45 at 1e-10 relative)";
  } else {
    e.finer = run(finer, integration_name(finer));
  }
  const SystemSpec shorter = shorter_spec(spec);
  e.shorter = run(shorter, period_name(shorter.control_period_s));
  return e;
}

std::string describe(const Rerun& r) {
  if (!r.tried) return "at " + r.setting + ": not tried (" + r.not_tried + ")";
  if (r.converged) {
    return "at " + r.setting + ": converged" + (r.settle_time_s ? " in " + seconds_text(*r.settle_time_s) : std::string());
  }
  return "at " + r.setting + ": not converged (" + verdict_name(r.verdict) + ")";
}

namespace {

// Once a rerun has tried a shorter period, no text says it is untried.
void drop_untried_period(VerdictReport& r) {
  const std::string untried = kPeriodNotTried;
  const auto drop = [&](std::string& text) {
    for (std::size_t at = text.find(untried); at != std::string::npos; at = text.find(untried)) text.erase(at, untried.size());
  };
  drop(r.text);
  for (std::string& w : r.warnings) drop(w);
}

}  // namespace

VerdictReport confirm(const SystemSpec& spec, const RunStats& stats, const VerdictReport& first, const Explanation& e,
                      std::optional<double> critical_period_s) {
  VerdictReport r = first;
  if (e.shorter.tried) drop_untried_period(r);
  r.reruns = {describe(e.finer), describe(e.shorter)};
  r.check = "confirmed by rerun";
  if (first.verdict == Verdict::kNoData || first.verdict == Verdict::kHeld) {
    r.check = "not needed";
    return r;
  }
  const bool finer_known = e.finer.tried || spec.integrator == Integrator::kDormandPrince45;  // DP45: finer already
  const std::string shorter_period = period_name(shorter_spec(spec).control_period_s);
  if (first.verdict == Verdict::kConverged) {
    for (std::string& w : r.warnings) {
      if (w.starts_with("integration inaccurate: ") && e.finer.tried) {
        const double apart = ends_apart_m(stats, e.finer);
        w = apart > motion_difference_m(spec)
                ? "integration inaccurate, confirmed by rerun (at " + e.finer.setting + " the arms end " + sci_text(apart) +
                      " m from this run's ends): " + w.substr(24)
                : "a note (at " + e.finer.setting + " the arms end within " + sci_text(apart) +
                      " m of this run's ends: it changed nothing that matters): " + w;
      } else if (w.starts_with("sampling: ") && e.shorter.tried) {
        w = converged(e.shorter)
                ? "a note (at " + shorter_period + " it converges as well: the period changed nothing that matters): " + w
                : "sampling, confirmed by rerun (" + describe(e.shorter) + "): " + w.substr(10);
      }
    }
    if (!e.finer.tried || !e.shorter.tried) r.check = "not confirmed (a rerun not tried)";
    return r;
  }
  const std::string both = describe(e.finer) + "; " + describe(e.shorter);
  // The same held torques integrated more accurately reach the formation, and the integration
  // was off (a monitor saw it, or the finer run moved the arms elsewhere): the integration.
  if (converged(e.finer) && (integration_drift(spec, stats) || ends_apart_m(stats, e.finer) > motion_difference_m(spec))) {
    const std::optional<std::string> drift = integration_drift(spec, stats);
    const std::string seen = drift ? *drift : "the run's own integration (" + integration_name(spec) + ") did not follow the motion";
    const std::string remedy = "; confirmed by rerun: " + both + ": integrate more finely (" +
                               (spec.integrator == Integrator::kRk4 ? std::string() : "integrator: RK4, ") +
                               "substeps: " + std::to_string(finer_spec(spec).substeps) + " converges)";
    r.suggested_period_s.reset();  // no rerun showed a period
    std::erase_if(r.warnings, [](const std::string& w) { return w.starts_with("integration inaccurate too: "); });
    if (first.verdict == Verdict::kDiverged) {
      r.text += "; the cause, integration: " + seen + remedy;
      return r;
    }
    if (first.verdict == Verdict::kEnergyPumping || first.verdict == Verdict::kSampling) {
      r.warnings.insert(r.warnings.begin(), "a note, not the cause (the finer integration converges): " + first.text);
    }
    r.verdict = Verdict::kInaccurate;
    r.text = "integration inaccurate: " + seen + remedy;
    return r;
  }
  if (converged(e.shorter) && first.verdict != Verdict::kStillConverging) {
    // A shorter period converges. With the finer rerun failed (or not needed), the torque held
    // for a period is what fails; without it, the shorter run's finer steps may be what helped.
    r.suggested_period_s = shorter_spec(spec).control_period_s;
    if (!finer_known) {
      r.text += "; at " + shorter_period + " it converges (" + both +
                "), but the finer integration was not tried, so the integration is not ruled out";
      r.check = "not confirmed (a rerun not tried)";
      return r;
    }
    const std::string remedy = "; confirmed by rerun: " + both + ": shorten the control period (" + shorter_period + " converges)";
    if (first.verdict == Verdict::kEnergyPumping || first.verdict == Verdict::kDiverged) {
      r.text += remedy;
      return r;
    }
    const std::optional<std::string> sampled = sampling_cause(spec, stats);
    r.verdict = Verdict::kSampling;
    r.text = "sampling: " + (sampled ? *sampled : "the loop sampled at " + period_name(spec.control_period_s) + " did not converge") +
             remedy;
    return r;
  }
  if (e.shorter.tried) r.suggested_period_s.reset();  // the shorter period did not converge
  const bool accuracy_verdict = first.verdict == Verdict::kInaccurate || first.verdict == Verdict::kSampling;
  if (accuracy_verdict && finer_known && e.shorter.tried) {
    // What the monitors saw changed nothing: a note; the verdict is what else the run shows.
    VerdictReport without = judge(spec, stats, critical_period_s, false);
    drop_untried_period(without);
    if (without.verdict == Verdict::kEnergyPumping) without.suggested_period_s.reset();
    const std::string note =
        e.finer.tried ? "a note, not the cause (a finer integration and a shorter period did not change the outcome): "
                      : "a note, not the cause (a shorter period did not change the outcome; the run is error-controlled "
                        "already): ";
    std::vector<std::string> notes = {note + r.text};
    for (const std::string& w : r.warnings) {
      if (w.starts_with("integration inaccurate too: ")) notes.push_back(note + "integration inaccurate: " + w.substr(28));
    }
    without.warnings.insert(without.warnings.begin(), notes.begin(), notes.end());
    without.reruns = r.reruns;
    without.check = "confirmed by rerun";
    return without;
  }
  r.text += " (" + both + ")";
  r.check = finer_known && e.shorter.tried ? "checked by rerun (neither rerun converges)" : "not confirmed (a rerun not tried)";
  return r;
}

}  // namespace armada::core
