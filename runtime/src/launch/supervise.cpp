#include "armada/runtime/launch/supervise.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>

#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/runtime/launch/remote.hpp"
#include "armada/runtime/shared/process.hpp"

namespace armada::runtime {

namespace {

// After one failure, how long to collect the others it brings (agents stop when the plant fails,
// the plant when an agent is silent) before naming one.
constexpr std::chrono::milliseconds kFollowOnWindow{1500};
// How long an end before the plant's goes unjudged: a process also ends when the plant fails
// (the plant is then the one to name), or on the plant's DONE, which it may see before the
// launcher reaps the plant: the plant's own exit waits for its writers' last acknowledgements
// (up to the profile's WriterLingerDuration, 200 ms, per writer).
constexpr std::chrono::milliseconds kEarlyEndWindow{3000};
// How often stop_all and the end of a run look for ended children.
constexpr std::chrono::milliseconds kReapPeriod{50};
// How long a remote child's ssh gets to report the SIGKILL of its process before it is killed
// itself: one round trip to the host and back.
constexpr std::chrono::milliseconds kRemoteKillWait{1500};

bool exited_with(int status, int code) { return WIFEXITED(status) && WEXITSTATUS(status) == code; }


}  // namespace

Supervisor::Supervisor(sigset_t wake_on) : wake_on_(wake_on) {}

Supervisor::~Supervisor() { stop_all(kStopGraceOnExit); }

Child& Supervisor::spawn(ChildPlan plan) {
  Child& child = children_.emplace_back(
      Child{.name = std::move(plan.name),
            .spec = std::move(plan.spec),
            .host = std::move(plan.host),
            .restart_spec = std::move(plan.restart_spec)});
  child.pid = start_child(child.spec, &child.control_fd);
  child.running = true;
  return child;
}

void Supervisor::restart(Child& child) {
  child.killed_by_fault = false;
  child.connection_lost = false;
  ChildSpec again = child.restart_spec ? *child.restart_spec : child.spec;
  again.append_log = true;
  child.pid = start_child(again, &child.control_fd);
  child.running = true;
}

std::vector<Child*> Supervisor::reap() {
  std::vector<Child*> ended;
  for (Child& c : children_) {
    if (!c.running) continue;
    if (const std::optional<int> status = reap_child(c.pid)) {
      c.running = false;
      c.status = c.host.empty() ? *status : remote_status(*status, &c.connection_lost);
      if (c.control_fd >= 0) ::close(c.control_fd);
      c.control_fd = -1;
      ended.push_back(&c);
    }
  }
  return ended;
}

void Supervisor::signal(Child& c, int sig) {
  if (!c.running) return;
  if (c.control_fd >= 0) {
    if (const char letter = tether_letter(sig); letter != '\0') {
      // MSG_NOSIGNAL: an ssh that has just died must not take the launcher with it (SIGPIPE).
      if (::send(c.control_fd, &letter, 1, MSG_NOSIGNAL) == 1) return;
    }
    ::kill(c.pid, SIGKILL);  // no letter, or the connection is gone: end the ssh, tether ends the rest
    return;
  }
  ::kill(c.pid, sig);
}

int Supervisor::wait_event(std::chrono::milliseconds timeout) {
  timespec ts{.tv_sec = static_cast<time_t>(timeout.count() / 1000),
              .tv_nsec = static_cast<long>((timeout.count() % 1000) * 1000000)};
  const int sig = ::sigtimedwait(&wake_on_, nullptr, &ts);
  return sig > 0 && sig != SIGCHLD ? sig : 0;
}

bool Supervisor::any_running() const {
  return std::any_of(children_.begin(), children_.end(), [](const Child& c) { return c.running; });
}

void Supervisor::stop_all(std::chrono::milliseconds grace) {
  for (Child& c : children_) signal(c, SIGTERM);
  const auto wait_until = [&](SteadyClock::time_point until) {
    while (any_running() && SteadyClock::now() < until) {
      (void)wait_event(kReapPeriod);
      (void)reap();
    }
  };
  wait_until(SteadyClock::now() + grace);
  // A remote child past its grace is SIGKILLed on its host first, so that its ssh can still say
  // how it ended; then its ssh goes too, which armada tether would also take as the end.
  bool remote_left = false;
  for (Child& c : children_) {
    if (c.running && c.control_fd >= 0) {
      signal(c, SIGKILL);
      remote_left = true;
    }
  }
  if (remote_left) wait_until(SteadyClock::now() + kRemoteKillWait);
  for (Child& c : children_) {
    if (c.running) {
      ::kill(c.pid, SIGKILL);
      ::waitpid(c.pid, &c.status, 0);
      c.running = false;
    }
  }
}

Child* Supervisor::find(const std::string& name) {
  for (Child& c : children_) {
    if (c.name == name) return &c;
  }
  return nullptr;
}

std::string describe_end(const Child& c) {
  // Exit 0 is named as what it was here: an end before the run's, by whatever cause (SIGTERM).
  const std::string how = exited_with(c.status, kExitOk) ? "ended before the run did (exited with code 0)"
                                                         : describe_exit(c.status);
  if (c.host.empty()) return c.name + " (pid " + std::to_string(c.pid) + ") " + how;
  const std::string where = c.name + " on host " + c.host;
  if (c.connection_lost) return where + ": its ssh connection was lost (ssh " + describe_exit(c.status) + ")";
  return where + " " + how;
}

int remote_status(int ssh_status, bool* connection_lost) {
  *connection_lost = false;
  if (!WIFEXITED(ssh_status)) {
    *connection_lost = true;  // the ssh client itself was killed
    return ssh_status;
  }
  const int code = WEXITSTATUS(ssh_status);
  if (code == 255) {  // ssh's own failure; armada's processes never exit with 255
    *connection_lost = true;
    return ssh_status;
  }
  // armada tether exits 128 + N when its process was killed by signal N (as a shell reports it).
  if (code > 128 && code < 128 + 65) return code - 128;  // a wait status "killed by signal N"
  return ssh_status;
}

bool DeathCount::record(SteadyClock::time_point now, const RespawnPolicy& policy) {
  deaths_.push_back(now);
  while (!deaths_.empty() && now - deaths_.front() > policy.window) deaths_.pop_front();
  return static_cast<int>(deaths_.size()) <= policy.limit;
}

EndKind classify_end(const Child& c, bool plant_finished) {
  // A child that had already failed on its own before the fault's kill is reported as such.
  if (c.killed_by_fault && WIFSIGNALED(c.status) && WTERMSIG(c.status) == SIGKILL) return EndKind::kFaultKill;
  if (c.name == "plant") {
    return exited_with(c.status, kExitOk) || exited_with(c.status, kExitNotConverged) ? EndKind::kPlantResult
                                                                                     : EndKind::kFailure;
  }
  if (plant_finished) return EndKind::kFine;
  // Neither is in the loop: every process already holds the formation (durable), so the run goes
  // on without the coordinator (docs/operations.md), as after a scheduled kill; an observer only
  // watches, and must never take the experiment down.
  if (c.name == "coordinator") return EndKind::kCoordinatorDown;
  if (c.name == "recorder" || c.name == "view") return EndKind::kObserverDown;
  // An agent that exits 0 has either seen the plant's DONE (its end follows) or was stopped
  // (SIGTERM) mid-run: the run cannot go on as it was, whatever the exit code says.
  return exited_with(c.status, kExitOk) ? EndKind::kAgentEndedEarly : EndKind::kFailure;
}

const Child* cause_of(const std::vector<const Child*>& failures) {
  const auto plant = std::find_if(failures.begin(), failures.end(), [](const Child* c) { return c->name == "plant"; });
  return plant != failures.end() ? *plant : failures.front();
}

std::string last_lines(const std::string& path, int count) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  std::string out;
  for (std::size_t i = lines.size() > static_cast<std::size_t>(count) ? lines.size() - count : 0; i < lines.size(); ++i) {
    out += "    " + lines[i] + "\n";
  }
  return out;
}

namespace {

void before(const SupervisionHooks& hooks) {
  if (hooks.before_message) hooks.before_message();
}

// Names the failure (and whatever else ended with it), stops everyone.
SupervisionEnd report_failure(Supervisor& supervisor, std::vector<const Child*> failures, const SupervisionHooks& hooks) {
  before(hooks);
  const auto until = SteadyClock::now() + kFollowOnWindow;
  const auto plant_failed = [&] {
    return std::any_of(failures.begin(), failures.end(), [](const Child* c) { return c->name == "plant"; });
  };
  while (!plant_failed() && supervisor.any_running() && SteadyClock::now() < until) {
    (void)supervisor.wait_event(kReapPeriod);
    for (const Child* c : supervisor.reap()) {
      if (c->name == "plant" || !exited_with(c->status, kExitOk)) failures.push_back(c);
    }
  }
  const Child* first = cause_of(failures);
  std::string others;
  for (const Child* c : failures) {
    if (c != first) others += (others.empty() ? "" : ", ") + c->name;
  }
  std::fprintf(stderr, "armada run: error: %s\n%s", describe_end(*first).c_str(),
               last_lines(first->spec.log_path, 3).c_str());
  if (!others.empty()) std::fprintf(stderr, "armada run: then also ended: %s\n", others.c_str());
  supervisor.stop_all(kStopGrace);
  std::fprintf(stderr, "armada run: stopped every process; logs in %s\n", hooks.logs_dir.c_str());
  return {.plant_finished = false, .code = kExitRuntime, .observers_lost = {}, .recorder_lost = false};
}

// The plant is done: the view would serve on; everyone else (the recorder too) ends on the
// plant's DONE, given a moment.
void wind_down(Supervisor& supervisor, const SupervisionHooks& hooks) {
  before(hooks);
  if (Child* view = supervisor.find("view"); view != nullptr && view->running) supervisor.signal(*view, SIGTERM);
  const auto until = SteadyClock::now() + kStopGrace;
  while (supervisor.any_running() && SteadyClock::now() < until) {
    (void)supervisor.wait_event(kReapPeriod);
    for (const Child* c : supervisor.reap()) {
      if (!exited_with(c->status, kExitOk)) {
        std::fprintf(stderr, "armada run: warning: %s after the run\n", describe_end(*c).c_str());
      }
    }
  }
  supervisor.stop_all(kStopGraceOnExit);
}

}  // namespace

namespace {

// One run's supervision: what has ended, what waits to be judged or started again.
class Supervision {
 public:
  Supervision(Supervisor& supervisor, const SupervisionHooks& hooks) : supervisor_(supervisor), hooks_(hooks) {}

  SupervisionEnd run() {
    while (supervisor_.any_running() || (!due_.empty() && plant_code_ < 0)) {
      if (hooks_.before_wait) hooks_.before_wait();
      if (const int sig = supervisor_.wait_event(hooks_.poll); sig != 0) {
        before(hooks_);
        std::fprintf(stderr, "armada run: %s: stopping every process\n", strsignal(sig));
        supervisor_.stop_all(kStopGrace);
        return with_observers({.plant_finished = false, .code = 128 + sig, .observers_lost = {}, .recorder_lost = false});
      }
      if (hooks_.after_wait) hooks_.after_wait();
      for (Child* c : supervisor_.reap()) take_end(c);
      if (plant_code_ < 0) {
        const auto now = SteadyClock::now();
        judge_pending(now);
        start_due(now);
      }
      if (gave_up_) return with_observers(*gave_up_);
      if (!failures_.empty()) return with_observers(report_failure(supervisor_, failures_, hooks_));
      if (plant_code_ >= 0) {
        wind_down(supervisor_, hooks_);
        break;
      }
    }
    return with_observers({.plant_finished = true, .code = plant_code_, .observers_lost = {}, .recorder_lost = false});
  }

 private:
  // An end that counts only if the plant does not finish soon after: a process may see the
  // plant's DONE (and exit 0) before the launcher reaps the plant.
  struct Pending {
    const Child* child;
    EndKind kind;
    SteadyClock::time_point at;
  };
  struct Due {  // a start again (--respawn)
    std::string name;
    SteadyClock::time_point at;
  };

  SupervisionEnd with_observers(SupervisionEnd end) const {
    end.observers_lost = observers_lost_;
    end.recorder_lost = recorder_lost_;
    return end;
  }

  void take_end(Child* c) {
    const EndKind kind = classify_end(*c, plant_code_ >= 0);
    switch (kind) {
      case EndKind::kFaultKill:
        return;
      case EndKind::kPlantResult:
        plant_code_ = WEXITSTATUS(c->status);
        break;
      case EndKind::kObserverDown:
        // Killed or failed, it did not end on the plant's DONE: said at once (with exit 0 it
        // may have, and waits as the others do).
        if (!exited_with(c->status, kExitOk)) {
          pending_.push_back({.child = c, .kind = kind, .at = SteadyClock::now() - kEarlyEndWindow});
          break;
        }
        [[fallthrough]];
      case EndKind::kCoordinatorDown:
      case EndKind::kAgentEndedEarly:
        pending_.push_back({.child = c, .kind = kind, .at = SteadyClock::now()});
        break;
      case EndKind::kFailure:
        if (respawns(c)) {
          died(c);
        } else {
          failures_.push_back(c);
        }
        break;
      case EndKind::kFine:
        break;
    }
    c->killed_by_fault = false;
  }

  // The ends whose window has passed: a death to start again, a failure, or a warning.
  void judge_pending(SteadyClock::time_point now) {
    std::vector<Pending> still;
    for (const Pending& p : pending_) {
      if (now - p.at < kEarlyEndWindow && failures_.empty()) {
        still.push_back(p);
        continue;
      }
      if (respawns(p.child) && failures_.empty()) {
        died(p.child);
      } else if (p.kind == EndKind::kAgentEndedEarly) {
        failures_.push_back(p.child);
      } else if (failures_.empty()) {
        before(hooks_);
        const bool recorder = p.child->name == "recorder";
        std::fprintf(stderr, "armada run: warning: %s; the run goes on without it%s\n", describe_end(*p.child).c_str(),
                     recorder ? " (the record is cut short)" : "");
        if (p.kind == EndKind::kObserverDown) observers_lost_.push_back(describe_end(*p.child));
        recorder_lost_ = recorder_lost_ || recorder;
      } else if (p.kind == EndKind::kCoordinatorDown) {
        failures_.push_back(p.child);  // named beside the failure, as before
      }
    }
    pending_.swap(still);
  }

  void start_due(SteadyClock::time_point now) {
    for (auto it = due_.begin(); it != due_.end() && !gave_up_;) {
      Child* c = supervisor_.find(it->name);
      if (now < it->at || c == nullptr || c->running) {
        ++it;
        continue;
      }
      supervisor_.restart(*c);
      std::fprintf(stderr, "armada run: %s started again (pid %d)\n", c->name.c_str(), c->pid);
      it = due_.erase(it);
    }
  }

  // The plant only with its checkpoint to resume from (not under --no-checkpoint).
  // Not after exit 2: bad input or a refused start, which starting again cannot mend (systemd's
  // RestartPreventExitStatus=2 in armada's units).
  [[nodiscard]] bool respawns(const Child* c) const {
    const std::string role = c->name.starts_with("agent ") ? "agent" : c->name;
    return hooks_.respawn.enabled && (hooks_.respawn.roles.empty() || hooks_.respawn.roles.contains(role)) &&
           (c->name != "plant" || c->restart_spec.has_value()) && !exited_with(c->status, kExitBadInput);
  }

  // An unscheduled death under --respawn: started again after the delay, or past the limit the
  // run ends.
  void died(const Child* c) {
    if (gave_up_) return;  // everyone is being stopped already
    const std::string cause = c->connection_lost ? "lost its ssh connection (ssh " + describe_exit(c->status) + ")"
                                                 : describe_exit(c->status);
    before(hooks_);
    DeathCount& count = deaths_[c->name];
    const auto window_s = std::chrono::duration<double>(hooks_.respawn.window).count();
    if (!count.record(SteadyClock::now(), hooks_.respawn)) {
      std::fprintf(stderr,
                   "armada run: error: %s died %zu times in %g s, the last time %s: past --respawn-limit %d in "
                   "--respawn-window %g s; stopping every process\n%s",
                   c->name.c_str(), count.in_window(), window_s, cause.c_str(), hooks_.respawn.limit, window_s,
                   last_lines(c->spec.log_path, 3).c_str());
      supervisor_.stop_all(kStopGrace);
      std::fprintf(stderr, "armada run: stopped every process; logs in %s\n", hooks_.logs_dir.c_str());
      gave_up_ = SupervisionEnd{.plant_finished = false, .code = kExitRuntime, .observers_lost = {}, .recorder_lost = false};
      return;
    }
    std::fprintf(stderr, "armada run: %s; starting it again in %g s (--respawn: %zu of at most %d in %g s)\n",
                 describe_end(*c).c_str(), std::chrono::duration<double>(hooks_.respawn.delay).count(), count.in_window(),
                 hooks_.respawn.limit, window_s);
    if (hooks_.on_death) hooks_.on_death(*c, cause);
    due_.push_back({.name = c->name, .at = SteadyClock::now() + hooks_.respawn.delay});
  }

  Supervisor& supervisor_;
  const SupervisionHooks& hooks_;
  int plant_code_ = -1;
  std::vector<const Child*> failures_;  // in the order they ended
  std::vector<Pending> pending_;
  std::vector<std::string> observers_lost_;
  bool recorder_lost_ = false;
  std::map<std::string, DeathCount> deaths_;  // --respawn: each process's deaths
  std::vector<Due> due_;
  std::optional<SupervisionEnd> gave_up_;  // past the respawn limit
};

}  // namespace

SupervisionEnd supervise(Supervisor& supervisor, const SupervisionHooks& hooks) {
  return Supervision(supervisor, hooks).run();
}

}  // namespace armada::runtime
