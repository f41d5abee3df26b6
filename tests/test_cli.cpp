// The armada command as a user runs it: exit codes, files written, one-line errors.
#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include "record.pb.h"
#include "shell.hpp"
#include "sweep.pb.h"

namespace {

using Result = armada::test::ShellResult;
using armada::test::slurp;

Result run(const std::string& args) { return armada::test::shell(std::string(ARMADA_BINARY) + " " + args); }

std::string scenario(const std::string& name) {
  return std::string(ARMADA_SOURCE_DIR) + "/scenarios/" + name + ".txtpb";
}

std::string temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("armada-cli-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir.string();
}

TEST(Cli, SimWritesSummaryAndTrajectory) {
  const std::string out = temp_dir("sim");
  const Result r = run("sim " + scenario("paper-case1") + " --out " + out + " --csv-every 10");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("converged, settle time"), std::string::npos) << r.output;

  armada::record::RunSummary summary;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(out + "/summary.json"), &summary).ok());
  EXPECT_TRUE(summary.converged());
  EXPECT_EQ(summary.arms_size(), 4);
  EXPECT_EQ(summary.edges_size(), 5);
  EXPECT_TRUE(summary.arms(3).has_lemma_deviation_max_rad());
  EXPECT_LT(summary.max_distance_error_m(), summary.tolerance_m());
  EXPECT_EQ(summary.steps(), 20001u);

  std::ifstream csv(out + "/trajectory.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("t_s,revision,arm1_q1_rad", 0), 0u) << header;
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 2001);  // steps 0, 10, …, 20000
}

TEST(Cli, DurationOverrideAndNotConvergedExitCode) {
  const std::string out = temp_dir("short");
  const Result r = run("sim " + scenario("paper-case1") + " --duration 1 --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;  // 1 s is far too short to settle
  EXPECT_NE(r.output.find("NOT converged"), std::string::npos);
}

TEST(Cli, AnalyzeJsonReportsTheSingularPoints) {
  const Result r = run("analyze " + scenario("paper-case1") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  armada::record::Analysis analysis;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.output, &analysis).ok()) << r.output;
  EXPECT_TRUE(analysis.minimally_rigid());
  EXPECT_TRUE(analysis.reachable());
  EXPECT_EQ(analysis.arms(3).singular_points_q2_rad_size(), 3);
  EXPECT_EQ(analysis.arms(0).singular_points_q2_rad_size(), 0);
}

TEST(Cli, BadInputGivesOneLineErrorAndExitCode2) {
  const std::string bad = temp_dir("bad") + ".txtpb";
  std::ofstream(bad) << "arms { id: 1 actuation: FULLY_ACTUATED }\n";
  const Result r = run("sim " + bad);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.output.rfind("armada: error: " + bad + ": ", 0), 0u) << r.output;
  EXPECT_EQ(r.output.find('\n'), r.output.size() - 1) << r.output;

  EXPECT_EQ(run("sim /nonexistent.txtpb").exit_code, 2);
  // Command-line mistakes are one line too, named as the program's own errors.
  for (const std::string args : {"frobnicate", "sim", "scenario --arms 1e3", "sim x --csv-every 0"}) {
    const Result mistake = run(args);
    EXPECT_EQ(mistake.exit_code, 2) << args;
    EXPECT_EQ(mistake.output.rfind("armada: error: ", 0), 0u) << args << "\n" << mistake.output;
    EXPECT_EQ(mistake.output.find('\n'), mistake.output.size() - 1) << args << "\n" << mistake.output;
  }
}

// A basin study: the same random starts at every grid point, each run with its verdict, starts
// the scenario checks refuse counted apart, and the verdict figure drawn.
TEST(Cli, BasinSweepDrawsTheSameStartsAtEveryGridPoint) {
  const std::string dir = temp_dir("basin");
  std::filesystem::create_directories(dir);
  const std::string file = dir + "/basin.txtpb";
  std::ofstream(file) << "scenario: \"" << scenario("paper-case1") << "\"\n"
                      << "axes { parameter: \"control_period_s\" values: [0.001, 0.0005] }\n"
                      << "basin { draws: 6 seed: 3 }\nduration_s: 2\n";
  const Result r = run("sweep " + file + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  armada::sweep::SweepResults results;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(dir + "/out/results.json"), &results).ok());
  ASSERT_EQ(results.rows_size(), 12);
  int refused = 0;
  for (int i = 0; i < 12; ++i) {
    const auto& row = results.rows(i);
    EXPECT_EQ(row.draw(), static_cast<std::uint32_t>(i % 6 + 1)) << i;
    EXPECT_FALSE(row.verdict().empty()) << i;
    if (row.status() == "invalid") {
      ++refused;
      EXPECT_EQ(row.verdict(), "refused") << i;
      EXPECT_FALSE(row.error().empty()) << i;
    }
    // Draw d is the same start at both periods: the row 6 later has the same validity.
    if (i < 6) {
      EXPECT_EQ(row.status() == "invalid", results.rows(i + 6).status() == "invalid") << i;
    }
  }
  // The two grid points' scenarios differ only in the period (the starts are the draw's).
  const auto scenario_of = [&](int index) {
    char name[8];
    std::snprintf(name, sizeof name, "%04d", index);
    std::string text = slurp(dir + "/out/runs/" + name + "/scenario.txtpb");
    const auto at = text.find("control_period_s: ");
    if (at != std::string::npos) text.erase(at, text.find('\n', at) - at);
    return text;
  };
  for (int i = 0; i < 6; ++i) {
    if (results.rows(i).status() == "invalid") continue;  // refused: no run directory
    EXPECT_EQ(scenario_of(i), scenario_of(i + 6)) << "draw " << i + 1;
  }
  EXPECT_LT(refused, 12) << "every random start refused: nothing was studied";
  EXPECT_TRUE(std::filesystem::exists(dir + "/out/verdicts.png"));
  // A local basin: starts within ±0.01 rad of the paper's q(0) all admit the formation.
  std::ofstream(dir + "/local.txtpb") << "scenario: \"" << scenario("paper-case1") << "\"\n"
                                      << "axes { parameter: \"kp\" values: [800] }\n"
                                      << "basin { draws: 3 around_start_rad: 0.01 }\nduration_s: 1\n";
  ASSERT_EQ(run("sweep " + dir + "/local.txtpb --out " + dir + "/local --quiet").exit_code, 0);
  armada::sweep::SweepResults local;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(dir + "/local/results.json"), &local).ok());
  ASSERT_EQ(local.rows_size(), 3);
  for (const auto& row : local.rows()) EXPECT_NE(row.status(), "invalid") << row.error();
  // seeds and basin together, or no draws, are refused.
  std::ofstream(dir + "/both.txtpb") << "scenario: \"" << scenario("paper-case1") << "\"\n"
                                     << "axes { parameter: \"kp\" values: [800] }\nseeds: 2\nbasin { draws: 2 }\n";
  const Result both = run("sweep " + dir + "/both.txtpb --out " + dir + "/out2 --quiet");
  EXPECT_EQ(both.exit_code, 2) << both.output;
  EXPECT_NE(both.output.find("basin and seeds together"), std::string::npos) << both.output;
}

TEST(Cli, SweepRunsTheGridAndResumes) {
  const std::string dir = temp_dir("sweep");
  std::filesystem::create_directories(dir);
  const std::string file = dir + "/grid.txtpb";
  std::ofstream(file) << "scenario: \"" << scenario("paper-case1") << "\"\n"
                      << "axes { parameter: \"state_delay_s\" values: [0, 0.001] }\n"
                      << "seeds: 2\nduration_s: 3\n";
  const Result first = run("sweep " + file + " --out " + dir + "/out --quiet");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_NE(first.output.find("4 runs (0 resumed)"), std::string::npos) << first.output;
  armada::sweep::SweepResults results;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(dir + "/out/results.json"), &results).ok());
  ASSERT_EQ(results.rows_size(), 4);
  // 3 s is too short to settle without delay; one step of plant -> agent delay diverges (the
  // delay analysis predicts it, test_delay.cpp checks the boundary).
  EXPECT_EQ(results.rows(0).status(), "not-converged");
  EXPECT_EQ(results.rows(1).status(), "not-converged");
  EXPECT_EQ(results.rows(2).status(), "diverged");
  EXPECT_EQ(results.rows(3).seed(), 2u);
  EXPECT_NE(slurp(dir + "/out/heatmap.svg").find("<svg"), std::string::npos);
  const std::string csv = slurp(dir + "/out/results.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 5);  // a header and 4 rows

  std::filesystem::remove(dir + "/out/runs/0003/summary.json");  // as if interrupted in that run
  const Result again = run("sweep " + file + " --out " + dir + "/out --quiet");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("4 runs (3 resumed)"), std::string::npos) << again.output;

  std::ofstream(file) << "scenario: \"" << scenario("paper-case1") << "\"\naxes { parameter: \"warp\" values: [1] }\n";
  const Result bad = run("sweep " + file + " --out " + dir + "/bad");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("unknown parameter 'warp'"), std::string::npos) << bad.output;
}

// The fault-time axis: a fault at rest (t = 0) converges, one in motion (t = 1 s) does not.
TEST(Cli, SweepMovesTheActuatorFault) {
  const std::string dir = temp_dir("sweep-fault");
  std::filesystem::create_directories(dir);
  const std::string file = dir + "/grid.txtpb";
  std::ofstream(file) << "scenario: \"" << scenario("faults/case1-actuator-at-rest") << "\"\n"
                      << "axes { parameter: \"actuator_fault_t_s\" values: [0, 1] }\nduration_s: 25\n";
  const Result r = run("sweep " + file + " --out " + dir + "/out --quiet");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  armada::sweep::SweepResults results;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(dir + "/out/results.json"), &results).ok());
  ASSERT_EQ(results.rows_size(), 2);
  EXPECT_EQ(results.rows(0).status(), "converged");
  EXPECT_EQ(results.rows(1).status(), "not-converged");

  std::ofstream(file) << "scenario: \"" << scenario("paper-case1") << "\"\n"
                      << "axes { parameter: \"actuator_fault_t_s\" values: [1] }\n";
  const Result bad = run("sweep " + file + " --out " + dir + "/bad");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("needs a scenario with exactly one faults.actuators entry"), std::string::npos) << bad.output;
}

TEST(Cli, AnalyzeDelayReportsTheBoundaries) {
  const Result r = run("analyze " + scenario("paper-case1") + " --delay --json --max-neighbour-delay 20");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  armada::record::Analysis analysis;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.output, &analysis).ok()) << r.output;
  ASSERT_EQ(analysis.delay().rates_size(), 2);
  EXPECT_EQ(analysis.delay().rates(0).critical_own_delay_steps(), 1u);  // 1 kHz: one step is too much
  EXPECT_EQ(analysis.delay().rates(1).critical_own_delay_steps(), 2u);  // 2 kHz: two steps are
  EXPECT_FALSE(analysis.delay().rates(0).neighbour_boundary_found());
  EXPECT_GT(analysis.delay().critical_period_s(), 1e-3);
  // Where a run really goes: the fine run settles, stably at 1 ms (critical 1.18 ms there, as the
  // pumping verdict's advice for Case 1 at 1.2 ms says); along its way the frozen loop is stable
  // at 1 ms everywhere (critical periods above 1.1 ms), and the set around it is sampled.
  const auto& d = analysis.delay();
  EXPECT_TRUE(d.settled_run_converged());
  EXPECT_NEAR(d.settled_critical_period_s(), 1.177e-3, 0.005e-3);  // the search's 0.1 %, and then some
  ASSERT_GE(d.along_motion_size(), 10);
  for (const auto& p : d.along_motion()) EXPECT_GT(p.critical_period_s(), 1.1e-3) << "t = " << p.t_s();
  EXPECT_GT(d.equilibrium_set_size(), 0);
  for (const auto& p : d.equilibrium_set()) EXPECT_GT(p.critical_period_s(), 0.0);
}

// armada hosts --ssh-command: how armada reaches a host, for scripts (deploy/soak.sh signals
// remote processes so); the user's options first, batch mode, the destination last; an unknown
// host is named.
TEST(Cli, HostsSshCommandPrintsHowArmadaReachesTheHost) {
  const std::string dir = temp_dir("ssh-command");
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/lab.hosts") << R"(host { name: "lab1" ssh: "me@10.0.0.1" address: "10.0.0.1"
      ssh_option: ["-i", "/keys/my key"] plant: true coordinator: true agents: [1, 2, 3, 4] })";
  const Result r = run("hosts " + dir + "/lab.hosts " + scenario("paper-case1") + " --ssh-command lab1");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(" -i '/keys/my key' -o BatchMode=yes "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(" -T -- me@10.0.0.1\n"), std::string::npos) << r.output;
  const Result unknown = run("hosts " + dir + "/lab.hosts " + scenario("paper-case1") + " --ssh-command lab9");
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.output.find("no host 'lab9' (its hosts: lab1)"), std::string::npos) << unknown.output;
  std::filesystem::remove_all(dir);
}

TEST(Cli, HelpOnEveryCommand) {
  for (const char* args : {"--help", "sim --help", "analyze --help", "run --help", "sweep --help"}) {
    const Result r = run(args);
    EXPECT_EQ(r.exit_code, 0) << args;
    EXPECT_NE(r.output.find("Usage"), std::string::npos) << args << ": " << r.output;
  }
}

}  // namespace

namespace {

// The first line names the problem (CLI11 may add "Run with --help ..."), exit 2, nothing written.
void expect_refused(const std::string& args, const std::string& message, const std::string& out_dir = "") {
  const Result r = run(args);
  EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
  const std::string first_line = r.output.substr(0, r.output.find('\n'));
  EXPECT_NE(first_line.find(message), std::string::npos) << args << "\n" << r.output;
  if (!out_dir.empty()) {
    EXPECT_FALSE(std::filesystem::exists(out_dir)) << args;
  }
}

TEST(Cli, NonFiniteNumbersAreRefusedForEveryOption) {
  const std::string out = temp_dir("nonfinite");
  for (const char* value : {"nan", "inf", "-inf", "1e400"}) {
    // --duration is armada run's descriptor (runtime/shared/options.hpp): its own check says so.
    expect_refused("sim " + scenario("paper-case1") + " --out " + out + " --duration " + value,
                   "--duration: " + std::string(value) + " is not a finite number", out);
    expect_refused("sim " + scenario("paper-case1") + " --out " + out + " --neighbour-delay " + value,
                   std::string(value) + " is not a finite number", out);
    expect_refused("run " + scenario("paper-case1") + " --out " + out + " --command-deadline " + value,
                   std::string(value) + " is not a finite number", out);
  }
  // Bounds read as written, not as CLI11's 309-digit ranges.
  expect_refused("sim " + scenario("paper-case1") + " --out " + out + " --neighbour-delay -1", "-1 is not >= 0", out);
  expect_refused("run " + scenario("paper-case1") + " --out " + out + " --command-deadline 2", "2 is not in [0.05, 0.95]",
                 out);
}

TEST(Cli, RunawayRunsAndFilesAreRefused) {
  const std::string out = temp_dir("runaway");
  expect_refused("sim " + scenario("paper-case1") + " --out " + out + " --duration 1e12", "more than the limit of 1e+08",
                 out);
  expect_refused("run " + scenario("paper-case1") + " --out " + out + " --duration 1e12", "more than the limit of 1e+08",
                 out);
  expect_refused("sim " + scenario("paper-case1") + " --out " + out + " --duration 100000",
                 "write every Nth step with --csv-every N (N >= 20)", out);
  expect_refused("sim /dev/zero --out " + out, "/dev/zero: larger than 16 MiB, not a scenario file", out);
  expect_refused("sim " + std::string(ARMADA_SOURCE_DIR) + "/scenarios --out " + out, "is a directory, not a scenario file",
                 out);
  const std::string work = temp_dir("tiny-period");
  std::filesystem::create_directories(work);
  const std::string tiny = work + "/tiny.txtpb";
  std::string text = slurp(scenario("paper-case1"));
  text.replace(text.find("control_period_s: 0.001"), 23, "control_period_s: 1e-06");
  std::ofstream(tiny) << text;
  expect_refused("sim " + tiny + " --out " + out + " --duration 1000", "is 1e+09 steps, more than the limit", out);
  text = slurp(scenario("paper-case1"));
  text.replace(text.find("substeps: 4"), 11, "substeps: 4000000000");
  std::ofstream(tiny) << text;
  expect_refused("sim " + tiny + " --out " + out, "timing.substeps is 4000000000: must be in [1, 10000]", out);
}

TEST(Cli, NumbersThatWouldOverflowAreRefused) {
  const std::string out = temp_dir("overflow");
  expect_refused("sim " + scenario("paper-case1") + " --out " + out + " --neighbour-delay 1e16",
                 "delay_s must be in [0, 1e6] s", out);
  const std::string work = temp_dir("overflow-files");
  std::filesystem::create_directories(work);
  std::string text = slurp(scenario("paper-case1"));
  text.replace(text.find("kp: 800"), 7, "kp: 1e300");
  std::ofstream(work + "/kp.txtpb") << text;
  expect_refused("sim " + work + "/kp.txtpb --out " + out, "gain kp must be in (0, 1e9]", out);
}

// What the analysis finds degenerate or unstable is a problem (exit 1), said in words.
TEST(Cli, AnalysisCallsDegenerateAndUnstableScenariosProblems) {
  const std::string work = temp_dir("analysis");
  std::filesystem::create_directories(work);
  std::string text = slurp(scenario("triangle3"));
  text.replace(text.find("p { x: 0.5 y: 0.8660254037844386 }"), 34, "p { x: 0.5 y: 0 }");  // collinear
  std::ofstream(work + "/collinear.txtpb") << text;
  Result r = run("analyze " + work + "/collinear.txtpb");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("the formation is degenerate where it is reached"), std::string::npos) << r.output;
  expect_refused("sim " + work + "/collinear.txtpb --out " + work + "/out", "a degenerate shape, e.g. collinear points");

  text = slurp(scenario("paper-case1"));
  text.replace(text.find("control_period_s: 0.001"), 23, "control_period_s: 0.002");  // above the critical 1.2 ms
  std::ofstream(work + "/slow.txtpb") << text;
  r = run("analyze " + work + "/slow.txtpb --delay --max-neighbour-delay 4");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("unstable at the scenario's control period 2 ms"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("shorten the period below the critical 1.1"), std::string::npos) << r.output;
}

// Unstable where the search happened to land, stable where runs settle: a warning, not a
// problem (triangle3 converges in 3.9 s).
TEST(Cli, AnalysisWarnsButPassesWhereTheRunSettlesStably) {
  const Result r = run("analyze " + scenario("triangle3") + " --delay --max-neighbour-delay 4");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("warning: the sampled-data loop linearised"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("where a run from q(0) settles it is stable"), std::string::npos) << r.output;
}

TEST(Cli, ScenarioWritesAStripThatLoads) {
  const std::string out = temp_dir("strip");
  std::filesystem::create_directories(out);
  const Result r = run("scenario --arms 5 --pa 2 --out " + out + "/s.txtpb");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(run("analyze " + out + "/s.txtpb").exit_code, 0);
  expect_refused("scenario --arms 2", "--arms 2: must be in [3, 1000]");
}

}  // namespace

namespace {

TEST(Cli, AFailedWriteIsAnErrorNamingTheFileNeverWritten) {
  for (const char* command : {"sim", "run"}) {
    const std::string out = temp_dir(std::string("full-") + command);
    std::filesystem::create_directories(out);
    // The file the run writes (trajectory.csv.partial until it is complete) on a full disk.
    std::filesystem::create_symlink("/dev/full", out + "/trajectory.csv.partial");
    const Result r = run(std::string(command) + " " + scenario("paper-case1") + " --out " + out + " --duration 1");
    EXPECT_EQ(r.exit_code, 3) << command << "\n" << r.output;
    EXPECT_NE(r.output.find(out + "/trajectory.csv.partial: write failed: No space left on device"), std::string::npos)
        << command << "\n" << r.output;
    EXPECT_FALSE(std::filesystem::exists(out + "/trajectory.csv")) << command;  // never given the final name
    EXPECT_EQ(r.output.find("wrote"), std::string::npos) << command << "\n" << r.output;
    EXPECT_FALSE(std::filesystem::exists(out + "/summary.json")) << command;
  }
}

TEST(Cli, AnOutputDirectoryThatCannotBeMadeIsBadInput) {
  const std::string file = temp_dir("not-a-dir");
  std::ofstream(file) << "a file";
  for (const char* command : {"sim", "run"}) {
    expect_refused(std::string(command) + " " + scenario("paper-case1") + " --out " + file + "/out",
                   file + "/out: cannot create directory: Not a directory");
  }
  std::filesystem::remove(file);
}

// --out naming the scenario's own directory: the copy a run keeps there is the user's file, left
// as it is when the run changes nothing in it, and a run that would change it is refused before
// anything is written (it had been replaced by the normalised, overridden copy).
TEST(Cli, ARunNeverOverwritesTheScenarioItWasGiven) {
  const std::string dir = temp_dir("same-dir");
  std::filesystem::create_directories(dir);
  const std::string file = dir + "/scenario.txtpb";
  const std::string text = "# the user's comment\n" + slurp(scenario("paper-case1"));
  std::ofstream(file) << text;
  expect_refused("sim " + file + " --out " + dir + " --duration 0.5", "holds the scenario file itself");
  expect_refused("sim " + file + " --out " + dir + " --neighbour-delay 0.01", "holds the scenario file itself");
  expect_refused("run " + file + " --out " + dir + " --neighbour-delay 0.01", "holds the scenario file itself");
  EXPECT_EQ(slurp(file), text);
  EXPECT_FALSE(std::filesystem::exists(dir + "/trajectory.csv"));
  const Result same = run("sim " + file + " --out " + dir + " --duration 20 --quiet");  // its own duration: no change
  EXPECT_EQ(same.exit_code, 0) << same.output;
  EXPECT_EQ(slurp(file), text);
  EXPECT_TRUE(std::filesystem::exists(dir + "/summary.json"));
  // The recorder's --out: checked before it opens anything.
  std::ofstream(dir + "/notes.txt") << "precious";
  for (const auto& [out, message] : std::vector<std::pair<std::string, std::string>>{
           {file, "is the scenario file itself"},
           {dir + "/notes.txt", "exists and is not an MCAP record"},
           {dir, "is a directory"},
           {"''", "--out is empty"}}) {
    expect_refused("record " + file + " --domain 7 --start-timeout 1 --out " + out, message);
  }
  EXPECT_EQ(slurp(file), text);
  EXPECT_EQ(slurp(dir + "/notes.txt"), "precious");
  EXPECT_FALSE(std::filesystem::exists(file + ".partial"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/notes.txt.partial"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/scenario.txtpb.partial"));
  std::filesystem::remove_all(dir);
}

TEST(Cli, StaleOutputsOfAnEarlierRunAreNotLeftBesideNewOnes) {
  const std::string out = temp_dir("stale");
  std::filesystem::create_directories(out);
  std::ofstream(out + "/summary.json") << "{\"scenario\": \"an earlier run\"}";
  std::ofstream(out + "/trajectory.csv") << "t_s\n0.000000\n";
  std::filesystem::create_symlink("/dev/full", out + "/trajectory.csv.partial");
  EXPECT_EQ(run("sim " + scenario("paper-case1") + " --out " + out + " --duration 1").exit_code, 3);
  EXPECT_FALSE(std::filesystem::exists(out + "/summary.json"));  // the failed run leaves no summary at all
  EXPECT_FALSE(std::filesystem::exists(out + "/trajectory.csv"));  // nor the earlier run's trajectory
}

}  // namespace

namespace {

TEST(Cli, SweepsResumeWhatTheyCannotReadAndRefuseBadFiles) {
  const std::string work = temp_dir("sweep-resume");
  std::filesystem::create_directories(work);
  std::ofstream(work + "/s.txtpb") << "scenario: \"" << scenario("paper-case1")
                                   << "\"\naxes { parameter: \"neighbour_delay_s\" values: [0, 0.001] }\nduration_s: 1\n";
  ASSERT_EQ(run("sweep " + work + "/s.txtpb --out " + work + "/out --quiet").exit_code, 0);  // a sweep that ran
  std::ofstream(work + "/out/runs/0001/summary.json") << "{ torn";
  const Result again = run("sweep " + work + "/s.txtpb --out " + work + "/out --quiet");
  EXPECT_NE(again.output.find("2 runs (1 resumed)"), std::string::npos) << again.output;  // the torn one ran again
  const std::string csv = slurp(work + "/out/results.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 3) << csv;  // header and both rows
  // JSON that parses but that no run wrote is not a result either.
  for (const char* fake : {"{}", "{\"scenario\": \"x\", \"steps\": 5, \"verdict\": \"converged\", \"converged\": true, "
                           "\"max_distance_error_m\": \"NaN\"}"}) {
    std::ofstream(work + "/out/runs/0000/summary.json") << fake;
    const Result rerun = run("sweep " + work + "/s.txtpb --out " + work + "/out --quiet");
    EXPECT_NE(rerun.output.find("2 runs (1 resumed)"), std::string::npos) << fake << "\n" << rerun.output;
  }

  std::ofstream(work + "/dup.txtpb") << "scenario: \"x\"\naxes { parameter: \"kp\" values: [1] }\n"
                                        "axes { parameter: \"kp\" values: [2] }\n";
  expect_refused("sweep " + work + "/dup.txtpb", "axis kp appears twice");
  std::ofstream(work + "/twice.txtpb") << "scenario: \"x\"\naxes { parameter: \"kp\" values: [800, 900, 800] }\n";
  expect_refused("sweep " + work + "/twice.txtpb", "axis kp lists 800 twice (each value once)");
  std::ofstream(work + "/none.txtpb") << "axes { parameter: \"kp\" values: [1] }\n";
  expect_refused("sweep " + work + "/none.txtpb", "no scenario (scenario: \"FILE\"");
  std::ofstream(work + "/long.txtpb") << "scenario: \"" << scenario("paper-case1")
                                      << "\"\naxes { parameter: \"kp\" values: [800] }\nduration_s: -1\n";
  expect_refused("sweep " + work + "/long.txtpb", "duration_s: the duration -1 s is not a finite time > 0");
  // Every point refused: the grid is the mistake, exit 2, and nothing is written.
  std::ofstream(work + "/refused.txtpb") << "scenario: \"" << scenario("paper-case1")
                                         << "\"\naxes { parameter: \"neighbour_loss\" values: [1.5, -2] }\n";
  expect_refused("sweep " + work + "/refused.txtpb --out " + work + "/refused-out",
                 "every point of the grid is refused; the first: ", work + "/refused-out");
  std::ofstream(work + "/typo.txtpb") << "scenario: \"" << scenario("paper-case1")
                                      << "\"\naxes { parameter: \"kp\" valuez: [1] }\n";
  const Result typo = run("sweep " + work + "/typo.txtpb");
  EXPECT_EQ(typo.exit_code, 2);
  EXPECT_EQ(typo.output.find('\n'), typo.output.size() - 1) << typo.output;  // no protobuf log line before it
  EXPECT_NE(typo.output.find("no field named \"valuez\""), std::string::npos) << typo.output;
}

// What a Slurm task runs (--point) and what the dependent job runs (--collect), here without
// Slurm; and the engines' options refused where they mean nothing.
TEST(Cli, SweepRunsOnePointOrCollectsAndRefusesOptionsThatDoNotGoTogether) {
  const std::string work = temp_dir("sweep-point");
  std::filesystem::create_directories(work);
  const std::string file = work + "/s.txtpb";
  std::ofstream(file) << "scenario: \"" << scenario("paper-case1")
                      << "\"\naxes { parameter: \"neighbour_delay_s\" values: [0, 0.001] }\nseeds: 2\nduration_s: 1\n";
  const std::string out = work + "/out";
  const Result one = run("sweep " + file + " --out " + out + " --point 2");
  ASSERT_EQ(one.exit_code, 0) << one.output;
  EXPECT_NE(one.output.find("point 2 ran"), std::string::npos) << one.output;
  EXPECT_TRUE(std::filesystem::exists(out + "/runs/0002/summary.json"));
  EXPECT_FALSE(std::filesystem::exists(out + "/runs/0001/summary.json"));  // that point only
  EXPECT_FALSE(std::filesystem::exists(out + "/results.csv"));            // the rows are --collect's
  const Result twice = run("sweep " + file + " --out " + out + " --point 2");
  EXPECT_EQ(twice.exit_code, 0) << twice.output;  // a task run again (a requeue) does nothing
  EXPECT_NE(twice.output.find("point 2 has its result already"), std::string::npos) << twice.output;
  expect_refused("sweep " + file + " --out " + out + " --point 4", "--point 4 is not a point of the grid (0-3)");

  // The rows of what is there: three points never ran, so three failed rows and exit 3.
  const Result collected = run("sweep " + file + " --out " + out + " --collect");
  EXPECT_EQ(collected.exit_code, 3) << collected.output;
  EXPECT_NE(collected.output.find("4 runs (1 resumed)"), std::string::npos) << collected.output;
  armada::sweep::SweepResults results;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(out + "/results.json"), &results).ok());
  ASSERT_EQ(results.rows_size(), 4);
  EXPECT_EQ(results.rows(0).status(), "failed");
  EXPECT_NE(results.rows(2).status(), "failed");

  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--wait", "--wait requires --slurm"},
           {"--max-running 2", "--max-running requires --slurm"},
           {"--slurm --jobs 2", "excludes"},
           {"--slurm --hosts h.txtpb", "excludes"},
           {"--point 1 --slurm", "excludes"},
           {"--collect --hosts h.txtpb", "excludes"},
           {"--slurm --time-limit 1h", "'1h' is not a Slurm time"},
           {"--slurm --max-running 0", "--max-running"},
       }) {
    const Result r = run("sweep " + file + " --out " + work + "/refused " + args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
    EXPECT_NE(r.output.find(message), std::string::npos) << args << "\n" << r.output;
  }
  // Without Slurm's or parallel's commands: what to install, not a crash.
  const Result no_slurm = armada::test::shell("PATH=/nonexistent " + std::string(ARMADA_BINARY) + " sweep " + file +
                                              " --out " + work + "/no-slurm --slurm");
  EXPECT_EQ(no_slurm.exit_code, 2) << no_slurm.output;
  EXPECT_NE(no_slurm.output.find("is not on PATH (Debian: apt-get install slurm-client)"), std::string::npos) << no_slurm.output;
  std::ofstream(work + "/h.txtpb") << "host { name: \"w1\" ssh: \"w1\" address: \"10.0.0.2\" }\n";
  const Result no_parallel = armada::test::shell("PATH=/nonexistent " + std::string(ARMADA_BINARY) + " sweep " + file +
                                                 " --out " + work + "/no-parallel --hosts " + work + "/h.txtpb");
  EXPECT_EQ(no_parallel.exit_code, 2) << no_parallel.output;
  EXPECT_NE(no_parallel.output.find("parallel is not on PATH (Debian: apt-get install parallel)"), std::string::npos)
      << no_parallel.output;
}

TEST(Cli, MisleadingInputsGetMessagesThatSayWhatTheyAre) {
  const std::string work = temp_dir("messages");
  std::filesystem::create_directories(work);
  std::ofstream(work + "/empty.txtpb") << "";
  expect_refused("sim " + work + "/empty.txtpb", "defines no arms: not a scenario file (it is empty)");
  std::ofstream(work + "/bom.txtpb") << "\xEF\xBB\xBF" << slurp(scenario("paper-case1"));
  EXPECT_EQ(run("analyze " + work + "/bom.txtpb").exit_code, 0);  // a byte-order mark is not the text
  std::string text = slurp(scenario("paper-case1"));
  text.replace(text.find("name: \"paper-case1\""), 19, "name: \"paper\\000case1\"");
  std::ofstream(work + "/nul.txtpb") << text;
  expect_refused("sim " + work + "/nul.txtpb", "name contains a control character");
  text = slurp(scenario("paper-case1"));
  text.replace(text.find("name: \"paper-case1\""), 19, "name: \"paper\\377case1\"");  // a lone 0xFF byte
  std::ofstream(work + "/latin1.txtpb") << text;
  expect_refused("sim " + work + "/latin1.txtpb", "name is not valid UTF-8 text");
  text = slurp(scenario("paper-case1"));
  text.replace(text.find("name: \"paper-case1\""), 19, "name: \"Fall 1 \xC3\xA4 \xE2\x82\xAC\"");  // ä, €: fine
  std::ofstream(work + "/utf8.txtpb") << text;
  EXPECT_EQ(run("analyze " + work + "/utf8.txtpb").exit_code, 0);
}

// Options that would do nothing where they were given, or whose values mean nothing: refused
// before anything is written, not ignored.
TEST(Cli, OptionsThatWouldDoNothingOrOverflowAreRefused) {
  const std::string out = temp_dir("no-effect");
  const std::string case1 = scenario("paper-case1");
  expect_refused("run " + case1 + " --out " + out + " --command-deadline 0.5", "--command-deadline applies to --mode realtime only", out);
  expect_refused("run " + case1 + " --out " + out + " --late-policy hold", "--late-policy applies to --mode realtime only", out);
  expect_refused("run " + case1 + " --out " + out + " --neighbour-wait 0.0002", "--neighbour-wait applies to --mode realtime only", out);
  expect_refused("run " + case1 + " --out " + out + " --view-port 9000", "--view-port requires --view", out);
  // With a network option the processes' scenario goes to OUT, but only once every check passed.
  expect_refused("run " + case1 + " --out " + out + " --neighbour-delay 0.01 --late-policy hold",
                 "--late-policy applies to --mode realtime only", out);
  expect_refused("sweep " + std::string(ARMADA_SOURCE_DIR) + "/scenarios/sweeps/case1-neighbour-delay.txtpb --out ''",
                 "the output directory is empty");
  expect_refused("analyze " + case1 + " --motion-points 3", "--motion-points requires --delay");
  expect_refused("analyze " + case1 + " --max-neighbour-delay 3", "--max-neighbour-delay requires --delay");
  expect_refused("run " + case1 + " --out " + out + " --cpu-affinity abc", "--cpu-affinity", out);
  // 1e10 s is past what a clock's nanoseconds hold: the wait would end at once, not in 300 years.
  expect_refused("run " + case1 + " --out " + out + " --start-timeout 1e10", "1e10 is not in (0, 1e+06]", out);
  expect_refused("sim " + case1 + " --out " + out + " --network-seed -1", "-1 is not >= 0", out);
  expect_refused("scenario --arms 4 --seed -1", "-1 is not >= 0");
  // A seed past 2^64 - 1 had become 2^64 - 1, and hex had been read as a number.
  expect_refused("scenario --arms 4 --seed 99999999999999999999999", "is larger than 18446744073709551615");
  expect_refused("sim " + case1 + " --out " + out + " --network-seed 18446744073709551616", "is larger than", out);
  expect_refused("scenario --arms 4 --seed 0x10", "--seed: 0x10 is not a whole number");
  expect_refused("scenario --arms 4 --seed 010", "--seed: 010 has a leading zero");  // CLI11: octal 8
  expect_refused("scenario --arms 010", "--arms 010: has a leading zero (read as octal)");
  expect_refused("scenario --arms 0x10", "--arms 0x10: not a decimal number");
  expect_refused("bogus " + case1, "unknown command 'bogus': one of sim, analyze, scenario, run, sweep, view, record, report");
  expect_refused("report " + out + " --out ''", "the output directory is empty");
  // The view waits for no process and reads either mode: these two did nothing there.
  expect_refused("view " + case1 + " --mode realtime", "--mode: does nothing for armada view");
  expect_refused("view " + case1 + " --start-timeout 5", "--start-timeout: does nothing for armada view");
  // The plant started by hand refuses the other mode's options as armada run does, while parsing.
  const std::string plant = (std::filesystem::path(ARMADA_BINARY).parent_path() / "armada-plant").string();
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--mode lockstep --late-policy hold", "--late-policy: applies to --mode realtime only"},
           {"--command-deadline 0.5", "--command-deadline: applies to --mode realtime only"},
           {"--mode realtime --step-timeout 3", "--step-timeout: applies to --mode lockstep only"}}) {
    const Result r = armada::test::shell(plant + " " + case1 + " --domain 7 --out " + out + " " + args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
    EXPECT_EQ(r.output.rfind("armada-plant: error: " + message, 0), 0u) << r.output;  // the first and only line
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  }
  // --resume (issue 24): what cannot be resumed is named before the plant joins the domain.
  const std::string checkpoint_dir = out + "-checkpoint";  // not `out`: the checks below need it absent
  std::filesystem::create_directories(checkpoint_dir);
  std::ofstream(checkpoint_dir + "/plant.journal") << "t,q1\n";
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--resume " + checkpoint_dir + "/none", checkpoint_dir + "/none/plant.journal: no plant checkpoint to resume from"},
           {"--resume " + checkpoint_dir, checkpoint_dir + "/plant.journal: not a plant checkpoint"},
           {"--resume " + checkpoint_dir + " --out " + checkpoint_dir + "/other",
            "--resume " + checkpoint_dir + " writes into " + checkpoint_dir + ", not --out " + checkpoint_dir + "/other"},
           {"--resume " + checkpoint_dir + " --no-checkpoint", "--no-checkpoint excludes --resume"}}) {
    const Result r = armada::test::shell(plant + " " + case1 + " --domain 7 " + args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
    EXPECT_EQ(r.output.rfind("armada-plant: error: " + message, 0), 0u) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  }
  std::filesystem::remove_all(checkpoint_dir);
  expect_refused("scenario --arms 4 --out /nonexistent-dir/s.txtpb", "--out /nonexistent-dir/s.txtpb: directory /nonexistent-dir does not exist");
  expect_refused("sim " + case1 + " --out " + out + " --duration 0x1", "--duration: 0x1 is not a decimal number", out);
  expect_refused("sim " + case1 + " --out ''", "the output directory is empty");
  expect_refused("sim " + case1 + " --out " + out + " --duration 1e-9", "shorter than one control period", out);
  // --duration is checked as the scenario's own duration: a schedule change after the end is refused.
  expect_refused("sim " + scenario("paper-case1-resize") + " --out " + out + " --duration 1",
                 "paper-case1-resize.txtpb (with --duration 1): schedule[0] t_s = ", out);
  expect_refused("run " + scenario("paper-case1-resize") + " --out " + out + " --duration 1", "is not inside the run", out);
}

// The delay analysis solves dense eigenproblems of 4N + 2N·delay dimensions: beyond 416 arms
// (4N + 2N > 2500) it refuses at once, before the reachability search.
TEST(Cli, AnalyzeDelayRefusesMoreArmsThanItsEigenproblemsHold) {
  const std::string work = temp_dir("delay-size");
  std::filesystem::create_directories(work);
  ASSERT_EQ(run("scenario --arms 417 --out " + work + "/strip417.txtpb").exit_code, 0);
  expect_refused("analyze " + work + "/strip417.txtpb --delay", "--delay handles up to 416 arms");
  EXPECT_EQ(run("analyze " + work + "/strip417.txtpb").exit_code, 0);  // without --delay it analyses
}

}  // namespace

namespace {

// Round two of the hostile user (issue 28): outputs that claimed more than they held.
TEST(Cli, AFullStandardOutputIsAFailureNotASilentExit0) {
  // /dev/full takes nothing: the scenario text and the analysis could not be written.
  // In a group, so that its stderr is the pipe read here while stdout goes to /dev/full.
  const auto to_full = [](const std::string& args) {
    return armada::test::shell("{ " + std::string(ARMADA_BINARY) + " " + args + " > /dev/full; }");
  };
  const Result scenario_out = to_full("scenario --arms 1000");
  EXPECT_EQ(scenario_out.exit_code, 3) << scenario_out.output;
  EXPECT_NE(scenario_out.output.find("cannot write to standard output"), std::string::npos) << scenario_out.output;
  const Result analysis = to_full("analyze " + scenario("paper-case1") + " --json");
  EXPECT_EQ(analysis.exit_code, 3) << analysis.output;
}

TEST(Cli, TheTrajectoryAlwaysEndsAtTheRunsEnd) {
  const std::string out = temp_dir("csv-every-end");
  // 2001 steps, every 300th: rows 0 … 1800, and the last, 2000 (t = 2 s), whatever N is.
  ASSERT_EQ(run("sim " + scenario("paper-case1") + " --duration 2 --csv-every 300 --quiet --out " + out).exit_code, 1);
  std::stringstream rows(slurp(out + "/trajectory.csv"));
  std::string line, last;
  int count = 0;
  std::getline(rows, line);  // header
  while (std::getline(rows, line)) {
    last = line;
    ++count;
  }
  EXPECT_EQ(count, 8);  // 0, 300, …, 1800 and 2000
  EXPECT_EQ(last.substr(0, last.find(',')), "2.000000");
}

TEST(Cli, RunReadsAScenarioThatIsNotAFileOnce) {
  // A pipe can be read once: the processes read the copy armada run kept in --out.
  const std::string out = temp_dir("run-stdin");
  const Result r = armada::test::shell(std::string(ARMADA_BINARY) + " scenario --arms 4 --pa 1 | " +
                                       std::string(ARMADA_BINARY) + " run /dev/stdin --duration 0.2 --quiet --out " + out);
  EXPECT_EQ(r.exit_code, 1) << r.output;  // 0.2 s: a result, not converged
  EXPECT_TRUE(std::filesystem::exists(out + "/summary.json")) << r.output;
}

}  // namespace
