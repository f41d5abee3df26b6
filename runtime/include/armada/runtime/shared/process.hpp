// What armada-plant, armada-agent and armada-coordinator share: options, logging, and a main()
// wrapper that turns exceptions into one error line and an exit code.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "armada/io/exit_codes.hpp"
#include "armada/runtime/shared/checks.hpp"
#include "armada/runtime/shared/mode.hpp"
#include "armada/runtime/shared/options.hpp"

namespace armada::runtime {

// What every process of a run reads: the scenario, its log level and the shared options
// (runtime/shared/options.hpp), with the ones every process uses at hand.
struct CommonOptions {
  std::string scenario_path;
  std::string log_level = "info";
  options::Values shared;
  // Set by process_main after scheduling: what this process's participants add to their DDS
  // configuration (dds::default_config(dds_overlay)); empty: nothing.
  std::string dds_overlay;

  [[nodiscard]] Mode mode() const { return options::mode_of(shared); }
  [[nodiscard]] std::string mode_name() const { return options::kMode.of(shared); }
  [[nodiscard]] int domain_id() const { return options::kDomain.of(shared); }
  [[nodiscard]] double start_timeout_s() const { return options::kStartTimeout.of(shared); }
  // SCHED_FIFO priority; 0 = normal; -1 = the mode's default
  [[nodiscard]] int rt_priority() const { return options::kRtPriority.of(shared); }
  [[nodiscard]] std::string cpu_affinity() const { return options::kCpuAffinity.of(shared); }  // empty: any CPU
};

// The scenario, --log-level and the shared options `who` takes (others refused, naming `program`).
void add_common_options(CLI::App& app, CommonOptions& options, options::Process who, const std::string& program);

// The real-time priority a mode runs at unless told otherwise: real time holds deadlines at
// SCHED_FIFO 50 (ros2_control's default; above the kernel's threaded IRQs' 50 would starve
// them). Lockstep runs at normal priority unless asked: it is CPU-bound (it runs as fast as the
// loop can), and at SCHED_FIFO it takes precedence over all normal work on the host; two such
// runs on 2 CPUs leave it the kernel's 5 % (a coordinator beside them never heard its plant).
// Asked (--rt-priority), it runs faster: each woken thread runs at once instead of waiting for
// the fair scheduler (Case 1 35 %, 32 arms 21 %, docs/performance.md). kSuggestedLockstepPriority
// is the value the docs give: below real time's 50, so it never competes with a real-time run.
inline constexpr int kDefaultRealtimePriority = 50;
inline constexpr int kDefaultLockstepPriority = 0;
inline constexpr int kSuggestedLockstepPriority = 40;
[[nodiscard]] int effective_rt_priority(const CommonOptions& options);

// Applies --rt-priority / --cpu-affinity to this process (before any DDS entity exists) and
// logs what is in force, or in one warning line why real-time scheduling is not. Memory is
// locked with real-time priority only where lock_memory says (the loop's processes: a process
// whose memory grows through a run, the recorder, would fail mid-run at RLIMIT_MEMLOCK).
// Returns the DDS configuration overlay that goes with it (SchedulingResult::dds_overlay).
[[nodiscard]] std::string apply_scheduling(const CommonOptions& options, bool lock_memory = true);

// stderr logger named after the process ("agent 3"); level one of trace..off.
void setup_logging(const std::string& name, const std::string& level);

// Parses (refusing non-finite numbers), then runs body; a BadInput gives exit 2, a failure while running 3.
// The running executable's GNU build id, in hex (empty when it was linked without one). Every
// armada program prints it for `--build-id` alone (run_process), which is how armada run --hosts
// tells that a host has this very build.
[[nodiscard]] std::string build_id();

int run_process(CLI::App& app, int argc, char** argv, const std::string& name_for_errors,
                const std::function<int()>& body);

// A start the operator must fix (e.g. an arm id that already has an agent): exit 2, as every
// BadInput.
}  // namespace armada::runtime
namespace armada::dds {
class ShutdownSignal;
}  // namespace armada::dds
namespace armada::runtime {

// How a process of a run starts: its name in errors and logs, and its place beside the loop.
struct ProcessInfo {
  std::string program;  // in error lines: "armada-plant"
  std::string about;    // the first line of --help
  std::function<std::string()> log_name;  // "plant"; a function, since an agent names its arms
  // The plant and agents take real-time scheduling by default (the mode's priority); every other
  // process runs at normal priority unless --rt-priority says otherwise, so it never competes
  // with the step threads.
  bool in_the_loop = false;
  // The recorder in lockstep: it must take every sample of a run that goes as fast as the loop
  // can, and below the loop's priority it falls behind and loses them (a reliable writer keeps
  // only its last sample), so there it takes the loop's priority. In real time it stays below.
  bool keeps_up_in_lockstep = false;
  // Which process of a run it is: the shared options it takes (runtime/shared/options.hpp).
  options::Process role = options::kPlant;
};

// Whether a process without --rt-priority takes its mode's priority (effective_rt_priority)
// rather than normal scheduling.
[[nodiscard]] bool takes_the_loop_priority(const ProcessInfo& info, Mode mode);

// The whole start of a process's main: the shutdown signal first (its mask must reach
// Cyclone's threads), the common options and then add_options's, parsing (run_process's
// checks), logging, scheduling; then body. Returns the exit code.
int process_main(int argc, char** argv, const ProcessInfo& info, const std::function<void(CLI::App&)>& add_options,
                 const std::function<int(const CommonOptions&, dds::ShutdownSignal&)>& body);

class StartRefused : public BadInput {
 public:
  using BadInput::BadInput;
};

}  // namespace armada::runtime
