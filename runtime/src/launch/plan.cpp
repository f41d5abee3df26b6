#include "armada/runtime/launch/plan.hpp"

#include <fstream>

#include "armada/core/format.hpp"
#include "armada/runtime/shared/process.hpp"

namespace armada::runtime {

namespace {

void append(std::vector<std::string>& args, const std::vector<std::string>& more) {
  args.insert(args.end(), more.begin(), more.end());
}

}  // namespace

void add_run_options(CLI::App& run, RunOptions& o) {
  run.add_option("scenario", o.scenario_path, "Scenario file (protobuf text format)")->required();
  run.add_option("--out", o.out_dir, "Directory for summary.json, trajectory.csv and logs/")->capture_default_str();
  // An option only a child takes (the plant's --step-timeout) is refused by name, not ignored.
  const std::vector<const CLI::Option*> refused = options::add_to(run, o.shared, options::kLauncher);
  run.parse_complete_callback([refused] { options::refuse_given(refused, "armada run"); });
  run.add_flag("--quiet", o.quiet, "Print only errors");
  CLI::Option* respawn = run.add_flag(
      "--respawn", o.respawn,
      "Start a process other than the plant again when it ends before the run does (docs/operations.md)");
  run.add_flag("--no-checkpoint", o.no_checkpoint,
               "The plant writes no checkpoint (OUT/plant.journal), so --respawn does not start it again; only to "
               "measure what the checkpoint costs");
  run.add_option("--respawn-delay", o.respawn_delay_s, "With --respawn: seconds before a start again")
      ->capture_default_str()->check(number_in(0, 60))->needs(respawn);
  run.add_option("--respawn-limit", o.respawn_limit,
                 "With --respawn: the most starts again of one process within --respawn-window; past it the run ends")
      ->capture_default_str()->check(number_in(1, 1000))->needs(respawn);
  run.add_option("--respawn-window", o.respawn_window_s, "With --respawn: the window of --respawn-limit, s")
      ->capture_default_str()->check(number_above_at_most(0, 3600))->needs(respawn);
  run.add_flag("--follow-logs", o.follow_logs,
               "Also print every process's log lines as they come, prefixed with its name (always so with --hosts, "
               "unless --quiet)");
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
  CLI::Option* hosts = run.add_option("--hosts", o.hosts_path,
                                      "Run across hosts over ssh: the hosts file (idl/hosts.proto) placing every "
                                      "process; docs/multi-host.md");
  run.add_flag("--copy-binaries", o.copy_binaries,
               "With --hosts: copy this build's binaries into each host's run directory instead of using bin_dir")
      ->needs(hosts);
  run.add_flag("--keep-remote", o.keep_remote, "With --hosts: leave each host's run directory in place afterwards")
      ->needs(hosts);
  run.add_option("--max-clock-offset", o.max_clock_offset_s,
                 "With --hosts in real time: refuse a host whose clock is further off than this, s (default: one "
                 "control period; a tenth of it warns)")
      ->check(number_above(0))
      ->needs(hosts);
}

void check_run(const RunOptions& o, const core::SystemSpec& spec) {
  if (const auto wrong = options::wrong_mode_option(o.shared)) throw BadInput(wrong->name + " " + wrong->why);
  if (!o.realtime()) {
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
  options::Values shared = o.shared;
  shared.domain_id = layout.domain;  // the leased one, when none was given
  // Each child: the scenario, the shared options it is given, then its own.
  const auto args_of = [&](options::Process who, const std::vector<std::string>& own) {
    std::vector<std::string> args = {layout.scenario_path};
    append(args, options::args_for(shared, who));
    append(args, own);
    return args;
  };
  const auto child = [&](const std::string& name, const std::string& program, const std::string& log_name,
                         std::vector<std::string> args, std::vector<std::string> env) {
    return ChildPlan{.name = name,
                     .spec = {.binary = layout.bin_dir + "/" + program,
                              .args = std::move(args),
                              .env = std::move(env),
                              .log_path = layout.logs_dir + "/" + log_name + ".log",
                              .append_log = false,
                              .stdin_path = {},
                              .control_socket = false,
                              .stdout_path = {},
                              .own_process_group = true},
                     .host = {},
                     .restart_spec = std::nullopt};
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
  if (o.record) {
    ChildPlan& plan = plans.emplace_back(child("recorder", "armada-recorder", "recorder",
                                               args_of(options::kRecorder, {"--out", layout.out_dir + "/record.mcap"}), {}));
    // Started again (--respawn), it goes on with the record the dead one left.
    plan.restart_spec = plan.spec;
    plan.restart_spec->args.push_back("--continue");
  }
  if (o.view) {
    plans.push_back(child("view", "armada-view", "view", args_of(options::kView, {"--port", std::to_string(o.view_port)}), {}));
  }
  plans.push_back(child("coordinator", "armada-coordinator", "coordinator", args_of(options::kCoordinator, {}),
                        coordinator_env));

  std::vector<std::string> plant = {"--out", layout.out_dir};
  if (o.record) plant.push_back("--wait-for-recorder");
  if (o.no_checkpoint) plant.push_back("--no-checkpoint");
  ChildPlan& plant_plan = plans.emplace_back(child("plant", "armada-plant", "plant", args_of(options::kPlant, plant), plant_env));
  if (!o.no_checkpoint) {
    // Started again (--respawn), it goes on from its checkpoint in the run's directory.
    plant_plan.restart_spec = plant_plan.spec;
    append(plant_plan.restart_spec->args, {"--resume", layout.out_dir});
  }

  for (std::size_t i = 0; i < spec.arms.size(); ++i) {
    const std::string id = std::to_string(spec.arms[i].id);
    plans.push_back(child("agent " + id, "armada-agent", "agent-" + id,
                          args_of(options::kAgent, {"--id", id, "--stats-file", layout.links_dir + "/agent-" + id + ".json"}),
                          agent_env[i]));
  }
  return plans;
}

}  // namespace armada::runtime
