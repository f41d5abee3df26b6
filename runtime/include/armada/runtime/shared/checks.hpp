// Checks of command-line values, with messages a person reads: finite numbers only, bounds as
// written ("--neighbour-delay: -1 is not >= 0"), not CLI11's ranges printed to 309 digits.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "armada/io/limits.hpp"

namespace armada::runtime {

[[nodiscard]] CLI::Validator number_at_least(double low);
// Decimal digits only, up to 2^64 - 1 (CLI11 would make a larger one 2^64 - 1, and take hex).
[[nodiscard]] CLI::Validator whole_number_at_least(std::uint64_t low);
[[nodiscard]] CLI::Validator number_above(double low);
[[nodiscard]] CLI::Validator number_in(double low, double high);
[[nodiscard]] CLI::Validator number_above_at_most(double low, double high);  // (low, high]
// A --cpu-affinity list parse_cpu_list takes ("1", "0-1,3"), refused with its reason.
[[nodiscard]] CLI::Validator cpu_list_check();

// Waits and timeouts on the command line: up to io::kMaxWaitS, as in a scenario.
using io::kMaxWaitS;

// The first option (of `app` or a parsed subcommand) given a non-finite number, as
// "--duration nan: not a finite number"; nothing if there is none.
[[nodiscard]] std::optional<std::string> non_finite_option(const CLI::App& app);

}  // namespace armada::runtime
