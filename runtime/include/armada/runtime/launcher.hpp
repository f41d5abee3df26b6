// armada run's decisions, apart from its wiring (tools/run.cpp): what it refuses, which children
// it starts with which arguments and environment, how it supervises them (start, restart, reap,
// stop with a grace period, which end is a failure), which scheduled process fault is due when,
// and how the agents' link reports join the plant's summary. Where a decision depends on time,
// the time is passed in, so tests need no processes and no DDS.
#pragma once

#include <chrono>
#include <csignal>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "armada/core/faults.hpp"
#include "armada/core/system.hpp"
#include "armada/io/exit_codes.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/child_process.hpp"
#include "armada/runtime/options.hpp"
#include "armada/runtime/status.hpp"
#include "record.pb.h"

namespace armada::runtime {

struct RunOptions {
  std::string scenario_path;
  std::string mode{options::kMode.default_value};
  std::optional<double> duration_s;
  std::string out_dir = "out";
  int csv_every = options::kCsvEvery.default_value;
  std::optional<int> domain_id;  // none: lease one no other armada run on this host holds
  double start_timeout_s = options::kStartTimeout.default_value;
  std::optional<double> neighbour_wait_s;          // realtime, passed to the agents
  std::optional<double> command_deadline_fraction;  // realtime, passed to the plant
  std::optional<std::string> late_policy;           // realtime, passed to the plant
  int rt_priority = options::kRtPriority.default_value;  // plant and agents: SCHED_FIFO; −1 = the mode's default
  std::string cpu_affinity;  // every child: CPUs it may run on
  bool quiet = false;
  io::NetworkOverrides network;  // added by the caller (tools: add_network_options)
  std::string security_dir;  // deploy/security-init.sh output: each child runs with its own identity
  bool record = false;       // an armada-recorder writes OUT/record.mcap; the plant waits for it
  bool view = false;         // an armada-view serves the live view on 127.0.0.1:view_port
  int view_port = 8765;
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
// process faults or with the observers (neither the launcher nor they have credentials), and the
// real-time options (--command-deadline, --late-policy, --neighbour-wait) in lockstep, where
// they would do nothing. A bad --cpu-affinity is refused by its option's check.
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

struct Child {
  std::string name;
  ChildSpec spec;
  std::string host;  // empty: a process of this host; else pid is its ssh client's
  std::optional<ChildSpec> restart_spec = std::nullopt;  // ChildPlan's
  pid_t pid = -1;
  bool running = false;
  bool killed_by_fault = false;  // its end is expected, not a failure
  // The wait status once it ended. For a remote child, the remote process's: armada tether's
  // exit 128 + N becomes "killed by signal N", as a local child's would read.
  int status = 0;
  // A remote child whose ssh ended it (killed, or exit 255: the connection failed or was lost),
  // not the process on the host; status is then the ssh client's.
  bool connection_lost = false;
  int control_fd = -1;  // a remote child: the launcher's end of its ssh's standard input
};

// "agent 3 on host lab2 killed by signal 9 (Killed)", "plant exited with code 3", "agent 1 on
// host lab2: its ssh connection was lost (ssh exited with code 255)".
[[nodiscard]] std::string describe_end(const Child& child);
// A remote process's wait status from its ssh client's, and whether ssh itself failed.
[[nodiscard]] int remote_status(int ssh_status, bool* connection_lost);

// The children of a run: one supervisor starts, restarts, reaps and stops them.
class Supervisor {
 public:
  // sigtimedwait waits on `wake_on` (blocked by the caller): a signal in it other than SIGCHLD
  // is returned by wait_event, SIGCHLD only wakes it early.
  explicit Supervisor(sigset_t wake_on);
  ~Supervisor();  // stops whoever still runs (kStopGraceOnExit)
  Supervisor(const Supervisor&) = delete;
  Supervisor& operator=(const Supervisor&) = delete;

  Child& spawn(ChildPlan plan);
  // Starts a child that ended again, with the same arguments, appending to its log.
  void restart(Child& child);
  // Reaps ended children; returns those that ended in this call.
  std::vector<Child*> reap();
  // Sends a signal: kill(2) for a local child; for a remote one its letter down the control
  // socket (armada tether signals the process on the host), SIGKILL of the ssh client where the
  // signal has no letter.
  void signal(Child& child, int sig);
  // Waits for a signal or a child's end, at most `timeout`; returns the signal number or 0.
  int wait_event(std::chrono::milliseconds timeout);
  [[nodiscard]] bool any_running() const;
  // SIGTERM to everyone still running, SIGKILL to whoever outlives `grace`.
  void stop_all(std::chrono::milliseconds grace);
  [[nodiscard]] Child* find(const std::string& name);

 private:
  sigset_t wake_on_;
  std::deque<Child> children_;  // a deque: the Child* handed out stay valid as more are spawned
};

// How long children get between SIGTERM and SIGKILL: after a failure or a signal, and when the
// launcher itself ends.
inline constexpr std::chrono::seconds kStopGrace{5};
inline constexpr std::chrono::seconds kStopGraceOnExit{3};

// How one child's end counts while the run goes on.
enum class EndKind {
  kFaultKill,        // the scenario's SIGKILL ended it: expected
  kPlantResult,      // the plant finished: exit 0 (converged) or 1 (not converged)
  kCoordinatorDown,  // the coordinator ended before the plant finished: the run goes on without it
  kObserverDown,     // the recorder or the view ended before the plant finished: warned of, the run goes on
  kAgentEndedEarly,  // an agent exited 0 before the plant finished: a failure, unless the plant's
                     // end follows at once (it saw the plant's DONE before the launcher did)
  kFailure,          // before the plant finished no agent may fail
  kFine,             // ended after the plant finished (0 means it saw DONE)
};
[[nodiscard]] EndKind classify_end(const Child& child, bool plant_finished);
// Of the children that failed, in the order they ended, the one to name: the plant if it is
// among them (the others follow from it), else the first.
[[nodiscard]] const Child* cause_of(const std::vector<const Child*>& failures);

// The scenario's process faults in time: a kill falls due at the plant's simulated time t_s, the
// restart restart_after_s of wall time after the kill. Holds no process and no clock.
struct FaultAction {
  enum class Kind { kKill, kRestart };
  Kind kind = Kind::kKill;
  std::string process;  // "agent 3", "coordinator"

  friend bool operator==(const FaultAction&, const FaultAction&) = default;
};

// While faults are scheduled the launcher polls this often; the plant announces its time at each
// fault's step (core::process_fault_steps), so a kill lands within about this much wall time
// of its step, at any rate of stepping.
inline constexpr std::chrono::milliseconds kFaultPoll{10};

class FaultSchedule {
 public:
  explicit FaultSchedule(std::vector<core::ProcessFault> faults);

  // Whether a process runs now; nothing if the run has no such process.
  using RunningQuery = std::function<std::optional<bool>(const std::string& process)>;
  // What is due at simulated time t_s and wall time now, in the scenario's order, each once: a
  // kill of a running process once t_s reaches its time; its restart once it has ended and its
  // delay has passed since the kill.
  [[nodiscard]] std::vector<FaultAction> due(double t_s, SteadyClock::time_point now, const RunningQuery& running);
  [[nodiscard]] bool restart_pending() const;

 private:
  struct Pending {
    core::ProcessFault fault;
    bool killed = false;
    std::optional<SteadyClock::time_point> restart_at;
  };
  std::vector<Pending> pending_;
};

// The process a fault is about: "coordinator" or "agent <id>".
[[nodiscard]] std::string fault_target(const core::ProcessFault& fault);

// Carries out what is due (SIGKILL, restart), each as a process event at t_s in `events` and one
// stderr line.
void carry_out(const std::vector<FaultAction>& actions, double t_s, Supervisor& supervisor,
               record::RunSummary& events);

// The plant's simulated time, followed from its status heartbeats (every 200 ms of wall time) by
// a participant of the launcher's own on the run's domain.
class PlantClock {
 public:
  PlantClock(const core::SystemSpec& spec, int domain);
  ~PlantClock();
  // The time of the plant's latest RUNNING heartbeat (0 before one).
  double poll();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// What supervise() does besides waiting.
// Which processes supervise() starts again when they end before the run does, and how often.
struct RespawnPolicy {
  bool enabled = false;
  std::set<std::string> roles;  // "plant", "coordinator", "recorder", "view", "agent"; empty: every one
  std::chrono::milliseconds delay{100};
  int limit = 5;
  std::chrono::milliseconds window{10000};
};

// The deaths of one process within the window, judged against the limit.
class DeathCount {
 public:
  // Records a death at `now`; true while the process may be started again.
  bool record(SteadyClock::time_point now, const RespawnPolicy& policy);
  [[nodiscard]] std::size_t in_window() const { return deaths_.size(); }

 private:
  std::deque<SteadyClock::time_point> deaths_;
};

struct SupervisionHooks {
  std::chrono::milliseconds poll{200};   // the longest wait for a signal or a child's end
  std::function<void()> before_wait;     // the progress line
  std::function<void()> after_wait;      // the faults, before the ends are looked at
  std::function<void()> before_message;  // clears the progress line
  std::string logs_dir;                  // named when everything was stopped
  RespawnPolicy respawn;
  // A process died unscheduled and is to start again (after the policy's delay): for the
  // summary's restarts and its events. `cause` as describe_exit says it.
  std::function<void(const Child&, const std::string& cause)> on_death;
};

struct SupervisionEnd {
  bool plant_finished = false;
  int code = kExitRuntime;  // the plant's (0 or 1) once it finished, else the run's exit code
  // Observers (recorder, view) that ended before the run did: "recorder (pid 12) killed by signal 9".
  std::vector<std::string> observers_lost;
  bool recorder_lost = false;
};

// Runs until the plant has finished (the others then get kStopGrace to end on its DONE, the view
// a SIGTERM), a child fails (it is named with the last lines of its log, the others stopped:
// kExitRuntime) or a signal in the supervisor's set arrives (everyone stopped: 128 + signal).
[[nodiscard]] SupervisionEnd supervise(Supervisor& supervisor, const SupervisionHooks& hooks);

// The last `count` lines of a log, each indented by four spaces.
[[nodiscard]] std::string last_lines(const std::string& path, int count);

// The summary lists every link as armada sim does: each agent's incoming links in arm order (from
// DIR/agent-<id>.json), then the plant's (agent → plant) ones; the agents' rejections and dropped
// edge terms join it too. A missing or unreadable report is a warning, not a failure.
void merge_link_reports(record::RunSummary& summary, const core::SystemSpec& spec, const std::string& dir);

}  // namespace armada::runtime
