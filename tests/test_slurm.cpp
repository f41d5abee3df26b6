// armada sweep --slurm against a real Slurm: a single-node cluster of the tests' own (munged with
// its own key and socket, slurmctld and slurmd on loopback ports; deploy/slurm-local.sh, made and
// stopped by ctest: tests/CMakeLists.txt). A small grid's rows through the job array must be the
// local pool's, byte for byte; a task cancelled before it runs must become a failed row naming
// Slurm's state, the rest kept, and a second submission must run that point alone.
#include <filesystem>
#include <fstream>

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>

#include "process_helpers.hpp"
#include "sweep.pb.h"

namespace armada::test {
namespace {

namespace fs = std::filesystem;
using std::chrono::seconds;

const std::string kCluster = ARMADA_SLURM_DIR;

class SlurmSweep : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kCluster + "/env")) GTEST_SKIP() << "no single-node Slurm here: " << slurp(kCluster + ".log");
    dir_ = fresh_dir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    grid_ = dir_ + "/grid.txtpb";
    // 4 points, about 0.2 s of sim each: the test's time is Slurm's scheduling, not the runs.
    std::ofstream(grid_) << "scenario: \"" << scenario_file("paper-case1") << "\"\n"
                         << "axes { parameter: \"state_delay_s\" values: [0, 0.001] }\nseeds: 2\nduration_s: 2\n";
  }

  // A program with the cluster's SLURM_CONF; its exit code (-1 when it outlived `limit`).
  int with_slurm(const std::string& program, const std::vector<std::string>& args, const std::string& log,
                 seconds limit = seconds(120)) {
    std::vector<std::string> all = {"SLURM_CONF=" + kCluster + "/slurm.conf", program};
    all.insert(all.end(), args.begin(), args.end());
    return exit_code(wait_for(spawn("/usr/bin/env", all, log), limit));
  }
  int sweep(const std::vector<std::string>& args, const std::string& log) {
    return with_slurm(binary("armada"), concat({"sweep", grid_}, args), dir_ + "/" + log);
  }

  static sweep::SweepResults results(const std::string& out) {
    sweep::SweepResults r;
    EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(slurp(out + "/results.json"), &r).ok()) << out;
    return r;
  }
  static std::string row_json(const sweep::SweepRow& row) {
    std::string json;
    (void)google::protobuf::util::MessageToJsonString(row, &json);
    return json;
  }

  std::string dir_, grid_;
};

TEST_F(SlurmSweep, RowsEqualThePoolsAndACancelledTaskFailsWithItsStateThenRunsAlone) {
  ASSERT_EQ(sweep({"--out", dir_ + "/pool", "--quiet"}, "pool.log"), 0) << slurp(dir_ + "/pool.log");
  const std::string pool = slurp(dir_ + "/pool/results.json");

  // --wait follows the array here and collects: the same file as the pool's.
  ASSERT_EQ(sweep({"--out", dir_ + "/waited", "--slurm", "--wait", "--max-running", "2"}, "waited.log"), 0)
      << slurp(dir_ + "/waited.log");
  EXPECT_NE(slurp(dir_ + "/waited.log").find("submitted job array"), std::string::npos) << slurp(dir_ + "/waited.log");
  EXPECT_NE(slurp(dir_ + "/waited.log").find("4 runs (0 resumed)"), std::string::npos) << slurp(dir_ + "/waited.log");
  EXPECT_EQ(slurp(dir_ + "/waited/results.json"), pool);

  // Without --wait: submitted, one task at a time, the results from a dependent job. Task 3 is
  // cancelled while it waits its turn (the three before it take a second of scheduling at least).
  const std::string out = dir_ + "/cancelled";
  ASSERT_EQ(sweep({"--out", out, "--slurm", "--max-running", "1"}, "submit.log"), 0) << slurp(dir_ + "/submit.log");
  std::ifstream jobs(out + "/slurm/jobs.tsv");
  std::string job;
  ASSERT_TRUE(jobs >> job) << slurp(out + "/slurm/jobs.tsv");
  ASSERT_EQ(with_slurm("scancel", {job + "_3"}, dir_ + "/scancel.log"), 0) << slurp(dir_ + "/scancel.log");
  const auto until = std::chrono::steady_clock::now() + seconds(60);
  while (slurp(out + "/slurm/collect.log").find("wrote ") == std::string::npos && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  ASSERT_NE(slurp(out + "/slurm/collect.log").find("wrote "), std::string::npos) << slurp(out + "/slurm/collect.log");
  const sweep::SweepResults partial = results(out), expected = results(dir_ + "/pool");
  ASSERT_EQ(partial.rows_size(), 4);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(row_json(partial.rows(i)), row_json(expected.rows(i))) << i;
  EXPECT_EQ(partial.rows(3).status(), "failed");
  EXPECT_NE(partial.rows(3).error().find("Slurm task " + job + "_3: CANCELLED"), std::string::npos) << partial.rows(3).error();

  // Again: only the cancelled point goes to Slurm, and the file is the pool's.
  ASSERT_EQ(sweep({"--out", out, "--slurm", "--wait"}, "resume.log"), 0) << slurp(dir_ + "/resume.log");
  EXPECT_NE(slurp(dir_ + "/resume.log").find(": 1 point(s)"), std::string::npos) << slurp(dir_ + "/resume.log");
  EXPECT_NE(slurp(dir_ + "/resume.log").find("4 runs (3 resumed)"), std::string::npos) << slurp(dir_ + "/resume.log");
  EXPECT_EQ(slurp(out + "/results.json"), pool);
}

}  // namespace
}  // namespace armada::test
