// What `armada sweep` decides, apart from its processes (tools/sweep.cpp starts and waits for
// them): the sweep file read and checked, the grid of runs (row-major over the axes, seeds or
// basin draws innermost) and each one's scenario, which runs a resumed sweep skips, the rows of
// results.csv / results.json, and the progress line.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "armada/io/parameters.hpp"
#include "armada/io/scenario.hpp"
#include "record.pb.h"
#include "sweep.pb.h"

namespace armada::io {

// More runs at once than this is a typo, not a machine: each is a process.
inline constexpr std::uint32_t kMaxSweepJobs = 256;
// Runs in one sweep (axes × seeds or basin draws): each keeps a directory of its own, and the
// grid is laid out in memory before the first starts; 1e6 runs are days of CPU already.
inline constexpr double kMaxSweepRuns = 1e6;

// What a run of the grid came to.
enum class SweepStatus {
  kConverged,
  kNotConverged,
  kDiverged,  // a distance error that is not finite
  kInvalid,   // the scenario checks refused the point: never run
  kFailed,    // the run left no readable summary (it crashed, was killed, exited 2 or 3)
};
// As results.csv and results.json write it: "converged", "not-converged", "diverged", …
[[nodiscard]] std::string_view status_name(SweepStatus status);

// A sweep file read and checked against its scenario.
struct SweepPlan {
  std::string sweep_path;
  armada::sweep::Sweep spec;
  std::vector<const ScenarioParameter*> parameters;  // one per axis, in the file's order
  std::vector<std::vector<double>> axis_values;      // the same order
  LoadedScenario scenario;                           // the one the points change
  std::uint32_t runs_per_point = 1;                  // network seeds 1..n, or basin draws 1..n
  std::optional<double> duration_s;                  // the sweep-wide duration, checked
};

// Every problem is a ScenarioError naming the sweep file (exit 2). The scenario path in the file
// is relative to the sweep file.
[[nodiscard]] SweepPlan read_sweep(const std::string& sweep_path);
[[nodiscard]] SweepPlan parse_sweep(const std::string& text, const std::string& sweep_path);

// Parallel runs: the command line's (when > 0), else the sweep file's, else one per core.
[[nodiscard]] std::size_t sweep_jobs(const SweepPlan& plan, int command_line_jobs, unsigned cores);

// One run of the grid.
struct SweepRun {
  std::uint32_t index = 0;
  std::vector<double> values;  // one per axis
  std::uint32_t seed = 1;      // the network seed
  std::uint32_t draw = 0;      // basin studies: which draw of starts (1, 2, …); 0 otherwise
  std::string dir;             // OUT/runs/NNNN
  std::string scenario_text;   // what its scenario.txtpb holds
  std::string invalid;         // why the scenario checks refused the point; empty when they did not
};

[[nodiscard]] std::vector<SweepRun> expand_grid(const SweepPlan& plan, const std::string& out_dir);

// One grid point: values[i] set through parameters[i], the network seed, and the sweep-wide
// duration if there is one. The loader checks the result.
[[nodiscard]] armada::scenario::Scenario apply_point(armada::scenario::Scenario scenario,
                                                     std::span<const ScenarioParameter* const> parameters,
                                                     std::span<const double> values, std::uint32_t seed,
                                                     std::optional<double> duration_s);
// Basin studies: every arm's q(0) for draw `draw` (seeded by the basin and the draw only, so the
// same at every grid point), every arm at rest.
void apply_draw(armada::scenario::Scenario& scenario, const armada::sweep::Basin& basin, std::uint32_t draw);

// A resumed sweep skips a run whose directory holds the same scenario text and a summary that
// reads back (a torn or corrupt one runs again).
[[nodiscard]] bool done_before(const SweepRun& run);
// A child `armada sim` ran to its end, converged or not (exit 0 or 1), by its wait status.
[[nodiscard]] bool sim_ran(int wait_status);

// A run's row of the results; `summary` is its summary.json, if it read back.
struct SweepResult {
  SweepStatus status = SweepStatus::kFailed;
  armada::sweep::SweepRow row;  // row.status() is status_name(status)
};
[[nodiscard]] SweepResult result_of(const SweepRun& run, const std::optional<armada::record::RunSummary>& summary);

// results.json (through to_json) and results.csv.
[[nodiscard]] armada::sweep::SweepResults collect_results(const SweepPlan& plan, std::span<const SweepResult> results);
[[nodiscard]] std::string results_csv(const armada::sweep::SweepResults& results);
// One CSV field, quoted as RFC 4180 says (quotes inside doubled).
[[nodiscard]] std::string csv_quoted(const std::string& text);
// The closing line's counts: "4 runs (3 resumed), 2 converged (converged 2, diverged 2)", a run
// counted under its verdict, or its status when it has none.
[[nodiscard]] std::string tally(std::span<const SweepResult> results, std::size_t resumed);

// "1m05s".
[[nodiscard]] std::string format_eta(double seconds);
struct SweepProgress {
  std::size_t total = 0;
  std::size_t finished = 0;  // resumed ones included
  std::size_t resumed = 0;
  std::size_t running = 0;
  double elapsed_s = 0.0;
};
// "[#####.........................] 3/18 runs, 2 running, ETA 0m42s"; the ETA comes from the
// runs this sweep ran ("--" before the first ends), since resumed ones took no time.
[[nodiscard]] std::string progress_line(const SweepProgress& progress);

}  // namespace armada::io
