// What armada-plant, armada-agent and armada-coordinator share: options, logging, and a main()
// wrapper that turns exceptions into one error line and an exit code.
#pragma once

#include <functional>
#include <string>

#include <CLI/CLI.hpp>

#include "armada/io/exit_codes.hpp"
#include "armada/runtime/wire.hpp"

namespace armada::runtime {

struct CommonOptions {
  std::string scenario_path;
  int domain_id = 0;
  std::string mode_name = "lockstep";
  double start_timeout_s = 20.0;
  std::string log_level = "info";

  [[nodiscard]] Mode mode() const { return mode_name == "realtime" ? Mode::kRealtime : Mode::kLockstep; }
};

void add_common_options(CLI::App& app, CommonOptions& options);

// stderr logger named after the process ("agent 3"); level one of trace..off.
void setup_logging(const std::string& name, const std::string& level);

// Parses, then runs body; a refused start or bad input gives exit 2, a failure while running 3.
int run_process(CLI::App& app, int argc, char** argv, const std::string& name_for_errors,
                const std::function<int()>& body);

// Thrown for conditions the operator must fix before starting (e.g. an arm id that already has
// an agent); exits with kExitBadInput.
class StartRefused : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace armada::runtime
