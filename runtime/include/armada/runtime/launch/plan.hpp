// armada run's plan, decided before anything starts: its options, what it refuses, and each
// child's argv and environment (tools/run.cpp starts them; runtime/launch/supervise.hpp watches
// them). Nothing here starts a process or joins a domain, so tests need neither.
#pragma once

#include <optional>
#include <set>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "armada/core/system.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/launch/child_process.hpp"
#include "armada/runtime/shared/options.hpp"

namespace armada::runtime {

struct RunOptions {
  std::string scenario_path;
  std::string out_dir = "out";
  // What armada run passes on to its children (runtime/shared/options.hpp); its domain unset:
  // the launcher leases one no other armada run on this host holds.
  options::Values shared;
  [[nodiscard]] std::string mode() const { return options::kMode.of(shared); }
  [[nodiscard]] bool realtime() const { return options::mode_of(shared) == Mode::kRealtime; }
  bool quiet = false;
  io::NetworkOverrides network;  // added by the caller (tools: add_network_options)
  std::string security_dir;  // deploy/security-init.sh output: each child runs with its own identity
  bool record = false;       // an armada-recorder writes OUT/record.mcap; the plant waits for it
  bool view = false;         // an armada-view serves the live view on 127.0.0.1:view_port
  int view_port = options::kDefaultViewPort;
  // Supervision (--respawn): a process that ends before the run does is started again after
  // respawn_delay_s, at most respawn_limit times in respawn_window_s (systemd's StartLimitBurst=5
  // in StartLimitIntervalSec=10 s, with its RestartSec of 100 ms); past that the run ends, exit 3,
  // naming the process and its deaths. The plant resumes from its checkpoint (OUT/plant.journal),
  // which no_checkpoint turns off (and with it the plant's respawn).
  bool respawn = false;
  std::set<std::string> respawn_roles;  // a hosts file's `respawn` (without --respawn: only these)
  bool no_checkpoint = false;
  double respawn_delay_s = 0.1;
  int respawn_limit = 5;
  double respawn_window_s = 10.0;
  // Every process's log lines also on the terminal (stderr) as they come, prefixed with its
  // host and name; always so across hosts unless --quiet.
  bool follow_logs = false;
  // Across hosts (docs/multi-host.md): the hosts file; empty: every process on this host.
  std::string hosts_path;
  bool copy_binaries = false;  // copy this build's binaries into each host's workdir
  bool keep_remote = false;    // leave each host's workdir in place after the run
  // Real time across hosts: a host clock further off than this (s) is refused; unset: one
  // control period.
  std::optional<double> max_clock_offset_s;
};

// armada run's own options (all but the network ones) on its subcommand.
void add_run_options(CLI::App& run, RunOptions& options);

// What a run cannot do, refused before anything starts (BadInput, one line): DDS Security with
// process faults or with the observers (neither the launcher nor they have credentials), an
// agent killed for good in lockstep (every step would wait for it), and an option of the other
// mode (options::wrong_mode_option: --command-deadline, --late-policy, --neighbour-wait in
// lockstep). A bad --cpu-affinity is refused by its option's check, an option only a child
// takes while parsing.
void check_run(const RunOptions& options, const core::SystemSpec& spec);

// Where a run's pieces are: what every child shares.
struct RunLayout {
  std::string bin_dir;        // the children's executables
  std::string scenario_path;  // the file every child reads (the scenario with the network options)
  std::string out_dir;
  std::string logs_dir;
  std::string links_dir;      // the agents' link reports
  int domain = 0;
  std::string security_dir;   // absolute; empty: no DDS Security
  std::string profile;        // under security: the loopback profile written out as a file
};

struct ChildPlan {
  std::string name;  // "plant", "coordinator", "agent 3", "recorder", "view"
  ChildSpec spec;
  std::string host;  // armada run --hosts: the host it runs on, through ssh and armada tether; empty: here
  // How it is started again, when that differs from the first start: the plant resumes from its
  // checkpoint (--resume OUT). Without one, a plant is not started again.
  std::optional<ChildSpec> restart_spec = std::nullopt;
};

// Every child in start order: the observers first, so they hear the others from the start (the
// plant waits for the recorder), then the coordinator, the plant and one agent per arm. Under
// security every child's credentials are checked (BadInput) before any is started.
[[nodiscard]] std::vector<ChildPlan> plan_children(const RunOptions& options, const core::SystemSpec& spec,
                                                   const RunLayout& layout);

// A child's environment under --security: CYCLONEDDS_URI = the run's loopback profile + the
// child's own Security section, DIR/<identity>.xml (BadInput if missing). Empty without.
[[nodiscard]] std::vector<std::string> security_env(const std::string& dir, const std::string& profile,
                                                    const std::string& identity);

}  // namespace armada::runtime
