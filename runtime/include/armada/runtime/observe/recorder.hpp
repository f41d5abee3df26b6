// armada-recorder's process: it subscribes like any other participant (every arm's joint
// states, commands and positions; the watch samples, formation and status through a
// runtime::Watcher on its runtime::Node) and writes record.mcap (io::TelemetryRecord). It
// publishes only its own status: READY once it hears every writer, which the plant waits for.
// recorder/main.cpp parses and calls it.
#pragma once

#include <string>

#include "armada/dds/dds.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/shared/process.hpp"

namespace armada::runtime {

// Records until the plant is done (a short drain after its DONE or FAILED) or a signal; `out`
// the record's path, `continue_record`: go on with OUT.partial. Returns the exit code.
int run_recorder(const CommonOptions& common, const io::LoadedScenario& scenario, const std::string& out,
                 bool continue_record, dds::ShutdownSignal& shutdown);

}  // namespace armada::runtime
