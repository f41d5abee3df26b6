// Files a run reads and writes whole, and the output directory it writes them into: every
// failure is an exception naming the file (a ScenarioError, exit 2, where the caller's input is
// at fault: a directory that cannot be made or written, found before the run).
#pragma once

#include <optional>
#include <string>

namespace armada::io {

void write_text_file(const std::string& path, const std::string& text);
// Adds to the end (made if missing): a record kept line by line, each line one write.
void append_text_file(const std::string& path, const std::string& text);
// The whole file, or nothing when it cannot be opened: the caller says what a missing file means.
[[nodiscard]] std::optional<std::string> read_text_file(const std::string& path);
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

}  // namespace armada::io
