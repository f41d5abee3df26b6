// A whole scenario in core types (no protobuf): the arms, the formation and its schedule, timing.
// Arms are addressed by index 0..N−1; `id` is the user's name for the arm.
#pragma once

#include <cstdint>
#include <vector>

#include "armada/core/arm_spec.hpp"
#include "armada/core/control.hpp"
#include "armada/core/faults.hpp"
#include "armada/core/formation.hpp"
#include "armada/core/integrator.hpp"
#include "armada/core/network.hpp"

namespace armada::core {

struct SystemSpec {
  std::vector<ArmSpec> arms;
  std::vector<FormationRevision> formations;  // revision 1 at t = 0 first, then by time
  double control_period_s = 1e-3;
  int substeps = 4;
  Integrator integrator = Integrator::kRk4;
  double duration_s = 10.0;
  double tolerance_m = 1e-3;  // converged when every |‖z_k‖ − d_k| stays below this
  NetworkSpec network;        // emulated link impairments (ideal by default)
  FaultSpec faults;           // actuator faults, the plant's command watchdog, process faults

  [[nodiscard]] int arm_count() const { return static_cast<int>(arms.size()); }
  [[nodiscard]] std::int64_t step_count() const;
  // t_k = k T, computed the same way everywhere so the distributed run matches bit for bit.
  [[nodiscard]] double time_of_step(std::int64_t step) const {
    return static_cast<double>(step) * control_period_s;
  }
  // The revision in force at time t (formations sorted by t_effective_s).
  [[nodiscard]] const FormationRevision& revision_at(double t_s) const { return core::revision_at(formations, t_s); }
  [[nodiscard]] int index_of_id(std::uint32_t id) const;  // −1 when unknown
};

// For each scheduled process fault within the run, the first step whose time reaches its t_s
// (the launcher's FaultSchedule::due kills at t ≥ t_s), ascending: the plant announces its time
// at once at these steps, not only with its heartbeat.
[[nodiscard]] std::vector<std::uint64_t> process_fault_steps(const SystemSpec& spec);

// Arm `id`'s edges in a revision, in the revision's edge order (the order the gradient sums in).
[[nodiscard]] std::vector<IncidentEdge> incident_edges(const SystemSpec& spec, const FormationRevision& revision,
                                                       std::uint32_t id);

}  // namespace armada::core
