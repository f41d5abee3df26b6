#include "armada/runtime/agent/agent_process.hpp"

#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <spdlog/spdlog.h>

#include "armada/core/digest.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/agent/agent_node.hpp"
#include "armada/runtime/shared/node.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/topic_owner.hpp"

namespace armada::runtime {
namespace {

using runtime::SteadyClock;

struct NeighbourLink {
  std::unique_ptr<dds::Topic<armada_wire_EePosition>> topic;
  std::unique_ptr<runtime::TopicOwner> owner;  // the neighbour's agent: the only writer used (outlives the reader)
  std::unique_ptr<dds::Reader<armada_wire_EePosition>> reader;
};

class Agent {
 public:
  Agent(const runtime::CommonOptions& common, const runtime::AgentOptions& options, const core::SystemSpec& spec,
        const core::ArmSpec& arm, dds::ShutdownSignal& shutdown)
      : common_(common),
        options_(options),
        arm_(arm),
        network_(spec.network),
        period_s_(spec.control_period_s),
        mode_(common.mode()),
        fault_(spec.faults.actuator_fault(arm.id) ? std::optional(*spec.faults.actuator_fault(arm.id)) : std::nullopt),
        log_(spdlog::default_logger()->clone("agent " + std::to_string(arm.id))),
        rejections_("agent " + std::to_string(arm.id)),
        formation_(options.arm_id),
        shutdown_(shutdown),
        housekeeping_(options.arm_id, options.idle_timeout_s, options.plant_lost_timeout_s, *log_),
        node_(common, armada_wire_ROLE_AGENT, options.arm_id, shutdown),
        state_topic_(node_.participant, armada_wire_JointState_desc, runtime::state_topic(options.arm_id),
                     runtime::per_step_qos(mode_)),
        command_topic_(node_.participant, armada_wire_TorqueCommand_desc, runtime::command_topic(options.arm_id),
                       runtime::per_step_qos(mode_)),
        ee_topic_(node_.participant, armada_wire_EePosition_desc, runtime::ee_topic(options.arm_id),
                  runtime::per_step_qos(mode_)),
        watch_topic_(node_.participant, armada_wire_ArmWatch_desc, runtime::watch_topic(options.arm_id),
                     runtime::watch_qos()),
        state_reader_(node_.participant, state_topic_, runtime::per_step_reader_qos(mode_),
                      [this] { on_sample([this] { take_state(); }); }),
        command_writer_(node_.participant, command_topic_, runtime::owner_qos(armada_wire_ROLE_AGENT, options.arm_id)),
        ee_writer_(node_.participant, ee_topic_, runtime::owner_qos(armada_wire_ROLE_AGENT, options.arm_id)),
        watch_writer_(node_.participant, watch_topic_, runtime::owner_qos(armada_wire_ROLE_AGENT, options.arm_id)),
        formation_reader_(node_.participant, node_.formation_topic, runtime::formation_reader_qos()) {
    formation_reader_.set_status_mask(DDS_DATA_AVAILABLE_STATUS);
    node_.waitset.attach(formation_reader_.handle(), 0);
    // What this agent depends on of the scenario: the plant refuses to run with another file's.
    const core::ArmDigests digests = core::arm_digests(spec, static_cast<std::size_t>(spec.index_of_id(arm.id)));
    node_.status.set_digests(digests.data(), digests.size());
  }

  ~Agent() { close_readers(); }

  int run() {
    node_.status.publish(armada_wire_STATE_STARTING, 0, 0);
    for (const auto until = SteadyClock::now() + runtime::kDuplicateListen;
         SteadyClock::now() < until && !shutdown_.requested();) {
      pump(DDS_MSECS(50));
      take_formation(/*offer=*/false);
    }
    const runtime::PeerStatus* older = node_.board.older_agent_with_same_id(node_.status.identity());
    if (auto why = runtime::duplicate_refusal(options_.arm_id, older)) throw runtime::StartRefused(*why);
    formation_.begin_wait(SteadyClock::now(), common_.start_timeout_s());
    while (formation_.waiting(SteadyClock::now(), shutdown_.requested())) {
      pump(DDS_MSECS(50));
      take_formation();
    }
    step_.emplace(arm_, network_, period_s_, formation_.neighbours(), fault_,
                  runtime::agent_step_config(mode_, options_, period_s_));
    formation_.freeze();  // the step is built on these neighbours: no reader is created from here on
    node_.status.publish(armada_wire_STATE_READY, 0, 0);
    log_->info("ready: {} arm, neighbours over {} formation revision(s)",
               arm_.actuation == core::Actuation::kPassiveActive ? "PA" : "FA", formation_.book().revisions().size());
    start_listening();
    int code = control_loop();
    close_readers();  // no step runs from here on
    log_->info("done: {} steps, {} rejected samples, {} edge terms dropped", step_->steps(), rejections_.total(),
               step_->core().terms_dropped());
    const record::LinkReport report =
        runtime::agent_link_report(*step_, period_s_, rejections_, housekeeping_.times_plant_lost());
    if (!runtime::write_agent_stats(options_.stats_file, options_.arm_id, report, *log_) && code == kExitOk) {
      code = kExitRuntime;  // the run's records would be incomplete
    }
    const runtime::AgentProgress progress = step_->progress();
    node_.status.publish(code == kExitOk ? armada_wire_STATE_DONE : armada_wire_STATE_FAILED, progress.last_step,
                         progress.revision);
    return code;
  }

 private:
  void close_readers() {
    state_reader_.close();
    for (auto& [id, link] : links_) link.reader->close();
  }

  // Every caller takes the formation too: the waitset triggers while any attached reader has
  // data not yet taken, so a loop that left the formation in its reader would spin, and at
  // SCHED_FIFO hold a core from the running arms' threads for the whole start-up.
  void pump(dds_duration_t wait) {
    (void)node_.waitset.wait(wait);
    node_.pump_status();
  }

  // Main thread, before the step runs: takes the revisions received, then (with `offer`) offers
  // them and creates the readers of the neighbours they add. The duplicate listen only holds
  // them: a duplicate about to be refused must not subscribe to a running run's positions.
  void take_formation(bool offer = true) {
    (void)formation_reader_.take_with([&](const armada_wire_Formation& f, const dds_sample_info_t& info) {
      if (formation_owner_.wrote(formation_reader_.handle(), info)) {
        held_.push_back(runtime::from_wire(f));
      } else {
        rejections_.count(runtime::kForeignWriter,
                          fmt::format("formation revision {} from a writer not of the coordinator", f.revision), *log_);
      }
    });
    if (!offer) return;
    for (const runtime::WireRevision& revision : held_) {
      for (std::uint32_t neighbour : formation_.offer(revision, rejections_, *log_)) {
        NeighbourLink& link = links_[neighbour];
        link.topic = std::make_unique<dds::Topic<armada_wire_EePosition>>(
            node_.participant, armada_wire_EePosition_desc, runtime::ee_topic(neighbour),
            runtime::per_step_qos(mode_));
        link.owner = std::make_unique<runtime::TopicOwner>(armada_wire_ROLE_AGENT, neighbour);
        link.reader = std::make_unique<dds::Reader<armada_wire_EePosition>>(
            node_.participant, *link.topic, runtime::per_step_reader_qos(mode_),
            [this, neighbour] { on_sample([this, neighbour] { take_neighbour(neighbour); }); });
      }
    }
    held_.clear();
  }

  // From here on the listeners run the step; what arrived before is taken now.
  void start_listening() {
    runtime::AgentOutbox out;
    {
      const std::lock_guard lock(mutex_);
      listening_ = true;
      step_->mark_progress(runtime::steady_now_ns());  // the idle timeout runs from here
      take_state();
      for (const auto& [id, link] : links_) take_neighbour(id);
      step(out);
    }
    send(out);
  }

  // A listener: `take` the new samples and run the step, under the lock; send after it.
  template <typename Take>
  void on_sample(Take&& take) {
    runtime::AgentOutbox out;
    bool timed = false;
    {
      const std::lock_guard lock(mutex_);
      if (!listening_) return;  // before the run: left in the reader for start_listening()
      take();
      step(out);
      timed = step_->next_deadline_ns().has_value();
    }
    send(out);
    if (timed) timer_.notify_one();  // a delay or a neighbour wait now falls due: see control_loop
  }

  void take_state() {
    (void)state_reader_.take_with([&](const armada_wire_JointState& s, const dds_sample_info_t& info) {
      if (!state_owner_.wrote(state_reader_.handle(), info)) {
        rejections_.count(runtime::kForeignWriter,
                          fmt::format("joint state step {} from a writer not of the plant", s.step), *log_);
        return;
      }
      runtime::take_checked_state(*step_, s, options_.arm_id, runtime::steady_now_ns(), rejections_, *log_);
    });
  }

  void take_neighbour(std::uint32_t id) {
    NeighbourLink& link = links_.at(id);
    (void)link.reader->take_with([&](const armada_wire_EePosition& p, const dds_sample_info_t& info) {
      if (!link.owner->wrote(link.reader->handle(), info)) {
        rejections_.count(runtime::kForeignWriter,
                          fmt::format("position of arm {} step {} from a writer not of agent {}", id, p.step, id),
                          *log_);
        return;
      }
      runtime::take_checked_neighbour(*step_, id, p, runtime::steady_now_ns(), rejections_, *log_);
    });
  }

  void step(runtime::AgentOutbox& out) {
    step_->step(formation_.book(), runtime::steady_now_ns(), dds::now_realtime_ns(), out);
  }

  void send(const runtime::AgentOutbox& out) {
    runtime::send_outbox(out, mode_, ee_writer_, command_writer_, watch_writer_, fault_, *log_);
  }

  // The agent's own thread: what falls due without a sample (a delay, a neighbour wait, the
  // plant back), then the housekeeping's verdict on the board's news.
  int control_loop() {
    while (!shutdown_.requested()) {
      runtime::AgentOutbox out;
      runtime::AgentProgress progress;
      {
        std::unique_lock lock(mutex_);
        timer_.wait_until(lock, runtime::AgentHousekeeping::wake_at(SteadyClock::now(), step_->next_deadline_ns()));
        take_formation();
        step(out);
        progress = step_->progress();
      }
      send(out);
      if (housekeeping_.begins_running(progress.answered_any)) {
        node_.status.publish(armada_wire_STATE_RUNNING, progress.last_step, progress.revision);
      }
      if (housekeeping_.running()) node_.status.progress(progress.last_step, progress.revision);  // in heartbeats
      node_.pump_status();
      const runtime::AgentHousekeeping::Verdict verdict = housekeeping_.update(
          SteadyClock::now(),
          {.plant = node_.board.plant(),
           .plant_writer_alive = state_owner_.alive(state_reader_.handle(), state_reader_.alive_writer_handles()),
           .older_agent = node_.board.older_agent_with_same_id(node_.status.identity()) != nullptr},
          progress.last_progress_ns);
      if (verdict.plant != runtime::AgentHousekeeping::PlantChange::kNone) {
        const std::lock_guard lock(mutex_);
        step_->set_plant_lost(verdict.plant == runtime::AgentHousekeeping::PlantChange::kLost);
      }
      if (verdict.note) node_.status.note(*verdict.note);
      if (verdict.plant == runtime::AgentHousekeeping::PlantChange::kBack) timer_.notify_one();  // answer it at once
      if (verdict.exit_code) return *verdict.exit_code;
    }
    log_->info("stopped by signal {}", shutdown_.signal_number());
    return kExitOk;
  }

  const runtime::CommonOptions& common_;
  runtime::AgentOptions options_;
  core::ArmSpec arm_;
  core::NetworkSpec network_;
  double period_s_;
  runtime::Mode mode_;  // CommonOptions::mode() compares strings: not per step
  std::optional<core::ActuatorFault> fault_;
  std::shared_ptr<spdlog::logger> log_;
  // Shared by this thread and the listeners (Cyclone's threads): everything below up to shutdown_.
  std::mutex mutex_;
  std::condition_variable timer_;  // wakes control_loop() for a new deadline or a returned plant
  bool listening_ = false;
  runtime::Rejections rejections_;
  std::optional<runtime::AgentStep> step_;  // from when the formation is complete
  runtime::AgentFormation formation_;
  // This thread only.
  dds::ShutdownSignal& shutdown_;
  runtime::AgentHousekeeping housekeeping_;
  runtime::Node node_;
  dds::Topic<armada_wire_JointState> state_topic_;
  dds::Topic<armada_wire_TorqueCommand> command_topic_;
  dds::Topic<armada_wire_EePosition> ee_topic_;
  dds::Topic<armada_wire_ArmWatch> watch_topic_;
  runtime::TopicOwner state_owner_{armada_wire_ROLE_PLANT, 0};  // before its reader, whose listener uses it
  dds::Reader<armada_wire_JointState> state_reader_;
  dds::Writer<armada_wire_TorqueCommand> command_writer_;
  dds::Writer<armada_wire_EePosition> ee_writer_;
  dds::Writer<armada_wire_ArmWatch> watch_writer_;
  dds::Reader<armada_wire_Formation> formation_reader_;
  runtime::TopicOwner formation_owner_{armada_wire_ROLE_COORDINATOR, 0};
  std::vector<runtime::WireRevision> held_;  // taken during the duplicate listen, offered after it
  std::map<std::uint32_t, NeighbourLink> links_;
};

}  // namespace

int run_agent(const CommonOptions& common, const AgentOptions& options, const core::SystemSpec& spec,
              const core::ArmSpec& arm, dds::ShutdownSignal& shutdown) {
  return Agent(common, options, spec, arm, shutdown).run();
}

}  // namespace armada::runtime
