#include "armada/runtime/process.hpp"

#include <cstdio>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "armada/dds/dds.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/realtime.hpp"

namespace armada::runtime {

void add_common_options(CLI::App& app, CommonOptions& options) {
  app.add_option("scenario", options.scenario_path, "Scenario file (protobuf text format)")->required();
  app.add_option("--domain", options.domain_id, "DDS domain id; runs on different ids never mix")
      ->capture_default_str()
      ->check(CLI::Range(0, 230));
  app.add_option("--mode", options.mode_name, "lockstep (deterministic) or realtime (wall-clock ticks)")
      ->capture_default_str()
      ->check(CLI::IsMember({"lockstep", "realtime"}));
  app.add_option("--start-timeout", options.start_timeout_s, "Seconds to wait for peers before giving up")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--rt-priority", options.rt_priority,
                 "SCHED_FIFO priority for the step thread and DDS threads, with memory locked; 0 = normal "
                 "scheduling; default 50 in realtime mode (where permitted), 0 in lockstep")
      ->check(CLI::Range(0, 98));
  app.add_option("--cpu-affinity", options.cpu_affinity, "CPUs this process may run on, e.g. 1 or 0-1 (default: any)")
      ->check([](const std::string& text) {
        try {
          (void)parse_cpu_list(text);
          return std::string();
        } catch (const std::invalid_argument& e) {
          return std::string(e.what());
        }
      });
  app.add_option("--log-level", options.log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
}

int effective_rt_priority(const CommonOptions& options) {
  if (options.rt_priority >= 0) return options.rt_priority;
  return options.mode() == Mode::kRealtime ? kDefaultRealtimePriority : 0;
}

void apply_scheduling(const CommonOptions& options) {
  SchedulingRequest request;
  request.priority = effective_rt_priority(options);
  if (!options.cpu_affinity.empty()) request.cpus = parse_cpu_list(options.cpu_affinity);
  const SchedulingResult result = apply_scheduling(request);
  if (!result.problem.empty()) {
    spdlog::warn("{}", result.problem);
  } else if (result.fifo || result.pinned) {
    spdlog::info("scheduling: {}{}", result.describe(),
                 result.fifo ? fmt::format(" (priority {})", request.priority) : std::string());
  }
}

void setup_logging(const std::string& name, const std::string& level) {
  auto logger = spdlog::stderr_color_mt(name);
  logger->set_pattern("[%H:%M:%S.%e] [%n] %^%l%$: %v");
  logger->set_level(spdlog::level::from_str(level));
  spdlog::set_default_logger(logger);
}

int run_process(CLI::App& app, int argc, char** argv, const std::string& name_for_errors,
                const std::function<int()>& body) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitBadInput;
  }
  try {
    return body();
  } catch (const io::ScenarioError& e) {
    std::fprintf(stderr, "%s: error: %s\n", name_for_errors.c_str(), e.what());
    return kExitBadInput;
  } catch (const StartRefused& e) {
    std::fprintf(stderr, "%s: error: %s\n", name_for_errors.c_str(), e.what());
    return kExitBadInput;
  } catch (const dds::DdsError& e) {
    std::fprintf(stderr, "%s: error: DDS: %s\n", name_for_errors.c_str(), e.what());
    return kExitRuntime;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", name_for_errors.c_str(), e.what());
    return kExitRuntime;
  }
}

}  // namespace armada::runtime
