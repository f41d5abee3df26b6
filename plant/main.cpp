// armada-plant SCENARIO: the physics of all arms. Each step k it publishes every arm's joint
// state (to that arm's agent only), collects the torque commands for step k, holds them over the
// control period (zero-order hold; a passive joint gets none) and integrates. The step logic is
// core::PlantCore, the same object `armada sim` runs:
//   lockstep: step k+1 starts only when every command of step k is in — deterministic.
//   realtime: ticks on an absolute-deadline clock; commands later than --command-deadline in the
//             tick are not waited for: the arm coasts that tick (--late-policy zero, the
//             default) or keeps its last command (hold), and the miss is counted.
// Commands are taken on Cyclone's receive thread as they arrive (a listener: no wake-up of this
// process's step thread per sample); the step thread is woken once, when the last one is in.
// Received samples that are malformed (non-finite, another arm's id, a step from the future or
// going backwards) are never used: they are counted by reason in the record.
// At the end it writes summary.json and trajectory.csv, the same files as `armada sim`, plus
// the timing statistics.
#include <algorithm>
#include <condition_variable>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include <spdlog/spdlog.h>

#include "armada/core/monitor.hpp"
#include "armada/core/plant_core.hpp"
#include "armada/core/sample_summary.hpp"
#include "armada/io/record.hpp"
#include "armada/runtime/adapters.hpp"
#include "armada/runtime/node.hpp"
#include "armada/runtime/process.hpp"
#include "armada/runtime/rejections.hpp"
#include "armada/runtime/scenario_check.hpp"

namespace armada {
namespace {

using runtime::SteadyClock;

struct PlantOptions {
  std::string out_dir = "out";
  int csv_every = 1;
  std::optional<double> duration_s;
  double command_deadline_fraction = 0.6;  // realtime: wait for commands up to this part of a tick
  double step_timeout_s = 10.0;            // lockstep: a step with a command missing this long fails
  std::string late_policy = "zero";         // realtime: what a late command's arm gets
  bool wait_for_recorder = false;           // start only once a recorder hears every writer
};

// How often the step thread looks up from waiting (shutdown, heartbeats, the step timeout).
constexpr std::chrono::milliseconds kHousekeepingPeriod{100};

struct ArmLink {
  std::unique_ptr<dds::Topic<armada_wire_JointState>> state_topic;
  std::unique_ptr<dds::Topic<armada_wire_TorqueCommand>> command_topic;
  std::unique_ptr<dds::Writer<armada_wire_JointState>> state_writer;
  std::unique_ptr<dds::Reader<armada_wire_TorqueCommand>> command_reader;
};

struct Stats {
  std::uint64_t ticks = 0, overruns = 0;
  core::SampleSummary round_trip_us;
};

class Plant {
 public:
  Plant(const runtime::CommonOptions& common, const PlantOptions& options, const io::LoadedScenario& scenario,
        dds::ShutdownSignal& shutdown)
      : common_(common),
        options_(options),
        scenario_(scenario),
        spec_(scenario.spec),
        realtime_(common.mode() == runtime::Mode::kRealtime),
        shutdown_(shutdown),
        core_(spec_, realtime_ ? core::LinkClock::kWallClock : core::LinkClock::kSteps,
              options.late_policy == "hold" ? core::LatePolicy::kHold : core::LatePolicy::kZero),
        node_(common.domain_id, armada_wire_ROLE_PLANT, 0, shutdown),
        formation_reader_(node_.participant, node_.formation_topic) {
    for (std::size_t i = 0; i < spec_.arms.size(); ++i) {
      const std::uint32_t id = spec_.arms[i].id;
      ArmLink link;
      link.state_topic = std::make_unique<dds::Topic<armada_wire_JointState>>(
          node_.participant, armada_wire_JointState_desc, runtime::state_topic(id), runtime::per_step_qos(common.mode()));
      link.command_topic = std::make_unique<dds::Topic<armada_wire_TorqueCommand>>(
          node_.participant, armada_wire_TorqueCommand_desc, runtime::command_topic(id),
          runtime::per_step_qos(common.mode()));
      link.state_writer = std::make_unique<dds::Writer<armada_wire_JointState>>(node_.participant, *link.state_topic);
      link.command_reader = std::make_unique<dds::Reader<armada_wire_TorqueCommand>>(
          node_.participant, *link.command_topic, runtime::per_step_reader_qos(common.mode()),
          [this, i] { on_commands(i); });
      links_.push_back(std::move(link));
      ids_.push_back(id);
    }
    formation_reader_.set_status_mask(DDS_DATA_AVAILABLE_STATUS);
    node_.waitset.attach(formation_reader_.handle(), 0);
  }

  ~Plant() {
    for (ArmLink& link : links_) link.command_reader->close();  // no callback into a dying object
  }

  int run() {
    refuse_if_another_plant();
    node_.status.publish(armada_wire_STATE_STARTING, 0, 0);
    try {
      wait_for_peers();
    } catch (const std::exception& e) {
      node_.status.publish(armada_wire_STATE_FAILED, 0, 0, e.what());  // the others end with it
      throw;
    }
    node_.status.publish(armada_wire_STATE_RUNNING, 0, 1);
    const auto wall_start = SteadyClock::now();
    std::optional<std::string> failure;
    try {
      failure = realtime_ ? run_realtime() : run_lockstep();
    } catch (const std::exception& e) {
      failure = e.what();  // e.g. trajectory.csv could not be written
    }
    wall_time_s_ = std::chrono::duration<double>(SteadyClock::now() - wall_start).count();
    if (failure) {
      node_.status.publish(armada_wire_STATE_FAILED, step_, 0, *failure);
      throw std::runtime_error(*failure);
    }
    node_.status.publish(armada_wire_STATE_DONE, step_, 0);
    return write_outputs();
  }

 private:
  static spdlog::logger& log() { return *spdlog::default_logger_raw(); }

  // Cyclone's receive thread: takes arm i's commands into the core. Lockstep: the last command
  // of a step runs the step right here (the next states go out from this thread; no hand-off
  // to the step thread per step). Real time: wakes the step thread once the tick has what it
  // waits for.
  void on_commands(std::size_t i) {
    bool wake = false, step_here = false;
    {
      const std::lock_guard lock(mutex_);
      if (!listening_) return;  // before the run: left in the reader for the first step
      (void)links_[i].command_reader->take_with([&](const armada_wire_TorqueCommand& c) {
        if (const char* reason = runtime::check(c, ids_[i])) {
          rejections_.count(reason, fmt::format("command for arm {} step {} claiming arm {}", ids_[i], c.step, c.arm_id),
                            log());
          return;
        }
        const core::CommandOutcome outcome = core_.receive_command(i, static_cast<std::int64_t>(c.step),
                                                                   runtime::torque_from_wire(c), runtime::steady_now_ns());
        if (core::used(outcome)) {
          // Late answers count in the latency too: leaving them out would flatter the tail.
          stats_.round_trip_us.add(static_cast<double>(dds::now_realtime_ns() - c.state_stamp_ns) * 1e-3);
        } else if (outcome != core::CommandOutcome::kRepeat) {
          reject(outcome, c);
        }
      });
      // Real time with emulated link delays: a new arrival may fall due before the step
      // thread's current wake-up, so it recomputes that.
      wake = realtime_ ? (core_.all_arrived() || core_.all_fresh() || core_.next_arrival().has_value())
                       : core_.all_arrived();
      step_here = !realtime_ && lockstep_.running && !lockstep_.stepping && core_.all_arrived();
      if (step_here) lockstep_.stepping = true;
    }
    if (step_here) {
      continue_lockstep();
    } else if (wake) {
      step_ready_.notify_one();
    }
  }

  // Lockstep, once the current step has every command: finishes it and starts the next (or
  // ends the run), for as long as the next one is complete too when its states are out.
  void continue_lockstep() {
    bool done = false;
    for (;;) {
      const std::int64_t k = core_.step();
      try {
        finish_step(k, k < lockstep_.last_step);
      } catch (const std::exception& e) {
        // Not out of Cyclone's thread: the step thread reports it and ends the run.
        const std::lock_guard lock(mutex_);
        lockstep_.failure = e.what();
        lockstep_.running = lockstep_.stepping = false;
        step_ready_.notify_one();
        return;
      }
      if (k < lockstep_.last_step) start_step(k + 1);
      const std::lock_guard lock(mutex_);
      if (k >= lockstep_.last_step) lockstep_.done = true;
      // Commands another thread took while this one was busy found the step claimed: if they
      // completed it, it is taken up here.
      if (lockstep_.done || !lockstep_.running || !core_.all_arrived()) {
        lockstep_.stepping = false;
        done = lockstep_.done;
        break;
      }
    }
    if (done) step_ready_.notify_one();
  }

  void reject(core::CommandOutcome outcome, const armada_wire_TorqueCommand& c) {
    const std::string what = fmt::format("command for arm {} step {}", c.arm_id, c.step);
    switch (outcome) {
      case core::CommandOutcome::kNonFinite:
        rejections_.count(runtime::kNonFinite, what + fmt::format(" tau = ({}, {}) N m", c.tau_nm[0], c.tau_nm[1]),
                          log());
        break;
      case core::CommandOutcome::kStepAhead:
        rejections_.count(runtime::kStepAhead, what + fmt::format(" while the plant is at step {}", core_.step()),
                          log());
        break;
      default:
        rejections_.count(runtime::kStepBackwards, what, log());
        break;
    }
  }

  // Another run's plant on this domain: its agents would take this one for a new run and stop.
  // Decided before this plant announces itself (its status would be enough to do that harm), after
  // a second of listening, long enough for discovery and the other's heartbeats on loopback.
  void refuse_if_another_plant() {
    const auto until = SteadyClock::now() + std::chrono::milliseconds(1000);
    while (SteadyClock::now() < until && !shutdown_.requested()) {
      (void)node_.waitset.wait(DDS_MSECS(50));
      node_.board.poll();
    }
    if (const runtime::PeerStatus* other = node_.board.other_plant(node_.status.identity())) {
      throw runtime::StartRefused(fmt::format(
          "DDS domain {} already has a running plant (pid {} on {}): another run is using it; choose another --domain",
          common_.domain_id, other->status.pid, other->status.host));
    }
  }

  void take_formation() {
    (void)formation_reader_.take_with([&](const armada_wire_Formation& f) {
      const runtime::WireRevision wire = runtime::from_wire(f);
      std::string why;
      if (!book_.offer(wire, &why)) {
        rejections_.count(runtime::kBadRevision, why, log());
        return;
      }
      core::FormationRevision revision{.revision = wire.revision, .t_effective_s = wire.t_effective_s, .edges = {}};
      for (const runtime::WireEdge& e : wire.edges) {
        const int tail = spec_.index_of_id(e.tail), head = spec_.index_of_id(e.head);
        if (tail < 0 || head < 0) {
          rejections_.count(runtime::kBadRevision,
                            fmt::format("formation revision {}: names arm {}, which this plant does not simulate",
                                        wire.revision, tail < 0 ? e.tail : e.head),
                            log());
          return;
        }
        revision.edges.push_back({tail, head, e.distance_m});
      }
      std::erase_if(revisions_, [&](const core::FormationRevision& r) { return r.revision == revision.revision; });
      revisions_.push_back(std::move(revision));
      std::sort(revisions_.begin(), revisions_.end(),
                [](const auto& a, const auto& b) { return a.revision < b.revision; });
    });
  }

  const core::FormationRevision& formation_at(double t_s) const {
    const core::FormationRevision* current = &revisions_.front();
    for (const core::FormationRevision& r : revisions_) {
      if (r.t_effective_s <= t_s) current = &r;
    }
    return *current;
  }

  void wait_for_peers() {
    const auto until = SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                                                std::chrono::duration<double>(common_.start_timeout_s));
    while (true) {
      if (shutdown_.requested()) throw std::runtime_error("stopped by signal before the run started");
      (void)node_.waitset.wait(DDS_MSECS(50));
      node_.board.poll();
      node_.status.heartbeat();
      take_formation();
      refuse_other_scenarios();
      const std::vector<std::uint32_t> missing = node_.board.agents_not_ready(ids_);
      bool matched = true;
      // Recorded: each state writer also serves the recorder, which must hear step 0.
      const std::uint32_t state_readers = options_.wait_for_recorder ? 2 : 1;
      for (const ArmLink& link : links_) {
        matched = matched && link.state_writer->matched_readers() >= state_readers &&
                  link.command_reader->matched_writers() > 0;
      }
      matched = matched && (!options_.wait_for_recorder || node_.board.recorder_ready());
      const bool formation = book_.complete() && !revisions_.empty() && revisions_.size() == book_.revisions().size();
      if (missing.empty() && matched && formation && node_.board.coordinator_ready()) break;
      if (SteadyClock::now() > until) {
        std::string what;
        if (!missing.empty()) {
          what = "agent";
          if (missing.size() > 1) what += "s";
          for (std::size_t i = 0; i < missing.size(); ++i) what += (i ? ", " : " ") + std::to_string(missing[i]);
          what += " did not report ready";
        } else if (!node_.board.coordinator_ready() || !formation) {
          what = "no coordinator / complete formation";
        } else {
          what = options_.wait_for_recorder && !node_.board.recorder_ready()
                     ? "the recorder did not report ready"
                     : "agents (or the recorder) did not match the plant's topics";
        }
        throw std::runtime_error(what + " within " + fmt::format("{:g}", common_.start_timeout_s) + " s");
      }
    }
    const std::lock_guard lock(mutex_);
    listening_ = true;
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

  // Begins step k (under the lock, so no command of it can be counted against step k − 1), then
  // sends every arm's state.
  void start_step(std::int64_t k) {
    {
      const std::lock_guard lock(mutex_);
      core_.begin_step(k);
    }
    step_ = static_cast<std::uint64_t>(k);
    const double t = spec_.time_of_step(k);
    const std::vector<core::ArmState>& states = core_.states();  // written by this thread only
    for (std::size_t i = 0; i < links_.size(); ++i) {
      const armada_wire_JointState s = runtime::to_wire(ids_[i], k, t, states[i], dds::now_realtime_ns());
      if (links_[i].state_writer->try_write(s) < 0) spdlog::warn("state write failed for arm {}", ids_[i]);
    }
  }

  // Decides and records step k's torques, then integrates unless it is the last step.
  void finish_step(std::int64_t k, bool integrate_after) {
    const std::lock_guard lock(mutex_);  // the step thread's housekeeping reads the formation
    events_.clear();
    core_.apply(runtime::steady_now_ns(), &events_);
    const double t = spec_.time_of_step(k);
    log_events(t);
    const Eigen::VectorXd p = core_.p_world();
    const core::FormationRevision& formation = formation_at(t);
    node_.status.progress(static_cast<std::uint64_t>(k), formation.revision);
    monitor_->observe(k, t, core_.states(), core_.tau_applied(), p, formation);
    trajectory_->write(k, t, core_.states(), core_.tau_applied(), p, formation);
    if (integrate_after) core_.advance();
    ++stats_.ticks;
  }

  void log_events(double t) const {
    for (const core::PlantEvent& e : events_) {
      const std::uint32_t id = ids_[e.arm];
      switch (e.kind) {
        case core::PlantEvent::Kind::kWatchdogEngaged:
          spdlog::warn("arm {}: newest command is {} at t = {:.3f} s (watchdog {} s): applying the {} torque", id,
                       e.command_step < 0 ? std::string("missing")
                                          : fmt::format("{} steps old", core_.step() - e.command_step),
                       t, spec_.faults.watchdog.timeout_s,
                       spec_.faults.watchdog.safe == core::SafeTorque::kDamping ? "damping" : "zero");
          break;
        case core::PlantEvent::Kind::kWatchdogReleased:
          spdlog::info("arm {}: fresh commands again at t = {:.3f} s; watchdog released", id, t);
          break;
        case core::PlantEvent::Kind::kJoint1Failed:
          spdlog::warn("arm {}: joint 1 actuator failed at t = {:.3f} s (scenario fault): it gets no torque from now on",
                       id, t);
          break;
      }
    }
  }

  void prepare_outputs() {
    io::ensure_directory(options_.out_dir);
    std::filesystem::remove(options_.out_dir + "/summary.json");  // not an earlier run's beside this trajectory
    monitor_ = std::make_unique<core::RunMonitor>(spec_);
    trajectory_ = std::make_unique<io::TrajectoryWriter>(options_.out_dir + "/trajectory.csv", spec_, options_.csv_every);
  }

  // Real time, step 0: waits until every agent's command has come over DDS (whatever the
  // emulated link then does with it); an error names the silent agents.
  std::optional<std::string> collect_all_commands(std::int64_t k) {
    const auto started = SteadyClock::now();
    const auto step_timeout = std::chrono::duration<double>(options_.step_timeout_s);
    std::unique_lock lock(mutex_);
    while (!core_.all_arrived()) {
      if (shutdown_.requested()) return "stopped by signal at step " + std::to_string(k);
      if (step_ready_.wait_for(lock, kHousekeepingPeriod) == std::cv_status::timeout) {
        lock.unlock();
        node_.status.heartbeat();
        lock.lock();
      }
      if (!core_.all_arrived() && SteadyClock::now() - started > step_timeout) return missing_commands_message(k);
    }
    return std::nullopt;
  }

  void housekeeping() {
    const std::lock_guard lock(mutex_);
    node_.board.poll();
    take_formation();
    node_.status.heartbeat();  // rate-limited to one per 200 ms: at any control period
  }

  // The steps run on the receive thread (continue_lockstep); this thread starts step 0, then
  // looks after status and the formation, and fails the run when a step's commands do not come.
  std::optional<std::string> run_lockstep() {
    prepare_outputs();
    {
      const std::lock_guard lock(mutex_);
      lockstep_.last_step = spec_.step_count();
      lockstep_.running = true;
    }
    start_step(0);
    for (std::size_t i = 0; i < links_.size(); ++i) on_commands(i);  // all of step 0 may be in already
    const auto step_timeout = std::chrono::duration<double>(options_.step_timeout_s);
    std::int64_t watched_step = -1;
    auto watched_since = SteadyClock::now();
    std::unique_lock lock(mutex_);
    while (!lockstep_.done) {
      if (lockstep_.failure) return *lockstep_.failure;
      if (shutdown_.requested()) return stop_lockstep("stopped by signal at step " + std::to_string(core_.step()));
      (void)step_ready_.wait_for(lock, kHousekeepingPeriod);
      if (lockstep_.failure) return *lockstep_.failure;
      if (lockstep_.done) break;
      lock.unlock();
      housekeeping();
      lock.lock();
      if (core_.step() != watched_step) {
        watched_step = core_.step();
        watched_since = SteadyClock::now();
      } else if (!core_.all_arrived() && SteadyClock::now() - watched_since > step_timeout) {
        return stop_lockstep(missing_commands_message(watched_step));
      }
    }
    return std::nullopt;
  }

  // Under the lock: no step runs after this.
  std::string stop_lockstep(std::string why) {
    lockstep_.running = false;
    return why;
  }

  std::string missing_commands_message(std::int64_t k) const {
    std::string missing;
    for (std::size_t i = 0; i < ids_.size(); ++i) {
      if (!core_.arrived(i)) missing += (missing.empty() ? "" : ", ") + std::to_string(ids_[i]);
    }
    std::string invalid;
    if (const std::uint64_t n = rejections_.total()) invalid = " (" + std::to_string(n) + " samples rejected so far)";
    return "no command for step " + std::to_string(k) + " from agent(s) " + missing + " within " +
           fmt::format("{:g}", options_.step_timeout_s) + " s" + invalid;
  }

  std::optional<std::string> run_realtime() {
    prepare_outputs();
    const std::int64_t steps = spec_.step_count();
    const auto period = std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(spec_.control_period_s));
    const auto deadline = std::chrono::duration_cast<SteadyClock::duration>(period * options_.command_deadline_fraction);
    // Step 0 waits for every agent, so first-call costs (page faults, first allocations) do not
    // count as late commands; the clock starts when the last one is in.
    start_step(0);
    for (std::size_t i = 0; i < links_.size(); ++i) on_commands(i);  // what came before the run began
    if (auto failure = collect_all_commands(0)) return failure;
    auto t0 = SteadyClock::now();
    finish_step(0, steps > 0);
    for (std::int64_t k = 1; k <= steps; ++k) {
      if (shutdown_.requested()) return "stopped by signal at step " + std::to_string(k);
      auto tick = t0 + k * period;
      std::this_thread::sleep_until(tick);
      if (const auto behind = SteadyClock::now() - tick; behind > period) {
        // The simulator itself fell behind (it was not scheduled). Catching up with a burst of
        // ticks would give the agents no time to answer and show the controller a fault that
        // is the simulator's; instead the clock is re-anchored and the overrun counted.
        ++stats_.overruns;
        t0 += behind;
        tick += behind;
      }
      start_step(k);
      const auto command_deadline = tick + deadline;
      {
        std::unique_lock lock(mutex_);
        while (!core_.all_fresh()) {
          const auto now = SteadyClock::now();
          if (now >= command_deadline) break;
          auto wake = command_deadline;
          if (const auto next = core_.next_arrival()) {
            // An emulated delay falls due: wake then to count the command delivered.
            wake = std::min(wake, now + std::chrono::nanoseconds(std::max<std::int64_t>(0, *next - runtime::steady_now_ns())));
          }
          step_ready_.wait_until(lock, wake);
          core_.refresh(runtime::steady_now_ns());
        }
      }
      finish_step(k, k < steps);
      if ((k & 0x3f) == 0) housekeeping();
    }
    return std::nullopt;
  }

  int write_outputs() {
    const std::lock_guard lock(mutex_);
    listening_ = false;
    const core::RunStats stats = monitor_->finish();
    trajectory_->finish();
    trajectory_.reset();
    core::RunStats with_links = stats;
    with_links.links = core_.link_stats();  // the agents' links are merged in by armada run
    with_links.watchdog = core_.watchdog_stats();
    record::RunSummary summary = io::make_summary(scenario_, with_links, "run");
    rejections_.add_to(summary.mutable_rejections());
    record::TimingSummary* timing = summary.mutable_timing();
    timing->set_mode(common_.mode_name);
    timing->set_ticks(stats_.ticks);
    timing->set_tick_overruns(stats_.overruns);
    timing->set_late_commands(core_.late_commands());
    timing->set_missing_commands_held(core_.missing_commands_held());
    timing->set_rejected_samples(rejections_.total());
    timing->set_wall_time_s(wall_time_s_);
    record::LatencySummary* rtt = timing->mutable_command_round_trip();
    rtt->set_count(stats_.round_trip_us.count());
    rtt->set_p50_us(stats_.round_trip_us.percentile(0.5));
    rtt->set_p99_us(stats_.round_trip_us.percentile(0.99));
    rtt->set_max_us(stats_.round_trip_us.max());
    io::write_text_file(options_.out_dir + "/summary.json", io::to_json(summary));
    spdlog::info("done: {} steps in {:.2f} s wall; {}", stats_.ticks, wall_time_s_,
                 summary.converged() ? "converged" : "NOT converged");
    return summary.converged() ? kExitOk : kExitNotConverged;
  }

  const runtime::CommonOptions& common_;
  PlantOptions options_;
  const io::LoadedScenario& scenario_;
  const core::SystemSpec& spec_;
  const bool realtime_;
  dds::ShutdownSignal& shutdown_;
  // Shared by the step thread and the listener (Cyclone's receive thread): the core's inbox and
  // per-step flags, the rejections, the round-trip statistics. The core's states and applied
  // torques are written by the step thread only.
  std::mutex mutex_;
  std::condition_variable step_ready_;
  bool listening_ = false;
  struct {
    std::int64_t last_step = 0;
    bool running = false;   // steps run on the receive thread
    bool stepping = false;  // one is running now
    bool done = false;      // the last step is finished
    std::optional<std::string> failure;  // why the steps stopped early
  } lockstep_;
  core::PlantCore core_;
  runtime::Rejections rejections_{"plant"};
  Stats stats_;
  runtime::Node node_;
  dds::Reader<armada_wire_Formation> formation_reader_;
  std::vector<ArmLink> links_;
  std::vector<std::uint32_t> ids_;
  std::vector<core::PlantEvent> events_;
  runtime::FormationBook book_;
  std::vector<core::FormationRevision> revisions_;
  std::unique_ptr<core::RunMonitor> monitor_;
  std::unique_ptr<io::TrajectoryWriter> trajectory_;
  std::uint64_t step_ = 0;
  double wall_time_s_ = 0.0;
};

}  // namespace
}  // namespace armada

int main(int argc, char** argv) {
  armada::dds::ShutdownSignal shutdown;  // first: its signal mask must reach Cyclone's threads
  CLI::App app{"armada-plant: simulates every manipulator's dynamics and serves the agents over DDS."};
  armada::runtime::CommonOptions common;
  armada::PlantOptions options;
  armada::runtime::add_common_options(app, common);
  app.add_option("--out", options.out_dir, "Directory for summary.json and trajectory.csv")->capture_default_str();
  app.add_option("--csv-every", options.csv_every, "Write every Nth step to trajectory.csv")
      ->capture_default_str()->check(armada::runtime::number_above(0));
  app.add_option("--duration", options.duration_s, "Simulated time in s (default: the scenario's)")
      ->check(armada::runtime::number_above(0));
  app.add_option("--command-deadline", options.command_deadline_fraction,
                 "realtime: fraction of a tick to wait for commands before holding the last ones")
      ->capture_default_str()->check(armada::runtime::number_in(0.05, 0.95));
  app.add_option("--late-policy", options.late_policy,
                 "realtime: torque for an arm whose command is late: hold (the last one) or zero (coast)")
      ->capture_default_str()->check(CLI::IsMember({"hold", "zero"}));
  app.add_option("--step-timeout", options.step_timeout_s, "lockstep: fail when a step's commands take longer (s)")
      ->capture_default_str()->check(armada::runtime::number_above(0));
  app.add_flag("--wait-for-recorder", options.wait_for_recorder,
               "Start stepping only once an armada-recorder on the domain hears every writer (armada run --record)");
  return armada::runtime::run_process(app, argc, argv, "armada-plant", [&] {
    armada::runtime::setup_logging("plant", common.log_level);
    armada::runtime::apply_scheduling(common);
    armada::io::LoadedScenario scenario = armada::io::load_scenario(common.scenario_path);
    if (options.duration_s) scenario.spec.duration_s = *options.duration_s;
    armada::io::check_run_length(scenario.spec, options.csv_every);
    armada::Plant plant(common, options, scenario, shutdown);
    return plant.run();
  });
}
