#include "armada/runtime/plant/plant_process.hpp"

#include <memory>
#include <optional>
#include <spdlog/spdlog.h>

#include "armada/io/files.hpp"
#include "armada/runtime/plant/plant_driver.hpp"
#include "armada/runtime/plant/scenario_check.hpp"
#include "armada/runtime/shared/adapters.hpp"
#include "armada/runtime/shared/node.hpp"
#include "armada/runtime/shared/options.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/topic_owner.hpp"

namespace armada::runtime {
namespace {

using runtime::SteadyClock;


// Long enough for discovery and another plant's heartbeats on loopback.
constexpr std::chrono::milliseconds kListenForOtherPlant{1000};
constexpr std::chrono::milliseconds kStartPollPeriod{50};

struct ArmLink {
  std::unique_ptr<dds::Topic<armada_wire_JointState>> state_topic;
  std::unique_ptr<dds::Topic<armada_wire_TorqueCommand>> command_topic;
  std::unique_ptr<dds::Writer<armada_wire_JointState>> state_writer;
  std::unique_ptr<runtime::TopicOwner> command_owner;  // agent id: the only writer used (outlives the reader)
  std::unique_ptr<dds::Reader<armada_wire_TorqueCommand>> command_reader;
};

// The plant's DDS side: topics per arm, the status node, the formation reader. The run itself
// is runtime::PlantDriver's.
class Plant final : public runtime::PlantPorts {
 public:
  // `checkpoint`: the one to resume from (its run's nonce is this plant's), or none.
  Plant(const runtime::CommonOptions& common, const PlantOptions& options, const io::LoadedScenario& scenario,
        const runtime::PlantDriverOptions& driver_options, std::unique_ptr<io::JournalReader> checkpoint,
        dds::ShutdownSignal& shutdown)
      : common_(common),
        options_(options),
        spec_(scenario.spec),
        shutdown_(shutdown),
        run_nonce_(checkpoint ? std::optional(checkpoint->header().run_nonce) : std::nullopt),
        driver_(scenario, driver_options, *this),
        node_(common, armada_wire_ROLE_PLANT, 0, shutdown, run_nonce_),
        formation_reader_(node_.participant, node_.formation_topic, runtime::formation_reader_qos()) {
    for (std::size_t i = 0; i < spec_.arms.size(); ++i) {
      const std::uint32_t id = spec_.arms[i].id;
      ArmLink link;
      link.state_topic = std::make_unique<dds::Topic<armada_wire_JointState>>(
          node_.participant, armada_wire_JointState_desc, runtime::state_topic(id), runtime::per_step_qos(common.mode()));
      link.command_topic = std::make_unique<dds::Topic<armada_wire_TorqueCommand>>(
          node_.participant, armada_wire_TorqueCommand_desc, runtime::command_topic(id),
          runtime::per_step_qos(common.mode()));
      link.state_writer = std::make_unique<dds::Writer<armada_wire_JointState>>(
          node_.participant, *link.state_topic, runtime::owner_qos(armada_wire_ROLE_PLANT, 0));
      link.command_owner = std::make_unique<runtime::TopicOwner>(armada_wire_ROLE_AGENT, id);
      link.command_reader = std::make_unique<dds::Reader<armada_wire_TorqueCommand>>(
          node_.participant, *link.command_topic, runtime::per_step_reader_qos(common.mode()),
          [this, i] { take_commands(i); });
      links_.push_back(std::move(link));
      ids_.push_back(id);
    }
    formation_reader_.set_status_mask(DDS_DATA_AVAILABLE_STATUS);
    node_.waitset.attach(formation_reader_.handle(), 0);
    // A fresh run's checkpoint carries this plant's nonce, which a resumed plant announces again.
    if (checkpoint) {
      driver_.resume_from(std::move(checkpoint));
    } else {
      driver_.start_checkpoint(node_.status.identity().nonce);
    }
  }

  ~Plant() override {
    for (ArmLink& link : links_) link.command_reader->close();  // no callback into a dying object
  }

  int run() {
    refuse_if_another_plant();
    node_.status.publish(armada_wire_STATE_STARTING, 0, 0, run_nonce_ ? "resuming the run from its checkpoint" : "");
    try {
      wait_for_peers();
    } catch (const std::exception& e) {
      node_.status.publish(armada_wire_STATE_FAILED, 0, 0, e.what());  // the others end with it
      throw;
    }
    driver_.prepare();  // a resumed run's steps replayed, before any new command is taken
    driver_.start_listening();
    node_.status.publish(armada_wire_STATE_RUNNING, static_cast<std::uint64_t>(driver_.resume_step()), 1);
    const auto wall_start = SteadyClock::now();
    const std::optional<std::string> failure = driver_.run([this] { return shutdown_.requested(); });
    const double wall_time_s = std::chrono::duration<double>(SteadyClock::now() - wall_start).count();
    if (failure) {
      node_.status.publish(armada_wire_STATE_FAILED, driver_.step(), 0, *failure);
      throw std::runtime_error(*failure);
    }
    node_.status.publish(armada_wire_STATE_DONE, driver_.step(), 0);
    return driver_.write_outputs(wall_time_s);
  }

  // PlantPorts
  void send_states(std::int64_t k, double t, const std::vector<core::ArmState>& states) override {
    for (std::size_t i = 0; i < links_.size(); ++i) {
      const armada_wire_JointState s = runtime::to_wire(ids_[i], k, t, states[i], dds::now_realtime_ns());
      if (links_[i].state_writer->try_write(s) < 0) spdlog::warn("state write failed for arm {}", ids_[i]);
    }
  }
  void take_pending() override {
    for (std::size_t i = 0; i < links_.size(); ++i) take_commands(i);
  }
  void progress(std::uint64_t k, std::uint32_t revision) override {
    node_.status.progress(k, revision);
    // armada run kills and restarts processes by this plant's time: told at once when a
    // scheduled fault falls due, it need not wait for the next heartbeat (at lockstep's rate,
    // 200 ms are more than a second of simulated time).
    if (next_fault_ < fault_steps_.size() && k >= fault_steps_[next_fault_]) {
      while (next_fault_ < fault_steps_.size() && k >= fault_steps_[next_fault_]) ++next_fault_;
      node_.status.send_now();
    }
  }
  void housekeeping(std::vector<runtime::WireRevision>& revisions) override {
    node_.board.poll();
    (void)formation_reader_.take_with([&](const armada_wire_Formation& f, const dds_sample_info_t& info) {
      if (from_coordinator(f, info)) revisions.push_back(runtime::from_wire(f));
    });
    node_.status.heartbeat();  // rate-limited to one per 200 ms: at any control period
  }

 private:
  // Cyclone's receive thread (a listener), or take_pending.
  void take_commands(std::size_t i) {
    ArmLink& link = links_[i];
    driver_.on_commands(i, [&](auto&& visit) {
      (void)link.command_reader->take_with([&](const armada_wire_TorqueCommand& c, const dds_sample_info_t& info) {
        visit(c, link.command_owner->wrote(link.command_reader->handle(), info));
      });
    });
  }

  void take_formation() {
    (void)formation_reader_.take_with([&](const armada_wire_Formation& f, const dds_sample_info_t& info) {
      if (from_coordinator(f, info)) driver_.offer_revision(runtime::from_wire(f));
    });
  }

  // A revision written by anyone but the coordinator is counted, never offered.
  bool from_coordinator(const armada_wire_Formation& f, const dds_sample_info_t& info) {
    if (formation_owner_.wrote(formation_reader_.handle(), info)) return true;
    driver_.rejections().count(runtime::kForeignWriter,
                               fmt::format("formation revision {} from a writer not of the coordinator", f.revision),
                               *spdlog::default_logger_raw());
    return false;
  }

  // Another run's plant on this domain: its agents would take this one for a new run and stop.
  // Decided before this plant announces itself (its status would be enough to do that harm).
  void refuse_if_another_plant() {
    const auto until = SteadyClock::now() + kListenForOtherPlant;
    while (SteadyClock::now() < until && !shutdown_.requested()) {
      (void)node_.waitset.wait(DDS_MSECS(kStartPollPeriod.count()));
      node_.board.poll();
      take_formation();  // else the formation left in its reader keeps the waitset triggered: a spin
    }
    if (const runtime::PeerStatus* other = node_.board.other_plant(node_.status.identity())) {
      throw runtime::StartRefused(fmt::format(
          "DDS domain {} already has a running plant (pid {} on {}): another run is using it; choose another --domain",
          common_.domain_id(), other->status.pid, other->status.host));
    }
  }

  void wait_for_peers() {
    const auto until = SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                                                std::chrono::duration<double>(common_.start_timeout_s()));
    // Recorded: each state writer also serves the recorder, which must hear step 0.
    const std::uint32_t state_readers = options_.wait_for_recorder ? 2 : 1;
    while (true) {
      if (shutdown_.requested()) throw std::runtime_error("stopped by signal before the run started");
      (void)node_.waitset.wait(DDS_MSECS(kStartPollPeriod.count()));
      node_.board.poll();
      node_.status.heartbeat();
      take_formation();
      refuse_other_scenarios();
      runtime::PlantStartView view{.agents_not_ready = node_.board.agents_not_ready(ids_),
                                   .topics_matched = true,
                                   .formation_complete = driver_.formation_complete(),
                                   .coordinator_ready = node_.board.coordinator_ready(),
                                   .wait_for_recorder = options_.wait_for_recorder,
                                   .recorder_ready = node_.board.recorder_ready()};
      for (const ArmLink& link : links_) {
        view.topics_matched = view.topics_matched && link.state_writer->matched_readers() >= state_readers &&
                              link.command_owner->matched(link.command_reader->handle());
      }
      const std::optional<std::string> blocker = runtime::plant_start_blocker(view);
      if (!blocker) return;
      if (SteadyClock::now() > until) {
        throw std::runtime_error(*blocker + " within " + fmt::format("{:g}", common_.start_timeout_s()) + " s");
      }
    }
  }

  // Processes started with another scenario file would run another system silently.
  void refuse_other_scenarios() const {
    for (std::size_t i = 0; i < ids_.size(); ++i) {
      if (const runtime::PeerStatus* agent = node_.board.agent(ids_[i])) {
        if (auto why = runtime::agent_mismatch(spec_, i, agent->status)) throw runtime::StartRefused(*why);
      }
    }
    if (const runtime::PeerStatus* coordinator = node_.board.coordinator()) {
      if (auto why = runtime::coordinator_mismatch(spec_, coordinator->status)) throw runtime::StartRefused(*why);
    }
  }

  const runtime::CommonOptions& common_;
  PlantOptions options_;
  const core::SystemSpec& spec_;
  dds::ShutdownSignal& shutdown_;
  std::optional<std::uint64_t> run_nonce_;  // resumed: the run's, from the checkpoint
  runtime::PlantDriver driver_;
  runtime::Node node_;
  dds::Reader<armada_wire_Formation> formation_reader_;
  runtime::TopicOwner formation_owner_{armada_wire_ROLE_COORDINATOR, 0};
  std::vector<ArmLink> links_;
  std::vector<std::uint32_t> ids_;
  const std::vector<std::uint64_t> fault_steps_ = core::process_fault_steps(spec_);
  std::size_t next_fault_ = 0;
};

}  // namespace

int run_plant(const CommonOptions& common, const PlantOptions& options, const io::LoadedScenario& scenario,
              const PlantDriverOptions& driver_options, std::unique_ptr<io::JournalReader> checkpoint,
              dds::ShutdownSignal& shutdown) {
  Plant plant(common, options, scenario, driver_options, std::move(checkpoint), shutdown);
  return plant.run();
}

}  // namespace armada::runtime
