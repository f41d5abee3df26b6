// The DDS entities every armada process has: a participant on the run's domain, the formation
// and status topics, this process's status publisher, the status board, and a waitset that the
// shutdown signal wakes. Processes add their own per-arm topics on `participant`.
#pragma once

#include <cstdint>

#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/status.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"

namespace armada::runtime {

struct Node {
  // On `common`'s domain, with its DDS configuration overlay; `nonce`: make_identity's.
  Node(const CommonOptions& common, std::uint32_t role, std::uint32_t arm_id, dds::ShutdownSignal& shutdown,
       std::optional<std::uint64_t> nonce = std::nullopt);

  // Takes what arrived on the status topic and sends a heartbeat when one is due.
  void pump_status();

  // Declaration order is destruction order reversed: the participant outlives its children.
  dds::Participant participant;
  dds::Topic<armada_wire_Formation> formation_topic;
  dds::Topic<armada_wire_Status> status_topic;
  StatusPublisher status;
  StatusBoard board;
  dds::WaitSet waitset;
};

}  // namespace armada::runtime
