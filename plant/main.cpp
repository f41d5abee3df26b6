// armada-plant SCENARIO: the physics of all arms. Each step k it publishes every arm's joint
// state (to that arm's agent only), collects the torque commands for step k, holds them over the
// control period (zero-order hold; a passive joint gets none) and integrates. The step logic is
// core::PlantCore, the same object `armada sim` runs:
//   lockstep: step k+1 starts only when every command of step k is in — deterministic.
//   realtime: ticks on an absolute-deadline clock; commands later than --command-deadline in the
//             tick are not waited for: the arm coasts that tick (--late-policy zero, the
//             default) or keeps its last command (hold), and the miss is counted.
// Commands are taken on Cyclone's receive thread as they arrive (a listener: no wake-up of this
// process's step thread per sample); the step thread is woken once, when the last one is in.
// Received samples that are malformed (non-finite, another arm's id, a step from the future or
// going backwards) are never used: they are counted by reason in the record.
// At the end it writes summary.json and trajectory.csv, the same files as `armada sim`, plus
// the timing statistics.
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "armada/io/files.hpp"
#include "armada/runtime/plant/plant_driver.hpp"
#include "armada/runtime/plant/plant_process.hpp"
#include "armada/runtime/shared/process.hpp"

int main(int argc, char** argv) {
  armada::runtime::PlantOptions plant_options;
  const CLI::Option* out_option = nullptr;
  return armada::runtime::process_main(
      argc, argv,
      {.program = "armada-plant",
       .about = "armada-plant: simulates every manipulator's dynamics and serves the agents over DDS.",
       .log_name = [] { return std::string("plant"); },
       .in_the_loop = true,
       .keeps_up_in_lockstep = false,
       .role = armada::runtime::options::kPlant},
      [&](CLI::App& app) {
        armada::runtime::PlantOptions& o = plant_options;
        out_option = app.add_option("--out", o.out_dir, "Directory for summary.json, trajectory.csv and plant.journal")
                         ->capture_default_str();
        app.add_flag("--wait-for-recorder", o.wait_for_recorder,
                     "Start stepping only once an armada-recorder on the domain hears every writer (armada run "
                     "--record)");
        CLI::Option* no_checkpoint = app.add_flag(
            "--no-checkpoint", o.no_checkpoint,
            "Write no OUT/plant.journal (the checkpoint a plant resumes from); only to measure what it costs");
        app.add_option("--resume", o.resume_dir,
                       "Go on with the run whose plant died, from DIR/plant.journal (its checkpoint), writing into DIR; "
                       "start it with the scenario and options that run had")
            ->excludes(no_checkpoint);
      },
      [&](const armada::runtime::CommonOptions& common, armada::dds::ShutdownSignal& shutdown) {
        armada::runtime::PlantOptions& o = plant_options;
        if (!o.resume_dir.empty()) {
          // The run's outputs are where its checkpoint is.
          if (out_option->count() > 0 && o.out_dir != o.resume_dir) {
            throw armada::BadInput("--resume " + o.resume_dir + " writes into " + o.resume_dir + ", not --out " +
                                   o.out_dir + ": give one of them");
          }
          o.out_dir = o.resume_dir;
        }
        const armada::io::LoadedScenario scenario = armada::runtime::load_plant_scenario(common);
        const armada::runtime::PlantDriverOptions driver_options =
            armada::runtime::plant_driver_options(common, o.out_dir, !o.no_checkpoint);
        // A checkpoint that cannot be resumed is refused before anything joins the domain.
        std::unique_ptr<armada::io::JournalReader> checkpoint;
        if (!o.resume_dir.empty()) checkpoint = armada::runtime::open_checkpoint(o.out_dir, scenario, driver_options);
        armada::io::ensure_directory(o.out_dir);  // before waiting for agents, not after
        return armada::runtime::run_plant(common, o, scenario, driver_options, std::move(checkpoint), shutdown);
      });
}
