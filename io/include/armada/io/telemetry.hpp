// record.mcap for a scenario: the channels every armada record has (the same for `sim` and
// `run`), and one call per kind of sample. Log time is the sample's simulated time, so a
// record of `sim` and one of `run` line up; publish time is when it was made (wall clock).
//   /arm<id>/joint_state   armada.telemetry.JointState     the plant's state, every step
//   /arm<id>/command       armada.telemetry.TorqueCommand  the agent's command, every step
//   /arm<id>/ee_position   armada.telemetry.EePosition     what the agent sent its neighbours
//   /formation             armada.telemetry.Formation      each revision, when it is published
//   /status                armada.telemetry.Status         process states as they change
//   /events                armada.telemetry.Event          faults, revisions, process events
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "armada/core/closed_loop.hpp"
#include "armada/core/system.hpp"
#include "armada/io/mcap.hpp"
#include "telemetry.pb.h"

namespace armada::io {

class TelemetryRecord {
 public:
  // `source` is "sim" or "run", kept in each channel's metadata.
  // `continue_partial`: go on with the .partial a killed recorder left (McapWriter's).
  TelemetryRecord(const std::string& path, const core::SystemSpec& spec, const std::string& source,
                  bool continue_partial = false);

  void write(const armada::telemetry::JointState& m);
  void write(const armada::telemetry::TorqueCommand& m);
  void write(const armada::telemetry::EePosition& m);
  void write(const armada::telemetry::Formation& m);
  void write(const armada::telemetry::Status& m);
  void write(const armada::telemetry::Event& m);
  void finish(bool whole = true) { mcap_.finish(whole); }
  void abandon() { mcap_.abandon(); }

  // Samples on an arm id the scenario does not have are not written; counted here.
  [[nodiscard]] std::uint64_t unknown_arm_samples() const { return unknown_arm_; }
  [[nodiscard]] std::uint64_t message_count() const { return mcap_.message_count(); }
  [[nodiscard]] const McapContinued& continued() const { return mcap_.continued(); }

 private:
  struct ArmChannels {
    std::uint16_t joint_state, command, ee_position;
  };
  const ArmChannels* arm(std::uint32_t id);

  McapWriter mcap_;
  std::map<std::uint32_t, ArmChannels> arms_;
  std::uint16_t formation_ = 0, status_ = 0, events_ = 0;
  std::uint64_t unknown_arm_ = 0;
};

// Link health changes as /events records them: at each watch step (core::watch_every_steps), the
// age of each neighbour's data an agent's command used, graded by core::link_health; an event
// when a link's grade changes (every link starts ok, so ideal links give none). armada sim and
// the recorder (from the watch samples) use the same bookkeeping.
class LinkEvents {
 public:
  explicit LinkEvents(const core::SystemSpec& spec);
  // The ages of `to`'s neighbours' data at step k; appends an Event per link whose grade changed.
  void observe(std::uint32_t to, std::int64_t step, const core::NeighbourAges& ages,
               std::vector<armada::telemetry::Event>& out);

 private:
  double period_s_;
  std::int64_t lost_after_steps_;
  std::map<std::pair<std::uint32_t, std::uint32_t>, core::LinkHealth> health_;  // (from, to)
};

// `armada sim --record`: what the simulator computed, step by step, on the same channels as
// the distributed recorder. observe() after each step's commands (simulate's on_sample).
class SimRecorder {
 public:
  SimRecorder(const std::string& path, const core::SystemSpec& spec);
  void observe(const core::ClosedLoop& loop);
  // The plant's DONE status, then the file's summary and footer.
  void finish(double t_final_s);

 private:
  void status(const std::string& state, double t_s, std::uint64_t step);

  const core::SystemSpec& spec_;
  TelemetryRecord record_;
  std::vector<armada::telemetry::Event> scheduled_;
  std::size_t next_event_ = 0;
  std::vector<std::uint64_t> watchdog_engagements_;
  std::int64_t watch_every_;
  LinkEvents links_;
  std::uint64_t last_step_ = 0;
};

// What the scenario itself schedules, in time order: each formation revision after the first
// taking effect, each actuator fault. Both recorders write these when the run reaches them.
[[nodiscard]] std::vector<armada::telemetry::Event> scheduled_events(const core::SystemSpec& spec);

// Every revision of the scenario as the coordinator publishes it.
[[nodiscard]] std::vector<armada::telemetry::Formation> formation_messages(const core::SystemSpec& spec);

// Nanoseconds of simulated time (what a record's log time is), never negative.
[[nodiscard]] std::uint64_t log_time_ns(double t_s);

}  // namespace armada::io
