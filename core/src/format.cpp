#include "armada/core/format.hpp"

#include <charconv>
#include <cstdio>
#include <sstream>

namespace armada::core {

std::string format_number(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

std::string format_exact(double value) {
  char buf[32];  // the longest shortest form of a double, "-2.2250738585072014e-308", is 24
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, value);
  return ec == std::errc() ? std::string(buf, end) : std::string("nan");
}

std::string format_significant(double value, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, value);
  return buf;
}

}  // namespace armada::core
