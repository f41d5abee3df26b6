// armada: the user's command. `sim` runs the closed loop in one process, `analyze` checks a
// scenario against the paper's assumptions; `run` (the distributed system) is in run.cpp.
// Exit codes: 0 success (sim: converged), 1 ran but did not converge / analysis found problems,
// 2 bad input (scenario, arguments), 3 runtime failure.
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <unistd.h>

#include "armada/core/closed_loop.hpp"
#include "armada/io/analysis_report.hpp"
#include "armada/io/files.hpp"
#include "armada/io/generate.hpp"
#include "armada/io/parameters.hpp"
#include "armada/io/scenario.hpp"
#include "armada/io/summary.hpp"
#include "armada/io/telemetry.hpp"
#include "armada/io/trajectory_csv.hpp"
#include "armada/runtime/launch/child_process.hpp"
#include "armada/runtime/launch/remote.hpp"
#include "armada/runtime/shared/process.hpp"
#include "tools/commands.hpp"
#include "tools/run_parts.hpp"

namespace {

using armada::tools::kExitBadInput;
using armada::tools::kExitNotConverged;
using armada::tools::kExitOk;

int run_sim(const std::string& scenario_path, std::optional<double> duration,
            const std::string& out_dir, int csv_every, bool quiet, bool record,
            const armada::io::NetworkOverrides& network, armada::io::Explain explain) {
  armada::io::LoadedScenario scenario = armada::io::load_scenario(scenario_path);
  const std::string as_given = armada::io::scenario_text(scenario);
  if (network.any()) scenario = armada::io::with_overrides(scenario, network);
  if (duration) scenario = armada::io::with_duration(scenario, *duration);
  for (const std::string& w : scenario.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  if (!scenario.spec.faults.processes.empty()) {
    // In lockstep with ideal links a restarted agent answers the same step with the same
    // numbers, so the simulator's result is what armada run gives with these faults.
    std::fprintf(stderr, "warning: armada sim runs no processes: the %zu process fault(s) apply to armada run only%s\n",
                 scenario.spec.faults.processes.size(),
                 scenario.spec.network.ideal() ? ""
                                               : " (with these link impairments a restarted agent loses what was in "
                                                 "flight to it, so armada run will differ from this)");
  }
  armada::io::check_run_length(scenario.spec, csv_every);
  armada::io::ensure_directory(out_dir);
  const std::string as_run = armada::io::scenario_text(scenario);
  armada::io::keep_scenario_copy(out_dir, scenario_path, as_run, as_run != as_given);
  armada::io::clear_earlier_outputs(out_dir);  // nothing of an earlier run beside this one's files
  armada::io::TrajectoryWriter trajectory(out_dir + "/trajectory.csv", scenario.spec, csv_every);
  std::optional<armada::io::SimRecorder> recorder;
  if (record) recorder.emplace(out_dir + "/record.mcap", scenario.spec);
  // Progress on a terminal only (a pipe or a log gets none): simulated and wall time, ETA and the
  // largest distance error now, at most 5 times a second.
  const bool show_progress = !quiet && ::isatty(STDERR_FILENO) == 1;
  const auto started = std::chrono::steady_clock::now();
  auto shown = started;
  const std::int64_t steps = scenario.spec.step_count();
  const armada::core::RunStats stats =
      armada::core::simulate(scenario.spec, [&](const armada::core::ClosedLoop& loop) {
        const Eigen::VectorXd p = loop.p_world_true();
        trajectory.write(loop.step(), loop.time_s(), loop.states(), loop.tau_applied(), p, loop.formation());
        if (recorder) recorder->observe(loop);
        if (!show_progress || (loop.step() & 0x3ff) != 0) return;
        const auto now = std::chrono::steady_clock::now();
        if (now - shown < std::chrono::milliseconds(200)) return;
        shown = now;
        const double wall = std::chrono::duration<double>(now - started).count();
        const double done = static_cast<double>(loop.step()) / static_cast<double>(std::max<std::int64_t>(1, steps));
        const armada::core::Formation graph(scenario.spec.arm_count(), loop.formation().edges);
        std::fprintf(stderr, "\r  t = %.1f / %.1f s simulated, %.1f s wall, ETA %.1f s, max |distance error| %.3g m   ",
                     loop.time_s(), scenario.spec.duration_s, wall, done > 0 ? wall * (1 - done) / done : 0.0,
                     graph.distance_errors(p).cwiseAbs().maxCoeff());
      });
  if (show_progress) std::fprintf(stderr, "\r%80s\r", "");
  trajectory.finish();
  if (recorder) recorder->finish(stats.duration_s);
  const armada::record::RunSummary summary = armada::io::make_summary(scenario, stats, "sim", explain);
  armada::io::write_text_file(out_dir + "/summary.json", armada::io::to_json(summary));
  if (!quiet) {
    std::printf("%s", armada::io::describe(summary).c_str());
    std::printf("  wrote %s/summary.json and %s/trajectory.csv%s\n", out_dir.c_str(), out_dir.c_str(),
                record ? (" and " + out_dir + "/record.mcap").c_str() : "");
  }
  return summary.converged() ? kExitOk : kExitNotConverged;
}

int run_analyze(const std::string& scenario_path, bool json, const armada::io::DelayOptions& delay) {
  armada::io::LoadOptions options;
  // Analysis reports reachability itself rather than refusing the file for it.
  options.check_reachability = false;
  const armada::io::LoadedScenario scenario = armada::io::load_scenario(scenario_path, options);
  const armada::record::Analysis analysis = armada::io::analyze(scenario, delay);
  if (json) {
    std::printf("%s\n", armada::io::to_json(analysis).c_str());
  } else {
    for (const std::string& w : scenario.warnings) std::printf("warning: %s\n", w.c_str());
    std::printf("%s", armada::io::describe(analysis).c_str());
  }
  return analysis.ok() ? kExitOk : kExitNotConverged;
}

}  // namespace

namespace armada::tools {

void add_network_options(CLI::App& command, io::NetworkOverrides& o) {
  const char* group = "Network (emulated, seeded; replace the scenario's link defaults)";
  for (const io::ScenarioParameter& p : io::scenario_parameters()) {
    if (p.flag.empty()) continue;
    command
        .add_option_function<double>(
            std::string(p.flag), [&o, name = std::string(p.name)](double value) { o.values[name] = value; },
            std::string(p.help))
        ->group(group)
        ->check(std::isinf(p.flag_high) ? armada::runtime::number_at_least(p.flag_low)
                                        : armada::runtime::number_in(p.flag_low, p.flag_high));
  }
  command.add_option("--network-seed", o.seed, "Seed of the link decisions")
      ->group(group)
      ->check(armada::runtime::whole_number_at_least(0));  // an unsigned option would take -1 as 2^64 - 1
}

}  // namespace armada::tools

// Writes a generated scenario once it loads and validates like any other (rigid, reachable,
// clear of singular points), so what it writes is always runnable.
int run_generate(const armada::io::StripOptions& options, const std::string& out_path) {
  std::string text;
  try {
    text = armada::io::strip_scenario_text(options);
  } catch (const std::invalid_argument& e) {
    throw armada::io::ScenarioError(std::string("scenario: ") + e.what());
  }
  (void)armada::io::parse_scenario(text, "the generated scenario");
  if (!out_path.empty()) armada::io::check_output_file(out_path, "--out");
  if (out_path.empty()) {
    std::fputs(text.c_str(), stdout);
  } else {
    armada::io::write_text_file(out_path, text);
    std::fprintf(stderr, "wrote %s (%d arms, %d PA)\n", out_path.c_str(), options.arms, options.passive_active);
  }
  return kExitOk;
}

// `armada view` and `armada record` are processes of their own (DDS participants with their own
// signal handling): the subcommand becomes that program, with the same arguments.
[[noreturn]] void become(const std::string& program, int argc, char** argv) {
  const std::string path = armada::runtime::executable_dir() + "/" + program;
  std::vector<char*> args = {const_cast<char*>(path.c_str())};
  for (int i = 2; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  ::execv(path.c_str(), args.data());
  std::fprintf(stderr, "armada: error: cannot start %s: %s\n", path.c_str(), std::strerror(errno));
  std::exit(armada::tools::kExitRuntime);
}

int main(int argc, char** argv) {
  if (argc >= 2 && std::strcmp(argv[1], "view") == 0) become("armada-view", argc, argv);
  if (argc >= 2 && std::strcmp(argv[1], "record") == 0) become("armada-recorder", argc, argv);
  // The remote side of armada run --hosts (runtime/launch/remote.hpp), started there over ssh.
  if (argc >= 2 && std::strcmp(argv[1], "tether") == 0) return armada::runtime::tether_main(argc - 2, argv + 2);
  if (argc >= 2 && std::strcmp(argv[1], "clock-echo") == 0) return armada::runtime::clock_echo_main();
  CLI::App app{
      "armada: distributed end-effector formation control of mixed fully-actuated and "
      "passive-active two-link manipulators.\nExit codes: 0 ok, 1 not converged / problems "
      "found, 2 bad input, 3 runtime failure."};
  app.require_subcommand(1);

  std::string scenario_path;
  armada::runtime::options::Values sim_lengths;  // --duration and --csv-every, as armada run has them
  std::string out_dir = "out";
  bool quiet = false;
  CLI::App* sim = app.add_subcommand("sim", "Run the whole closed loop in one process (the reference).");
  sim->add_option("scenario", scenario_path, "Scenario file (protobuf text format)")->required();
  armada::runtime::options::kDuration.add_to(*sim, sim_lengths, armada::runtime::options::kLauncher);
  sim->add_option("--out", out_dir, "Directory for summary.json and trajectory.csv")->capture_default_str();
  armada::runtime::options::kCsvEvery.add_to(*sim, sim_lengths, armada::runtime::options::kLauncher);
  sim->add_flag("--quiet", quiet, "Print nothing; rely on the exit code and the files");
  bool record = false;
  sim->add_flag("--record", record,
                "Also write record.mcap: states, commands, positions, formation, status and events "
                "(protobuf channels; Foxglove and PlotJuggler open it)");
  armada::io::NetworkOverrides sim_network;
  armada::tools::add_network_options(*sim, sim_network);
  bool explain_always = false, explain_never = false;
  CLI::Option* explain = sim->add_flag(
      "--explain", explain_always,
      "Confirm the verdict by rerunning in-process even when the run converged: once integrated more finely, once "
      "at a tenth of the period (docs/verdicts.md); by default only a run that did not converge is rerun");
  sim->add_flag("--no-explain", explain_never,
                "Do not rerun a run that did not converge to confirm its verdict (summary.json says it is not confirmed)")
      ->excludes(explain);

  bool json = false;
  CLI::App* analyze = app.add_subcommand("analyze", "Check rigidity, assumptions A1/A2/1, singular points, reachability.");
  analyze->add_option("scenario", scenario_path, "Scenario file")->required();
  analyze->add_flag("--json", json, "Print the report as JSON");
  armada::io::DelayOptions delay;
  CLI::Option* delay_flag = analyze->add_flag("--delay", delay.enabled,
                    "Also: stability of the sampled-data loop linearised at the formation, against the control "
                    "period, plant<->agent delay and neighbour-link delay, with the critical values; and where a run "
                    "really goes: along a run at a tenth of the period, where it settles, and over the equilibrium set "
                    "near there");
  analyze->add_option("--max-neighbour-delay", delay.max_neighbour_delay_steps,
                      "Neighbour-delay search limit, steps (cost grows with its cube)")
      ->capture_default_str()->check(armada::runtime::number_in(1, 1000))
      ->needs(delay_flag);
  analyze->add_option("--motion-points", delay.motion_points,
                      "With --delay: configurations along a run at a tenth of the period where the loop is also "
                      "linearised (0: none)")
      ->capture_default_str()->check(armada::runtime::number_in(0, 100))
      ->needs(delay_flag);
  analyze->add_option("--set-points", delay.set_points,
                      "With --delay: other points of the formation's equilibrium set, near where that run settles, "
                      "where the loop is also linearised (0: none)")
      ->capture_default_str()->check(armada::runtime::number_in(0, 100))
      ->needs(delay_flag);

  armada::io::StripOptions strip;
  std::string scenario_out;
  CLI::App* generate = app.add_subcommand(
      "scenario", "Write a scenario of N arms (K passive-active) whose end-effectors form a triangulated strip.");
  generate->add_option("--arms", strip.arms, "Number of arms N (>= 3)")->capture_default_str();
  generate->add_option("--pa", strip.passive_active, "How many of them are passive-active (spread along the strip)")
      ->capture_default_str();
  generate->add_option("--side", strip.side_m, "Side of the strip's triangles, m")->capture_default_str();
  generate->add_option("--seed", strip.seed, "Seed of the start offsets")
      ->capture_default_str()
      ->check(armada::runtime::whole_number_at_least(0));  // an unsigned option would take -1 as 2^64 - 1
  generate->add_option("--duration", strip.duration_s, "Simulated time, s")->capture_default_str();
  generate->add_option("--out", scenario_out, "File to write (default: standard output)");

  armada::tools::RunOptions run_options;
  CLI::App* run = armada::tools::add_run_command(app, run_options);
  armada::tools::SweepOptions sweep_options;
  CLI::App* sweep = armada::tools::add_sweep_command(app, sweep_options);
  // Listed for --help; main() hands them to their programs before parsing.
  app.add_subcommand("view", "Serve a live view of a run in the browser (armada view SCENARIO --domain D; --help for more)");
  app.add_subcommand("record", "Record a run from DDS into an MCAP file (armada record SCENARIO --domain D --out F)");
  armada::tools::ReportOptions report_options;
  CLI::App* report = armada::tools::add_report_command(app, report_options);
  armada::tools::HostsCheckOptions hosts_options;
  CLI::App* hosts = app.add_subcommand(
      "hosts", "Check a hosts file against a scenario, and that every host is reachable and ready, running nothing.");
  hosts->add_option("hosts_file", hosts_options.hosts_path, "Hosts file (idl/hosts.proto; docs/multi-host.md)")->required();
  hosts->add_option("scenario", hosts_options.scenario_path, "Scenario file")->required();
  CLI::Option* no_ssh = hosts->add_flag("--no-ssh", hosts_options.no_ssh, "Check the files only; contact no host");
  hosts->add_option("--ssh-command", hosts_options.ssh_command_host,
                    "Print the ssh command line armada reaches HOST with (a remote command goes after it), and "
                    "contact nothing")
      ->excludes(no_ssh);
  hosts->add_flag("--copy-binaries", hosts_options.copy_binaries,
                  "The run will copy this build's binaries: do not require them on the hosts");

  // A word that is no command: say so (CLI11 says only that a subcommand is required).
  if (argc >= 2 && argv[1][0] != '-') {
    std::string names;
    bool known = false;
    for (const CLI::App* command : app.get_subcommands([](CLI::App*) { return true; })) {
      known = known || command->get_name() == argv[1];
      names += (names.empty() ? "" : ", ") + command->get_name();
    }
    if (!known) {
      std::fprintf(stderr, "armada: error: unknown command '%s': one of %s (--help lists them)\n", argv[1],
                   names.c_str());
      return kExitBadInput;
    }
  }
  return armada::runtime::run_process(app, argc, argv, "armada", [&] {
    if (sim->parsed()) {
      const armada::io::Explain how = explain_always  ? armada::io::Explain::kAlways
                                      : explain_never ? armada::io::Explain::kOff
                                                      : armada::io::Explain::kOnFailure;
      return run_sim(scenario_path, sim_lengths.duration_s, out_dir, armada::runtime::options::kCsvEvery.of(sim_lengths), quiet,
                     record, sim_network, how);
    }
    if (analyze->parsed()) return run_analyze(scenario_path, json, delay);
    if (run->parsed()) return armada::tools::run_distributed(run_options);
    if (generate->parsed()) return run_generate(strip, scenario_out);
    if (sweep->parsed()) return armada::tools::run_sweep(sweep_options);
    if (report->parsed()) return armada::tools::render_report(report_options);
    if (hosts->parsed()) return armada::tools::check_hosts_file(hosts_options);
    return kExitBadInput;  // require_subcommand(1) makes this unreachable
  });
}
