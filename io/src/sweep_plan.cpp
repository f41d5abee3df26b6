#include "armada/io/sweep_plan.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <numbers>
#include <random>
#include <sstream>

#include <google/protobuf/text_format.h>
#include <google/protobuf/util/json_util.h>
#include <sys/wait.h>

#include "armada/core/format.hpp"
#include "armada/io/exit_codes.hpp"
#include "armada/io/files.hpp"
#include "armada/io/summary.hpp"

namespace armada::io {

namespace {

namespace pb = google::protobuf;
using armada::scenario::Scenario;

// Basin draws keep clear of the FA singularity q2 = 0 and of the folded arm q2 = ±π unless told.
constexpr double kDefaultQ2MinAbsRad = 0.3;
constexpr double kDefaultQ2MaxAbsRad = 2.8;
constexpr std::uint32_t kMaxBasinDraws = 100000;
// What a row without a finite distance error reports (JSON has no infinity).
constexpr double kNoDistanceM = 1e300;

double q2_min_abs_rad(const sweep::Basin& basin) {
  return basin.has_q2_min_abs_rad() ? basin.q2_min_abs_rad() : kDefaultQ2MinAbsRad;
}

double q2_max_abs_rad(const sweep::Basin& basin) {
  return basin.has_q2_max_abs_rad() ? basin.q2_max_abs_rad() : kDefaultQ2MaxAbsRad;
}

void check_basin(const sweep::Sweep& spec, const std::string& sweep_path) {
  const sweep::Basin& b = spec.basin();
  if (b.draws() == 0 || b.draws() > kMaxBasinDraws) {
    throw ScenarioError(sweep_path + ": basin.draws must be 1 to " + std::to_string(kMaxBasinDraws));
  }
  const double low = q2_min_abs_rad(b);
  const double high = q2_max_abs_rad(b);
  if (!(low >= 0 && low <= high && high <= std::numbers::pi)) {
    throw ScenarioError(sweep_path + ": basin: need 0 <= q2_min_abs_rad <= q2_max_abs_rad <= pi");
  }
  if (spec.has_seeds()) throw ScenarioError(sweep_path + ": basin and seeds together: a basin study draws starts, not seeds");
  if (b.has_around_start_rad() && !(b.around_start_rad() > 0 && b.around_start_rad() <= std::numbers::pi)) {
    throw ScenarioError(sweep_path + ": basin.around_start_rad must be in (0, pi]");
  }
}

}  // namespace

std::string_view status_name(SweepStatus status) {
  switch (status) {
    case SweepStatus::kConverged: return "converged";
    case SweepStatus::kNotConverged: return "not-converged";
    case SweepStatus::kDiverged: return "diverged";
    case SweepStatus::kInvalid: return "invalid";
    case SweepStatus::kFailed: return "failed";
  }
  return "failed";
}

SweepPlan read_sweep(const std::string& sweep_path) {
  return parse_sweep(read_input_file(sweep_path, "sweep file"), sweep_path);
}

SweepPlan parse_sweep(const std::string& text, const std::string& sweep_path) {
  SweepPlan plan;
  plan.sweep_path = sweep_path;
  const sweep::Sweep& spec = plan.spec;
  if (const auto problem = parse_text_format(text, plan.spec)) {
    throw ScenarioError(sweep_path + ": not a valid sweep file: " + *problem);
  }
  if (spec.scenario().empty()) {
    throw ScenarioError(sweep_path + ": no scenario (scenario: \"FILE\", relative to the sweep file)");
  }
  if (spec.axes_size() == 0) throw ScenarioError(sweep_path + ": no axes");
  if (spec.has_jobs() && (spec.jobs() < 1 || spec.jobs() > kMaxSweepJobs)) {
    throw ScenarioError(sweep_path + ": jobs must be 1 to " + std::to_string(kMaxSweepJobs) + ", not " +
                        std::to_string(spec.jobs()));
  }
  for (const sweep::Axis& axis : spec.axes()) {
    const ScenarioParameter* parameter = find_parameter(axis.parameter());
    if (parameter == nullptr) throw ScenarioError(sweep_path + ": unknown parameter '" + axis.parameter() + "'");
    if (axis.values_size() == 0) throw ScenarioError(sweep_path + ": axis " + axis.parameter() + " has no values");
    if (std::find(plan.parameters.begin(), plan.parameters.end(), parameter) != plan.parameters.end()) {
      throw ScenarioError(sweep_path + ": axis " + axis.parameter() + " appears twice (one axis per parameter)");
    }
    for (int i = 0; i < axis.values_size(); ++i) {
      const double value = axis.values(i);
      if (!std::isfinite(value)) {
        throw ScenarioError(sweep_path + ": axis " + axis.parameter() + " value " + core::format_number(value) +
                            " is not a finite number");
      }
      // The same point twice would run twice and count twice in every tally and heatmap.
      if (std::find(axis.values().begin(), axis.values().begin() + i, value) != axis.values().begin() + i) {
        throw ScenarioError(sweep_path + ": axis " + axis.parameter() + " lists " + core::format_number(value) +
                            " twice (each value once)");
      }
    }
    plan.parameters.push_back(parameter);
    plan.axis_values.emplace_back(axis.values().begin(), axis.values().end());
  }
  const std::string scenario_path = (std::filesystem::path(sweep_path).parent_path() / spec.scenario()).string();
  plan.scenario = load_scenario(scenario_path);
  for (const ScenarioParameter* parameter : plan.parameters) {
    if (!parameter->unfit) continue;
    if (const auto reason = parameter->unfit(plan.scenario.proto, scenario_path)) {
      throw ScenarioError(sweep_path + ": axis " + std::string(parameter->name) + " " + *reason);
    }
  }
  for (std::size_t a = 0; a < plan.parameters.size(); ++a) {
    if (!plan.parameters[a]->bad_value) continue;
    for (const double value : plan.axis_values[a]) {
      if (const auto reason = plan.parameters[a]->bad_value(plan.scenario.proto, value)) {
        throw ScenarioError(sweep_path + ": axis " + std::string(plan.parameters[a]->name) + " value " +
                            core::format_number(value) + " " + *reason);
      }
    }
  }
  if (spec.has_basin()) check_basin(spec, sweep_path);
  if (spec.has_seeds() && spec.seeds() == 0) throw ScenarioError(sweep_path + ": seeds must be at least 1");
  plan.runs_per_point = spec.has_basin() ? spec.basin().draws() : (spec.has_seeds() ? spec.seeds() : 1);
  double runs = plan.runs_per_point;
  for (const std::vector<double>& values : plan.axis_values) runs *= static_cast<double>(values.size());
  if (runs > kMaxSweepRuns) {
    throw ScenarioError(sweep_path + ": the grid is " + core::format_number(runs) + " runs (axes x " +
                        (spec.has_basin() ? "draws" : "seeds") + "), more than the limit of " +
                        core::format_number(kMaxSweepRuns) + ": split it into several sweeps");
  }
  if (spec.has_duration_s()) {
    plan.duration_s = spec.duration_s();
    // An invalid sweep-wide duration is the sweep file's error, not every point's.
    core::SystemSpec with_duration = plan.scenario.spec;
    with_duration.duration_s = *plan.duration_s;
    if (const auto problem = run_length_problem(with_duration, 0)) {
      throw ScenarioError(sweep_path + ": duration_s: " + *problem);
    }
  }
  return plan;
}

std::size_t sweep_jobs(const SweepPlan& plan, int command_line_jobs, unsigned cores) {
  if (command_line_jobs > 0) return static_cast<std::size_t>(command_line_jobs);
  if (plan.spec.has_jobs()) return plan.spec.jobs();
  return std::max(1u, cores);
}

std::vector<SweepRun> expand_grid(const SweepPlan& plan, const std::string& out_dir) {
  const bool basin = plan.spec.has_basin();
  std::vector<SweepRun> runs;
  std::vector<std::size_t> counter(plan.parameters.size(), 0);
  while (true) {
    std::vector<double> values;
    for (std::size_t a = 0; a < plan.parameters.size(); ++a) values.push_back(plan.axis_values[a][counter[a]]);
    for (std::uint32_t k = 1; k <= plan.runs_per_point; ++k) {
      SweepRun r;
      r.index = static_cast<std::uint32_t>(runs.size());
      r.values = values;
      r.seed = basin ? 1 : k;
      r.draw = basin ? k : 0;
      char name[16];
      std::snprintf(name, sizeof name, "%04u", r.index);
      r.dir = out_dir + "/runs/" + name;
      Scenario point = apply_point(plan.scenario.proto, plan.parameters, values, r.seed, plan.duration_s);
      if (basin) apply_draw(point, plan.spec.basin(), r.draw);
      pb::TextFormat::PrintToString(point, &r.scenario_text);
      try {
        (void)parse_scenario(r.scenario_text, "grid point");
      } catch (const ScenarioError& e) {
        r.invalid = e.what();
      }
      runs.push_back(std::move(r));
    }
    // The next point, the last axis fastest.
    std::size_t a = plan.parameters.size();
    while (a > 0 && ++counter[a - 1] == plan.axis_values[a - 1].size()) counter[--a] = 0;
    if (a == 0) break;
  }
  return runs;
}

Scenario apply_point(Scenario scenario, std::span<const ScenarioParameter* const> parameters,
                     std::span<const double> values, std::uint32_t seed, std::optional<double> duration_s) {
  apply_parameters(scenario, parameters, values);
  scenario.mutable_network()->set_seed(seed);
  if (duration_s) scenario.mutable_timing()->set_duration_s(*duration_s);
  return scenario;
}

void apply_draw(Scenario& s, const sweep::Basin& basin, std::uint32_t draw) {
  std::mt19937_64 rng((basin.has_seed() ? basin.seed() : 1) * 0x9E3779B97F4A7C15ull + draw);
  std::uniform_real_distribution<double> q1(-std::numbers::pi, std::numbers::pi);
  std::uniform_real_distribution<double> q2_abs(q2_min_abs_rad(basin), q2_max_abs_rad(basin));
  std::uniform_real_distribution<double> sign(0.0, 1.0);
  const double around = basin.has_around_start_rad() ? basin.around_start_rad() : 0.0;
  std::uniform_real_distribution<double> offset(-around, around);
  for (int a = 0; a < s.arms_size(); ++a) {
    auto* arm = s.mutable_arms(a);
    const double start_q1 = arm->q0_rad_size() == 2 ? arm->q0_rad(0) : 0.0;
    const double start_q2 = arm->q0_rad_size() == 2 ? arm->q0_rad(1) : 0.0;
    arm->clear_q0_rad();
    arm->clear_q_dot0_rad_s();  // at rest (Assumption 1 for PA arms; FA arms alike)
    if (basin.has_around_start_rad()) {
      arm->add_q0_rad(start_q1 + offset(rng));
      arm->add_q0_rad(start_q2 + offset(rng));
      continue;
    }
    arm->add_q0_rad(q1(rng));
    const double magnitude = q2_abs(rng);
    arm->add_q0_rad(sign(rng) < 0.5 ? -magnitude : magnitude);
  }
}

bool done_before(const SweepRun& run) {
  return read_text_file(run.dir + "/scenario.txtpb") == run.scenario_text && read_summary(run.dir).has_value();
}

bool sim_ran(int wait_status) {
  return WIFEXITED(wait_status) && (WEXITSTATUS(wait_status) == kExitOk || WEXITSTATUS(wait_status) == kExitNotConverged);
}

SweepResult result_of(const SweepRun& run, const std::optional<record::RunSummary>& summary) {
  SweepResult result;
  sweep::SweepRow& row = result.row;
  row.set_index(run.index);
  for (double v : run.values) row.add_values(v);
  row.set_seed(run.seed);
  row.set_draw(run.draw);
  if (!run.invalid.empty()) {
    result.status = SweepStatus::kInvalid;
    row.set_verdict("refused");  // the scenario checks refused it: counted apart
    row.set_error(run.invalid);
    row.set_max_distance_error_m(kNoDistanceM);  // not 0, which would read as a perfect run
  } else if (!summary) {
    result.status = SweepStatus::kFailed;  // the row stays, saying so: a sweep never loses a point
    row.set_error("no readable summary: see " + run.dir + "/sim.log");
    row.set_max_distance_error_m(kNoDistanceM);
  } else {
    const double err = summary->max_distance_error_m();
    const bool diverged = !std::isfinite(err);
    result.status = summary->converged() ? SweepStatus::kConverged
                                         : (diverged ? SweepStatus::kDiverged : SweepStatus::kNotConverged);
    row.set_verdict(summary->verdict());
    row.set_verdict_check(summary->verdict_check());
    if (summary->has_settle_time_s() && summary->converged()) row.set_settle_time_s(summary->settle_time_s());
    row.set_max_distance_error_m(diverged ? kNoDistanceM : err);
    std::uint64_t dropped = 0;
    for (const auto& link : summary->links()) dropped += link.dropped();
    row.set_messages_dropped(dropped);
  }
  row.set_status(std::string(status_name(result.status)));
  return result;
}

sweep::SweepResults collect_results(const SweepPlan& plan, std::span<const SweepResult> results) {
  sweep::SweepResults out;
  out.set_sweep(plan.sweep_path);
  for (const ScenarioParameter* parameter : plan.parameters) out.add_parameters(std::string(parameter->name));
  for (const SweepResult& result : results) *out.add_rows() = result.row;
  return out;
}

// RFC 4180: the field in double quotes, a quote inside doubled (error texts quote file names).
std::string csv_quoted(const std::string& text) {
  std::string out = "\"";
  for (const char c : text) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string results_csv(const sweep::SweepResults& results) {
  std::ostringstream csv;
  csv << "index";
  for (const std::string& p : results.parameters()) csv << "," << p;
  csv << ",seed,status,settle_time_s,max_distance_error_m,messages_dropped,error,verdict,draw,verdict_check\n";
  for (const sweep::SweepRow& row : results.rows()) {
    csv << row.index();
    for (double v : row.values()) csv << "," << core::format_number(v);
    csv << "," << row.seed() << "," << row.status() << ","
        << (row.has_settle_time_s() ? core::format_number(row.settle_time_s()) : "") << ","
        << core::format_number(row.max_distance_error_m()) << "," << row.messages_dropped() << ","
        << csv_quoted(row.error()) << "," << row.verdict() << "," << row.draw() << "," << csv_quoted(row.verdict_check()) << "\n";
  }
  return csv.str();
}

std::string tally(std::span<const SweepResult> results, std::size_t resumed) {
  std::size_t converged = 0;
  std::map<std::string, int> by_verdict;
  for (const SweepResult& result : results) {
    converged += result.status == SweepStatus::kConverged;
    ++by_verdict[result.row.verdict().empty() ? std::string(status_name(result.status)) : result.row.verdict()];
  }
  std::string counts;
  for (const auto& [verdict, count] : by_verdict) counts += (counts.empty() ? "" : ", ") + verdict + " " + std::to_string(count);
  return std::to_string(results.size()) + " runs (" + std::to_string(resumed) + " resumed), " + std::to_string(converged) +
         " converged (" + counts + ")";
}

std::string format_eta(double seconds) {
  const int s = static_cast<int>(std::lround(seconds));
  char buf[32];
  std::snprintf(buf, sizeof buf, "%dm%02ds", s / 60, s % 60);
  return buf;
}

std::string progress_line(const SweepProgress& p) {
  constexpr std::size_t kWidth = 30;
  const std::size_t fresh_done = p.finished - p.resumed;
  const std::size_t left = p.total - p.finished;
  const std::size_t filled = kWidth * p.finished / std::max<std::size_t>(1, p.total);
  const std::string eta = fresh_done ? format_eta(p.elapsed_s / static_cast<double>(fresh_done) * static_cast<double>(left))
                                     : "--";
  return "[" + std::string(filled, '#') + std::string(kWidth - filled, '.') + "] " + std::to_string(p.finished) + "/" +
         std::to_string(p.total) + " runs, " + std::to_string(p.running) + " running, ETA " + eta;
}

}  // namespace armada::io
