// A run's summary.json (record.proto RunSummary, through protobuf's JSON printer): built from the
// run's statistics with its verdict, judged again once a distributed run's link records are in,
// read back, and told in a few lines for the terminal.
#pragma once

#include <optional>
#include <string>

#include "armada/core/monitor.hpp"
#include "armada/io/scenario.hpp"
#include "record.pb.h"

namespace armada::io {

// Whether a run's verdict is confirmed by rerunning it in-process (core/explain.hpp): when it
// did not converge (the default), for every run (--explain), or never (--no-explain, and real
// time, which a rerun does not reproduce).
enum class Explain { kOnFailure, kAlways, kOff };
[[nodiscard]] armada::record::RunSummary make_summary(const LoadedScenario& scenario,
                                                      const core::RunStats& stats,
                                                      const std::string& source,
                                                      Explain explain = Explain::kOnFailure);
// A lockstep run's verdict confirmed after the run, by `armada run` (not in the plant, whose DONE
// the other processes have acted on): `stats` are the run's own, which sim reproduces step for
// step; the verdict fields are judged again from them and rerun as sim's are on failure.
void confirm_verdict(armada::record::RunSummary& summary, const LoadedScenario& scenario, const core::RunStats& stats);
// A distributed run's summary once the agents' link records are merged in (the plant judged with
// its own links only): the no-data verdict and the silent-links warning from every link, as
// armada sim judges them.
void judge_links_again(armada::record::RunSummary& summary);
// Per-link records: counts, the delay distribution applied, the oldest data used.
[[nodiscard]] armada::record::LinkSummary summarize_link(const core::LinkStats& stats, double period_s);
// Pretty JSON with every field present, so scripts need not guess defaults (of any record.proto
// message: a summary, an analysis, a link's record).
[[nodiscard]] std::string to_json(const google::protobuf::Message& message);
// DIR/summary.json, or nothing when it is missing or not a run summary.
[[nodiscard]] std::optional<armada::record::RunSummary> read_summary(const std::string& run_dir);

// A short human summary of a run for the terminal.
[[nodiscard]] std::string describe(const armada::record::RunSummary& summary);

}  // namespace armada::io
