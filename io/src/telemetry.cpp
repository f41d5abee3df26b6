#include "armada/io/telemetry.hpp"

#include <algorithm>
#include <chrono>

#include <unistd.h>
#include <cmath>

namespace armada::io {

std::uint64_t log_time_ns(double t_s) {
  if (!(t_s > 0.0)) return 0;
  return static_cast<std::uint64_t>(std::llround(t_s * 1e9));
}

namespace {
std::uint64_t publish_ns(std::int64_t stamp_ns) { return stamp_ns > 0 ? static_cast<std::uint64_t>(stamp_ns) : 0; }
}  // namespace

std::vector<armada::telemetry::Event> scheduled_events(const core::SystemSpec& spec) {
  std::vector<armada::telemetry::Event> out;
  for (std::size_t r = 1; r < spec.formations.size(); ++r) {
    armada::telemetry::Event& e = out.emplace_back();
    e.set_t_s(spec.formations[r].t_effective_s);
    e.set_kind("revision");
    e.set_subject("revision " + std::to_string(spec.formations[r].revision));
    e.set_text("formation revision " + std::to_string(spec.formations[r].revision) + " takes effect");
  }
  for (const core::ActuatorFault& f : spec.faults.actuators) {
    armada::telemetry::Event& e = out.emplace_back();
    e.set_t_s(f.t_s);
    e.set_kind("actuator fault");
    e.set_subject("arm " + std::to_string(f.arm_id));
    e.set_text("joint 1 of arm " + std::to_string(f.arm_id) + " delivers no torque from here on");
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.t_s() < b.t_s(); });
  return out;
}

std::vector<armada::telemetry::Formation> formation_messages(const core::SystemSpec& spec) {
  std::vector<armada::telemetry::Formation> out;
  for (const core::FormationRevision& r : spec.formations) {
    armada::telemetry::Formation& m = out.emplace_back();
    m.set_revision(r.revision);
    m.set_t_effective_s(r.t_effective_s);
    for (const core::Edge& e : r.edges) {
      armada::telemetry::FormationEdge* edge = m.add_edges();
      edge->set_tail(spec.arms[static_cast<std::size_t>(e.tail)].id);
      edge->set_head(spec.arms[static_cast<std::size_t>(e.head)].id);
      edge->set_distance_m(e.distance_m);
    }
  }
  return out;
}

TelemetryRecord::TelemetryRecord(const std::string& path, const core::SystemSpec& spec, const std::string& source,
                                 bool continue_partial)
    : mcap_(path, 1u << 20, continue_partial) {
  const std::map<std::string, std::string> meta = {{"source", source}};
  const std::uint16_t joint_state = mcap_.add_schema(*armada::telemetry::JointState::descriptor());
  const std::uint16_t command = mcap_.add_schema(*armada::telemetry::TorqueCommand::descriptor());
  const std::uint16_t ee = mcap_.add_schema(*armada::telemetry::EePosition::descriptor());
  for (const core::ArmSpec& a : spec.arms) {
    const std::string prefix = "/arm" + std::to_string(a.id);
    arms_[a.id] = ArmChannels{mcap_.add_channel(joint_state, prefix + "/joint_state", meta),
                              mcap_.add_channel(command, prefix + "/command", meta),
                              mcap_.add_channel(ee, prefix + "/ee_position", meta)};
  }
  formation_ = mcap_.add_channel(mcap_.add_schema(*armada::telemetry::Formation::descriptor()), "/formation", meta);
  status_ = mcap_.add_channel(mcap_.add_schema(*armada::telemetry::Status::descriptor()), "/status", meta);
  events_ = mcap_.add_channel(mcap_.add_schema(*armada::telemetry::Event::descriptor()), "/events", meta);
}

const TelemetryRecord::ArmChannels* TelemetryRecord::arm(std::uint32_t id) {
  const auto it = arms_.find(id);
  if (it == arms_.end()) {
    ++unknown_arm_;
    return nullptr;
  }
  return &it->second;
}

void TelemetryRecord::write(const armada::telemetry::JointState& m) {
  if (const ArmChannels* c = arm(m.arm_id())) mcap_.write(c->joint_state, log_time_ns(m.t_s()), publish_ns(m.stamp_ns()), m);
}
void TelemetryRecord::write(const armada::telemetry::TorqueCommand& m) {
  if (const ArmChannels* c = arm(m.arm_id())) mcap_.write(c->command, log_time_ns(m.t_s()), publish_ns(m.stamp_ns()), m);
}
void TelemetryRecord::write(const armada::telemetry::EePosition& m) {
  if (const ArmChannels* c = arm(m.arm_id())) mcap_.write(c->ee_position, log_time_ns(m.t_s()), publish_ns(m.stamp_ns()), m);
}
void TelemetryRecord::write(const armada::telemetry::Formation& m) {
  mcap_.write(formation_, log_time_ns(m.t_s()), publish_ns(m.stamp_ns()), m);
}
void TelemetryRecord::write(const armada::telemetry::Status& m) {
  mcap_.write(status_, log_time_ns(m.t_s()), publish_ns(m.stamp_ns()), m);
}
void TelemetryRecord::write(const armada::telemetry::Event& m) {
  mcap_.write(events_, log_time_ns(m.t_s()), publish_ns(m.stamp_ns()), m);
}

}  // namespace armada::io

namespace armada::io {
namespace {
std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}
}  // namespace

LinkEvents::LinkEvents(const core::SystemSpec& spec)
    : period_s_(spec.control_period_s),
      lost_after_steps_(std::llround(spec.faults.watchdog.timeout_s / spec.control_period_s)) {}

void LinkEvents::observe(std::uint32_t to, std::int64_t step, const core::NeighbourAges& ages,
                         std::vector<armada::telemetry::Event>& out) {
  for (const auto& [from, age] : ages) {
    const core::LinkHealth now = core::link_health(age, lost_after_steps_);
    const auto [it, inserted] = health_.try_emplace({from, to}, core::LinkHealth::kOk);
    if (it->second == now) continue;
    it->second = now;
    armada::telemetry::Event& e = out.emplace_back();
    e.set_t_s(static_cast<double>(step) * period_s_);
    e.set_kind("link");
    e.set_subject("agent " + std::to_string(from) + " -> agent " + std::to_string(to));
    e.set_text(std::string(core::link_health_name(now)) + ": agent " + std::to_string(to) + " used agent " +
               std::to_string(from) + "'s position " +
               (age < 0 ? std::string("(none yet)") : std::to_string(age) + " steps old"));
  }
}

SimRecorder::SimRecorder(const std::string& path, const core::SystemSpec& spec)
    : spec_(spec),
      record_(path, spec, "sim"),
      scheduled_(scheduled_events(spec)),
      watchdog_engagements_(spec.arms.size(), 0),
      watch_every_(core::watch_every_steps(spec.control_period_s)),
      links_(spec) {}

void SimRecorder::status(const std::string& state, double t_s, std::uint64_t step) {
  armada::telemetry::Status s;
  s.set_role("plant");
  s.set_state(state);
  s.set_step(step);
  s.set_formation_revision(spec_.revision_at(t_s).revision);
  s.set_text("armada sim");
  s.set_pid(static_cast<std::int32_t>(::getpid()));
  s.set_t_s(t_s);
  s.set_stamp_ns(wall_ns());
  record_.write(s);
}

void SimRecorder::observe(const core::ClosedLoop& loop) {
  const auto step = static_cast<std::uint64_t>(loop.step());
  const double t = loop.time_s();
  const std::int64_t stamp = wall_ns();
  last_step_ = step;
  if (step == 0) {
    // The coordinator publishes every revision at the start; the plant then reports running.
    for (armada::telemetry::Formation f : formation_messages(spec_)) {
      f.set_stamp_ns(stamp);
      record_.write(f);
    }
    status("RUNNING", t, step);
  }
  while (next_event_ < scheduled_.size() && scheduled_[next_event_].t_s() <= t) {
    armada::telemetry::Event e = scheduled_[next_event_++];
    e.set_stamp_ns(stamp);
    record_.write(e);
  }
  for (std::size_t i = 0; i < spec_.arms.size(); ++i) {
    const std::uint32_t id = spec_.arms[i].id;
    const core::ArmState& s = loop.states()[i];
    armada::telemetry::JointState js;
    js.set_arm_id(id);
    js.set_step(step);
    js.set_t_s(t);
    js.set_q1_rad(s.q[0]);
    js.set_q2_rad(s.q[1]);
    js.set_q1_dot_rad_s(s.q_dot[0]);
    js.set_q2_dot_rad_s(s.q_dot[1]);
    js.set_stamp_ns(stamp);
    record_.write(js);
    const auto at = static_cast<Eigen::Index>(2 * i);
    armada::telemetry::EePosition ee;
    ee.set_arm_id(id);
    ee.set_step(step);
    ee.set_t_s(t);
    ee.set_x_m(loop.p_world_published()[at]);
    ee.set_y_m(loop.p_world_published()[at + 1]);
    ee.set_stamp_ns(stamp);
    record_.write(ee);
    armada::telemetry::TorqueCommand c;
    c.set_arm_id(id);
    c.set_step(step);
    c.set_t_s(t);
    c.set_tau1_nm(loop.tau_commanded()[i][0]);
    c.set_tau2_nm(loop.tau_commanded()[i][1]);
    c.set_formation_revision(loop.formation().revision);
    c.set_stamp_ns(stamp);
    record_.write(c);
    // The plant's watchdog going over to the safe torque (what the plant's log says in a run).
    const std::uint64_t engagements = loop.watchdog_stats()[i].engagements;
    if (engagements > watchdog_engagements_[i]) {
      armada::telemetry::Event e;
      e.set_t_s(t);
      e.set_kind("watchdog");
      e.set_subject("arm " + std::to_string(id));
      e.set_text("no fresh command: the plant applies the safe torque");
      e.set_stamp_ns(stamp);
      record_.write(e);
    }
    watchdog_engagements_[i] = engagements;
  }
  if (static_cast<std::int64_t>(step) % watch_every_ == 0) {
    std::vector<armada::telemetry::Event> changes;
    for (std::size_t i = 0; i < spec_.arms.size(); ++i) {
      links_.observe(spec_.arms[i].id, static_cast<std::int64_t>(step), loop.agent(i).neighbour_ages(), changes);
    }
    for (armada::telemetry::Event& e : changes) {
      e.set_stamp_ns(stamp);
      record_.write(e);
    }
  }
}

void SimRecorder::finish(double t_final_s) {
  status("DONE", t_final_s, last_step_);
  record_.finish();
}

}  // namespace armada::io
