#include "armada/io/summary.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <ostream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <google/protobuf/util/json_util.h>

#include "armada/core/delay_analysis.hpp"
#include "armada/core/explain.hpp"
#include "armada/core/format.hpp"
#include "armada/core/verdict.hpp"
#include "armada/io/files.hpp"

namespace armada::io {

namespace {

template <typename Repeated>
void put2(Repeated* field, const core::Vec2& v) {
  field->Add(v[0]);
  field->Add(v[1]);
}

// The verdict into the summary; when the loop pumps energy, where a finer run settles says which
// period holds; then, as asked, the cause confirmed by rerunning (core/explain.hpp).
void set_verdict(armada::record::RunSummary& s, const core::SystemSpec& spec, const core::RunStats& stats, Explain explain) {
  std::optional<double> critical;
  const core::VerdictReport first = core::judge(spec, stats);
  if (first.verdict == core::Verdict::kEnergyPumping || first.verdict == core::Verdict::kDiverged ||
      !first.warnings.empty()) {
    if (stats.energy_rise > core::kPumpingRise * std::max(stats.energy_rise_base, 1e-300)) {
      const core::SettledStability settled = core::settled_stability(spec);
      if (settled.fine_run_converged) critical = settled.critical_period_s;
    }
  }
  core::VerdictReport verdict = critical ? core::judge(spec, stats, critical) : first;
  const bool failed = verdict.verdict != core::Verdict::kConverged && verdict.verdict != core::Verdict::kNoData &&
                      verdict.verdict != core::Verdict::kHeld;
  if (explain == Explain::kAlways || (explain == Explain::kOnFailure && failed)) {
    verdict = core::confirm(spec, stats, verdict, core::rerun_finer_and_shorter(spec), critical);
  } else {
    verdict.check = explain == Explain::kOff && failed ? "not confirmed (reruns off)" : "not needed";
  }
  s.clear_verdict_reruns();
  for (const std::string& line : verdict.reruns) s.add_verdict_reruns(line);
  s.set_verdict_check(verdict.check);
  s.set_verdict(core::verdict_name(verdict.verdict));
  s.set_verdict_text(verdict.text);
  s.clear_time_left_s();
  if (verdict.time_left_s) s.set_time_left_s(*verdict.time_left_s);
  s.clear_suggested_period_s();
  if (verdict.suggested_period_s) s.set_suggested_period_s(*verdict.suggested_period_s);
  s.clear_verdict_warnings();
  for (const std::string& w : verdict.warnings) s.add_verdict_warnings(w);
}

}  // namespace

void confirm_verdict(armada::record::RunSummary& summary, const LoadedScenario& scenario, const core::RunStats& stats) {
  set_verdict(summary, scenario.spec, stats, Explain::kOnFailure);
}

armada::record::RunSummary make_summary(const LoadedScenario& scenario, const core::RunStats& stats,
                                        const std::string& source, Explain explain) {
  const core::SystemSpec& spec = scenario.spec;
  armada::record::RunSummary s;
  s.set_scenario(scenario.proto.name().empty() ? scenario.path : scenario.proto.name());
  s.set_source(source);
  s.set_steps(static_cast<std::uint64_t>(stats.steps));
  s.set_duration_s(stats.duration_s);
  s.set_control_period_s(spec.control_period_s);
  s.set_integrator(std::string(core::integrator_name(spec.integrator)));
  s.set_tolerance_m(spec.tolerance_m);
  s.set_converged(stats.converged);
  if (stats.settle_time_s) s.set_settle_time_s(*stats.settle_time_s);
  s.set_max_distance_error_m(stats.max_distance_error_m);
  s.set_potential_initial(stats.potential_initial);
  s.set_potential_final(stats.potential_final);
  s.set_potential_monotone(stats.potential_monotone);
  s.set_potential_max_increase(stats.potential_max_increase);
  s.set_lyapunov_applicable(stats.lyapunov_applicable);
  s.set_lyapunov_monotone(stats.lyapunov_monotone);
  s.set_lyapunov_max_increase(stats.lyapunov_max_increase);
  for (std::size_t i = 0; i < stats.arms.size(); ++i) {
    const core::ArmStats& a = stats.arms[i];
    auto* out = s.add_arms();
    out->set_id(a.id);
    out->set_actuation(actuation_label(spec.arms[i].actuation));
    put2(out->mutable_q_final_rad(), a.final_state.q);
    put2(out->mutable_q_dot_final_rad_s(), a.final_state.q_dot);
    put2(out->mutable_p_ee_final_m(), a.p_world_ee_final);
    put2(out->mutable_tau_final_nm(), a.tau_final);
    out->set_q2_min_rad(a.q2_min_rad);
    out->set_q2_max_rad(a.q2_max_rad);
    if (a.lemma_deviation_max_rad) out->set_lemma_deviation_max_rad(*a.lemma_deviation_max_rad);
    if (a.joint1_momentum_drift) out->set_joint1_momentum_drift(*a.joint1_momentum_drift);
    if (i < stats.watchdog.size()) {
      out->set_watchdog_engagements(stats.watchdog[i].engagements);
      out->set_watchdog_safe_steps(stats.watchdog[i].safe_steps);
      out->set_invalid_commands(stats.watchdog[i].invalid_commands);
    }
    const core::ActuatorFault* fault = spec.faults.actuator_fault(a.id);
    if (fault != nullptr && fault->t_s <= stats.duration_s) out->set_joint1_failed_at_s(fault->t_s);
    const core::Mat2 m = core::mass_matrix(spec.arms[i].model, a.final_state.q);
    out->set_joint1_momentum_final(m.row(0).dot(a.final_state.q_dot));
  }
  for (const core::EdgeStats& e : stats.edges) {
    auto* out = s.add_edges();
    out->set_tail(spec.arms[static_cast<std::size_t>(e.edge.tail)].id);
    out->set_head(spec.arms[static_cast<std::size_t>(e.edge.head)].id);
    out->set_distance_desired_m(e.edge.distance_m);
    out->set_distance_final_m(e.distance_final_m);
    out->set_error_final_m(e.error_final_m);
  }
  for (const core::LinkStats& l : stats.links) *s.add_links() = summarize_link(l, spec.control_period_s);
  s.set_edge_terms_dropped(stats.edge_terms_dropped);
  for (const core::RevisionStats& r : stats.revisions) {
    auto* out = s.add_revisions();
    out->set_revision(r.revision);
    out->set_t_start_s(r.t_start_s);
    out->set_converged(r.converged);
    if (r.settle_time_s) out->set_settle_time_s(*r.settle_time_s);
    out->set_max_error_final_m(r.max_error_final_m);
  }
  set_verdict(s, spec, stats, explain);
  s.set_energy_rise(stats.energy_rise);
  s.set_energy_rise_from_s(stats.energy_rise_from_s);
  s.set_energy_rise_to_s(stats.energy_rise_to_s);
  s.set_kinetic_final_j(stats.kinetic_final_j);
  if (stats.diverged_at_s) s.set_diverged_at_s(*stats.diverged_at_s);
  s.set_energy_balance_error_j(stats.energy_balance_error_j);
  s.set_energy_balance_error_at_s(stats.energy_balance_error_at_s);
  return s;
}

armada::record::LinkSummary summarize_link(const core::LinkStats& stats, double period_s) {
  armada::record::LinkSummary out;
  out.set_name(stats.link.name());
  out.set_sent(stats.sent);
  out.set_delivered(stats.delivered);
  out.set_dropped(stats.dropped);
  out.set_in_flight_at_end(stats.in_flight_at_end);
  if (stats.delays_s.count() > 0) {
    out.set_delay_mean_s(stats.delays_s.mean());
    out.set_delay_p50_s(stats.delays_s.percentile(0.5));
    out.set_delay_p99_s(stats.delays_s.percentile(0.99));
    out.set_delay_max_s(stats.delays_s.max());
  }
  out.set_max_age_used_s(static_cast<double>(stats.max_age_steps) * period_s);
  return out;
}

std::string to_json(const google::protobuf::Message& message) {
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  const auto status = google::protobuf::util::MessageToJsonString(message, &out, options);
  if (!status.ok()) throw std::runtime_error("cannot print JSON: " + status.ToString());
  return out;
}

void judge_links_again(record::RunSummary& summary) {
  std::vector<core::LinkCount> links;
  for (const auto& l : summary.links()) {
    const std::string& name = l.name();  // "plant -> agent 3", "agent 3 -> plant", "agent 1 -> agent 2"
    const core::LinkKind kind = name.starts_with("plant ->")  ? core::LinkKind::kPlantToAgent
                                : name.ends_with("-> plant") ? core::LinkKind::kAgentToPlant
                                                             : core::LinkKind::kNeighbour;
    links.push_back({.kind = kind, .name = name, .sent = l.sent(), .delivered = l.delivered(), .dropped = l.dropped(),
                     .in_flight_at_end = l.in_flight_at_end()});
  }
  auto& warnings = *summary.mutable_verdict_warnings();
  for (int i = warnings.size() - 1; i >= 0; --i) {
    if (warnings.Get(i).find(" link(s) delivered nothing in the run: ") != std::string::npos) {
      warnings.erase(warnings.begin() + i);  // the plant's, of its links alone
    }
  }
  if (const std::optional<std::string> silent = core::silent_links_warning(links)) summary.add_verdict_warnings(*silent);
  if (summary.converged()) return;
  if (const std::optional<std::string> cause = core::no_data_cause(links)) {
    summary.set_verdict(core::verdict_name(core::Verdict::kNoData));
    summary.set_verdict_text(*cause);
    summary.set_verdict_check("not needed");  // nothing came: no rerun says more
    summary.clear_verdict_reruns();
  }
}

std::optional<record::RunSummary> read_summary(const std::string& run_dir) {
  const std::optional<std::string> text = read_text_file(run_dir + "/summary.json");
  record::RunSummary summary;
  if (!text || !google::protobuf::util::JsonStringToMessage(*text, &summary).ok()) return std::nullopt;
  // JSON that parses but no run wrote ("{}", a hand edit): every run names its scenario, its
  // steps and a verdict, and a converged one has a finite error.
  if (summary.scenario().empty() || summary.verdict().empty() || summary.steps() == 0) return std::nullopt;
  if (summary.converged() && !std::isfinite(summary.max_distance_error_m())) return std::nullopt;
  return summary;
}

namespace {

using core::format_significant;

// The edges' and the arms' lines of describe(): where each ended, and what happened to it.
void describe_edges_and_arms(std::ostream& out, const armada::record::RunSummary& s) {
  for (const auto& e : s.edges()) {
    out << "  edge (" << e.tail() << ", " << e.head() << "): distance "
        << format_significant(e.distance_final_m(), 6) << " m, desired "
        << format_significant(e.distance_desired_m(), 6) << " m, error "
        << format_significant(e.error_final_m(), 3) << " m\n";
  }
  for (const auto& arm : s.arms()) {
    out << "  arm " << arm.id() << " (" << arm.actuation() << "): q2 in ["
        << format_significant(arm.q2_min_rad(), 5) << ", " << format_significant(arm.q2_max_rad(), 5)
        << "] rad";
    if (arm.has_lemma_deviation_max_rad()) {
      out << ", max |q1 - f(q2)| " << format_significant(arm.lemma_deviation_max_rad(), 3) << " rad";
    }
    if (arm.has_joint1_failed_at_s()) {
      out << ", joint 1 failed at t = " << format_significant(arm.joint1_failed_at_s(), 4) << " s (momentum now "
          << format_significant(arm.joint1_momentum_final(), 3) << " kg m^2/s)";
    }
    if (arm.watchdog_engagements() > 0) {
      out << ", watchdog: " << arm.watchdog_engagements() << " engagement(s), " << arm.watchdog_safe_steps()
          << " steps on the safe torque";
    }
    if (arm.invalid_commands() > 0) out << ", " << arm.invalid_commands() << " invalid commands";
    out << "\n";
  }
}

// V and U over the run, and each revision's outcome when the formation changed.
void describe_potential_and_revisions(std::ostream& out, const armada::record::RunSummary& s) {
  out << "  V: " << format_significant(s.potential_initial(), 4) << " -> "
      << format_significant(s.potential_final(), 4) << (s.potential_monotone() ? ", monotone" : ", NOT monotone");
  if (s.lyapunov_applicable()) {
    out << "; U = K_P V + kinetic: ";
    if (s.lyapunov_monotone()) {
      out << "non-increasing";
    } else {
      // The zero-order hold lets U rise a little between samples; the rise shrinks fast with T.
      out << "max rise " << format_significant(s.lyapunov_max_increase(), 3) << " (sampled-data hold)";
    }
  }
  out << "\n";
  if (s.revisions_size() > 1) {
    for (const auto& r : s.revisions()) {
      out << "  revision " << r.revision() << " from t = " << format_significant(r.t_start_s(), 4)
          << " s: " << (r.converged() ? "converged at t = " + format_significant(r.settle_time_s(), 4) + " s"
                                      : std::string("not converged"))
          << "\n";
    }
  }
}

// The links' losses and delays, summed over the links, when they were not ideal.
void describe_network(std::ostream& out, const armada::record::RunSummary& s) {
  std::uint64_t dropped = 0, sent = 0, in_flight = 0;
  double worst_age = 0.0;
  for (const auto& l : s.links()) {
    dropped += l.dropped();
    sent += l.sent();
    in_flight += l.in_flight_at_end();
    worst_age = std::max(worst_age, l.max_age_used_s());
  }
  if (dropped > 0 || worst_age > 0.0 || in_flight > 0) {
    out << "  network: " << dropped << " of " << sent << " messages dropped";
    if (in_flight > 0) out << ", " << in_flight << " still in flight at the end";
    out << " on " << s.links_size() << " links; oldest data used " << format_significant(worst_age * 1e3, 4) << " ms; "
        << s.edge_terms_dropped() << " edge terms left out\n";
  }
}

// A distributed run's own story: its timing, rejected samples, process events and plant resumes.
void describe_processes(std::ostream& out, const armada::record::RunSummary& s) {
  if (s.has_timing()) {
    const auto& t = s.timing();
    out << "  timing (" << t.mode() << "): " << t.ticks() << " ticks, " << t.tick_overruns()
        << " overruns, " << t.late_commands() << " late commands, " << t.rejected_samples()
        << " rejected samples; command round trip p50 " << format_significant(t.command_round_trip().p50_us(), 3)
        << " us, p99 " << format_significant(t.command_round_trip().p99_us(), 3) << " us, max "
        << format_significant(t.command_round_trip().max_us(), 3) << " us; wall time "
        << format_significant(t.wall_time_s(), 4) << " s\n";
    // Real time on a host that does not keep the period: the run is not the one asked for.
    if (t.ticks() > 0 && t.mode() == "realtime" && t.tick_overruns() * 10 > t.ticks()) {
      out << "  warning: "
          << format_significant(100.0 * static_cast<double>(t.tick_overruns()) / static_cast<double>(t.ticks()), 3)
          << " % of ticks overran: this host did not keep a " << format_significant(s.control_period_s() * 1e3, 4)
          << " ms period in real time (docs/performance.md has what it keeps); use a longer period or --mode lockstep\n";
    }
  }
  if (s.rejections_size() > 0) {
    out << "  rejected samples:";
    for (const auto& r : s.rejections()) out << " " << r.process() << " " << r.count() << " (" << r.reason() << ");";
    out << "\n";
  }
  for (const auto& e : s.process_events()) {
    out << "  " << e.process() << " " << e.event() << " at t = " << format_significant(e.t_s(), 4) << " s\n";
  }
  for (const auto& r : s.plant_resumes()) {
    out << "  plant resumed from its checkpoint at t = " << format_significant(r.t_s(), 4) << " s (step " << r.step()
        << ") after " << format_significant(r.down_s(), 3) << " s without a plant; replaying it took "
        << format_significant(r.replay_s(), 3) << " s" << (r.torn() ? " (its torn last batch was cut)" : "") << "\n";
  }
}

}  // namespace

std::string describe(const armada::record::RunSummary& s) {
  std::ostringstream out;
  out << s.scenario() << " (" << s.source() << "): ";
  if (s.converged()) {
    out << "converged, settle time " << format_significant(s.settle_time_s(), 4) << " s";
  } else {
    out << "NOT converged: " << (s.verdict_text().empty() ? std::string("no verdict") : s.verdict_text());
  }
  out << "; max |distance error| " << format_significant(s.max_distance_error_m(), 3) << " m (tolerance "
      << format_significant(s.tolerance_m(), 3) << " m) after " << format_significant(s.duration_s(), 4)
      << " s, " << s.steps() << " steps of " << format_significant(s.control_period_s() * 1e3, 3)
      << " ms\n";
  for (const std::string& w : s.verdict_warnings()) out << "  warning: " << w << "\n";
  // What the confirming reruns gave (docs/verdicts.md), and what they made of the verdict.
  for (const std::string& line : s.verdict_reruns()) out << "  rerun " << line << "\n";
  if (!s.verdict_reruns().empty() || s.verdict_check().starts_with("not confirmed")) {
    out << "  verdict " << s.verdict_check() << "\n";
  }
  describe_edges_and_arms(out, s);
  describe_potential_and_revisions(out, s);
  describe_network(out, s);
  describe_processes(out, s);
  return out.str();
}

}  // namespace armada::io
