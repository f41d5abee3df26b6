// Limits every input shares, whether it comes in a scenario file or on a command line.
#pragma once

namespace armada::io {

// Waits, timeouts and delays, in seconds: 1e6 s (11.6 days) is longer than any run may be;
// beyond ~9e9 s a wait overflows the clocks' nanoseconds.
inline constexpr double kMaxWaitS = 1e6;

}  // namespace armada::io
