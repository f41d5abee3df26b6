#include "armada/runtime/plant_driver.hpp"

#include <algorithm>
#include <filesystem>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "armada/dds/dds.hpp"
#include "armada/io/exit_codes.hpp"

namespace armada::runtime {

namespace {

// How often the step thread looks up from waiting (signals, heartbeats, the step timeout).
constexpr std::chrono::milliseconds kHousekeepingPeriod{100};
// Real time: housekeeping every 64 ticks (a mask, not a division, in the tick loop).
constexpr std::int64_t kRealtimeHousekeepingMask = 0x3f;

spdlog::logger& log() { return *spdlog::default_logger_raw(); }

SteadyClock::duration seconds(double s) {
  return std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(s));
}

}  // namespace

TickClock::TickClock(SteadyClock::duration period, double command_deadline_fraction, SteadyClock::time_point start)
    : period_(period),
      deadline_(std::chrono::duration_cast<SteadyClock::duration>(period * command_deadline_fraction)),
      start_(start) {}

bool TickClock::woke(std::int64_t k, SteadyClock::time_point now) {
  const auto behind = now - due(k);
  if (behind <= period_) return false;
  ++overruns_;
  start_ += behind;
  return true;
}

std::optional<std::string> plant_start_blocker(const PlantStartView& v) {
  if (!v.agents_not_ready.empty()) {
    std::string what = v.agents_not_ready.size() > 1 ? "agents" : "agent";
    for (std::size_t i = 0; i < v.agents_not_ready.size(); ++i) {
      what += (i ? ", " : " ") + std::to_string(v.agents_not_ready[i]);
    }
    return what + " did not report ready";
  }
  if (!v.coordinator_ready || !v.formation_complete) return "no coordinator / complete formation";
  if (v.wait_for_recorder && !v.recorder_ready) return "the recorder did not report ready";
  if (!v.topics_matched) return "agents (or the recorder) did not match the plant's topics";
  return std::nullopt;
}

std::string describe(const core::PlantEvent& e, std::uint32_t id, double t, std::int64_t plant_step,
                     const core::WatchdogSpec& watchdog) {
  switch (e.kind) {
    case core::PlantEvent::Kind::kWatchdogEngaged:
      return fmt::format("arm {}: newest command is {} at t = {:.3f} s (watchdog {} s): applying the {} torque", id,
                         e.command_step < 0 ? std::string("missing")
                                            : fmt::format("{} steps old", plant_step - e.command_step),
                         t, watchdog.timeout_s, watchdog.safe == core::SafeTorque::kDamping ? "damping" : "zero");
    case core::PlantEvent::Kind::kWatchdogReleased:
      return fmt::format("arm {}: fresh commands again at t = {:.3f} s; watchdog released", id, t);
    case core::PlantEvent::Kind::kJoint1Failed:
      return fmt::format("arm {}: joint 1 actuator failed at t = {:.3f} s (scenario fault): it gets no torque from now on",
                         id, t);
  }
  return {};
}

void fill_timing(const PlantTiming& t, record::TimingSummary* out) {
  out->set_mode(t.mode_name);
  out->set_ticks(t.ticks);
  out->set_tick_overruns(t.overruns);
  out->set_late_commands(t.late_commands);
  out->set_missing_commands_held(t.missing_commands_held);
  out->set_rejected_samples(t.rejected_samples);
  out->set_wall_time_s(t.wall_time_s);
  record::LatencySummary* rtt = out->mutable_command_round_trip();
  if (t.round_trip_us == nullptr) return;
  rtt->set_count(t.round_trip_us->count());
  rtt->set_p50_us(t.round_trip_us->percentile(0.5));
  rtt->set_p99_us(t.round_trip_us->percentile(0.99));
  rtt->set_max_us(t.round_trip_us->max());
}

PlantDriver::PlantDriver(const io::LoadedScenario& scenario, PlantDriverOptions options, PlantPorts& ports)
    : scenario_(scenario),
      spec_(scenario.spec),
      options_(std::move(options)),
      ports_(ports),
      core_(spec_, options_.realtime ? core::LinkClock::kWallClock : core::LinkClock::kSteps, options_.late_policy) {
  for (const core::ArmSpec& arm : spec_.arms) ids_.push_back(arm.id);
}

void PlantDriver::offer_revision(const WireRevision& revision) {
  const std::lock_guard lock(mutex_);
  offer_revision_locked(revision);
}

void PlantDriver::offer_revision_locked(const WireRevision& wire) {
  std::string why;
  if (!book_.offer(wire, &why)) {
    rejections_.count(kBadRevision, why, log());
    return;
  }
  core::FormationRevision revision{.revision = wire.revision, .t_effective_s = wire.t_effective_s, .edges = {}};
  for (const WireEdge& e : wire.edges) {
    const int tail = spec_.index_of_id(e.tail), head = spec_.index_of_id(e.head);
    if (tail < 0 || head < 0) {
      rejections_.count(kBadRevision,
                        fmt::format("formation revision {}: names arm {}, which this plant does not simulate",
                                    wire.revision, tail < 0 ? e.tail : e.head),
                        log());
      return;
    }
    revision.edges.push_back({tail, head, e.distance_m});
  }
  std::erase_if(revisions_, [&](const core::FormationRevision& r) { return r.revision == revision.revision; });
  revisions_.push_back(std::move(revision));
  // By number, which is also by effective time: the book refuses a revision that breaks that.
  std::sort(revisions_.begin(), revisions_.end(), [](const auto& a, const auto& b) { return a.revision < b.revision; });
}

bool PlantDriver::formation_complete() const {
  const std::lock_guard lock(mutex_);
  return book_.complete() && !revisions_.empty() && revisions_.size() == book_.revisions().size();
}

void PlantDriver::start_listening() {
  const std::lock_guard lock(mutex_);
  listening_ = true;
}

void PlantDriver::receive_locked(std::size_t i, const armada_wire_TorqueCommand& c, bool from_owner) {
  if (!from_owner) {
    rejections_.count(kForeignWriter,
                      fmt::format("command on arm {}'s topic (step {}) from a writer not of agent {}", ids_[i], c.step,
                                  ids_[i]),
                      log());
    return;
  }
  if (const char* reason = check(c, ids_[i])) {
    rejections_.count(reason, fmt::format("command for arm {} step {} claiming arm {}", ids_[i], c.step, c.arm_id),
                      log());
    return;
  }
  const core::CommandOutcome outcome =
      core_.receive_command(i, static_cast<std::int64_t>(c.step), torque_from_wire(c), steady_now_ns());
  if (core::used(outcome)) {
    // Late answers count in the latency too: leaving them out would flatter the tail.
    round_trip_us_.add(static_cast<double>(dds::now_realtime_ns() - c.state_stamp_ns) * 1e-3);
    return;
  }
  if (outcome == core::CommandOutcome::kRepeat) return;  // nothing to say, so nothing formatted
  const std::string what = fmt::format("command for arm {} step {}", c.arm_id, c.step);
  switch (outcome) {
    case core::CommandOutcome::kNonFinite:
      rejections_.count(kNonFinite, what + fmt::format(" tau = ({}, {}) N m", c.tau_nm[0], c.tau_nm[1]), log());
      break;
    case core::CommandOutcome::kStepAhead:
      rejections_.count(kStepAhead, what + fmt::format(" while the plant is at step {}", core_.step()), log());
      break;
    default:
      rejections_.count(kStepBackwards, what, log());
      break;
  }
}

void PlantDriver::decide_locked(bool& step_here, bool& wake) {
  // Real time with emulated link delays: a new arrival may fall due before the step thread's
  // current wake-up, so it recomputes that.
  wake = options_.realtime ? (core_.all_arrived() || core_.all_fresh() || core_.next_arrival().has_value())
                           : core_.all_arrived();
  // Not after the last step: a late duplicate of its commands must not record it twice.
  step_here = !options_.realtime && lockstep_.running && !lockstep_.stepping && !lockstep_.done && core_.all_arrived();
  if (step_here) lockstep_.stepping = true;
}

void PlantDriver::after_commands(bool step_here, bool wake) {
  if (step_here) {
    continue_lockstep();
  } else if (wake) {
    step_ready_.notify_one();
  }
}

// Lockstep, once the current step has every command: finishes it and starts the next (or ends
// the run), for as long as the next one is complete too when its states are out.
void PlantDriver::continue_lockstep() {
  bool done = false;
  for (;;) {
    const std::int64_t k = core_.step();
    try {
      finish_step(k, k < lockstep_.last_step);
      // The next states go out before this step is written down: the agents start on them
      // while the row is formatted (it was on every step's critical path).
      if (k < lockstep_.last_step) start_step(k + 1);
      record_step();
    } catch (const std::exception& e) {
      // Not out of the delivering thread (Cyclone's): the step thread reports it.
      const std::lock_guard lock(mutex_);
      lockstep_.failure = e.what();
      lockstep_.running = lockstep_.stepping = false;
      step_ready_.notify_one();
      return;
    }
    const std::lock_guard lock(mutex_);
    if (k >= lockstep_.last_step) lockstep_.done = true;
    // Commands another thread took while this one was busy found the step claimed: if they
    // completed it, it is taken up here.
    if (lockstep_.done || !lockstep_.running || !core_.all_arrived()) {
      lockstep_.stepping = false;
      done = lockstep_.done || !lockstep_.running;  // the step thread waits for either
      break;
    }
  }
  if (done) step_ready_.notify_one();
}

// Begins step k (under the lock, so no command of it can be counted against step k − 1), then
// sends every arm's state.
void PlantDriver::start_step(std::int64_t k) {
  {
    const std::lock_guard lock(mutex_);
    core_.begin_step(k);
  }
  step_ = static_cast<std::uint64_t>(k);
  ports_.send_states(k, spec_.time_of_step(k), core_.states());  // states: written by this thread only
}

// Decides step k's torques and integrates unless it is the last step; what step k was is kept
// for record_step, so that lockstep can send the next states before writing this step down.
void PlantDriver::finish_step(std::int64_t k, bool integrate_after) {
  const std::lock_guard lock(mutex_);
  events_.clear();
  core_.apply(steady_now_ns(), &events_);
  const double t = spec_.time_of_step(k);
  for (const core::PlantEvent& e : events_) {
    const std::string line = describe(e, ids_[e.arm], t, core_.step(), spec_.faults.watchdog);
    if (e.kind == core::PlantEvent::Kind::kWatchdogReleased) {
      spdlog::info("{}", line);
    } else {
      spdlog::warn("{}", line);
    }
  }
  finished_.step = k;
  finished_.t_s = t;
  finished_.states = core_.states();  // copies into the kept capacity: no allocation per step
  finished_.tau_applied = core_.tau_applied();
  core_.p_world(finished_.p_world);
  finished_.revision = core::revision_at(revisions_, t).revision;
  ports_.progress(static_cast<std::uint64_t>(k), finished_.revision);
  if (integrate_after) core_.advance();
  ++ticks_;
}

// The monitor's observation and the trajectory row of the step finish_step last finished, with
// the revision it reported. Under the lock, as the formation revisions may grow meanwhile.
void PlantDriver::record_step() {
  const std::lock_guard lock(mutex_);
  const auto same = std::find_if(revisions_.begin(), revisions_.end(),
                                 [&](const core::FormationRevision& r) { return r.revision == finished_.revision; });
  const core::FormationRevision& formation = same != revisions_.end() ? *same : core::revision_at(revisions_, finished_.t_s);
  monitor_->observe(finished_.step, finished_.t_s, finished_.states, finished_.tau_applied, finished_.p_world, formation);
  trajectory_->write(finished_.step, finished_.t_s, finished_.states, finished_.tau_applied, finished_.p_world, formation);
}

void PlantDriver::housekeeping_locked() {
  incoming_.clear();
  ports_.housekeeping(incoming_);
  for (const WireRevision& r : incoming_) offer_revision_locked(r);
}

void PlantDriver::prepare_outputs() {
  io::ensure_directory(options_.out_dir);
  std::filesystem::remove(options_.out_dir + "/summary.json");  // not an earlier run's beside this trajectory
  monitor_ = std::make_unique<core::RunMonitor>(spec_);
  trajectory_ = std::make_unique<io::TrajectoryWriter>(options_.out_dir + "/trajectory.csv", spec_, options_.csv_every);
}

std::optional<std::string> PlantDriver::run(const std::function<bool()>& stop) {
  try {
    return options_.realtime ? run_realtime(stop) : run_lockstep(stop);
  } catch (const std::exception& e) {
    return std::string(e.what());  // e.g. trajectory.csv could not be written
  }
}

// The steps run on the delivering thread (continue_lockstep); this thread starts step 0, then
// looks after status and the formation, and fails the run when a step's commands do not come.
std::optional<std::string> PlantDriver::run_lockstep(const std::function<bool()>& stop) {
  prepare_outputs();
  {
    const std::lock_guard lock(mutex_);
    lockstep_.last_step = spec_.step_count();
    lockstep_.running = true;
  }
  start_step(0);
  ports_.take_pending();  // all of step 0 may be in already
  const auto step_timeout = std::chrono::duration<double>(options_.step_timeout_s);
  std::int64_t watched_step = -1;
  auto watched_since = SteadyClock::now();
  std::unique_lock lock(mutex_);
  // Under the lock: no step starts after this, and one the delivering thread is in the middle of
  // is waited for (it may be publishing this process's status, which the caller then does).
  const auto stop_steps = [&](std::string why) {
    lockstep_.running = false;
    step_ready_.wait(lock, [&] { return !lockstep_.stepping; });
    return why;
  };
  while (!lockstep_.done) {
    if (lockstep_.failure) return *lockstep_.failure;
    if (stop()) return stop_steps("stopped by signal at step " + std::to_string(core_.step()));
    (void)step_ready_.wait_for(lock, kHousekeepingPeriod);
    if (lockstep_.failure) return *lockstep_.failure;
    if (lockstep_.done) break;
    housekeeping_locked();
    if (core_.step() != watched_step) {
      watched_step = core_.step();
      watched_since = SteadyClock::now();
    } else if (!core_.all_arrived() && SteadyClock::now() - watched_since > step_timeout) {
      return stop_steps(missing_commands_message(watched_step));
    }
  }
  return std::nullopt;
}

// Real time, step 0: waits until every agent's command has come (whatever the emulated link
// then does with it); an error names the silent agents.
std::optional<std::string> PlantDriver::collect_all_commands(std::int64_t k, const std::function<bool()>& stop) {
  const auto started = SteadyClock::now();
  const auto step_timeout = std::chrono::duration<double>(options_.step_timeout_s);
  std::unique_lock lock(mutex_);
  while (!core_.all_arrived()) {
    if (stop()) return "stopped by signal at step " + std::to_string(k);
    if (step_ready_.wait_for(lock, kHousekeepingPeriod) == std::cv_status::timeout) housekeeping_locked();
    if (!core_.all_arrived() && SteadyClock::now() - started > step_timeout) return missing_commands_message(k);
  }
  return std::nullopt;
}

std::string PlantDriver::missing_commands_message(std::int64_t k) const {
  std::string missing;
  std::size_t missing_count = 0;
  for (std::size_t i = 0; i < ids_.size(); ++i) {
    if (core_.arrived(i)) continue;
    missing += (missing.empty() ? "" : ", ") + std::to_string(ids_[i]);
    ++missing_count;
  }
  std::string invalid;
  if (const std::uint64_t n = rejections_.total()) invalid = " (" + std::to_string(n) + " samples rejected so far)";
  // In lockstep an agent answers only once its neighbours' positions are in, so one agent gone
  // silences every agent that waits for it: the list is not all gone.
  const std::string waiting = !options_.realtime && missing_count > 1
                                  ? "; in lockstep an agent waits for its neighbours' positions, so one silent "
                                    "agent stalls the others (its log says which)"
                                  : "";
  return "no command for step " + std::to_string(k) + " from agent(s) " + missing + " within " +
         fmt::format("{:g}", options_.step_timeout_s) + " s" + invalid + waiting;
}

std::optional<std::string> PlantDriver::run_realtime(const std::function<bool()>& stop) {
  prepare_outputs();
  const std::int64_t steps = spec_.step_count();
  // Step 0 waits for every agent, so first-call costs (page faults, first allocations) do not
  // count as late commands; the clock starts when the last one is in.
  start_step(0);
  ports_.take_pending();  // what came before the run began
  if (auto failure = collect_all_commands(0, stop)) return failure;
  TickClock clock(seconds(spec_.control_period_s), options_.command_deadline_fraction, SteadyClock::now());
  finish_step(0, steps > 0);
  record_step();
  for (std::int64_t k = 1; k <= steps; ++k) {
    if (stop()) return "stopped by signal at step " + std::to_string(k);
    std::this_thread::sleep_until(clock.due(k));
    (void)clock.woke(k, SteadyClock::now());
    start_step(k);
    const auto command_deadline = clock.command_deadline(k);
    {
      std::unique_lock lock(mutex_);
      while (!core_.all_fresh()) {
        const auto now = SteadyClock::now();
        if (now >= command_deadline) break;
        auto wake = command_deadline;
        if (const auto next = core_.next_arrival()) {
          // An emulated delay falls due: wake then to count the command delivered.
          wake = std::min(wake, now + std::chrono::nanoseconds(std::max<std::int64_t>(0, *next - steady_now_ns())));
        }
        step_ready_.wait_until(lock, wake);
        core_.refresh(steady_now_ns());
      }
    }
    finish_step(k, k < steps);
    record_step();
    if ((k & kRealtimeHousekeepingMask) == 0) {
      const std::lock_guard lock(mutex_);
      housekeeping_locked();
    }
  }
  overruns_ = clock.overruns();
  return std::nullopt;
}

int PlantDriver::write_outputs(double wall_time_s) {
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
  fill_timing({.mode_name = options_.mode_name,
               .ticks = ticks_,
               .overruns = overruns_,
               .late_commands = core_.late_commands(),
               .missing_commands_held = core_.missing_commands_held(),
               .rejected_samples = rejections_.total(),
               .wall_time_s = wall_time_s,
               .round_trip_us = &round_trip_us_},
              summary.mutable_timing());
  io::write_text_file(options_.out_dir + "/summary.json", io::to_json(summary));
  spdlog::info("done: {} steps in {:.2f} s wall; {}", ticks_, wall_time_s, summary.converged() ? "converged" : "NOT converged");
  return summary.converged() ? kExitOk : kExitNotConverged;
}

}  // namespace armada::runtime
