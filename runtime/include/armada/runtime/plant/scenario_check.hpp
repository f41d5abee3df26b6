// Whether the processes of a run were started with the same scenario: each announces digests
// of the parts it depends on in its status (core/digest.hpp), and the plant compares them with
// its own file's before step 0. A mismatch names the process and the part that differs.
#pragma once

#include <optional>
#include <string>

#include "armada/core/digest.hpp"
#include "armada/runtime/shared/peers.hpp"

namespace armada::runtime {

inline constexpr std::size_t kFormationDigestSlot = core::kArmPartCount;

// Why agent `spec.arms[arm_index]`'s announced digests show another scenario, or nothing (also
// when it announced none).
[[nodiscard]] std::optional<std::string> agent_mismatch(const core::SystemSpec& spec, std::size_t arm_index,
                                                        const armada_wire_Status& agent);
[[nodiscard]] std::optional<std::string> coordinator_mismatch(const core::SystemSpec& spec,
                                                              const armada_wire_Status& coordinator);

}  // namespace armada::runtime
