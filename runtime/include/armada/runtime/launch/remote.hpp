// Processes on other hosts, over OpenSSH (armada run --hosts, docs/multi-host.md).
//
// The remote side is `armada tether`: ssh starts it on the host, and it starts the real process
// (armada-plant, armada-agent, …) in a process group of its own. Its standard input is the ssh
// channel: a letter there is a signal for the process ('T' SIGTERM, 'I' SIGINT, 'K' SIGKILL,
// 'S' SIGSTOP, 'C' SIGCONT), and the channel's end — the launcher gone, its ssh client killed,
// the connection lost — is SIGTERM, then SIGKILL after a grace. So no process outlives its
// connection, which sshd alone would not ensure (without a terminal it signals nobody). It
// exits as its process did, 128 + N for a death by signal N.
//
// The local side builds the ssh command lines and runs short commands on every host at once,
// each bounded in time: the checks before a run, copying files there and back (tar over the same
// ssh, so neither scp nor an sftp server is needed), removing the run's directory.
#pragma once

#include <chrono>
#include <csignal>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "armada/io/hosts.hpp"
#include "armada/runtime/launch/child_process.hpp"

namespace armada::runtime {

// How long a process on a host gets between SIGTERM and SIGKILL when its connection ends (tether's
// --grace default, and what armada run --hosts gives it): the launcher's own grace is longer
// (kStopGrace), so an orderly stop is never cut short there.
inline constexpr double kTetherGraceS = 3.0;

// armada tether [--grace S] [--cd DIR] [--env NAME=VALUE]... -- PROGRAM [ARG...]
int tether_main(int argc, char** argv);
// armada clock-echo: answers each line on stdin with this host's CLOCK_REALTIME in ns.
int clock_echo_main();
// The letter tether takes for a signal; '\0' for none.
[[nodiscard]] char tether_letter(int sig);

// 'it'\''s': one word for a POSIX shell, whatever it holds.
[[nodiscard]] std::string shell_quote(std::string_view word);
[[nodiscard]] std::string shell_command(const std::vector<std::string>& argv);

// The ssh client's path (PATH searched once); throws BadInput when there is none.
[[nodiscard]] const std::string& ssh_binary();
// One ssh connection per host for the whole run (OpenSSH's multiplexing): the checks open it
// (ControlMaster, kept 15 s after its last session), every later ssh to that host is a session on
// it, so a run does not pay a key exchange per process (≈ 0.5 s of CPU here). A session whose
// master is gone connects on its own. Empty control_dir: no multiplexing.
struct Multiplex {
  std::string control_dir;  // the masters' sockets, <dir>/<hash of host, port, user>
  bool open_master = false;
};
// ssh's arguments (without argv[0]) to run `command` on the host: the host's ssh_option first
// (for ssh the first value of an option wins, so the user's stay in force), then batch mode
// (never a password prompt), no terminal, keepalives that end a dead connection within about
// 6 s, and the destination.
[[nodiscard]] std::vector<std::string> ssh_arguments(const io::HostEntry& host, const std::string& command,
                                                     const Multiplex& multiplex = {});
// The ssh command that reaches the host, shell-quoted, without the destination: the host's
// ssh_option, the multiplexing, then the same batch mode and keepalives (GNU parallel's
// sshlogin lines).
[[nodiscard]] std::string ssh_login_command(const io::HostEntry& host, const Multiplex& multiplex = {});
// Ends the host's master connection, if one is open (ssh -O exit).
void close_master(const io::HostEntry& host, const std::string& control_dir);

// A short command on one host.
struct RemoteCommand {
  const io::HostEntry* host = nullptr;
  std::string command;      // for the remote shell (shell_command)
  std::string stdin_path;   // empty: none (/dev/null)
  std::string stdout_path;  // empty: with stderr into the output
  bool open_master = false;  // the first command to the host opens its shared connection
};
struct RemoteResult {
  int exit_code = -1;  // ssh's: the command's, or 255 for ssh's own failure; -1 timed out
  std::string output;  // what it printed (stdout unless stdout_path, and stderr)
};
// Runs every command at once and waits for all, each at most `timeout` (then killed). Scratch
// files go in `scratch_dir`. A signal of `interrupt` (blocked by the caller) while waiting kills
// them all and is returned in *interrupted (0: none).
[[nodiscard]] std::vector<RemoteResult> run_on_hosts(const std::vector<RemoteCommand>& commands,
                                                     std::chrono::seconds timeout, const std::string& scratch_dir,
                                                     const sigset_t& interrupt, int* interrupted,
                                                     const std::string& control_dir = {});

// What to tell the user when ssh could not run a command: the reason ssh gave, and what to do.
[[nodiscard]] std::string ssh_failure(const io::HostEntry& host, const RemoteResult& result);

// The host's clock against this one's, from `samples` round trips to `armada clock-echo` there;
// the sample of the shortest round trip counts. Nothing when the host did not answer in time.
struct ClockOffset {
  double offset_s = 0;      // remote − local
  double round_trip_s = 0;  // of the sample used: the offset is good to ± half of it
};
[[nodiscard]] std::optional<ClockOffset> measure_clock(const io::HostEntry& host, const std::string& armada_binary,
                                                       int samples, std::chrono::seconds timeout,
                                                       const std::string& control_dir = {});

// The Cyclone DDS profile of one host of the run: its own address as the only interface, no
// multicast, unicast discovery to every host's address, participant indices 0 … max_index − 1.
[[nodiscard]] std::string hosts_profile(const io::HostsFile& hosts, const io::HostEntry& self, int max_index);

// IPv4 addresses of this machine's interfaces.
[[nodiscard]] std::vector<std::string> local_addresses();

}  // namespace armada::runtime
