#include "armada/runtime/options.hpp"

#include "armada/core/format.hpp"
#include "armada/runtime/process.hpp"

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

}  // namespace armada::runtime::options
