// What `armada sweep --slurm` and `armada sweep --hosts` decide, apart from the engines they
// drive (tools/sweep_cluster.cpp runs sbatch, squeue and GNU parallel): the job array's index
// list and task script, squeue's answers read and sorted into waiting / running / done /
// failed, the record of each task's last state kept in OUT (so the rows name Slurm's state and
// reason after Slurm has forgotten the job), GNU parallel's sshlogin lines, its job log read and
// pruned for a resume, and the progress line. Every point still runs as `armada sim` on the
// scenario io/sweep_plan.hpp made for it, so the rows are the local pool's.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "armada/io/hosts.hpp"
#include "armada/io/sweep_plan.hpp"

namespace armada::io {

// ---- Slurm ----------------------------------------------------------------------------------

// sbatch's --array value for tasks 0 … count-1, at most `max_running` at once (0: no limit):
// "0-11%4".
[[nodiscard]] std::string slurm_array_spec(std::size_t count, std::uint32_t max_running);

// --time-limit as sbatch takes it: "MM", "MM:SS", "HH:MM:SS", "D-HH", "D-HH:MM", "D-HH:MM:SS".
[[nodiscard]] bool valid_slurm_time(std::string_view text);

// The batch script of one job array: task i runs grid point `points[i]` (the file's line i + 1)
// through `armada sweep SWEEP --point P --out OUT`, after writing a marker (the node's name) that
// tells the submitter OUT is a file system the nodes share.
struct SlurmScript {
  std::string armada;       // absolute path of armada, the same on every node
  std::string sweep_path;   // absolute
  std::string out_dir;      // absolute, on a shared file system
  std::string points_path;  // one grid index per line
  std::string marker_dir;   // a task writes <marker_dir>/<task>
  bool no_explain = false;  // the sweep's --no-explain, passed on
};
[[nodiscard]] std::string slurm_task_script(const SlurmScript& script);

// One array task as squeue -r -t all -o '%A|%K|%T|%r|%N' gives it.
struct SlurmTask {
  std::uint64_t job = 0;  // the array's job id
  std::uint32_t task = 0;
  std::string state;      // PENDING, RUNNING, COMPLETED, FAILED, CANCELLED, TIMEOUT, NODE_FAIL, …
  std::string reason;     // squeue's %r: JobArrayTaskLimit, NonZeroExitCode, None, …
  std::string node;
};
// The lines squeue printed; a line that is not a task (a header, a pending range squeue did not
// expand) is skipped.
[[nodiscard]] std::vector<SlurmTask> parse_squeue(std::string_view text);

// What a task left in OUT: its marker (the node's name, written when it started) and its exit
// file (the exit status of `armada sweep --point`, written when that ended).
struct TaskTrace {
  std::optional<std::string> node;
  std::optional<int> exit_code;
};
// The state a task's trace shows once Slurm no longer says: COMPLETED (exit 0), FAILED ("exit
// N"), or UNKNOWN when it started but never wrote its exit (killed: a time limit, a cancel, memory,
// its node); nothing without a marker.
[[nodiscard]] std::optional<SlurmTask> task_from_trace(std::uint64_t job, std::uint32_t task, const TaskTrace& trace);

// The followed tasks that squeue's answer leaves out while it still lists their array. Slurm
// (22.05) drops a pending task that is cancelled from its array without a record of its own, and
// forgets an ended task MinJobAge after its end. Each comes back with the state its trace shows
// (task_from_trace), else the state it must have reached: CANCELLED (reason "left the queue
// before it ran") when last seen waiting, UNKNOWN (reason "ended, then forgotten by Slurm") when
// last seen running; a task last seen ended keeps its record. `arrays`: each followed array's
// points in task order; `records`: each point's last known task; `trace`: what a task left.
[[nodiscard]] std::vector<std::pair<std::uint32_t, SlurmTask>> vanished_tasks(
    const std::map<std::uint64_t, std::vector<std::uint32_t>>& arrays, const std::vector<SlurmTask>& listed,
    const std::map<std::uint32_t, SlurmTask>& records,
    const std::function<TaskTrace(std::uint64_t, std::uint32_t)>& trace = {});

enum class TaskPhase { kWaiting, kRunning, kDone, kFailed };
// Slurm's job states by what they mean here: COMPLETED is done; a state from which a job does
// not come back (FAILED, CANCELLED, TIMEOUT, NODE_FAIL, OUT_OF_MEMORY, BOOT_FAIL, DEADLINE,
// PREEMPTED) is failed; RUNNING, COMPLETING, SUSPENDED, STOPPED, SIGNALING and the like are
// running; everything else (PENDING, CONFIGURING, REQUEUED, RESIZING) is waiting. UNKNOWN (ours:
// a task whose end Slurm forgot and left no trace of) is failed.
[[nodiscard]] TaskPhase task_phase(std::string_view state);

// What a failed row says for its task: "Slurm task 17_3 on node n4: TIMEOUT (reason TimeLimit)".
[[nodiscard]] std::string slurm_note(const SlurmTask& task);

// OUT/slurm/tasks.tsv: each grid point's last known task, one line per observation, the last one
// of a point winning: "<point>\t<job>\t<task>\t<state>\t<reason>\t<node>".
[[nodiscard]] std::string task_record_line(std::uint32_t point, const SlurmTask& task);
[[nodiscard]] std::map<std::uint32_t, SlurmTask> read_task_records(std::string_view text);

// The grid points a submission's array runs, as its points file holds them (one index a line).
[[nodiscard]] std::string points_file(std::span<const std::uint32_t> points);
[[nodiscard]] std::vector<std::uint32_t> read_points_file(std::string_view text);

// "[#####.....] 12/60 runs: 9 done, 2 running, 46 pending, 1 failed, ETA 3m10s".
struct ClusterProgress {
  std::size_t total = 0;  // every runnable point, done before or not
  std::size_t done = 0;
  std::size_t running = 0;
  std::size_t pending = 0;
  std::size_t failed = 0;
  std::size_t done_this_time = 0;  // the ETA's rate counts only these
  double elapsed_s = 0.0;
};
[[nodiscard]] std::string cluster_progress_line(const ClusterProgress& progress);

// ---- GNU parallel over ssh hosts ----------------------------------------------------------

// One line of parallel's --sshloginfile for a host: "<jobs>/<ssh command> <destination>", the
// jobs from the hosts file's `jobs` (else parallel counts the host's cores), the ssh command as
// armada's own (the host's ssh_option first, then batch mode and keepalives): `ssh_command` is
// that command, shell-quoted, without the destination.
[[nodiscard]] std::string sshlogin_line(const HostEntry& host, const std::string& ssh_command);

// One line of parallel's --joblog.
struct JoblogEntry {
  std::uint64_t seq = 0;
  std::string host;
  int exit_value = 0;
  int signal = 0;
  std::string command;
  std::string line;  // as written, for keeping it
};
// The header is skipped, and so is a line that does not parse.
[[nodiscard]] std::vector<JoblogEntry> parse_joblog(std::string_view text);
// The job log as --resume-failed should see it: its header, and a successful line for every
// point (points[seq - 1]) with a readable result here (`done[point]`): the log's own line where
// it has one, else a line made for it (a point done by the pool, by Slurm, or under an earlier
// grid). Every other job runs again; a job whose result is gone (removed, torn, or of an edited
// sweep) is not trusted to the log.
[[nodiscard]] std::string pruned_joblog(std::string_view text, std::span<const std::uint32_t> points,
                                        const std::vector<bool>& done);
// What a failed row says for its job: "GNU parallel job 4 on h2: exited 3" (the host as the
// sshlogin's destination names it).
[[nodiscard]] std::string parallel_note(const JoblogEntry& entry);

}  // namespace armada::io
