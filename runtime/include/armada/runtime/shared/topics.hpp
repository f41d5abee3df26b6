// What the three processes agree on: topic names, QoS per topic, and checks on received data.
//
// Topics (per-arm topics, so an agent subscribes to exactly its neighbours and nothing else
// reaches it; the arm id is in the name and, checked, in the sample):
//   armada_state_<id>    JointState     plant → agent id
//   armada_command_<id>  TorqueCommand  agent id → plant
//   armada_ee_<id>       EePosition     agent id → its neighbours, every step
//   armada_watch_<id>    ArmWatch       agent id → observers (the coordinator, armada view),
//                                       every kWatchPeriodS of simulated time
//   armada_formation     Formation      coordinator → all, one instance per revision
//   armada_status        Status         everyone → the plant, coordinator and observers; an agent
//                                       hears the plant and its own arm only (life cycle, heartbeats)
//
// (QoS: runtime/shared/qos.hpp.) Nothing here needs DDS.
#pragma once

#include <cstdint>
#include <string>

#include "armada/core/network.hpp"
#include "armada/runtime/shared/mode.hpp"

namespace armada::runtime {

[[nodiscard]] std::string state_topic(std::uint32_t arm_id);
[[nodiscard]] std::string command_topic(std::uint32_t arm_id);
[[nodiscard]] std::string ee_topic(std::uint32_t arm_id);
[[nodiscard]] std::string watch_topic(std::uint32_t arm_id);
// Watch samples: core::kWatchPeriodS of simulated time apart, core::watch_every_steps.
using core::kWatchPeriodS;
using core::watch_every_steps;
inline constexpr const char* kFormationTopic = "armada_formation";
inline constexpr const char* kStatusTopic = "armada_status";

// Each process writes its status in a partition of its own (status_partition: "armada-plant",
// "armada-agent-3", ...). An agent reads only the plant's and its own arm's (all it decides on:
// whether the plant runs, and whether an older agent serves its arm), every other reader all of
// them ("*"). A status goes only to matched readers, so without this every process heard every
// other's heartbeat: (N + 2)² samples per heartbeat period, a fifth of all datagrams of a 32-arm
// lockstep run.
[[nodiscard]] std::string status_partition(std::uint32_t role, std::uint32_t arm_id);

}  // namespace armada::runtime
