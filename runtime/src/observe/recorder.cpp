#include "armada/runtime/observe/recorder.hpp"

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
#include "armada/io/telemetry_messages.hpp"
#include "armada/runtime/observe/watcher.hpp"
#include "armada/runtime/shared/adapters.hpp"
#include "armada/runtime/shared/node.hpp"
#include "armada/runtime/shared/plant_life.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/topic_owner.hpp"

namespace armada::runtime {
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
// (runtime/shared/topic_owner.hpp), checked as they check them; others are counted as rejected.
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
           bool continue_record, dds::ShutdownSignal& shutdown)
      : spec_(scenario.spec),
        record_(out, spec_, "run", continue_record),
        scheduled_(io::scheduled_events(spec_)),
        node_(common, armada_wire_ROLE_RECORDER, 0, shutdown),
        watcher_(spec_, scenario.proto.name(), common.domain_id(), node_),
        status_reader_(node_.participant, node_.status_topic, runtime::status_reader_qos()),
        plant_({.appear_within = std::chrono::duration<double>(common.start_timeout_s()), .gone_after = std::nullopt},
               SteadyClock::now()) {
    const runtime::Mode mode = common.mode();
    for (const core::ArmSpec& arm : spec_.arms) {
      Arm a;
      a.id = arm.id;
      const dds::Qos per_step = runtime::per_step_qos(mode), per_step_reader = runtime::per_step_reader_qos(mode);
      const dds::Participant& participant_ = node_.participant;
      a.state = subscribe<armada_wire_JointState>(participant_, armada_wire_JointState_desc, runtime::state_topic(arm.id),
                                                  per_step, per_step_reader, armada_wire_ROLE_PLANT, 0);
      a.command = subscribe<armada_wire_TorqueCommand>(participant_, armada_wire_TorqueCommand_desc,
                                                       runtime::command_topic(arm.id), per_step, per_step_reader,
                                                       armada_wire_ROLE_AGENT, arm.id);
      a.ee = subscribe<armada_wire_EePosition>(participant_, armada_wire_EePosition_desc, runtime::ee_topic(arm.id),
                                               per_step, per_step_reader, armada_wire_ROLE_AGENT, arm.id);
      arms_.push_back(std::move(a));
    }
    (void)node_.status.publish(armada_wire_STATE_STARTING, 0, 0, "waiting for every writer");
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
  int run(dds::ShutdownSignal& shutdown) {
    std::optional<SteadyClock::time_point> plant_done;
    while (!shutdown.requested()) {
      poll();
      if (!ready_ && hears_every_writer()) {
        ready_ = true;
        (void)node_.status.publish(armada_wire_STATE_READY, 0, 0, "recording");
        if (gap_from_t_s_) mark_gap();
      }
      node_.pump_status();
      const runtime::PlantLife::End end = plant_.update(SteadyClock::now(), node_.board.plant());
      if (end == runtime::PlantLife::End::kNeverAppeared) {
        spdlog::error("{}: nothing to record (nothing written)", plant_.why());
        record_.abandon();  // an earlier record at this path stays as it was
        return kExitRuntime;
      }
      if (end != runtime::PlantLife::End::kNone && !plant_done) plant_done = SteadyClock::now();
      if (plant_done && SteadyClock::now() - *plant_done > kDrain) break;
      (void)node_.waitset.wait(DDS_MSECS(kPollPeriod.count()));
    }
    poll();
    node_.pump_status();
    (void)plant_.update(SteadyClock::now(), node_.board.plant());  // a DONE that came with the last samples
    // A record says how its run ended: with the plant's DONE it takes its final name; otherwise
    // (stopped by a signal, the plant failed or vanished) a last event says so, and it keeps the
    // .partial name, as the run's trajectory does.
    const bool whole = plant_.end() == runtime::PlantLife::End::kDone;
    if (!whole) {
      const std::string why =
          plant_.end() == runtime::PlantLife::End::kFailed ? "the plant FAILED: the run did not finish; this record ends there"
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
    (void)node_.status.publish(armada_wire_STATE_DONE, 0, 0, "wrote " + std::to_string(record_.message_count()) + " messages");
    spdlog::info("wrote {} messages ({} rejected samples){}", record_.message_count(), rejected_ + watcher_.rejected(),
                 whole ? "" : " into the .partial record");
    return kExitOk;
  }

 private:
  struct Arm {
    std::uint32_t id = 0;
    Subscription<armada_wire_JointState> state;
    Subscription<armada_wire_TorqueCommand> command;
    Subscription<armada_wire_EePosition> ee;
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
        record_.write(io::joint_state_message(s.arm_id, s.step, s.t_s, runtime::from_wire(s), s.stamp_ns));
        plant_t_s_ = std::max(plant_t_s_, s.t_s);
      });
      (void)a.command.reader->take_with([&](const armada_wire_TorqueCommand& c, const dds_sample_info_t& info) {
        if (!a.command.from_owner(info) || runtime::check(c, a.id) != nullptr) return (void)++rejected_;
        record_.write(io::command_message(c.arm_id, c.step, time_of(c.step), runtime::torque_from_wire(c),
                                          c.formation_revision, c.stamp_ns));
      });
      (void)a.ee.reader->take_with([&](const armada_wire_EePosition& p, const dds_sample_info_t& info) {
        if (!a.ee.from_owner(info) || runtime::check(p, a.id) != nullptr) return (void)++rejected_;
        record_.write(io::position_message(p.arm_id, p.step, time_of(p.step), runtime::position_from_wire(p), p.stamp_ns));
      });
    }
    watcher_.poll({.on_watch = [this](const armada_wire_ArmWatch& w) { take_watch(w); },
                   .on_formation = [this](const armada_wire_Formation& f) { take_formation(f); }});
    (void)status_reader_.take_with([&](const armada_wire_Status& s) {
      io::StatusLog::Written written = statuses_.take(runtime::heard_status(s, time_of(s.step)));
      if (written.status) write_in_order(*written.status, status_t_s_);
      for (tm::Event& e : written.events) write_in_order(e, events_t_s_);
    });
    while (next_event_ < scheduled_.size() && scheduled_[next_event_].t_s() <= plant_t_s_) {
      tm::Event e = scheduled_[next_event_++];
      e.set_stamp_ns(wall_ns());
      write_in_order(e, events_t_s_);
    }
  }

  [[nodiscard]] double time_of(std::uint64_t step) const { return spec_.time_of_step(static_cast<std::int64_t>(step)); }

  // Link health from the watch samples (best effort: a lost sample only delays an event).
  void take_watch(const armada_wire_ArmWatch& w) {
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
  }

  // Each revision once, as the processes accept it.
  void take_formation(const armada_wire_Formation& f) {
    const runtime::WireRevision r = runtime::from_wire(f);
    if (runtime::revision_problem(r) || !revisions_seen_.insert(r.revision).second) return;
    record_.write(io::formation_message(r.revision, r.t_effective_s, r.edges, plant_t_s_, f.stamp_ns));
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
  runtime::Node node_;
  runtime::Watcher watcher_;  // the watch samples and the formation
  dds::Reader<armada_wire_Status> status_reader_;  // every status, to record (the node's board keeps the latest)
  runtime::PlantLife plant_;
  bool ready_ = false;
  std::vector<Arm> arms_;
  std::set<std::uint32_t> revisions_seen_;
  io::LinkEvents links_{spec_};
  io::StatusLog statuses_;
  double plant_t_s_ = 0.0;
  double status_t_s_ = 0.0;  // the latest log time of each channel write_in_order keeps forward
  double events_t_s_ = 0.0;
  std::optional<double> gap_from_t_s_;  // a continued record's end, until its gap is marked
  std::uint64_t rejected_ = 0;
};

}  // namespace

int run_recorder(const CommonOptions& common, const io::LoadedScenario& scenario, const std::string& out,
                 bool continue_record, dds::ShutdownSignal& shutdown) {
  Recorder recorder(common, scenario, out, continue_record, shutdown);
  return recorder.run(shutdown);
}

}  // namespace armada::runtime
