// armada-agent --id I[,J...] SCENARIO: the controller of one manipulator, the only place the control
// law runs. It keeps only its own arm's section of the scenario file (model, type, gains, base,
// initial state) and the network section (the emulated impairments of its incoming links); the
// formation comes from the coordinator and its neighbours' end-effector positions from their
// agents, over DDS. Nothing of other arms' joints, gains or types reaches it. The step logic is
// core::AgentCore, the same object the in-process simulator runs.
//
// Each step: JointState k arrives → publish own end-effector x_i(k) → wait for the neighbours'
// x_j(k) (lockstep: until they are in; realtime: at most --neighbour-wait, by default not at all,
// then use the latest, counted as stale) → τ_i(k) = core law → TorqueCommand k.
//
// The step runs on Cyclone's receive thread, in the readers' listeners, as the samples arrive:
// no wake-up of a thread of this process per sample. The agent's own thread only looks after
// the rest (formation, status, the plant's presence) and, in real time, the timed parts: an
// emulated link delay falling due, the end of --neighbour-wait. Samples are written after the
// agent's lock is released (a write may deliver, on the same thread, to an agent of this process).
//
// Several ids (--id 1,3) run that many agents in one process, each on its own thread with its own
// participant, exactly as separate processes would (for hosts with few cores or a fixed process
// budget). Malformed samples (non-finite, another arm's id, steps going backwards, a formation
// revision that is not rigid or rewrites an accepted one) are never used, and are counted by
// reason in --stats-file. A lost plant (no heartbeat, or its joint-state writer no longer alive)
// stops the agent commanding; it resumes if that plant returns within --plant-lost-timeout and
// fails otherwise. An actuator fault in the scenario switches the agent to the PA law at its time.
#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include <spdlog/spdlog.h>

#include "armada/core/agent_core.hpp"
#include "armada/core/digest.hpp"
#include "armada/io/record.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/adapters.hpp"
#include "armada/runtime/agent_step.hpp"
#include "armada/runtime/node.hpp"
#include "armada/runtime/plant_presence.hpp"
#include "armada/runtime/process.hpp"
#include "armada/runtime/rejections.hpp"

namespace armada {
namespace {

using runtime::SteadyClock;

// How often the agent's own thread looks after status, formation and the plant's presence.
constexpr std::chrono::milliseconds kHousekeepingPeriod{50};

struct AgentOptions {
  std::vector<std::uint32_t> arm_ids;
  std::uint32_t arm_id = 0;       // the one this Agent serves
  double neighbour_wait_s = 0.0;  // realtime: 0 = use the neighbours' latest positions at once
  double idle_timeout_s = 30.0;
  double plant_lost_timeout_s = 5.0;
  std::string stats_file;  // where to write this agent's records at the end (JSON); {id} → arm id
};

std::string stats_path_for(const std::string& pattern, std::uint32_t id) {
  std::string out = pattern;
  if (const auto at = out.find("{id}"); at != std::string::npos) out.replace(at, 4, std::to_string(id));
  return out;
}

struct NeighbourLink {
  std::unique_ptr<dds::Topic<armada_wire_EePosition>> topic;
  std::unique_ptr<dds::Reader<armada_wire_EePosition>> reader;
  std::int64_t latest_step = -1;  // of the newest position taken
};

using Outbox = runtime::AgentOutbox;

class Agent {
 public:
  Agent(const runtime::CommonOptions& common, const AgentOptions& options, const core::SystemSpec& spec,
        const core::ArmSpec& arm, dds::ShutdownSignal& shutdown)
      : common_(common),
        options_(options),
        arm_(arm),
        network_(spec.network),
        period_s_(spec.control_period_s),
        watch_every_(runtime::watch_every_steps(spec.control_period_s)),
        realtime_(common.mode() == runtime::Mode::kRealtime),
        fault_(spec.faults.actuator_fault(arm.id) ? std::optional(*spec.faults.actuator_fault(arm.id)) : std::nullopt),
        log_(spdlog::default_logger()->clone("agent " + std::to_string(arm.id))),
        rejections_("agent " + std::to_string(arm.id)),
        neighbour_wait_(std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(
            options.neighbour_wait_s))),
        shutdown_(shutdown),
        node_(common.domain_id, armada_wire_ROLE_AGENT, options.arm_id, shutdown),
        state_topic_(node_.participant, armada_wire_JointState_desc, runtime::state_topic(options.arm_id),
                     runtime::per_step_qos(common.mode())),
        command_topic_(node_.participant, armada_wire_TorqueCommand_desc, runtime::command_topic(options.arm_id),
                       runtime::per_step_qos(common.mode())),
        ee_topic_(node_.participant, armada_wire_EePosition_desc, runtime::ee_topic(options.arm_id),
                  runtime::per_step_qos(common.mode())),
        watch_topic_(node_.participant, armada_wire_ArmWatch_desc, runtime::watch_topic(options.arm_id), runtime::watch_qos()),
        state_reader_(node_.participant, state_topic_, runtime::per_step_reader_qos(common.mode()),
                      [this] { on_sample([this] { take_state(); }); }),
        command_writer_(node_.participant, command_topic_),
        ee_writer_(node_.participant, ee_topic_),
        watch_writer_(node_.participant, watch_topic_),
        formation_reader_(node_.participant, node_.formation_topic) {
    formation_reader_.set_status_mask(DDS_DATA_AVAILABLE_STATUS);
    node_.waitset.attach(formation_reader_.handle(), 0);
    // What this agent depends on of the scenario: the plant refuses to run with another file's.
    const core::ArmDigests digests = core::arm_digests(spec, static_cast<std::size_t>(spec.index_of_id(arm.id)));
    node_.status.set_digests(digests.data(), digests.size());
  }

  ~Agent() { close_readers(); }

  int run() {
    node_.status.publish(armada_wire_STATE_STARTING, 0, 0);
    refuse_if_duplicate();
    wait_for_formation();
    node_.status.publish(armada_wire_STATE_READY, 0, 0);
    log_->info("ready: {} arm, neighbours over {} formation revision(s)",
               arm_.actuation == core::Actuation::kPassiveActive ? "PA" : "FA", book_.revisions().size());
    start_listening();
    int code = control_loop();
    close_readers();  // no step runs from here on
    log_->info("done: {} steps, {} rejected samples, {} edge terms dropped", step_ ? step_->steps() : 0,
               rejections_.total(), step_ ? step_->core().terms_dropped() : 0);
    if (!write_link_stats() && code == kExitOk) code = kExitRuntime;
    node_.status.publish(code == kExitOk ? armada_wire_STATE_DONE : armada_wire_STATE_FAILED,
                         step_ ? step_->last_step() : 0, step_ ? step_->revision() : 0);
    return code;
  }

 private:
  void close_readers() {
    state_reader_.close();
    for (auto& [id, link] : links_) link.reader->close();
  }

  void refuse_if_duplicate() {
    // Long enough for discovery on loopback and for an existing agent's latest heartbeat (kept
    // TRANSIENT_LOCAL) to arrive; decided at the end, when a dead predecessor has been silent
    // for the whole second (see StatusBoard::older_agent_with_same_id).
    const auto until = SteadyClock::now() + std::chrono::milliseconds(1000);
    while (SteadyClock::now() < until && !shutdown_.requested()) {
      (void)node_.waitset.wait(DDS_MSECS(50));
      node_.pump_status();
    }
    if (const runtime::PeerStatus* other = node_.board.older_agent_with_same_id(node_.status.identity())) {
      throw runtime::StartRefused("arm " + std::to_string(options_.arm_id) + " already has an agent (pid " +
                                  std::to_string(other->status.pid) + " on " + other->status.host +
                                  "); refusing to start a second one");
    }
  }

  // Main thread. Before the step runs it also creates the neighbours' readers; after, it
  // creates none (creating one while a listener waits for the lock could deadlock in Cyclone).
  void take_formation() {
    (void)formation_reader_.take_with([&](const armada_wire_Formation& f) {
      std::string why;
      const runtime::WireRevision offered = runtime::from_wire(f);
      if (!book_.offer(offered, &why)) {
        rejections_.count(runtime::kBadRevision, why, *log_);
        return;
      }
      if (listening_) return;
      for (const runtime::WireEdge& e : offered.edges) {
        if (e.tail == options_.arm_id) ensure_link(e.head);
        if (e.head == options_.arm_id) ensure_link(e.tail);
      }
    });
  }

  void ensure_link(std::uint32_t neighbour) {
    if (links_.count(neighbour)) return;
    NeighbourLink link;
    link.topic = std::make_unique<dds::Topic<armada_wire_EePosition>>(
        node_.participant, armada_wire_EePosition_desc, runtime::ee_topic(neighbour), runtime::per_step_qos(common_.mode()));
    link.reader = std::make_unique<dds::Reader<armada_wire_EePosition>>(
        node_.participant, *link.topic, runtime::per_step_reader_qos(common_.mode()),
        [this, neighbour] { on_sample([this, neighbour] { take_neighbour(neighbour); }); });
    links_.emplace(neighbour, std::move(link));
  }

  void wait_for_formation() {
    const auto until = SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                                                std::chrono::duration<double>(common_.start_timeout_s));
    while (!book_.complete()) {
      if (shutdown_.requested()) throw std::runtime_error("stopped by signal before the run started");
      if (SteadyClock::now() > until) {
        throw std::runtime_error("no complete formation from the coordinator within " +
                                 fmt::format("{:g}", common_.start_timeout_s) + " s");
      }
      (void)node_.waitset.wait(DDS_MSECS(50));
      node_.pump_status();
      take_formation();
    }
    const runtime::WireRevision& first = book_.revisions().front();
    const bool incident = std::any_of(first.edges.begin(), first.edges.end(), [&](const runtime::WireEdge& e) {
      return e.tail == options_.arm_id || e.head == options_.arm_id;
    });
    if (!incident) {
      throw runtime::StartRefused("arm " + std::to_string(options_.arm_id) + " is in no edge of formation revision 1");
    }
    std::vector<std::uint32_t> neighbours;
    for (const auto& [id, link] : links_) neighbours.push_back(id);
    step_.emplace(arm_, network_, period_s_, neighbours, fault_,
                  runtime::AgentStepConfig{.mode = common_.mode(),
                                           .neighbour_wait = std::chrono::duration_cast<std::chrono::nanoseconds>(neighbour_wait_),
                                           .watch_every = watch_every_});
  }

  // From here on the listeners run the step; what arrived before is taken now.
  void start_listening() {
    Outbox out;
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
    Outbox out;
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
    (void)state_reader_.take_with([&](const armada_wire_JointState& s) {
      if (const char* reason = runtime::check(s, options_.arm_id)) {
        rejections_.count(reason, fmt::format("joint state step {} of arm {}", s.step, s.arm_id), *log_);
      } else if (step_->take_state(s, runtime::steady_now_ns()) == runtime::StepOrder::kBackwards) {
        rejections_.count(runtime::kStepBackwards, fmt::format("joint state step {} going backwards", s.step), *log_);
      }
    });
  }

  void take_neighbour(std::uint32_t id) {
    (void)links_.at(id).reader->take_with([&](const armada_wire_EePosition& p) {
      if (const char* reason = runtime::check(p, id)) {
        rejections_.count(reason, fmt::format("position of arm {} step {} claiming arm {}", id, p.step, p.arm_id), *log_);
      } else if (step_->take_neighbour(id, p, runtime::steady_now_ns()) == runtime::StepOrder::kBackwards) {
        rejections_.count(runtime::kStepBackwards, fmt::format("position of arm {} step {} going backwards", id, p.step),
                          *log_);
      }
    });
  }

  void step(Outbox& out) { step_->step(book_, runtime::steady_now_ns(), dds::now_realtime_ns(), out); }

  // Lockstep: the position first, which the neighbours wait for. Real time: the command first,
  // which the plant's deadline waits for; the neighbours use the position a tick later anyway.
  void send(const Outbox& out) {
    auto send_ee = [&] {
      if (out.ee && ee_writer_.try_write(*out.ee) < 0) log_->warn("end-effector write failed at step {}", out.ee->step);
    };
    if (!realtime_) send_ee();
    if (out.command && command_writer_.try_write(*out.command) < 0) {
      log_->warn("command write failed at step {}", out.command->step);
    }
    if (realtime_) send_ee();
    if (out.watch) (void)watch_writer_.try_write(*out.watch);  // best effort, for observers
    if (out.degraded_now) {
      log_->warn("joint 1 actuator failed at t = {:g} s (scenario fault): running the passive-active law from step {}",
                 fault_->t_s, out.command->step);
    }
  }

  // Returns false (having said why) when the file could not be written: the run's records would
  // be incomplete, so the agent then exits 3.
  bool write_link_stats() const {
    if (options_.stats_file.empty()) return true;
    record::LinkReport report;
    if (step_) {
      for (const core::LinkStats& l : step_->core().link_stats()) *report.add_links() = io::summarize_link(l, period_s_);
      report.set_edge_terms_dropped(step_->core().terms_dropped());
    }
    rejections_.add_to(report.mutable_rejections());
    report.set_plant_lost(presence_.times_lost());
    try {
      io::write_text_file(stats_path_for(options_.stats_file, options_.arm_id), io::to_json(report));
      return true;
    } catch (const std::exception& e) {
      log_->error("{}", e.what());
      return false;
    }
  }

  int control_loop() {
    bool running = false;
    const auto idle_limit = std::chrono::duration<double>(options_.idle_timeout_s);
    while (!shutdown_.requested()) {
      Outbox out;
      bool answered = false;
      std::int64_t last_progress_ns = 0;
      std::uint64_t last_step = 0;
      std::uint32_t revision = 0;
      {
        std::unique_lock lock(mutex_);
        auto wake = SteadyClock::now() + kHousekeepingPeriod;
        if (const auto next = step_->next_deadline_ns()) {
          wake = std::min(wake, SteadyClock::time_point(std::chrono::nanoseconds(*next)));
        }
        timer_.wait_until(lock, wake);
        take_formation();
        step(out);  // a delay or a neighbour wait that fell due, or the plant back
        answered = step_->answered_any();
        last_progress_ns = step_->last_progress_ns();
        last_step = step_->last_step();
        revision = step_->revision();
      }
      send(out);
      if (answered && !running) {
        node_.status.publish(armada_wire_STATE_RUNNING, last_step, revision);
        running = true;
      }
      if (running) node_.status.progress(last_step, revision);  // heartbeats say how far it is
      node_.pump_status();
      const runtime::PeerStatus* plant = node_.board.plant();
      if (plant != nullptr) {
        if (plant->status.state == armada_wire_STATE_DONE) return kExitOk;
        if (plant->status.state == armada_wire_STATE_FAILED) {
          log_->error("the plant failed: {}", plant->status.text);
          return kExitRuntime;
        }
        if (!plant_nonce_) plant_nonce_ = plant->status.nonce;
        if (*plant_nonce_ != plant->status.nonce) {
          log_->error("a new plant (pid {} on {}) started on this domain; this agent belongs to the previous run: "
                      "stopping (start it again to join the new run)",
                      plant->status.pid, plant->status.host);
          return kExitRuntime;
        }
      }
      if (const std::optional<int> code = watch_plant(plant); code) return *code;
      if (node_.board.older_agent_with_same_id(node_.status.identity()) != nullptr) {
        log_->error("another agent for arm {} is running; stopping", options_.arm_id);
        return kExitRuntime;
      }
      if (!presence_.lost() &&
          std::chrono::nanoseconds(runtime::steady_now_ns() - last_progress_ns) > idle_limit) {
        log_->error("no joint state from the plant for {} s; stopping", options_.idle_timeout_s);
        return kExitRuntime;
      }
    }
    log_->info("stopped by signal {}", shutdown_.signal_number());
    return kExitOk;
  }

  // Whether the plant this agent serves is still there (runtime::PlantPresence); returns an
  // exit code once it has been gone for --plant-lost-timeout.
  std::optional<int> watch_plant(const runtime::PeerStatus* plant) {
    const auto now = SteadyClock::now();
    if (!plant_nonce_) return std::nullopt;  // not met yet: the start-up gate's job
    const auto event = presence_.update(now, plant ? std::optional(plant->heard) : std::nullopt,
                                        state_reader_.alive_writers() > 0);
    switch (event) {
      case runtime::PlantPresence::Event::kLost: {
        {
          const std::lock_guard lock(mutex_);
          step_->set_plant_lost(true);
        }
        log_->error("lost the plant ({}): stopped commanding; waiting {} s for it to return",
                    presence_.lost_by_liveliness() ? "its joint-state writer is no longer alive" : "no heartbeat for 1.5 s",
                    options_.plant_lost_timeout_s);
        node_.status.note("plant lost; not commanding");
        break;
      }
      case runtime::PlantPresence::Event::kBack: {
        {
          const std::lock_guard lock(mutex_);
          step_->set_plant_lost(false);
        }
        log_->warn("the plant is back after {:.2f} s; commanding again",
                   std::chrono::duration<double>(now - presence_.lost_since()).count());
        node_.status.note("");
        timer_.notify_one();  // answer the pending state at once
        break;
      }
      case runtime::PlantPresence::Event::kGone:
        log_->error("lost the plant: gone for {} s; stopping", options_.plant_lost_timeout_s);
        return kExitRuntime;
      case runtime::PlantPresence::Event::kNone:
        break;
    }
    return std::nullopt;
  }

  const runtime::CommonOptions& common_;
  AgentOptions options_;
  core::ArmSpec arm_;
  core::NetworkSpec network_;
  double period_s_;
  std::int64_t watch_every_;
  bool realtime_;
  std::optional<core::ActuatorFault> fault_;
  std::shared_ptr<spdlog::logger> log_;
  // Shared by this thread and the listeners (Cyclone's threads): everything below up to node_.
  std::mutex mutex_;
  std::condition_variable timer_;  // wakes control_loop() for a new deadline or a returned plant
  bool listening_ = false;
  runtime::Rejections rejections_;
  std::optional<runtime::AgentStep> step_;  // from when the formation is complete
  SteadyClock::duration neighbour_wait_;
  runtime::FormationBook book_;
  // This thread only.
  dds::ShutdownSignal& shutdown_;
  std::optional<std::uint64_t> plant_nonce_;  // the plant of this run, from its first heartbeat
  runtime::PlantPresence presence_{std::chrono::duration<double>(options_.plant_lost_timeout_s)};
  runtime::Node node_;
  dds::Topic<armada_wire_JointState> state_topic_;
  dds::Topic<armada_wire_TorqueCommand> command_topic_;
  dds::Topic<armada_wire_EePosition> ee_topic_;
  dds::Topic<armada_wire_ArmWatch> watch_topic_;
  dds::Reader<armada_wire_JointState> state_reader_;
  dds::Writer<armada_wire_TorqueCommand> command_writer_;
  dds::Writer<armada_wire_EePosition> ee_writer_;
  dds::Writer<armada_wire_ArmWatch> watch_writer_;
  dds::Reader<armada_wire_Formation> formation_reader_;
  std::map<std::uint32_t, NeighbourLink> links_;
};

}  // namespace
}  // namespace armada

namespace armada {
namespace {

// Runs one Agent per id, each on its own thread; returns the worst exit code. One agent's failure
// does not stop the others: they are independent controllers that happen to share a process.
int run_agents(const runtime::CommonOptions& common, const AgentOptions& options, const io::LoadedScenario& scenario,
               dds::ShutdownSignal& shutdown) {
  auto run_one = [&](std::uint32_t id) {
    AgentOptions own = options;
    own.arm_id = id;
    const int index = scenario.spec.index_of_id(id);
    Agent agent(common, own, scenario.spec, scenario.spec.arms[static_cast<std::size_t>(index)], shutdown);
    return agent.run();
  };
  if (options.arm_ids.size() == 1) return run_one(options.arm_ids.front());
  std::vector<int> codes(options.arm_ids.size(), kExitOk);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < options.arm_ids.size(); ++i) {
    threads.emplace_back([&, i] {
      const std::uint32_t id = options.arm_ids[i];
      try {
        codes[i] = run_one(id);
      } catch (const runtime::StartRefused& e) {
        spdlog::error("agent {}: {}", id, e.what());
        codes[i] = kExitBadInput;
      } catch (const std::exception& e) {
        spdlog::error("agent {}: {}", id, e.what());
        codes[i] = kExitRuntime;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  return *std::max_element(codes.begin(), codes.end());
}

}  // namespace
}  // namespace armada

int main(int argc, char** argv) {
  armada::dds::ShutdownSignal shutdown;  // first: its signal mask must reach Cyclone's threads
  CLI::App app{"armada-agent: the controller of one manipulator (or of several, one thread each), over DDS."};
  armada::runtime::CommonOptions common;
  armada::AgentOptions options;
  armada::runtime::add_common_options(app, common);
  app.add_option("--id", options.arm_ids,
                 "Arm id(s) this process controls, as in the scenario: 3, or 1,3 for several agents in one process")
      ->required()
      ->delimiter(',');
  app.add_option("--neighbour-wait", options.neighbour_wait_s,
                 "realtime: seconds after a joint state to wait for the neighbours' positions of the "
                 "same tick before using their latest ones; 0 (default) never waits: the formation "
                 "loop is slow, a tick-old neighbour costs little, a late command costs much")
      ->capture_default_str()
      ->check(armada::runtime::number_at_least(0));
  app.add_option("--idle-timeout", options.idle_timeout_s, "Stop when no joint state arrives for this long (s)")
      ->capture_default_str()
      ->check(armada::runtime::number_above(0));
  app.add_option("--plant-lost-timeout", options.plant_lost_timeout_s,
                 "Stop (exit 3) when the plant has been gone this long (s); until then wait for it, not commanding")
      ->capture_default_str()
      ->check(armada::runtime::number_above(0));
  app.add_option("--stats-file", options.stats_file,
                 "Write the agent's link records and rejected-sample counts here at the end (JSON); "
                 "{id} in the path becomes the arm id (required with several ids)");
  return armada::runtime::run_process(app, argc, argv, "armada-agent", [&] {
    const std::string name = options.arm_ids.size() == 1 ? "agent " + std::to_string(options.arm_ids.front()) : "agents";
    armada::runtime::setup_logging(name, common.log_level);
    armada::runtime::apply_scheduling(common);
    std::set<std::uint32_t> unique;
    for (std::uint32_t id : options.arm_ids) {
      if (!unique.insert(id).second) throw armada::runtime::StartRefused("--id lists arm " + std::to_string(id) + " twice");
    }
    if (options.arm_ids.size() > 1 && !options.stats_file.empty() && options.stats_file.find("{id}") == std::string::npos) {
      throw armada::runtime::StartRefused("--stats-file needs {id} in its path when the process runs several agents");
    }
    armada::io::LoadOptions load;
    load.check_reachability = false;  // the coordinator and plant check the whole formation
    const armada::io::LoadedScenario scenario = armada::io::load_scenario(common.scenario_path, load);
    for (std::uint32_t id : options.arm_ids) {
      if (scenario.spec.index_of_id(id) < 0) {
        throw armada::runtime::StartRefused("arm " + std::to_string(id) + " is not in " + common.scenario_path);
      }
    }
    return armada::run_agents(common, options, scenario, shutdown);
  });
}
