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
// fault schedule, merging the agents' reports) are in runtime/launcher.hpp, tested there.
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
#include "armada/io/record.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/domain_lease.hpp"
#include "armada/runtime/launcher.hpp"
#include "armada/runtime/process.hpp"
#include "armada/runtime/realtime.hpp"
#include "armada/runtime/tcp_listen.hpp"
#include "armada/runtime/watcher.hpp"
#include "tools/commands.hpp"

namespace armada::tools {

CLI::App* add_run_command(CLI::App& app, RunOptions& o) {
  CLI::App* run = app.add_subcommand(
      "run", "Run the distributed system on this host: coordinator, plant and one agent process per arm, over DDS.");
  runtime::add_run_options(*run, o);
  add_network_options(*run, o.network);
  return run;
}

namespace {

std::string absolute(const std::string& path) {
  if (!path.empty() && path.front() == '/') return path;
  char cwd[4096];
  if (::getcwd(cwd, sizeof cwd) == nullptr) throw std::runtime_error("cannot read the working directory");
  return std::string(cwd) + "/" + path;
}

// Progress on a terminal only (a pipe or a log gets none), from the agents' watch samples over
// DDS: simulated and wall time, ETA, the largest distance error now; 5 times a second.
class ProgressLine {
 public:
  ProgressLine(const io::LoadedScenario& scenario, int domain, double duration_s)
      : watcher_(scenario.spec, scenario.proto.name(), domain), duration_s_(duration_s) {}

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

}  // namespace

int run_distributed(const RunOptions& o) {
  // Refuse bad input before starting anything.
  // Refuse bad input before starting or writing anything.
  io::LoadedScenario scenario = io::load_scenario(o.scenario_path);
  // With command-line network options every process reads the same file: the scenario with them,
  // written to OUT once every check has passed.
  std::string overridden_text;
  if (o.network.any()) scenario = io::with_overrides(scenario, o.network, &overridden_text);
  const std::string scenario_path = o.network.any() ? o.out_dir + "/scenario.txtpb" : o.scenario_path;
  // The plant runs the file for --duration; the scenario with that duration is checked here (a
  // schedule change or a fault after the new end is refused, as in the file), not by the plant later.
  const io::LoadedScenario as_run = o.duration_s ? io::with_duration(scenario, *o.duration_s) : scenario;
  for (const std::string& w : as_run.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  io::check_run_length(as_run.spec, o.csv_every);
  runtime::check_run(o, as_run.spec);
  // Found here, not as the view's exit after the plant has started (which read as the plant's failure).
  if (o.view) {
    if (const std::optional<std::string> problem = runtime::tcp_listen_problem("127.0.0.1", o.view_port)) {
      throw BadInput("--view-port " + std::to_string(o.view_port) + ": " + *problem);
    }
  }
  // An explicit domain is leased too: a second run on it is refused at once, not let in to
  // destroy the first (and automatic choices skip it).
  const runtime::DomainLease lease = o.domain_id ? runtime::DomainLease(*o.domain_id, runtime::DomainLease::Exactly{})
                                                 : runtime::DomainLease(1 + static_cast<int>(::getpid() % 200));
  if (!runtime::domain_ports_clear_of_ephemeral_range(lease.domain_id())) {
    std::fprintf(stderr, "warning: %s\n", runtime::domain_ports_conflict(lease.domain_id()).c_str());
  }
  runtime::RunLayout layout{.bin_dir = runtime::executable_dir(),
                            .scenario_path = scenario_path,
                            .out_dir = o.out_dir,
                            .logs_dir = o.out_dir + "/logs",
                            .links_dir = o.out_dir + "/links",
                            .domain = lease.domain_id(),
                            .security_dir = o.security_dir.empty() ? "" : absolute(o.security_dir),
                            .profile = o.security_dir.empty() ? "" : absolute(o.out_dir) + "/cyclonedds-loopback.xml"};
  io::ensure_directory(o.out_dir);  // named as given when it cannot be made
  // The run directory keeps the scenario it ran (armada report reads it); never over the given file.
  io::keep_scenario_copy(o.out_dir, o.scenario_path, o.network.any() ? overridden_text : io::scenario_text(scenario),
                         o.network.any());
  io::ensure_directory(layout.logs_dir);
  io::ensure_directory(layout.links_dir);
  // Nothing of an earlier run in the same --out may pass for this one's.
  std::remove((o.out_dir + "/summary.json").c_str());
  std::remove((o.out_dir + "/record.mcap").c_str());
  for (const auto& entry : std::filesystem::directory_iterator(layout.links_dir)) {
    if (entry.path().extension() == ".json") std::filesystem::remove(entry.path());
  }

  sigset_t blocked;
  sigemptyset(&blocked);
  for (const int sig : {SIGINT, SIGTERM, SIGCHLD, SIGHUP}) sigaddset(&blocked, sig);
  ::sigprocmask(SIG_BLOCK, &blocked, nullptr);

  // Real-time scheduling: the children apply it; whether it will be refused is said once here.
  runtime::CommonOptions as_child;
  as_child.mode_name = o.mode;
  as_child.rt_priority = o.rt_priority;
  const int rt_priority = runtime::effective_rt_priority(as_child);
  if (rt_priority > 0) {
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
      (void)runtime::apply_scheduling({.priority = rt_priority, .cpus = {}, .lock_memory = false});
    }
  }
  if (!layout.profile.empty()) io::write_text_file(layout.profile, dds::loopback_config());
  std::vector<runtime::ChildPlan> plans = runtime::plan_children(o, scenario.spec, layout);
  runtime::Supervisor supervisor(blocked);
  for (runtime::ChildPlan& plan : plans) supervisor.spawn(std::move(plan));

  std::optional<runtime::PlantClock> plant_clock;
  std::optional<runtime::FaultSchedule> faults;
  if (!scenario.spec.faults.processes.empty()) {
    plant_clock.emplace(scenario.spec, layout.domain);
    faults.emplace(scenario.spec.faults.processes);
  }
  record::RunSummary events;  // process events, merged into the summary at the end
  if (!o.quiet) {
    std::printf("armada run: %s, %s mode, DDS domain %d (loopback), %zu agents; logs in %s\n",
                scenario.proto.name().c_str(), o.mode.c_str(), layout.domain, scenario.spec.arms.size(),
                layout.logs_dir.c_str());
    if (o.view) std::printf("armada run: live view at http://127.0.0.1:%d/\n", o.view_port);
    std::fflush(stdout);
  }
  std::optional<ProgressLine> progress;
  if (!o.quiet && ::isatty(STDERR_FILENO) == 1) {
    progress.emplace(scenario, layout.domain, o.duration_s.value_or(scenario.spec.duration_s));
  }

  const runtime::SupervisionEnd end = runtime::supervise(
      supervisor,
      {.poll = faults ? runtime::kFaultPoll : std::chrono::milliseconds(progress ? 50 : 200),
       .before_wait = [&] { if (progress) progress->show(); },
       .after_wait =
           [&] {
             if (!faults) return;
             const double t_s = plant_clock->poll();
             runtime::carry_out(faults->due(t_s, std::chrono::steady_clock::now(),
                                            [&](const std::string& name) -> std::optional<bool> {
                                              const runtime::Child* c = supervisor.find(name);
                                              return c ? std::optional<bool>(c->running) : std::nullopt;
                                            }),
                                t_s, supervisor, events);
           },
       .before_message = [&] { if (progress) progress->clear(); },
       .logs_dir = layout.logs_dir});
  if (!end.plant_finished) return end.code;

  std::optional<record::RunSummary> read = io::read_summary(o.out_dir);
  if (!read) {
    std::fprintf(stderr, "armada run: error: the plant wrote no readable %s/summary.json\n", o.out_dir.c_str());
    return kExitRuntime;
  }
  record::RunSummary& summary = *read;
  runtime::merge_link_reports(summary, scenario.spec, layout.links_dir);
  io::judge_links_again(summary);
  for (const auto& e : events.process_events()) *summary.add_process_events() = e;
  io::write_text_file(o.out_dir + "/summary.json", io::to_json(summary));
  if (!o.quiet) {
    std::printf("%s", io::describe(summary).c_str());
    std::printf("  wrote %s/summary.json and %s/trajectory.csv%s\n", o.out_dir.c_str(), o.out_dir.c_str(),
                o.record ? (" and " + o.out_dir + "/record.mcap").c_str() : "");
  }
  return end.code;
}

}  // namespace armada::tools
