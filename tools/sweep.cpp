// armada sweep SWEEP_FILE: a grid of `armada sim` runs over network, gain, timing and actuation
// parameters × seeds, in parallel up to the core count, with a progress bar. Writes
// OUT/results.csv, OUT/results.json and OUT/heatmap.svg; each run keeps its files in
// OUT/runs/NNNN/. Interrupted, it resumes: a run whose directory already holds a summary for
// the same scenario text is not run again. What is decided — the grid, each point's scenario,
// what resumes, the results — is io/sweep_plan.hpp's; this file runs the children and writes.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include <CLI/CLI.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/record.hpp"
#include "armada/io/sweep_plan.hpp"
#include "armada/runtime/child_process.hpp"
#include "armada/runtime/process.hpp"
#include "tools/commands.hpp"

namespace armada::tools {

CLI::App* add_sweep_command(CLI::App& app, SweepOptions& o) {
  CLI::App* sweep = app.add_subcommand("sweep", "Run a grid of simulations (parameters x seeds) in parallel; resumable.");
  sweep->add_option("sweep_file", o.sweep_path, "Sweep file (protobuf text format, idl/sweep.proto)")->required();
  sweep->add_option("--out", o.out_dir, "Directory for results.csv, results.json, heatmap.png/.svg, sweep.html and runs/")
      ->capture_default_str();
  sweep->add_option("--jobs", o.jobs, "Parallel runs (default: the sweep file's, else the core count)")
      ->check(armada::runtime::number_in(1, io::kMaxSweepJobs));
  sweep->add_flag("--quiet", o.quiet, "No progress bar (the closing line is still printed)");
  return sweep;
}

int run_sweep(const SweepOptions& o) {
  const io::SweepPlan plan = io::read_sweep(o.sweep_path);
  const std::size_t jobs = io::sweep_jobs(plan, o.jobs, std::thread::hardware_concurrency());
  const std::vector<io::SweepRun> runs = io::expand_grid(plan, o.out_dir);
  if (std::all_of(runs.begin(), runs.end(), [](const io::SweepRun& r) { return !r.invalid.empty(); })) {
    // Nothing would run: the grid is the mistake, not each point.
    throw io::ScenarioError(o.sweep_path + ": every point of the grid is refused; the first: " + runs.front().invalid);
  }
  io::ensure_directory(o.out_dir);  // an empty --out is refused here, not taken as "/runs"
  io::ensure_directory(o.out_dir + "/runs");

  std::vector<bool> done(runs.size(), false);  // refused, or finished before: not run
  std::size_t finished = 0, resumed = 0;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    if (!runs[i].invalid.empty()) {
      done[i] = true;
      ++finished;
    } else if (io::done_before(runs[i])) {
      done[i] = true;
      ++finished;
      ++resumed;
    }
  }
  const std::string armada = std::filesystem::read_symlink("/proc/self/exe").string();
  std::map<pid_t, std::size_t> running;  // child → its run
  const auto started = std::chrono::steady_clock::now();
  const bool show_progress = !o.quiet && ::isatty(STDERR_FILENO) == 1;  // a pipe or a log gets no progress bar
  auto progress = [&] {
    if (!show_progress) return;
    const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const std::string line = io::progress_line(
        {.total = runs.size(), .finished = finished, .resumed = resumed, .running = running.size(), .elapsed_s = elapsed_s});
    std::fprintf(stderr, "\r%s   ", line.c_str());
    std::fflush(stderr);
  };
  bool any_failed = false;
  std::size_t next = 0;
  while (finished < runs.size()) {
    while (running.size() < jobs && next < runs.size()) {
      const std::size_t i = next++;
      if (done[i]) continue;
      const io::SweepRun& r = runs[i];
      io::ensure_directory(r.dir);
      std::filesystem::remove(r.dir + "/summary.json");
      io::write_text_file(r.dir + "/scenario.txtpb", r.scenario_text);
      running[runtime::start_child({.binary = armada,
                                    .args = {"sim", r.dir + "/scenario.txtpb", "--out", r.dir, "--quiet", "--csv-every", "100"},
                                    .env = {},
                                    .log_path = r.dir + "/sim.log",
                                    .append_log = false,
                                    .stdin_path = {},
                                    .control_socket = false,
                                    .stdout_path = {},
                                    .own_process_group = false})] = i;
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
    if (!io::sim_ran(status)) {
      any_failed = true;
      std::filesystem::remove(r.dir + "/summary.json");
      std::fprintf(stderr, "\narmada sweep: run %u failed (%s); see %s/sim.log\n", r.index,
                   WIFSIGNALED(status) ? "killed by a signal" : "exit code", r.dir.c_str());
    }
  }
  progress();
  if (show_progress) std::fprintf(stderr, "\n");

  std::vector<io::SweepResult> results;
  for (const io::SweepRun& r : runs) {
    results.push_back(io::result_of(r, r.invalid.empty() ? io::read_summary(r.dir) : std::nullopt));
  }
  const sweep::SweepResults table = io::collect_results(plan, results);
  io::write_text_file(o.out_dir + "/results.csv", io::results_csv(table));
  io::write_text_file(o.out_dir + "/results.json", io::to_json(table));
  // The heatmaps come from armada report's renderer (matplotlib), into this directory.
  const bool drawn = render_report({.dir = o.out_dir, .out_dir = o.out_dir, .quiet = true}) == kExitOk;
  std::printf("armada sweep: %s; wrote %s/results.csv, results.json%s\n", io::tally(results, resumed).c_str(),
              o.out_dir.c_str(), drawn ? ", heatmap.png/.svg and sweep.html" : " (no figures: see the error above)");
  return any_failed ? kExitRuntime : kExitOk;
}

}  // namespace armada::tools
