// Scenario files (protobuf text format, idl/scenario.proto) → a validated core::SystemSpec.
// Every problem is reported as one ScenarioError line naming the file and what is wrong.
#pragma once

#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "armada/core/system.hpp"
#include "armada/io/exit_codes.hpp"
#include "scenario.pb.h"

namespace armada::io {

class ScenarioError : public BadInput {
 public:
  using BadInput::BadInput;
};

struct LoadOptions {
  // The numerical reachability search; agents, which need only their own arm, may skip it.
  bool check_reachability = true;
};

struct LoadedScenario {
  std::string path;
  armada::scenario::Scenario proto;
  core::SystemSpec spec;
  std::uint64_t seed = 1;
  std::vector<std::string> warnings;  // not errors, but worth telling the user
};

// Command-line changes to a scenario's network defaults, for quick studies without editing files.
struct NetworkOverrides {
  // By the name of a row of io/parameters.hpp ("neighbour_delay_s"); the command line sets the
  // rows that have a flag.
  std::map<std::string, double, std::less<>> values;
  std::optional<std::uint64_t> seed;

  [[nodiscard]] bool any() const;
};

// The scenario with the overrides applied through their rows, validated again; its text is in `text`.
[[nodiscard]] LoadedScenario with_overrides(const LoadedScenario& scenario, const NetworkOverrides& overrides,
                                            std::string* text = nullptr);

// The scenario run for `duration_s` instead of its own duration, validated again (a schedule
// change or a process fault after the new end is refused as in the file); its text in `text`.
[[nodiscard]] LoadedScenario with_duration(const LoadedScenario& scenario, double duration_s, std::string* text = nullptr);

// Parses protobuf text format into `message`; the first error as "line L:C: what", or nothing.
[[nodiscard]] std::optional<std::string> parse_text_format(std::string_view text, google::protobuf::Message& message);
// A scenario or sweep file's text (`what` names it in errors): refused when it is a directory,
// cannot be opened or is larger than kMaxScenarioBytes.
[[nodiscard]] std::string read_input_file(const std::string& path, std::string_view what);

// Limits on what a scenario may ask for, so a typo cannot fill the disk or the memory.
inline constexpr std::size_t kMaxScenarioBytes = 16u << 20;  // a 1000-arm scenario is ~150 kB
inline constexpr double kMaxSteps = 1e8;                     // 27.8 h at 1 kHz
inline constexpr double kMaxTrajectoryArmRows = 2e7;         // ≈ 2 GB of trajectory.csv
inline constexpr std::uint32_t kMaxSubsteps = 10000;
// The control period: 1 µs to 1 s. Shorter, step counts and nanosecond clocks overflow before
// anything is learnt; longer, a torque held that long no longer controls a manipulator.
inline constexpr double kMinControlPeriodS = 1e-6;
inline constexpr double kMaxControlPeriodS = 1.0;

// Why a run of this length (after a --duration) cannot be meant, or nothing: a duration that is
// not finite and > 0, shorter than one control period, more than kMaxSteps steps, or (csv_every > 0) a trajectory.csv of more than
// kMaxTrajectoryArmRows arm-rows.
[[nodiscard]] std::optional<std::string> run_length_problem(const core::SystemSpec& spec, int csv_every);
// The same as a ScenarioError (exit 2).
void check_run_length(const core::SystemSpec& spec, int csv_every);

// The scenario as protobuf text, as a run directory keeps it (scenario.txtpb): what the run
// used, command-line network options included, so `armada report` and reruns need nothing else.
[[nodiscard]] std::string scenario_text(const LoadedScenario& scenario);

[[nodiscard]] LoadedScenario load_scenario(const std::string& path, const LoadOptions& options = {});
// Same, from text already in memory (`origin` names it in messages).
[[nodiscard]] LoadedScenario parse_scenario(const std::string& text, const std::string& origin,
                                            const LoadOptions& options = {});

// The paper's link parameters (Section V), used where a scenario leaves a field unset.
[[nodiscard]] core::LinkParams paper_link1();
[[nodiscard]] core::LinkParams paper_link2();

[[nodiscard]] const char* actuation_label(core::Actuation actuation);  // "FA" / "PA"

}  // namespace armada::io
