#include "armada/runtime/observe/view_state.hpp"

#include <algorithm>
#include <cmath>

#include <nlohmann/json.hpp>

#include "armada/core/arm.hpp"

namespace armada::runtime {
namespace {

using nlohmann::json;

json pair(const core::Vec2& v) { return json::array({v.x(), v.y()}); }

}  // namespace

ViewState::ViewState(const core::SystemSpec& spec, std::string scenario_name, int domain_id)
    : scenario_(std::move(scenario_name)),
      domain_(domain_id),
      period_s_(spec.control_period_s),
      tolerance_m_(spec.tolerance_m),
      watchdog_steps_(std::llround(spec.faults.watchdog.timeout_s / spec.control_period_s)) {
  for (const core::ArmSpec& a : spec.arms) {
    Arm arm;
    arm.id = a.id;
    arm.passive_active = a.actuation == core::Actuation::kPassiveActive;
    arm.base = a.model.p_world_base;
    arm.lengths = core::Vec2(a.model.link1.length_m, a.model.link2.length_m);
    index_[a.id] = arms_.size();
    arms_.push_back(arm);
  }
}

void ViewState::take_watch(const armada_wire_ArmWatch& w, std::int64_t now_ns) {
  const auto it = index_.find(w.arm_id);
  if (it == index_.end()) return;
  Arm& arm = arms_[it->second];
  // A restarted run starts again at step 0; otherwise an older step is a late duplicate.
  if (static_cast<std::int64_t>(w.step) < arm.step && w.step != 0) return;
  arm.step = static_cast<std::int64_t>(w.step);
  arm.t_s = w.t_s;
  arm.q = core::Vec2(w.q_rad[0], w.q_rad[1]);
  arm.p = core::Vec2(w.p_world_m[0], w.p_world_m[1]);
  arm.revision = w.formation_revision;
  arm.received_ns = now_ns;
  arm.neighbour_steps_behind.clear();
  for (std::uint32_t i = 0; i < w.neighbours._length; ++i) {
    arm.neighbour_steps_behind[w.neighbours._buffer[i].arm_id] = w.neighbours._buffer[i].steps_behind;
  }
  ++sequence_;
}

void ViewState::take_revision(const WireRevision& revision) {
  if (book_.offer(revision, nullptr)) ++sequence_;
}

void ViewState::take_processes(const std::vector<PeerStatus>& present, SteadyClock::time_point now) {
  std::vector<Process> processes;
  for (const PeerStatus& p : present) {
    Process process;
    process.role = role_label(p.status.role);
    process.id = p.status.arm_id;
    process.state = state_name(p.status.state);
    process.step = p.status.step;
    process.text = std::string(p.status.text, strnlen(p.status.text, sizeof p.status.text));
    process.age_s = std::chrono::duration<double>(now - p.heard).count();
    processes.push_back(std::move(process));
  }
  std::sort(processes.begin(), processes.end(), [](const Process& a, const Process& b) {
    return std::tie(a.role, a.id) < std::tie(b.role, b.id);
  });
  // Ages change on every call; the page needs a new sequence only when something else did.
  const bool changed = processes.size() != processes_.size() ||
                       !std::equal(processes.begin(), processes.end(), processes_.begin(), [](const Process& a, const Process& b) {
                         return a.role == b.role && a.id == b.id && a.state == b.state && a.step == b.step && a.text == b.text;
                       });
  processes_ = std::move(processes);
  if (changed) ++sequence_;
}

double ViewState::t_s() const {
  double t = 0.0;
  for (const Arm& a : arms_) {
    if (a.step >= 0) t = std::max(t, a.t_s);
  }
  return t;
}

std::vector<std::optional<double>> ViewState::edge_errors(const WireRevision& revision) const {
  std::vector<std::optional<double>> out;
  for (const WireEdge& e : revision.edges) {
    const auto tail = index_.find(e.tail), head = index_.find(e.head);
    if (tail == index_.end() || head == index_.end() || arms_[tail->second].step < 0 || arms_[head->second].step < 0) {
      out.emplace_back();
    } else {
      out.emplace_back((arms_[tail->second].p - arms_[head->second].p).norm() - e.distance_m);
    }
  }
  return out;
}

std::optional<double> ViewState::max_error_m() const {
  const WireRevision* revision = book_.at(t_s());
  if (revision == nullptr) return std::nullopt;
  std::optional<double> worst;
  for (const std::optional<double>& e : edge_errors(*revision)) {
    if (!e) return std::nullopt;  // not known until every edge is
    worst = std::max(worst.value_or(0.0), std::abs(*e));
  }
  return worst;
}

std::string ViewState::state_json(std::int64_t now_ns) const {
  json out;
  out["seq"] = sequence_;
  out["scenario"] = scenario_;
  out["domain"] = domain_;
  out["tolerance_m"] = tolerance_m_;
  double newest_t = 0.0;
  std::uint32_t revision = 0;
  json arms = json::array();
  for (const Arm& a : arms_) {
    json arm;
    arm["id"] = a.id;
    arm["actuation"] = a.passive_active ? "PA" : "FA";
    arm["base_m"] = pair(a.base);
    arm["link_lengths_m"] = pair(a.lengths);
    arm["step"] = a.step;
    if (a.step >= 0) {
      arm["t_s"] = a.t_s;
      arm["q_rad"] = pair(a.q);
      arm["p_world_m"] = pair(a.p);
      arm["age_s"] = static_cast<double>(now_ns - a.received_ns) * 1e-9;
      newest_t = std::max(newest_t, a.t_s);
      revision = std::max(revision, a.revision);
    } else {
      arm["t_s"] = nullptr;
      arm["q_rad"] = nullptr;
      arm["p_world_m"] = nullptr;
      arm["age_s"] = nullptr;
    }
    arms.push_back(arm);
  }
  out["arms"] = arms;
  out["t_s"] = newest_t;
  out["revision"] = revision;
  json edges = json::array();
  if (const WireRevision* r = book_.at(newest_t); r != nullptr) {
    out["revision"] = r->revision;
    const std::vector<std::optional<double>> errors = edge_errors(*r);
    for (std::size_t k = 0; k < r->edges.size(); ++k) {
      const WireEdge& e = r->edges[k];
      json edge = {{"tail", e.tail}, {"head", e.head}, {"distance_m", e.distance_m}};
      edge["distance_now_m"] = errors[k] ? json(*errors[k] + e.distance_m) : json(nullptr);
      edge["error_m"] = errors[k] ? json(*errors[k]) : json(nullptr);
      edges.push_back(edge);
    }
  }
  const std::optional<double> max_error = max_error_m();
  out["edges"] = edges;
  out["max_error_m"] = max_error ? json(*max_error) : json(nullptr);
  json processes = json::array();
  for (const Process& p : processes_) {
    processes.push_back({{"role", p.role}, {"id", p.id}, {"state", p.state}, {"step", p.step}, {"text", p.text}, {"age_s", p.age_s}});
  }
  out["processes"] = processes;
  json links = json::array();
  for (const Arm& a : arms_) {
    const bool stale = a.step < 0 || now_ns - a.received_ns > std::chrono::nanoseconds(kStaleAfter).count();
    for (const auto& [from, behind] : a.neighbour_steps_behind) {
      const char* state = stale ? "lost" : core::link_health_name(core::link_health(behind, watchdog_steps_));
      links.push_back({{"from", from}, {"to", a.id}, {"age_s", behind < 0 ? json(nullptr) : json(static_cast<double>(behind) * period_s_)},
                       {"state", state}});
    }
  }
  out["links"] = links;
  return out.dump();
}

}  // namespace armada::runtime
