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
//
// This file is the wiring; the decisions (refusals, each child's arguments, supervision, the
// fault schedule, merging the agents' reports) are in runtime/launch/ (plan, supervise, process_faults, link_reports), tested there.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include "armada/dds/dds.hpp"
#include "armada/core/closed_loop.hpp"
#include "armada/io/files.hpp"
#include "armada/io/scenario.hpp"
#include "armada/io/summary.hpp"
#include "armada/runtime/launch/link_reports.hpp"
#include "armada/runtime/launch/plan.hpp"
#include "armada/runtime/launch/process_faults.hpp"
#include "armada/runtime/launch/supervise.hpp"
#include "armada/runtime/observe/tcp_listen.hpp"
#include "armada/runtime/observe/watcher.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/realtime.hpp"
#include "tools/commands.hpp"
#include "tools/run_parts.hpp"

namespace armada::tools {

CLI::App* add_run_command(CLI::App& app, RunOptions& o) {
  CLI::App* run = app.add_subcommand(
      "run", "Run the distributed system: coordinator, plant and one agent process per arm, over DDS, on this host or across hosts (--hosts FILE).");
  runtime::add_run_options(*run, o);
  add_network_options(*run, o.network);
  return run;
}

std::string absolute(const std::string& path) {
  if (!path.empty() && path.front() == '/') return path;
  char cwd[4096];
  if (::getcwd(cwd, sizeof cwd) == nullptr) throw std::runtime_error("cannot read the working directory");
  return std::string(cwd) + "/" + path;
}

namespace {

// Progress on a terminal only (a pipe or a log gets none), from the agents' watch samples over
// DDS: simulated and wall time, ETA, the largest distance error now; 5 times a second.
class ProgressLine {
 public:
  ProgressLine(const io::LoadedScenario& scenario, int domain, double duration_s, std::optional<std::string> dds_config)
      : watcher_(scenario.spec, scenario.proto.name(), domain, std::move(dds_config)), duration_s_(duration_s) {}

  void show() {
    const auto now = std::chrono::steady_clock::now();
    if (now - shown_ < std::chrono::milliseconds(200)) return;
    shown_ = now;
    watcher_.poll();
    const double t = watcher_.t_s();
    if (t <= 0.0) return;  // not stepping yet
    const double wall = std::chrono::duration<double>(now - started_).count();
    // The rate since stepping began (start-up and discovery are not part of what is left).
    if (!first_seen_) first_seen_ = std::make_pair(wall, t);
    const double rate = (t - first_seen_->second) / std::max(1e-9, wall - first_seen_->first);
    const std::optional<double> error = watcher_.max_error_m();
    std::fprintf(stderr, "\r  t = %.1f / %.1f s simulated, %.1f s wall, ETA %s, max |distance error| %s   ", t,
                 duration_s_, wall,
                 rate > 0 ? fmt::format("{:.1f} s", std::max(0.0, duration_s_ - t) / rate).c_str() : "-",
                 error ? fmt::format("{:.3g} m", *error).c_str() : "-");
    shown_any_ = true;
  }

  void clear() {
    if (shown_any_) std::fprintf(stderr, "\r%100s\r", "");
    shown_any_ = false;
  }

 private:
  runtime::Watcher watcher_;
  double duration_s_;
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point shown_ = started_;
  bool shown_any_ = false;
  std::optional<std::pair<double, double>> first_seen_;  // (wall s, simulated s) at the first step seen
};

// The processes' logs on the terminal as they grow: their complete new lines, each prefixed with
// the process (and host). Read between the supervisor's waits, on its thread, so a line never
// lands inside the progress line.
class LogFollower {
 public:
  explicit LogFollower(std::vector<FollowedLog> logs) {
    for (FollowedLog& l : logs) files_.push_back({.log = std::move(l), .offset = 0, .partial = {}});
  }
  [[nodiscard]] std::string pump() {
    std::string out;
    for (File& f : files_) {
      std::ifstream in(f.log.path, std::ios::binary);
      if (!in) continue;
      in.seekg(static_cast<std::streamoff>(f.offset));
      std::string fresh((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      f.offset += fresh.size();
      f.partial += fresh;
      for (std::size_t nl = f.partial.find('\n'); nl != std::string::npos; nl = f.partial.find('\n')) {
        out += "[" + f.log.prefix + "] " + f.partial.substr(0, nl + 1);
        f.partial.erase(0, nl + 1);
      }
    }
    return out;
  }

 private:
  struct File {
    FollowedLog log;
    std::uintmax_t offset;
    std::string partial;
  };
  std::vector<File> files_;
};

}  // namespace

std::vector<FollowedLog> logs_of(const std::vector<runtime::ChildPlan>& plans) {
  std::vector<FollowedLog> out;
  for (const runtime::ChildPlan& p : plans) {
    out.push_back({.prefix = p.host.empty() ? p.name : p.host + " " + p.name, .path = p.spec.log_path});
  }
  return out;
}

PreparedRun prepare_run(const RunOptions& o) {
  // Refuse bad input before starting or writing anything.
  PreparedRun p{.scenario = io::load_scenario(o.scenario_path), .as_run = {}, .scenario_path = {}, .overridden_text = {}};
  // With command-line network options every process reads the same file: the scenario with them,
  // written to OUT once every check has passed.
  if (o.network.any()) p.scenario = io::with_overrides(p.scenario, o.network, &p.overridden_text);
  // The processes read the scenario from its file; one that is not a regular file (a pipe,
  // /dev/stdin) could be read only once, so they read the copy kept in OUT (prepare_out_dir).
  const bool regular = std::filesystem::is_regular_file(o.scenario_path);
  p.scenario_path = o.network.any() || !regular ? o.out_dir + "/scenario.txtpb" : o.scenario_path;
  // The plant runs the file for --duration; the scenario with that duration is checked here (a
  // schedule change or a fault after the new end is refused, as in the file), not by the plant later.
  p.as_run = o.shared.duration_s ? io::with_duration(p.scenario, *o.shared.duration_s) : p.scenario;
  for (const std::string& w : p.as_run.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  io::check_run_length(p.as_run.spec, runtime::options::kCsvEvery.of(o.shared));
  runtime::check_run(o, p.as_run.spec);
  // Found here, not as the view's exit after the plant has started (which read as the plant's failure).
  if (o.view) {
    if (const std::optional<std::string> problem = runtime::tcp_listen_problem("127.0.0.1", o.view_port)) {
      throw BadInput("--view-port " + std::to_string(o.view_port) + ": " + *problem);
    }
  }
  return p;
}

runtime::DomainLease lease_domain(const RunOptions& o) {
  // An explicit domain is leased too: a second run on it is refused at once, not let in to
  // destroy the first (and automatic choices skip it). One expression: a lease is not copied.
  return o.shared.domain_id ? runtime::DomainLease(*o.shared.domain_id, runtime::DomainLease::Exactly{})
                     : runtime::DomainLease(1 + static_cast<int>(::getpid() % 200));
}

void warn_of_domain_ports(int domain) {
  if (!runtime::domain_ports_clear_of_ephemeral_range(domain)) {
    std::fprintf(stderr, "warning: %s\n", runtime::domain_ports_conflict(domain).c_str());
  }
}

void prepare_out_dir(const RunOptions& o, const PreparedRun& p) {
  io::ensure_directory(o.out_dir);  // named as given when it cannot be made
  // The run directory keeps the scenario it ran (armada report reads it); never over the given file.
  io::keep_scenario_copy(o.out_dir, o.scenario_path, o.network.any() ? p.overridden_text : io::scenario_text(p.scenario),
                         o.network.any());
  io::ensure_directory(o.out_dir + "/logs");
  io::ensure_directory(o.out_dir + "/links");
  // Nothing of an earlier run in the same --out may pass for this one's.
  io::clear_earlier_outputs(o.out_dir);
  for (const auto& entry : std::filesystem::directory_iterator(o.out_dir + "/links")) {
    if (entry.path().extension() == ".json") std::filesystem::remove(entry.path());
  }
}

sigset_t block_run_signals() {
  sigset_t blocked;
  sigemptyset(&blocked);
  for (const int sig : {SIGINT, SIGTERM, SIGCHLD, SIGHUP}) sigaddset(&blocked, sig);
  ::sigprocmask(SIG_BLOCK, &blocked, nullptr);
  return blocked;
}

// Returns the DDS configuration overlay for the launcher's own participants (its progress line,
// its plant clock): the scheduling it took, empty when it took none.
std::string apply_launcher_scheduling(const RunOptions& o) {
  // Real-time scheduling: the children apply it; whether it will be refused is said once here.
  runtime::CommonOptions as_child;
  as_child.shared = o.shared;
  const int rt_priority = runtime::effective_rt_priority(as_child);
  if (rt_priority <= 0) return {};
  const bool lockstep = as_child.mode() == runtime::Mode::kLockstep;
  if (const auto refusal = runtime::realtime_refusal(rt_priority)) {
    if (!o.quiet) {
      std::fprintf(stderr, "armada run: %s: the plant and agents run at normal priority%s\n", refusal->c_str(),
                   lockstep ? " (lockstep keeps its result, only slower)" : "");
    }
  } else if (lockstep) {
    // This process carries out the scenario's faults when the plant's heartbeat reaches their
    // time; below a lockstep loop at SCHED_FIFO it waited for a CPU while the loop ran on, and
    // a kill due at 3.0 s landed at 3.45 s. It mostly sleeps; its children start at normal
    // scheduling (start_child) and take their own. In real time the loop keeps its wall-clock
    // pace whatever this process does, and the loop's threads must not share their priority
    // with its progress line, so there it stays at normal priority.
    return runtime::apply_scheduling({.priority = rt_priority, .cpus = {}, .lock_memory = false}).dds_overlay;
  }
  return {};
}

runtime::SupervisionEnd supervise_run(const RunOptions& o, const io::LoadedScenario& scenario, int domain,
                                      runtime::Supervisor& supervisor, bool follow_dds, const std::string& dds_overlay,
                                      record::RunSummary& events,
                                      const std::string& logs_dir, std::vector<FollowedLog> follow) {
  std::optional<LogFollower> follower;
  if (!follow.empty()) follower.emplace(std::move(follow));
  std::optional<runtime::PlantClock> plant_clock;
  std::optional<runtime::FaultSchedule> faults;
  if (!scenario.spec.faults.processes.empty()) faults.emplace(scenario.spec.faults.processes);
  // The plant's time: for the scheduled faults, and to say when a respawned process died.
  const bool respawn = o.respawn || !o.respawn_roles.empty();
  if ((faults || respawn) && follow_dds) plant_clock.emplace(scenario.spec, domain, dds::default_config(dds_overlay));
  const auto started = std::chrono::steady_clock::now();
  std::optional<ProgressLine> progress;
  if (follow_dds && !o.quiet && ::isatty(STDERR_FILENO) == 1) {
    progress.emplace(scenario, domain, o.shared.duration_s.value_or(scenario.spec.duration_s), dds::default_config(dds_overlay));
  }
  const auto print_logs = [&] {
    if (!follower) return;
    const std::string lines = follower->pump();
    if (lines.empty()) return;
    if (progress) progress->clear();
    std::fputs(lines.c_str(), stderr);
  };
  runtime::SupervisionEnd end = runtime::supervise(
      supervisor,
      {.poll = faults ? runtime::kFaultPoll : std::chrono::milliseconds(progress || follower ? 50 : 200),
       .before_wait =
           [&] {
             print_logs();
             if (progress) progress->show();
           },
       .after_wait =
           [&] {
             if (!plant_clock) return;
             const double t_s = plant_clock->poll();  // kept fresh for a respawned process's death too
             if (!faults) return;
             runtime::carry_out(faults->due(t_s, std::chrono::steady_clock::now(),
                                            [&](const std::string& name) -> std::optional<bool> {
                                              const runtime::Child* c = supervisor.find(name);
                                              return c ? std::optional<bool>(c->running) : std::nullopt;
                                            }),
                                t_s, supervisor, events);
           },
       .before_message =
           [&] {
             if (progress) progress->clear();
             print_logs();  // what led to the message, before it
           },
       .logs_dir = logs_dir,
       .respawn = {.enabled = respawn,
                   .roles = o.respawn ? std::set<std::string>{} : o.respawn_roles,
                   .delay = std::chrono::milliseconds(static_cast<long>(o.respawn_delay_s * 1000)),
                   .limit = o.respawn_limit,
                   .window = std::chrono::milliseconds(static_cast<long>(o.respawn_window_s * 1000))},
       .on_death =
           [&](const runtime::Child& child, const std::string& cause) {
             const double t_s = plant_clock ? plant_clock->poll() : 0.0;
             record::Restart* r = events.add_restarts();
             r->set_process(child.name);
             r->set_cause(cause);
             r->set_t_s(t_s);
             r->set_step(static_cast<std::uint64_t>(std::llround(t_s / scenario.spec.control_period_s)));
             r->set_wall_s(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
             r->set_restarted_after_s(o.respawn_delay_s);
             record::ProcessEvent* e = events.add_process_events();
             e->set_process(child.name);
             e->set_event("died (" + cause + "), started again (--respawn)");
             e->set_t_s(t_s);
           }});
  print_logs();
  return end;
}

int finish_run(const RunOptions& o, const io::LoadedScenario& scenario, const record::RunSummary& events,
               const std::vector<record::HostClock>& hosts, const runtime::SupervisionEnd& end) {
  std::optional<record::RunSummary> read = io::read_summary(o.out_dir);
  if (!read) {
    std::fprintf(stderr, "armada run: error: the plant wrote no readable %s/summary.json\n", o.out_dir.c_str());
    return kExitRuntime;
  }
  record::RunSummary& summary = *read;
  runtime::merge_link_reports(summary, scenario.spec, o.out_dir + "/links");
  io::judge_links_again(summary);
  // A lockstep run is sim's step for step, so its verdict is confirmed here as sim's is: by
  // rerunning (docs/verdicts.md), after the run rather than in the plant, whose DONE the others
  // have acted on. A run that is not sim's (an agent restarted with messages in flight) is not.
  const std::string& verdict = summary.verdict();
  if (!o.realtime() && verdict != "converged" && verdict != "no-data" && verdict != "held") {
    const core::RunStats stats = core::simulate(scenario.spec);
    if (stats.steps == static_cast<std::int64_t>(summary.steps()) && stats.max_distance_error_m == summary.max_distance_error_m()) {
      io::confirm_verdict(summary, scenario, stats);
    } else {
      summary.set_verdict_check("not confirmed (this run is not sim's, which the reruns repeat)");
    }
  }
  for (const auto& e : events.process_events()) *summary.add_process_events() = e;
  for (const auto& r : events.restarts()) *summary.add_restarts() = r;
  for (const auto& h : hosts) *summary.add_hosts() = h;
  // An observer's end took nothing from the run, but the summary says what is missing.
  for (const std::string& lost : end.observers_lost) {
    summary.add_verdict_warnings(lost + " before the run ended" +
                                 (lost.rfind("recorder", 0) == 0 ? ": the record holds only what it wrote until then" : ""));
  }
  io::write_text_file(o.out_dir + "/summary.json", io::to_json(summary));
  const std::string record = o.out_dir + "/record.mcap";
  const bool record_whole = o.record && !end.recorder_lost && std::filesystem::exists(record);
  if (!o.quiet) {
    std::printf("%s", io::describe(summary).c_str());
    std::printf("  wrote %s/summary.json and %s/trajectory.csv%s\n", o.out_dir.c_str(), o.out_dir.c_str(),
                record_whole ? (" and " + record).c_str() : "");
  }
  if (o.record && !record_whole) {
    // As armada sim --record does: an output asked for and not written is a failure of the run's.
    std::fflush(stdout);
    std::fprintf(stderr, "armada run: error: no complete record: %s\n",
                 end.recorder_lost ? "the recorder ended before the run did (see its log)"
                                   : ("the recorder wrote no " + record + " (see its log)").c_str());
    return kExitRuntime;
  }
  return end.code;
}

int run_distributed(const RunOptions& o) {
  if (!o.hosts_path.empty()) return run_across_hosts(o);
  const PreparedRun prepared = prepare_run(o);
  const io::LoadedScenario& scenario = prepared.scenario;
  const runtime::DomainLease lease = lease_domain(o);
  warn_of_domain_ports(lease.domain_id());
  runtime::RunLayout layout{.bin_dir = runtime::executable_dir(),
                            .scenario_path = prepared.scenario_path,
                            .out_dir = o.out_dir,
                            .logs_dir = o.out_dir + "/logs",
                            .links_dir = o.out_dir + "/links",
                            .domain = lease.domain_id(),
                            .security_dir = o.security_dir.empty() ? "" : absolute(o.security_dir),
                            .profile = o.security_dir.empty() ? "" : absolute(o.out_dir) + "/cyclonedds-loopback.xml"};
  prepare_out_dir(o, prepared);
  const sigset_t blocked = block_run_signals();
  const std::string dds_overlay = apply_launcher_scheduling(o);
  if (!layout.profile.empty()) io::write_text_file(layout.profile, dds::loopback_config());
  std::vector<runtime::ChildPlan> plans = runtime::plan_children(o, scenario.spec, layout);
  runtime::Supervisor supervisor(blocked);
  for (const runtime::ChildPlan& plan : plans) supervisor.spawn(plan);
  if (!o.quiet) {
    std::printf("armada run: %s, %s mode, DDS domain %d (loopback), %zu agents; logs in %s\n",
                scenario.proto.name().c_str(), o.mode().c_str(), layout.domain, scenario.spec.arms.size(),
                layout.logs_dir.c_str());
    if (o.view) std::printf("armada run: live view at http://127.0.0.1:%d/\n", o.view_port);
    std::fflush(stdout);
  }
  record::RunSummary events;  // process events, merged into the summary at the end
  const runtime::SupervisionEnd end = supervise_run(o, scenario, layout.domain, supervisor, true, dds_overlay, events, layout.logs_dir,
                                                    o.follow_logs && !o.quiet ? logs_of(plans) : std::vector<FollowedLog>{});
  if (!end.plant_finished) return end.code;
  return finish_run(o, scenario, events, {}, end);
}

}  // namespace armada::tools
