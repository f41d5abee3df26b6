#include "armada/runtime/launcher.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include <google/protobuf/util/json_util.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/core/format.hpp"
#include "armada/dds/dds.hpp"
#include "armada/io/record.hpp"
#include "armada/runtime/process.hpp"
#include "armada/runtime/realtime.hpp"
#include "armada/runtime/wire.hpp"

namespace armada::runtime {

namespace {

// After one failure, how long to collect the others it brings (agents stop when the plant fails,
// the plant when an agent is silent) before naming one.
constexpr std::chrono::milliseconds kFollowOnWindow{1500};
// How long a failed coordinator goes unreported: a coordinator also ends (with 3) when the plant
// fails, which is then the one to name.
constexpr std::chrono::milliseconds kCoordinatorDownDelay{500};
// How often stop_all and the end of a run look for ended children.
constexpr std::chrono::milliseconds kReapPeriod{50};

bool exited_with(int status, int code) { return WIFEXITED(status) && WEXITSTATUS(status) == code; }

void append(std::vector<std::string>& args, const std::vector<std::string>& more) {
  args.insert(args.end(), more.begin(), more.end());
}

}  // namespace

void add_run_options(CLI::App& run, RunOptions& o) {
  run.add_option("scenario", o.scenario_path, "Scenario file (protobuf text format)")->required();
  options::kMode.add_to(run, o.mode);
  options::kDuration.add_to(run, o.duration_s);
  run.add_option("--out", o.out_dir, "Directory for summary.json, trajectory.csv and logs/")->capture_default_str();
  options::kCsvEvery.add_to(run, o.csv_every);
  options::kDomain.add_to(run, o.domain_id)->description(
      "DDS domain id (default: one no other armada run on this host is using)");
  options::kStartTimeout.add_to(run, o.start_timeout_s);
  options::kNeighbourWait.add_to(run, o.neighbour_wait_s);
  options::kCommandDeadline.add_to(run, o.command_deadline_fraction);
  options::kLatePolicy.add_to(run, o.late_policy);
  options::kRtPriority.add_to(run, o.rt_priority);
  run.add_option("--cpu-affinity", o.cpu_affinity, "CPUs every process may run on, e.g. 1 or 0-1 (default: any)")
      ->check(cpu_list_check());
  run.add_flag("--quiet", o.quiet, "Print only errors");
  run.add_option("--security", o.security_dir,
                 "Run with DDS Security: the directory deploy/security-init.sh wrote (each process gets its own "
                 "identity and permissions)");
  run.add_flag("--record", o.record,
               "Also write OUT/record.mcap from what crosses DDS (a recorder process; Foxglove and PlotJuggler "
               "open it)");
  CLI::Option* view = run.add_flag("--view", o.view, "Serve the live view beside the run (open the printed http://127.0.0.1 address)");
  run.add_option("--view-port", o.view_port, "Port of the live view")
      ->capture_default_str()
      ->check(number_in(1, 65535))
      ->needs(view);
}

void check_run(const RunOptions& o, const core::SystemSpec& spec) {
  if (o.mode != "realtime") {
    for (const auto& [given, name] : {std::pair{o.command_deadline_fraction.has_value(), "--command-deadline"},
                                      {o.late_policy.has_value(), "--late-policy"},
                                      {o.neighbour_wait_s.has_value(), "--neighbour-wait"}}) {
      if (given) throw BadInput(std::string(name) + " applies to --mode realtime only: lockstep has no deadline, waits for every message and holds no late command");
    }
  }
  if (o.mode != "realtime") {
    for (const core::ProcessFault& f : spec.faults.processes) {
      if (f.kind == core::ProcessFaultKind::kKillAgent && !f.restart_after_s) {
        throw BadInput("faults: agent " + std::to_string(f.arm_id) + " is killed at t = " + core::format_number(f.t_s) +
                       " s and never restarted, and a lockstep run cannot step without it (every step waits for "
                       "every agent): give restart_after_s, or run --mode realtime");
      }
    }
  }
  if (!o.security_dir.empty() && !spec.faults.processes.empty()) {
    throw BadInput("--security with process faults is not supported: the launcher follows the plant "
                   "over DDS and has no credentials of its own");
  }
  if (!o.security_dir.empty() && (o.record || o.view)) {
    throw BadInput("--security with --record or --view is not supported: the recorder and the view "
                   "have no credentials of their own");
  }
}

std::vector<std::string> security_env(const std::string& dir, const std::string& profile, const std::string& identity) {
  if (dir.empty()) return {};
  const std::string fragment = dir + "/" + identity + ".xml";
  if (!std::ifstream(fragment)) {
    throw BadInput("--security " + dir + ": no credentials for " + identity + " (" + fragment +
                   "); create them with deploy/security-init.sh");
  }
  return {"CYCLONEDDS_URI=file://" + profile + ",file://" + fragment};
}

std::vector<ChildPlan> plan_children(const RunOptions& o, const core::SystemSpec& spec, const RunLayout& layout) {
  std::vector<std::string> common = {layout.scenario_path};
  append(common, options::kDomain.arg(layout.domain));
  append(common, options::kMode.arg(o.mode));
  append(common, options::kStartTimeout.arg(o.start_timeout_s));
  if (!o.cpu_affinity.empty()) append(common, {"--cpu-affinity", o.cpu_affinity});
  const auto with = [&](const std::vector<std::string>& extra) {
    std::vector<std::string> args = common;
    append(args, extra);
    return args;
  };
  const auto child = [&](const std::string& name, const std::string& program, const std::string& log_name,
                         std::vector<std::string> args, std::vector<std::string> env) {
    return ChildPlan{.name = name,
                     .spec = {.binary = layout.bin_dir + "/" + program,
                              .args = std::move(args),
                              .env = std::move(env),
                              .log_path = layout.logs_dir + "/" + log_name + ".log",
                              .append_log = false}};
  };
  // Every child's credentials first: a missing one is refused before anything starts.
  const auto env_of = [&](const std::string& identity) {
    return security_env(layout.security_dir, layout.profile, identity);
  };
  const std::vector<std::string> coordinator_env = env_of("coordinator");
  const std::vector<std::string> plant_env = env_of("plant");
  std::vector<std::vector<std::string>> agent_env;
  for (const core::ArmSpec& arm : spec.arms) agent_env.push_back(env_of("agent-" + std::to_string(arm.id)));

  std::vector<ChildPlan> plans;
  std::vector<std::string> recorder = {"--out", layout.out_dir + "/record.mcap"};
  // In lockstep the recorder keeps the loop's pace at the loop's priority (ProcessInfo).
  if (o.rt_priority >= 0 && o.mode == "lockstep") append(recorder, options::kRtPriority.arg(o.rt_priority));
  if (o.record) plans.push_back(child("recorder", "armada-recorder", "recorder", with(recorder), {}));
  if (o.view) {
    // The view takes neither --mode nor --start-timeout: it waits for no one and reads either mode.
    std::vector<std::string> view = {layout.scenario_path};
    append(view, options::kDomain.arg(layout.domain));
    if (!o.cpu_affinity.empty()) append(view, {"--cpu-affinity", o.cpu_affinity});
    append(view, {"--port", std::to_string(o.view_port)});
    plans.push_back(child("view", "armada-view", "view", view, {}));
  }
  plans.push_back(child("coordinator", "armada-coordinator", "coordinator", common, coordinator_env));

  std::vector<std::string> plant = {"--out", layout.out_dir};
  append(plant, options::kCsvEvery.arg(o.csv_every));
  append(plant, options::kLatePolicy.arg(o.late_policy));
  if (o.record) plant.push_back("--wait-for-recorder");
  std::vector<std::string> agent;
  if (o.rt_priority >= 0) {
    append(plant, options::kRtPriority.arg(o.rt_priority));
    append(agent, options::kRtPriority.arg(o.rt_priority));
  }
  append(plant, options::kDuration.arg(o.duration_s));
  append(plant, options::kCommandDeadline.arg(o.command_deadline_fraction));
  append(agent, options::kNeighbourWait.arg(o.neighbour_wait_s));
  plans.push_back(child("plant", "armada-plant", "plant", with(plant), plant_env));

  for (std::size_t i = 0; i < spec.arms.size(); ++i) {
    const std::string id = std::to_string(spec.arms[i].id);
    std::vector<std::string> own = {"--id", id, "--stats-file", layout.links_dir + "/agent-" + id + ".json"};
    append(own, agent);
    plans.push_back(child("agent " + id, "armada-agent", "agent-" + id, with(own), agent_env[i]));
  }
  return plans;
}

Supervisor::Supervisor(sigset_t wake_on) : wake_on_(wake_on) {}

Supervisor::~Supervisor() { stop_all(kStopGraceOnExit); }

Child& Supervisor::spawn(ChildPlan plan) {
  Child& child = children_.emplace_back(Child{.name = std::move(plan.name), .spec = std::move(plan.spec)});
  child.pid = start_child(child.spec);
  child.running = true;
  return child;
}

void Supervisor::restart(Child& child) {
  child.killed_by_fault = false;
  ChildSpec again = child.spec;
  again.append_log = true;
  child.pid = start_child(again);
  child.running = true;
}

std::vector<Child*> Supervisor::reap() {
  std::vector<Child*> ended;
  for (Child& c : children_) {
    if (!c.running) continue;
    if (const std::optional<int> status = reap_child(c.pid)) {
      c.running = false;
      c.status = *status;
      ended.push_back(&c);
    }
  }
  return ended;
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
  for (Child& c : children_) {
    if (c.running) ::kill(c.pid, SIGTERM);
  }
  const auto until = SteadyClock::now() + grace;
  while (any_running() && SteadyClock::now() < until) {
    (void)wait_event(kReapPeriod);
    (void)reap();
  }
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

EndKind classify_end(const Child& c, bool plant_finished) {
  // A child that had already failed on its own before the fault's kill is reported as such.
  if (c.killed_by_fault && WIFSIGNALED(c.status) && WTERMSIG(c.status) == SIGKILL) return EndKind::kFaultKill;
  const bool clean = exited_with(c.status, kExitOk);
  if (c.name == "plant") {
    return exited_with(c.status, kExitOk) || exited_with(c.status, kExitNotConverged) ? EndKind::kPlantResult
                                                                                     : EndKind::kFailure;
  }
  if (clean || plant_finished) return EndKind::kFine;
  // Not in the loop: every process already holds the formation (durable), so the run goes on
  // without it (docs/operations.md), as after a scheduled kill.
  return c.name == "coordinator" ? EndKind::kCoordinatorDown : EndKind::kFailure;
}

const Child* cause_of(const std::vector<const Child*>& failures) {
  const auto plant = std::find_if(failures.begin(), failures.end(), [](const Child* c) { return c->name == "plant"; });
  return plant != failures.end() ? *plant : failures.front();
}

std::string fault_target(const core::ProcessFault& fault) {
  return fault.kind == core::ProcessFaultKind::kKillCoordinator ? "coordinator" : "agent " + std::to_string(fault.arm_id);
}

FaultSchedule::FaultSchedule(std::vector<core::ProcessFault> faults) {
  for (core::ProcessFault& f : faults) pending_.push_back({.fault = std::move(f), .killed = false, .restart_at = {}});
}

std::vector<FaultAction> FaultSchedule::due(double t_s, SteadyClock::time_point now, const RunningQuery& running) {
  std::vector<FaultAction> actions;
  for (Pending& p : pending_) {
    const std::string name = fault_target(p.fault);
    const std::optional<bool> runs = running(name);
    if (!runs) continue;
    if (!p.killed && t_s >= p.fault.t_s && *runs) {
      p.killed = true;
      if (p.fault.restart_after_s) {
        p.restart_at = now + std::chrono::duration_cast<SteadyClock::duration>(
                                 std::chrono::duration<double>(*p.fault.restart_after_s));
      }
      actions.push_back({.kind = FaultAction::Kind::kKill, .process = name});
    } else if (p.killed && p.restart_at && now >= *p.restart_at && !*runs) {
      p.restart_at.reset();
      actions.push_back({.kind = FaultAction::Kind::kRestart, .process = name});
    }
  }
  return actions;
}

bool FaultSchedule::restart_pending() const {
  return std::any_of(pending_.begin(), pending_.end(), [](const Pending& p) { return p.restart_at.has_value(); });
}

void carry_out(const std::vector<FaultAction>& actions, double t_s, Supervisor& supervisor, record::RunSummary& events) {
  for (const FaultAction& a : actions) {
    Child* child = supervisor.find(a.process);
    if (child == nullptr) continue;
    const bool kill = a.kind == FaultAction::Kind::kKill;
    if (kill) {
      child->killed_by_fault = true;
      ::kill(child->pid, SIGKILL);
    } else {
      supervisor.restart(*child);
    }
    const char* event = kill ? "killed (SIGKILL)" : "restarted";
    record::ProcessEvent* e = events.add_process_events();
    e->set_process(a.process);
    e->set_event(event);
    e->set_t_s(t_s);
    std::fprintf(stderr, "armada run: fault: %s %s at t = %.3f s\n", a.process.c_str(), event, t_s);
  }
}

struct PlantClock::Impl {
  Impl(const core::SystemSpec& s, int domain)
      : spec(s),
        participant(domain),
        topic(participant, armada_wire_Status_desc, kStatusTopic, status_writer_qos()),
        board(participant, topic) {}

  const core::SystemSpec& spec;
  dds::Participant participant;
  dds::Topic<armada_wire_Status> topic;
  StatusBoard board;
  double t_s = 0.0;
};

PlantClock::PlantClock(const core::SystemSpec& spec, int domain) : impl_(std::make_unique<Impl>(spec, domain)) {}

PlantClock::~PlantClock() = default;

double PlantClock::poll() {
  impl_->board.poll();
  const PeerStatus* plant = impl_->board.plant();
  if (plant != nullptr && plant->status.state == armada_wire_STATE_RUNNING) {
    impl_->t_s = impl_->spec.time_of_step(static_cast<std::int64_t>(plant->status.step));
  }
  return impl_->t_s;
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
  std::fprintf(stderr, "armada run: error: %s (pid %d) %s\n%s", first->name.c_str(), first->pid,
               describe_exit(first->status).c_str(), last_lines(first->spec.log_path, 3).c_str());
  if (!others.empty()) std::fprintf(stderr, "armada run: then also ended: %s\n", others.c_str());
  supervisor.stop_all(kStopGrace);
  std::fprintf(stderr, "armada run: stopped every process; logs in %s\n", hooks.logs_dir.c_str());
  return {.plant_finished = false, .code = kExitRuntime};
}

// The plant is done: the view would serve on; everyone else (the recorder too) ends on the
// plant's DONE, given a moment.
void wind_down(Supervisor& supervisor, const SupervisionHooks& hooks) {
  before(hooks);
  if (Child* view = supervisor.find("view"); view != nullptr && view->running) ::kill(view->pid, SIGTERM);
  const auto until = SteadyClock::now() + kStopGrace;
  while (supervisor.any_running() && SteadyClock::now() < until) {
    (void)supervisor.wait_event(kReapPeriod);
    for (const Child* c : supervisor.reap()) {
      if (!exited_with(c->status, kExitOk)) {
        std::fprintf(stderr, "armada run: warning: %s %s after the run\n", c->name.c_str(), describe_exit(c->status).c_str());
      }
    }
  }
  supervisor.stop_all(kStopGraceOnExit);
}

}  // namespace

SupervisionEnd supervise(Supervisor& supervisor, const SupervisionHooks& hooks) {
  int plant_code = -1;
  std::vector<const Child*> failures;  // in the order they ended
  const Child* coordinator_down = nullptr;  // ended on its own, not yet reported
  auto coordinator_down_at = SteadyClock::now();
  while (supervisor.any_running()) {
    if (hooks.before_wait) hooks.before_wait();
    if (const int sig = supervisor.wait_event(hooks.poll); sig != 0) {
      before(hooks);
      std::fprintf(stderr, "armada run: %s: stopping every process\n", strsignal(sig));
      supervisor.stop_all(kStopGrace);
      return {.plant_finished = false, .code = 128 + sig};
    }
    if (hooks.after_wait) hooks.after_wait();
    for (Child* c : supervisor.reap()) {
      switch (classify_end(*c, plant_code >= 0)) {
        case EndKind::kFaultKill:
          continue;
        case EndKind::kPlantResult:
          plant_code = WEXITSTATUS(c->status);
          break;
        case EndKind::kCoordinatorDown:
          coordinator_down = c;
          coordinator_down_at = SteadyClock::now();
          break;
        case EndKind::kFailure:
          failures.push_back(c);
          break;
        case EndKind::kFine:
          break;
      }
      c->killed_by_fault = false;
    }
    if (coordinator_down != nullptr && failures.empty() && SteadyClock::now() - coordinator_down_at > kCoordinatorDownDelay) {
      before(hooks);
      std::fprintf(stderr, "armada run: warning: coordinator (pid %d) %s; the run goes on without it\n",
                   coordinator_down->pid, describe_exit(coordinator_down->status).c_str());
      coordinator_down = nullptr;
    }
    if (!failures.empty()) {
      if (coordinator_down != nullptr) failures.push_back(coordinator_down);
      return report_failure(supervisor, failures, hooks);
    }
    if (plant_code >= 0) {
      wind_down(supervisor, hooks);
      break;
    }
  }
  return {.plant_finished = true, .code = plant_code};
}

void merge_link_reports(record::RunSummary& summary, const core::SystemSpec& spec, const std::string& dir) {
  google::protobuf::RepeatedPtrField<record::LinkSummary> merged;
  std::uint64_t dropped_terms = 0;
  for (const core::ArmSpec& arm : spec.arms) {
    const std::string path = dir + "/agent-" + std::to_string(arm.id) + ".json";
    const std::optional<std::string> text = io::read_text_file(path);
    record::LinkReport report;
    if (!text || !google::protobuf::util::JsonStringToMessage(*text, &report).ok()) {
      std::fprintf(stderr, "armada run: warning: no link records from agent %u (%s)\n", arm.id, path.c_str());
      continue;
    }
    for (const auto& l : report.links()) *merged.Add() = l;
    dropped_terms += report.edge_terms_dropped();
    for (const auto& r : report.rejections()) *summary.add_rejections() = r;
    if (report.plant_lost() > 0) {
      std::fprintf(stderr, "armada run: warning: agent %u lost the plant %llu time(s)\n", arm.id,
                   static_cast<unsigned long long>(report.plant_lost()));
    }
  }
  for (const auto& l : summary.links()) *merged.Add() = l;
  summary.mutable_links()->Swap(&merged);
  summary.set_edge_terms_dropped(dropped_terms);
}

}  // namespace armada::runtime
