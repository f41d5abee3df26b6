// armada-recorder SCENARIO --domain D --out FILE: writes record.mcap of a distributed run from
// what crosses DDS. It subscribes like any other participant — to every arm's joint states,
// commands and end-effector positions, its watch samples (link health), the formation and the
// status topic — so it records a
// run on this host or across hosts; it publishes only its own status (READY once it hears every
// writer, which the plant waits for). Its process is runtime/observe/recorder.hpp. It ends when the plant reports DONE
// or FAILED (after a short drain of what is still in flight) or on SIGINT/SIGTERM, and then
// finishes the file. `armada run --record` starts it beside a run; `armada record` runs it.
#include <string>

#include <CLI/CLI.hpp>

#include "armada/io/scenario.hpp"
#include "armada/io/telemetry.hpp"
#include "armada/runtime/observe/recorder.hpp"
#include "armada/runtime/shared/process.hpp"

int main(int argc, char** argv) {
  std::string out = "record.mcap";
  bool continue_record = false;
  return armada::runtime::process_main(
      argc, argv,
      {.program = "armada record",
       .about = "armada record: writes record.mcap of a distributed run from what crosses DDS (subscribes only).",
       .log_name = [] { return std::string("recorder"); },
       .in_the_loop = false,  // an observer: never above the loop
       .keeps_up_in_lockstep = true,
       .role = armada::runtime::options::kRecorder},
      [&](CLI::App& app) {
        app.add_option("--out", out, "MCAP file to write")->capture_default_str();
        app.add_flag("--continue", continue_record,
                     "Go on with OUT.partial, the record a killed recorder of this run left (armada run --respawn "
                     "starts a recorder again so); the gap is marked in its events");
      },
      [&](const armada::runtime::CommonOptions& common, armada::dds::ShutdownSignal& shutdown) {
        const armada::io::LoadedScenario scenario =
            armada::io::load_scenario(common.scenario_path, {.check_reachability = false});
        armada::io::check_record_destination(out, common.scenario_path);
        return armada::runtime::run_recorder(common, scenario, out, continue_record, shutdown);
      });
}
