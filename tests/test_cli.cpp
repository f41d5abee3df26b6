// The armada command as a user runs it: exit codes, files written, one-line errors.
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include "record.pb.h"

namespace {

struct Result {
  int exit_code = -1;
  std::string output;  // stdout and stderr
};

Result run(const std::string& args) {
  const std::string command = std::string(ARMADA_BINARY) + " " + args + " 2>&1";
  Result r;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  std::size_t n = 0;
  while ((n = fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string scenario(const std::string& name) {
  return std::string(ARMADA_SOURCE_DIR) + "/scenarios/" + name + ".txtpb";
}

std::string temp_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("armada-cli-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir.string();
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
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
  EXPECT_EQ(run("frobnicate").exit_code, 2);
  EXPECT_EQ(run("sim").exit_code, 2);
}

TEST(Cli, HelpOnEveryCommand) {
  for (const char* args : {"--help", "sim --help", "analyze --help"}) {
    const Result r = run(args);
    EXPECT_EQ(r.exit_code, 0) << args;
    EXPECT_NE(r.output.find("Usage"), std::string::npos) << args << ": " << r.output;
  }
}

}  // namespace
