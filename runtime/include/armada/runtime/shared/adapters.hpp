// Message adapters: the wire structs of idl/armada.idl to and from the core's types, and the one
// check per received message that says why it must not be used (Drake's sender/receiver pairs).
// The processes call only these; a test of each runs without DDS.
//
// A check returns the rejection reason (runtime/rejections.hpp, as it appears in the record) or
// nullptr when the sample is usable. Order in time (repeats, steps going backwards, steps from
// the future) is the receiver's state and is judged by step_order() or core::PlantCore.
#pragma once

#include <cstdint>
#include <vector>

#include "armada/core/agent_core.hpp"
#include "armada.h"
#include "armada/io/telemetry_messages.hpp"
#include "armada/runtime/shared/formation_book.hpp"

namespace armada::runtime {

// Copies a received Formation out of DDS memory.
[[nodiscard]] WireRevision from_wire(const armada_wire_Formation& f);

[[nodiscard]] bool all_finite(const double* values, int count);

[[nodiscard]] armada_wire_JointState to_wire(std::uint32_t arm_id, std::int64_t step, double t_s,
                                             const core::ArmState& state, std::int64_t stamp_ns);
[[nodiscard]] core::ArmState from_wire(const armada_wire_JointState& s);
// Another arm's id, or a non-finite angle, velocity or time.
[[nodiscard]] const char* check(const armada_wire_JointState& s, std::uint32_t topic_arm_id);

[[nodiscard]] armada_wire_TorqueCommand to_wire(std::uint32_t arm_id, std::int64_t step, const core::Vec2& tau,
                                                std::uint32_t formation_revision, std::int64_t state_stamp_ns,
                                                std::int64_t stamp_ns);
[[nodiscard]] core::Vec2 torque_from_wire(const armada_wire_TorqueCommand& c);
// Another arm's id. (A non-finite torque is the plant core's to judge: it also decides what the
// arm gets instead, core::CommandOutcome::kNonFinite.)
[[nodiscard]] const char* check(const armada_wire_TorqueCommand& c, std::uint32_t topic_arm_id);

[[nodiscard]] armada_wire_EePosition to_wire(std::uint32_t arm_id, std::int64_t step, const core::Vec2& p_world,
                                             std::int64_t stamp_ns);
[[nodiscard]] core::Vec2 position_from_wire(const armada_wire_EePosition& p);
// Another arm's id, or a non-finite position.
[[nodiscard]] const char* check(const armada_wire_EePosition& p, std::uint32_t topic_arm_id);

// Another arm's id, a non-finite time, angle or position, or more neighbours than an arm can have.
[[nodiscard]] const char* check(const armada_wire_ArmWatch& w, std::uint32_t topic_arm_id);

// A status as a record keeps it (io::StatusLog), at the simulated time of its step.
[[nodiscard]] io::HeardStatus heard_status(const armada_wire_Status& s, double t_s);

// Where a step stands against the newest one taken (−1: none yet).
enum class StepOrder { kNew, kRepeat, kBackwards };
[[nodiscard]] constexpr StepOrder step_order(std::int64_t step, std::int64_t newest_taken) {
  if (step > newest_taken) return StepOrder::kNew;
  return step == newest_taken ? StepOrder::kRepeat : StepOrder::kBackwards;
}

// The edges of `revision` at arm `self`, with the arm at their other end (the agent's view).
void incident_edges(const WireRevision& revision, std::uint32_t self, std::vector<core::IncidentEdge>& out);

}  // namespace armada::runtime
