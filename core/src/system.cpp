#include "armada/core/system.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace armada::core {

std::int64_t SystemSpec::step_count() const {
  // Round, not truncate: 10 s / 1 ms must give 10000 steps despite 10 / 0.001 = 9999.999…
  return static_cast<std::int64_t>(std::llround(duration_s / control_period_s));
}

int SystemSpec::index_of_id(std::uint32_t id) const {
  for (std::size_t i = 0; i < arms.size(); ++i) {
    if (arms[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

std::vector<IncidentEdge> incident_edges(const SystemSpec& spec, const FormationRevision& revision,
                                         std::uint32_t id) {
  const int self = spec.index_of_id(id);
  std::vector<IncidentEdge> out;
  for (const Edge& e : revision.edges) {
    if (e.tail == self) out.push_back({spec.arms[static_cast<std::size_t>(e.head)].id, e.distance_m});
    if (e.head == self) out.push_back({spec.arms[static_cast<std::size_t>(e.tail)].id, e.distance_m});
  }
  return out;
}

std::vector<std::uint64_t> process_fault_steps(const SystemSpec& spec) {
  std::vector<std::uint64_t> steps;
  const double end_s = spec.time_of_step(spec.step_count());
  for (const ProcessFault& f : spec.faults.processes) {
    if (!(f.t_s <= end_s)) continue;  // after the run: never due
    auto k = static_cast<std::int64_t>(std::ceil(f.t_s / spec.control_period_s));
    while (k > 0 && spec.time_of_step(k - 1) >= f.t_s) --k;  // the division's rounding, either way
    while (spec.time_of_step(k) < f.t_s) ++k;
    steps.push_back(static_cast<std::uint64_t>(std::max<std::int64_t>(k, 0)));
  }
  std::sort(steps.begin(), steps.end());
  return steps;
}

}  // namespace armada::core
