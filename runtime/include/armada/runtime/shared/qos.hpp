// The QoS of each topic (runtime/shared/topics.hpp names them).
//
// QoS and why:
//   per-step topics, KEEP_LAST 1 (only the latest value matters; the step index says which;
//   readers keep more, see per_step_reader_qos), liveliness AUTOMATIC with a 1 s lease (an agent
//   tells a dead plant from a slow one by its joint-state writer's liveliness):
//     lockstep: RELIABLE, TRANSIENT_LOCAL. Lockstep waits for each sample, so a lost one would
//       stall it; TRANSIENT_LOCAL delivers a sample written before a reader matched (discovery
//       is asynchronous) once it does.
//     realtime: BEST_EFFORT, VOLATILE. A lost sample is superseded a tick later, and the
//       acknowledgements of a reliable protocol roughly double the packets per tick, which on a
//       small host costs more latency than an occasional loss.
//   watch: BEST_EFFORT, VOLATILE, KEEP_LAST 1: observers follow the formation at 50 Hz
//     of simulated time without adding a message per agent per step to the loop.
//   formation: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1 per revision instance: every revision
//     reaches late and restarted agents while the coordinator lives; readers keep all until
//     taken (formation_reader_qos), so another writer's sample cannot replace the coordinator's.
//   status: RELIABLE, TRANSIENT_LOCAL, liveliness AUTOMATIC with a short lease, readers keep 16
//     per instance: a dead process's instance turns not-alive within about a lease, and two
//     agents claiming one id both get seen.
#pragma once

#include <cstdint>

#include "armada.h"
#include "armada/dds/dds.hpp"
#include "armada/runtime/shared/topics.hpp"

namespace armada::runtime {

[[nodiscard]] dds::Qos watch_qos();

[[nodiscard]] dds::Qos per_step_qos(Mode mode);
// For readers of per-step topics: several writers may write one arm's instance (a restarted
// agent, a stray or hostile participant), so the reader keeps more than the latest sample —
// lockstep keeps all (bounded), realtime the last 32 — and a burst of stray samples between two
// takes cannot push a genuine one out unseen.
[[nodiscard]] dds::Qos per_step_reader_qos(Mode mode);
// Liveliness lease of per-step writers: a reader sees a writer's process gone within about this.
inline constexpr dds_duration_t kPerStepLease = DDS_MSECS(1000);
[[nodiscard]] dds::Qos formation_qos();
// For formation readers (agents, plant, recorder, view): every writer's revisions kept until taken.
[[nodiscard]] dds::Qos formation_reader_qos();
// The status topic's QoS without a partition: for creating the topic.
[[nodiscard]] dds::Qos status_writer_qos();
[[nodiscard]] dds::Qos status_writer_qos(std::uint32_t role, std::uint32_t arm_id);
[[nodiscard]] dds::Qos status_reader_qos();                          // every process's status
[[nodiscard]] dds::Qos agent_status_reader_qos(std::uint32_t arm_id);  // the plant's and arm_id's agents'

}  // namespace armada::runtime
