// armada-agent --id I[,J...] SCENARIO: the controller of one manipulator, over DDS. Wiring only:
// it creates the DDS entities, feeds what arrives to the runtime's agent objects and writes what
// they return. Of the scenario it keeps its own arm's section and the network section; the
// formation comes from the coordinator, the neighbours' positions from their agents.
//   the step (core::AgentCore, the object armada sim runs):  runtime::AgentStep (runtime/agent/agent_step.hpp)
//   start-up, the plant's presence, timeouts, stats, --id 1,3: runtime/agent/agent_node.hpp
//   the process of one arm (DDS entities, the step on the receive thread):  runtime/agent/agent_process.hpp
#include <CLI/CLI.hpp>

#include "armada/io/scenario.hpp"
#include "armada/runtime/agent/agent_node.hpp"
#include "armada/runtime/agent/agent_process.hpp"
#include "armada/runtime/shared/options.hpp"
#include "armada/runtime/shared/process.hpp"

int main(int argc, char** argv) {
  armada::runtime::AgentOptions options;
  return armada::runtime::process_main(
      argc, argv,
      {.program = "armada-agent",
       .about = "armada-agent: the controller of one manipulator (or of several, one thread each), over DDS.",
       .log_name = [&] {
         return options.arm_ids.size() == 1 ? "agent " + std::to_string(options.arm_ids.front())
                                            : std::string("agents");
       },
       .in_the_loop = true,
       .keeps_up_in_lockstep = false,
       .role = armada::runtime::options::kAgent},
      [&](CLI::App& app) { armada::runtime::add_agent_options(app, options); },
      [&](const armada::runtime::CommonOptions& common, armada::dds::ShutdownSignal& shutdown) {
    armada::runtime::check_agent_ids(options);
    armada::io::LoadOptions load;
    load.check_reachability = false;  // the coordinator and plant check the whole formation
    const armada::io::LoadedScenario scenario = armada::io::load_scenario(common.scenario_path, load);
    armada::runtime::check_agent_arms(options, scenario.spec, common.scenario_path);
    return armada::runtime::run_each_agent(options.arm_ids, [&](std::uint32_t id) {
      armada::runtime::AgentOptions own = options;
      own.arm_id = id;
      own.neighbour_wait_s = armada::runtime::options::kNeighbourWait.of(common.shared);
      const auto& arm = scenario.spec.arms[static_cast<std::size_t>(scenario.spec.index_of_id(id))];
      return armada::runtime::run_agent(common, own, scenario.spec, arm, shutdown);
    });
      });
}
