// armada-agent's process for one arm: its DDS side (its own topics, a reader per neighbour its
// formation gives it, the status node), its start-up (the duplicate listen, the formation), the
// step on Cyclone's receive thread and its housekeeping loop. agent/main.cpp parses and calls
// it, once per arm of --id (runtime::run_each_agent).
//
// The step runs in the readers' listeners, as the samples arrive: no wake-up of a thread of
// this process per sample. The agent's own thread does the rest every 50 ms and, in real time,
// the timed parts (an emulated delay falling due, the end of --neighbour-wait). Samples are
// written after the agent's lock is released: a write may deliver, on the same thread, to
// another agent of this process, whose listener takes its lock.
#pragma once

#include "armada/core/system.hpp"
#include "armada/dds/dds.hpp"
#include "armada/runtime/agent/agent_node.hpp"
#include "armada/runtime/shared/process.hpp"

namespace armada::runtime {

// Runs the agent of `arm` until the run ends for it; returns its exit code.
int run_agent(const CommonOptions& common, const AgentOptions& options, const core::SystemSpec& spec,
              const core::ArmSpec& arm, dds::ShutdownSignal& shutdown);

}  // namespace armada::runtime
