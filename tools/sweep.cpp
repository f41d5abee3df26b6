// armada sweep SWEEP_FILE: a grid of `armada sim` runs over network, gain, timing and actuation
// parameters × seeds. Three ways to run the points (docs/sweeps.md): here, in parallel up to the
// core count with a progress bar; as a Slurm job array (--slurm); or over ssh hosts through GNU
// parallel (--hosts), those two in tools/sweep_cluster.cpp. Writes OUT/results.csv,
// OUT/results.json and the figures; each run keeps its files in OUT/runs/NNNN/. Interrupted, it
// resumes: a run whose directory already holds a summary for the same scenario text is not run
// again. What is decided — the grid, each point's scenario, what resumes, the results — is
// io/sweep_plan.hpp's; this file runs the children and writes.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include <CLI/CLI.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/files.hpp"
#include "armada/io/summary.hpp"
#include "armada/io/sweep_cluster.hpp"
#include "armada/io/sweep_plan.hpp"
#include "armada/runtime/launch/child_process.hpp"
#include "armada/runtime/shared/process.hpp"
#include "tools/commands.hpp"
#include "tools/sweep_runs.hpp"

namespace armada::tools {

CLI::App* add_sweep_command(CLI::App& app, SweepOptions& o) {
  CLI::App* sweep = app.add_subcommand(
      "sweep", "Run a grid of simulations (parameters x seeds): here in parallel, as a Slurm job array, or over ssh hosts "
               "with GNU parallel; resumable.");
  sweep->add_option("sweep_file", o.sweep_path, "Sweep file (protobuf text format, idl/sweep.proto)")->required();
  sweep->add_option("--out", o.out_dir, "Directory for results.csv, results.json, heatmap.png/.svg, sweep.html and runs/")
      ->capture_default_str();
  CLI::Option* jobs = sweep->add_option("--jobs", o.jobs, "Parallel runs here (default: the sweep file's, else the core count)")
                          ->check(armada::runtime::number_in(1, io::kMaxSweepJobs));
  sweep->add_flag("--quiet", o.quiet, "No progress bar (the closing line is still printed)");
  sweep->add_flag("--no-explain", o.no_explain,
                  "Do not rerun a point that did not converge to confirm its verdict (armada sim --no-explain): "
                  "cheaper per failed point; its row's verdict_check says it is not confirmed");

  CLI::Option* point = sweep->add_option("--point", o.point, "Run only this grid point (its index) into OUT/runs/, as a Slurm task does")
                           ->check(armada::runtime::number_in(0, io::kMaxSweepRuns - 1));
  CLI::Option* collect = sweep->add_flag("--collect", o.collect,
                                         "Run nothing: write the results (and figures) of what OUT holds, with the failed "
                                         "points' Slurm or GNU parallel notes");

  CLI::Option* slurm =
      sweep->add_flag("--slurm", o.slurm,
                      "Submit the points with no readable result as one Slurm job array; OUT must be on a file system "
                      "the nodes share. The results come from a dependent job, or with --wait from here");
  CLI::Option* partition = sweep->add_option("--partition", o.partition, "--slurm: the partition (default: the cluster's)");
  CLI::Option* max_running = sweep->add_option("--max-running", o.max_running, "--slurm: at most this many tasks at once")
                                 ->check(armada::runtime::number_in(1, io::kMaxSweepRuns));
  CLI::Option* time_limit =
      sweep->add_option("--time-limit", o.time_limit, "--slurm: each task's time limit, as sbatch --time takes it (e.g. 30, 2:00:00)")
          ->check([](const std::string& t) {
            return io::valid_slurm_time(t) ? std::string()
                                           : "'" + t + "' is not a Slurm time (minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM:SS)";
          });
  CLI::Option* sbatch_arg =
      sweep->add_option("--sbatch-arg", o.sbatch_args, "--slurm: one more argument for sbatch (repeat it), e.g. --sbatch-arg=--mem=1G")
          ->allow_extra_args(false);
  CLI::Option* wait = sweep->add_flag("--wait", o.wait, "--slurm: follow the array here with a progress line, then collect");
  CLI::Option* hosts =
      sweep->add_option("--hosts", o.hosts_path,
                        "Run the points over these ssh hosts with GNU parallel (a hosts file, docs/multi-host.md; each "
                        "host's jobs: points at once there)");

  for (CLI::Option* slurm_only : {partition, max_running, time_limit, sbatch_arg, wait}) slurm_only->needs(slurm);
  slurm->excludes(hosts)->excludes(jobs);
  hosts->excludes(jobs);
  for (CLI::Option* other : {slurm, hosts, collect, jobs}) point->excludes(other);
  collect->excludes(slurm)->excludes(hosts)->excludes(jobs);
  return sweep;
}

std::string armada_binary() { return std::filesystem::read_symlink("/proc/self/exe").string(); }

SweepSetup load_sweep(const std::string& sweep_path, const std::string& out_dir, std::optional<std::size_t> only) {
  SweepSetup s{.plan = io::read_sweep(sweep_path), .runs = {}, .out_dir = out_dir, .done = {}, .resumed = 0};
  s.runs = io::expand_grid(s.plan, out_dir);
  if (std::all_of(s.runs.begin(), s.runs.end(), [](const io::SweepRun& r) { return !r.invalid.empty(); })) {
    throw io::ScenarioError(sweep_path + ": every point of the grid is refused; the first: " + s.runs.front().invalid);
  }
  io::ensure_directory(out_dir);  // an empty --out is refused here, not taken as "/runs"
  io::ensure_directory(out_dir + "/runs");
  s.done.assign(s.runs.size(), false);
  for (std::size_t i = 0; i < s.runs.size(); ++i) {
    if (only && i != *only) continue;
    if (!s.runs[i].invalid.empty()) {
      s.done[i] = true;
    } else if (io::done_before(s.runs[i])) {
      s.done[i] = true;
      ++s.resumed;
    }
  }
  return s;
}

void prepare_run_dir(const io::SweepRun& run) {
  io::ensure_directory(run.dir);
  std::filesystem::remove(run.dir + "/summary.json");
  io::write_text_file(run.dir + "/scenario.txtpb", run.scenario_text);
}

std::vector<std::string> sim_arguments(const std::string& run_dir, bool explain) {
  std::vector<std::string> args = {"sim", run_dir + "/scenario.txtpb", "--out", run_dir, "--quiet", "--csv-every", "100"};
  if (!explain) args.push_back("--no-explain");
  return args;
}

int write_sweep_results(const SweepSetup& s, const std::map<std::uint32_t, std::string>& notes) {
  std::vector<io::SweepResult> results;
  bool any_failed = false;
  for (const io::SweepRun& r : s.runs) {
    io::SweepResult result = io::result_of(r, r.invalid.empty() ? io::read_summary(r.dir) : std::nullopt);
    if (result.status == io::SweepStatus::kFailed) {
      any_failed = true;
      if (const auto note = notes.find(r.index); note != notes.end()) {
        result.row.set_error(result.row.error() + "; " + note->second);
      }
    }
    results.push_back(std::move(result));
  }
  const sweep::SweepResults table = io::collect_results(s.plan, results);
  io::write_text_file(s.out_dir + "/results.csv", io::results_csv(table));
  io::write_text_file(s.out_dir + "/results.json", io::to_json(table));
  // The heatmaps come from armada report's renderer (matplotlib), into this directory.
  const bool drawn = render_report({.dir = s.out_dir, .out_dir = s.out_dir, .quiet = true}) == kExitOk;
  std::printf("armada sweep: %s; wrote %s/results.csv, results.json%s\n", io::tally(results, s.resumed).c_str(),
              s.out_dir.c_str(), drawn ? ", heatmap.png/.svg and sweep.html" : " (no figures: see the error above)");
  std::fflush(stdout);
  return any_failed ? kExitRuntime : kExitOk;
}

namespace {

pid_t start_sim(const io::SweepRun& r, bool explain) {
  prepare_run_dir(r);
  return runtime::start_child({.binary = armada_binary(),
                               .args = sim_arguments(r.dir, explain),
                               .env = {},
                               .log_path = r.dir + "/sim.log",
                               .append_log = false,
                               .stdin_path = {},
                               .control_socket = false,
                               .stdout_path = {},
                               .own_process_group = false});
}

// A run that did not get to its end leaves no summary that could pass for its result.
void report_failed_run(const io::SweepRun& r, int status) {
  std::filesystem::remove(r.dir + "/summary.json");
  std::fprintf(stderr, "\narmada sweep: run %u failed (%s); see %s/sim.log\n", r.index,
               runtime::describe_exit(status).c_str(), r.dir.c_str());
}

// --point I: the one run, as the pool runs it; exit 0 when it ran to its end (converged or not),
// 3 when it did not, so a scheduler's "failed" means the run failed.
int run_one_point(const SweepOptions& o) {
  const SweepSetup s = load_sweep(o.sweep_path, o.out_dir, static_cast<std::size_t>(o.point));
  if (static_cast<std::size_t>(o.point) >= s.runs.size()) {
    throw io::ScenarioError(o.sweep_path + ": --point " + std::to_string(o.point) + " is not a point of the grid (0-" +
                            std::to_string(s.runs.size() - 1) + ")");
  }
  const io::SweepRun& r = s.runs[static_cast<std::size_t>(o.point)];
  if (!r.invalid.empty()) {
    std::printf("armada sweep: point %u is refused by the scenario checks (a row of status invalid): %s\n", r.index,
                r.invalid.c_str());
    return kExitOk;
  }
  if (s.done[r.index]) {
    std::printf("armada sweep: point %u has its result already (%s/summary.json)\n", r.index, r.dir.c_str());
    return kExitOk;
  }
  const pid_t pid = start_sim(r, !o.no_explain);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!io::sim_ran(status)) {
    report_failed_run(r, status);
    return kExitRuntime;
  }
  if (!o.quiet) std::printf("armada sweep: point %u ran; its files are in %s\n", r.index, r.dir.c_str());
  return kExitOk;
}

int run_local_pool(const SweepOptions& o) {
  const SweepSetup s = load_sweep(o.sweep_path, o.out_dir);
  const std::vector<io::SweepRun>& runs = s.runs;
  const std::size_t jobs = io::sweep_jobs(s.plan, o.jobs, std::thread::hardware_concurrency());
  std::size_t finished = static_cast<std::size_t>(std::count(s.done.begin(), s.done.end(), true));
  std::map<pid_t, std::size_t> running;  // child → its run
  const auto started = std::chrono::steady_clock::now();
  const bool show_progress = !o.quiet && ::isatty(STDERR_FILENO) == 1;  // a pipe or a log gets no progress bar
  auto progress = [&] {
    if (!show_progress) return;
    const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const std::string line = io::progress_line(
        {.total = runs.size(), .finished = finished, .resumed = s.resumed, .running = running.size(), .elapsed_s = elapsed_s});
    std::fprintf(stderr, "\r%s   ", line.c_str());
    std::fflush(stderr);
  };
  std::size_t next = 0;
  while (finished < runs.size()) {
    while (running.size() < jobs && next < runs.size()) {
      const std::size_t i = next++;
      if (!s.done[i]) running[start_sim(runs[i], !o.no_explain)] = i;
    }
    progress();
    int status = 0;
    const pid_t pid = ::wait(&status);
    if (pid < 0) break;
    const auto child = running.find(pid);
    if (child == running.end()) continue;
    const io::SweepRun& r = runs[child->second];
    running.erase(child);
    ++finished;
    if (!io::sim_ran(status)) report_failed_run(r, status);
  }
  progress();
  if (show_progress) std::fprintf(stderr, "\n");
  return write_sweep_results(s, {});
}

}  // namespace

int run_sweep(const SweepOptions& o) {
  if (o.point >= 0) return run_one_point(o);
  if (o.collect) {
    const SweepSetup s = load_sweep(o.sweep_path, o.out_dir);
    return write_sweep_results(s, engine_notes(s));
  }
  if (o.slurm) return run_sweep_on_slurm(o);
  if (!o.hosts_path.empty()) return run_sweep_on_hosts(o);
  return run_local_pool(o);
}

}  // namespace armada::tools
