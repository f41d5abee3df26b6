// armada run's supervision of its children: start, restart, reap and stop them (a grace period,
// then SIGKILL), which end is a failure and which to name, and --respawn's starts again. Where a
// decision depends on time, the time is passed in, so tests need no processes and no DDS.
#pragma once

#include <chrono>
#include <csignal>
#include <deque>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "armada/io/exit_codes.hpp"
#include "armada/runtime/launch/plan.hpp"
#include "armada/runtime/shared/status.hpp"

namespace armada::runtime {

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


}  // namespace armada::runtime
