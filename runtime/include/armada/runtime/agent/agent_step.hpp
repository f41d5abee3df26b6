// An agent's step as a state machine with time passed in, around core::AgentCore: which joint
// state it answers, when its neighbours' positions are in (or need not be waited for), and
// what it sends. armada-agent feeds it checked samples from DDS and sends what it returns;
// a test feeds it by hand, without DDS or waiting.
//
//   lockstep:  a joint state is answered at once with the end-effector position; the command
//              follows once every incident neighbour's position of that step is in.
//   real time: a joint state is answered once its emulated delay has passed (the newest such);
//              the command goes out when the neighbours' positions of the step are in, or
//              `neighbour_wait` after the state at the latest (0: at once, with their latest).
// While the plant counts as lost the state stays pending, unanswered: if it was a false alarm,
// lockstep's plant still waits for exactly it. All times are steady-clock ns.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <vector>

#include "armada/core/agent_core.hpp"
#include "armada/runtime/shared/adapters.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/topics.hpp"

namespace armada::runtime {

// What one pass of the step decided to send.
struct AgentOutbox {
  std::optional<armada_wire_EePosition> ee;     // to the neighbours
  // To observers, every watch_every steps, with the command; its neighbours sequence points
  // into watch_neighbours, so write it while this outbox lives.
  std::optional<armada_wire_ArmWatch> watch;
  std::vector<armada_wire_NeighbourAge> watch_neighbours;
  std::optional<armada_wire_TorqueCommand> command;
  bool degraded_now = false;  // the actuator fault's PA law took over with this command
};

// How far the step is, for the agent's own thread (copied out under the agent's lock).
struct AgentProgress {
  bool answered_any = false;          // a state was answered: the run has begun
  std::int64_t last_progress_ns = 0;  // when a state was last answered (or listening began)
  std::uint64_t last_step = 0;        // of the newest command
  std::uint32_t revision = 0;         // the formation revision it used
};

struct AgentStepConfig {
  Mode mode = Mode::kLockstep;
  std::chrono::nanoseconds neighbour_wait{0};  // real time only
  std::int64_t watch_every = 20;               // steps between watch samples
};

class AgentStep {
 public:
  AgentStep(const core::ArmSpec& arm, const core::NetworkSpec& network, double period_s,
            const std::vector<std::uint32_t>& neighbours, std::optional<core::ActuatorFault> fault,
            const AgentStepConfig& config);

  // A checked joint state (runtime::check passed); kRepeat and kBackwards are not taken.
  StepOrder take_state(const armada_wire_JointState& s, std::int64_t now_ns);
  // A checked position of `neighbour`; likewise.
  StepOrder take_neighbour(std::uint32_t neighbour, const armada_wire_EePosition& p, std::int64_t now_ns);
  // Does what can be done now; `stamp_ns` stamps what it sends (CLOCK_REALTIME).
  void step(const FormationBook& book, std::int64_t now_ns, std::int64_t stamp_ns, AgentOutbox& out);
  // Real time: when step() next has something to do without a sample arriving.
  [[nodiscard]] std::optional<std::int64_t> next_deadline_ns() const;

  void set_plant_lost(bool lost) { plant_lost_ = lost; }
  void mark_progress(std::int64_t now_ns) { last_progress_ns_ = now_ns; }
  [[nodiscard]] std::uint64_t steps() const { return steps_; }
  [[nodiscard]] const core::AgentCore& core() const { return core_; }
  [[nodiscard]] AgentProgress progress() const { return {answered_any_, last_progress_ns_, last_step_, revision_}; }

 private:
  void answer(const armada_wire_JointState& s, std::int64_t now_ns);
  void answer_delivered_state(std::int64_t now_ns);
  void fill_watch(std::int64_t k, std::uint32_t revision, std::int64_t stamp_ns, AgentOutbox& out) const;
  // Every neighbour of edges_ (the revision's, at this arm) has sent the step's position, or the
  // real-time neighbour wait is over.
  [[nodiscard]] bool neighbours_ready(std::int64_t now_ns) const;
  [[nodiscard]] bool realtime() const { return config_.mode == Mode::kRealtime; }

  std::uint32_t id_;
  AgentStepConfig config_;
  std::optional<core::ActuatorFault> fault_;
  core::AgentCore core_;
  std::map<std::uint32_t, std::int64_t> neighbour_step_;         // newest position taken, per neighbour
  std::optional<armada_wire_JointState> state_;                  // the state being answered
  std::map<std::uint64_t, armada_wire_JointState> in_flight_;    // real time: in emulated flight
  std::int64_t last_received_step_ = -1;
  std::int64_t state_received_ns_ = 0;
  bool pending_ = false;
  bool ee_published_ = false;
  core::Vec2 position_sent_ = core::Vec2::Zero();  // to the neighbours, for this state
  bool answered_any_ = false;
  bool plant_lost_ = false;
  bool degraded_logged_ = false;
  std::int64_t last_progress_ns_ = 0;
  std::vector<core::IncidentEdge> edges_;
  std::uint64_t last_step_ = 0;
  std::uint32_t revision_ = 0;
  std::uint64_t steps_ = 0;
};

}  // namespace armada::runtime
