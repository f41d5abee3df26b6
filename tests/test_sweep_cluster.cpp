// armada sweep --slurm and --hosts, their decisions without Slurm or GNU parallel: the array's
// index list and task script (run here by sh), squeue's answers and the tasks Slurm drops
// without a word, the task records kept in OUT, the progress line, the sshlogin lines, and
// parallel's job log read and pruned for a resume. The engines themselves run in
// test_slurm.cpp and test_ssh_hosts.cpp.
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/files.hpp"
#include "armada/io/sweep_cluster.hpp"

namespace armada::io {
namespace {

namespace fs = std::filesystem;

TEST(SweepCluster, ArraySpecCoversEveryTaskWithTheThrottle) {
  EXPECT_EQ(slurm_array_spec(12, 4), "0-11%4");
  EXPECT_EQ(slurm_array_spec(12, 0), "0-11");  // no throttle: as many as the cluster gives
  EXPECT_EQ(slurm_array_spec(1, 0), "0");
}

TEST(SweepCluster, TimeLimitsAreSbatchsForms) {
  for (const char* ok : {"30", "30:00", "2:00:00", "1-0", "1-12:30", "1-12:30:15"}) EXPECT_TRUE(valid_slurm_time(ok)) << ok;
  for (const char* bad : {"", "1h", "-5", "1:2:3:4", "1-", "2:00:000", "30 "}) EXPECT_FALSE(valid_slurm_time(bad)) << bad;
}

// The script as a node runs it: sh with SLURM_ARRAY_TASK_ID set, an `armada` that prints its
// arguments in place of the real one.
TEST(SweepCluster, TaskScriptRunsItsLinesPointAndWritesTheMarkerFirst) {
  const fs::path dir = fs::temp_directory_path() / ("armada-task-script-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "markers");
  write_text_file((dir / "armada").string(), "#!/bin/sh\necho \"$@\"\n");
  fs::permissions(dir / "armada", fs::perms::owner_all);
  write_text_file((dir / "points").string(), points_file(std::vector<std::uint32_t>{7, 3, 12}));
  write_text_file((dir / "task.sh").string(), slurm_task_script({.armada = (dir / "armada").string(),
                                                                  .sweep_path = "/study/grid.txtpb",
                                                                  .out_dir = "/shared/out",
                                                                  .points_path = (dir / "points").string(),
                                                                  .marker_dir = (dir / "markers").string(),
                                                                  .no_explain = false}));
  const auto run_task = [&](int task) {
    const std::string out = (dir / ("out-" + std::to_string(task))).string();
    const std::string command = "SLURM_ARRAY_TASK_ID=" + std::to_string(task) + " sh " + (dir / "task.sh").string() + " >" +
                                out + " 2>&1";
    const int status = std::system(command.c_str());
    return std::pair{WEXITSTATUS(status), read_text_file(out).value_or("")};
  };
  const auto [code, printed] = run_task(1);
  EXPECT_EQ(code, 0) << printed;
  EXPECT_EQ(printed, "sweep /study/grid.txtpb --out /shared/out --point 3 --quiet\n");
  EXPECT_TRUE(fs::exists(dir / "markers" / "1"));
  EXPECT_EQ(read_text_file((dir / "markers" / "1.exit").string()), "0\n");  // its end, kept beside the marker
  write_text_file((dir / "armada").string(), "#!/bin/sh\nexit 3\n");
  EXPECT_EQ(run_task(2).first, 3);  // armada's exit is the task's, so Slurm says FAILED
  EXPECT_EQ(read_text_file((dir / "markers" / "2.exit").string()), "3\n");
  EXPECT_FALSE(fs::exists(dir / "markers" / "0"));
  const auto [missing, said] = run_task(3);  // past the points file: a clear error, not point ""
  EXPECT_EQ(missing, 2);
  EXPECT_NE(said.find("task 3 has no point"), std::string::npos) << said;
  fs::remove(dir / "points");  // a node that does not share OUT
  const auto [unshared, told] = run_task(0);
  EXPECT_EQ(unshared, 2);
  EXPECT_NE(told.find("OUT must be on a file system the nodes share"), std::string::npos) << told;
  EXPECT_FALSE(fs::exists(dir / "markers" / "0"));
  fs::remove_all(dir);
}

TEST(SweepCluster, SqueueLinesAreTasksAndTheRestIsSkipped) {
  const std::vector<SlurmTask> tasks = parse_squeue(
      "17|0|COMPLETED|None|n1\n17|3|PENDING|JobArrayTaskLimit|\n18|N/A|PENDING|Dependency|\n17|4-9%2|PENDING|None|\n"
      "17|1|RUNNING|None|n2\r\nnot a line\n");
  ASSERT_EQ(tasks.size(), 3u);
  EXPECT_EQ(tasks[0].job, 17u);
  EXPECT_EQ(tasks[1].task, 3u);
  EXPECT_EQ(tasks[1].reason, "JobArrayTaskLimit");
  EXPECT_EQ(tasks[2].node, "n2");  // a CRLF is not part of the node's name
}

TEST(SweepCluster, EveryStateHasItsPhase) {
  EXPECT_EQ(task_phase("COMPLETED"), TaskPhase::kDone);
  for (const char* s : {"FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "OUT_OF_MEMORY", "PREEMPTED", "BOOT_FAIL", "DEADLINE"}) {
    EXPECT_EQ(task_phase(s), TaskPhase::kFailed) << s;
  }
  for (const char* s : {"RUNNING", "COMPLETING", "SUSPENDED"}) EXPECT_EQ(task_phase(s), TaskPhase::kRunning) << s;
  for (const char* s : {"PENDING", "CONFIGURING", "REQUEUED"}) EXPECT_EQ(task_phase(s), TaskPhase::kWaiting) << s;
  EXPECT_EQ(task_phase("UNKNOWN"), TaskPhase::kFailed);  // ours: a follower must not wait for it
  EXPECT_EQ(slurm_note({.job = 17, .task = 3, .state = "TIMEOUT", .reason = "TimeLimit", .node = "n4"}),
            "Slurm task 17_3 on node n4: TIMEOUT (reason TimeLimit)");
  EXPECT_EQ(slurm_note({.job = 17, .task = 3, .state = "CANCELLED", .reason = "None", .node = ""}), "Slurm task 17_3: CANCELLED");
}

// A pending task cancelled leaves its array without a record of its own (Slurm 22.05), seen
// here on the test's own cluster: squeue lists its siblings and not it.
TEST(SweepCluster, ATaskGoneFromAListedArrayWasCancelledOrForgotten) {
  const std::map<std::uint64_t, std::vector<std::uint32_t>> arrays = {{5, {10, 11, 12, 13}}, {9, {20}}};
  std::map<std::uint32_t, SlurmTask> records = {
      {10, {.job = 5, .task = 0, .state = "PENDING", .reason = "submitted", .node = ""}},
      {11, {.job = 5, .task = 1, .state = "RUNNING", .reason = "None", .node = "n2"}},
      {12, {.job = 5, .task = 2, .state = "COMPLETED", .reason = "None", .node = "n1"}},
      {13, {.job = 7, .task = 0, .state = "PENDING", .reason = "submitted", .node = ""}},  // resubmitted in job 7 since
      {20, {.job = 9, .task = 0, .state = "PENDING", .reason = "submitted", .node = ""}},
  };
  const std::vector<SlurmTask> listed = {{.job = 5, .task = 3, .state = "PENDING", .reason = "None", .node = ""}};
  const auto gone = vanished_tasks(arrays, listed, records);
  ASSERT_EQ(gone.size(), 2u);  // job 9 is not listed at all: forgotten or not yet known, not judged here
  EXPECT_EQ(gone[0].first, 10u);
  EXPECT_EQ(gone[0].second.state, "CANCELLED");
  EXPECT_EQ(gone[0].second.reason, "left the queue before it ran");
  EXPECT_EQ(gone[1].first, 11u);
  EXPECT_EQ(gone[1].second.state, "UNKNOWN");
  EXPECT_EQ(gone[1].second.node, "n2");
  EXPECT_TRUE(vanished_tasks(arrays, {}, records).empty());

  // With what the tasks left in OUT: task 0 started on n3 and exited 3, task 1 started and was
  // killed before it could write its exit.
  const auto traced = vanished_tasks(arrays, listed, records, [](std::uint64_t, std::uint32_t task) {
    return task == 0 ? TaskTrace{.node = "n3", .exit_code = 3} : TaskTrace{.node = "n2", .exit_code = std::nullopt};
  });
  ASSERT_EQ(traced.size(), 2u);
  EXPECT_EQ(traced[0].second.state, "FAILED");
  EXPECT_EQ(traced[0].second.reason, "exit 3");
  EXPECT_EQ(traced[0].second.node, "n3");
  EXPECT_EQ(traced[1].second.state, "UNKNOWN");
  EXPECT_NE(traced[1].second.reason.find("without an exit status"), std::string::npos);
  EXPECT_EQ(task_from_trace(5, 0, {.node = "n1", .exit_code = 0})->state, "COMPLETED");
  EXPECT_FALSE(task_from_trace(5, 0, {}).has_value());  // no marker: it never started
}

TEST(SweepCluster, TaskRecordsKeepEachPointsLastLineAndSkipATornOne) {
  const SlurmTask pending{.job = 5, .task = 2, .state = "PENDING", .reason = "submitted", .node = ""};
  const SlurmTask failed{.job = 5, .task = 2, .state = "FAILED", .reason = "NonZeroExitCode", .node = "n1"};
  const std::string text = task_record_line(4, pending) + task_record_line(4, failed) + task_record_line(6, pending) + "6\t5\t3\tCAN";
  const auto records = read_task_records(text);
  ASSERT_EQ(records.size(), 2u);
  EXPECT_EQ(records.at(4).state, "FAILED");
  EXPECT_EQ(records.at(4).node, "n1");
  EXPECT_EQ(records.at(6).task, 2u);  // the torn line did not replace it
  EXPECT_EQ(read_points_file(points_file(std::vector<std::uint32_t>{0, 9, 41})), (std::vector<std::uint32_t>{0, 9, 41}));
}

TEST(SweepCluster, ProgressLineCountsEachPhaseAndTheEtaOnlyThisRunsTasks) {
  EXPECT_EQ(cluster_progress_line({.total = 10, .done = 4, .running = 2, .pending = 3, .failed = 1, .done_this_time = 0,
                                   .elapsed_s = 30}),
            "[###############...............] 5/10 runs: 4 done, 2 running, 3 pending, 1 failed, ETA --");
  // Two done here in 20 s: 10 s each for the 5 left.
  EXPECT_EQ(cluster_progress_line({.total = 10, .done = 4, .running = 2, .pending = 3, .failed = 1, .done_this_time = 2,
                                   .elapsed_s = 20}),
            "[###############...............] 5/10 runs: 4 done, 2 running, 3 pending, 1 failed, ETA 0m50s");
}

TEST(SweepCluster, SshloginLinesGiveJobsThenTheSshCommand) {
  HostEntry h;
  h.ssh = "root@w1";
  EXPECT_EQ(sshlogin_line(h, "/usr/bin/ssh -o BatchMode=yes"), "/usr/bin/ssh -o BatchMode=yes root@w1");
  h.sweep_jobs = 6;
  EXPECT_EQ(sshlogin_line(h, "/usr/bin/ssh"), "6//usr/bin/ssh root@w1");
}

constexpr const char* kJoblog =
    "Seq\tHost\tStarttime\tJobRuntime\tSend\tReceive\tExitval\tSignal\tCommand\n"
    "2\tssh h1\t1798.2\t1.9\t10\t20\t0\t0\tarmada sim runs/0001\n"
    "1\tssh h2\t1798.2\t2.1\t10\t20\t3\t0\tarmada sim runs/0000\n"
    "3\tssh h1\t1798.3\t0.4\t10\t0\t0\t9\tarmada sim runs/0002\n"
    "4\tssh h1\t1798.4\t1.6\t10\t20\t0\t0\tarmada sim\truns/0003\n"
    "torn\n";

TEST(SweepCluster, JoblogIsReadAndPrunedToTheJobsWhoseResultsAreHere) {
  const std::vector<JoblogEntry> entries = parse_joblog(kJoblog);
  ASSERT_EQ(entries.size(), 4u);
  EXPECT_EQ(entries[1].exit_value, 3);
  EXPECT_EQ(entries[2].signal, 9);
  EXPECT_EQ(entries[3].command, "armada sim\truns/0003");  // a tab in the command is kept
  EXPECT_EQ(parallel_note(entries[1]), "GNU parallel job 1 on h2: exited 3");
  EXPECT_EQ(parallel_note(entries[2]), "GNU parallel job 3 on h1: killed by signal 9");

  // Jobs 1-4 ran grid points 0-3; point 3's summary has gone since.
  const std::vector<std::uint32_t> points = {0, 1, 2, 3};
  const std::string pruned = pruned_joblog(kJoblog, points, {true, true, true, false});
  const std::vector<JoblogEntry> kept = parse_joblog(pruned);
  // Job 2's own line, and lines made for points 0 and 2, done since (job 1 failed, 3 was killed,
  // but their results are here now); point 3 runs again.
  ASSERT_EQ(kept.size(), 3u);
  EXPECT_EQ(kept[0].seq, 1u);
  EXPECT_EQ(kept[0].exit_value, 0);
  EXPECT_EQ(kept[1].seq, 2u);
  EXPECT_EQ(kept[1].host, "ssh h1");
  EXPECT_EQ(kept[2].seq, 3u);
  EXPECT_EQ(pruned.rfind("Seq\tHost", 0), 0u);  // the header parallel expects
  // A new log over an OUT the pool half ran: the done points are not run again.
  const std::vector<JoblogEntry> fresh = parse_joblog(pruned_joblog("", points, {true, false, true, false}));
  ASSERT_EQ(fresh.size(), 2u);
  EXPECT_EQ(fresh[0].seq, 1u);
  EXPECT_EQ(fresh[1].seq, 3u);
}

}  // namespace
}  // namespace armada::io
