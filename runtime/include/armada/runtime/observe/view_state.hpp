// What `armada view` shows, kept apart from DDS and HTTP so a test drives it by hand: the arms'
// newest watch samples, the formation in force, the processes' states and the links' health,
// rendered as the page's /state.json (view/web/index.html reads it). Times are passed in.
//
// Link health, from the watch samples' neighbour ages (how many steps behind the agent's own
// step the newest position of that neighbour was when it computed its command), graded by
// core::link_health with the plant's command watchdog as the bound for lost; and lost whatever
// the age when the agent's newest sample is older than kStaleAfter.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "armada/core/system.hpp"
#include "armada/runtime/shared/peers.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/topics.hpp"

namespace armada::runtime {

// An arm whose newest sample is older than this (wall time) shows as lost: 10 watch periods.
inline constexpr std::chrono::milliseconds kStaleAfter{1000};

class ViewState {
 public:
  ViewState(const core::SystemSpec& spec, std::string scenario_name, int domain_id);

  // A watch sample that passed runtime::check; an older step than the arm's newest is ignored.
  void take_watch(const armada_wire_ArmWatch& w, std::int64_t now_ns);
  // An accepted formation revision (FormationBook::offer said yes).
  void take_revision(const WireRevision& revision);
  // The processes heard recently (StatusBoard::present()).
  void take_processes(const std::vector<PeerStatus>& present, SteadyClock::time_point now);

  // The page's state.json.
  [[nodiscard]] std::string state_json(std::int64_t now_ns) const;
  // The newest simulated time of any arm's sample (0 before the first).
  [[nodiscard]] double t_s() const;
  // The largest |‖z_k‖ − d_k| of the revision in force at t_s(), once every edge's ends are in.
  [[nodiscard]] std::optional<double> max_error_m() const;
  [[nodiscard]] std::uint64_t sequence() const { return sequence_; }

 private:
  struct Arm {
    std::uint32_t id = 0;
    bool passive_active = false;
    core::Vec2 base = core::Vec2::Zero();
    core::Vec2 lengths = core::Vec2::Zero();
    std::int64_t step = -1;
    double t_s = 0.0;
    core::Vec2 q = core::Vec2::Zero();
    core::Vec2 p = core::Vec2::Zero();
    std::uint32_t revision = 0;
    std::int64_t received_ns = 0;
    std::map<std::uint32_t, std::int64_t> neighbour_steps_behind;
  };
  // ‖z_k‖ − d_k per edge of the revision in force, nothing for an edge missing an end.
  [[nodiscard]] std::vector<std::optional<double>> edge_errors(const WireRevision& revision) const;

  struct Process {
    std::string role;
    std::uint32_t id = 0;
    std::string state;
    std::uint64_t step = 0;
    std::string text;
    double age_s = 0.0;
  };

  std::string scenario_;
  int domain_;
  double period_s_;
  double tolerance_m_;
  std::int64_t watchdog_steps_;
  std::vector<Arm> arms_;
  std::map<std::uint32_t, std::size_t> index_;
  FormationBook book_;
  std::vector<Process> processes_;
  std::uint64_t sequence_ = 0;
};

}  // namespace armada::runtime
