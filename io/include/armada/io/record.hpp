// What runs write: summary.json (record.proto RunSummary through protobuf's JSON printer) and
// trajectory.csv; and the analysis report of `armada analyze`.
#pragma once

#include <cstdio>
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
// Pretty JSON with every field present, so scripts need not guess defaults.
[[nodiscard]] std::string to_json(const google::protobuf::Message& message);
void write_text_file(const std::string& path, const std::string& text);
// Adds to the end (made if missing): a record kept line by line, each line one write.
void append_text_file(const std::string& path, const std::string& text);
// The whole file, or nothing when it cannot be opened: the caller says what a missing file means.
[[nodiscard]] std::optional<std::string> read_text_file(const std::string& path);
// DIR/summary.json, or nothing when it is missing or not a run summary.
[[nodiscard]] std::optional<armada::record::RunSummary> read_summary(const std::string& run_dir);
// Creates DIR (and parents) if needed.
void ensure_directory(const std::string& dir);
// Refuses (ScenarioError naming `option`) a file to be written later that cannot be: a directory,
// or one whose directory does not exist or is not writable. Found before a run, not at its end.
void check_output_file(const std::string& path, const std::string& option);
// Writes OUT/scenario.txtpb, the scenario a run ran (`text`), unless that file is the scenario
// the run was given (`scenario_path`): then it is left as it is when the run changes nothing in
// it (`changed` false), and refused (ScenarioError, before anything is written) when the run
// would replace the user's file by another scenario (--duration, network options).
void keep_scenario_copy(const std::string& out_dir, const std::string& scenario_path, const std::string& text,
                        bool changed);
// Removes what an earlier run left in `out_dir` that would not describe this one: summary.json,
// record.mcap (and its .partial), and the figures armada report drew of it (report/, when it
// holds a report.html). trajectory.csv goes when the new one is opened; links/ is the launcher's.
void clear_earlier_outputs(const std::string& out_dir);

// trajectory.csv: t; per arm q1, q2, q̇1, q̇2, τ1, τ2, x, y; per edge the distance error.
// Rows are buffered and written whole (64 kB at a time), so a run that ends early — a killed
// plant — leaves no torn row; until finish() the file is PATH.partial, so such a run's output
// says it is incomplete, and an earlier run's PATH is removed at the start. Every write is
// checked: a failed one (a full disk, /dev/full) throws std::runtime_error naming the file,
// and so does finish().
class TrajectoryWriter {
 public:
  TrajectoryWriter(const std::string& path, const core::SystemSpec& spec, int every_n_steps);
  ~TrajectoryWriter();  // closes without checking: call finish() for a checked end
  TrajectoryWriter(const TrajectoryWriter&) = delete;
  TrajectoryWriter& operator=(const TrajectoryWriter&) = delete;

  void write(std::int64_t step, double t_s, std::span<const core::ArmState> states,
             std::span<const core::Vec2> tau_applied, const Eigen::VectorXd& p_world_ee,
             const core::FormationRevision& formation);
  // Writes what is buffered, closes the file and gives it its final name; throws if anything
  // failed.
  void finish();
  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  void flush_rows();

  std::string path_;     // the final name
  std::string partial_;  // the name while the run goes on
  int fd_ = -1;
  std::string rows_;  // whole rows not yet written
  int every_n_steps_;
  std::int64_t last_step_ = 0;  // written whatever --csv-every says
  int arm_count_;
  std::size_t max_edges_ = 0;
};

// The largest eigenproblem `analyze --delay` solves: 2,500 dimensions (50 MB, tens of seconds);
// the paper's cases searched to 300 steps of neighbour delay are 2,416.
inline constexpr int kMaxDelayDimension = 2500;

struct DelayOptions {
  bool enabled = false;
  int max_own_delay_steps = 10;
  int max_neighbour_delay_steps = 200;
  int motion_points = 10;  // configurations along the fine run where the loop is linearised
  int set_points = 6;      // other points of the equilibrium set near where it settles
};

// How far the delay searches go for `arm_count` arms: as asked, but never to an eigenproblem over
// kMaxDelayDimension (own delay d: 4N(d + 1) dimensions; neighbour delay d: 4N + 2N·d).
struct DelaySearchLimits {
  int own_steps;
  int neighbour_steps;
};
[[nodiscard]] DelaySearchLimits delay_search_limits(int arm_count, const DelayOptions& delay);

[[nodiscard]] armada::record::Analysis analyze(const LoadedScenario& scenario, const DelayOptions& delay = {});

// A short human summary of a run for the terminal.
[[nodiscard]] std::string describe(const armada::record::RunSummary& summary);
[[nodiscard]] std::string describe(const armada::record::Analysis& analysis);

}  // namespace armada::io
