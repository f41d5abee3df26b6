// The plant's run, apart from DDS: when a step starts and ends, in lockstep and in real time,
// around core::PlantCore (the step itself, shared with `armada sim`). armada-plant gives it its
// ports — sending the states, taking the formation, status — and feeds it the commands its
// listeners take; a test gives it a controller in the same process and checks it against
// core::ClosedLoop.
//   lockstep: step k+1 starts when every command of step k is in; the step that completes a
//             step runs on the thread that delivered the last command (Cyclone's receive
//             thread in the plant), so no thread is woken per step.
//   realtime: ticks on absolute deadlines (TickClock); commands later than the command deadline
//             are not waited for (the core's late policy decides), a tick woken more than a
//             period late re-anchors the clock and counts an overrun.
// Every command is checked before use; refused ones are counted by reason, never used.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "armada/core/monitor.hpp"
#include "armada/core/plant_core.hpp"
#include "armada/core/sample_summary.hpp"
#include "armada/io/plant_journal.hpp"
#include "armada/io/scenario.hpp"
#include "armada/io/summary.hpp"
#include "armada/io/trajectory_csv.hpp"
#include "armada/runtime/shared/adapters.hpp"
#include "armada/runtime/shared/options.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/rejections.hpp"
#include "armada/runtime/shared/status.hpp"

namespace armada::runtime {

// Real time: the tick schedule on absolute deadlines. Catching up after the plant itself was
// not scheduled would be a burst of ticks that gives the agents no time to answer and shows the
// controller a fault that is the simulator's; a tick woken more than a period late instead
// re-anchors the schedule and counts an overrun.
class TickClock {
 public:
  TickClock(SteadyClock::duration period, double command_deadline_fraction, SteadyClock::time_point start);

  [[nodiscard]] SteadyClock::time_point due(std::int64_t k) const { return start_ + k * period_; }
  // Called on waking for tick k at `now`; true (and the schedule moved) when it was an overrun.
  bool woke(std::int64_t k, SteadyClock::time_point now);
  // Commands for tick k are waited for until then.
  [[nodiscard]] SteadyClock::time_point command_deadline(std::int64_t k) const { return due(k) + deadline_; }
  [[nodiscard]] std::uint64_t overruns() const { return overruns_; }

 private:
  SteadyClock::duration period_, deadline_;
  SteadyClock::time_point start_;
  std::uint64_t overruns_ = 0;
};

// What the plant still waits for before it starts stepping; nothing when it may start.
struct PlantStartView {
  std::vector<std::uint32_t> agents_not_ready;
  bool topics_matched = false;       // every state writer and command reader has its peers
  bool formation_complete = false;   // every announced revision accepted and mapped to arms
  bool coordinator_ready = false;
  bool wait_for_recorder = false;
  bool recorder_ready = false;
};
[[nodiscard]] std::optional<std::string> plant_start_blocker(const PlantStartView& view);

// The plant's log line for a core event (a watchdog engaging or releasing, an actuator fault).
[[nodiscard]] std::string describe(const core::PlantEvent& event, std::uint32_t arm_id, double t_s,
                                   std::int64_t plant_step, const core::WatchdogSpec& watchdog);

// The run's end, for summary.json: the timing block.
struct PlantTiming {
  std::string mode_name;
  std::uint64_t ticks = 0, overruns = 0, late_commands = 0, missing_commands_held = 0, rejected_samples = 0;
  double wall_time_s = 0.0;
  const core::SampleSummary* round_trip_us = nullptr;
};
void fill_timing(const PlantTiming& timing, record::TimingSummary* out);

struct PlantDriverOptions {
  bool realtime = false;
  std::string mode_name = "lockstep";      // as written into summary.json
  // realtime: wait for commands up to this part of a tick
  double command_deadline_fraction = options::kCommandDeadline.default_value;
  // lockstep: a step with a command missing this long fails the run
  double step_timeout_s = options::kStepTimeout.default_value;
  core::LatePolicy late_policy = core::LatePolicy::kZero;
  std::string out_dir = "out";
  int csv_every = options::kCsvEvery.default_value;
  // OUT/plant.journal, the plant's checkpoint (io/plant_journal.hpp): written every step unless
  // false; run_nonce is the run's identity written into it.
  bool checkpoint = true;
  std::uint64_t run_nonce = 0;
};

// The driver's options from the plant's command line.
[[nodiscard]] PlantDriverOptions plant_driver_options(const CommonOptions& common, const std::string& out_dir,
                                                      bool checkpoint);
// The scenario, with --duration applied and the run's length checked against --csv-every.
[[nodiscard]] io::LoadedScenario load_plant_scenario(const CommonOptions& common);

// What a resumed run must share with the run that wrote the checkpoint: the scenario (its
// every value and the seed), the duration, the mode and the plant's options that decide a step.
[[nodiscard]] std::map<std::string, std::string> plant_fingerprint(const io::LoadedScenario& scenario,
                                                                   const PlantDriverOptions& options);
// Opens OUT/plant.journal to resume from: BadInput when it is missing, damaged at its head, or
// of another run (naming what differs).
[[nodiscard]] std::unique_ptr<io::JournalReader> open_checkpoint(const std::string& out_dir,
                                                                 const io::LoadedScenario& scenario,
                                                                 const PlantDriverOptions& options);

// What the driver needs from its transport. send_states is called from the step thread or
// (lockstep) from the thread that delivered a step's last command; progress and housekeeping
// are called with the driver's lock held, never two at once.
class PlantPorts {
 public:
  virtual ~PlantPorts() = default;
  virtual void send_states(std::int64_t k, double t_s, const std::vector<core::ArmState>& states) = 0;
  // Once, after step 0's states are out: hand the driver (on_commands) what the readers took in
  // before it listened.
  virtual void take_pending() = 0;
  virtual void progress(std::uint64_t k, std::uint32_t revision) = 0;
  // About every 100 ms while running: heartbeats, peers; formation revisions received since the
  // last call go into `revisions` (the driver checks them).
  virtual void housekeeping(std::vector<WireRevision>& revisions) = 0;
};

class PlantDriver {
 public:
  PlantDriver(const io::LoadedScenario& scenario, PlantDriverOptions options, PlantPorts& ports);

  // Start-up: a formation revision from the coordinator (checked, mapped to arm indices).
  void offer_revision(const WireRevision& revision);
  // Every revision announced is accepted and names only arms this plant simulates.
  [[nodiscard]] bool formation_complete() const;

  // Resumes from a checkpoint (open_checkpoint) instead of step 0: prepare() replays it.
  void resume_from(std::unique_ptr<io::JournalReader> checkpoint) { resume_ = std::move(checkpoint); }
  // A fresh run: its checkpoint begins now, named by the run's nonce (the plant's status nonce),
  // so that a plant that dies even before its first step resumes (at step 0) and does not find an
  // earlier run's. Throws when it cannot be written. Nothing under options.checkpoint false.
  void start_checkpoint(std::uint64_t run_nonce);
  // Opens the outputs and, when resuming, replays the checkpoint through the step (the formation
  // must be complete: the trajectory's rows name it). Before start_listening(); run() calls it
  // if the process did not.
  void prepare();
  // The step a resumed run goes on from (0 when not resumed).
  [[nodiscard]] std::int64_t resume_step() const { return resumed_at_; }

  // From here on commands are taken; before, they stay in the readers for the first step.
  void start_listening();
  // A listener's delivery for arm index i: `take(visit)` calls visit(command, from_owner) for
  // every new command; from_owner false (a writer not of the arm's agent, TopicOwner) counts it
  // and uses nothing of it.
  template <class Take>
  void on_commands(std::size_t arm, Take&& take) {
    bool step_here = false, wake = false;
    {
      const std::lock_guard lock(mutex_);
      if (!listening_) return;
      take([&](const armada_wire_TorqueCommand& c, bool from_owner = true) { receive_locked(arm, c, from_owner); });
      decide_locked(step_here, wake);
    }
    after_commands(step_here, wake);
  }

  // Runs the whole run; a failure (a step's commands missing for step_timeout_s, a signal, an
  // output that could not be written) is returned as the line to report. `stop` is polled.
  [[nodiscard]] std::optional<std::string> run(const std::function<bool()>& stop);

  // After run(): summary.json into out_dir; returns the process's exit code (converged or not).
  [[nodiscard]] int write_outputs(double wall_time_s);

  [[nodiscard]] std::uint64_t step() const { return step_; }
  [[nodiscard]] const Rejections& rejections() const { return rejections_; }
  // For what the ports refuse themselves (a formation sample of a foreign writer); thread-safe.
  [[nodiscard]] Rejections& rejections() { return rejections_; }

 private:
  void receive_locked(std::size_t arm, const armada_wire_TorqueCommand& c, bool from_owner);
  // A command past the plant's own checks, into the core; journaled (unless replayed).
  void take_command_locked(std::size_t arm, std::int64_t step, const core::Vec2& tau, std::int64_t now_ns,
                           double round_trip_us, spdlog::logger& log);
  void reject_locked(const char* reason, const std::string& detail, spdlog::logger& log);
  void replay_checkpoint();
  // The core's clock: steady ns, shifted on resume so that the run's time goes on from the
  // checkpoint's last step (emulated delays in flight keep their meaning).
  [[nodiscard]] std::int64_t now_ns() const { return steady_now_ns() - clock_shift_ns_; }
  void decide_locked(bool& step_here, bool& wake);
  void after_commands(bool step_here, bool wake);
  void continue_lockstep();
  void start_step(std::int64_t k);
  void finish_step(std::int64_t k, bool integrate_after, bool overrun = false);
  void record_step();
  void housekeeping_locked();
  void offer_revision_locked(const WireRevision& revision);
  void prepare_outputs();
  [[nodiscard]] std::optional<std::string> run_lockstep(const std::function<bool()>& stop);
  [[nodiscard]] std::optional<std::string> run_realtime(const std::function<bool()>& stop);
  [[nodiscard]] std::optional<std::string> collect_all_commands(std::int64_t k, const std::function<bool()>& stop);
  [[nodiscard]] std::string missing_commands_message(std::int64_t k) const;

  const io::LoadedScenario& scenario_;
  const core::SystemSpec& spec_;
  PlantDriverOptions options_;
  PlantPorts& ports_;
  std::vector<std::uint32_t> ids_;
  // Shared by the step thread and the listeners: the core's inbox and per-step flags, the
  // rejections, the round-trip statistics, the formation, the ports' progress/housekeeping.
  // The core's states and applied torques are written by one stepping thread at a time.
  mutable std::mutex mutex_;
  std::condition_variable step_ready_;
  bool listening_ = false;
  struct {
    std::int64_t last_step = 0;
    bool running = false;   // steps run on the delivering thread
    bool stepping = false;  // one is running now
    bool done = false;      // the last step is finished
    std::optional<std::string> failure;  // why the steps stopped early
  } lockstep_;
  core::PlantCore core_;
  Rejections rejections_{"plant"};
  core::SampleSummary round_trip_us_;
  std::uint64_t ticks_ = 0, overruns_ = 0;
  FormationBook book_;
  std::vector<core::FormationRevision> revisions_;  // accepted, arm ids mapped to indices, by number
  std::vector<WireRevision> incoming_;
  std::vector<core::PlantEvent> events_;
  struct {
    std::int64_t step = 0;
    double t_s = 0.0;
    std::uint32_t revision = 1;  // the formation revision in force, as progress() reported it
    std::vector<core::ArmState> states;
    std::vector<core::Vec2> tau_applied;
    Eigen::VectorXd p_world;
  } finished_;  // the step finish_step last finished, as record_step writes it
  std::unique_ptr<core::RunMonitor> monitor_;
  std::unique_ptr<io::TrajectoryWriter> trajectory_;
  std::uint64_t step_ = 0;
  // The checkpoint: written as steps complete; read back once when resuming.
  std::optional<io::JournalWriter> journal_;
  std::unique_ptr<io::JournalReader> resume_;
  bool prepared_ = false;
  bool replaying_ = false;           // the step is rebuilt from the checkpoint: nothing is sent or logged
  std::int64_t replay_apply_ns_ = 0; // replaying: the apply time the core is given
  std::int64_t resumed_at_ = 0;
  std::int64_t clock_shift_ns_ = 0;
  double earlier_wall_s_ = 0.0;      // resumed: wall time from the run's first start to this one
  std::vector<record::PlantResume> resumes_;
};

}  // namespace armada::runtime
