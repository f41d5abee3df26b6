// What the three ways of running a sweep share (tools/sweep.cpp: the local pool, one point,
// the collection; tools/sweep_cluster.cpp: Slurm and GNU parallel): the grid laid out, a run's
// directory made ready and its `armada sim` command, and the results written. Every way runs a
// point as the same `armada sim` on the same scenario text, so their rows are the same.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "armada/io/sweep_plan.hpp"
#include "tools/commands.hpp"

namespace armada::tools {

struct SweepSetup {
  io::SweepPlan plan;
  std::vector<io::SweepRun> runs;
  std::string out_dir;
  std::vector<bool> done;  // refused by the checks, or with a readable result already: not run
  std::size_t resumed = 0;
};
// Reads the sweep, lays out its grid in out_dir/runs and sees what is done (of `only` alone when
// given: a Slurm task reads its own point's summary, not the whole grid's). A grid whose every
// point is refused is the mistake, not each point (ScenarioError, exit 2).
[[nodiscard]] SweepSetup load_sweep(const std::string& sweep_path, const std::string& out_dir,
                                    std::optional<std::size_t> only = std::nullopt);

// The run's directory, without an old summary, with its scenario.txtpb.
void prepare_run_dir(const io::SweepRun& run);
// `armada sim` on a run's directory, as every way runs it: the arguments after the program (the
// directory as given: OUT/runs/0003 here, runs/0003 in a remote host's workdir).
// `explain` false: --no-explain (the sweep's --no-explain: no reruns to confirm a failed run's
// verdict, and its row says so).
[[nodiscard]] std::vector<std::string> sim_arguments(const std::string& run_dir, bool explain);

// results.csv, results.json and the figures; a failed row's error gets the engine's note for its
// point (Slurm's state and reason, GNU parallel's exit). Prints the closing line; returns
// kExitRuntime when a row failed, else kExitOk.
int write_sweep_results(const SweepSetup& setup, const std::map<std::uint32_t, std::string>& notes);

// armada's own path (what a task or a host runs).
[[nodiscard]] std::string armada_binary();

// --slurm and --hosts (tools/sweep_cluster.cpp).
int run_sweep_on_slurm(const SweepOptions& options);
int run_sweep_on_hosts(const SweepOptions& options);
// The notes of the engines that ran OUT's points before (OUT/slurm, OUT/hosts), for --collect.
[[nodiscard]] std::map<std::uint32_t, std::string> engine_notes(const SweepSetup& setup);

}  // namespace armada::tools
