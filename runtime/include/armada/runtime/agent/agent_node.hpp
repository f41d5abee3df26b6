// What armada-agent decides around its step (runtime::AgentStep), with time passed in, so that a
// test drives each decision without DDS or waiting; agent/main.cpp only creates the DDS entities,
// feeds these objects and sends what they return.
//
//   start-up:  the 1 s listen for another agent of the same arm (duplicate_refusal), then the
//              wait for every formation revision (AgentFormation), whose incident edges say which
//              neighbours' position topics to read;
//   each step: the received samples checked and taken (take_checked_*), on Cyclone's thread,
//              and what the step decided written in the mode's order (send_outbox);
//   every kHousekeepingPeriod: the plant's presence, life cycle and the idle timeout
//              (AgentHousekeeping), which end the agent with an exit code;
//   the end:   the stats file (agent_link_report, write_agent_stats);
//   --id 1,3:  one agent per id, each on its own thread (run_each_agent).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <spdlog/logger.h>

#include "armada/core/system.hpp"
#include "armada/runtime/agent/agent_step.hpp"
#include "armada/runtime/shared/options.hpp"
#include "armada/runtime/shared/plant_life.hpp"
#include "armada/runtime/shared/plant_presence.hpp"
#include "armada/runtime/shared/rejections.hpp"
#include "armada/runtime/shared/status.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"
#include "record.pb.h"

namespace armada::runtime {

struct AgentOptions {
  std::vector<std::uint32_t> arm_ids;
  std::uint32_t arm_id = 0;       // the one this agent serves
  double neighbour_wait_s = options::kNeighbourWait.default_value;  // realtime; from CommonOptions::shared
  double idle_timeout_s = 30.0;
  double plant_lost_timeout_s = static_cast<double>(kPlantGoneAfter.count());
  std::string stats_file;  // where to write this agent's records at the end (JSON); {id} → arm id
};

void add_agent_options(CLI::App& app, AgentOptions& options);

// The step's configuration: --neighbour-wait in ns, a watch sample every kWatchPeriodS of
// simulated time.
[[nodiscard]] AgentStepConfig agent_step_config(Mode mode, const AgentOptions& options, double period_s);

// Refuses (StartRefused) an id listed twice, and several ids with a --stats-file without {id}.
void check_agent_ids(const AgentOptions& options);
// Refuses (StartRefused) an id that is not an arm of `spec` (loaded from `scenario_path`).
void check_agent_arms(const AgentOptions& options, const core::SystemSpec& spec, const std::string& scenario_path);

// Runs `run_one(id)` for every id and returns the worst exit code. One id runs on this thread
// and its exceptions reach the caller (run_process). Several run each on its own thread, where a
// refused start counts as kExitBadInput and any other exception as kExitRuntime (logged as
// "agent I: …"): one agent's failure does not stop the others, independent controllers that
// happen to share a process.
int run_each_agent(const std::vector<std::uint32_t>& ids, const std::function<int(std::uint32_t)>& run_one);

// Long enough for discovery on loopback and for an existing agent's latest heartbeat (kept
// TRANSIENT_LOCAL) to arrive; decided at its end, when a dead predecessor has been silent for
// the whole second (see is_older_agent_with_same_id).
inline constexpr std::chrono::milliseconds kDuplicateListen{1000};
// Why arm `arm_id` must not get a second agent, given the older live one the board knows
// (StatusBoard::older_agent_with_same_id), or nothing when there is none.
[[nodiscard]] std::optional<std::string> duplicate_refusal(std::uint32_t arm_id, const PeerStatus* older);

// The agent's formation: the revisions it accepted and the neighbours their incident edges give
// it, whose position topics it reads. Neighbours are added only until the step is built on them
// (freeze()): no reader is created once the step runs, because Cyclone matches a new reader
// under locks a listener may hold.
class AgentFormation {
 public:
  explicit AgentFormation(std::uint32_t self) : self_(self) {}

  // Offers a received revision to the book (a refused one is counted as kBadRevision); returns
  // the neighbours it adds, to create readers for (empty when refused, known or frozen).
  const std::vector<std::uint32_t>& offer(const WireRevision& revision, Rejections& rejections, spdlog::logger& log);

  // Start-up: the wait for every revision runs for `timeout_s` from `now`.
  void begin_wait(SteadyClock::time_point now, double timeout_s);
  // True while revisions are missing. Throws when `stop_requested` or the timeout has passed
  // before they are in, and StartRefused when this arm is in no edge of revision 1.
  [[nodiscard]] bool waiting(SteadyClock::time_point now, bool stop_requested) const;

  void freeze() { frozen_ = true; }
  // Every neighbour of any revision offered before freeze(), ascending.
  [[nodiscard]] const std::vector<std::uint32_t>& neighbours() const { return neighbours_; }
  [[nodiscard]] const FormationBook& book() const { return book_; }

 private:
  std::uint32_t self_;
  FormationBook book_;
  std::vector<std::uint32_t> neighbours_;
  std::vector<std::uint32_t> added_;
  std::vector<core::IncidentEdge> edges_;
  bool frozen_ = false;
  SteadyClock::time_point wait_until_{};
  double timeout_s_ = 0.0;
};

// A checked joint state into the step: a refused one (another arm's id, non-finite, step going
// backwards) is counted and never used. On the listener's thread, under the agent's lock;
// formats only what it refuses.
void take_checked_state(AgentStep& step, const armada_wire_JointState& s, std::uint32_t arm_id, std::int64_t now_ns,
                        Rejections& rejections, spdlog::logger& log);
// Likewise a position received on `neighbour`'s topic.
void take_checked_neighbour(AgentStep& step, std::uint32_t neighbour, const armada_wire_EePosition& p,
                            std::int64_t now_ns, Rejections& rejections, spdlog::logger& log);

// Writes what one pass of the step decided (call it after the agent's lock is released: a write
// may deliver, on this thread, to another agent of the process). Lockstep: the position first,
// which the neighbours wait for. Real time: the command first, which the plant's deadline waits
// for; the neighbours use the position a tick later anyway. The watch sample is best effort.
// Formats only a failed write or the actuator fault's switch to the PA law, once.
template <typename EeWriter, typename CommandWriter, typename WatchWriter>
void send_outbox(const AgentOutbox& out, Mode mode, EeWriter& ee, CommandWriter& command, WatchWriter& watch,
                 const std::optional<core::ActuatorFault>& fault, spdlog::logger& log) {
  const auto send_ee = [&] {
    if (out.ee && ee.try_write(*out.ee) < 0) log.warn("end-effector write failed at step {}", out.ee->step);
  };
  if (mode == Mode::kLockstep) send_ee();
  if (out.command && command.try_write(*out.command) < 0) {
    log.warn("command write failed at step {}", out.command->step);
  }
  if (mode == Mode::kRealtime) send_ee();
  if (out.watch) (void)watch.try_write(*out.watch);
  if (out.degraded_now) {
    log.warn("joint 1 actuator failed at t = {:g} s (scenario fault): running the passive-active law from step {}",
             fault->t_s, out.command->step);
  }
}

// How often the agent's own thread looks after status, formation and the plant's presence.
inline constexpr std::chrono::milliseconds kHousekeepingPeriod{50};

// The agent's own thread, every kHousekeepingPeriod: when the run has begun (RUNNING), whether
// the plant of this run is still there (runtime::PlantPresence: lost → stop commanding, back →
// resume, gone for --plant-lost-timeout → exit 3), done or failed, replaced by another run's
// plant, whether an older agent claims this arm, and the idle timeout (no joint state answered
// for --idle-timeout while the plant is not lost). It says why in `log` as it decides.
class AgentHousekeeping {
 public:
  AgentHousekeeping(std::uint32_t arm_id, double idle_timeout_s, double plant_lost_timeout_s, spdlog::logger& log);

  // When the thread wakes next: a period from `now`, or the step's next deadline if sooner.
  [[nodiscard]] static SteadyClock::time_point wake_at(SteadyClock::time_point now,
                                                       std::optional<std::int64_t> next_deadline_ns);

  // True once, the first time the agent has answered a state: it publishes RUNNING then, and
  // its heartbeats report its progress from then on (running()).
  bool begins_running(bool answered_any);
  [[nodiscard]] bool running() const { return running_; }

  // What the status board and the joint-state reader say.
  struct Peers {
    const PeerStatus* plant = nullptr;  // StatusBoard::plant()
    bool plant_writer_alive = false;    // the joint-state reader has a live writer
    bool older_agent = false;           // StatusBoard::older_agent_with_same_id
  };
  enum class PlantChange { kNone, kLost, kBack };
  struct Verdict {
    PlantChange plant = PlantChange::kNone;  // for AgentStep::set_plant_lost; kBack: answer at once
    std::optional<std::string> note;         // the text the status heartbeats carry from now on
    std::optional<int> exit_code;            // the agent stops with this
  };
  // `last_progress_ns`: AgentStep::progress().last_progress_ns, on the steady clock as `now`.
  Verdict update(SteadyClock::time_point now, const Peers& peers, std::int64_t last_progress_ns);

  [[nodiscard]] std::uint64_t times_plant_lost() const { return presence_.times_lost(); }

 private:
  std::uint32_t arm_id_;
  double idle_timeout_s_;
  double plant_lost_timeout_s_;
  spdlog::logger& log_;
  bool running_ = false;
  std::optional<std::uint64_t> plant_nonce_;  // the plant of this run, from its first heartbeat
  PlantPresence presence_;
  // Its end only: the agent's start is the plant's gate, and a lost plant presence_'s to judge.
  PlantLife life_{{.appear_within = std::nullopt, .gone_after = std::nullopt}, SteadyClock::now()};
};

// Where the stats of arm `id` go: `pattern` with its {id} replaced by the id.
[[nodiscard]] std::string stats_path_for(const std::string& pattern, std::uint32_t id);
// The agent's records at the end: its links, the edge terms dropped, the rejected samples, the
// times it lost the plant.
[[nodiscard]] record::LinkReport agent_link_report(const AgentStep& step, double period_s, const Rejections& rejections,
                                                   std::uint64_t times_plant_lost);
// Writes `report` as JSON to stats_path_for(pattern, id) (nothing for an empty pattern: no
// --stats-file); false, having logged why, when the file could not be written.
bool write_agent_stats(const std::string& pattern, std::uint32_t id, const record::LinkReport& report,
                       spdlog::logger& log);

}  // namespace armada::runtime
