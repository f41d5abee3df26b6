// Numbers in messages: the shortest readable form (std::to_string would print 0.400000).
#pragma once

#include <string>

namespace armada::core {

[[nodiscard]] std::string format_number(double value);

}  // namespace armada::core
