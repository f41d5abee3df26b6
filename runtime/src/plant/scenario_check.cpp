#include "armada/runtime/plant/scenario_check.hpp"

#include <fmt/format.h>

namespace armada::runtime {

namespace {
std::string who(const char* role, const armada_wire_Status& s) {
  return fmt::format("{} (pid {} on {})", role, s.pid, s.host);
}
}  // namespace

std::optional<std::string> agent_mismatch(const core::SystemSpec& spec, std::size_t arm_index,
                                          const armada_wire_Status& agent) {
  const core::ArmDigests expected = core::arm_digests(spec, arm_index);
  for (std::size_t part = 0; part < core::kArmPartCount; ++part) {
    const std::uint64_t announced = agent.scenario_digest[part];
    if (announced != 0 && announced != expected[part]) {
      return who(("agent " + std::to_string(spec.arms[arm_index].id)).c_str(), agent) +
             " was started with another scenario: its arm's " + core::arm_part_name(static_cast<core::ArmPart>(part)) +
             " differ from this plant's; start every process with the same file";
    }
  }
  return std::nullopt;
}

std::optional<std::string> coordinator_mismatch(const core::SystemSpec& spec, const armada_wire_Status& coordinator) {
  const std::uint64_t announced = coordinator.scenario_digest[kFormationDigestSlot];
  if (announced != 0 && announced != core::formation_digest(spec)) {
    return who("the coordinator", coordinator) +
           " was started with another scenario: its formation schedule differs from this plant's; start every "
           "process with the same file";
  }
  return std::nullopt;
}

}  // namespace armada::runtime
