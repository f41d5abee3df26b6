#include "armada/runtime/launch/process_faults.hpp"

#include <cstdio>

#include <sys/wait.h>

#include "armada/core/format.hpp"
#include "armada/dds/dds.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"

namespace armada::runtime {

std::string fault_target(const core::ProcessFault& fault) {
  return fault.kind == core::ProcessFaultKind::kKillCoordinator ? "coordinator" : "agent " + std::to_string(fault.arm_id);
}

FaultSchedule::FaultSchedule(std::vector<core::ProcessFault> faults) {
  for (core::ProcessFault& f : faults) pending_.push_back({.fault = std::move(f), .killed = false, .restart_at = {}});
}

std::vector<FaultAction> FaultSchedule::due(double t_s, SteadyClock::time_point now, const RunningQuery& running) {
  std::vector<FaultAction> actions;
  for (Pending& p : pending_) {
    const std::string name = fault_target(p.fault);
    const std::optional<bool> runs = running(name);
    if (!runs) continue;
    if (!p.killed && t_s >= p.fault.t_s && *runs) {
      p.killed = true;
      if (p.fault.restart_after_s) {
        p.restart_at = now + std::chrono::duration_cast<SteadyClock::duration>(
                                 std::chrono::duration<double>(*p.fault.restart_after_s));
      }
      actions.push_back({.kind = FaultAction::Kind::kKill, .process = name});
    } else if (p.killed && p.restart_at && now >= *p.restart_at && !*runs) {
      p.restart_at.reset();
      actions.push_back({.kind = FaultAction::Kind::kRestart, .process = name});
    }
  }
  return actions;
}

bool FaultSchedule::restart_pending() const {
  return std::any_of(pending_.begin(), pending_.end(), [](const Pending& p) { return p.restart_at.has_value(); });
}

void carry_out(const std::vector<FaultAction>& actions, double t_s, Supervisor& supervisor, record::RunSummary& events) {
  for (const FaultAction& a : actions) {
    Child* child = supervisor.find(a.process);
    if (child == nullptr) continue;
    const bool kill = a.kind == FaultAction::Kind::kKill;
    if (kill) {
      child->killed_by_fault = true;
      supervisor.signal(*child, SIGKILL);
    } else {
      supervisor.restart(*child);
    }
    const char* event = kill ? "killed (SIGKILL)" : "restarted";
    record::ProcessEvent* e = events.add_process_events();
    e->set_process(a.process);
    e->set_event(event);
    e->set_t_s(t_s);
    std::fprintf(stderr, "armada run: fault: %s %s at t = %.3f s\n", a.process.c_str(), event, t_s);
  }
}

struct PlantClock::Impl {
  Impl(const core::SystemSpec& s, int domain, std::optional<std::string> dds_config)
      : spec(s),
        participant(domain, std::move(dds_config)),
        topic(participant, armada_wire_Status_desc, kStatusTopic, status_writer_qos()),
        board(participant, topic) {}

  const core::SystemSpec& spec;
  dds::Participant participant;
  dds::Topic<armada_wire_Status> topic;
  StatusBoard board;
  double t_s = 0.0;
};

PlantClock::PlantClock(const core::SystemSpec& spec, int domain, std::optional<std::string> dds_config)
    : impl_(std::make_unique<Impl>(spec, domain, std::move(dds_config))) {}

PlantClock::~PlantClock() = default;

double PlantClock::poll() {
  impl_->board.poll();
  const PeerStatus* plant = impl_->board.plant();
  if (plant != nullptr && plant->status.state == armada_wire_STATE_RUNNING) {
    impl_->t_s = impl_->spec.time_of_step(static_cast<std::int64_t>(plant->status.step));
  }
  return impl_->t_s;
}

}  // namespace armada::runtime
