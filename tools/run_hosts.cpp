// armada run SCENARIO --hosts FILE: the same run as on one host, its processes spread over the
// hosts of FILE and started there over ssh (docs/multi-host.md). In order:
//   1. the scenario, the options and the hosts file are checked against each other (exit 2);
//   2. every host at once, bounded in time: ssh in batch mode reaches it, this build's binaries
//      are there, start and are this build (--build-id), the host has its address. Any failure: one line per host
//      naming it and what to do, exit 2, nothing started anywhere;
//   3. each host gets its files in a run directory of its own: the scenario, its DDS profile (its
//      address, every host as a unicast peer), its own processes' DDS Security credentials, the
//      binaries with --copy-binaries;
//   4. each host's clock is compared with this one's (the summary keeps the offsets);
//   5. every process starts as ssh → armada tether → the process (runtime/launch/remote.hpp), logging
//      to OUT/logs/<host>/; the supervision, the progress line and the scheduled faults are
//      those of a run on one host;
//   6. whatever the end, what the hosts wrote comes back into OUT, which then looks as a run on
//      one host leaves it, and the run directories are removed (unless --keep-remote).
// Stopping: SIGINT or SIGTERM, a failed process or a lost connection stop every process on every
// host; armada tether ends a process whose connection ended, however that happened.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <future>
#include <map>
#include <sstream>

#include <fmt/format.h>
#include <unistd.h>

#include "armada/core/format.hpp"
#include "armada/io/files.hpp"
#include "armada/io/hosts.hpp"
#include "armada/runtime/launch/hosts_launch.hpp"
#include "armada/runtime/launch/remote.hpp"
#include "tools/run_parts.hpp"

namespace armada::tools {

namespace {

namespace fs = std::filesystem;

constexpr std::chrono::seconds kCheckTimeout{20};
constexpr std::chrono::seconds kSetupTimeout{120};  // binaries of a few tens of MB over a slow link
constexpr std::chrono::seconds kFetchTimeout{300};  // a long run's trajectory
constexpr std::chrono::seconds kCleanupTimeout{20};
constexpr int kClockSamples = 8;

// This build's id of each program, as each says it (--build-id), as on the hosts.
std::map<std::string, std::string> local_build_ids(const std::string& bin_dir, const std::vector<std::string>& programs,
                                                   const std::string& scratch) {
  std::map<std::string, std::string> out;
  for (const std::string& program : programs) {
    const std::string log = scratch + "/build-id-" + program;
    runtime::ChildSpec spec{.binary = bin_dir + "/" + program, .args = {"--build-id"}, .env = {}, .log_path = log,
                            .append_log = false, .stdin_path = {}, .control_socket = false, .stdout_path = {},
                            .own_process_group = false};
    if (runtime::run_child_to_end(spec) != 0) {
      throw std::runtime_error(bin_dir + "/" + program + " --build-id failed: " + io::read_text_file(log).value_or(""));
    }
    std::stringstream text(io::read_text_file(log).value_or(""));
    text >> out[program];
    std::remove(log.c_str());
  }
  return out;
}

class HostsRun {
 public:
  HostsRun(const RunOptions& o, const PreparedRun& prepared, const io::HostsFile& hosts, sigset_t signals)
      : o_(o),
        prepared_(prepared),
        hosts_(hosts),
        signals_(signals),
        scratch_(o.out_dir + "/.hosts"),
        run_(runtime::plan_remote_run(hosts, o, runtime::make_run_id(), runtime::local_addresses(),
                                      runtime::executable_dir(), o.copy_binaries)) {
    fs::remove_all(scratch_);
    fs::create_directories(scratch_);
    // Short and private: a unix socket path has at most 107 bytes, and the sockets log in as the user.
    control_dir_ = "/tmp/armada-ssh-" + run_.run_id;
    fs::create_directories(control_dir_);
    fs::permissions(control_dir_, fs::perms::owner_all);
  }
  ~HostsRun() {
    if (set_up_) remove_workdirs();
    for (const runtime::RemoteHost& h : run_.hosts) runtime::close_master(*h.entry, control_dir_);
    std::error_code ignored;
    fs::remove_all(scratch_, ignored);  // staged credentials included
    fs::remove_all(control_dir_, ignored);
  }
  HostsRun(const HostsRun&) = delete;
  HostsRun& operator=(const HostsRun&) = delete;

  const runtime::RemoteRun& plan() const { return run_; }
  const std::string& control_dir() const { return control_dir_; }

  // What a run across hosts cannot do, before anything is asked of the hosts.
  void refuse_what_needs_the_local_host() const {
    if (!run_.local_host.empty()) return;
    std::string addresses;
    for (const std::string& a : runtime::local_addresses()) addresses += (addresses.empty() ? "" : ", ") + a;
    if (!prepared_.scenario.spec.faults.processes.empty()) {
      throw BadInput(hosts_.path + ": the scenario's process faults need armada run on one of the hosts (it follows "
                     "the plant's time over DDS), and none has this machine's addresses (" + addresses + ")");
    }
    if (o_.view) {
      throw BadInput(hosts_.path + ": --view needs armada run on one of the hosts (the view joins the run's DDS "
                     "domain), and none has this machine's addresses (" + addresses + ")");
    }
  }

  // Step 2; false when a host may not take part (each said in one line).
  bool check_hosts() {
    std::vector<runtime::RemoteCommand> commands;
    std::vector<std::string> programs;
    for (const runtime::RemoteHost& h : run_.hosts) {
      commands.push_back({.host = h.entry,
                          .command = runtime::preflight_command(h, !o_.copy_binaries),
                          .stdin_path = {},
                          .stdout_path = {},
                          .open_master = true});
      for (const std::string& p : runtime::programs_for(h.processes)) {
        if (std::find(programs.begin(), programs.end(), p) == programs.end()) programs.push_back(p);
      }
    }
    build_ids_ = local_build_ids(runtime::executable_dir(), programs, scratch_);
    const std::vector<runtime::RemoteResult> results = run_everywhere(commands, kCheckTimeout);
    bool ok = true;
    for (std::size_t i = 0; i < results.size(); ++i) {
      if (const auto problem = runtime::preflight_problem(run_.hosts[i], results[i], build_ids_)) {
        std::fprintf(stderr, "armada run: error: %s\n", problem->c_str());
        ok = false;
      }
    }
    return ok;
  }

  // Step 3; throws when a host could not be set up (the others are cleaned up by the destructor).
  void set_up_hosts() {
    std::vector<runtime::RemoteCommand> commands;
    const std::string text = o_.network.any() ? prepared_.overridden_text : io::scenario_text(prepared_.scenario);
    for (const runtime::RemoteHost& h : run_.hosts) {
      const std::string stage = scratch_ + "/" + h.entry->name;
      runtime::stage_host_files(h, {.scenario_text = text,
                                    .profile = runtime::hosts_profile(hosts_, *h.entry, run_.max_participant_index),
                                    .security_dir = o_.security_dir.empty() ? "" : absolute(o_.security_dir),
                                    .local_bin_dir = runtime::executable_dir(),
                                    .copy_binaries = o_.copy_binaries},
                                stage);
      const std::string tar = scratch_ + "/" + h.entry->name + ".tar";
      runtime::ChildSpec pack{.binary = "/usr/bin/tar", .args = {"-C", stage, "-cf", tar, "."}, .env = {},
                              .log_path = scratch_ + "/tar.log", .append_log = false, .stdin_path = {},
                              .control_socket = false, .stdout_path = {}, .own_process_group = false};
      if (runtime::run_child_to_end(pack) != 0) throw std::runtime_error("cannot pack the files for host " + h.entry->name);
      fs::remove_all(stage);
      commands.push_back(
          {.host = h.entry, .command = runtime::setup_command(h), .stdin_path = tar, .stdout_path = {}, .open_master = false});
    }
    set_up_ = true;  // from here on the workdirs may exist: remove them whatever happens
    const std::vector<runtime::RemoteResult> results = run_everywhere(commands, kSetupTimeout);
    for (const runtime::RemoteHost& h : run_.hosts) fs::remove(scratch_ + "/" + h.entry->name + ".tar");
    std::string problems;
    for (std::size_t i = 0; i < results.size(); ++i) {
      const runtime::RemoteHost& h = run_.hosts[i];
      std::optional<std::string> problem;
      if (results[i].output.find("armada-check: hello") == std::string::npos) {
        problem = "cannot set up " + h.workdir + ": " + runtime::ssh_failure(*h.entry, results[i]);
      } else {
        problem = runtime::preflight_problem(h, {.exit_code = 0, .output = results[i].output + "\narmada-check: addr " +
                                                                               h.entry->address + "/32\n"},
                                             build_ids_);
      }
      if (problem) problems += (problems.empty() ? "" : "\narmada run: error: ") + *problem;
    }
    if (!problems.empty()) throw BadInput(problems);
  }

  // Step 4: each host's clock; in real time one too far off is refused.
  std::vector<record::HostClock> measure_clocks() {
    std::vector<record::HostClock> clocks;
    const double period = prepared_.as_run.spec.control_period_s;
    const double refuse_above = o_.max_clock_offset_s.value_or(period);
    const std::vector<std::optional<runtime::ClockOffset>> offsets = clock_offsets();
    for (std::size_t i = 0; i < run_.hosts.size(); ++i) {
      const runtime::RemoteHost& h = run_.hosts[i];
      record::HostClock c;
      c.set_host(h.entry->name);
      c.set_address(h.entry->address);
      for (const std::string& p : h.processes) c.add_processes(p);
      const std::optional<runtime::ClockOffset>& offset = offsets[i];
      if (!offset) throw std::runtime_error("host " + h.entry->name + ": armada clock-echo did not answer over ssh");
      c.set_clock_offset_s(offset->offset_s);
      c.set_round_trip_s(offset->round_trip_s);
      // Only what the measurement can tell apart from zero counts.
      const double beyond = std::fabs(offset->offset_s) - 0.5 * offset->round_trip_s;
      if (o_.realtime() && beyond > refuse_above) {
        throw BadInput("host " + h.entry->name + ": its clock is " + core::format_number(offset->offset_s * 1e3) +
                       " ms off this one's (± " + core::format_number(0.5e3 * offset->round_trip_s) +
                       " ms), beyond --max-clock-offset " + core::format_number(refuse_above) +
                       " s: in real time emulated delays are stamped by the sender's clock; synchronise the clocks "
                       "(chrony, NTP) or raise --max-clock-offset");
      }
      if (o_.realtime() && beyond > 0.1 * refuse_above && !o_.quiet) {
        std::fprintf(stderr, "armada run: warning: host %s: its clock is %.3g ms off this one's, more than a tenth of "
                     "--max-clock-offset (%.3g s): emulated delays from it are that much off\n",
                     h.entry->name.c_str(), offset->offset_s * 1e3, refuse_above);
      }
      clocks.push_back(std::move(c));
    }
    return clocks;
  }

  std::string local_profile_path() const {
    return run_.local_host.empty() ? "" : absolute(scratch_) + "/local-cyclonedds.xml";
  }
  // The launcher's own participants (progress line, the plant's clock) and the view, as processes
  // of the local host.
  void join_local_host() const {
    if (run_.local_host.empty()) return;
    for (const runtime::RemoteHost& h : run_.hosts) {
      if (h.entry->name != run_.local_host) continue;
      io::write_text_file(local_profile_path(), runtime::hosts_profile(hosts_, *h.entry, run_.max_participant_index));
      ::setenv("CYCLONEDDS_URI", ("file://" + local_profile_path()).c_str(), 1);
    }
  }

  // Step 6: what each host wrote, into OUT.
  void fetch_results() {
    std::vector<runtime::RemoteCommand> commands;
    for (const runtime::RemoteHost& h : run_.hosts) {
      commands.push_back({.host = h.entry,
                          .command = runtime::shell_command({"tar", "-C", h.run_dir(), "-cf", "-", "."}),
                          .stdin_path = {},
                          .stdout_path = scratch_ + "/" + h.entry->name + "-results.tar",
                          .open_master = false});
    }
    const std::vector<runtime::RemoteResult> results = run_everywhere(commands, kFetchTimeout);
    for (std::size_t i = 0; i < results.size(); ++i) {
      const runtime::RemoteHost& h = run_.hosts[i];
      if (results[i].exit_code != 0) {
        std::fprintf(stderr, "armada run: warning: could not copy back what host %s wrote in %s: %s\n",
                     h.entry->name.c_str(), h.run_dir().c_str(), runtime::ssh_failure(*h.entry, results[i]).c_str());
        continue;
      }
      runtime::ChildSpec unpack{.binary = "/usr/bin/tar", .args = {"-C", o_.out_dir, "-xf", commands[i].stdout_path},
                                .env = {}, .log_path = scratch_ + "/untar.log", .append_log = false,
                                .stdin_path = {}, .control_socket = false, .stdout_path = {}, .own_process_group = false};
      if (runtime::run_child_to_end(unpack) != 0) {
        std::fprintf(stderr, "armada run: warning: could not unpack what host %s wrote: %s\n", h.entry->name.c_str(),
                     io::read_text_file(scratch_ + "/untar.log").value_or("").c_str());
      }
      fs::remove(commands[i].stdout_path);
    }
  }

  void remove_workdirs() {
    set_up_ = false;
    if (o_.keep_remote) {
      for (const runtime::RemoteHost& h : run_.hosts) {
        std::fprintf(stderr, "armada run: kept %s:%s (--keep-remote)\n", h.entry->name.c_str(), h.workdir.c_str());
      }
      return;
    }
    std::vector<runtime::RemoteCommand> commands;
    for (const runtime::RemoteHost& h : run_.hosts) {
      commands.push_back({.host = h.entry, .command = runtime::shell_command({"rm", "-rf", "--", h.workdir}),
                          .stdin_path = {}, .stdout_path = {}, .open_master = false});
    }
    const std::vector<runtime::RemoteResult> results = run_everywhere(commands, kCleanupTimeout, /*interruptible=*/false);
    for (std::size_t i = 0; i < results.size(); ++i) {
      if (results[i].exit_code != 0) {
        std::fprintf(stderr, "armada run: warning: could not remove %s on host %s: %s\n", run_.hosts[i].workdir.c_str(),
                     run_.hosts[i].entry->name.c_str(), runtime::ssh_failure(*run_.hosts[i].entry, results[i]).c_str());
      }
    }
  }

  // Every host's at once (each a few round trips over its own ssh session).
  std::vector<std::optional<runtime::ClockOffset>> clock_offsets() const {
    std::vector<std::future<std::optional<runtime::ClockOffset>>> pending;
    for (const runtime::RemoteHost& h : run_.hosts) {
      pending.push_back(std::async(std::launch::async, [&h, this] {
        return runtime::measure_clock(*h.entry, h.bin_dir + "/armada", kClockSamples, kCheckTimeout, control_dir_);
      }));
    }
    std::vector<std::optional<runtime::ClockOffset>> out;
    for (auto& p : pending) out.push_back(p.get());
    return out;
  }

 private:
  std::vector<runtime::RemoteResult> run_everywhere(const std::vector<runtime::RemoteCommand>& commands,
                                                    std::chrono::seconds timeout, bool interruptible = true) {
    sigset_t none;
    sigemptyset(&none);
    int sig = 0;
    std::vector<runtime::RemoteResult> results =
        runtime::run_on_hosts(commands, timeout, scratch_, interruptible ? signals_ : none, &sig, control_dir_);
    if (sig != 0) {
      throw Interrupted{sig};
    }
    return results;
  }

 public:
  struct Interrupted {
    int sig;
  };

 private:
  const RunOptions& o_;
  const PreparedRun& prepared_;
  const io::HostsFile& hosts_;
  sigset_t signals_;
  std::string scratch_;
  runtime::RemoteRun run_;
  std::string control_dir_;
  bool set_up_ = false;
  std::map<std::string, std::string> build_ids_;  // this build's, by program
};

}  // namespace

int run_across_hosts(RunOptions o) {
  const PreparedRun prepared = prepare_run(o);
  const io::HostsFile hosts = io::load_hosts(o.hosts_path);
  o.respawn_roles = hosts.respawn_roles;  // the file's per-role supervision
  io::check_placement(hosts, prepared.as_run.spec);
  (void)runtime::ssh_binary();  // no ssh client: refused before anything else
  const runtime::DomainLease lease = lease_domain(o);
  warn_of_domain_ports(lease.domain_id());
  prepare_out_dir(o, prepared);
  for (const io::HostEntry& h : hosts.hosts) io::ensure_directory(o.out_dir + "/logs/" + h.name);
  const sigset_t blocked = block_run_signals();
  HostsRun run(o, prepared, hosts, blocked);
  try {
    run.refuse_what_needs_the_local_host();
    if (!o.quiet) {
      std::fprintf(stderr, "armada run: checking %zu hosts over ssh\n", hosts.hosts.size());
    }
    if (!run.check_hosts()) return kExitBadInput;
    run.set_up_hosts();
    const std::vector<record::HostClock> clocks = run.measure_clocks();
    run.join_local_host();
    const std::string dds_overlay = apply_launcher_scheduling(o);
    std::vector<runtime::ChildPlan> plans = runtime::plan_remote_children(
        o, prepared.scenario.spec, run.plan(), lease.domain_id(), o.out_dir + "/logs", run.local_profile_path(),
        !o.security_dir.empty(), run.control_dir());
    record::RunSummary events;
    runtime::SupervisionEnd end;
    {
      runtime::Supervisor supervisor(blocked);
      for (const runtime::ChildPlan& plan : plans) supervisor.spawn(plan);
      if (!o.quiet) {
        std::string where;
        for (const runtime::RemoteHost& h : run.plan().hosts) {
          std::string names;
          for (const std::string& p : h.processes) names += (names.empty() ? "" : ", ") + p;
          where += "\n  " + h.entry->name + " (" + h.entry->address + "): " + names;
        }
        std::printf("armada run: %s, %s mode, DDS domain %d across %zu hosts, %zu agents; logs in %s/logs/<host>%s\n",
                    prepared.scenario.proto.name().c_str(), o.mode().c_str(), lease.domain_id(), hosts.hosts.size(),
                    prepared.scenario.spec.arms.size(), o.out_dir.c_str(), where.c_str());
        if (o.view) std::printf("armada run: live view at http://127.0.0.1:%d/\n", o.view_port);
        std::fflush(stdout);
      }
      end = supervise_run(o, prepared.scenario, lease.domain_id(), supervisor, !run.plan().local_host.empty(), dds_overlay,
                          events,
                          o.out_dir + "/logs", o.quiet ? std::vector<FollowedLog>{} : logs_of(plans));
    }  // every process has ended here, on every host
    run.fetch_results();
    run.remove_workdirs();
    if (!end.plant_finished) return end.code;
    return finish_run(o, prepared.scenario, events, clocks, end);
  } catch (const HostsRun::Interrupted& i) {
    std::fprintf(stderr, "armada run: %s: stopped before the run began\n", strsignal(i.sig));
    return 128 + i.sig;
  }
}

int check_hosts_file(const HostsCheckOptions& c) {
  RunOptions o;
  o.scenario_path = c.scenario_path;
  o.hosts_path = c.hosts_path;
  o.copy_binaries = c.copy_binaries;
  o.quiet = true;
  const PreparedRun prepared = prepare_run(o);
  const io::HostsFile hosts = io::load_hosts(c.hosts_path);
  io::check_placement(hosts, prepared.as_run.spec);
  if (!c.ssh_command_host.empty()) {
    // For scripts that act on a host as a run does (deploy/soak.sh signals remote processes):
    // the ssh command line, to which a remote command is appended.
    const io::HostEntry& host = io::host_named(hosts, c.ssh_command_host);
    std::vector<std::string> args = runtime::ssh_arguments(host, "");
    args.pop_back();  // the empty command
    std::string line = runtime::shell_quote(runtime::ssh_binary());
    for (const std::string& a : args) line += " " + runtime::shell_quote(a);
    std::printf("%s\n", line.c_str());
    return kExitOk;
  }
  if (c.no_ssh) {
    std::printf("%s: %zu hosts place every process of %s (not contacted: --no-ssh)\n", c.hosts_path.c_str(),
                hosts.hosts.size(), prepared.scenario.proto.name().c_str());
    return kExitOk;
  }
  (void)runtime::ssh_binary();
  char scratch_template[] = "/tmp/armada-hosts-check-XXXXXX";
  if (::mkdtemp(scratch_template) == nullptr) throw std::runtime_error("cannot make a directory in /tmp");
  o.out_dir = scratch_template;
  int code = kExitOk;
  {
    const sigset_t blocked = block_run_signals();
    HostsRun run(o, prepared, hosts, blocked);
    try {
      if (!run.check_hosts()) code = kExitBadInput;
      std::vector<std::optional<runtime::ClockOffset>> offsets(run.plan().hosts.size());
      if (code == kExitOk && !c.copy_binaries) offsets = run.clock_offsets();
      for (std::size_t i = 0; i < run.plan().hosts.size(); ++i) {
        const runtime::RemoteHost& h = run.plan().hosts[i];
        std::string names;
        for (const std::string& p : h.processes) names += (names.empty() ? "" : ", ") + p;
        std::string clock;
        if (const auto& offset = offsets[i]) {
          clock = fmt::format("; clock {:+.3f} ms (± {:.3f} ms)", offset->offset_s * 1e3, 0.5e3 * offset->round_trip_s);
        }
        std::printf("  %s (ssh %s, DDS on %s): %s%s%s\n", h.entry->name.c_str(), h.entry->ssh.c_str(),
                    h.entry->address.c_str(), names.c_str(), code == kExitOk ? ", ready" : "", clock.c_str());
      }
    } catch (const HostsRun::Interrupted& i) {
      code = 128 + i.sig;
    }
  }
  std::error_code ignored;
  fs::remove_all(scratch_template, ignored);
  if (code == kExitOk) {
    std::printf("%s: every host is reachable and ready for %s%s\n", c.hosts_path.c_str(),
                prepared.scenario.proto.name().c_str(), c.copy_binaries ? " (binaries to be copied)" : "");
  }
  return code;
}

}  // namespace armada::tools
