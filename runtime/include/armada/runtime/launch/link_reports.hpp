// The agents' link reports (OUT/links/agent-<id>.json, written by runtime::write_agent_stats)
// joined into the plant's summary after a run.
#pragma once

#include <string>

#include "armada/core/system.hpp"
#include "record.pb.h"

namespace armada::runtime {

// The summary lists every link as armada sim does: each agent's incoming links in arm order (from
// DIR/agent-<id>.json), then the plant's (agent → plant) ones; the agents' rejections and dropped
// edge terms join it too. A missing or unreadable report is a warning, not a failure.
void merge_link_reports(record::RunSummary& summary, const core::SystemSpec& spec, const std::string& dir);

}  // namespace armada::runtime
