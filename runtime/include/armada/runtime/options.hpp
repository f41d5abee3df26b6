// Options a parent passes on to its children (armada run → plant, agents, coordinator,
// observers): each one's name, default, help and check, defined here once.
//
//   child:   options::kLatePolicy.add_to(app, late_policy);     // value = the default, shown
//   parent:  options::kCommandDeadline.add_to(*run, deadline);  // std::optional: unset unless given
//   argv:    options::kCommandDeadline.arg(deadline)            // {"--command-deadline", "0.6"}, {} if unset
//
// Numbers go on a child's command line in their shortest exact form (core::format_exact), so
// the child reads back the very double the parent holds ("5e-07", not to_string's "0.000000").
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <CLI/CLI.hpp>

#include "armada/runtime/domain_lease.hpp"

namespace armada::runtime::options {

// A number's check, refusing with messages as runtime::number_* do ("2 is not in [0.05, 0.95]").
struct Bounds {
  enum class Kind { kAtLeast, kAbove, kIn, kAboveAtMost };  // kIn: [low, high]; kAboveAtMost: (low, high]
  Kind kind = Kind::kAtLeast;
  double low = 0.0;
  double high = 0.0;  // kIn and kAboveAtMost only
};
[[nodiscard]] CLI::Validator validator(const Bounds& bounds);

// The text a child parses back to the same value.
[[nodiscard]] std::string to_arg(double value);
[[nodiscard]] std::string to_arg(int value);

template <typename T>
struct Number {
  std::string_view name;  // "--start-timeout"
  T default_value;
  bool show_default;  // false where the default is a sentinel the help explains (--rt-priority -1)
  Bounds bounds;
  std::string_view help;

  // The value starts at the default.
  CLI::Option* add_to(CLI::App& app, T& value) const {
    value = default_value;
    CLI::Option* option = app.add_option(std::string(name), value, std::string(help))->check(validator(bounds));
    return show_default ? option->capture_default_str() : option;
  }
  // Unset unless given: a parent passes it on only then, and the child's default applies.
  CLI::Option* add_to(CLI::App& app, std::optional<T>& value) const {
    return app.add_option(std::string(name), value, std::string(help))->check(validator(bounds));
  }
  [[nodiscard]] std::vector<std::string> arg(T value) const { return {std::string(name), to_arg(value)}; }
  [[nodiscard]] std::vector<std::string> arg(const std::optional<T>& value) const {
    return value ? arg(*value) : std::vector<std::string>{};
  }
};

template <std::size_t N>
struct Choice {
  std::string_view name;
  std::string_view default_value;
  std::array<std::string_view, N> values;
  std::string_view help;

  // The value starts at the default, shown; anything but one of `values` is refused.
  CLI::Option* add_to(CLI::App& app, std::string& value) const {
    value = std::string(default_value);
    return app.add_option(std::string(name), value, std::string(help))
        ->capture_default_str()
        ->check(CLI::IsMember(std::vector<std::string>(values.begin(), values.end())));
  }
  // Unset unless given: a parent passes it on only then, and the child's default applies.
  CLI::Option* add_to(CLI::App& app, std::optional<std::string>& value) const {
    return app.add_option(std::string(name), value, std::string(help) + " (default " + std::string(default_value) + ")")
        ->check(CLI::IsMember(std::vector<std::string>(values.begin(), values.end())));
  }
  [[nodiscard]] std::vector<std::string> arg(const std::string& value) const { return {std::string(name), value}; }
  [[nodiscard]] std::vector<std::string> arg(const std::optional<std::string>& value) const {
    return value ? arg(*value) : std::vector<std::string>{};
  }
};

inline constexpr Choice<2> kMode{
    .name = "--mode",
    .default_value = "lockstep",
    .values = {"lockstep", "realtime"},
    .help = "lockstep (deterministic, equals armada sim) or realtime (wall-clock ticks)"};

inline constexpr Choice<2> kLatePolicy{
    .name = "--late-policy",
    .default_value = "zero",
    .values = {"hold", "zero"},
    .help = "realtime: torque for an arm whose command is late: hold (the last one) or zero (coast)"};

inline constexpr Number<double> kCommandDeadline{
    .name = "--command-deadline",
    .default_value = 0.6,
    .show_default = true,
    .bounds = {.kind = Bounds::Kind::kIn, .low = 0.05, .high = 0.95},
    .help = "realtime: fraction of a tick the plant waits for commands before holding the last ones"};

inline constexpr Number<double> kNeighbourWait{
    .name = "--neighbour-wait",
    .default_value = 0.0,
    .show_default = true,
    .bounds = {.kind = Bounds::Kind::kIn, .low = 0.0, .high = 1.0},
    .help = "realtime: seconds an agent waits after a joint state for its neighbours' positions of the same "
            "tick before using their latest ones; 0 (default) never waits: the formation loop is slow, a "
            "tick-old neighbour costs little, a late command costs much"};

inline constexpr Number<int> kDomain{
    .name = "--domain",
    .default_value = 0,
    .show_default = true,
    .bounds = {.kind = Bounds::Kind::kIn, .low = 0, .high = kLastDomainId},
    .help = "DDS domain id; runs on different ids never mix"};

inline constexpr Number<int> kRtPriority{
    .name = "--rt-priority",
    .default_value = -1,  // the mode's: runtime::effective_rt_priority
    .show_default = false,
    .bounds = {.kind = Bounds::Kind::kIn, .low = 0, .high = 98},
    .help = "SCHED_FIFO priority of the plant's and agents' step and DDS threads, memory locked; 0 = normal "
            "scheduling; default 50 in realtime (where permitted), 0 in lockstep (40 runs it faster, at the cost of "
            "the host's other work); the recorder takes it in lockstep only"};

inline constexpr Number<double> kStartTimeout{
    .name = "--start-timeout",
    .default_value = 20.0,
    .show_default = true,
    .bounds = {.kind = Bounds::Kind::kAboveAtMost, .low = 0.0, .high = 1e6},  // runtime::kMaxWaitS
    .help = "Seconds the processes wait for each other at start"};

// The plant's run length, which armada run passes on.
inline constexpr Number<double> kDuration{
    .name = "--duration",
    .default_value = 0.0,  // never used: unset means the scenario's
    .show_default = false,
    .bounds = {.kind = Bounds::Kind::kAbove, .low = 0.0},
    .help = "Simulated time in s (default: the scenario's)"};

inline constexpr Number<int> kCsvEvery{
    .name = "--csv-every",
    .default_value = 1,
    .show_default = true,
    .bounds = {.kind = Bounds::Kind::kAbove, .low = 0.0},
    .help = "Write every Nth control step to trajectory.csv"};

}  // namespace armada::runtime::options
