#include "armada/io/parameters.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace armada::io {

namespace {

using armada::scenario::Scenario;

// Long-run loss p with mean bursts of L steps: p_bg = 1/L, p_gb = p·p_bg/(1 − p).
void set_neighbour_burst(Scenario& s, double burst_steps) {
  auto* n = s.mutable_network()->mutable_neighbour();
  const double p = n->loss();
  n->clear_loss();
  n->set_p_bad_to_good(1.0 / burst_steps);  // burst_steps >= 1: not_a_burst_length
  n->set_p_good_to_bad(p >= 1.0 ? 1.0 : p * n->p_bad_to_good() / (1.0 - p));
  n->set_loss_bad(1.0);
}

void set_pa_arms(Scenario& s, double count) {
  const int pa = static_cast<int>(count);  // a whole number in [0, arms]: not_an_arm_count
  for (int a = 0; a < s.arms_size(); ++a) {
    s.mutable_arms(a)->set_actuation(a >= s.arms_size() - pa ? scenario::PASSIVE_ACTIVE : scenario::FULLY_ACTUATED);
  }
}

std::optional<std::string> not_an_arm_count(const Scenario& s, double count) {
  if (count >= 0 && count <= s.arms_size() && count == std::floor(count)) return std::nullopt;
  return "must be a whole number of arms from 0 to " + std::to_string(s.arms_size());
}

std::optional<std::string> not_a_burst_length(const Scenario&, double steps) {
  if (steps >= 1.0 && steps <= 1e6) return std::nullopt;  // a mean burst: at least one step
  return "must be a mean burst length in [1, 1e6] steps";
}

std::optional<std::string> not_one_actuator_fault(const Scenario& s, const std::string& origin) {
  if (s.faults().actuators_size() == 1) return std::nullopt;
  return "needs a scenario with exactly one faults.actuators entry, " + origin + " has " +
         std::to_string(s.faults().actuators_size());
}

const ScenarioParameter kParameters[] = {
    {.name = "neighbour_delay_s",
     .help = "Delay on every agent -> agent link, s",
     .set = [](Scenario& s, double v) { s.mutable_network()->mutable_neighbour()->set_delay_s(v); },
     .flag = "--neighbour-delay"},
    {.name = "neighbour_loss",
     .help = "Drop probability on every agent -> agent link",
     .set = [](Scenario& s, double v) { s.mutable_network()->mutable_neighbour()->set_loss(v); },
     .flag = "--neighbour-loss",
     .flag_high = 1.0},
    {.name = "neighbour_burst_steps",
     .help = "Mean burst length of the agent -> agent losses, steps (a Gilbert-Elliott channel whose long-run loss "
             "is neighbour_loss)",
     .set = set_neighbour_burst,
     .order = ApplyOrder::kAfterOthers,
     .bad_value = not_a_burst_length},  // it turns neighbour_loss, whatever the axis order, into the chain
    {.name = "state_delay_s",
     .help = "Delay on every plant -> agent link, s",
     .set = [](Scenario& s, double v) { s.mutable_network()->mutable_plant_to_agent()->set_delay_s(v); },
     .flag = "--state-delay"},
    {.name = "state_loss",
     .help = "Drop probability on every plant -> agent link",
     .set = [](Scenario& s, double v) { s.mutable_network()->mutable_plant_to_agent()->set_loss(v); },
     .flag = "--state-loss",
     .flag_high = 1.0},
    {.name = "command_delay_s",
     .help = "Delay on every agent -> plant link, s",
     .set = [](Scenario& s, double v) { s.mutable_network()->mutable_agent_to_plant()->set_delay_s(v); },
     .flag = "--command-delay"},
    {.name = "command_loss",
     .help = "Drop probability on every agent -> plant link",
     .set = [](Scenario& s, double v) { s.mutable_network()->mutable_agent_to_plant()->set_loss(v); },
     .flag = "--command-loss",
     .flag_high = 1.0},
    {.name = "kp",
     .help = "The scenario's K_P, N m per m^3 of formation gradient",
     .set = [](Scenario& s, double v) { s.mutable_gains()->set_kp(v); }},
    {.name = "kd",
     .help = "The scenario's K_D, N m s/rad",
     .set = [](Scenario& s, double v) { s.mutable_gains()->set_kd(v); }},
    {.name = "control_period_s",
     .help = "Control period T (zero-order hold), s",
     .set = [](Scenario& s, double v) { s.mutable_timing()->set_control_period_s(v); }},
    {.name = "pa_arms",
     .help = "How many of the last arms are passive-active (the others fully actuated)",
     .set = set_pa_arms,
     .bad_value = not_an_arm_count},
    {.name = "actuator_fault_t_s",
     .help = "Time of the scenario's one actuator fault (faults.actuators), s",
     .set = [](Scenario& s, double v) { s.mutable_faults()->mutable_actuators(0)->set_t_s(v); },
     .unfit = not_one_actuator_fault},
    {.name = "watchdog_timeout_s",
     .help = "The plant's command watchdog (faults.watchdog.command_timeout_s), s",
     .set = [](Scenario& s, double v) { s.mutable_faults()->mutable_watchdog()->set_command_timeout_s(v); }},
};

}  // namespace

std::span<const ScenarioParameter> scenario_parameters() { return kParameters; }

const ScenarioParameter* find_parameter(std::string_view name) {
  for (const ScenarioParameter& p : kParameters) {
    if (p.name == name) return &p;
  }
  return nullptr;
}

void apply_parameters(Scenario& scenario, std::span<const ScenarioParameter* const> parameters,
                      std::span<const double> values) {
  if (parameters.size() != values.size()) throw std::invalid_argument("apply_parameters: one value per parameter");
  for (const ApplyOrder order : {ApplyOrder::kInOrder, ApplyOrder::kAfterOthers}) {
    for (std::size_t i = 0; i < parameters.size(); ++i) {
      if (parameters[i]->order == order) parameters[i]->set(scenario, values[i]);
    }
  }
}

}  // namespace armada::io
