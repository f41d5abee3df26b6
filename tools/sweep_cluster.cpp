// armada sweep --slurm and --hosts: the grid's points through engines that already schedule
// work across machines, instead of a pool of our own (docs/sweeps.md).
//
// --slurm: one job array (sbatch --array=0-(n-1)%K) whose task i runs `armada sweep FILE --point
// P --out OUT`, P the i-th line of the submission's points file; the results come from a job that
// depends on the array (afterany), or with --wait from here after a progress line. OUT must be on
// a file system the nodes share: each task writes a marker the submitter reads. Every task's last
// state is kept in OUT/slurm/tasks.tsv, so a failed row names Slurm's state and reason after
// Slurm has forgotten the job (squeue knows ended jobs for MinJobAge only).
//
// --hosts: GNU parallel over the hosts file's hosts (--sshloginfile, `jobs` per host), each point
// its `armada sim` in the host's workdir, the scenario sent and the run's directory returned by
// parallel (rsync over the same ssh), with --joblog and --resume-failed.
//
// Both run only the points without a readable result, and write the rows as the local pool does.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <thread>

#include <csignal>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/files.hpp"
#include "armada/io/hosts.hpp"
#include "armada/io/sweep_cluster.hpp"
#include "armada/runtime/launch/child_process.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/launch/remote.hpp"
#include "tools/sweep_runs.hpp"

namespace armada::tools {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

// squeue is asked this often while --wait follows the array: Slurm schedules about once a
// second (sched_interval), so faster polling sees nothing new.
constexpr auto kPollInterval = std::chrono::seconds(1);
// A task that completed but whose marker is not visible here after this long ran on a node that
// does not share OUT (an NFS client's attribute cache is 3-60 s; its default acregmax is 60 s).
constexpr auto kMarkerGrace = std::chrono::seconds(65);
// A job squeue stopped listing this many polls in a row has ended and been forgotten.
constexpr int kVanishedPolls = 5;
// Slurm's default MaxArraySize (slurm.conf(5)) when scontrol does not say.
constexpr std::size_t kDefaultMaxArraySize = 1001;

// A program on PATH, or a one-line error naming what to install.
std::string program_on_path(const std::string& name, const std::string& needed_for, const std::string& package) {
  std::string path = runtime::find_on_path(name);
  if (path.empty()) {
    throw BadInput("armada sweep " + needed_for + ": " + name + " is not on PATH (Debian: apt-get install " + package + ")");
  }
  return path;
}

struct Captured {
  int exit_code = -1;
  std::string output;  // stdout
  std::string errors;  // stderr
};
// A short command to its end, its stdout and stderr kept apart.
Captured capture(const std::string& program, const std::vector<std::string>& args, const std::string& scratch) {
  const std::string out = scratch + ".out", err = scratch + ".err";
  Captured c;
  c.exit_code = runtime::run_child_to_end({.binary = program,
                                           .args = args,
                                           .env = {},
                                           .log_path = err,
                                           .append_log = false,
                                           .stdin_path = "/dev/null",
                                           .control_socket = false,
                                           .stdout_path = out,
                                           .own_process_group = false});
  c.output = io::read_text_file(out).value_or("");
  c.errors = io::read_text_file(err).value_or("");
  fs::remove(out);
  fs::remove(err);
  return c;
}

std::string last_line(std::string text) {
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  const std::size_t nl = text.rfind('\n');
  return nl == std::string::npos ? text : text.substr(nl + 1);
}

// The absolute form of a path the nodes or hosts will be given; a quote in it would break the
// scripts' quoting, so it is refused.
std::string absolute_path(const std::string& path, const std::string& what) {
  const std::string abs = fs::weakly_canonical(fs::absolute(path)).string();
  // A quote, $, ` or \ would break the scripts' quoting; % is a pattern in sbatch's --output.
  if (abs.find_first_of("'\"$`\\%\n") != std::string::npos) {
    throw BadInput("armada sweep: " + what + " '" + abs + "' holds one of ' \" $ ` \\ % or a newline; give a plainer path");
  }
  return abs;
}

// ---- Slurm ------------------------------------------------------------------------------

struct SlurmJobs {
  // Each submitted array: its job id and the grid points its tasks run, in task order.
  std::map<std::uint64_t, std::vector<std::uint32_t>> points;
};

class SlurmSweep {
 public:
  SlurmSweep(const SweepOptions& o, SweepSetup setup)
      : o_(o), s_(std::move(setup)), dir_(s_.out_dir + "/slurm"), squeue_(program_on_path("squeue", "--slurm", "slurm-client")) {
    io::ensure_directory(dir_);
    read_jobs();
    records_ = io::read_task_records(io::read_text_file(dir_ + "/tasks.tsv").value_or(""));
  }

  int run() {
    const std::string sbatch = program_on_path("sbatch", "--slurm", "slurm-client");
    if (!refresh()) throw std::runtime_error("armada sweep --slurm: squeue did not answer; is slurmctld up? (scontrol ping)");
    forget_unlisted(unlisted());  // jobs of earlier submissions Slurm has forgotten
    std::vector<std::uint32_t> todo;
    std::size_t queued = 0;
    for (const io::SweepRun& r : s_.runs) {
      if (s_.done[r.index]) continue;
      if (still_queued(r.index)) {
        ++queued;  // a task of an earlier submission has it: not submitted twice
      } else {
        todo.push_back(r.index);
      }
    }
    if (queued > 0) std::printf("armada sweep: %zu point(s) still queued or running in Slurm: not submitted again\n", queued);
    if (!todo.empty()) submit(sbatch, todo);
    if (todo.empty() && queued == 0) {
      std::printf("armada sweep: every point has its result already\n");
      return write_sweep_results(s_, notes());
    }
    if (!o_.wait) {
      const std::string collect_job = submit_collect(sbatch);
      std::printf("armada sweep: the results come from job %s when the array ends: %s/results.csv (follow it with squeue "
                  "--me; collect by hand with armada sweep %s --out %s --collect)\n",
                  collect_job.c_str(), s_.out_dir.c_str(), o_.sweep_path.c_str(), s_.out_dir.c_str());
      return kExitOk;
    }
    follow();
    check_markers();
    SweepSetup after = load_sweep(sweep_path(), s_.out_dir);
    after.resumed = s_.resumed;  // what this run did is not "resumed"
    return write_sweep_results(after, notes());
  }

  // Each failed point's note: its task's last state, or that its files never came here.
  std::map<std::uint32_t, std::string> notes() {
    std::map<std::uint32_t, std::string> out;
    for (const auto& [point, task] : records_) {
      std::string note = io::slurm_note(task);
      if (task.state == "COMPLETED") {
        note += ", but its files are not here: is OUT on a file system the nodes share?";
      } else if (io::task_phase(task.state) == io::TaskPhase::kWaiting) {
        note += " when last seen: not run yet";
      } else if (io::task_phase(task.state) == io::TaskPhase::kRunning) {
        note += " when last seen: its end was not seen here";
      }
      if (const std::string log = task_log(task); !log.empty() && fs::exists(log)) note += "; its log: " + log;
      out[point] = note;
    }
    return out;
  }

  // Slurm's answers for the known jobs into the records (a job squeue no longer knows keeps its
  // last recorded states until forget_unlisted). False when squeue itself failed (slurmctld
  // restarting, a timeout): nothing is concluded from its silence then.
  bool refresh() {
    if (jobs_.points.empty()) return true;
    std::string ids;
    for (const auto& [job, points] : jobs_.points) ids += (ids.empty() ? "" : ",") + std::to_string(job);
    const Captured c = capture(squeue_, {"-h", "-r", "-t", "all", "-j", ids, "-o", "%F|%K|%T|%r|%N"}, dir_ + "/squeue");
    if (c.exit_code != 0 && c.output.empty()) {
      if (c.errors.find("Invalid job id") == std::string::npos) return false;
      seen_.clear();  // every job forgotten: nothing is listed
      return true;
    }
    seen_.clear();
    const std::vector<io::SlurmTask> listed = io::parse_squeue(c.output);
    for (const auto& [point, task] : io::vanished_tasks(jobs_.points, listed, records_, trace())) record(point, task);
    for (const io::SlurmTask& t : listed) {
      const auto job = jobs_.points.find(t.job);
      if (job == jobs_.points.end() || t.task >= job->second.size()) continue;
      seen_.insert(t.job);
      const std::uint32_t point = job->second[t.task];
      const auto current = records_.find(point);
      if (current != records_.end() && current->second.job > t.job) continue;  // resubmitted since: the old task is history
      record(point, t);
    }
    return true;
  }

  // The open tasks of jobs squeue no longer lists at all: what their traces show, else UNKNOWN.
  void forget_unlisted(const std::set<std::uint64_t>& jobs) {
    const auto traced = trace();
    for (const std::uint64_t job : jobs) {
      const std::vector<std::uint32_t>& points = jobs_.points.at(job);
      for (std::uint32_t t = 0; t < points.size(); ++t) {
        const auto r = records_.find(points[t]);
        if (r == records_.end() || r->second.job != job || r->second.task != t || !still_queued(points[t])) continue;
        record(points[t], io::task_from_trace(job, t, traced(job, t))
                              .value_or(io::SlurmTask{.job = job, .task = t, .state = "UNKNOWN",
                                                      .reason = "forgotten by Slurm, without a trace in OUT", .node = ""}));
      }
    }
  }
  // After a refresh: the known jobs squeue did not list.
  std::set<std::uint64_t> unlisted() const {
    std::set<std::uint64_t> out;
    for (const auto& [job, points] : jobs_.points) {
      if (!seen_.contains(job)) out.insert(job);
    }
    return out;
  }

 private:
  std::string sweep_path() const { return o_.sweep_path; }

  // Where sbatch --output put a task's log: submission-N/logs/task-<part>-<task>.log, beside
  // its points file submission-N/points-<part>.
  std::string task_log(const io::SlurmTask& t) const {
    const auto points = points_paths_.find(t.job);
    if (points == points_paths_.end()) return {};
    const fs::path path(points->second);
    const std::string name = path.filename().string();
    if (name.rfind("points-", 0) != 0) return {};
    return (path.parent_path() / "logs" / ("task-" + name.substr(7) + "-" + std::to_string(t.task) + ".log")).string();
  }

  // What a task left in its submission's markers directory (io::TaskTrace).
  std::function<io::TaskTrace(std::uint64_t, std::uint32_t)> trace() const {
    return [this](std::uint64_t job, std::uint32_t task) {
      io::TaskTrace out;
      const auto points = points_paths_.find(job);
      if (points == points_paths_.end()) return out;
      const std::string base = (fs::path(points->second).parent_path() / "markers" / std::to_string(task)).string();
      if (const auto node = io::read_text_file(base)) out.node = last_line(*node);
      if (const auto code = io::read_text_file(base + ".exit")) {
        try {
          out.exit_code = std::stoi(*code);
        } catch (const std::exception&) {
          // torn: as if it had not been written
        }
      }
      return out;
    };
  }

  bool still_queued(std::uint32_t point) const {
    const auto r = records_.find(point);
    if (r == records_.end()) return false;
    const io::TaskPhase phase = io::task_phase(r->second.state);
    return phase == io::TaskPhase::kWaiting || phase == io::TaskPhase::kRunning;
  }

  void record(std::uint32_t point, const io::SlurmTask& t) {
    const auto old = records_.find(point);
    if (old != records_.end() && old->second.job == t.job && old->second.task == t.task && old->second.state == t.state &&
        old->second.reason == t.reason && old->second.node == t.node) {
      return;
    }
    records_[point] = t;
    io::append_text_file(dir_ + "/tasks.tsv", io::task_record_line(point, t));
  }

  void read_jobs() {
    const std::string text = io::read_text_file(dir_ + "/jobs.tsv").value_or("");
    std::size_t start = 0;
    while (start < text.size()) {
      const std::size_t end = text.find('\n', start);
      const std::string line = text.substr(start, end == std::string::npos ? std::string::npos : end - start);
      start = end == std::string::npos ? text.size() : end + 1;
      const std::size_t tab = line.find('\t');
      if (tab == std::string::npos) continue;
      try {
        const std::uint64_t id = std::stoull(line.substr(0, tab));
        jobs_.points[id] = io::read_points_file(io::read_text_file(line.substr(tab + 1)).value_or(""));
        points_paths_[id] = line.substr(tab + 1);
      } catch (const std::exception&) {
        continue;  // a torn line of a killed submitter: that job is not followed
      }
    }
  }

  std::size_t max_array_size() const {
    const Captured c = capture(program_on_path("scontrol", "--slurm", "slurm-client"), {"show", "config"}, dir_ + "/config");
    const std::size_t at = c.output.find("MaxArraySize");
    if (at == std::string::npos) return kDefaultMaxArraySize;
    const std::size_t eq = c.output.find('=', at);
    try {
      return std::max<std::size_t>(1, std::stoul(c.output.substr(eq + 1)));
    } catch (const std::exception&) {
      return kDefaultMaxArraySize;
    }
  }

  // sbatch's options shared by the array and the collect job.
  std::vector<std::string> common_options() const {
    std::vector<std::string> args = {"--parsable"};
    if (!o_.partition.empty()) args.push_back("--partition=" + o_.partition);
    return args;
  }

  std::uint64_t sbatch_job(const std::string& sbatch, std::vector<std::string> args) const {
    const Captured c = capture(sbatch, args, dir_ + "/sbatch");
    std::string id = last_line(c.output);
    id = id.substr(0, id.find(';'));  // --parsable: "id" or "id;cluster"
    try {
      if (c.exit_code == 0) return std::stoull(id);
    } catch (const std::exception&) {
    }
    throw std::runtime_error("armada sweep --slurm: sbatch refused the job: " +
                             last_line(c.errors.empty() ? c.output : c.errors));
  }

  void submit(const std::string& sbatch, const std::vector<std::uint32_t>& todo) {
    std::size_t n = 1;
    while (fs::exists(dir_ + "/submission-" + std::to_string(n))) ++n;
    const std::string sub = dir_ + "/submission-" + std::to_string(n);
    io::ensure_directory(sub + "/markers");
    io::ensure_directory(sub + "/logs");
    const std::size_t chunk = max_array_size();  // task ids must stay below the cluster's MaxArraySize
    std::vector<std::uint64_t> ids;
    for (std::size_t first = 0, part = 1; first < todo.size(); first += chunk, ++part) {
      const std::vector<std::uint32_t> points(todo.begin() + static_cast<std::ptrdiff_t>(first),
                                              todo.begin() + static_cast<std::ptrdiff_t>(std::min(todo.size(), first + chunk)));
      const std::string tag = std::to_string(part);
      const std::string points_path = sub + "/points-" + tag;
      const std::string script_path = sub + "/task-" + tag + ".sh";
      io::write_text_file(points_path, io::points_file(points));
      io::write_text_file(script_path, io::slurm_task_script({.armada = armada_binary(),
                                                               .sweep_path = o_.sweep_path,
                                                               .out_dir = s_.out_dir,
                                                               .points_path = points_path,
                                                               .marker_dir = sub + "/markers",
                                                               .no_explain = o_.no_explain}));
      for (const std::uint32_t p : points) prepare_run_dir(s_.runs[p]);  // the task finds its scenario ready
      std::vector<std::string> args = common_options();
      args.insert(args.end(), {"--job-name=armada-sweep", "--array=" + io::slurm_array_spec(points.size(), o_.max_running),
                               "--output=" + sub + "/logs/task-" + tag + "-%a.log"});
      if (!o_.time_limit.empty()) args.push_back("--time=" + o_.time_limit);
      // --max-running holds for the whole sweep: a grid split over several arrays runs them one
      // after the other, each throttled.
      if (o_.max_running > 0 && !ids.empty()) args.push_back("--dependency=afterany:" + std::to_string(ids.back()));
      args.insert(args.end(), o_.sbatch_args.begin(), o_.sbatch_args.end());
      args.push_back(script_path);
      const std::uint64_t id = sbatch_job(sbatch, args);
      io::append_text_file(dir_ + "/jobs.tsv", std::to_string(id) + "\t" + points_path + "\n");
      jobs_.points[id] = points;
      points_paths_[id] = points_path;
      markers_[id] = sub + "/markers";
      for (std::uint32_t t = 0; t < points.size(); ++t) {
        record(points[t], {.job = id, .task = t, .state = "PENDING", .reason = "submitted", .node = ""});
      }
      ids.push_back(id);
      std::printf("armada sweep: submitted job array %llu: %zu point(s)%s\n", static_cast<unsigned long long>(id),
                  points.size(), o_.max_running > 0 ? (", at most " + std::to_string(o_.max_running) + " at once").c_str() : "");
    }
    std::fflush(stdout);
  }

  std::string submit_collect(const std::string& sbatch) {
    std::string after;
    for (const auto& [job, points] : jobs_.points) {
      if (std::any_of(points.begin(), points.end(), [&](std::uint32_t p) { return still_queued(p); })) {
        after += ":" + std::to_string(job);
      }
    }
    std::vector<std::string> args = common_options();
    args.insert(args.end(), {"--job-name=armada-sweep-collect", "--output=" + dir_ + "/collect.log"});
    if (!after.empty()) args.push_back("--dependency=afterany" + after);
    args.insert(args.end(), o_.sbatch_args.begin(), o_.sbatch_args.end());
    args.push_back("--wrap=exec " + runtime::shell_command({armada_binary(), "sweep", o_.sweep_path, "--out", s_.out_dir, "--collect"}));
    return std::to_string(sbatch_job(sbatch, args));
  }

  // Until no point of the followed jobs is waiting or running, a progress line as it goes.
  void follow() {
    const bool tty = !o_.quiet && ::isatty(STDERR_FILENO) == 1;
    const auto started = Clock::now();
    std::map<std::uint64_t, int> unseen_polls;
    std::string line, last_printed;
    auto last_print_time = Clock::now() - std::chrono::hours(1);
    std::set<std::uint32_t> done_here;
    while (true) {
      if (refresh()) {
        std::set<std::uint64_t> forgotten;
        for (const auto& [job, points] : jobs_.points) {
          unseen_polls[job] = seen_.contains(job) ? 0 : unseen_polls[job] + 1;
          if (unseen_polls[job] >= kVanishedPolls) forgotten.insert(job);
        }
        forget_unlisted(forgotten);
      }
      io::ClusterProgress p{.total = 0, .done = 0, .running = 0, .pending = 0, .failed = 0, .done_this_time = 0,
                            .elapsed_s = std::chrono::duration<double>(Clock::now() - started).count()};
      for (const io::SweepRun& r : s_.runs) {
        if (!r.invalid.empty()) continue;
        ++p.total;
        const auto rec = records_.find(r.index);
        if (s_.done[r.index] && (rec == records_.end() || !still_queued(r.index))) {
          ++p.done;
          continue;
        }
        if (rec == records_.end()) continue;
        const io::SlurmTask& t = rec->second;
        switch (io::task_phase(t.state)) {
          case io::TaskPhase::kWaiting: ++p.pending; break;
          case io::TaskPhase::kRunning: ++p.running; break;
          case io::TaskPhase::kFailed: ++p.failed; break;
          case io::TaskPhase::kDone:
            ++p.done;
            done_here.insert(r.index);
            break;
        }
      }
      p.done_this_time = done_here.size();
      line = io::cluster_progress_line(p);
      if (tty) {
        std::fprintf(stderr, "\r%s   ", line.c_str());
        std::fflush(stderr);
      } else if (!o_.quiet && line != last_printed && Clock::now() - last_print_time > std::chrono::seconds(10)) {
        std::fprintf(stderr, "armada sweep: %s\n", line.c_str());  // a log gets a line now and then, not a bar
        last_printed = line;
        last_print_time = Clock::now();
      }
      if (p.pending == 0 && p.running == 0) break;
      std::this_thread::sleep_for(kPollInterval);
    }
    if (tty) {
      std::fprintf(stderr, "\n");
    } else if (!o_.quiet && line != last_printed) {
      std::fprintf(stderr, "armada sweep: %s\n", line.c_str());  // the last state, in a log too
    }
  }

  // A task that ran (COMPLETED, FAILED) wrote a marker first, unless its node did not see OUT.
  // Each of this submission's is awaited here for an NFS client's attribute cache at most; one
  // still missing then means OUT is not shared, and no row could be read here.
  void check_markers() const {
    const auto until = Clock::now() + kMarkerGrace;
    while (true) {
      const io::SlurmTask* missing = nullptr;
      std::size_t count = 0;
      for (const auto& [point, t] : records_) {
        const auto dir = markers_.find(t.job);
        if (dir == markers_.end() || (t.state != "COMPLETED" && t.state != "FAILED")) continue;  // an earlier submission's, or never ran
        if (fs::exists(dir->second + "/" + std::to_string(t.task))) continue;
        ++count;
        if (missing == nullptr) missing = &t;
      }
      if (missing == nullptr) return;
      if (Clock::now() >= until) {
        throw std::runtime_error("armada sweep --slurm: " + std::to_string(count) + " task(s) ran without their marker appearing in " +
                                 markers_.at(missing->job) + " (task " + std::to_string(missing->job) + "_" +
                                 std::to_string(missing->task) + " on node " + missing->node + "): OUT (" + s_.out_dir +
                                 ") must be on a file system the nodes share (docs/sweeps.md)");
      }
      std::this_thread::sleep_for(kPollInterval);
    }
  }

  const SweepOptions& o_;
  SweepSetup s_;
  std::string dir_;
  std::string squeue_;
  SlurmJobs jobs_;
  std::map<std::uint64_t, std::string> points_paths_;  // each array's points file
  std::map<std::uint64_t, std::string> markers_;  // this submission's arrays: where their markers go
  std::map<std::uint32_t, io::SlurmTask> records_;
  std::set<std::uint64_t> seen_;  // the jobs squeue listed at the last refresh
};

// ---- GNU parallel --------------------------------------------------------------------------

std::string random_tag() {
  std::random_device device;
  char buf[17];
  std::snprintf(buf, sizeof buf, "%08x%08x", device(), device());
  return buf;
}

// These signals blocked (to be taken with sigtimedwait) while it lives; the mask restored after.
class BlockedSignals {
 public:
  explicit BlockedSignals(const sigset_t& signals) { ::sigprocmask(SIG_BLOCK, &signals, &old_); }
  ~BlockedSignals() { ::sigprocmask(SIG_SETMASK, &old_, nullptr); }
  BlockedSignals(const BlockedSignals&) = delete;
  BlockedSignals& operator=(const BlockedSignals&) = delete;

 private:
  sigset_t old_{};
};

// One ssh master connection per host for the sweep, in a directory of its own (short: a socket
// path is at most 107 bytes), closed and removed at the end however the sweep ends.
class SshMasters {
 public:
  explicit SshMasters(const io::HostsFile& hosts) : hosts_(hosts), dir_("/tmp/armada-ssh-sweep-" + random_tag()) {
    fs::create_directories(dir_);
    fs::permissions(dir_, fs::perms::owner_all);
  }
  ~SshMasters() {
    try {
      for (const io::HostEntry& h : hosts_.hosts) runtime::close_master(h, dir_);
    } catch (const std::exception&) {
      // a fork that failed: the masters end on their own after ControlPersist
    }
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }
  SshMasters(const SshMasters&) = delete;
  SshMasters& operator=(const SshMasters&) = delete;
  const std::string& dir() const { return dir_; }

 private:
  const io::HostsFile& hosts_;
  std::string dir_;
};

// The job each host runs for a point, in its workdir: `armada sim` as the pool runs it, its
// output in the run's sim.log; exit 0 when the run got to its end (converged or not), else the
// sim's own code, so GNU parallel's failures are runs that failed and its job log says how. Where hosts keep armada elsewhere, the host part of
// the sshlogin ($PARALLEL_SSHHOST) picks the bin_dir.
std::string parallel_job(const io::HostsFile& hosts, const std::string& local_bin_dir, bool explain) {
  std::string choose = "case \"$PARALLEL_SSHHOST\" in ";
  for (const io::HostEntry& h : hosts.hosts) {
    const std::string host_part = h.ssh.substr(h.ssh.find('@') + 1);
    choose += runtime::shell_quote(host_part) + ") b=" + runtime::shell_quote(h.bin_dir.empty() ? local_bin_dir : h.bin_dir) + ";; ";
  }
  choose += "*) echo \"armada sweep: no bin_dir for host $PARALLEL_SSHHOST\" >&2; exit 2;; esac; ";
  std::string sim;
  for (const std::string& word : sim_arguments("{}", explain)) sim += " " + (word == "{}/scenario.txtpb" || word == "{}" ? word : runtime::shell_quote(word));
  return choose + "\"$b/armada\"" + sim + " >{}/sim.log 2>&1; rc=$?; [ $rc -le 1 ] || exit $rc";
}

}  // namespace

int run_sweep_on_slurm(const SweepOptions& options) {
  SweepOptions o = options;
  o.out_dir = absolute_path(o.out_dir, "--out");
  o.sweep_path = absolute_path(o.sweep_path, "the sweep file");
  (void)absolute_path(armada_binary(), "armada's own path");
  SlurmSweep sweep(o, load_sweep(o.sweep_path, o.out_dir));
  return sweep.run();
}

int run_sweep_on_hosts(const SweepOptions& options) {
  SweepOptions o = options;
  o.out_dir = absolute_path(o.out_dir, "--out");
  const io::HostsFile hosts = io::load_hosts(o.hosts_path, io::HostsUse::kSweep);
  const std::string parallel = program_on_path("parallel", "--hosts", "parallel");
  (void)program_on_path("rsync", "--hosts", "rsync");  // parallel sends and returns files with it
  std::set<std::string> destinations;
  for (const io::HostEntry& h : hosts.hosts) {
    for (const std::string& option : h.ssh_options) {
      if (option.find(',') != std::string::npos) {
        throw io::HostsError(hosts.path + ": host '" + h.name + "': its ssh_option '" + option +
                             "' holds a comma, which GNU parallel takes as the end of an sshlogin: put it in an ssh "
                             "config file and give [\"-F\", \"FILE\"]");
      }
    }
    const std::string destination = h.ssh.substr(h.ssh.find('@') + 1);
    if (!destinations.insert(destination).second) {
      throw io::HostsError(hosts.path + ": two hosts reach '" + destination +
                           "': a sweep tells its hosts apart by their ssh destination (give each its own alias)");
    }
    if (h.workdir_parent != hosts.hosts.front().workdir_parent) {
      throw io::HostsError(hosts.path + ": host '" + h.name + "' has workdir " + h.workdir_parent + ", host '" +
                           hosts.hosts.front().name + "' " + hosts.hosts.front().workdir_parent +
                           ": GNU parallel runs every job in one working directory, so a sweep's hosts share one workdir");
    }
  }
  const SweepSetup s = load_sweep(o.sweep_path, o.out_dir);
  const std::string dir = s.out_dir + "/hosts";
  io::ensure_directory(dir);

  // Every host must answer, have rsync, and run this very build (the rows must be the local pool's).
  // Ctrl-C or SIGTERM is taken in hand, not left to kill armada mid-way: the checks stop, GNU
  // parallel is told to stop (it kills its running jobs), the hosts' directories are removed,
  // and the rows of what ran are written before armada exits 128 + the signal.
  sigset_t interrupt;
  sigemptyset(&interrupt);
  sigaddset(&interrupt, SIGINT);
  sigaddset(&interrupt, SIGTERM);
  sigaddset(&interrupt, SIGHUP);
  BlockedSignals blocked(interrupt);
  int interrupted = 0;
  const std::string local_bin = runtime::executable_dir();
  SshMasters masters(hosts);
  const std::string& control_dir = masters.dir();
  std::vector<runtime::RemoteCommand> checks;
  for (const io::HostEntry& h : hosts.hosts) {
    const std::string bin = h.bin_dir.empty() ? local_bin : h.bin_dir;
    checks.push_back({.host = &h,
                      .command = "command -v rsync >/dev/null || { echo 'rsync is not installed there'; exit 3; }; " +
                                 runtime::shell_quote(bin + "/armada") + " --build-id",
                      .stdin_path = {},
                      .stdout_path = {},
                      .open_master = true});
  }
  const std::vector<runtime::RemoteResult> answers =
      runtime::run_on_hosts(checks, std::chrono::seconds(30), dir, interrupt, &interrupted, control_dir);
  if (interrupted != 0) return 128 + interrupted;
  const std::string own_id = runtime::build_id();
  for (std::size_t i = 0; i < hosts.hosts.size(); ++i) {
    const io::HostEntry& h = hosts.hosts[i];
    if (answers[i].exit_code == 255 || answers[i].exit_code < 0) throw BadInput("armada sweep --hosts: " + runtime::ssh_failure(h, answers[i]));
    const std::string said = last_line(answers[i].output);
    if (answers[i].exit_code != 0) throw BadInput("armada sweep --hosts: host '" + h.name + "': " + said);
    if (said != own_id) {
      throw BadInput("armada sweep --hosts: host '" + h.name + "' runs another build of armada (build id " + said + ", here " +
                     own_id + "): install this one there, or set its bin_dir");
    }
  }

  // The points in a stable order, so the job log's sequence numbers keep naming the same points.
  std::vector<std::uint32_t> points;
  std::string inputs;
  for (const io::SweepRun& r : s.runs) {
    if (!r.invalid.empty()) continue;
    points.push_back(r.index);
    inputs += fs::relative(r.dir, s.out_dir).string() + "\n";
  }
  const std::string points_path = dir + "/points";
  const std::string joblog = dir + "/joblog";
  const bool same_points = io::read_text_file(points_path).value_or("") == inputs;
  io::write_text_file(points_path, inputs);
  io::write_text_file(joblog, same_points ? io::pruned_joblog(io::read_text_file(joblog).value_or(""), points, s.done)
                                          : io::pruned_joblog("", points, s.done));
  std::size_t todo = 0;
  for (const std::uint32_t p : points) {
    if (!s.done[p]) {
      prepare_run_dir(s.runs[p]);
      ++todo;
    }
  }
  // Every ssh of a point (the scenario sent, the run, its directory returned, the clean-up) is a
  // session on one master connection per host, opened by the checks above: no key exchange per
  // point. (parallel's own --controlmaster is off for sshlogins that name their ssh command.)
  std::string logins;
  for (const io::HostEntry& h : hosts.hosts) {
    logins += io::sshlogin_line(h, runtime::ssh_login_command(h, {.control_dir = control_dir, .open_master = true})) + "\n";
  }
  io::write_text_file(dir + "/sshlogins", logins);

  if (todo > 0) {
    const std::string workdir = hosts.hosts.front().workdir_parent + "/armada-sweep-" + random_tag();
    std::vector<std::string> args = {"-C", s.out_dir, parallel, "--will-cite", "--sshloginfile", dir + "/sshlogins",
                                     "--joblog", joblog, "--resume-failed", "--workdir", workdir,
                                     "--transferfile", "{}/scenario.txtpb", "--return", "{}", "--cleanup",
                                     "--halt", "never", "-a", points_path};
    if (!o.quiet && ::isatty(STDERR_FILENO) == 1) args.push_back("--bar");
    args.push_back(parallel_job(hosts, local_bin, !o.no_explain));
    std::printf("armada sweep: %zu point(s) over %zu host(s) with GNU parallel (job log %s)\n", todo, hosts.hosts.size(),
                joblog.c_str());
    std::fflush(stdout);
    const pid_t pid = runtime::start_child({.binary = "/usr/bin/env",
                                            .args = args,
                                            .env = {},
                                            .log_path = {},
                                            .append_log = false,
                                            .stdin_path = "/dev/null",
                                            .control_socket = false,
                                            .stdout_path = {},
                                            .own_process_group = false});
    std::optional<int> status;
    while (!(status = runtime::reap_child(pid))) {
      const timespec tick{.tv_sec = 0, .tv_nsec = 100'000'000};
      const int sig = ::sigtimedwait(&interrupt, nullptr, &tick);
      if (sig > 0) {
        if (interrupted == 0) std::fprintf(stderr, "\narmada sweep: interrupted: stopping GNU parallel and its jobs\n");
        interrupted = sig;
        ::kill(pid, SIGINT);  // parallel: SIGINT kills its running jobs (--termseq) and ends it
      }
    }
    const int rc = WIFEXITED(*status) ? WEXITSTATUS(*status) : 128 + WTERMSIG(*status);
    if (interrupted == 0 && rc > 101) {  // parallel: 1-100 is how many jobs failed, 101 more; above is its own error
      std::fprintf(stderr, "armada sweep --hosts: GNU parallel ended with code %d\n", rc);
    }
    const int stopped_by = interrupted;
    std::vector<runtime::RemoteCommand> cleanup;
    for (const io::HostEntry& h : hosts.hosts) {
      cleanup.push_back({.host = &h, .command = "rm -rf " + runtime::shell_quote(workdir), .stdin_path = {}, .stdout_path = {},
                         .open_master = false});
    }
    (void)runtime::run_on_hosts(cleanup, std::chrono::seconds(30), dir, interrupt, &interrupted, control_dir);
    if (stopped_by != 0) interrupted = stopped_by;
  }
  SweepSetup after = load_sweep(o.sweep_path, s.out_dir);
  after.resumed = s.resumed;  // what this run did is not "resumed"
  const int code = write_sweep_results(after, engine_notes(after));
  if (interrupted != 0) {
    std::fprintf(stderr, "armada sweep: interrupted; the points that ran are kept: run the same command to go on\n");
    return 128 + interrupted;
  }
  return code;
}

std::map<std::uint32_t, std::string> engine_notes(const SweepSetup& s) {
  std::map<std::uint32_t, std::string> notes;
  const std::string hosts_dir = s.out_dir + "/hosts";
  if (const auto log = io::read_text_file(hosts_dir + "/joblog")) {
    std::map<std::string, std::uint32_t> by_dir;
    for (const io::SweepRun& r : s.runs) by_dir[fs::relative(r.dir, s.out_dir).string()] = r.index;
    const std::string inputs = io::read_text_file(hosts_dir + "/points").value_or("");
    std::vector<std::string> lines;
    for (std::size_t start = 0; start < inputs.size();) {
      const std::size_t end = inputs.find('\n', start);
      lines.push_back(inputs.substr(start, end - start));
      start = end == std::string::npos ? inputs.size() : end + 1;
    }
    for (const io::JoblogEntry& e : io::parse_joblog(*log)) {
      if (e.seq == 0 || e.seq > lines.size()) continue;
      const auto point = by_dir.find(lines[e.seq - 1]);
      if (point != by_dir.end() && (e.exit_value != 0 || e.signal != 0)) notes[point->second] = io::parallel_note(e);
    }
  }
  if (fs::exists(s.out_dir + "/slurm/jobs.tsv")) {
    try {
      SweepOptions o;
      o.out_dir = s.out_dir;
      o.sweep_path = s.plan.sweep_path;
      SlurmSweep slurm(o, s);
      if (slurm.refresh()) slurm.forget_unlisted(slurm.unlisted());
      for (const auto& [point, note] : slurm.notes()) notes.try_emplace(point, note);
    } catch (const BadInput&) {
      // no squeue here (collected off the cluster): the records alone
      for (const auto& [point, task] : io::read_task_records(io::read_text_file(s.out_dir + "/slurm/tasks.tsv").value_or(""))) {
        notes.try_emplace(point, io::slurm_note(task));
      }
    }
  }
  return notes;
}

}  // namespace armada::tools
