// Numbers as text. In messages: the shortest readable form (std::to_string would print
// 0.400000). For other programs and files: the shortest exact form.
#pragma once

#include <string>

namespace armada::core {

// Six significant digits, as a person reads them: "0.4", "1e+08".
[[nodiscard]] std::string format_number(double value);
// The shortest text that reads back as the same double: "5e-07" (to_string: "0.000000"),
// "0.1", "20". Numbers passed on a child's command line and written for plots.
[[nodiscard]] std::string format_exact(double value);
// `digits` significant digits, as printf's %.*g prints them: the terminal reports' numbers.
[[nodiscard]] std::string format_significant(double value, int digits);

}  // namespace armada::core
