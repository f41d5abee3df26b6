#include "armada/io/record.hpp"

#include "armada/core/explain.hpp"

#include "armada/core/verdict.hpp"




#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <utility>

#include <fcntl.h>
#include <unistd.h>

#include <google/protobuf/util/json_util.h>

#include "armada/core/analysis.hpp"
#include "armada/core/closed_loop.hpp"
#include "armada/core/delay_analysis.hpp"
#include "armada/core/format.hpp"

namespace armada::io {

namespace {


template <typename Repeated>
void put2(Repeated* field, const core::Vec2& v) {
  field->Add(v[0]);
  field->Add(v[1]);
}

std::string format_double(double v, int precision) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", precision, v);
  return buf;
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

void ensure_directory(const std::string& dir) {
  // An output directory that cannot be made or written is the caller's input to fix (exit 2),
  // found before the run, not a failure of the run.
  if (dir.empty()) throw ScenarioError("the output directory is empty: give a directory, e.g. --out out");
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw ScenarioError(dir + ": cannot create directory: " + ec.message());
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    throw ScenarioError(dir + ": directory not writable: " + std::strerror(errno));
  }
}

void check_output_file(const std::string& path, const std::string& option) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (path.empty()) throw ScenarioError(option + " is empty: give a file name");
  if (path.back() == '/' || fs::is_directory(path, ec)) throw ScenarioError(option + " " + path + " is a directory: give a file name");
  const fs::path parent = fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path();
  if (!fs::is_directory(parent, ec)) throw ScenarioError(option + " " + path + ": directory " + parent.string() + " does not exist");
  if (::access(parent.c_str(), W_OK | X_OK) != 0) {
    throw ScenarioError(option + " " + path + ": directory " + parent.string() + " is not writable: " + std::strerror(errno));
  }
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

void keep_scenario_copy(const std::string& out_dir, const std::string& scenario_path, const std::string& text,
                        bool changed) {
  const std::string kept = out_dir + "/scenario.txtpb";
  std::error_code ec;
  if (std::filesystem::exists(kept, ec) && std::filesystem::equivalent(kept, scenario_path, ec)) {
    if (!changed) return;  // it is the scenario this run ran
    throw ScenarioError("--out " + out_dir + " holds the scenario file itself, which this run would overwrite with the "
                        "scenario as changed by its options: give another --out");
  }
  write_text_file(kept, text);
}

void clear_earlier_outputs(const std::string& out_dir) {
  std::error_code ignored;
  // plant.journal: a plant started again must not resume an earlier run from it.
  for (const char* name : {"summary.json", "record.mcap", "record.mcap.partial", "plant.journal"}) {
    std::filesystem::remove(out_dir + "/" + name, ignored);
  }
  // Only a directory armada report made: a user's own report/ is left alone.
  if (std::filesystem::exists(out_dir + "/report/report.html", ignored)) std::filesystem::remove_all(out_dir + "/report", ignored);
}

namespace {
void write_to(const std::string& path, const std::string& text, std::ios::openmode mode) {
  std::ofstream out(path, mode | std::ios::binary);
  if (!out) throw std::runtime_error(path + ": cannot write: " + std::strerror(errno));
  out << text;
  out.flush();  // a full disk shows at the flush, not at <<
  if (!out) throw std::runtime_error(path + ": write failed: " + std::strerror(errno));
  out.close();
  if (!out) throw std::runtime_error(path + ": write failed on close: " + std::strerror(errno));
}
}  // namespace

void write_text_file(const std::string& path, const std::string& text) { write_to(path, text, std::ios::trunc); }
void append_text_file(const std::string& path, const std::string& text) { write_to(path, text, std::ios::app); }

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

std::optional<std::string> read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

namespace {
constexpr std::size_t kRowBufferBytes = 64 * 1024;
}  // namespace

TrajectoryWriter::TrajectoryWriter(const std::string& path, const core::SystemSpec& spec, int every_n_steps)
    : path_(path),
      partial_(path + ".partial"),
      every_n_steps_(every_n_steps < 1 ? 1 : every_n_steps),
      last_step_(spec.step_count()),  // steps 0 … N: t = 0 to the duration
      arm_count_(spec.arm_count()) {
  std::error_code ignored;
  std::filesystem::remove(path_, ignored);  // an earlier run's, which this one does not describe
  fd_ = ::open(partial_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(partial_ + ": cannot write: " + std::strerror(errno));
  rows_.reserve(kRowBufferBytes + 4096);
  std::string header = "t_s,revision";
  for (const core::ArmSpec& arm : spec.arms) {
    const std::string p = "arm" + std::to_string(arm.id) + "_";
    for (const char* col : {"q1_rad", "q2_rad", "q1_dot_rad_s", "q2_dot_rad_s", "tau1_nm",
                            "tau2_nm", "x_m", "y_m"}) {
      header += "," + p + col;
    }
  }
  for (const core::FormationRevision& f : spec.formations) max_edges_ = std::max(max_edges_, f.edges.size());
  // Edge k of the revision in force (the edge set can change with the schedule; summary.json
  // names them): ‖z_k‖ − d_k.
  for (std::size_t k = 0; k < max_edges_; ++k) header += ",edge" + std::to_string(k + 1) + "_err_m";
  rows_ = header + "\n";
  flush_rows();  // a file that cannot be written fails now, before the run
}

TrajectoryWriter::~TrajectoryWriter() {
  if (fd_ < 0) return;
  try {
    flush_rows();
  } catch (const std::exception&) {
    // Unwinding or abandoned: finish() is where a failure is reported.
  }
  ::close(fd_);
}

void TrajectoryWriter::flush_rows() {
  std::size_t done = 0;
  while (done < rows_.size()) {
    const ssize_t n = ::write(fd_, rows_.data() + done, rows_.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? std::strerror(errno) : "nothing written";
      rows_.clear();
      throw std::runtime_error(partial_ + ": write failed: " + why);
    }
    done += static_cast<std::size_t>(n);
  }
  rows_.clear();
}

void TrajectoryWriter::finish() {
  if (fd_ < 0) return;
  flush_rows();
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) throw std::runtime_error(partial_ + ": write failed on close: " + std::strerror(errno));
  if (std::rename(partial_.c_str(), path_.c_str()) != 0) {
    throw std::runtime_error(path_ + ": cannot rename " + partial_ + " to it: " + std::strerror(errno));
  }
}

void TrajectoryWriter::write(std::int64_t step, double t_s, std::span<const core::ArmState> states,
                             std::span<const core::Vec2> tau_applied,
                             const Eigen::VectorXd& p_world_ee,
                             const core::FormationRevision& formation) {
  // Every Nth step and always the last: the trajectory's end is the run's end whatever N is.
  if ((step % every_n_steps_ != 0 && step != last_step_) || fd_ < 0) return;
  // std::to_chars with a precision prints exactly what printf's %.6f and %.9g print (the
  // standard defines it so) at a fraction of the cost: this runs once per plant step, and with
  // printf it took twice as long as the rest of a `sim` step.
  char cell[400];  // the longest fixed-point double with 6 decimals fits (309 digits + 8)
  auto put = [&](auto value, auto... format) {
    const std::to_chars_result r = std::to_chars(cell, cell + sizeof cell, value, format...);
    rows_.append(cell, r.ptr);
  };
  put(t_s, std::chars_format::fixed, 6);
  rows_ += ',';
  put(formation.revision);
  for (int i = 0; i < arm_count_; ++i) {
    const auto& s = states[static_cast<std::size_t>(i)];
    const auto& tau = tau_applied[static_cast<std::size_t>(i)];
    for (const double v : {s.q[0], s.q[1], s.q_dot[0], s.q_dot[1], tau[0], tau[1], p_world_ee[2 * i], p_world_ee[2 * i + 1]}) {
      rows_ += ',';
      put(v, std::chars_format::general, 9);
    }
  }
  for (std::size_t k = 0; k < max_edges_; ++k) {
    rows_ += ',';
    if (k < formation.edges.size()) put(core::distance_error(p_world_ee, formation.edges[k]), std::chars_format::general, 9);
  }
  rows_ += '\n';
  if (rows_.size() >= kRowBufferBytes) flush_rows();
}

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
  const std::vector<core::Edge>& edges = spec.formations.front().edges;
  a.set_edge_count(static_cast<std::uint32_t>(edges.size()));
  const core::Formation graph(spec.arm_count(), edges);
  const auto seed = static_cast<unsigned>(scenario.seed);
  a.set_generically_rigid(graph.generically_rigid());
  a.set_minimally_rigid(graph.minimally_rigid());
  Eigen::VectorXd p0(2 * spec.arm_count());
  for (int i = 0; i < spec.arm_count(); ++i) {
    const core::ArmSpec& arm = spec.arms[static_cast<std::size_t>(i)];
    p0.segment<2>(2 * i) = core::ee_position(arm.model, arm.initial.q);
  }
  a.set_rigidity_rank_initial(static_cast<std::uint32_t>(graph.rigidity_rank(p0)));
  const core::ReachResult reach =
      core::find_reachable_configuration(spec, edges, spec.tolerance_m, seed);
  a.set_reachable(reach.reachable);
  a.set_reach_reason(reach.reason);
  a.set_reach_residual_m(reach.residual_max_m);
  a.set_infinitesimally_rigid_target(reach.rigid_at_solution);
  a.set_rigidity_margin_target(reach.rigidity_margin);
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
      put2(out->mutable_q_target_rad(), q);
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
  if (delay.enabled && reach.reachable) {
    // Each evaluation is a dense eigenproblem of 4N + 2N·(neighbour delay) or 4N·(own delay + 1)
    // dimensions: its memory grows with the square, its time with the cube. The searches stop
    // where it would pass kMaxDelayDimension, and say so.
    const int n = spec.arm_count();
    const auto [own_limit, neighbour_limit] = delay_search_limits(n, delay);
    if (neighbour_limit < delay.max_neighbour_delay_steps) {
      a.add_warnings("the neighbour-delay search stops at " + std::to_string(neighbour_limit) + " steps, not " +
                     std::to_string(delay.max_neighbour_delay_steps) + ": with " + std::to_string(n) +
                     " arms a longer delay makes an eigenproblem of over " + std::to_string(kMaxDelayDimension) +
                     " dimensions");
    }
    if (own_limit < delay.max_own_delay_steps) {
      a.add_warnings("the plant<->agent delay search stops at " + std::to_string(own_limit) + " steps, not " +
                     std::to_string(delay.max_own_delay_steps) + ": with " + std::to_string(n) +
                     " arms a longer delay makes an eigenproblem of over " + std::to_string(kMaxDelayDimension) +
                     " dimensions");
    }
    const core::DelayAnalysis lin(spec, reach.q_solution);
    auto* report = a.mutable_delay();
    report->set_structural_modes(static_cast<std::uint32_t>(lin.evaluate(spec.control_period_s, 0, 0).structural_modes));
    report->set_critical_period_s(lin.critical_period(16.0 * spec.control_period_s));
    for (double period : {spec.control_period_s, 0.5 * spec.control_period_s}) {
      auto* rate = report->add_rates();
      rate->set_period_s(period);
      rate->set_spectral_radius(lin.evaluate(period, 0, 0).spectral_radius);
      const int own = lin.critical_own_delay(period, own_limit);
      rate->set_critical_own_delay_steps(static_cast<std::uint32_t>(own));
      rate->set_critical_own_delay_s(own * period);
      const int nb = lin.critical_neighbour_delay(period, neighbour_limit);
      rate->set_neighbour_boundary_found(nb <= neighbour_limit);
      const int shown = std::min(nb, neighbour_limit);
      rate->set_critical_neighbour_delay_steps(static_cast<std::uint32_t>(shown));
      rate->set_critical_neighbour_delay_s(shown * period);
    }
    // The formation's equilibria form a set, and the loop's stability differs over it: what
    // counts is where a run really settles (a run at a tenth of the period, which the
    // continuous-time law approaches), the way there, and the set around that point.
    //   unstable where the run settles: it cannot settle there — a problem;
    //   unstable at the configuration the search found, on the way, or elsewhere on the set
    //   near where it settles: a warning (other starts or disturbances may go there).
    const double radius = report->rates(0).spectral_radius();
    const double period_ms = spec.control_period_s * 1e3;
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
    const bool settled_unstable = settled.spectral_radius > 1.0 + 1e-9;
    if (radius > 1.0 + 1e-9) {
      const std::string at_found = "the sampled-data loop linearised at the formation the reachability search found is "
                                   "unstable at the scenario's control period " +
                                   core::format_number(period_ms) + " ms (spectral radius " +
                                   core::format_number(radius) + ")";
      if (!settled.fine_run_converged || settled_unstable) {
        ok = false;
        a.add_problems(at_found + ", and so it is where a run from q(0) settles (spectral radius " +
                       core::format_number(settled.spectral_radius) + "): shorten the period below the critical " +
                       core::format_number(settled.critical_period_s * 1e3) + " ms");
      } else {
        a.add_warnings(at_found + "; where a run from q(0) settles it is stable (spectral radius " +
                       core::format_number(settled.spectral_radius) + ", critical period " +
                       core::format_number(settled.critical_period_s * 1e3) +
                       " ms): other starts may settle where it is not");
      }
    } else if (settled.fine_run_converged && settled_unstable) {
      ok = false;
      a.add_problems("the sampled-data loop is unstable at the scenario's control period " + core::format_number(period_ms) +
                     " ms where a run from q(0) settles (spectral radius " + core::format_number(settled.spectral_radius) +
                     "): shorten the period below the critical " + core::format_number(settled.critical_period_s * 1e3) + " ms");
    }
    // On the way: the frozen loop unstable at some configurations the run passes.
    double first = -1.0, last = -1.0, worst = 1e300;
    for (const core::PointStability& p : settled.along_motion) {
      worst = std::min(worst, p.critical_period_s);
      if (p.spectral_radius > 1.0 + 1e-9) {
        if (first < 0) first = p.t_s;
        last = p.t_s;
      }
    }
    if (first >= 0 && !settled_unstable) {
      a.add_warnings("on the way to where it settles the loop, frozen at the configurations a run passes, is unstable at " +
                     core::format_number(period_ms) + " ms from t = " + core::format_number(first) + " to " +
                     core::format_number(last) + " s (critical period down to " + core::format_number(worst * 1e3) +
                     " ms there): a transient, but a slower one could pump energy");
    }
    if (!around.empty()) {
      double low = 1e300, high = 0.0;
      int unstable = 0;
      for (const core::PointStability& p : around) {
        low = std::min(low, p.critical_period_s);
        high = std::max(high, p.critical_period_s);
        unstable += p.spectral_radius > 1.0 + 1e-9;
      }
      if (unstable > 0 && !settled_unstable) {
        a.add_warnings("near where a run from q(0) settles, " + std::to_string(unstable) + " of " +
                       std::to_string(around.size()) + " other points of the formation's equilibrium set are unstable at " +
                       core::format_number(period_ms) + " ms (critical period " + core::format_number(low * 1e3) + " to " +
                       core::format_number(high * 1e3) + " ms over them): a disturbed run may not settle");
      }
    }
  }
  a.set_ok(ok);
  return a;
}

std::string describe(const armada::record::RunSummary& s) {
  std::ostringstream out;
  out << s.scenario() << " (" << s.source() << "): ";
  if (s.converged()) {
    out << "converged, settle time " << format_double(s.settle_time_s(), 4) << " s";
  } else {
    out << "NOT converged: " << (s.verdict_text().empty() ? std::string("no verdict") : s.verdict_text());
  }
  out << "; max |distance error| " << format_double(s.max_distance_error_m(), 3) << " m (tolerance "
      << format_double(s.tolerance_m(), 3) << " m) after " << format_double(s.duration_s(), 4)
      << " s, " << s.steps() << " steps of " << format_double(s.control_period_s() * 1e3, 3)
      << " ms\n";
  for (const std::string& w : s.verdict_warnings()) out << "  warning: " << w << "\n";
  // What the confirming reruns gave (docs/verdicts.md), and what they made of the verdict.
  for (const std::string& line : s.verdict_reruns()) out << "  rerun " << line << "\n";
  if (!s.verdict_reruns().empty() || s.verdict_check().starts_with("not confirmed")) {
    out << "  verdict " << s.verdict_check() << "\n";
  }
  for (const auto& e : s.edges()) {
    out << "  edge (" << e.tail() << ", " << e.head() << "): distance "
        << format_double(e.distance_final_m(), 6) << " m, desired "
        << format_double(e.distance_desired_m(), 6) << " m, error "
        << format_double(e.error_final_m(), 3) << " m\n";
  }
  for (const auto& arm : s.arms()) {
    out << "  arm " << arm.id() << " (" << arm.actuation() << "): q2 in ["
        << format_double(arm.q2_min_rad(), 5) << ", " << format_double(arm.q2_max_rad(), 5)
        << "] rad";
    if (arm.has_lemma_deviation_max_rad()) {
      out << ", max |q1 - f(q2)| " << format_double(arm.lemma_deviation_max_rad(), 3) << " rad";
    }
    if (arm.has_joint1_failed_at_s()) {
      out << ", joint 1 failed at t = " << format_double(arm.joint1_failed_at_s(), 4) << " s (momentum now "
          << format_double(arm.joint1_momentum_final(), 3) << " kg m^2/s)";
    }
    if (arm.watchdog_engagements() > 0) {
      out << ", watchdog: " << arm.watchdog_engagements() << " engagement(s), " << arm.watchdog_safe_steps()
          << " steps on the safe torque";
    }
    if (arm.invalid_commands() > 0) out << ", " << arm.invalid_commands() << " invalid commands";
    out << "\n";
  }
  out << "  V: " << format_double(s.potential_initial(), 4) << " -> "
      << format_double(s.potential_final(), 4) << (s.potential_monotone() ? ", monotone" : ", NOT monotone");
  if (s.lyapunov_applicable()) {
    out << "; U = K_P V + kinetic: ";
    if (s.lyapunov_monotone()) {
      out << "non-increasing";
    } else {
      // The zero-order hold lets U rise a little between samples; the rise shrinks fast with T.
      out << "max rise " << format_double(s.lyapunov_max_increase(), 3) << " (sampled-data hold)";
    }
  }
  out << "\n";
  if (s.revisions_size() > 1) {
    for (const auto& r : s.revisions()) {
      out << "  revision " << r.revision() << " from t = " << format_double(r.t_start_s(), 4)
          << " s: " << (r.converged() ? "converged at t = " + format_double(r.settle_time_s(), 4) + " s"
                                      : std::string("not converged"))
          << "\n";
    }
  }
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
    out << " on " << s.links_size() << " links; oldest data used " << format_double(worst_age * 1e3, 4) << " ms; "
        << s.edge_terms_dropped() << " edge terms left out\n";
  }
  if (s.has_timing()) {
    const auto& t = s.timing();
    out << "  timing (" << t.mode() << "): " << t.ticks() << " ticks, " << t.tick_overruns()
        << " overruns, " << t.late_commands() << " late commands, " << t.rejected_samples()
        << " rejected samples; command round trip p50 " << format_double(t.command_round_trip().p50_us(), 3)
        << " us, p99 " << format_double(t.command_round_trip().p99_us(), 3) << " us, max "
        << format_double(t.command_round_trip().max_us(), 3) << " us; wall time "
        << format_double(t.wall_time_s(), 4) << " s\n";
    // Real time on a host that does not keep the period: the run is not the one asked for.
    if (t.ticks() > 0 && t.mode() == "realtime" && t.tick_overruns() * 10 > t.ticks()) {
      out << "  warning: " << format_double(100.0 * static_cast<double>(t.tick_overruns()) / static_cast<double>(t.ticks()), 3)
          << " % of ticks overran: this host did not keep a " << format_double(s.control_period_s() * 1e3, 4)
          << " ms period in real time (docs/performance.md has what it keeps); use a longer period or --mode lockstep\n";
    }
  }
  if (s.rejections_size() > 0) {
    out << "  rejected samples:";
    for (const auto& r : s.rejections()) out << " " << r.process() << " " << r.count() << " (" << r.reason() << ");";
    out << "\n";
  }
  for (const auto& e : s.process_events()) {
    out << "  " << e.process() << " " << e.event() << " at t = " << format_double(e.t_s(), 4) << " s\n";
  }
  for (const auto& r : s.plant_resumes()) {
    out << "  plant resumed from its checkpoint at t = " << format_double(r.t_s(), 4) << " s (step " << r.step()
        << ") after " << format_double(r.down_s(), 3) << " s without a plant; replaying it took "
        << format_double(r.replay_s(), 3) << " s" << (r.torn() ? " (its torn last batch was cut)" : "") << "\n";
  }
  return out.str();
}

std::string describe(const armada::record::Analysis& a) {
  std::ostringstream out;
  out << a.scenario() << ": " << a.arm_count() << " arms, " << a.edge_count() << " edges\n";
  out << "  rigidity: " << (a.generically_rigid() ? "rigid" : "NOT rigid")
      << (a.minimally_rigid() ? ", minimally rigid" : ", not minimally rigid")
      << "; rank at the initial configuration " << a.rigidity_rank_initial() << " (need "
      << (2 * a.arm_count() - 3) << ")\n";
  out << "  reachable: " << (a.reachable() ? "yes" : "NO") << " (residual "
      << format_double(a.reach_residual_m(), 3) << " m"
      << (a.infinitesimally_rigid_target() ? ", infinitesimally rigid there" : ", NOT rigid there")
      << ")" << (a.reach_reason().empty() ? "" : ": " + a.reach_reason()) << "\n";
  for (const auto& arm : a.arms()) {
    out << "  arm " << arm.id() << " (" << arm.actuation() << "): "
        << (arm.actuation() == "PA" ? "A2" : "A1") << " margin at start "
        << format_double(arm.singularity_margin_initial(), 4) << ", at target "
        << format_double(arm.singularity_margin_target(), 4)
        << (arm.at_rest() ? ", at rest" : ", moving at start");
    if (arm.actuation() == "PA") {
      out << "\n    lemma: gamma " << format_double(arm.lemma_gamma(), 6) << ", rho "
          << format_double(arm.lemma_rho(), 6) << ", eta " << format_double(arm.lemma_eta(), 6)
          << "\n    singular points q2 (J1bar*J2bar = 0):";
      for (double r : arm.singular_points_q2_rad()) out << " " << format_double(r, 5);
      out << "; nearest to q2(0): " << format_double(arm.nearest_singular_point_rad(), 4) << " rad";
    }
    out << "\n";
  }
  if (a.has_delay()) {
    const auto& d = a.delay();
    out << "  delay stability (loop linearised at that configuration; " << d.structural_modes()
        << " structural modes at 1 left out):\n"
        << "    control period, no delay: unstable above T = " << format_double(d.critical_period_s() * 1e3, 4)
        << " ms\n";
    for (const auto& r : d.rates()) {
      out << "    at T = " << format_double(r.period_s() * 1e3, 4) << " ms: spectral radius "
          << format_double(r.spectral_radius(), 8) << "; plant<->agent delay unstable from "
          << r.critical_own_delay_steps() << " steps (" << format_double(r.critical_own_delay_s() * 1e3, 4)
          << " ms); neighbour-link delay ";
      if (r.neighbour_boundary_found()) {
        out << "unstable from " << r.critical_neighbour_delay_steps() << " steps ("
            << format_double(r.critical_neighbour_delay_s() * 1e3, 4) << " ms)\n";
      } else {
        out << "stable up to the " << r.critical_neighbour_delay_steps() << "-step search limit ("
            << format_double(r.critical_neighbour_delay_s() * 1e3, 4) << " ms)\n";
      }
    }
    // Where a run really goes: the fine run's way, where it settles, the set around it.
    const auto range = [](const auto& points) {
      double low = 1e300, high = 0.0;
      for (const auto& p : points) {
        low = std::min(low, p.critical_period_s());
        high = std::max(high, p.critical_period_s());
      }
      return format_double(low * 1e3, 4) + " to " + format_double(high * 1e3, 4) + " ms";
    };
    if (d.along_motion_size() > 0) {
      out << "    along the motion (a run at T/10, the loop frozen at " << d.along_motion_size()
          << " of its configurations): critical period " << range(d.along_motion()) << "\n";
    }
    if (d.has_settled_critical_period_s()) {
      out << "    where that run settles" << (d.settled_run_converged() ? "" : " (it had not settled at its end)")
          << ": critical period " << format_double(d.settled_critical_period_s() * 1e3, 4) << " ms, spectral radius "
          << format_double(d.settled_spectral_radius(), 8) << " at T\n";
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
