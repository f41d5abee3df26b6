// armada-plant's process: its DDS side (a topic pair per arm, the status node, the formation
// reader), its start-up (no other plant on the domain, every peer ready, the same scenario
// everywhere) and its run, which is runtime::PlantDriver's. plant/main.cpp parses and calls it.
#pragma once

#include <memory>
#include <string>

#include "armada/dds/dds.hpp"
#include "armada/io/plant_journal.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/plant/plant_driver.hpp"
#include "armada/runtime/shared/process.hpp"

namespace armada::runtime {

// The plant's own options; the ones it shares with armada run are in CommonOptions::shared.
struct PlantOptions {
  std::string out_dir = "out";
  bool wait_for_recorder = false;           // start only once a recorder hears every writer
  bool no_checkpoint = false;
  std::string resume_dir;                   // --resume DIR: go on from DIR/plant.journal
};

// Runs the plant until its run ends; `checkpoint`: the one to resume from, or none. Returns the
// exit code (0 converged, 1 not); throws on a failure, which it has announced (FAILED) first.
int run_plant(const CommonOptions& common, const PlantOptions& options, const io::LoadedScenario& scenario,
              const PlantDriverOptions& driver_options, std::unique_ptr<io::JournalReader> checkpoint,
              dds::ShutdownSignal& shutdown);

}  // namespace armada::runtime
