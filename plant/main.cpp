// armada-plant SCENARIO: the physics of all arms. Each step k it publishes every arm's joint
// state (to that arm's agent only), collects the torque commands for step k, holds them over the
// control period (zero-order hold; a passive joint gets none) and integrates.
//   lockstep: step k+1 starts only when every command of step k is in — deterministic.
//   realtime: ticks on an absolute-deadline clock; commands later than --command-deadline in the
//             tick are not waited for: the arm gets zero torque for that tick (--late-policy
//             zero, the default) or its last command again (hold), and the miss is counted.
// Between the newest delivered command and the joints sits the command watchdog (core, the same
// as in `armada sim`): a command older than faults.watchdog.command_timeout_s is replaced by the
// safe torque until fresh ones return; an actuator fault zeroes joint 1 from its time on.
// Received samples that are malformed (non-finite, out of range, another arm's id, a step from
// the future or going backwards) are never used: they are counted by reason in the record.
// At the end it writes summary.json and trajectory.csv, the same files as `armada sim`, plus
// the timing statistics.
#include <algorithm>
#include <memory>
#include <optional>
#include <thread>

#include <spdlog/spdlog.h>
#include <time.h>

#include "armada/core/agent_core.hpp"
#include "armada/core/monitor.hpp"
#include "armada/core/sample_summary.hpp"
#include "armada/io/record.hpp"
#include "armada/runtime/process.hpp"
#include "armada/runtime/node.hpp"
#include "armada/runtime/rejections.hpp"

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
};

// Torques beyond this are not a controller's output but corrupt data.
constexpr double kTorqueLimitNm = 1e6;

struct ArmLink {
  std::unique_ptr<dds::Topic<armada_wire_JointState>> state_topic;
  std::unique_ptr<dds::Topic<armada_wire_TorqueCommand>> command_topic;
  std::unique_ptr<dds::Writer<armada_wire_JointState>> state_writer;
  std::unique_ptr<dds::Reader<armada_wire_TorqueCommand>> command_reader;
};

struct Stats {
  std::uint64_t ticks = 0, overruns = 0, late = 0, held = 0;
  core::SampleSummary round_trip_us;
};

class Plant {
 public:
  Plant(const runtime::CommonOptions& common, const PlantOptions& options,
        const io::LoadedScenario& scenario, dds::ShutdownSignal& shutdown)
      : common_(common),
        options_(options),
        scenario_(scenario),
        spec_(scenario.spec),
        shutdown_(shutdown),
        node_(common.domain_id, armada_wire_ROLE_PLANT, 0, shutdown),
        formation_reader_(node_.participant, node_.formation_topic),
        inbox_(spec_.arms, spec_.network, spec_.control_period_s,
               common.mode() == runtime::Mode::kRealtime ? core::LinkClock::kWallClock : core::LinkClock::kSteps),
        watchdog_(spec_.arms, spec_.faults.watchdog, spec_.control_period_s) {
    for (std::size_t i = 0; i < spec_.arms.size(); ++i) {
      const std::uint32_t id = spec_.arms[i].id;
      ArmLink link;
      link.state_topic = std::make_unique<dds::Topic<armada_wire_JointState>>(
          node_.participant, armada_wire_JointState_desc, runtime::state_topic(id), runtime::per_step_qos(common.mode()));
      link.command_topic = std::make_unique<dds::Topic<armada_wire_TorqueCommand>>(
          node_.participant, armada_wire_TorqueCommand_desc, runtime::command_topic(id), runtime::per_step_qos(common.mode()));
      link.state_writer = std::make_unique<dds::Writer<armada_wire_JointState>>(node_.participant, *link.state_topic);
      link.command_reader = std::make_unique<dds::Reader<armada_wire_TorqueCommand>>(
          node_.participant, *link.command_topic, runtime::per_step_reader_qos(common.mode()));
      link.command_reader->set_status_mask(DDS_DATA_AVAILABLE_STATUS);
      node_.waitset.attach(link.command_reader->handle(), static_cast<dds_attach_t>(i + 1));
      links_.push_back(std::move(link));
      ids_.push_back(id);
      states_.push_back(spec_.arms[i].initial);
    }
    formation_reader_.set_status_mask(DDS_DATA_AVAILABLE_STATUS);
    node_.waitset.attach(formation_reader_.handle(), 0);
    last_command_step_.assign(spec_.arms.size(), -1);
    fresh_.assign(spec_.arms.size(), false);
    arrived_.assign(spec_.arms.size(), false);
    invalid_now_.assign(spec_.arms.size(), false);
  }

  int run() {
    node_.status.publish(armada_wire_STATE_STARTING, 0, 0);
    wait_for_peers();
    node_.status.publish(armada_wire_STATE_RUNNING, 0, 1);
    const auto wall_start = SteadyClock::now();
    const std::optional<std::string> failure = common_.mode() == runtime::Mode::kLockstep ? run_lockstep() : run_realtime();
    wall_time_s_ = std::chrono::duration<double>(SteadyClock::now() - wall_start).count();
    if (failure) {
      node_.status.publish(armada_wire_STATE_FAILED, step_, 0, *failure);
      throw std::runtime_error(*failure);
    }
    node_.status.publish(armada_wire_STATE_DONE, step_, 0);
    return write_outputs();
  }

 private:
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
      const std::vector<std::uint32_t> missing = node_.board.agents_not_ready(ids_);
      bool matched = true;
      for (const ArmLink& link : links_) {
        matched = matched && link.state_writer->matched_readers() > 0 && link.command_reader->matched_writers() > 0;
      }
      const bool formation = book_.complete() && !revisions_.empty() && revisions_.size() == book_.revisions().size();
      if (missing.empty() && matched && formation && node_.board.coordinator_ready()) return;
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
          what = "agents did not match the plant's topics";
        }
        throw std::runtime_error(what + " within " + fmt::format("{:g}", common_.start_timeout_s) + " s");
      }
    }
  }

  void publish_states(std::int64_t k) {
    const double t = spec_.time_of_step(k);
    for (std::size_t i = 0; i < links_.size(); ++i) {
      armada_wire_JointState s{};
      s.arm_id = ids_[i];
      s.step = static_cast<std::uint64_t>(k);
      s.t_s = t;
      s.q_rad[0] = states_[i].q[0];
      s.q_rad[1] = states_[i].q[1];
      s.q_dot_rad_s[0] = states_[i].q_dot[0];
      s.q_dot_rad_s[1] = states_[i].q_dot[1];
      s.stamp_ns = dds::now_realtime_ns();
      if (links_[i].state_writer->try_write(s) < 0) spdlog::warn("state write failed for arm {}", ids_[i]);
    }
  }

  // Takes every command that arrived and hands it to its emulated agent → plant link (in send
  // order, late ones included); marks the arms whose step-k command is in.
  void take_commands(std::int64_t k) {
    for (std::size_t i = 0; i < links_.size(); ++i) {
      (void)links_[i].command_reader->take_with([&](const armada_wire_TorqueCommand& c) {
        const auto step = static_cast<std::int64_t>(c.step);
        // Formatted only for a rejection: valid samples, every step, cost no string.
        auto what = [&] { return fmt::format("command for arm {} step {}", ids_[i], c.step); };
        if (c.arm_id != ids_[i]) {
          rejections_.count(runtime::kWrongId, what() + fmt::format(" claiming arm {}", c.arm_id), log());
          return;
        }
        const bool finite = runtime::all_finite(c.tau_nm, 2);
        if (!finite || std::abs(c.tau_nm[0]) >= kTorqueLimitNm || std::abs(c.tau_nm[1]) >= kTorqueLimitNm) {
          rejections_.count(finite ? runtime::kOutOfRange : runtime::kNonFinite,
                            what() + fmt::format(" tau = ({}, {}) N m", c.tau_nm[0], c.tau_nm[1]), log());
          watchdog_.count_invalid(i);
          // Real time: this tick's answer was unusable, so the arm gets the safe torque now
          // rather than an old command. Lockstep waits on for a valid one (--step-timeout).
          if (step == k) invalid_now_[i] = true;
          return;
        }
        if (step > k) {
          rejections_.count(runtime::kStepAhead, what() + fmt::format(" while the plant is at step {}", k), log());
          return;
        }
        if (step < last_command_step_[i]) {
          rejections_.count(runtime::kStepBackwards, what() + fmt::format(" after step {}", last_command_step_[i]), log());
          return;
        }
        if (step == last_command_step_[i]) return;  // a repeat of one already taken
        // Late answers count in the latency too: leaving them out would flatter the tail.
        stats_.round_trip_us.add(static_cast<double>(dds::now_realtime_ns() - c.state_stamp_ns) * 1e-3);
        last_command_step_[i] = step;
        inbox_.receive(i, step, core::Vec2(c.tau_nm[0], c.tau_nm[1]), runtime::steady_now_ns());
        if (step < k) {
          ++stats_.late;  // an answer to an earlier tick, after it was given up on
        } else {
          arrived_[i] = true;
          if (common_.mode() == runtime::Mode::kLockstep) fresh_[i] = true;
        }
      });
      // Real time: fresh once this step's command has also passed its emulated delay.
      if (common_.mode() == runtime::Mode::kRealtime && inbox_.delivered_step(i, runtime::steady_now_ns()) == k) fresh_[i] = true;
    }
  }



  [[nodiscard]] bool all_fresh() const {
    return std::all_of(fresh_.begin(), fresh_.end(), [](bool f) { return f; });
  }
  [[nodiscard]] bool all_arrived() const {
    return std::all_of(arrived_.begin(), arrived_.end(), [](bool f) { return f; });
  }
  void start_step() {
    std::fill(fresh_.begin(), fresh_.end(), false);
    std::fill(arrived_.begin(), arrived_.end(), false);
    std::fill(invalid_now_.begin(), invalid_now_.end(), false);
  }

  static spdlog::logger& log() { return *spdlog::default_logger_raw(); }

  void apply_and_record(std::int64_t k, bool integrate_after) {
    std::vector<core::Vec2>& tau = tau_applied_;
    tau.resize(links_.size());
    const double t_now = spec_.time_of_step(k);
    for (std::size_t i = 0; i < links_.size(); ++i) {
      // The link's newest delivered command (with ideal links: this step's); a realtime miss
      // under the zero policy coasts, an invalid answer gets the safe torque; then the watchdog.
      std::int64_t command_step = -1;
      core::Vec2 command = inbox_.current(i, k, runtime::steady_now_ns(), &command_step);
      const bool realtime = common_.mode() == runtime::Mode::kRealtime;
      if (realtime && invalid_now_[i] && !fresh_[i]) {  // a malformed sample never beats a valid one
        command = watchdog_.safe_torque(i, states_[i]);
      } else if (realtime && !fresh_[i] && options_.late_policy == "zero") {
        command = core::Vec2::Zero();
      }
      core::CommandWatchdog::Change change = core::CommandWatchdog::Change::kNone;
      command = watchdog_.filter(i, k, command_step, command, states_[i], &change);
      if (change == core::CommandWatchdog::Change::kEngaged) {
        spdlog::warn("arm {}: newest command is {} at t = {:.3f} s (watchdog {} s): applying the {} torque", ids_[i],
                     command_step < 0 ? std::string("missing") : fmt::format("{} steps old", k - command_step), t_now,
                     spec_.faults.watchdog.timeout_s,
                     spec_.faults.watchdog.safe == core::SafeTorque::kDamping ? "damping" : "zero");
      } else if (change == core::CommandWatchdog::Change::kReleased) {
        spdlog::info("arm {}: fresh commands again at t = {:.3f} s; watchdog released", ids_[i], t_now);
      }
      tau[i] = core::physical_torque(spec_.arms[i], spec_.faults, t_now, command);
      if (spec_.faults.joint1_failed(ids_[i], t_now) && !joint1_failure_logged_[i]) {
        joint1_failure_logged_[i] = true;
        spdlog::warn("arm {}: joint 1 actuator failed at t = {:.3f} s (scenario fault): it gets no torque from now on",
                     ids_[i], t_now);
      }
    }
    Eigen::VectorXd p(2 * spec_.arm_count());
    for (std::size_t i = 0; i < links_.size(); ++i) {
      p.segment<2>(2 * static_cast<Eigen::Index>(i)) = core::ee_position(spec_.arms[i].model, states_[i].q);
    }
    const double t = t_now;
    const core::FormationRevision& formation = formation_at(t);
    node_.status.progress(static_cast<std::uint64_t>(k), formation.revision);
    monitor_->observe(k, t, states_, tau, p, formation);
    trajectory_->write(k, t, states_, tau, p, formation);
    if (integrate_after) {
      for (std::size_t i = 0; i < links_.size(); ++i) {
        states_[i] = core::integrate(spec_.arms[i].model, states_[i], tau[i], spec_.control_period_s,
                                     spec_.substeps, spec_.integrator);
      }
    }
    ++stats_.ticks;
  }

  void prepare_outputs() {
    io::ensure_directory(options_.out_dir);
    monitor_ = std::make_unique<core::RunMonitor>(spec_);
    trajectory_ = std::make_unique<io::TrajectoryWriter>(options_.out_dir + "/trajectory.csv", spec_, options_.csv_every);
  }

  // Waits (lockstep style) until every agent's command of step k has come over DDS (whatever the
  // emulated link then does with it); an error names the silent agents.
  std::optional<std::string> collect_all_commands(std::int64_t k) {
    const auto step_timeout = std::chrono::duration<double>(options_.step_timeout_s);
    const auto started = SteadyClock::now();
    while (!all_arrived()) {
      if (shutdown_.requested()) return "stopped by signal at step " + std::to_string(k);
      (void)node_.waitset.wait(DDS_MSECS(100));
      take_commands(k);
      node_.status.heartbeat();
      if (SteadyClock::now() - started > step_timeout) {
        std::string missing;
        for (std::size_t i = 0; i < fresh_.size(); ++i) {
          if (!arrived_[i]) missing += (missing.empty() ? "" : ", ") + std::to_string(ids_[i]);
        }
        std::string invalid;
        if (const std::uint64_t n = rejections_.total()) invalid = " (" + std::to_string(n) + " samples rejected so far)";
        return "no command for step " + std::to_string(k) + " from agent(s) " + missing + " within " +
               fmt::format("{:g}", options_.step_timeout_s) + " s" + invalid;
      }
    }
    return std::nullopt;
  }

  std::optional<std::string> run_lockstep() {
    prepare_outputs();
    const std::int64_t steps = spec_.step_count();
    for (std::int64_t k = 0; k <= steps; ++k) {
      step_ = static_cast<std::uint64_t>(k);
      start_step();
      publish_states(k);
      if (auto failure = collect_all_commands(k)) return failure;
      apply_and_record(k, k < steps);
      if ((k & 0xff) == 0) {
        node_.board.poll();
        take_formation();
      }
    }
    return std::nullopt;
  }

  std::optional<std::string> run_realtime() {
    prepare_outputs();
    const std::int64_t steps = spec_.step_count();
    const auto period = std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(spec_.control_period_s));
    const auto deadline = std::chrono::duration_cast<SteadyClock::duration>(period * options_.command_deadline_fraction);
    // Step 0 waits for every agent, so first-call costs (page faults, first allocations) do not
    // count as late commands; the clock starts when the last one is in.
    start_step();
    publish_states(0);
    if (auto failure = collect_all_commands(0)) return failure;
    auto t0 = SteadyClock::now();
    apply_and_record(0, steps > 0);
    for (std::int64_t k = 1; k <= steps; ++k) {
      if (shutdown_.requested()) return "stopped by signal at step " + std::to_string(k);
      step_ = static_cast<std::uint64_t>(k);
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
      start_step();
      publish_states(k);
      const auto command_deadline = tick + deadline;
      while (!all_fresh()) {
        const auto left = command_deadline - SteadyClock::now();
        if (left <= SteadyClock::duration::zero()) break;
        auto timeout = std::chrono::duration_cast<std::chrono::nanoseconds>(left).count();
        if (const auto next = inbox_.next_arrival()) timeout = std::clamp<std::int64_t>(*next - runtime::steady_now_ns(), 0, timeout);
        (void)node_.waitset.wait(timeout);
        take_commands(k);
      }
      for (std::size_t i = 0; i < fresh_.size(); ++i) {
        if (fresh_[i]) continue;
        // hold: zero-order hold of the previous command. zero: the arm coasts this tick; a
        // held damping torque answers an old velocity and, at K_D T / I ≈ 1.5, can pump energy.
        ++stats_.held;
      }
      apply_and_record(k, k < steps);
      node_.status.heartbeat();  // rate-limited to one per 200 ms: at any control period
      if ((k & 0x3f) == 0) {
        node_.board.poll();
        take_formation();
      }
    }
    return std::nullopt;
  }

  int write_outputs() {
    const core::RunStats stats = monitor_->finish();
    trajectory_.reset();
    core::RunStats with_links = stats;
    with_links.links = inbox_.link_stats();  // the agents' links are merged in by armada run
    with_links.watchdog = watchdog_.stats();
    record::RunSummary summary = io::make_summary(scenario_, with_links, "run");
    rejections_.add_to(summary.mutable_rejections());
    record::TimingSummary* timing = summary.mutable_timing();
    timing->set_mode(common_.mode_name);
    timing->set_ticks(stats_.ticks);
    timing->set_tick_overruns(stats_.overruns);
    timing->set_late_commands(stats_.late);
    timing->set_missing_commands_held(stats_.held);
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
  dds::ShutdownSignal& shutdown_;
  runtime::Node node_;
  dds::Reader<armada_wire_Formation> formation_reader_;
  std::vector<ArmLink> links_;
  std::vector<std::uint32_t> ids_;
  std::vector<core::ArmState> states_;
  core::CommandInbox inbox_;
  core::CommandWatchdog watchdog_;
  runtime::Rejections rejections_{"plant"};
  std::vector<bool> invalid_now_;  // real time: this step's only answer was malformed
  std::vector<bool> joint1_failure_logged_ = std::vector<bool>(spec_.arms.size(), false);
  std::vector<std::int64_t> last_command_step_;
  std::vector<core::Vec2> tau_applied_;
  std::vector<bool> fresh_;    // this step's command is delivered (past its emulated link)
  std::vector<bool> arrived_;  // this step's command came over DDS
  runtime::FormationBook book_;
  std::vector<core::FormationRevision> revisions_;
  std::unique_ptr<core::RunMonitor> monitor_;
  std::unique_ptr<io::TrajectoryWriter> trajectory_;
  Stats stats_;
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
      ->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--duration", options.duration_s, "Simulated time in s (default: the scenario's)")
      ->check(CLI::PositiveNumber);
  app.add_option("--command-deadline", options.command_deadline_fraction,
                 "realtime: fraction of a tick to wait for commands before holding the last ones")
      ->capture_default_str()->check(CLI::Range(0.05, 0.95));
  app.add_option("--late-policy", options.late_policy,
                 "realtime: torque for an arm whose command is late: hold (the last one) or zero (coast)")
      ->capture_default_str()->check(CLI::IsMember({"hold", "zero"}));
  app.add_option("--step-timeout", options.step_timeout_s, "lockstep: fail when a step's commands take longer (s)")
      ->capture_default_str()->check(CLI::PositiveNumber);
  return armada::runtime::run_process(app, argc, argv, "armada-plant", [&] {
    armada::runtime::setup_logging("plant", common.log_level);
    armada::io::LoadedScenario scenario = armada::io::load_scenario(common.scenario_path);
    if (options.duration_s) scenario.spec.duration_s = *options.duration_s;
    armada::Plant plant(common, options, scenario, shutdown);
    return plant.run();
  });
}
