// A hosts file (idl/hosts.proto): which host runs which of a run's processes, and how armada
// reaches it over ssh. Loaded and checked like a scenario, before anything starts: every
// problem is one line naming the file, the host and the field (HostsError, exit 2).
#pragma once

#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "armada/core/system.hpp"
#include "armada/io/exit_codes.hpp"

namespace armada::io {

class HostsError : public BadInput {
 public:
  using BadInput::BadInput;
};

struct HostEntry {
  std::string name;
  std::string ssh;                       // destination as ssh takes it
  std::string address;                   // IPv4, the address DDS uses there
  std::vector<std::string> ssh_options;  // given to every ssh to it, as written
  std::string workdir_parent;            // the run's directory is made inside it (default /tmp)
  std::string bin_dir;                   // empty: the launcher's own directory
  bool plant = false;
  bool coordinator = false;
  bool recorder = false;
  std::vector<unsigned> agents;
  unsigned sweep_jobs = 0;  // armada sweep --hosts: points at once there; 0: its core count
};

struct HostsFile {
  std::string path;
  std::vector<HostEntry> hosts;
  std::set<std::string> respawn_roles;  // "plant", "coordinator", "recorder", "agent"
};

// What the file is read for: a run's processes (every role placed once), or a sweep's points
// over the hosts (the roles are not asked for; `jobs` says how many points at once).
enum class HostsUse { kRun, kSweep };
// Parses and checks the file on its own (names, addresses, paths, roles not doubled); throws
// HostsError.
[[nodiscard]] HostsFile load_hosts(const std::string& path, HostsUse use = HostsUse::kRun);
[[nodiscard]] HostsFile parse_hosts(std::string_view text, const std::string& origin, HostsUse use = HostsUse::kRun);

// Against the scenario: every arm on exactly one host, no unknown arm, one plant, one
// coordinator, at most one recorder. Throws HostsError.
void check_placement(const HostsFile& hosts, const core::SystemSpec& spec);

// The processes a host runs in a run, by the launcher's names ("recorder", "coordinator",
// "plant", "agent 3"); the recorder only when the run records, beside the plant unless a host
// asks for it.
[[nodiscard]] std::vector<std::string> processes_on(const HostsFile& hosts, const HostEntry& host, bool record);
// The host that runs a process of that name; throws std::out_of_range for none.
[[nodiscard]] const HostEntry& host_of(const HostsFile& hosts, const std::string& process, bool record);
// The host of that name; HostsError naming the file's hosts when there is none.
[[nodiscard]] const HostEntry& host_named(const HostsFile& hosts, const std::string& name);

}  // namespace armada::io
