// The scenario numbers a study may change without editing the file: one row each, shared by the
// sweep's axes (by name, in sweep files and results columns) and the command-line overrides of
// `armada sim` / `armada run` (by flag). A new sweep axis or override is one row in
// io/src/parameters.cpp.
#pragma once

#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "scenario.pb.h"

namespace armada::io {

// When a row is applied among the others of one point.
enum class ApplyOrder {
  kInOrder,      // as listed
  kAfterOthers,  // last: it reads fields the other rows set
};

struct ScenarioParameter {
  std::string_view name;  // sweep axis and results column; the unit is in the name
  std::string_view help;  // what it sets, with the unit
  void (*set)(armada::scenario::Scenario& scenario, double value) = nullptr;
  // The command-line override ("--neighbour-delay"), with the range it accepts; empty: a sweep
  // axis only. The scenario's own checks still run on the result.
  std::string_view flag = {};
  double flag_low = 0.0;
  double flag_high = std::numeric_limits<double>::infinity();  // infinity: no upper bound
  ApplyOrder order = ApplyOrder::kInOrder;
  // Why this scenario cannot take the parameter at any value (`origin` names the scenario in
  // the reason), checked once before any value is applied; null: every scenario can.
  std::optional<std::string> (*unfit)(const armada::scenario::Scenario& scenario, const std::string& origin) = nullptr;
  // Why `value` means nothing for this scenario (a fractional arm count), for rows whose `set`
  // turns the value into something else, so the scenario's own checks would not see it; null:
  // those checks suffice.
  std::optional<std::string> (*bad_value)(const armada::scenario::Scenario& scenario, double value) = nullptr;
};

[[nodiscard]] std::span<const ScenarioParameter> scenario_parameters();
// The row called `name`, or null.
[[nodiscard]] const ScenarioParameter* find_parameter(std::string_view name);

// Sets values[i] through parameters[i], the kAfterOthers rows last. The spans have one size.
void apply_parameters(armada::scenario::Scenario& scenario, std::span<const ScenarioParameter* const> parameters,
                      std::span<const double> values);

}  // namespace armada::io
