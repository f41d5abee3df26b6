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
#include <optional>
#include <string>
#include <vector>

#include "armada.h"
#include "armada/core/network.hpp"
#include "armada/dds/dds.hpp"

namespace armada::runtime {

[[nodiscard]] std::string state_topic(std::uint32_t arm_id);
[[nodiscard]] std::string command_topic(std::uint32_t arm_id);
[[nodiscard]] std::string ee_topic(std::uint32_t arm_id);
[[nodiscard]] std::string watch_topic(std::uint32_t arm_id);
// Watch samples: core::kWatchPeriodS of simulated time apart, core::watch_every_steps.
using core::kWatchPeriodS;
using core::watch_every_steps;
[[nodiscard]] dds::Qos watch_qos();
inline constexpr const char* kFormationTopic = "armada_formation";
inline constexpr const char* kStatusTopic = "armada_status";

enum class Mode { kLockstep, kRealtime };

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
// Each process writes its status in a partition of its own (status_partition: "armada-plant",
// "armada-agent-3", ...). An agent reads only the plant's and its own arm's (all it decides on:
// whether the plant runs, and whether an older agent serves its arm), every other reader all of
// them ("*"). A status goes only to matched readers, so without this every process heard every
// other's heartbeat: (N + 2)² samples per heartbeat period, a fifth of all datagrams of a 32-arm
// lockstep run.
[[nodiscard]] std::string status_partition(std::uint32_t role, std::uint32_t arm_id);
[[nodiscard]] dds::Qos status_writer_qos(std::uint32_t role, std::uint32_t arm_id);
[[nodiscard]] dds::Qos status_reader_qos();                          // every process's status
[[nodiscard]] dds::Qos agent_status_reader_qos(std::uint32_t arm_id);  // the plant's and arm_id's agents'

// A formation revision as it travels: edges between arm ids.
struct WireEdge {
  std::uint32_t tail = 0;
  std::uint32_t head = 0;
  double distance_m = 0.0;
};

struct WireRevision {
  std::uint32_t revision = 0;
  double t_effective_s = 0.0;
  std::uint32_t revisions_scheduled = 0;
  std::vector<WireEdge> edges;
};

// Copies a received Formation out of DDS memory.
[[nodiscard]] WireRevision from_wire(const armada_wire_Formation& f);

// Why a revision must not be used, or nothing: non-finite or non-positive distances, self or
// duplicate edges, a graph that is not rigid.
[[nodiscard]] std::optional<std::string> revision_problem(const WireRevision& r);

// The revisions a process has accepted, by number.
class FormationBook {
 public:
  // Returns false (and leaves the book as it was) when the revision is rejected: invalid, or
  // numbered like an accepted one but different (a restarted coordinator may repeat a revision,
  // never rewrite one; a new revision takes a new number).
  bool offer(const WireRevision& r, std::string* why_rejected);
  // The highest accepted revision with t_effective_s ≤ t; null before revision 1 arrived.
  [[nodiscard]] const WireRevision* at(double t_s) const;
  // Every revision the coordinator announced is here.
  [[nodiscard]] bool complete() const;
  [[nodiscard]] const std::vector<WireRevision>& revisions() const { return revisions_; }

 private:
  std::vector<WireRevision> revisions_;  // sorted by t_effective_s (revision order)
};

[[nodiscard]] bool all_finite(const double* values, int count);

}  // namespace armada::runtime
