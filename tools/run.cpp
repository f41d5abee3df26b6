// armada run: the distributed system on this host. Starts the coordinator, the plant and one
// agent process per arm (all on one DDS domain, loopback only), supervises them, and prints the
// plant's summary. A child that dies is reported by name and the rest are stopped; SIGINT or
// SIGTERM stops every child before armada exits. Children also get SIGTERM if armada itself dies
// (PR_SET_PDEATHSIG), so no process is left behind.
//
// Process faults from the scenario (faults.processes) are carried out here: the launcher follows
// the plant's simulated time from its status heartbeats (every 200 ms of wall time, so a fault
// lands within about that much of its t_s), SIGKILLs the named process and starts it again
// restart_after_s later. Each kill and restart is in summary.json (process_events).
//
// --security DIR runs every child with its own identity from deploy/security-init.sh: the child
// gets CYCLONEDDS_URI = this run's loopback profile + DIR/<process>.xml.
#include <algorithm>
#include <cerrno>
#include <optional>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fcntl.h>
#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/record.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/child_process.hpp"
#include "armada/runtime/watcher.hpp"
#include "armada/runtime/domain_lease.hpp"
#include "armada/runtime/process.hpp"
#include "armada/runtime/realtime.hpp"
#include "armada/runtime/status.hpp"
#include "tools/commands.hpp"

namespace armada::tools {

namespace {

struct Child {
  std::string name;  // "plant", "coordinator", "agent 3"
  std::string log_path;
  std::string binary;
  std::vector<std::string> args;
  std::vector<std::string> env;  // NAME=value added to the child's environment
  pid_t pid = -1;
  bool running = false;
  bool killed_by_fault = false;  // its end is expected, not a failure
  int status = 0;
};

using runtime::describe_exit;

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

class Supervisor {
 public:
  explicit Supervisor(sigset_t blocked) : blocked_(blocked) {}
  ~Supervisor() { stop_all(std::chrono::seconds(3)); }

  void spawn(const std::string& name, const std::string& binary, const std::vector<std::string>& args,
             const std::string& log_path, const std::vector<std::string>& env = {}) {
    Child child{.name = name, .log_path = log_path, .binary = binary, .args = args, .env = env};
    start(child, false);
    children_.push_back(child);
  }

  // Starts a child that ended again, with the same arguments, appending to its log.
  void restart(Child& child) {
    child.killed_by_fault = false;
    start(child, true);
  }

  void start(Child& child, bool append_log) {
    child.pid = runtime::start_child(
        {.binary = child.binary, .args = child.args, .env = child.env, .log_path = child.log_path, .append_log = append_log});
    child.running = true;
  }

  // Reaps ended children; returns those that ended in this call.
  std::vector<Child*> reap() {
    std::vector<Child*> ended;
    for (Child& c : children_) {
      if (!c.running) continue;
      if (const std::optional<int> status = runtime::reap_child(c.pid)) {
        c.running = false;
        c.status = *status;
        ended.push_back(&c);
      }
    }
    return ended;
  }

  // Waits for a signal or a child's end, at most `timeout`; returns the signal number or 0.
  int wait_event(std::chrono::milliseconds timeout) {
    timespec ts{.tv_sec = static_cast<time_t>(timeout.count() / 1000),
                .tv_nsec = static_cast<long>((timeout.count() % 1000) * 1000000)};
    const int sig = ::sigtimedwait(&blocked_, nullptr, &ts);
    return sig > 0 && sig != SIGCHLD ? sig : 0;
  }

  [[nodiscard]] bool any_running() const {
    for (const Child& c : children_) {
      if (c.running) return true;
    }
    return false;
  }

  // SIGTERM to everyone still running, SIGKILL to whoever outlives `grace`.
  void stop_all(std::chrono::milliseconds grace) {
    for (Child& c : children_) {
      if (c.running) ::kill(c.pid, SIGTERM);
    }
    const auto until = std::chrono::steady_clock::now() + grace;
    while (any_running() && std::chrono::steady_clock::now() < until) {
      (void)wait_event(std::chrono::milliseconds(50));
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

  Child* find(const std::string& name) {
    for (Child& c : children_) {
      if (c.name == name) return &c;
    }
    return nullptr;
  }

 private:
  sigset_t blocked_;
  std::vector<Child> children_;
};

// The summary lists every link as armada sim does: each agent's incoming links in arm order,
// then the plant's (agent → plant) ones.
void merge_link_reports(record::RunSummary& summary, const io::LoadedScenario& scenario, const std::string& dir) {
  google::protobuf::RepeatedPtrField<record::LinkSummary> merged;
  std::uint64_t dropped_terms = 0;
  for (const core::ArmSpec& arm : scenario.spec.arms) {
    const std::string path = dir + "/agent-" + std::to_string(arm.id) + ".json";
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    record::LinkReport report;
    if (!in || !google::protobuf::util::JsonStringToMessage(text.str(), &report).ok()) {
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

}  // namespace

CLI::App* add_run_command(CLI::App& app, RunOptions& o) {
  CLI::App* run = app.add_subcommand(
      "run", "Run the distributed system on this host: coordinator, plant and one agent process per arm, over DDS.");
  run->add_option("scenario", o.scenario_path, "Scenario file (protobuf text format)")->required();
  run->add_option("--mode", o.mode, "lockstep (deterministic, equals armada sim) or realtime (wall-clock ticks)")
      ->capture_default_str()
      ->check(CLI::IsMember({"lockstep", "realtime"}));
  run->add_option("--duration", o.duration_s, "Simulated time in s (default: the scenario's)")->check(armada::runtime::number_above(0));
  run->add_option("--out", o.out_dir, "Directory for summary.json, trajectory.csv and logs/")->capture_default_str();
  run->add_option("--csv-every", o.csv_every, "Write every Nth control step to trajectory.csv")
      ->capture_default_str()
      ->check(armada::runtime::number_above(0));
  run->add_option("--domain", o.domain_id, "DDS domain id (default: one no other armada run on this host is using)")
      ->check(armada::runtime::number_in(0, 230));
  run->add_option("--start-timeout", o.start_timeout_s, "Seconds the processes wait for each other at start")
      ->capture_default_str()
      ->check(armada::runtime::number_above(0));
  run->add_option("--neighbour-wait", o.neighbour_wait_s,
                  "realtime: how long an agent waits for its neighbours' positions of this tick before "
                  "using their latest (s; default 0: never wait)")
      ->check(armada::runtime::number_at_least(0));
  run->add_option("--command-deadline", o.command_deadline_fraction,
                  "realtime: fraction of a tick the plant waits for commands before holding the last ones")
      ->check(armada::runtime::number_in(0.05, 0.95));
  run->add_option("--late-policy", o.late_policy,
                  "realtime: torque for an arm whose command is late: hold (the last one) or zero (coast)")
      ->capture_default_str()
      ->check(CLI::IsMember({"hold", "zero"}));
  run->add_option("--rt-priority", o.rt_priority,
                  "SCHED_FIFO priority of the plant's and agents' step and DDS threads, memory locked; 0 = normal "
                  "scheduling; default 50 in realtime (where permitted), 0 in lockstep")
      ->check(armada::runtime::number_in(0, 98));
  run->add_option("--cpu-affinity", o.cpu_affinity, "CPUs every process may run on, e.g. 1 or 0-1 (default: any)");
  run->add_flag("--quiet", o.quiet, "Print only errors");
  run->add_option("--security", o.security_dir,
                  "Run with DDS Security: the directory deploy/security-init.sh wrote (each process gets its own "
                  "identity and permissions)");
  run->add_flag("--record", o.record,
                "Also write OUT/record.mcap from what crosses DDS (a recorder process; Foxglove and PlotJuggler "
                "open it)");
  run->add_flag("--view", o.view, "Serve the live view beside the run (open the printed http://127.0.0.1 address)");
  run->add_option("--view-port", o.view_port, "Port of the live view")->capture_default_str()
      ->check(armada::runtime::number_in(1, 65535));
  add_network_options(*run, o.network);
  return run;
}

namespace {

// Carries out the scenario's process faults at the plant's simulated time, which it reads from the
// plant's status heartbeats over DDS (a participant of its own on the run's domain).
class FaultScheduler {
 public:
  FaultScheduler(const core::SystemSpec& spec, int domain)
      : spec_(spec),
        participant_(domain),
        topic_(participant_, armada_wire_Status_desc, runtime::kStatusTopic, runtime::status_writer_qos()),
        board_(participant_, topic_) {
    for (const core::ProcessFault& f : spec.faults.processes) pending_.push_back({f, false, {}});
  }

  // Kills and restarts what is due; returns the events that happened, in order.
  void tick(Supervisor& supervisor, record::RunSummary& events) {
    board_.poll();
    const runtime::PeerStatus* plant = board_.plant();
    if (plant != nullptr && plant->status.state == armada_wire_STATE_RUNNING) {
      t_s_ = spec_.time_of_step(static_cast<std::int64_t>(plant->status.step));
    }
    const auto now = std::chrono::steady_clock::now();
    for (Pending& p : pending_) {
      const std::string name = p.fault.kind == core::ProcessFaultKind::kKillCoordinator
                                   ? "coordinator"
                                   : "agent " + std::to_string(p.fault.arm_id);
      Child* child = supervisor.find(name);
      if (child == nullptr) continue;
      if (!p.killed && t_s_ >= p.fault.t_s && child->running) {
        child->killed_by_fault = true;
        ::kill(child->pid, SIGKILL);
        p.killed = true;
        if (p.fault.restart_after_s) {
          p.restart_at = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                   std::chrono::duration<double>(*p.fault.restart_after_s));
        }
        add(events, name, "killed (SIGKILL)");
      } else if (p.killed && p.restart_at && now >= *p.restart_at && !child->running) {
        supervisor.restart(*child);
        p.restart_at.reset();
        add(events, name, "restarted");
      }
    }
  }

  [[nodiscard]] bool restart_pending() const {
    return std::any_of(pending_.begin(), pending_.end(), [](const Pending& p) { return p.restart_at.has_value(); });
  }

 private:
  struct Pending {
    core::ProcessFault fault;
    bool killed = false;
    std::optional<std::chrono::steady_clock::time_point> restart_at;
  };

  void add(record::RunSummary& events, const std::string& process, const std::string& event) const {
    record::ProcessEvent* e = events.add_process_events();
    e->set_process(process);
    e->set_event(event);
    e->set_t_s(t_s_);
    std::fprintf(stderr, "armada run: fault: %s %s at t = %.3f s\n", process.c_str(), event.c_str(), t_s_);
  }

  const core::SystemSpec& spec_;
  dds::Participant participant_;
  dds::Topic<armada_wire_Status> topic_;
  runtime::StatusBoard board_;
  std::vector<Pending> pending_;
  double t_s_ = 0.0;
};

// Each child's CYCLONEDDS_URI under --security: the run's loopback profile (written out, since
// the compiled-in copy is not a file), then the child's own Security section.
std::vector<std::string> security_env(const std::string& dir, const std::string& profile, const std::string& identity) {
  if (dir.empty()) return {};
  const std::string fragment = dir + "/" + identity + ".xml";
  if (!std::ifstream(fragment)) {
    throw io::ScenarioError("--security " + dir + ": no credentials for " + identity + " (" + fragment +
                            "); create them with deploy/security-init.sh");
  }
  return {"CYCLONEDDS_URI=file://" + profile + ",file://" + fragment};
}

std::string absolute(const std::string& path) {
  if (!path.empty() && path.front() == '/') return path;
  char cwd[4096];
  if (::getcwd(cwd, sizeof cwd) == nullptr) throw std::runtime_error("cannot read the working directory");
  return std::string(cwd) + "/" + path;
}

}  // namespace

int run_distributed(const RunOptions& o) {
  // Refuse bad input before starting anything.
  io::LoadedScenario scenario = io::load_scenario(o.scenario_path);
  std::string scenario_path = o.scenario_path;
  if (o.network.any()) {
    // Every process reads the same file: the scenario with the command-line network options.
    std::string text;
    scenario = io::with_overrides(scenario, o.network, &text);
    io::ensure_directory(o.out_dir);
    scenario_path = o.out_dir + "/scenario.txtpb";
    io::write_text_file(scenario_path, text);
  }
  for (const std::string& w : scenario.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  std::optional<runtime::DomainLease> lease;
  {
    core::SystemSpec with_duration = scenario.spec;
    if (o.duration_s) with_duration.duration_s = *o.duration_s;
    io::check_run_length(with_duration, o.csv_every);  // refused here, not by the plant later
  }
  // An explicit domain is leased too: a second run on it is refused at once, not let in to
  // destroy the first (and automatic choices skip it).
  try {
    if (o.domain_id < 0) {
      lease.emplace(1 + static_cast<int>(::getpid() % 200));
    } else {
      lease.emplace(o.domain_id, runtime::DomainLease::Exactly{});
    }
  } catch (const runtime::DomainInUse& e) {
    throw io::ScenarioError(e.what());  // bad input: exit 2
  }
  const int domain = lease->domain_id();
  const std::string bin = runtime::executable_dir();
  const std::string logs = o.out_dir + "/logs";
  const std::string links = o.out_dir + "/links";
  io::ensure_directory(o.out_dir);  // named as given when it cannot be made
  if (!o.network.any()) {
    // The run directory keeps the scenario it ran (armada report reads it).
    const std::string kept = o.out_dir + "/scenario.txtpb";
    std::error_code same_error;
    if (!std::filesystem::exists(kept) || !std::filesystem::equivalent(kept, o.scenario_path, same_error)) {
      io::write_text_file(kept, io::scenario_text(scenario));
    }
  }
  io::ensure_directory(logs);
  io::ensure_directory(links);
  // Nothing of an earlier run in the same --out may pass for this one's.
  std::remove((o.out_dir + "/summary.json").c_str());
  std::remove((o.out_dir + "/record.mcap").c_str());
  for (const auto& entry : std::filesystem::directory_iterator(links)) {
    if (entry.path().extension() == ".json") std::filesystem::remove(entry.path());
  }

  sigset_t blocked;
  sigemptyset(&blocked);
  sigaddset(&blocked, SIGINT);
  sigaddset(&blocked, SIGTERM);
  sigaddset(&blocked, SIGCHLD);
  sigaddset(&blocked, SIGHUP);
  ::sigprocmask(SIG_BLOCK, &blocked, nullptr);

  std::vector<std::string> common = {scenario_path, "--domain", std::to_string(domain), "--mode", o.mode,
                                     "--start-timeout", fmt::format("{}", o.start_timeout_s)};
  if (!o.cpu_affinity.empty()) {
    (void)runtime::parse_cpu_list(o.cpu_affinity);  // a bad list is refused here, not by six children
    common.insert(common.end(), {"--cpu-affinity", o.cpu_affinity});
  }
  // Real-time scheduling: the children apply it; whether it will be refused is said once here.
  runtime::CommonOptions as_child;
  as_child.mode_name = o.mode;
  as_child.rt_priority = o.rt_priority;
  const int rt_priority = runtime::effective_rt_priority(as_child);
  if (rt_priority > 0 && !o.quiet) {
    if (const auto refusal = runtime::realtime_refusal(rt_priority)) {
      std::fprintf(stderr, "armada run: %s: the plant and agents run at normal priority\n", refusal->c_str());
    }
  }
  Supervisor supervisor(blocked);
  auto with = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = common;
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  };
  if (!o.security_dir.empty() && !scenario.spec.faults.processes.empty()) {
    throw io::ScenarioError("--security with process faults is not supported: the launcher follows the plant "
                            "over DDS and has no credentials of its own");
  }
  if (!o.security_dir.empty() && (o.record || o.view)) {
    throw io::ScenarioError("--security with --record or --view is not supported: the recorder and the view "
                            "have no credentials of their own");
  }
  std::string profile;
  if (!o.security_dir.empty()) {
    profile = absolute(o.out_dir) + "/cyclonedds-loopback.xml";
    io::write_text_file(profile, dds::loopback_config());
  }
  const std::string security = o.security_dir.empty() ? "" : absolute(o.security_dir);
  // Every child's credentials are checked before the first one starts.
  std::map<std::string, std::vector<std::string>> env;
  env["coordinator"] = security_env(security, profile, "coordinator");
  env["plant"] = security_env(security, profile, "plant");
  for (const core::ArmSpec& arm : scenario.spec.arms) {
    env["agent-" + std::to_string(arm.id)] = security_env(security, profile, "agent-" + std::to_string(arm.id));
  }
  // Observers first, so they hear the others from the start (the plant waits for the recorder).
  if (o.record) {
    supervisor.spawn("recorder", bin + "/armada-recorder", with({"--out", o.out_dir + "/record.mcap"}),
                     logs + "/recorder.log");
  }
  if (o.view) {
    supervisor.spawn("view", bin + "/armada-view", with({"--port", std::to_string(o.view_port)}), logs + "/view.log");
  }
  supervisor.spawn("coordinator", bin + "/armada-coordinator", common, logs + "/coordinator.log", env["coordinator"]);
  std::vector<std::string> plant_args = {"--out", o.out_dir, "--csv-every", std::to_string(o.csv_every),
                                         "--late-policy", o.late_policy};
  if (o.record) plant_args.push_back("--wait-for-recorder");
  std::vector<std::string> agent_extra;
  if (o.rt_priority >= 0) {
    for (auto* args : {&plant_args, &agent_extra}) args->insert(args->end(), {"--rt-priority", std::to_string(o.rt_priority)});
  }
  // Numbers pass in their shortest exact form ("5e-07", not to_string's "0.000000").
  if (o.duration_s) plant_args.insert(plant_args.end(), {"--duration", fmt::format("{}", *o.duration_s)});
  if (o.command_deadline_fraction) {
    plant_args.insert(plant_args.end(), {"--command-deadline", fmt::format("{}", *o.command_deadline_fraction)});
  }
  if (o.neighbour_wait_s) agent_extra.insert(agent_extra.end(), {"--neighbour-wait", fmt::format("{}", *o.neighbour_wait_s)});
  supervisor.spawn("plant", bin + "/armada-plant", with(plant_args), logs + "/plant.log", env["plant"]);
  for (const core::ArmSpec& arm : scenario.spec.arms) {
    supervisor.spawn("agent " + std::to_string(arm.id), bin + "/armada-agent",
                     with([&] {
                       std::vector<std::string> a = {"--id", std::to_string(arm.id), "--stats-file",
                                                     links + "/agent-" + std::to_string(arm.id) + ".json"};
                       a.insert(a.end(), agent_extra.begin(), agent_extra.end());
                       return a;
                     }()),
                     logs + "/agent-" + std::to_string(arm.id) + ".log",
                     env["agent-" + std::to_string(arm.id)]);
  }
  std::optional<FaultScheduler> faults;
  if (!scenario.spec.faults.processes.empty()) faults.emplace(scenario.spec, domain);
  record::RunSummary events;  // process events, merged into the summary at the end
  if (!o.quiet) {
    std::printf("armada run: %s, %s mode, DDS domain %d (loopback), %zu agents; logs in %s\n",
                scenario.proto.name().c_str(), o.mode.c_str(), domain, scenario.spec.arms.size(), logs.c_str());
    if (o.view) std::printf("armada run: live view at http://127.0.0.1:%d/\n", o.view_port);
    std::fflush(stdout);
  }

  // Progress on a terminal only (a pipe or a log gets none), from the agents' watch samples over
  // DDS: simulated and wall time, ETA, the largest distance error now; 5 times a second.
  std::optional<runtime::Watcher> progress;
  if (!o.quiet && ::isatty(STDERR_FILENO) == 1) progress.emplace(scenario.spec, scenario.proto.name(), domain);
  const double duration_s = o.duration_s.value_or(scenario.spec.duration_s);
  const auto started = std::chrono::steady_clock::now();
  auto shown = started;
  bool progress_shown = false;
  std::optional<std::pair<double, double>> first_seen;  // (wall s, simulated s) at the first step seen
  const auto show_progress = [&] {
    const auto now = std::chrono::steady_clock::now();
    if (!progress || now - shown < std::chrono::milliseconds(200)) return;
    shown = now;
    progress->poll();
    const double t = progress->t_s();
    if (t <= 0.0) return;  // not stepping yet
    const double wall = std::chrono::duration<double>(now - started).count();
    // The rate since stepping began (start-up and discovery are not part of what is left).
    if (!first_seen) first_seen = std::make_pair(wall, t);
    const double rate = (t - first_seen->second) / std::max(1e-9, wall - first_seen->first);
    const std::optional<double> error = progress->max_error_m();
    std::fprintf(stderr, "\r  t = %.1f / %.1f s simulated, %.1f s wall, ETA %s, max |distance error| %s   ", t,
                 duration_s, wall, rate > 0 ? fmt::format("{:.1f} s", std::max(0.0, duration_s - t) / rate).c_str() : "-",
                 error ? fmt::format("{:.3g} m", *error).c_str() : "-");
    progress_shown = true;
  };
  const auto clear_progress = [&] {
    if (progress_shown) std::fprintf(stderr, "\r%100s\r", "");
    progress_shown = false;
  };

  int plant_code = -1;
  std::vector<Child*> failures;  // in the order they ended
  Child* coordinator_down = nullptr;  // ended on its own, not yet reported
  auto coordinator_down_at = std::chrono::steady_clock::now();
  while (supervisor.any_running()) {
    show_progress();
    if (const int sig = supervisor.wait_event(std::chrono::milliseconds(faults || progress ? 50 : 200)); sig != 0) {
      clear_progress();
      std::fprintf(stderr, "armada run: %s: stopping every process\n", strsignal(sig));
      supervisor.stop_all(std::chrono::seconds(5));
      return 128 + sig;
    }
    if (faults) faults->tick(supervisor, events);
    for (Child* c : supervisor.reap()) {
      // The scenario's fault, not a failure — if the SIGKILL is what ended it (a child that had
      // already failed on its own before the kill is reported as such).
      if (c->killed_by_fault && WIFSIGNALED(c->status) && WTERMSIG(c->status) == SIGKILL) continue;
      c->killed_by_fault = false;
      const bool clean = WIFEXITED(c->status) && WEXITSTATUS(c->status) == kExitOk;
      if (c->name == "plant") {
        if (WIFEXITED(c->status) && (WEXITSTATUS(c->status) == kExitOk || WEXITSTATUS(c->status) == kExitNotConverged)) {
          plant_code = WEXITSTATUS(c->status);
        } else {
          failures.push_back(c);
        }
      } else if (c->name == "coordinator" && !clean && plant_code < 0) {
        // Not in the loop: every process already holds the formation (durable), so the run goes
        // on without it (docs/operations.md), as after a scheduled kill — said once the plant is
        // seen to go on (a coordinator also ends, with 3, when the plant fails).
        coordinator_down = c;
        coordinator_down_at = std::chrono::steady_clock::now();
      } else if (plant_code < 0 && !clean) {
        failures.push_back(c);  // before the plant finished nobody may fail; 0 means it saw DONE
      }
    }
    if (coordinator_down != nullptr && failures.empty() &&
        std::chrono::steady_clock::now() - coordinator_down_at > std::chrono::milliseconds(500)) {
      clear_progress();
      std::fprintf(stderr, "armada run: warning: coordinator (pid %d) %s; the run goes on without it\n",
                   coordinator_down->pid, describe_exit(coordinator_down->status).c_str());
      coordinator_down = nullptr;
    }
    if (!failures.empty()) {
      clear_progress();
      if (coordinator_down != nullptr) failures.push_back(coordinator_down);
      // One failure usually brings others (agents stop when the plant fails, the plant when an
      // agent is silent): wait a moment for them, then name the plant's if it failed, since the
      // others follow from it, else the first.
      const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(1500);
      const auto plant_failed = [&] {
        return std::any_of(failures.begin(), failures.end(), [](const Child* c) { return c->name == "plant"; });
      };
      while (!plant_failed() && supervisor.any_running() && std::chrono::steady_clock::now() < until) {
        (void)supervisor.wait_event(std::chrono::milliseconds(50));
        for (Child* c : supervisor.reap()) {
          if (c->name == "plant" || !(WIFEXITED(c->status) && WEXITSTATUS(c->status) == kExitOk)) failures.push_back(c);
        }
      }
      const auto cause = std::find_if(failures.begin(), failures.end(), [](const Child* c) { return c->name == "plant"; });
      const Child* first = cause != failures.end() ? *cause : failures.front();
      std::string others;
      for (const Child* c : failures) {
        if (c != first) others += (others.empty() ? "" : ", ") + c->name;
      }
      std::fprintf(stderr, "armada run: error: %s (pid %d) %s\n%s", first->name.c_str(), first->pid,
                   describe_exit(first->status).c_str(), last_lines(first->log_path, 3).c_str());
      if (!others.empty()) std::fprintf(stderr, "armada run: then also ended: %s\n", others.c_str());
      supervisor.stop_all(std::chrono::seconds(5));
      std::fprintf(stderr, "armada run: stopped every process; logs in %s\n", logs.c_str());
      return kExitRuntime;
    }
    if (plant_code >= 0) {
      clear_progress();
      // The view would serve on; everyone else (the recorder too) ends on the plant's DONE.
      if (Child* view = supervisor.find("view"); view != nullptr && view->running) ::kill(view->pid, SIGTERM);
      // Agents and coordinator end themselves on the plant's DONE; give them a moment.
      const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
      while (supervisor.any_running() && std::chrono::steady_clock::now() < until) {
        (void)supervisor.wait_event(std::chrono::milliseconds(50));
        for (Child* c : supervisor.reap()) {
          if (!(WIFEXITED(c->status) && WEXITSTATUS(c->status) == kExitOk)) {
            std::fprintf(stderr, "armada run: warning: %s %s after the run\n", c->name.c_str(),
                         describe_exit(c->status).c_str());
          }
        }
      }
      supervisor.stop_all(std::chrono::seconds(3));
      break;
    }
  }

  std::ifstream in(o.out_dir + "/summary.json");
  std::stringstream text;
  text << in.rdbuf();
  record::RunSummary summary;
  if (!google::protobuf::util::JsonStringToMessage(text.str(), &summary).ok()) {
    std::fprintf(stderr, "armada run: error: the plant wrote no readable %s/summary.json\n", o.out_dir.c_str());
    return kExitRuntime;
  }
  merge_link_reports(summary, scenario, links);
  for (const auto& e : events.process_events()) *summary.add_process_events() = e;
  io::write_text_file(o.out_dir + "/summary.json", io::to_json(summary));
  if (!o.quiet) {
    std::printf("%s", io::describe(summary).c_str());
    std::printf("  wrote %s/summary.json and %s/trajectory.csv%s\n", o.out_dir.c_str(), o.out_dir.c_str(),
                o.record ? (" and " + o.out_dir + "/record.mcap").c_str() : "");
  }
  return plant_code;
}

}  // namespace armada::tools
