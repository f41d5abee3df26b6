// armada-recorder SCENARIO --domain D --out FILE: writes record.mcap of a distributed run from
// what crosses DDS. It subscribes like any other participant — to every arm's joint states,
// commands and end-effector positions, its watch samples (link health), the formation and the
// status topic — so it records a
// run on this host or across hosts; it publishes nothing. It ends when the plant reports DONE
// or FAILED (after a short drain of what is still in flight) or on SIGINT/SIGTERM, and then
// finishes the file. `armada run --record` starts it beside a run; `armada record` runs it.
#include <algorithm>
#include <chrono>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <thread>
#include <tuple>

#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include "armada/io/scenario.hpp"
#include "armada/io/telemetry.hpp"
#include "armada/runtime/shared/adapters.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/status.hpp"
#include "armada/runtime/shared/topic_owner.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"

namespace armada {
namespace {

namespace tm = armada::telemetry;
using runtime::SteadyClock;

// How often the recorder takes what arrived; the readers keep every sample in between.
constexpr std::chrono::milliseconds kPollPeriod{5};
// After the plant's DONE, what is still in flight arrives within this.
constexpr std::chrono::milliseconds kDrain{500};

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// The record holds what the processes could use: samples of the topic's own process only
// (runtime/topic_owner.hpp), checked as they check them; others are counted as rejected.
template <typename T>
struct Subscription {
  std::unique_ptr<dds::Topic<T>> topic;
  std::unique_ptr<dds::Reader<T>> reader;
  std::unique_ptr<runtime::TopicOwner> owner;
  [[nodiscard]] bool from_owner(const dds_sample_info_t& info) const { return owner->wrote(reader->handle(), info); }
};

template <typename T>
Subscription<T> subscribe(const dds::Participant& p, const dds_topic_descriptor_t& desc, const std::string& name,
                          const dds::Qos& topic_qos, const dds::Qos& reader_qos, std::uint32_t owner_role,
                          std::uint32_t owner_arm) {
  Subscription<T> s;
  s.topic = std::make_unique<dds::Topic<T>>(p, desc, name, topic_qos);
  s.reader = std::make_unique<dds::Reader<T>>(p, *s.topic, reader_qos);
  s.owner = std::make_unique<runtime::TopicOwner>(owner_role, owner_arm);
  return s;
}

class Recorder {
 public:
  Recorder(const runtime::CommonOptions& common, const io::LoadedScenario& scenario, const std::string& out,
           bool continue_record)
      : spec_(scenario.spec),
        record_(out, spec_, "run", continue_record),
        scheduled_(io::scheduled_events(spec_)),
        participant_(common.domain_id()),
        formation_topic_(participant_, armada_wire_Formation_desc, runtime::kFormationTopic, runtime::formation_qos()),
        status_topic_(participant_, armada_wire_Status_desc, runtime::kStatusTopic, runtime::status_writer_qos()),
        formation_reader_(participant_, formation_topic_, runtime::formation_reader_qos()),
        status_reader_(participant_, status_topic_, runtime::status_reader_qos()),
        status_(participant_, status_topic_, runtime::make_identity(armada_wire_ROLE_RECORDER, 0)) {
    const runtime::Mode mode = common.mode();
    for (const core::ArmSpec& arm : spec_.arms) {
      Arm a;
      a.id = arm.id;
      const dds::Qos per_step = runtime::per_step_qos(mode), per_step_reader = runtime::per_step_reader_qos(mode);
      a.state = subscribe<armada_wire_JointState>(participant_, armada_wire_JointState_desc, runtime::state_topic(arm.id),
                                                  per_step, per_step_reader, armada_wire_ROLE_PLANT, 0);
      a.command = subscribe<armada_wire_TorqueCommand>(participant_, armada_wire_TorqueCommand_desc,
                                                       runtime::command_topic(arm.id), per_step, per_step_reader,
                                                       armada_wire_ROLE_AGENT, arm.id);
      a.ee = subscribe<armada_wire_EePosition>(participant_, armada_wire_EePosition_desc, runtime::ee_topic(arm.id),
                                               per_step, per_step_reader, armada_wire_ROLE_AGENT, arm.id);
      a.watch = subscribe<armada_wire_ArmWatch>(participant_, armada_wire_ArmWatch_desc, runtime::watch_topic(arm.id),
                                                runtime::watch_qos(), runtime::watch_qos(), armada_wire_ROLE_AGENT,
                                                arm.id);
      arms_.push_back(std::move(a));
    }
    (void)status_.publish(armada_wire_STATE_STARTING, 0, 0, "waiting for every writer");
    if (const io::McapContinued& c = record_.continued(); c.continued) {
      // Each channel runs forward in log time: the continued record's go on from where it ended.
      const double last_t_s = static_cast<double>(c.last_log_time_ns) * 1e-9;
      status_t_s_ = events_t_s_ = plant_t_s_ = last_t_s;
      gap_from_t_s_ = last_t_s;
      spdlog::warn("continuing {}.partial: {} whole messages up to t = {:.3f} s kept, {} bytes after them cut", out,
                   c.messages, last_t_s, c.bytes_cut);
    }
  }

  // Records until the plant is done (or shutdown); returns the exit code.
  int run(dds::ShutdownSignal& shutdown, double start_timeout_s) {
    const auto started = SteadyClock::now();
    std::optional<SteadyClock::time_point> plant_done;
    while (!shutdown.requested()) {
      poll();
      if (!ready_ && hears_every_writer()) {
        ready_ = true;
        (void)status_.publish(armada_wire_STATE_READY, 0, 0, "recording");
        if (gap_from_t_s_) mark_gap();
      }
      status_.heartbeat();
      if (plant_finished_ && !plant_done) plant_done = SteadyClock::now();
      if (plant_done && SteadyClock::now() - *plant_done > kDrain) break;
      if (!plant_seen_ && SteadyClock::now() - started > std::chrono::duration<double>(start_timeout_s)) {
        spdlog::error("no plant on this domain within {} s: nothing to record (nothing written)", start_timeout_s);
        record_.abandon();  // an earlier record at this path stays as it was
        return kExitRuntime;
      }
      std::this_thread::sleep_for(kPollPeriod);
    }
    poll();
    // A record says how its run ended: with the plant's DONE it takes its final name; otherwise
    // (stopped by a signal, the plant failed or vanished) a last event says so, and it keeps the
    // .partial name, as the run's trajectory does.
    const bool whole = plant_finished_ && !plant_failed_;
    if (!whole) {
      const std::string why =
          plant_failed_ ? "the plant FAILED: the run did not finish; this record ends there"
                        : "recorder stopped" +
                              (shutdown.signal_number() > 0 ? " by signal " + std::to_string(shutdown.signal_number()) : "") +
                              " before the plant's end: the run did not finish; this record is cut short";
      tm::Event e;
      e.set_t_s(plant_t_s_);
      e.set_kind("record");
      e.set_subject("recorder");
      e.set_text(why);
      write_in_order(e, events_t_s_);
      spdlog::warn("{}", why);
    }
    record_.finish(whole);
    (void)status_.publish(armada_wire_STATE_DONE, 0, 0, "wrote " + std::to_string(record_.message_count()) + " messages");
    spdlog::info("wrote {} messages ({} rejected samples){}", record_.message_count(), rejected_,
                 whole ? "" : " into the .partial record");
    return kExitOk;
  }

 private:
  struct Arm {
    std::uint32_t id = 0;
    Subscription<armada_wire_JointState> state;
    Subscription<armada_wire_TorqueCommand> command;
    Subscription<armada_wire_EePosition> ee;
    Subscription<armada_wire_ArmWatch> watch;
  };

  // Every arm's joint-state, command and position writer is matched (the plant waits for this
  // when the run is recorded, so step 0 is in the record).
  [[nodiscard]] bool hears_every_writer() const {
    return std::all_of(arms_.begin(), arms_.end(), [](const Arm& a) {
      return a.state.owner->matched(a.state.reader->handle()) && a.command.owner->matched(a.command.reader->handle()) &&
             a.ee.owner->matched(a.ee.reader->handle());
    });
  }

  void poll() {
    for (Arm& a : arms_) {
      (void)a.state.reader->take_with([&](const armada_wire_JointState& s, const dds_sample_info_t& info) {
        if (!a.state.from_owner(info) || runtime::check(s, a.id) != nullptr) return (void)++rejected_;
        tm::JointState m;
        m.set_arm_id(s.arm_id);
        m.set_step(s.step);
        m.set_t_s(s.t_s);
        m.set_q1_rad(s.q_rad[0]);
        m.set_q2_rad(s.q_rad[1]);
        m.set_q1_dot_rad_s(s.q_dot_rad_s[0]);
        m.set_q2_dot_rad_s(s.q_dot_rad_s[1]);
        m.set_stamp_ns(s.stamp_ns);
        record_.write(m);
        plant_t_s_ = std::max(plant_t_s_, s.t_s);
      });
      (void)a.command.reader->take_with([&](const armada_wire_TorqueCommand& c, const dds_sample_info_t& info) {
        if (!a.command.from_owner(info) || runtime::check(c, a.id) != nullptr) return (void)++rejected_;
        tm::TorqueCommand m;
        m.set_arm_id(c.arm_id);
        m.set_step(c.step);
        m.set_t_s(spec_.time_of_step(static_cast<std::int64_t>(c.step)));
        m.set_tau1_nm(c.tau_nm[0]);
        m.set_tau2_nm(c.tau_nm[1]);
        m.set_formation_revision(c.formation_revision);
        m.set_stamp_ns(c.stamp_ns);
        record_.write(m);
      });
      (void)a.ee.reader->take_with([&](const armada_wire_EePosition& p, const dds_sample_info_t& info) {
        if (!a.ee.from_owner(info) || runtime::check(p, a.id) != nullptr) return (void)++rejected_;
        tm::EePosition m;
        m.set_arm_id(p.arm_id);
        m.set_step(p.step);
        m.set_t_s(spec_.time_of_step(static_cast<std::int64_t>(p.step)));
        m.set_x_m(p.p_world_m[0]);
        m.set_y_m(p.p_world_m[1]);
        m.set_stamp_ns(p.stamp_ns);
        record_.write(m);
      });
      // Link health from the watch samples (best effort: a lost sample only delays an event).
      (void)a.watch.reader->take_with([&](const armada_wire_ArmWatch& w, const dds_sample_info_t& info) {
        if (!a.watch.from_owner(info) || runtime::check(w, a.id) != nullptr) return (void)++rejected_;
        core::NeighbourAges ages;
        for (std::uint32_t i = 0; i < w.neighbours._length; ++i) {
          ages.emplace_back(w.neighbours._buffer[i].arm_id, w.neighbours._buffer[i].steps_behind);
        }
        std::vector<tm::Event> changes;
        links_.observe(w.arm_id, static_cast<std::int64_t>(w.step), ages, changes);
        for (tm::Event& e : changes) {
          e.set_stamp_ns(w.stamp_ns);
          write_in_order(e, events_t_s_);
        }
      });
    }
    (void)formation_reader_.take_with([&](const armada_wire_Formation& f, const dds_sample_info_t& info) {
      if (!formation_owner_.wrote(formation_reader_.handle(), info)) return (void)++rejected_;
      const runtime::WireRevision r = runtime::from_wire(f);
      if (runtime::revision_problem(r) || !revisions_seen_.insert(r.revision).second) return;
      tm::Formation m;
      m.set_revision(r.revision);
      m.set_t_effective_s(r.t_effective_s);
      for (const runtime::WireEdge& e : r.edges) {
        tm::FormationEdge* edge = m.add_edges();
        edge->set_tail(e.tail);
        edge->set_head(e.head);
        edge->set_distance_m(e.distance_m);
      }
      m.set_t_s(plant_t_s_);
      m.set_stamp_ns(f.stamp_ns);
      record_.write(m);
    });
    (void)status_reader_.take_with([&](const armada_wire_Status& s) { take_status(s); });
    while (next_event_ < scheduled_.size() && scheduled_[next_event_].t_s() <= plant_t_s_) {
      tm::Event e = scheduled_[next_event_++];
      e.set_stamp_ns(wall_ns());
      write_in_order(e, events_t_s_);
    }
  }

  // A status is recorded when it says something new (heartbeats repeat the last one).
  void take_status(const armada_wire_Status& s) {
    const std::string role = runtime::role_label(s.role);
    const std::string text(s.text, strnlen(s.text, sizeof s.text));
    const auto key = std::make_tuple(s.role, s.arm_id, s.nonce);
    const auto said = std::make_tuple(s.state, text);
    if (const auto it = last_status_.find(key); it != last_status_.end() && it->second == said) return;
    last_status_[key] = said;
    if (s.role == armada_wire_ROLE_PLANT) {
      plant_seen_ = true;
      if (s.state == armada_wire_STATE_DONE || s.state == armada_wire_STATE_FAILED) plant_finished_ = true;
      if (s.state == armada_wire_STATE_FAILED) plant_failed_ = true;
    }
    const double t = spec_.time_of_step(static_cast<std::int64_t>(s.step));
    tm::Status m;
    m.set_role(role);
    m.set_arm_id(s.arm_id);
    m.set_state(runtime::state_name(s.state));
    m.set_step(s.step);
    m.set_formation_revision(s.formation_revision);
    m.set_text(text);
    m.set_pid(s.pid);
    m.set_host(std::string(s.host, strnlen(s.host, sizeof s.host)));
    m.set_t_s(t);
    m.set_stamp_ns(s.stamp_ns);
    write_in_order(m, status_t_s_);
    tm::Event e;
    e.set_t_s(t);
    e.set_kind("process");
    e.set_subject(runtime::role_name(s.role, s.arm_id));
    e.set_text(runtime::role_name(s.role, s.arm_id) + " " + runtime::state_name(s.state) + (text.empty() ? "" : ": " + text));
    e.set_stamp_ns(s.stamp_ns);
    // Another process for the same role: the earlier one ended (a death and a start again under
    // --respawn, a scheduled restart, or a plant resumed from its checkpoint).
    const std::string host(s.host, strnlen(s.host, sizeof s.host));
    const auto process = std::make_pair(s.pid, host);
    auto& seen = processes_[{s.role, s.arm_id}];
    if (seen && *seen != process) {
      tm::Event again = e;
      again.set_kind("restart");
      again.set_text(runtime::role_name(s.role, s.arm_id) + " started again as pid " + std::to_string(s.pid) +
                     " on " + host + ": pid " + std::to_string(seen->first) + " on " + seen->second + " ended");
      write_in_order(again, events_t_s_);
    }
    seen = process;
    write_in_order(e, events_t_s_);
  }

  // A continued record: what was not recorded (the dead recorder's buffer, and while none ran)
  // is named as a gap in the events, from the last whole message to the plant's time now.
  void mark_gap() {
    tm::Event e;
    e.set_t_s(std::max(plant_t_s_, *gap_from_t_s_));
    e.set_kind("record");
    e.set_subject("recorder");
    e.set_text(fmt::format("recorder started again: nothing recorded from t = {:.3f} s to t = {:.3f} s (a gap in "
                           "this record)",
                           *gap_from_t_s_, std::max(plant_t_s_, *gap_from_t_s_)));
    write_in_order(e, events_t_s_);
    spdlog::warn("{}", e.text());
    gap_from_t_s_.reset();
  }

  // The status and events channels gather what several processes said in the order it was heard,
  // not in step order (an agent's DONE of step 1980 came after the plant's of step 2000), and a
  // record's channel runs forward in log time, as players stream it. So what is heard late is
  // shown when it was heard: at the time its channel has reached (a status's step still says
  // when it was said).
  template <typename Message>
  void write_in_order(Message& m, double& channel_t_s) {
    channel_t_s = std::max(channel_t_s, m.t_s());
    m.set_t_s(channel_t_s);
    record_.write(m);
  }

  const core::SystemSpec& spec_;
  io::TelemetryRecord record_;
  std::vector<tm::Event> scheduled_;
  std::size_t next_event_ = 0;
  bool plant_failed_ = false;
  dds::Participant participant_;
  dds::Topic<armada_wire_Formation> formation_topic_;
  dds::Topic<armada_wire_Status> status_topic_;
  dds::Reader<armada_wire_Formation> formation_reader_;
  runtime::TopicOwner formation_owner_{armada_wire_ROLE_COORDINATOR, 0};
  dds::Reader<armada_wire_Status> status_reader_;
  runtime::StatusPublisher status_;
  bool ready_ = false;
  std::vector<Arm> arms_;
  std::set<std::uint32_t> revisions_seen_;
  io::LinkEvents links_{spec_};
  std::map<std::tuple<std::uint32_t, std::uint32_t, std::uint64_t>, std::tuple<std::uint32_t, std::string>> last_status_;
  double plant_t_s_ = 0.0;
  double status_t_s_ = 0.0;  // the latest log time of each channel write_in_order keeps forward
  double events_t_s_ = 0.0;
  std::optional<double> gap_from_t_s_;  // a continued record's end, until its gap is marked
  // The process each role was last heard from, (pid, host), to see it replaced.
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::optional<std::pair<std::int32_t, std::string>>> processes_;
  bool plant_seen_ = false;
  bool plant_finished_ = false;
  std::uint64_t rejected_ = 0;
};

}  // namespace
}  // namespace armada

int main(int argc, char** argv) {
  std::string out = "record.mcap";
  bool continue_record = false;
  return armada::runtime::process_main(
      argc, argv,
      {.program = "armada record",
       .about = "armada record: writes record.mcap of a distributed run from what crosses DDS (subscribes only).",
       .log_name = [] { return std::string("recorder"); },
       .in_the_loop = false,  // an observer: never above the loop
       .keeps_up_in_lockstep = true,
       .role = armada::runtime::options::kRecorder},
      [&](CLI::App& app) {
        app.add_option("--out", out, "MCAP file to write")->capture_default_str();
        app.add_flag("--continue", continue_record,
                     "Go on with OUT.partial, the record a killed recorder of this run left (armada run --respawn "
                     "starts a recorder again so); the gap is marked in its events");
      },
      [&](const armada::runtime::CommonOptions& common, armada::dds::ShutdownSignal& shutdown) {
        const armada::io::LoadedScenario scenario =
            armada::io::load_scenario(common.scenario_path, {.check_reachability = false});
        armada::io::check_record_destination(out, common.scenario_path);
        armada::Recorder recorder(common, scenario, out, continue_record);
        return recorder.run(shutdown, common.start_timeout_s());
      });
}
