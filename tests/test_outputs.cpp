// What runs leave for people and other tools: record.mcap read back by an independent reader
// (@mcap/core and protobufjs, tests/js/check_mcap.mjs), `armada report`'s figures and the data
// they are drawn from, and the live view in a real browser (headless Chromium driven by
// playwright-core, tests/js/view_check.mjs). The JS tools come from tests/js/package-lock.json
// (deploy/setup.sh runs npm ci there).
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include "armada/runtime/shared/realtime.hpp"
#include "process_helpers.hpp"

namespace {

using armada::test::binary;
using armada::test::fresh_dir;
using armada::test::read_summary;
using armada::test::scenario_file;
using armada::test::slurp;

using armada::test::shell;
using Result = armada::test::ShellResult;

Result armada(const std::string& args) { return shell(binary("armada") + " " + args); }

std::string js(const std::string& script) { return std::string(ARMADA_SOURCE_DIR) + "/tests/js/" + script; }

// The independent tools must be there: a missing one is a failure, not a skip (CI installs them).
void require_js_tools() {
  ASSERT_TRUE(std::filesystem::exists(js("node_modules/@mcap/core")) &&
              std::filesystem::exists(js("node_modules/playwright-core")))
      << "tests/js/node_modules is missing: run deploy/setup.sh (npm ci in tests/js)";
}

void write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// The expectation check_mcap.mjs compares with: every channel a record of this 4-arm scenario
// has, with its schema and message count (per-arm channels carry one message per step).
std::string case1_expectation(long steps, const std::string& status, const std::string& events) {
  std::string channels;
  for (int arm = 1; arm <= 4; ++arm) {
    const std::string p = "/arm" + std::to_string(arm);
    channels += "\"" + p + "/joint_state\": {\"schema\": \"armada.telemetry.JointState\", \"messages\": " +
                std::to_string(steps) + "},";
    channels += "\"" + p + "/command\": {\"schema\": \"armada.telemetry.TorqueCommand\", \"messages\": " +
                std::to_string(steps) + "},";
    channels += "\"" + p + "/ee_position\": {\"schema\": \"armada.telemetry.EePosition\", \"messages\": " +
                std::to_string(steps) + "},";
  }
  channels += "\"/formation\": {\"schema\": \"armada.telemetry.Formation\", \"messages\": 1},";
  channels += "\"/status\": {\"schema\": \"armada.telemetry.Status\", " + status + "},";
  channels += "\"/events\": {\"schema\": \"armada.telemetry.Event\", " + events + "}";
  return "{\"channels\": {" + channels + "}, \"exact\": true}";
}

TEST(Record, SimRecordReadsBackInAnIndependentReader) {
  require_js_tools();
  const std::string dir = fresh_dir("record-sim");
  const Result sim = armada("sim " + scenario_file("paper-case1") + " --duration 2 --record --quiet --out " + dir);
  ASSERT_EQ(sim.exit_code, 1) << sim.output;  // 2 s is too short to converge: exit 1, files written
  write(dir + "/expect.json", case1_expectation(2001, "\"messages\": 2", "\"messages\": 0"));
  const Result check = shell("node " + js("check_mcap.mjs") + " " + dir + "/record.mcap --expect " + dir + "/expect.json");
  EXPECT_EQ(check.exit_code, 0) << check.output;

  // The check can fail: one message fewer than written is caught.
  write(dir + "/wrong.json", case1_expectation(2000, "\"messages\": 2", "\"messages\": 0"));
  const Result wrong = shell("node " + js("check_mcap.mjs") + " " + dir + "/record.mcap --expect " + dir + "/wrong.json");
  EXPECT_EQ(wrong.exit_code, 1) << wrong.output;
  EXPECT_NE(wrong.output.find("2001 messages, expected 2000"), std::string::npos) << wrong.output;
}

TEST(Record, EventsAndRevisionsAreRecorded) {
  require_js_tools();
  const std::string dir = fresh_dir("record-events");
  // Revision 2 takes effect at t = 20 s: its event is on /events, both revisions on /formation.
  ASSERT_NE(armada("sim " + scenario_file("paper-case1-resize") + " --duration 21 --record --quiet --csv-every 100 --out " + dir)
                .exit_code,
            2);
  write(dir + "/expect.json",
        R"({"channels": {"/formation": {"messages": 2}, "/events": {"messages": 1}, "/arm1/joint_state": {"messages": 21001}}})");
  const Result check = shell("node " + js("check_mcap.mjs") + " " + dir + "/record.mcap --expect " + dir + "/expect.json");
  EXPECT_EQ(check.exit_code, 0) << check.output;
  // An actuator fault at t = 0 is an event of the record.
  const std::string fault = fresh_dir("record-fault");
  ASSERT_NE(armada("sim " + scenario_file("faults/case1-actuator-at-rest") + " --duration 0.5 --record --quiet --out " + fault)
                .exit_code,
            2);
  write(fault + "/expect.json", R"({"channels": {"/events": {"messages": 1}}})");
  const Result faulted = shell("node " + js("check_mcap.mjs") + " " + fault + "/record.mcap --expect " + fault + "/expect.json");
  EXPECT_EQ(faulted.exit_code, 0) << faulted.output;
  // Delayed, lossy neighbour links: agents start with no neighbour data (lost), then get it
  // 4 steps old (late): link events. (The ideal run above has none.)
  const std::string impaired = fresh_dir("record-links");
  ASSERT_NE(armada("sim " + scenario_file("paper-case1") +
                   " --duration 1 --record --quiet --neighbour-delay 0.004 --neighbour-loss 0.3 --out " + impaired)
                .exit_code,
            2);
  write(impaired + "/expect.json", R"({"channels": {"/events": {"min_messages": 10}}})");
  const Result links = shell("node " + js("check_mcap.mjs") + " " + impaired + "/record.mcap --expect " + impaired + "/expect.json");
  EXPECT_EQ(links.exit_code, 0) << links.output;
}

// The distributed run's recorder hears every step of every arm over DDS, and in lockstep what
// it heard is exactly what the simulator computed (the same channels, the same numbers).
void expect_lockstep_record_equals_sim(const std::string& name, const std::string& run_options,
                                       std::string* run_dir = nullptr) {
  require_js_tools();
  const std::string sim = fresh_dir(name + "-sim");
  const std::string run = fresh_dir(name + "-run");
  if (run_dir != nullptr) *run_dir = run;
  ASSERT_EQ(armada("sim " + scenario_file("paper-case1") + " --duration 2 --record --quiet --out " + sim).exit_code, 1);
  const Result r =
      armada("run " + scenario_file("paper-case1") + " --duration 2 --record --quiet --out " + run + run_options);
  ASSERT_EQ(r.exit_code, 1) << r.output << slurp(run + "/logs/recorder.log");
  // Status and events count what the processes said (start-up, running, done): at least one
  // change each of the six processes and the recorder.
  write(run + "/expect.json", case1_expectation(2001, "\"min_messages\": 7", "\"min_messages\": 7"));
  const Result check = shell("node " + js("check_mcap.mjs") + " " + run + "/record.mcap --expect " + run +
                             "/expect.json --same-as " + sim + "/record.mcap");
  EXPECT_EQ(check.exit_code, 0) << check.output;
  EXPECT_NE(check.output.find("\"same_as\""), std::string::npos) << check.output;
}

TEST(Record, LockstepRunRecordEqualsSimRecord) { expect_lockstep_record_equals_sim("record-lockstep", ""); }

// At SCHED_FIFO the loop runs faster than a recorder below it could follow (it lost three
// quarters of the samples), so in lockstep the recorder takes the loop's priority: the record
// is still complete and equal to sim's.
TEST(Record, LockstepRunAtRealTimePriorityIsRecordedInFull) {
  if (const auto refusal = armada::runtime::realtime_refusal(40)) GTEST_SKIP() << *refusal;
  std::string run;
  expect_lockstep_record_equals_sim("record-lockstep-fifo", " --rt-priority 40", &run);
  const std::string log = slurp(run + "/logs/recorder.log");
  EXPECT_NE(log.find("SCHED_FIFO"), std::string::npos) << log;
}

// Reads series.csv (t, V, U, kinetic, f(q2) per PA arm) into columns.
std::vector<std::vector<double>> read_series(const std::string& path, std::string* header) {
  std::ifstream in(path);
  std::getline(in, *header);
  std::vector<std::vector<double>> rows;
  for (std::string line; std::getline(in, line);) {
    std::vector<double> row;
    std::stringstream fields(line);
    for (std::string f; std::getline(fields, f, ',');) row.push_back(f.empty() ? std::nan("") : std::stod(f));
    rows.push_back(row);
  }
  return rows;
}

TEST(Report, DrawsEveryFigureOfCase1FromItsRun) {
  const std::string dir = fresh_dir("report-case1");
  ASSERT_EQ(armada("sim " + scenario_file("paper-case1") + " --quiet --out " + dir).exit_code, 0);
  const Result r = armada("report " + dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* figure : {"trajectories", "distance_errors", "joints", "lemma", "energy"}) {
    for (const char* ext : {".png", ".svg"}) {
      const std::string path = dir + "/report/" + figure + ext;
      ASSERT_TRUE(std::filesystem::exists(path)) << path;
      EXPECT_GT(std::filesystem::file_size(path), 10000u) << path << " is too small to hold a figure";
    }
    EXPECT_EQ(slurp(dir + "/report/" + figure + ".png").substr(1, 3), "PNG") << figure;
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/report/links.png")) << "ideal links have nothing to draw";
  // One self-contained page: the figures inside it, nothing fetched from elsewhere.
  const std::string html = slurp(dir + "/report/report.html");
  EXPECT_NE(html.find("paper-case1"), std::string::npos);
  EXPECT_NE(html.find("data:image/png;base64,"), std::string::npos);
  EXPECT_EQ(html.find("src=\"http"), std::string::npos);
  EXPECT_EQ(html.find("href=\"http"), std::string::npos);

  // The energies drawn are the run's: V at the first and last rows is the summary's (to the
  // 9 significant digits trajectory.csv keeps of q), U decreases overall.
  const armada::record::RunSummary summary = read_summary(dir);
  std::string header;
  const auto rows = read_series(dir + "/report/series.csv", &header);
  ASSERT_EQ(header, "t_s,potential_V,lyapunov_U,kinetic_J,arm4_f_q2_rad");
  ASSERT_EQ(rows.size(), 20001u);
  EXPECT_NEAR(rows.front()[1], summary.potential_initial(), 1e-6 * summary.potential_initial());
  EXPECT_NEAR(rows.back()[1], summary.potential_final(), 1e-3 * summary.potential_final());
  EXPECT_LT(rows.back()[2], 1e-3 * rows.front()[2]);
  // The PA arm stays on its lemma curve: q1 = f(q2) to the CSV's resolution (9 digits of ~1.6 rad).
  std::ifstream trajectory(dir + "/trajectory.csv");
  std::string line;
  std::getline(trajectory, line);
  std::size_t q1_column = 0;
  {
    std::stringstream names(line);
    std::string name;
    for (std::size_t i = 0; std::getline(names, name, ','); ++i) {
      if (name == "arm4_q1_rad") q1_column = i;
    }
  }
  ASSERT_GT(q1_column, 0u);
  for (std::size_t row = 0; std::getline(trajectory, line) && row < rows.size(); row += 1) {
    std::stringstream fields(line);
    std::string f;
    for (std::size_t i = 0; i <= q1_column; ++i) std::getline(fields, f, ',');
    ASSERT_NEAR(std::stod(f), rows[row][4], 1e-8) << "row " << row;
  }
}

// A run that diverged (triangle3 held 50 ms a step pumps energy in) ends in NaN rows: its report
// is still drawn, the desired shape placed where the arms last were.
TEST(Report, DrawsARunThatDiverged) {
  const std::string dir = fresh_dir("report-diverged");
  std::string text = slurp(scenario_file("triangle3"));
  const std::size_t at = text.find("control_period_s: ");
  ASSERT_NE(at, std::string::npos);
  text.replace(at, text.find(' ', at + 18) - at, "control_period_s: 0.05");
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/slow.txtpb") << text;
  ASSERT_EQ(armada("sim " + dir + "/slow.txtpb --quiet --duration 60 --out " + dir + "/run").exit_code, 1);
  ASSERT_NE(slurp(dir + "/run/trajectory.csv").find("nan"), std::string::npos) << "the run did not diverge";
  const Result r = armada("report " + dir + "/run");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(std::filesystem::exists(dir + "/run/report/trajectories.png"));
  // The page says what happened, not only "converged: no".
  EXPECT_NE(slurp(dir + "/run/report/report.html").find("diverged: diverged at t = "), std::string::npos);
  // A later run into the same directory takes the old figures with the old summary (they would
  // describe a run that is no longer there).
  ASSERT_EQ(armada("sim " + scenario_file("triangle3") + " --quiet --duration 1 --out " + dir + "/run").exit_code, 1);
  EXPECT_FALSE(std::filesystem::exists(dir + "/run/report"));
}

// A run directory whose files are of different runs is refused, naming what does not match,
// instead of being drawn (a 3-arm scenario beside a 4-arm trajectory had been drawn as if one).
TEST(Report, RefusesFilesOfDifferentRuns) {
  const std::string dir = fresh_dir("report-mixed");
  ASSERT_EQ(armada("sim " + scenario_file("paper-case1") + " --quiet --duration 0.2 --out " + dir).exit_code, 1);
  const std::string case1 = slurp(dir + "/scenario.txtpb");
  const std::string trajectory = slurp(dir + "/trajectory.csv");
  const auto refused = [&](const std::string& message) {
    const Result r = armada("report " + dir);
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find(message), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  };
  std::string triangle = slurp(scenario_file("triangle3"));
  std::ofstream(dir + "/scenario.txtpb") << triangle;
  refused("summary.json is of scenario paper-case1, " + dir + "/scenario.txtpb is triangle3: files of different runs");
  const std::string name = "name: \"triangle3\"";
  triangle.replace(triangle.find(name), name.size(), "name: \"paper-case1\"");
  std::ofstream(dir + "/scenario.txtpb") << triangle;
  refused("trajectory.csv: has the columns of 4 arms, the scenario 3");
  std::ofstream(dir + "/scenario.txtpb") << case1;
  // Two rows swapped: time goes back.
  std::vector<std::string> lines;
  std::stringstream in(trajectory);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  std::swap(lines[5], lines[6]);
  std::ofstream out(dir + "/trajectory.csv");
  for (const std::string& line : lines) out << line << "\n";
  out.close();
  refused("trajectory.csv: line 7's time 0.004000 is before the line above it");
  std::ofstream(dir + "/trajectory.csv") << trajectory;
  EXPECT_EQ(armada("report " + dir).exit_code, 0);  // the files of one run again
}

TEST(Report, RefusesADirectoryThatHoldsNoRun) {
  const std::string dir = fresh_dir("report-empty");
  const Result r = armada("report " + dir);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("neither a run's summary.json nor a sweep's results.json"), std::string::npos) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  // A sweep interrupted before it wrote results.json: named as such, with what to do.
  std::filesystem::create_directories(dir + "/runs/0000");
  const Result interrupted = armada("report " + dir);
  EXPECT_EQ(interrupted.exit_code, 2) << interrupted.output;
  EXPECT_NE(interrupted.output.find("a sweep without results.json (interrupted?)"), std::string::npos)
      << interrupted.output;
  const Result missing = armada("report " + dir + "/nothing-here");
  EXPECT_EQ(missing.exit_code, 2) << missing.output;
  EXPECT_NE(missing.output.find("not a directory"), std::string::npos) << missing.output;
}

// A TCP port on 127.0.0.1 that nothing listens on now (the kernel's choice).
int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof address;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) != 0) {
    ::close(fd);
    return -1;
  }
  ::close(fd);
  return ntohs(address.sin_port);
}

// The page in a real browser while a real-time run goes on: it shows the four arms, keeps
// updating, and what it drew is what the agents published (the run's own trajectory).
TEST(View, BrowserFollowsARealTimeRun) {
  require_js_tools();
  const int port = free_port();
  ASSERT_GT(port, 0);
  const std::string dir = fresh_dir("view");
  const armada::test::Process run = armada::test::spawn(
      binary("armada"),
      {"run", scenario_file("paper-case1"), "--mode", "realtime", "--duration", "12", "--view", "--view-port",
       std::to_string(port), "--quiet", "--out", dir},
      dir + "/run.log");
  std::this_thread::sleep_for(std::chrono::seconds(3));  // processes start, discover, begin ticking
  const std::string screenshot = dir + "/view.png";
  const Result page = shell("node " + js("view_check.mjs") + " --url http://127.0.0.1:" + std::to_string(port) +
                            "/ --arms 4 --seconds 3 --samples " + dir + "/samples.json --screenshot " + screenshot);
  const int status = armada::test::wait_for(run, std::chrono::seconds(60));
  ASSERT_EQ(page.exit_code, 0) << page.output << slurp(dir + "/logs/view.log");
  EXPECT_TRUE(std::filesystem::exists(screenshot));
  ASSERT_EQ(armada::test::exit_code(status), 1) << slurp(dir + "/run.log");  // 12 s: not yet settled
  const Result compare = shell("node " + js("view_check.mjs") + " --compare " + dir + "/samples.json --trajectory " +
                               dir + "/trajectory.csv --period 0.001");
  EXPECT_EQ(compare.exit_code, 0) << compare.output;
}


// A disk that fills while the figures are drawn: exit 3 (not bad input), the file named, and no
// torn or empty file under a real name (figures.json had been left at 0 bytes).
TEST(Report, AFullDiskIsAFailureNamingTheFileAndLeavesNoEmptyFiles) {
  const std::string dir = fresh_dir("report-full");
  ASSERT_EQ(armada("sim " + scenario_file("paper-case1") + " --quiet --duration 2 --out " + dir + "/run").exit_code, 1);
  const std::string full = dir + "/full";
  std::filesystem::create_directories(full);
  if (shell("mount -t tmpfs -o size=256k tmpfs " + full).exit_code != 0) GTEST_SKIP() << "cannot mount a small tmpfs here";
  const Result r = armada("report " + dir + "/run --out " + full + "/report");
  const std::vector<std::string> left = [&] {
    std::vector<std::string> files;
    for (const auto& e : std::filesystem::recursive_directory_iterator(full)) {
      if (e.is_regular_file() && e.file_size() == 0) files.push_back(e.path().string());
    }
    return files;
  }();
  const bool figures_json = std::filesystem::exists(full + "/report/figures.json");
  (void)shell("umount " + full);
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_NE(r.output.find(full + "/report/"), std::string::npos) << r.output;  // the file, not only the directory
  EXPECT_NE(r.output.find("No space left on device"), std::string::npos) << r.output;
  EXPECT_TRUE(left.empty()) << left.front();
  EXPECT_FALSE(figures_json);
}

// A trajectory of one row (what a run stopped at once leaves) is drawn without matplotlib's
// warnings about axes of zero extent reaching the user.
TEST(Report, AOneRowTrajectoryIsDrawnQuietly) {
  const std::string dir = fresh_dir("report-one-row");
  ASSERT_EQ(armada("sim " + scenario_file("paper-case1") + " --quiet --duration 0.001 --out " + dir).exit_code, 1);
  std::stringstream rows(slurp(dir + "/trajectory.csv"));
  std::string header, first;
  std::getline(rows, header);
  std::getline(rows, first);
  std::ofstream(dir + "/trajectory.csv") << header << "\n" << first << "\n";
  const Result r = armada("report " + dir);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("Warning"), std::string::npos) << r.output;
}

// What a killed sim or run leaves (its scenario and trajectory.csv.partial) is an output
// directory of a run that did not finish, and is named so.
TEST(Report, NamesTheDirectoryOfARunThatDidNotFinish) {
  const std::string dir = fresh_dir("report-interrupted");
  std::filesystem::create_directories(dir);
  std::filesystem::copy_file(scenario_file("paper-case1"), dir + "/scenario.txtpb");
  std::ofstream(dir + "/trajectory.csv.partial") << "t_s\n0\n";
  const Result r = armada("report " + dir);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("a run that did not finish (trajectory.csv.partial, no summary.json)"), std::string::npos)
      << r.output;
}

// Idle TCP connections (a stuck client, a port scanner, a tab left half-open) must not stall the
// page of anyone else: 16 of them open, /state.json still answers at once. Before, httplib's 8
// workers each waited out an idle connection's 5 s read timeout: 4.7 s with 8, 8.7 s with 16.
TEST(View, IdleConnectionsDoNotStallOtherClients) {
  const int port = free_port();
  ASSERT_GT(port, 0);
  const std::string dir = fresh_dir("view-idle");
  const armada::test::Process view = armada::test::spawn(
      binary("armada-view"), {scenario_file("paper-case1"), "--domain", "77", "--port", std::to_string(port)},
      dir + "/view.log");
  const auto connect_one = [&] {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      ::close(fd);
      return -1;
    }
    return fd;
  };
  int probe = -1;
  for (int i = 0; i < 200 && probe < 0; ++i) {  // until the view listens
    probe = connect_one();
    if (probe < 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_GE(probe, 0) << slurp(dir + "/view.log");
  ::close(probe);
  std::vector<int> idle;
  for (int i = 0; i < 16; ++i) idle.push_back(connect_one());
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // every idle one taken by a worker
  const auto start = std::chrono::steady_clock::now();
  const Result page = shell("curl -s -m 20 -o /dev/null -w '%{http_code}' http://127.0.0.1:" + std::to_string(port) +
                            "/state.json");
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (const int fd : idle) ::close(fd);
  ::kill(view.pid, SIGTERM);
  (void)armada::test::wait_for(view, std::chrono::seconds(20));
  EXPECT_EQ(page.output, "200") << page.output;
  // Well under the 5 s an idle connection used to hold a worker; 2.5 s leaves room for a loaded
  // machine (the answer itself takes milliseconds).
  EXPECT_LT(took, 2.5);
}

}  // namespace
