#include "armada/runtime/shared/checks.hpp"

#include <charconv>
#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

#include "armada/runtime/shared/realtime.hpp"

namespace armada::runtime {

CLI::Validator cpu_list_check() {
  return CLI::Validator(
      [](const std::string& text) {
        try {
          (void)parse_cpu_list(text);
          return std::string();
        } catch (const std::invalid_argument& e) {
          return std::string(e.what());
        }
      },
      "CPU LIST");
}

namespace {

// The value as a finite double, or the reason it is not one.
std::optional<std::string> not_finite(const std::string& value, double* out) {
  // strtod (and CLI11 after it) reads "0x10" as 16: a slip, not what a person writes for a number.
  if (value.find_first_of("xX") != std::string::npos) return value + " is not a decimal number";
  char* end = nullptr;
  *out = std::strtod(value.c_str(), &end);
  if (end == value.c_str() || *end != '\0') return value + " is not a number";
  if (!std::isfinite(*out)) return value + " is not a finite number";
  return std::nullopt;
}

CLI::Validator bounded(const std::string& description, std::function<bool(double)> ok, std::string bound) {
  return CLI::Validator(
      [ok = std::move(ok), bound = std::move(bound)](std::string& value) -> std::string {
        double x = 0.0;
        if (auto problem = not_finite(value, &x)) return *problem;
        return ok(x) ? std::string() : value + " is not " + bound;
      },
      description);
}

}  // namespace

CLI::Validator whole_number_at_least(std::uint64_t low) {
  return CLI::Validator(
      [low](std::string& value) -> std::string {
        if (value.empty()) return "an empty value is not a whole number";
        if (value.front() == '-') return value + " is not >= " + std::to_string(low);
        std::uint64_t x = 0;
        const auto [end, error] = std::from_chars(value.data(), value.data() + value.size(), x);
        if (error == std::errc::result_out_of_range) {
          return value + " is larger than " + std::to_string(std::numeric_limits<std::uint64_t>::max());
        }
        if (value.empty() || error != std::errc() || end != value.data() + value.size()) {
          return value + " is not a whole number";
        }
        // CLI11 reads a leading 0 as octal ("010" is 8): refused, not taken as another number.
        if (value.size() > 1 && value.front() == '0') return value + " has a leading zero: write it without";
        return x >= low ? std::string() : value + " is not >= " + std::to_string(low);
      },
      "INTEGER >= " + std::to_string(low));
}

CLI::Validator number_at_least(double low) {
  return bounded(fmt::format("NUMBER >= {:g}", low), [low](double x) { return x >= low; }, fmt::format(">= {:g}", low));
}

CLI::Validator number_above(double low) {
  return bounded(fmt::format("NUMBER > {:g}", low), [low](double x) { return x > low; }, fmt::format("> {:g}", low));
}

CLI::Validator number_above_at_most(double low, double high) {
  return bounded(fmt::format("NUMBER in ({:g}, {:g}]", low, high), [low, high](double x) { return x > low && x <= high; },
                 fmt::format("in ({:g}, {:g}]", low, high));
}

CLI::Validator number_in(double low, double high) {
  return bounded(fmt::format("NUMBER in [{:g}, {:g}]", low, high), [low, high](double x) { return x >= low && x <= high; },
                 fmt::format("in [{:g}, {:g}]", low, high));
}

std::optional<std::string> non_finite_option(const CLI::App& app) {
  for (const CLI::Option* option : app.get_options()) {
    for (const std::string& value : option->results()) {
      // What CLI11 would turn into a double: "nan", "inf", "-infinity", "1e400" (overflows).
      char* end = nullptr;
      const double x = std::strtod(value.c_str(), &end);
      const bool numeric = end != value.c_str() && *end == '\0';
      if (numeric && !std::isfinite(x)) {
        return option->get_name() + " " + value + ": not a finite number";
      }
      // strtod and CLI11 read "0x10" as 16; in a number option (not a file name) it is a slip.
      const std::string type = option->get_type_name();
      const bool number_option = type.find("FLOAT") != std::string::npos || type.find("INT") != std::string::npos;
      if (numeric && number_option && value.find_first_of("xX") != std::string::npos) {
        return option->get_name() + " " + value + ": not a decimal number";
      }
      // An integer option reads "010" as octal 8 (CLI11 converts with base 0).
      const bool integer_option = type.find("INT") != std::string::npos;
      const std::size_t digits = value.find_first_not_of("+-");
      if (numeric && integer_option && digits != std::string::npos && value.size() > digits + 1 && value[digits] == '0') {
        return option->get_name() + " " + value + ": has a leading zero (read as octal): write it without";
      }
    }
  }
  for (const CLI::App* sub : app.get_subcommands()) {
    if (auto problem = non_finite_option(*sub)) return problem;
  }
  return std::nullopt;
}

}  // namespace armada::runtime
