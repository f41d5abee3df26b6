// Shared by the armada subcommands.
#pragma once

#include <optional>
#include <string>

#include "armada/io/exit_codes.hpp"
#include "armada/io/scenario.hpp"

namespace CLI {
class App;
}

namespace armada::tools {

using armada::kExitBadInput;
using armada::kExitNotConverged;
using armada::kExitOk;
using armada::kExitRuntime;

struct RunOptions {
  std::string scenario_path;
  std::string mode = "lockstep";
  std::optional<double> duration_s;
  std::string out_dir = "out";
  int csv_every = 1;
  int domain_id = -1;  // −1: lease one no other armada run on this host holds
  double start_timeout_s = 20.0;
  std::optional<double> neighbour_wait_s;          // realtime, passed to the agents
  std::optional<double> command_deadline_fraction;  // realtime, passed to the plant
  std::string late_policy = "zero";                 // realtime, passed to the plant
  int rt_priority = -1;       // plant and agents: SCHED_FIFO priority; −1 = the mode's default
  std::string cpu_affinity;   // every child: CPUs it may run on
  bool quiet = false;
  io::NetworkOverrides network;
  std::string security_dir;  // deploy/security-init.sh output: each child runs with its own identity
  bool record = false;       // an armada-recorder writes OUT/record.mcap; the plant waits for it
  bool view = false;         // an armada-view serves the live view on 127.0.0.1:view_port
  int view_port = 8765;
};

struct SweepOptions {
  std::string sweep_path;
  std::string out_dir = "out/sweep";
  int jobs = 0;
  bool quiet = false;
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
