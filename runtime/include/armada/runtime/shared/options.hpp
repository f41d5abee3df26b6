// The options a run's processes share, each declared once, here: one descriptor per option owns
// its field (in options::Values), default, help, check, which processes take it, which children
// armada run passes it to, the mode it applies to, and how it is written into a child's argv.
//
//   a process:   options::add_to(app, values, options::kPlant)  // every one it takes
//   read:        options::kCommandDeadline.of(values)       // the value given, else the default
//   armada run:  options::add_to(app, values, options::kLauncher)
//   a child:     options::args_for(values, options::kPlant)  // what was given, for that child
//
// A new shared option is a field in Values, its descriptor, and its place in for_each, all in
// this file. An option a process does not take but other processes of a run do is refused by it
// by name ("--mode: does nothing for armada view"), not silently ignored.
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

#include "armada/runtime/shared/checks.hpp"
#include "armada/runtime/shared/domain_lease.hpp"
#include "armada/runtime/shared/mode.hpp"

namespace armada::runtime::options {

// A run's processes, as a set: which take an option, which armada run passes it to.
enum Process : unsigned {
  kPlant = 1u << 0,
  kAgent = 1u << 1,
  kCoordinator = 1u << 2,
  kRecorder = 1u << 3,
  kView = 1u << 4,
  kLauncher = 1u << 5,  // armada run itself
};
inline constexpr unsigned kEveryone = kPlant | kAgent | kCoordinator | kRecorder | kView | kLauncher;
// The processes that wait for each other at start and run in a mode (the view does neither).
inline constexpr unsigned kInTheRun = kPlant | kAgent | kCoordinator | kRecorder | kLauncher;

// The shared options' values as given (on this process's command line): unset means the
// descriptor's default, which `of` gives, and armada run passes on only what was given.
// Laid out largest first, so Options.EveryValueHasADescriptor can tell a field without one.
struct Values {
  std::optional<std::string> mode;
  std::optional<std::string> late_policy;
  std::optional<std::string> cpu_affinity;
  std::optional<double> start_timeout_s;
  std::optional<double> duration_s;
  std::optional<double> command_deadline_fraction;
  std::optional<double> neighbour_wait_s;
  std::optional<double> step_timeout_s;
  std::optional<int> domain_id;
  std::optional<int> rt_priority;
  std::optional<int> csv_every;
};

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
[[nodiscard]] inline std::string to_arg(const std::string& value) { return value; }

// Who has an option, and in which mode it means something.
struct Reach {
  unsigned taken_by = kEveryone;  // the processes whose command line has it
  unsigned passed_to = 0;         // the children armada run writes it for, when it was given
  unsigned passed_in_lockstep_only = 0;  // of those, the ones given it in lockstep only
  std::optional<Mode> only_in = std::nullopt;  // refused in the other mode, by every process that takes it
};

// What every descriptor kind shares: its field, name, help and reach.
template <typename T>
struct Descriptor {
  std::optional<T> Values::*field;
  std::string_view name;  // "--start-timeout"
  std::string_view help;
  std::string_view launcher_help;  // armada run's text, where it differs; empty: `help`
  Reach reach;

  [[nodiscard]] bool given(const Values& values) const { return (values.*field).has_value(); }
  [[nodiscard]] std::vector<std::string> arg(const Values& values) const {
    return given(values) ? std::vector<std::string>{std::string(name), to_arg(*(values.*field))}
                         : std::vector<std::string>{};
  }

 protected:
  CLI::Option* add_option(CLI::App& app, Values& values, Process who) const {
    const std::string_view text = who == kLauncher && !launcher_help.empty() ? launcher_help : help;
    return app.add_option(std::string(name), values.*field, std::string(text));
  }
};

template <typename T>
struct Number : Descriptor<T> {
  T default_value;
  bool show_default;  // false where the default is a sentinel the help explains (--rt-priority -1)
  Bounds bounds;

  [[nodiscard]] T of(const Values& values) const { return (values.*(this->field)).value_or(default_value); }
  CLI::Option* add_to(CLI::App& app, Values& values, Process who) const {
    CLI::Option* option = this->add_option(app, values, who)->check(validator(bounds));
    // armada run's own text says its default where it has one (its --domain: a leased one).
    const bool own_text = who == kLauncher && !this->launcher_help.empty();
    return show_default && !own_text ? option->default_str(to_arg(default_value)) : option;
  }
};

template <std::size_t N>
struct Choice : Descriptor<std::string> {
  std::string_view default_value;
  std::array<std::string_view, N> values;

  [[nodiscard]] std::string of(const Values& given) const {
    return (given.*field).value_or(std::string(default_value));
  }
  CLI::Option* add_to(CLI::App& app, Values& given, Process who) const {
    return add_option(app, given, who)
        ->default_str(std::string(default_value))
        ->check(CLI::IsMember(std::vector<std::string>(values.begin(), values.end())));
  }
};

// Free text with a check of its own; unset is empty.
struct Text : Descriptor<std::string> {
  CLI::Validator (*check)();

  [[nodiscard]] std::string of(const Values& given) const { return (given.*field).value_or(std::string()); }
  CLI::Option* add_to(CLI::App& app, Values& given, Process who) const {
    return add_option(app, given, who)->check(check());
  }
};

inline constexpr Choice<2> kMode{
    {.field = &Values::mode,
     .name = "--mode",
     .help = "lockstep (deterministic, equals armada sim) or realtime (wall-clock ticks)",
     .launcher_help = {},
     .reach = {.taken_by = kInTheRun, .passed_to = kInTheRun, .passed_in_lockstep_only = 0, .only_in = std::nullopt}},
    "lockstep",
    {"lockstep", "realtime"}};

inline constexpr Number<int> kDomain{
    {.field = &Values::domain_id,
     .name = "--domain",
     .help = "DDS domain id; runs on different ids never mix",
     .launcher_help = "DDS domain id (default: one no other armada run on this host is using)",
     .reach = {.taken_by = kEveryone, .passed_to = kEveryone, .passed_in_lockstep_only = 0, .only_in = std::nullopt}},
    0,
    true,
    {.kind = Bounds::Kind::kIn, .low = 0, .high = kLastDomainId}};

inline constexpr Number<double> kStartTimeout{
    {.field = &Values::start_timeout_s,
     .name = "--start-timeout",
     .help = "Seconds the processes wait for each other at start",
     .launcher_help = {},
     .reach = {.taken_by = kInTheRun, .passed_to = kInTheRun, .passed_in_lockstep_only = 0, .only_in = std::nullopt}},
    20.0,
    true,
    {.kind = Bounds::Kind::kAboveAtMost, .low = 0.0, .high = kMaxWaitS}};

inline constexpr Number<int> kRtPriority{
    {.field = &Values::rt_priority,
     .name = "--rt-priority",
     .help = "SCHED_FIFO priority of the plant's and agents' step and DDS threads, memory locked; 0 = normal "
             "scheduling; default 50 in realtime (where permitted), 0 in lockstep (40 runs it faster, at the cost of "
             "the host's other work); the recorder takes it in lockstep only",
     .launcher_help = {},
     // The recorder keeps the loop's pace in lockstep at the loop's priority; in real time it
     // stays below the loop.
     .reach = {.taken_by = kEveryone,
               .passed_to = kPlant | kAgent | kRecorder,
               .passed_in_lockstep_only = kRecorder,
               .only_in = std::nullopt}},
    -1,  // the mode's: runtime::effective_rt_priority
    false,
    {.kind = Bounds::Kind::kIn, .low = 0, .high = 98}};

inline constexpr Text kCpuAffinity{
    {.field = &Values::cpu_affinity,
     .name = "--cpu-affinity",
     .help = "CPUs this process may run on, e.g. 1 or 0-1 (default: any)",
     .launcher_help = "CPUs every process may run on, e.g. 1 or 0-1 (default: any)",
     .reach = {.taken_by = kEveryone, .passed_to = kEveryone, .passed_in_lockstep_only = 0, .only_in = std::nullopt}},
    cpu_list_check};

// The plant's run length, which armada run passes on.
inline constexpr Number<double> kDuration{
    {.field = &Values::duration_s,
     .name = "--duration",
     .help = "Simulated time in s (default: the scenario's)",
     .launcher_help = {},
     .reach = {.taken_by = kPlant | kLauncher, .passed_to = kPlant, .passed_in_lockstep_only = 0, .only_in = std::nullopt}},
    0.0,  // never used: unset means the scenario's
    false,
    {.kind = Bounds::Kind::kAbove, .low = 0.0, .high = 0.0}};

inline constexpr Number<int> kCsvEvery{
    {.field = &Values::csv_every,
     .name = "--csv-every",
     .help = "Write every Nth control step to trajectory.csv",
     .launcher_help = {},
     .reach = {.taken_by = kPlant | kLauncher, .passed_to = kPlant, .passed_in_lockstep_only = 0, .only_in = std::nullopt}},
    1,
    true,
    {.kind = Bounds::Kind::kAbove, .low = 0.0, .high = 0.0}};

inline constexpr Number<double> kCommandDeadline{
    {.field = &Values::command_deadline_fraction,
     .name = "--command-deadline",
     .help = "realtime: fraction of a tick the plant waits for commands before holding the last ones",
     .launcher_help = {},
     .reach = {.taken_by = kPlant | kLauncher, .passed_to = kPlant, .passed_in_lockstep_only = 0, .only_in = Mode::kRealtime}},
    0.6,
    true,
    {.kind = Bounds::Kind::kIn, .low = 0.05, .high = 0.95}};

inline constexpr Choice<2> kLatePolicy{
    {.field = &Values::late_policy,
     .name = "--late-policy",
     .help = "realtime: torque for an arm whose command is late: hold (the last one) or zero (coast)",
     .launcher_help = {},
     .reach = {.taken_by = kPlant | kLauncher, .passed_to = kPlant, .passed_in_lockstep_only = 0, .only_in = Mode::kRealtime}},
    "zero",
    {"hold", "zero"}};

inline constexpr Number<double> kNeighbourWait{
    {.field = &Values::neighbour_wait_s,
     .name = "--neighbour-wait",
     .help = "realtime: seconds an agent waits after a joint state for its neighbours' positions of the same "
             "tick before using their latest ones; 0 (default) never waits: the formation loop is slow, a "
             "tick-old neighbour costs little, a late command costs much",
     .launcher_help = {},
     .reach = {.taken_by = kAgent | kLauncher, .passed_to = kAgent, .passed_in_lockstep_only = 0, .only_in = Mode::kRealtime}},
    0.0,
    true,
    {.kind = Bounds::Kind::kIn, .low = 0.0, .high = 1.0}};

// The plant's own: armada run fails a stalled lockstep run through it, never passes it.
inline constexpr Number<double> kStepTimeout{
    {.field = &Values::step_timeout_s,
     .name = "--step-timeout",
     .help = "lockstep: fail when a step's commands take longer (s)",
     .launcher_help = {},
     .reach = {.taken_by = kPlant, .passed_to = 0, .passed_in_lockstep_only = 0, .only_in = Mode::kLockstep}},
    10.0,
    true,
    {.kind = Bounds::Kind::kAboveAtMost, .low = 0.0, .high = kMaxWaitS}};

// The live view's port unless told: armada view's --port, armada run's --view-port.
inline constexpr int kDefaultViewPort = 8765;

// Every descriptor above, in the order a child's argv has them.
template <typename Visit>
constexpr void for_each(Visit&& visit) {
  visit(kMode);
  visit(kDomain);
  visit(kStartTimeout);
  visit(kCpuAffinity);
  visit(kRtPriority);
  visit(kDuration);
  visit(kCsvEvery);
  visit(kCommandDeadline);
  visit(kLatePolicy);
  visit(kNeighbourWait);
  visit(kStepTimeout);
}

// The mode the values ask for (--mode's text, or its default).
[[nodiscard]] Mode mode_of(const Values& values);
[[nodiscard]] std::string_view mode_name(Mode mode);

// Adds every option `who` takes, and (hidden from --help) the others a run's processes take,
// which it returns: after parsing, refuse_given refuses any of them given, naming `program`
// (add_common_options does, with wrong_mode_option).
std::vector<const CLI::Option*> add_to(CLI::App& app, Values& values, Process who);
void refuse_given(const std::vector<const CLI::Option*>& refused, const std::string& program);

// The options armada run writes for `child` from what it was given, in for_each's order.
[[nodiscard]] std::vector<std::string> args_for(const Values& values, Process child);

// The first option given that does nothing in the mode given ("--late-policy", "applies to --mode
// realtime only: lockstep has no deadline, ..."), or nothing.
struct WrongMode {
  std::string name;
  std::string why;
};
[[nodiscard]] std::optional<WrongMode> wrong_mode_option(const Values& values);

}  // namespace armada::runtime::options
