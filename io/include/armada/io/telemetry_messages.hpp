// The record's messages for what a recorder took over DDS (idl/telemetry.proto), from plain
// values: io knows nothing of DDS, so armada-recorder hands each sample's fields over (its
// adapters check them first). And which statuses a record keeps: a process's status when it says
// something new, its event, and a restart event when another process took its role.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "armada/core/integrator.hpp"
#include "telemetry.pb.h"

namespace armada::io {

[[nodiscard]] telemetry::JointState joint_state_message(std::uint32_t arm_id, std::uint64_t step, double t_s,
                                                        const core::ArmState& state, std::int64_t stamp_ns);
[[nodiscard]] telemetry::TorqueCommand command_message(std::uint32_t arm_id, std::uint64_t step, double t_s,
                                                       const core::Vec2& tau, std::uint32_t formation_revision,
                                                       std::int64_t stamp_ns);
[[nodiscard]] telemetry::EePosition position_message(std::uint32_t arm_id, std::uint64_t step, double t_s,
                                                     const core::Vec2& p_world, std::int64_t stamp_ns);

// `edges`: anything with tail, head (arm ids) and distance_m.
template <typename Edges>
[[nodiscard]] telemetry::Formation formation_message(std::uint32_t revision, double t_effective_s, const Edges& edges,
                                                     double t_s, std::int64_t stamp_ns) {
  telemetry::Formation m;
  m.set_revision(revision);
  m.set_t_effective_s(t_effective_s);
  for (const auto& e : edges) {
    telemetry::FormationEdge* edge = m.add_edges();
    edge->set_tail(e.tail);
    edge->set_head(e.head);
    edge->set_distance_m(e.distance_m);
  }
  m.set_t_s(t_s);
  m.set_stamp_ns(stamp_ns);
  return m;
}

// A status as heard, in words ("agent 3", "RUNNING").
struct HeardStatus {
  std::uint32_t role = 0;   // armada_wire_ROLE_*
  std::uint32_t arm_id = 0;
  std::uint64_t nonce = 0;  // the process's identity
  std::string role_label;   // "agent"
  std::string process;      // "agent 3"
  std::string state;        // "RUNNING"
  std::uint64_t step = 0;
  std::uint32_t formation_revision = 0;
  std::string text;
  std::int32_t pid = 0;
  std::string host;
  double t_s = 0.0;  // the simulated time of its step
  std::int64_t stamp_ns = 0;
};

class StatusLog {
 public:
  struct Written {
    std::optional<telemetry::Status> status;  // nothing: a heartbeat repeating what was said
    std::vector<telemetry::Event> events;      // its event, after a restart's when there is one
  };
  Written take(const HeardStatus& s);

 private:
  // What each process (role, arm, nonce) said last: heartbeats repeat it.
  std::map<std::tuple<std::uint32_t, std::uint32_t, std::uint64_t>, std::pair<std::string, std::string>> said_;
  // The process each role was last heard from, (pid, host), to see it replaced.
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::pair<std::int32_t, std::string>> processes_;
};

}  // namespace armada::io
