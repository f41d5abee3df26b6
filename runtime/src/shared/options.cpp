#include "armada/runtime/shared/options.hpp"

#include "armada/core/format.hpp"

namespace armada::runtime::options {

CLI::Validator validator(const Bounds& bounds) {
  switch (bounds.kind) {
    case Bounds::Kind::kAtLeast:
      return number_at_least(bounds.low);
    case Bounds::Kind::kAbove:
      return number_above(bounds.low);
    case Bounds::Kind::kIn:
      return number_in(bounds.low, bounds.high);
    case Bounds::Kind::kAboveAtMost:
      return number_above_at_most(bounds.low, bounds.high);
  }
  return number_in(bounds.low, bounds.high);  // every kind is handled above
}

std::string to_arg(double value) { return core::format_exact(value); }
std::string to_arg(int value) { return std::to_string(value); }

std::string_view mode_name(Mode mode) { return mode == Mode::kRealtime ? "realtime" : "lockstep"; }

Mode mode_of(const Values& values) {
  return kMode.of(values) == mode_name(Mode::kRealtime) ? Mode::kRealtime : Mode::kLockstep;
}

namespace {

// Why an option of one mode does nothing in the other.
std::string_view other_mode_lacks(Mode only_in) {
  return only_in == Mode::kRealtime ? "lockstep has no deadline, waits for every message and holds no late command"
                                    : "real time never waits for a step: it ticks";
}

}  // namespace

std::vector<const CLI::Option*> add_to(CLI::App& app, Values& values, Process who) {
  std::vector<const CLI::Option*> refused;
  for_each([&](const auto& option) {
    if ((option.reach.taken_by & who) != 0) {
      option.add_to(app, values, who);
    } else if ((option.reach.taken_by & ~static_cast<unsigned>(kLauncher)) != 0) {
      // Another process of the run takes it: someone may pass it here by mistake.
      refused.push_back(option.add_to(app, values, who)->group(""));  // not in --help
    }
  });
  return refused;
}

void refuse_given(const std::vector<const CLI::Option*>& refused, const std::string& program) {
  for (const CLI::Option* option : refused) {
    // Hidden options have no name of their own in CLI11's messages: the first long one.
    if (option->count() > 0) throw CLI::ValidationError("--" + option->get_lnames().front(), "does nothing for " + program);
  }
}

std::vector<std::string> args_for(const Values& values, Process child) {
  const bool lockstep = mode_of(values) == Mode::kLockstep;
  std::vector<std::string> args;
  for_each([&](const auto& option) {
    if ((option.reach.passed_to & child) == 0) return;
    if ((option.reach.passed_in_lockstep_only & child) != 0 && !lockstep) return;
    const std::vector<std::string> arg = option.arg(values);
    args.insert(args.end(), arg.begin(), arg.end());
  });
  return args;
}

std::optional<WrongMode> wrong_mode_option(const Values& values) {
  const Mode mode = mode_of(values);
  std::optional<WrongMode> wrong;
  for_each([&](const auto& option) {
    if (wrong || !option.reach.only_in || *option.reach.only_in == mode || !option.given(values)) return;
    wrong = WrongMode{.name = std::string(option.name),
                      .why = "applies to --mode " + std::string(mode_name(*option.reach.only_in)) + " only: " +
                             std::string(other_mode_lacks(*option.reach.only_in))};
  });
  return wrong;
}

}  // namespace armada::runtime::options
