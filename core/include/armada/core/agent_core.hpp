// One agent's step logic with its incoming links emulated: what it knows of its own joint state
// and of its neighbours' positions at step k, what it publishes, and the torque it commands.
// The in-process simulator and the armada-agent process both run this class, so with the same
// seed they make the same decisions and compute the same numbers.
//
// Step k: receive_state(k, …) and receive_neighbour(j, k, …) for every message sent at step k
// (the emulated link decides when, or whether, each is delivered), then position(k), then
// command(k, edges). With LinkClock::kWallClock (real time) every call also passes the wall
// clock `now_ns`: delays then run from the moment a message really arrived, and what is
// delivered is what has arrived by now.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <vector>

#include "armada/core/control.hpp"
#include "armada/core/integrator.hpp"
#include "armada/core/network.hpp"
#include "armada/core/system.hpp"

namespace armada::core {

// (neighbour arm id, steps behind) per incident edge.
using NeighbourAges = std::vector<std::pair<std::uint32_t, std::int64_t>>;

class AgentCore {
 public:
  // `neighbours`: every arm id this agent may hear from (over all formation revisions).
  AgentCore(const ArmSpec& arm, const NetworkSpec& network, double period_s,
            const std::vector<std::uint32_t>& neighbours, LinkClock clock = LinkClock::kSteps);

  // From fault.t_s + fault.detection_delay_s on, command() runs the PA law (joint 1 failed).
  void set_actuator_fault(const ActuatorFault& fault);

  void receive_state(std::int64_t step, const ArmState& state, std::int64_t now_ns = 0);
  void receive_neighbour(std::uint32_t neighbour, std::int64_t step, const Vec2& p_world, std::int64_t now_ns = 0);

  // The end-effector position published at step k, from the newest joint state delivered (the
  // initial state, known from the scenario, before any is).
  [[nodiscard]] Vec2 position(std::int64_t step, std::int64_t now_ns = 0);
  // τ(k) from the newest delivered state and the neighbours' newest delivered positions, under
  // the stale-data policy; edges without usable data are left out (and counted).
  [[nodiscard]] Vec2 command(std::int64_t step, std::span<const IncidentEdge> edges, std::int64_t now_ns = 0);
  // Real time: the step of the newest joint state delivered by now (−1 before any), and when
  // the next one in flight arrives.
  [[nodiscard]] std::int64_t delivered_state_step(std::int64_t now_ns);
  [[nodiscard]] std::optional<std::int64_t> next_state_arrival() const { return state_inbox_.next_arrival(); }

  // Per incident neighbour of the last command, in edge order: how many steps behind that
  // command's step the position it used was (−1: none usable). What observers call the link's
  // health. A vector reused step after step: no allocation in the loop once it has its size.
  [[nodiscard]] const NeighbourAges& neighbour_ages() const { return ages_; }
  [[nodiscard]] std::vector<LinkStats> link_stats() const;
  [[nodiscard]] std::uint64_t terms_dropped() const { return terms_dropped_; }
  [[nodiscard]] std::uint32_t id() const { return id_; }

 private:
  struct NeighbourLink {
    LinkChannel channel;
    Inbox<Vec2> inbox;
  };

  [[nodiscard]] std::int64_t key(std::int64_t step, std::int64_t now_ns) const {
    return clock_ == LinkClock::kSteps ? step : now_ns;
  }

  std::uint32_t id_;
  LinkClock clock_;
  ArmController controller_;
  Gains gains_;
  std::optional<ArmController> degraded_;  // the PA law for a failed joint 1
  double degraded_from_s_ = 0.0;
  StalePolicy stale_;
  double period_s_;
  ArmState initial_;
  LinkChannel state_channel_;
  Inbox<ArmState> state_inbox_;
  std::map<std::uint32_t, NeighbourLink> neighbours_;
  std::vector<NeighbourTerm> terms_;
  NeighbourAges ages_;
  std::uint64_t terms_dropped_ = 0;
};

// Every arm id arm `id` may hear from across the formation's revisions.
[[nodiscard]] std::vector<std::uint32_t> all_neighbours(const SystemSpec& spec, std::uint32_t id);

}  // namespace armada::core
