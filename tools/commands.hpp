// Shared by the armada subcommands.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "armada/io/exit_codes.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/launch/plan.hpp"

namespace CLI {
class App;
}

namespace armada::tools {

using armada::kExitBadInput;
using armada::kExitNotConverged;
using armada::kExitOk;
using armada::kExitRuntime;

// armada run's options: runtime/launch/plan.hpp, where the plan that reads them is.
using RunOptions = runtime::RunOptions;

struct SweepOptions {
  std::string sweep_path;
  std::string out_dir = "out/sweep";
  int jobs = 0;
  bool quiet = false;
  bool no_explain = false;  // each point's armada sim --no-explain
  // One grid point only (a Slurm array task runs this), or the results of what OUT holds.
  int point = -1;
  bool collect = false;
  // The points as a Slurm job array (docs/sweeps.md).
  bool slurm = false;
  std::string partition;
  int max_running = 0;  // 0: as many at once as the cluster gives
  std::string time_limit;
  std::vector<std::string> sbatch_args;
  bool wait = false;
  // The points over ssh hosts through GNU parallel.
  std::string hosts_path;
};

struct ReportOptions {
  std::string dir;
  std::string out_dir;  // empty: DIR/report
  bool quiet = false;
};

CLI::App* add_report_command(CLI::App& app, ReportOptions& options);
int render_report(const ReportOptions& options);

CLI::App* add_sweep_command(CLI::App& app, SweepOptions& options);
int run_sweep(const SweepOptions& options);

// --neighbour-delay, --neighbour-loss, --state-delay, … on a subcommand.
void add_network_options(CLI::App& command, io::NetworkOverrides& overrides);

CLI::App* add_run_command(CLI::App& app, RunOptions& options);
int run_distributed(const RunOptions& options);

}  // namespace armada::tools
