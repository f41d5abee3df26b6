// armada run --hosts FILE: the decisions of a run over several hosts, apart from its wiring
// (tools/run_hosts.cpp). Which host runs what, in which directory, from which binaries; the
// checks each host must pass before anything starts and how their answers read; what is copied
// there (scenario, DDS profile, only that host's DDS Security credentials) and back; and the
// ssh command line of every process. Tested without ssh where it decides (test_hosts.cpp).
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "armada/io/hosts.hpp"
#include "armada/runtime/launch/plan.hpp"
#include "armada/runtime/launch/remote.hpp"

namespace armada::runtime {

struct RemoteHost {
  const io::HostEntry* entry = nullptr;
  std::string workdir;                 // this run's directory there: <parent>/armada-<run id>-<name>
  std::string bin_dir;                 // where its armada binaries are (or go, with --copy-binaries)
  std::vector<std::string> processes;  // "recorder", "coordinator", "plant", "agent 3", in start order
  [[nodiscard]] std::string run_dir() const { return workdir + "/run"; }  // what the processes write
};

struct RemoteRun {
  std::string run_id;
  std::vector<RemoteHost> hosts;
  // The host whose address this machine has: the launcher (its progress line, the plant's clock
  // for scheduled faults) and the view join DDS as one of its processes. Empty: none.
  std::string local_host;
  int max_participant_index = 0;  // the most DDS processes on one host, + 2 (docs/multi-host.md)
};

// A run id for directory names: UTC time and this process's pid, e.g. 20261219T004512Z-4242.
[[nodiscard]] std::string make_run_id();

// Where everything goes. copy_binaries: each host's binaries are copied into its workdir.
[[nodiscard]] RemoteRun plan_remote_run(const io::HostsFile& hosts, const RunOptions& options, const std::string& run_id,
                                        const std::vector<std::string>& local_addresses,
                                        const std::string& local_bin_dir, bool copy_binaries);

// The programs a host needs for its processes: armada itself (tether) and one per role.
[[nodiscard]] std::vector<std::string> programs_for(const std::vector<std::string>& processes);

// The check a host runs before anything starts, as one remote shell command: that each binary
// is there and starts, with its build id (when `with_binaries`; not before --copy-binaries), and
// the host's IPv4 addresses.
[[nodiscard]] std::string preflight_command(const RemoteHost& host, bool with_binaries);
// What its answer means: nothing if the host may take part, else one line naming the host and
// what to do. `local_build_ids` maps each program to this build's id (--build-id).
[[nodiscard]] std::optional<std::string> preflight_problem(const RemoteHost& host, const RemoteResult& result,
                                                           const std::map<std::string, std::string>& local_build_ids);

// What to copy to a host, laid out as its workdir will be: scenario.txtpb, cyclonedds.xml,
// security/ (only the identities of its own processes, private keys 0600) and bin/ (with
// --copy-binaries). Written under `stage_dir`.
struct StageInput {
  std::string scenario_text;
  std::string profile;       // hosts_profile for this host
  std::string security_dir;  // deploy/security-init.sh's output; empty: no DDS Security
  std::string local_bin_dir;
  bool copy_binaries = false;
};
void stage_host_files(const RemoteHost& host, const StageInput& input, const std::string& stage_dir);
// The DDS Security identity of a process: "plant", "coordinator", "agent-3".
[[nodiscard]] std::string identity_of(const std::string& process);
// The fragment security-init.sh wrote for one identity, its file: URIs moved to `remote_dir`.
[[nodiscard]] std::string relocate_security_fragment(const std::string& fragment, const std::string& remote_dir);

// The remote shell command that unpacks the staged tar (stdin) into the workdir and checks that
// the binaries start there; its output reads as preflight's.
[[nodiscard]] std::string setup_command(const RemoteHost& host);

// Every process of the run as a child of the launcher: remote ones as ssh → armada tether → the
// process, logging to OUT/logs/<host>/<log>.log here; the view (when asked) here, on the local
// host's profile.
[[nodiscard]] std::vector<ChildPlan> plan_remote_children(const RunOptions& options, const core::SystemSpec& spec,
                                                          const RemoteRun& run, int domain,
                                                          const std::string& local_logs_dir,
                                                          const std::string& local_profile, bool secured,
                                                          const std::string& control_dir);

}  // namespace armada::runtime
