#include "armada/runtime/plant/plant_driver.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <filesystem>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "armada/core/digest.hpp"
#include "armada/dds/dds.hpp"
#include "armada/io/exit_codes.hpp"
#include "armada/io/files.hpp"
#include "armada/runtime/shared/process.hpp"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

namespace armada::runtime {

namespace {

// How often the step thread looks up from waiting (signals, heartbeats, the step timeout).
constexpr std::chrono::milliseconds kHousekeepingPeriod{100};
// Real time: housekeeping every 64 ticks (a mask, not a division, in the tick loop).
constexpr std::int64_t kRealtimeHousekeepingMask = 0x3f;

spdlog::logger& log() { return *spdlog::default_logger_raw(); }

// A replayed step says nothing: it was said when it happened (a logger with no sink).
spdlog::logger& silent() {
  static spdlog::logger quiet("replay");
  return quiet;
}

// The reasons a command is refused before the core, by their index in the checkpoint.
constexpr std::array<const char*, 2> kJournaledReasons = {kForeignWriter, kWrongId};

std::uint8_t reason_index(const char* reason) {
  for (std::size_t i = 0; i < kJournaledReasons.size(); ++i) {
    if (std::string_view(kJournaledReasons[i]) == reason) return static_cast<std::uint8_t>(i);
  }
  throw std::logic_error(std::string("a refusal the checkpoint has no index for: ") + reason);
}

std::string bits(double v) { return fmt::format("{}", v); }  // shortest exact form: the step depends on the bits

std::int64_t realtime_ns() { return dds::now_realtime_ns(); }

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

PlantDriverOptions plant_driver_options(const CommonOptions& common, const std::string& out_dir, bool checkpoint) {
  return PlantDriverOptions{
      .realtime = common.mode() == Mode::kRealtime,
      .mode_name = common.mode_name(),
      .command_deadline_fraction = options::kCommandDeadline.of(common.shared),
      .step_timeout_s = options::kStepTimeout.of(common.shared),
      .late_policy = options::kLatePolicy.of(common.shared) == "hold" ? core::LatePolicy::kHold : core::LatePolicy::kZero,
      .out_dir = out_dir,
      .csv_every = options::kCsvEvery.of(common.shared),
      .checkpoint = checkpoint,
      .run_nonce = 0};
}

io::LoadedScenario load_plant_scenario(const CommonOptions& common) {
  io::LoadedScenario scenario = io::load_scenario(common.scenario_path);
  if (common.shared.duration_s) scenario.spec.duration_s = *common.shared.duration_s;
  io::check_run_length(scenario.spec, options::kCsvEvery.of(common.shared));
  return scenario;
}

std::map<std::string, std::string> plant_fingerprint(const io::LoadedScenario& scenario,
                                                    const PlantDriverOptions& options) {
  std::string scenario_bytes;
  google::protobuf::io::StringOutputStream stream(&scenario_bytes);
  {
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    scenario.proto.SerializeToCodedStream(&coded);
  }
  const std::uint64_t digest = core::bytes_digest(scenario_bytes);
  // The build too: another build may step differently, and a resume would not be the same run.
  return {{"armada build", build_id()},
          {"scenario", fmt::format("{:016x}", digest)},
          {"seed", std::to_string(scenario.seed)},
          {"duration", bits(scenario.spec.duration_s)},
          {"mode", options.mode_name},
          {"late policy", options.late_policy == core::LatePolicy::kHold ? "hold" : "zero"},
          {"command deadline", bits(options.command_deadline_fraction)},
          {"csv every", std::to_string(options.csv_every)}};
}

std::unique_ptr<io::JournalReader> open_checkpoint(const std::string& out_dir, const io::LoadedScenario& scenario,
                                                   const PlantDriverOptions& options) {
  auto reader = std::make_unique<io::JournalReader>(out_dir + "/" + io::kPlantJournalName);
  const std::string differs = io::fingerprint_mismatch(reader->header().fingerprint, plant_fingerprint(scenario, options));
  if (!differs.empty()) {
    throw BadInput(out_dir + "/" + io::kPlantJournalName + " is the checkpoint of another run (" + differs +
                   "): resume with what that run was started with");
  }
  return reader;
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
    reject_locked(kForeignWriter,
                  fmt::format("command on arm {}'s topic (step {}) from a writer not of agent {}", ids_[i], c.step,
                              ids_[i]),
                  log());
    return;
  }
  if (const char* reason = check(c, ids_[i])) {
    reject_locked(reason, fmt::format("command for arm {} step {} claiming arm {}", ids_[i], c.step, c.arm_id), log());
    return;
  }
  // Late answers count in the latency too: leaving them out would flatter the tail.
  const double round_trip_us = static_cast<double>(dds::now_realtime_ns() - c.state_stamp_ns) * 1e-3;
  take_command_locked(i, static_cast<std::int64_t>(c.step), torque_from_wire(c), now_ns(), round_trip_us, log());
}

void PlantDriver::reject_locked(const char* reason, const std::string& detail, spdlog::logger& to) {
  if (journal_ && !replaying_) {
    io::JournalEntry e;
    e.kind = io::JournalEntry::Kind::kRejected;
    e.reason = reason_index(reason);
    journal_->add(e);
  }
  rejections_.count(reason, detail, to);
}

void PlantDriver::take_command_locked(std::size_t i, std::int64_t step, const core::Vec2& tau, std::int64_t now,
                                      double round_trip_us, spdlog::logger& to) {
  if (journal_ && !replaying_) {
    io::JournalEntry e;
    e.kind = io::JournalEntry::Kind::kCommand;
    e.arm = static_cast<std::uint32_t>(i);
    e.step = step;
    e.tau[0] = tau[0];
    e.tau[1] = tau[1];
    e.now_ns = now;
    e.round_trip_us = round_trip_us;
    journal_->add(e);
  }
  const core::CommandOutcome outcome = core_.receive_command(i, step, tau, now);
  if (core::used(outcome)) {
    round_trip_us_.add(round_trip_us);
    return;
  }
  if (outcome == core::CommandOutcome::kRepeat) return;  // nothing to say, so nothing formatted
  const std::string what = fmt::format("command for arm {} step {}", ids_[i], step);
  switch (outcome) {
    case core::CommandOutcome::kNonFinite:
      rejections_.count(kNonFinite, what + fmt::format(" tau = ({}, {}) N m", tau[0], tau[1]), to);
      break;
    case core::CommandOutcome::kStepAhead:
      rejections_.count(kStepAhead, what + fmt::format(" while the plant is at step {}", core_.step()), to);
      break;
    default:
      rejections_.count(kStepBackwards, what, to);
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
// sends every arm's state (not while the checkpoint is replayed: those went out long ago).
void PlantDriver::start_step(std::int64_t k) {
  {
    const std::lock_guard lock(mutex_);
    core_.begin_step(k);
  }
  step_ = static_cast<std::uint64_t>(k);
  if (!replaying_) ports_.send_states(k, spec_.time_of_step(k), core_.states());  // states: this thread's only
}

// Decides step k's torques and integrates unless it is the last step; what step k was is kept
// for record_step, so that lockstep can send the next states before writing this step down.
// The step's batch goes into the checkpoint here, before the next states go out: a plant that
// dies after sending them resumes at the step they belong to.
void PlantDriver::finish_step(std::int64_t k, bool integrate_after, bool overrun) {
  const std::lock_guard lock(mutex_);
  events_.clear();
  const std::int64_t apply_ns = replaying_ ? replay_apply_ns_ : now_ns();
  core_.apply(apply_ns, &events_);
  const double t = spec_.time_of_step(k);
  if (!replaying_) {
    if (journal_) journal_->apply(apply_ns, overrun);
    for (const core::PlantEvent& e : events_) {
      const std::string line = describe(e, ids_[e.arm], t, core_.step(), spec_.faults.watchdog);
      if (e.kind == core::PlantEvent::Kind::kWatchdogReleased) {
        spdlog::info("{}", line);
      } else {
        spdlog::warn("{}", line);
      }
    }
  }
  finished_.step = k;
  finished_.t_s = t;
  finished_.states = core_.states();  // copies into the kept capacity: no allocation per step
  finished_.tau_applied = core_.tau_applied();
  core_.p_world(finished_.p_world);
  finished_.revision = core::revision_at(revisions_, t).revision;
  if (!replaying_) ports_.progress(static_cast<std::uint64_t>(k), finished_.revision);
  if (integrate_after) core_.advance();
  ++ticks_;
  if (overrun) ++overruns_;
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

void PlantDriver::prepare() {
  if (prepared_) return;
  prepared_ = true;
  prepare_outputs();
  if (resume_) replay_checkpoint();
}

void PlantDriver::start_checkpoint(std::uint64_t run_nonce) {
  options_.run_nonce = run_nonce;
  if (!options_.checkpoint) return;
  io::ensure_directory(options_.out_dir);
  journal_ = io::JournalWriter::create(options_.out_dir + "/" + io::kPlantJournalName,
                                       {.run_nonce = run_nonce,
                                        .started_realtime_ns = realtime_ns(),
                                        .fingerprint = plant_fingerprint(scenario_, options_)});
}

// Rebuilds the run up to the checkpoint's last whole step by handing the core, the monitor and
// the trajectory what they were handed then, in the same order: the same bits, as the step is
// deterministic given its inputs. Then the checkpoint goes on from there.
void PlantDriver::replay_checkpoint() {
  const auto replay_started = SteadyClock::now();
  const std::string path = options_.out_dir + "/" + io::kPlantJournalName;
  // How long no plant stepped: since the checkpoint's last write, its last step.
  struct stat st {};
  const std::int64_t last_write_ns =
      ::stat(path.c_str(), &st) == 0 ? st.st_mtim.tv_sec * 1'000'000'000LL + st.st_mtim.tv_nsec : realtime_ns();
  const std::int64_t last_step = spec_.step_count();
  replaying_ = true;
  std::vector<io::JournalEntry> batch;
  std::int64_t k = 0;
  std::int64_t last_apply_ns = 0;
  start_step(0);
  while (k <= last_step && resume_->next(batch)) {
    for (const io::JournalEntry& e : batch) {
      const std::lock_guard lock(mutex_);
      switch (e.kind) {
        case io::JournalEntry::Kind::kCommand:
          if (e.arm >= ids_.size()) throw BadInput(path + ": a command for an arm this scenario does not have");
          take_command_locked(e.arm, e.step, core::Vec2(e.tau[0], e.tau[1]), e.now_ns, e.round_trip_us, silent());
          break;
        case io::JournalEntry::Kind::kRefresh:
          core_.refresh(e.now_ns);
          break;
        case io::JournalEntry::Kind::kRejected:
          if (e.reason >= kJournaledReasons.size()) throw BadInput(path + ": a refusal of an unknown reason");
          rejections_.count(kJournaledReasons[e.reason], "", silent());
          break;
        case io::JournalEntry::Kind::kResumed: {
          record::PlantResume& r = resumes_.emplace_back();
          r.set_step(static_cast<std::uint64_t>(e.step));
          r.set_t_s(spec_.time_of_step(e.step));
          r.set_down_s(static_cast<double>(e.down_ns) * 1e-9);
          r.set_replay_s(static_cast<double>(e.replay_ns) * 1e-9);
          r.set_torn(e.torn);
          break;
        }
        case io::JournalEntry::Kind::kApply:
          replay_apply_ns_ = last_apply_ns = e.now_ns;
          break;
      }
    }
    finish_step(k, k < last_step, batch.back().overrun);
    record_step();
    ++k;
    if (k <= last_step) start_step(k);
  }
  replaying_ = false;
  resumed_at_ = k;
  step_ = static_cast<std::uint64_t>(k);
  const io::JournalHeader header = resume_->header();
  const std::uint64_t valid = resume_->valid_bytes();
  const bool torn = resume_->torn();
  resume_.reset();
  options_.run_nonce = header.run_nonce;
  // The run's clock goes on one period after the last step taken: what was in flight on an
  // emulated link arrives as long after that as it would have.
  const auto period_ns = static_cast<std::int64_t>(std::llround(spec_.control_period_s * 1e9));
  clock_shift_ns_ = k == 0 ? 0 : steady_now_ns() - (last_apply_ns + period_ns);
  earlier_wall_s_ = static_cast<double>(realtime_ns() - header.started_realtime_ns) * 1e-9;
  const std::int64_t down_ns = std::max<std::int64_t>(0, realtime_ns() - last_write_ns);
  journal_ = io::JournalWriter::append(path, valid);
  record::PlantResume& r = resumes_.emplace_back();
  r.set_step(static_cast<std::uint64_t>(k));
  r.set_t_s(spec_.time_of_step(k));
  r.set_down_s(static_cast<double>(down_ns) * 1e-9);
  r.set_replay_s(std::chrono::duration<double>(SteadyClock::now() - replay_started).count());
  r.set_torn(torn);
  io::JournalEntry resumed;
  resumed.kind = io::JournalEntry::Kind::kResumed;
  resumed.step = k;
  resumed.down_ns = down_ns;
  resumed.replay_ns = static_cast<std::int64_t>(std::llround(r.replay_s() * 1e9));
  resumed.torn = torn;
  journal_->add(resumed);  // into the next step's batch: it is there once that step is
  spdlog::warn("resumed from {} at step {} (t = {:.3f} s) after {:.2f} s without a plant; {} steps replayed in {:.3f} s{}",
               path, k, spec_.time_of_step(k), r.down_s(), k, r.replay_s(),
               torn ? "; its last batch was torn (a crash mid-write) and was cut" : "");
}

std::optional<std::string> PlantDriver::run(const std::function<bool()>& stop) {
  try {
    prepare();
    return options_.realtime ? run_realtime(stop) : run_lockstep(stop);
  } catch (const std::exception& e) {
    return std::string(e.what());  // e.g. trajectory.csv could not be written
  }
}

// The steps run on the delivering thread (continue_lockstep); this thread starts step 0, then
// looks after status and the formation, and fails the run when a step's commands do not come.
std::optional<std::string> PlantDriver::run_lockstep(const std::function<bool()>& stop) {
  {
    const std::lock_guard lock(mutex_);
    lockstep_.last_step = spec_.step_count();
    lockstep_.running = true;
    if (resumed_at_ > lockstep_.last_step) return std::nullopt;  // it died writing its outputs
  }
  // Resumed: the step the checkpoint ends at, whose commands are in the agents' writers
  // (durable) if they answered it already.
  start_step(resumed_at_);
  ports_.take_pending();  // all of the step may be in already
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
  const std::int64_t steps = spec_.step_count();
  if (resumed_at_ > steps) return std::nullopt;  // it died writing its outputs
  const auto period = seconds(spec_.control_period_s);
  std::int64_t first = resumed_at_;
  std::optional<TickClock> clock;
  if (first == 0) {
    // Step 0 waits for every agent, so first-call costs (page faults, first allocations) do not
    // count as late commands; the clock starts when the last one is in.
    start_step(0);
    ports_.take_pending();  // what came before the run began
    if (auto failure = collect_all_commands(0, stop)) return failure;
    clock.emplace(period, options_.command_deadline_fraction, SteadyClock::now());
    finish_step(0, steps > 0);
    record_step();
    first = 1;
  } else {
    // Resumed: the clock is anchored again so that the step resumed at is due now.
    clock.emplace(period, options_.command_deadline_fraction, SteadyClock::now() - first * period);
  }
  for (std::int64_t k = first; k <= steps; ++k) {
    if (stop()) return "stopped by signal at step " + std::to_string(k);
    std::this_thread::sleep_until(clock->due(k));
    const bool overrun = clock->woke(k, SteadyClock::now());
    start_step(k);
    const auto command_deadline = clock->command_deadline(k);
    {
      std::unique_lock lock(mutex_);
      while (!core_.all_fresh()) {
        const auto now = SteadyClock::now();
        if (now >= command_deadline) break;
        auto wake = command_deadline;
        if (const auto next = core_.next_arrival()) {
          // An emulated delay falls due: wake then to count the command delivered.
          wake = std::min(wake, now + std::chrono::nanoseconds(std::max<std::int64_t>(0, *next - now_ns())));
        }
        step_ready_.wait_until(lock, wake);
        const std::int64_t refreshed_ns = now_ns();
        if (journal_) {
          io::JournalEntry e;
          e.kind = io::JournalEntry::Kind::kRefresh;
          e.now_ns = refreshed_ns;
          journal_->add(e);
        }
        core_.refresh(refreshed_ns);
      }
    }
    finish_step(k, k < steps, overrun);
    record_step();
    if ((k & kRealtimeHousekeepingMask) == 0) {
      const std::lock_guard lock(mutex_);
      housekeeping_locked();
    }
  }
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
  // No reruns here: the other processes end on the plant's DONE, and armada run confirms a
  // lockstep run's verdict after the run (io::confirm_verdict); a real-time run's timing is not
  // what a rerun reproduces.
  record::RunSummary summary = io::make_summary(scenario_, with_links, "run", io::Explain::kOff);
  rejections_.add_to(summary.mutable_rejections());
  for (const record::PlantResume& r : resumes_) *summary.add_plant_resumes() = r;
  wall_time_s += earlier_wall_s_;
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
  if (journal_) journal_->remove();  // the run is complete: nothing to resume
  journal_.reset();
  spdlog::info("done: {} steps in {:.2f} s wall; {}", ticks_, wall_time_s, summary.converged() ? "converged" : "NOT converged");
  return summary.converged() ? kExitOk : kExitNotConverged;
}

}  // namespace armada::runtime
