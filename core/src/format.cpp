#include "armada/core/format.hpp"

#include <sstream>

namespace armada::core {

std::string format_number(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

}  // namespace armada::core
