#include "armada/runtime/shared/adapters.hpp"

#include <cstring>

#include "armada/runtime/shared/peers.hpp"

#include <cmath>

#include "armada/runtime/shared/rejections.hpp"

namespace armada::runtime {

WireRevision from_wire(const armada_wire_Formation& f) {
  WireRevision r;
  r.revision = f.revision;
  r.t_effective_s = f.t_effective_s;
  r.revisions_scheduled = f.revisions_scheduled;
  r.edges.reserve(f.edges._length);
  for (std::uint32_t i = 0; i < f.edges._length; ++i) {
    const armada_wire_FormationEdge& e = f.edges._buffer[i];
    r.edges.push_back({e.tail, e.head, e.distance_m});
  }
  return r;
}

bool all_finite(const double* values, int count) {
  for (int i = 0; i < count; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

armada_wire_JointState to_wire(std::uint32_t arm_id, std::int64_t step, double t_s, const core::ArmState& state,
                               std::int64_t stamp_ns) {
  armada_wire_JointState s{};
  s.arm_id = arm_id;
  s.step = static_cast<std::uint64_t>(step);
  s.t_s = t_s;
  s.q_rad[0] = state.q[0];
  s.q_rad[1] = state.q[1];
  s.q_dot_rad_s[0] = state.q_dot[0];
  s.q_dot_rad_s[1] = state.q_dot[1];
  s.stamp_ns = stamp_ns;
  return s;
}

core::ArmState from_wire(const armada_wire_JointState& s) {
  return core::ArmState{core::Vec2(s.q_rad[0], s.q_rad[1]), core::Vec2(s.q_dot_rad_s[0], s.q_dot_rad_s[1])};
}

const char* check(const armada_wire_JointState& s, std::uint32_t topic_arm_id) {
  if (s.arm_id != topic_arm_id) return kWrongId;
  if (!all_finite(s.q_rad, 2) || !all_finite(s.q_dot_rad_s, 2) || !std::isfinite(s.t_s)) return kNonFinite;
  return nullptr;
}

armada_wire_TorqueCommand to_wire(std::uint32_t arm_id, std::int64_t step, const core::Vec2& tau,
                                  std::uint32_t formation_revision, std::int64_t state_stamp_ns, std::int64_t stamp_ns) {
  armada_wire_TorqueCommand c{};
  c.arm_id = arm_id;
  c.step = static_cast<std::uint64_t>(step);
  c.tau_nm[0] = tau[0];
  c.tau_nm[1] = tau[1];
  c.formation_revision = formation_revision;
  c.state_stamp_ns = state_stamp_ns;
  c.stamp_ns = stamp_ns;
  return c;
}

core::Vec2 torque_from_wire(const armada_wire_TorqueCommand& c) { return core::Vec2(c.tau_nm[0], c.tau_nm[1]); }

const char* check(const armada_wire_TorqueCommand& c, std::uint32_t topic_arm_id) {
  return c.arm_id != topic_arm_id ? kWrongId : nullptr;
}

armada_wire_EePosition to_wire(std::uint32_t arm_id, std::int64_t step, const core::Vec2& p_world,
                               std::int64_t stamp_ns) {
  armada_wire_EePosition p{};
  p.arm_id = arm_id;
  p.step = static_cast<std::uint64_t>(step);
  p.p_world_m[0] = p_world[0];
  p.p_world_m[1] = p_world[1];
  p.stamp_ns = stamp_ns;
  return p;
}

core::Vec2 position_from_wire(const armada_wire_EePosition& p) { return core::Vec2(p.p_world_m[0], p.p_world_m[1]); }

const char* check(const armada_wire_EePosition& p, std::uint32_t topic_arm_id) {
  if (p.arm_id != topic_arm_id) return kWrongId;
  if (!all_finite(p.p_world_m, 2)) return kNonFinite;
  return nullptr;
}

const char* check(const armada_wire_ArmWatch& w, std::uint32_t topic_arm_id) {
  if (w.arm_id != topic_arm_id) return kWrongId;
  if (!std::isfinite(w.t_s) || !all_finite(w.q_rad, 2) || !all_finite(w.p_world_m, 2)) return kNonFinite;
  if (w.neighbours._length > 1024 || (w.neighbours._length > 0 && w.neighbours._buffer == nullptr)) {
    return "malformed neighbour list";
  }
  return nullptr;
}

void incident_edges(const WireRevision& revision, std::uint32_t self, std::vector<core::IncidentEdge>& out) {
  out.clear();
  for (const WireEdge& e : revision.edges) {
    if (e.tail == self) out.push_back({e.head, e.distance_m});
    if (e.head == self) out.push_back({e.tail, e.distance_m});
  }
}

io::HeardStatus heard_status(const armada_wire_Status& s, double t_s) {
  return io::HeardStatus{.role = s.role,
                         .arm_id = s.arm_id,
                         .nonce = s.nonce,
                         .role_label = role_label(s.role),
                         .process = role_name(s.role, s.arm_id),
                         .state = state_name(s.state),
                         .step = s.step,
                         .formation_revision = s.formation_revision,
                         .text = std::string(s.text, strnlen(s.text, sizeof s.text)),
                         .pid = s.pid,
                         .host = std::string(s.host, strnlen(s.host, sizeof s.host)),
                         .t_s = t_s,
                         .stamp_ns = s.stamp_ns};
}

}  // namespace armada::runtime
