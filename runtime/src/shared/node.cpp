#include "armada/runtime/shared/node.hpp"

namespace armada::runtime {

Node::Node(const CommonOptions& common, std::uint32_t role, std::uint32_t arm_id, dds::ShutdownSignal& shutdown,
           std::optional<std::uint64_t> nonce)
    : participant(common.domain_id(), dds::default_config(common.dds_overlay)),
      formation_topic(participant, armada_wire_Formation_desc, kFormationTopic, formation_qos()),
      status_topic(participant, armada_wire_Status_desc, kStatusTopic, status_writer_qos()),
      status(participant, status_topic, make_identity(role, arm_id, nonce)),
      // An agent hears the plant and its own arm's agents only (runtime/shared/topics.hpp: status partitions).
      board(participant, status_topic,
            role == armada_wire_ROLE_AGENT ? agent_status_reader_qos(arm_id) : status_reader_qos()),
      waitset(participant) {
  board.attach_to(waitset, 0);
  shutdown.add(waitset);
}

void Node::pump_status() {
  board.poll();
  status.heartbeat();
}

}  // namespace armada::runtime
