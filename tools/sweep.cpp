// armada sweep SWEEP_FILE: a grid of `armada sim` runs over network, gain, timing and actuation
// parameters × seeds, in parallel up to the core count, with a progress bar. Writes
// OUT/results.csv, OUT/results.json and OUT/heatmap.svg; each run keeps its files in
// OUT/runs/NNNN/. Interrupted, it resumes: a run whose directory already holds a summary for
// the same scenario text is not run again.
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include <CLI/CLI.hpp>
#include <google/protobuf/text_format.h>
#include <google/protobuf/util/json_util.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/core/format.hpp"
#include "armada/io/record.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/child_process.hpp"
#include "armada/runtime/process.hpp"
#include "sweep.pb.h"
#include "tools/commands.hpp"

namespace armada::tools {

namespace {

namespace pb = google::protobuf;

const std::set<std::string> kParameters = {
    "neighbour_delay_s", "neighbour_loss", "neighbour_burst_steps", "state_delay_s", "state_loss",
    "command_delay_s",   "command_loss",   "kp",                    "kd",            "control_period_s",
    "pa_arms",           "actuator_fault_t_s", "watchdog_timeout_s"};

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Run {
  std::uint32_t index = 0;
  std::vector<double> values;
  std::uint32_t seed = 1;
  std::uint32_t draw = 0;  // basin studies
  std::string dir;
  std::string scenario_text;
  std::string invalid;  // set when the point does not make a valid scenario
  pid_t pid = -1;
  bool done = false;
};

// Applies one grid point to the scenario; the result is validated by the loader afterwards.
scenario::Scenario apply_point(scenario::Scenario s, const std::vector<std::string>& params,
                               const std::vector<double>& values, std::uint32_t seed,
                               std::optional<double> duration) {
  auto* net = s.mutable_network();
  std::optional<double> burst;
  for (std::size_t i = 0; i < params.size(); ++i) {
    const std::string& p = params[i];
    const double v = values[i];
    if (p == "neighbour_delay_s") net->mutable_neighbour()->set_delay_s(v);
    if (p == "neighbour_loss") net->mutable_neighbour()->set_loss(v);
    if (p == "neighbour_burst_steps") burst = v;
    if (p == "state_delay_s") net->mutable_plant_to_agent()->set_delay_s(v);
    if (p == "state_loss") net->mutable_plant_to_agent()->set_loss(v);
    if (p == "command_delay_s") net->mutable_agent_to_plant()->set_delay_s(v);
    if (p == "command_loss") net->mutable_agent_to_plant()->set_loss(v);
    if (p == "kp") s.mutable_gains()->set_kp(v);
    if (p == "kd") s.mutable_gains()->set_kd(v);
    if (p == "control_period_s") s.mutable_timing()->set_control_period_s(v);
    // The scenario's one actuator fault (checked when the sweep is read), moved to time v.
    if (p == "actuator_fault_t_s") s.mutable_faults()->mutable_actuators(0)->set_t_s(v);
    if (p == "watchdog_timeout_s") s.mutable_faults()->mutable_watchdog()->set_command_timeout_s(v);
    if (p == "pa_arms") {
      const int pa = static_cast<int>(std::lround(v));
      for (int a = 0; a < s.arms_size(); ++a) {
        s.mutable_arms(a)->set_actuation(a >= s.arms_size() - pa ? scenario::PASSIVE_ACTIVE : scenario::FULLY_ACTUATED);
      }
    }
  }
  if (burst) {
    // Long-run loss p with mean bursts of L steps: p_bg = 1/L, p_gb = p·p_bg/(1 − p).
    auto* n = net->mutable_neighbour();
    const double p = n->loss();
    n->clear_loss();
    n->set_p_bad_to_good(1.0 / std::max(1.0, *burst));
    n->set_p_good_to_bad(p >= 1.0 ? 1.0 : p * n->p_bad_to_good() / (1.0 - p));
    n->set_loss_bad(1.0);
  }
  net->set_seed(seed);
  if (duration) s.mutable_timing()->set_duration_s(*duration);
  return s;
}

// Basin studies: every arm's q(0) for draw `draw`, the same at every grid point.
void apply_draw(scenario::Scenario& s, const sweep::Basin& basin, std::uint32_t draw) {
  std::mt19937_64 rng((basin.has_seed() ? basin.seed() : 1) * 0x9E3779B97F4A7C15ull + draw);
  const double low = basin.has_q2_min_abs_rad() ? basin.q2_min_abs_rad() : 0.3;
  const double high = basin.has_q2_max_abs_rad() ? basin.q2_max_abs_rad() : 2.8;
  std::uniform_real_distribution<double> q1(-M_PI, M_PI), q2_abs(low, high), sign(0.0, 1.0);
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

std::string format_eta(double seconds) {
  const int s = static_cast<int>(std::lround(seconds));
  char buf[32];
  std::snprintf(buf, sizeof buf, "%dm%02ds", s / 60, s % 60);
  return buf;
}

}  // namespace

CLI::App* add_sweep_command(CLI::App& app, SweepOptions& o) {
  CLI::App* sweep = app.add_subcommand("sweep", "Run a grid of simulations (parameters x seeds) in parallel; resumable.");
  sweep->add_option("sweep_file", o.sweep_path, "Sweep file (protobuf text format, idl/sweep.proto)")->required();
  sweep->add_option("--out", o.out_dir, "Directory for results.csv, results.json, heatmap.png/.svg, sweep.html and runs/")
      ->capture_default_str();
  sweep->add_option("--jobs", o.jobs, "Parallel runs (default: the sweep file's, else the core count)")
      ->check(armada::runtime::number_above(0));
  sweep->add_flag("--quiet", o.quiet, "No progress bar (the closing line is still printed)");
  return sweep;
}

bool readable_summary(const std::string& dir) {
  record::RunSummary summary;
  return pb::util::JsonStringToMessage(slurp(dir + "/summary.json"), &summary).ok();
}

int run_sweep(const SweepOptions& o) {
  sweep::Sweep spec;
  {
    const std::string text = slurp(o.sweep_path);
    if (text.empty() && !std::filesystem::exists(o.sweep_path)) {
      throw io::ScenarioError(o.sweep_path + ": cannot open sweep file");
    }
    if (!pb::TextFormat::ParseFromString(text, &spec)) throw io::ScenarioError(o.sweep_path + ": not a valid sweep file");
  }
  if (spec.scenario().empty()) {
    throw io::ScenarioError(o.sweep_path + ": no scenario (scenario: \"FILE\", relative to the sweep file)");
  }
  if (spec.axes_size() == 0) throw io::ScenarioError(o.sweep_path + ": no axes");
  std::vector<std::string> params;
  std::vector<std::vector<double>> axis_values;
  for (const auto& axis : spec.axes()) {
    if (!kParameters.count(axis.parameter())) {
      throw io::ScenarioError(o.sweep_path + ": unknown parameter '" + axis.parameter() + "'");
    }
    if (axis.values_size() == 0) throw io::ScenarioError(o.sweep_path + ": axis " + axis.parameter() + " has no values");
    if (std::count(params.begin(), params.end(), axis.parameter()) > 0) {
      throw io::ScenarioError(o.sweep_path + ": axis " + axis.parameter() + " appears twice (one axis per parameter)");
    }
    params.push_back(axis.parameter());
    axis_values.emplace_back(axis.values().begin(), axis.values().end());
  }
  const std::filesystem::path base = std::filesystem::path(o.sweep_path).parent_path();
  const std::string scenario_path = (base / spec.scenario()).string();
  const io::LoadedScenario scenario = io::load_scenario(scenario_path);
  if (std::count(params.begin(), params.end(), "actuator_fault_t_s") > 0 && scenario.proto.faults().actuators_size() != 1) {
    throw io::ScenarioError(o.sweep_path + ": axis actuator_fault_t_s needs a scenario with exactly one faults.actuators entry, " +
                            scenario_path + " has " + std::to_string(scenario.proto.faults().actuators_size()));
  }
  const bool basin = spec.has_basin();
  if (basin) {
    const sweep::Basin& b = spec.basin();
    if (b.draws() == 0 || b.draws() > 100000) throw io::ScenarioError(o.sweep_path + ": basin.draws must be 1 to 100000");
    const double low = b.has_q2_min_abs_rad() ? b.q2_min_abs_rad() : 0.3;
    const double high = b.has_q2_max_abs_rad() ? b.q2_max_abs_rad() : 2.8;
    if (!(low >= 0 && low <= high && high <= M_PI)) {
      throw io::ScenarioError(o.sweep_path + ": basin: need 0 <= q2_min_abs_rad <= q2_max_abs_rad <= pi");
    }
    if (spec.has_seeds()) throw io::ScenarioError(o.sweep_path + ": basin and seeds together: a basin study draws starts, not seeds");
    if (b.has_around_start_rad() && !(b.around_start_rad() > 0 && b.around_start_rad() <= M_PI)) {
      throw io::ScenarioError(o.sweep_path + ": basin.around_start_rad must be in (0, pi]");
    }
  }
  const std::uint32_t seeds = basin ? spec.basin().draws() : (spec.has_seeds() ? std::max(1u, spec.seeds()) : 1);
  const int jobs = o.jobs > 0 ? o.jobs : (spec.has_jobs() ? static_cast<int>(spec.jobs()) : static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  std::optional<double> duration;
  if (spec.has_duration_s()) {
    duration = spec.duration_s();
    // An invalid sweep-wide duration is the sweep file's error, not every point's.
    core::SystemSpec with_duration = scenario.spec;
    with_duration.duration_s = *duration;
    if (const auto problem = io::run_length_problem(with_duration, 0)) {
      throw io::ScenarioError(o.sweep_path + ": duration_s: " + *problem);
    }
  }

  // The grid, row-major over the axes, seeds innermost.
  std::vector<Run> runs;
  std::vector<std::size_t> counter(params.size(), 0);
  io::ensure_directory(o.out_dir + "/runs");
  while (true) {
    std::vector<double> values;
    for (std::size_t a = 0; a < params.size(); ++a) values.push_back(axis_values[a][counter[a]]);
    for (std::uint32_t seed = 1; seed <= seeds; ++seed) {
      Run r;
      r.index = static_cast<std::uint32_t>(runs.size());
      r.values = values;
      r.seed = basin ? 1 : seed;
      r.draw = basin ? seed : 0;
      char name[16];
      std::snprintf(name, sizeof name, "%04u", r.index);
      r.dir = o.out_dir + "/runs/" + name;
      scenario::Scenario point = apply_point(scenario.proto, params, values, r.seed, duration);
      if (basin) apply_draw(point, spec.basin(), r.draw);
      pb::TextFormat::PrintToString(point, &r.scenario_text);
      try {
        (void)io::parse_scenario(r.scenario_text, "grid point");
      } catch (const io::ScenarioError& e) {
        r.invalid = e.what();
      }
      runs.push_back(std::move(r));
    }
    std::size_t a = params.size();
    while (a > 0 && ++counter[a - 1] == axis_values[a - 1].size()) counter[--a] = 0;
    if (a == 0) break;
  }

  const std::string armada = std::filesystem::read_symlink("/proc/self/exe").string();
  std::size_t next = 0, finished = 0, resumed = 0;
  int running = 0;
  const auto started = std::chrono::steady_clock::now();
  for (Run& r : runs) {
    if (!r.invalid.empty()) {
      r.done = true;
      ++finished;
    } else if (slurp(r.dir + "/scenario.txtpb") == r.scenario_text && readable_summary(r.dir)) {
      // Done before, with a summary that reads back (a torn or corrupt one is run again).
      r.done = true;
      ++finished;
      ++resumed;
    }
  }
  const bool terminal = ::isatty(STDERR_FILENO) == 1;  // a pipe or a log gets no progress bar
  auto progress = [&] {
    if (o.quiet || !terminal) return;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const std::size_t fresh_done = finished - resumed;
    const std::size_t left = runs.size() - finished;
    const double eta = fresh_done ? elapsed / static_cast<double>(fresh_done) * static_cast<double>(left) : 0.0;
    const int width = 30;
    const int filled = static_cast<int>(width * finished / std::max<std::size_t>(1, runs.size()));
    std::fprintf(stderr, "\r[%s%s] %zu/%zu runs, %d running, ETA %s   ", std::string(static_cast<std::size_t>(filled), '#').c_str(),
                 std::string(static_cast<std::size_t>(width - filled), '.').c_str(), finished, runs.size(), running,
                 fresh_done ? format_eta(eta).c_str() : "--");
    std::fflush(stderr);
  };
  bool any_failed = false;
  while (finished < runs.size()) {
    while (running < jobs && next < runs.size()) {
      Run& r = runs[next++];
      if (r.done) continue;
      io::ensure_directory(r.dir);
      std::filesystem::remove(r.dir + "/summary.json");
      io::write_text_file(r.dir + "/scenario.txtpb", r.scenario_text);
      r.pid = runtime::start_child({.binary = armada,
                                    .args = {"sim", r.dir + "/scenario.txtpb", "--out", r.dir, "--quiet", "--csv-every", "100"},
                                    .env = {},
                                    .log_path = r.dir + "/sim.log",
                                    .append_log = false});
      ++running;
    }
    progress();
    int status = 0;
    const pid_t pid = ::wait(&status);
    if (pid < 0) break;
    for (Run& r : runs) {
      if (r.pid != pid || r.done) continue;
      r.done = true;
      --running;
      ++finished;
      const bool ran = WIFEXITED(status) && (WEXITSTATUS(status) == kExitOk || WEXITSTATUS(status) == kExitNotConverged);
      if (!ran) {
        any_failed = true;
        std::filesystem::remove(r.dir + "/summary.json");
        std::fprintf(stderr, "\narmada sweep: run %u failed (%s); see %s/sim.log\n", r.index,
                     WIFSIGNALED(status) ? "killed by a signal" : "exit code", r.dir.c_str());
      }
    }
  }
  progress();
  if (!o.quiet && terminal) std::fprintf(stderr, "\n");

  sweep::SweepResults results;
  results.set_sweep(o.sweep_path);
  for (const std::string& p : params) results.add_parameters(p);
  std::ostringstream csv;
  csv << "index";
  for (const std::string& p : params) csv << "," << p;
  csv << ",seed,status,settle_time_s,max_distance_error_m,messages_dropped,error,verdict,draw\n";
  for (const Run& r : runs) {
    auto* row = results.add_rows();
    row->set_index(r.index);
    for (double v : r.values) row->add_values(v);
    row->set_seed(r.seed);
    row->set_draw(r.draw);
    if (!r.invalid.empty()) {
      row->set_status("invalid");
      row->set_verdict("refused");  // the scenario checks refused it: counted apart
      row->set_error(r.invalid);
    } else {
      record::RunSummary summary;
      if (!pb::util::JsonStringToMessage(slurp(r.dir + "/summary.json"), &summary).ok()) {
        row->set_status("failed");  // the row stays, saying so: a sweep never loses a point
        row->set_error("no readable summary: see " + r.dir + "/sim.log");
        row->set_max_distance_error_m(1e300);
        csv << row->index();
        for (double v : row->values()) csv << "," << core::format_number(v);
        csv << "," << row->seed() << ",failed,," << core::format_number(row->max_distance_error_m()) << ",0,\""
            << row->error() << "\",," << row->draw() << "\n";
        continue;
      }
      const double err = summary.max_distance_error_m();
      const bool diverged = !std::isfinite(err);
      row->set_status(summary.converged() ? "converged" : (diverged ? "diverged" : "not-converged"));
      row->set_verdict(summary.verdict());
      if (summary.has_settle_time_s() && summary.converged()) row->set_settle_time_s(summary.settle_time_s());
      row->set_max_distance_error_m(diverged ? 1e300 : err);
      std::uint64_t dropped = 0;
      for (const auto& l : summary.links()) dropped += l.dropped();
      row->set_messages_dropped(dropped);
    }
    csv << row->index();
    for (double v : row->values()) csv << "," << core::format_number(v);
    csv << "," << row->seed() << "," << row->status() << ","
        << (row->has_settle_time_s() ? core::format_number(row->settle_time_s()) : "") << ","
        << core::format_number(row->max_distance_error_m()) << "," << row->messages_dropped() << ",\""
        << row->error() << "\"," << row->verdict() << "," << row->draw() << "\n";
  }
  io::write_text_file(o.out_dir + "/results.csv", csv.str());
  io::write_text_file(o.out_dir + "/results.json", io::to_json(results));
  // The heatmaps come from armada report's renderer (matplotlib), into this directory.
  const bool drawn = render_report({.dir = o.out_dir, .out_dir = o.out_dir, .quiet = true}) == kExitOk;
  {
    int converged = 0;
    for (const auto& row : results.rows()) converged += row.status() == "converged";
    std::map<std::string, int> verdicts;
    for (const auto& row : results.rows()) ++verdicts[row.verdict().empty() ? row.status() : row.verdict()];
    std::string counts;
    for (const auto& [verdict, count] : verdicts) counts += (counts.empty() ? "" : ", ") + verdict + " " + std::to_string(count);
    std::printf("armada sweep: %d runs (%zu resumed), %d converged (%s); wrote %s/results.csv, results.json%s\n",
                results.rows_size(), resumed, converged, counts.c_str(), o.out_dir.c_str(),
                drawn ? ", heatmap.png/.svg and sweep.html" : " (no figures: see the error above)");
  }
  return any_failed ? kExitRuntime : kExitOk;
}

}  // namespace armada::tools
