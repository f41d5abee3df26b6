#include "armada/runtime/shared/topics.hpp"

#include "armada.h"

namespace armada::runtime {

std::string state_topic(std::uint32_t arm_id) { return "armada_state_" + std::to_string(arm_id); }
std::string command_topic(std::uint32_t arm_id) { return "armada_command_" + std::to_string(arm_id); }
std::string ee_topic(std::uint32_t arm_id) { return "armada_ee_" + std::to_string(arm_id); }
std::string watch_topic(std::uint32_t arm_id) { return "armada_watch_" + std::to_string(arm_id); }

std::string status_partition(std::uint32_t role, std::uint32_t arm_id) {
  switch (role) {
    case armada_wire_ROLE_PLANT: return "armada-plant";
    case armada_wire_ROLE_AGENT: return "armada-agent-" + std::to_string(arm_id);
    case armada_wire_ROLE_COORDINATOR: return "armada-coordinator";
    case armada_wire_ROLE_RECORDER: return "armada-recorder";
    default: return "armada-role-" + std::to_string(role);
  }
}

}  // namespace armada::runtime
