// The pieces of armada run that a run on one host (tools/run.cpp) and a run across hosts
// (tools/run_hosts.cpp) share: the checks before anything starts, --out, the signals, the
// supervision with its progress line and scheduled faults, and the summary at the end.
#pragma once

#include <csignal>
#include <string>
#include <vector>

#include "armada/io/scenario.hpp"
#include "armada/runtime/shared/domain_lease.hpp"
#include "armada/runtime/launch/link_reports.hpp"
#include "armada/runtime/launch/plan.hpp"
#include "armada/runtime/launch/process_faults.hpp"
#include "armada/runtime/launch/supervise.hpp"
#include "record.pb.h"
#include "tools/commands.hpp"

namespace armada::tools {

struct PreparedRun {
  io::LoadedScenario scenario;  // with the command line's network options
  io::LoadedScenario as_run;    // … and its --duration: what the checks judged
  std::string scenario_path;    // the file the processes read here
  std::string overridden_text;  // the scenario with the network options, when there are any
};

// Loads and checks everything a run is given (BadInput), writes nothing.
[[nodiscard]] PreparedRun prepare_run(const RunOptions& options);
[[nodiscard]] runtime::DomainLease lease_domain(const RunOptions& options);
void warn_of_domain_ports(int domain);
// OUT, OUT/logs and OUT/links made, the scenario kept, an earlier run's results removed.
void prepare_out_dir(const RunOptions& options, const PreparedRun& prepared);
// Blocks SIGINT, SIGTERM, SIGCHLD and SIGHUP (the supervisor waits for them); returns the set.
[[nodiscard]] sigset_t block_run_signals();
// Returns the DDS configuration overlay the launcher's own participants take (empty: none).
[[nodiscard]] std::string apply_launcher_scheduling(const RunOptions& options);
// A log whose new lines go to the terminal, "[prefix] line".
struct FollowedLog {
  std::string prefix;  // "plant", "h1 agent 2"
  std::string path;
};
[[nodiscard]] std::vector<FollowedLog> logs_of(const std::vector<runtime::ChildPlan>& plans);

// Supervises until the plant's end, a failure or a signal. follow_dds: this process may join the
// run's DDS domain (the progress line); the scenario's process faults need it too. `follow`:
// logs whose lines are copied to the terminal as they come. `dds_overlay`: what
// apply_launcher_scheduling returned, for the participants of the progress line and plant clock.
[[nodiscard]] runtime::SupervisionEnd supervise_run(const RunOptions& options, const io::LoadedScenario& scenario,
                                                    int domain, runtime::Supervisor& supervisor, bool follow_dds,
                                                    const std::string& dds_overlay,
                                                    record::RunSummary& events, const std::string& logs_dir,
                                                    std::vector<FollowedLog> follow = {});
// The plant finished: its summary with the agents' link records, the process events, the hosts
// and the observers lost, written and printed. Returns the plant's code, or kExitRuntime without
// a summary or without the complete record --record asked for.
int finish_run(const RunOptions& options, const io::LoadedScenario& scenario, const record::RunSummary& events,
               const std::vector<record::HostClock>& hosts, const runtime::SupervisionEnd& end);
[[nodiscard]] std::string absolute(const std::string& path);

int run_across_hosts(RunOptions options);

struct HostsCheckOptions {
  std::string hosts_path;
  std::string scenario_path;
  bool no_ssh = false;
  bool copy_binaries = false;
  std::string ssh_command_host;  // --ssh-command HOST: print how armada reaches it, contact nothing
};
// armada hosts FILE SCENARIO: the placement, and (unless no_ssh) every host's readiness.
int check_hosts_file(const HostsCheckOptions& options);

}  // namespace armada::tools
