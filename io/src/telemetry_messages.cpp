#include "armada/io/telemetry_messages.hpp"

namespace armada::io {

namespace tm = armada::telemetry;

tm::JointState joint_state_message(std::uint32_t arm_id, std::uint64_t step, double t_s, const core::ArmState& state,
                                   std::int64_t stamp_ns) {
  tm::JointState m;
  m.set_arm_id(arm_id);
  m.set_step(step);
  m.set_t_s(t_s);
  m.set_q1_rad(state.q(0));
  m.set_q2_rad(state.q(1));
  m.set_q1_dot_rad_s(state.q_dot(0));
  m.set_q2_dot_rad_s(state.q_dot(1));
  m.set_stamp_ns(stamp_ns);
  return m;
}

tm::TorqueCommand command_message(std::uint32_t arm_id, std::uint64_t step, double t_s, const core::Vec2& tau,
                                  std::uint32_t formation_revision, std::int64_t stamp_ns) {
  tm::TorqueCommand m;
  m.set_arm_id(arm_id);
  m.set_step(step);
  m.set_t_s(t_s);
  m.set_tau1_nm(tau(0));
  m.set_tau2_nm(tau(1));
  m.set_formation_revision(formation_revision);
  m.set_stamp_ns(stamp_ns);
  return m;
}

tm::EePosition position_message(std::uint32_t arm_id, std::uint64_t step, double t_s, const core::Vec2& p_world,
                                std::int64_t stamp_ns) {
  tm::EePosition m;
  m.set_arm_id(arm_id);
  m.set_step(step);
  m.set_t_s(t_s);
  m.set_x_m(p_world(0));
  m.set_y_m(p_world(1));
  m.set_stamp_ns(stamp_ns);
  return m;
}

StatusLog::Written StatusLog::take(const HeardStatus& s) {
  Written out;
  auto said = std::make_pair(s.state, s.text);
  auto& last = said_[{s.role, s.arm_id, s.nonce}];
  if (last == said) return out;
  last = std::move(said);
  tm::Status m;
  m.set_role(s.role_label);
  m.set_arm_id(s.arm_id);
  m.set_state(s.state);
  m.set_step(s.step);
  m.set_formation_revision(s.formation_revision);
  m.set_text(s.text);
  m.set_pid(s.pid);
  m.set_host(s.host);
  m.set_t_s(s.t_s);
  m.set_stamp_ns(s.stamp_ns);
  out.status = std::move(m);
  tm::Event e;
  e.set_t_s(s.t_s);
  e.set_kind("process");
  e.set_subject(s.process);
  e.set_text(s.process + " " + s.state + (s.text.empty() ? "" : ": " + s.text));
  e.set_stamp_ns(s.stamp_ns);
  // Another process for the same role: the earlier one ended (a death and a start again under
  // --respawn, a scheduled restart, or a plant resumed from its checkpoint).
  const auto process = std::make_pair(s.pid, s.host);
  if (const auto seen = processes_.find({s.role, s.arm_id}); seen != processes_.end() && seen->second != process) {
    tm::Event again = e;
    again.set_kind("restart");
    again.set_text(s.process + " started again as pid " + std::to_string(s.pid) + " on " + s.host + ": pid " +
                   std::to_string(seen->second.first) + " on " + seen->second.second + " ended");
    out.events.push_back(std::move(again));
  }
  processes_[{s.role, s.arm_id}] = process;
  out.events.push_back(std::move(e));
  return out;
}

}  // namespace armada::io
