#include "armada/io/sweep_cluster.hpp"

#include <algorithm>
#include <charconv>
#include <functional>
#include <regex>
#include <sstream>

namespace armada::io {

namespace {

// The fields of one line split at `separator` (empty fields kept).
std::vector<std::string> split(std::string_view line, char separator) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t end = line.find(separator, start);
    out.emplace_back(line.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start));
    if (end == std::string_view::npos) return out;
    start = end + 1;
  }
}

template <typename T>
std::optional<T> number(std::string_view text) {
  T value{};
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (error != std::errc() || end != text.data() + text.size() || text.empty()) return std::nullopt;
  return value;
}

std::vector<std::string_view> lines_of(std::string_view text) {
  std::vector<std::string_view> out;
  while (!text.empty()) {
    const std::size_t end = text.find('\n');
    std::string_view line = text.substr(0, end);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    out.push_back(line);
    if (end == std::string_view::npos) break;
    text.remove_prefix(end + 1);
  }
  return out;
}

}  // namespace

std::string slurm_array_spec(std::size_t count, std::uint32_t max_running) {
  std::string spec = count == 1 ? "0" : "0-" + std::to_string(count - 1);
  if (max_running > 0) spec += "%" + std::to_string(max_running);
  return spec;
}

bool valid_slurm_time(std::string_view text) {
  // sbatch(1), --time: minutes, minutes:seconds, hours:minutes:seconds, days-hours,
  // days-hours:minutes, days-hours:minutes:seconds.
  static const std::regex rule(R"(\d+|\d+:\d{1,2}|\d+:\d{1,2}:\d{1,2}|\d+-\d+|\d+-\d+:\d{1,2}|\d+-\d+:\d{1,2}:\d{1,2})");
  return std::regex_match(std::string(text), rule);
}

std::string slurm_task_script(const SlurmScript& s) {
  // The paths are the submitter's, single-quoted for sh (armada's paths hold no quote: the
  // submitter refuses one).
  const auto q = [](const std::string& path) { return "'" + path + "'"; };
  std::ostringstream out;
  out << "#!/bin/sh\n"
      << "# Written by armada sweep --slurm: array task i runs the grid point on line i + 1 of the\n"
      << "# points file, as `armada sweep --point` (the local pool's code path).\n"
      << "set -eu\n"
      << "[ -r " << q(s.points_path) << " ] || { echo \"armada sweep: node $(hostname) does not see \"" << q(s.points_path)
      << "\": OUT must be on a file system the nodes share\" >&2; exit 2; }\n"
      << "point=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" " << q(s.points_path) << ")\n"
      << "[ -n \"$point\" ] || { echo \"armada sweep: task $SLURM_ARRAY_TASK_ID has no point in the points file\" >&2; exit 2; }\n"
      << "# The marker says this node sees OUT: the submitter reads it back. Its exit status goes\n"
      << "# beside it, so the task's end is known after Slurm has forgotten the task.\n"
      << "hostname > " << q(s.marker_dir) << "/\"$SLURM_ARRAY_TASK_ID\"\n"
      << "set +e\n"
      << q(s.armada) << " sweep " << q(s.sweep_path) << " --out " << q(s.out_dir) << " --point \"$point\" --quiet"
      << (s.no_explain ? " --no-explain" : "") << "\n"
      << "status=$?\n"
      << "echo \"$status\" > " << q(s.marker_dir) << "/\"$SLURM_ARRAY_TASK_ID.exit\"\n"
      << "exit \"$status\"\n";
  return out.str();
}

std::vector<SlurmTask> parse_squeue(std::string_view text) {
  std::vector<SlurmTask> out;
  for (const std::string_view line : lines_of(text)) {
    const std::vector<std::string> f = split(line, '|');
    if (f.size() != 5) continue;
    const auto job = number<std::uint64_t>(f[0]);
    const auto task = number<std::uint32_t>(f[1]);
    if (!job || !task) continue;  // "N/A" for a job that is not an array, or "3-9%2" unexpanded
    out.push_back({.job = *job, .task = *task, .state = f[2], .reason = f[3], .node = f[4]});
  }
  return out;
}

TaskPhase task_phase(std::string_view state) {
  if (state == "COMPLETED") return TaskPhase::kDone;
  for (const std::string_view final_state :
       {"FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "OUT_OF_MEMORY", "BOOT_FAIL", "DEADLINE", "PREEMPTED", "SPECIAL_EXIT",
        "REVOKED", "UNKNOWN"}) {
    if (state == final_state) return TaskPhase::kFailed;
  }
  for (const std::string_view running :
       {"RUNNING", "COMPLETING", "SUSPENDED", "STOPPED", "SIGNALING", "STAGE_OUT", "RESV_DEL_HOLD"}) {
    if (state == running) return TaskPhase::kRunning;
  }
  return TaskPhase::kWaiting;
}

std::optional<SlurmTask> task_from_trace(std::uint64_t job, std::uint32_t task, const TaskTrace& trace) {
  if (!trace.node) return std::nullopt;  // no marker: it never started, or its node did not see OUT
  if (!trace.exit_code) {
    return SlurmTask{.job = job, .task = task, .state = "UNKNOWN",
                     .reason = "started, then ended without an exit status (killed: a time limit, a cancel, memory or its node)",
                     .node = *trace.node};
  }
  if (*trace.exit_code == 0) return SlurmTask{.job = job, .task = task, .state = "COMPLETED", .reason = "None", .node = *trace.node};
  return SlurmTask{.job = job, .task = task, .state = "FAILED", .reason = "exit " + std::to_string(*trace.exit_code), .node = *trace.node};
}

std::vector<std::pair<std::uint32_t, SlurmTask>> vanished_tasks(
    const std::map<std::uint64_t, std::vector<std::uint32_t>>& arrays, const std::vector<SlurmTask>& listed,
    const std::map<std::uint32_t, SlurmTask>& records, const std::function<TaskTrace(std::uint64_t, std::uint32_t)>& trace) {
  std::map<std::uint64_t, std::vector<bool>> seen;  // per listed array, which of its tasks are listed
  for (const SlurmTask& t : listed) {
    const auto array = arrays.find(t.job);
    if (array == arrays.end() || t.task >= array->second.size()) continue;
    std::vector<bool>& tasks = seen[t.job];
    tasks.resize(array->second.size(), false);
    tasks[t.task] = true;
  }
  std::vector<std::pair<std::uint32_t, SlurmTask>> out;
  for (const auto& [job, tasks] : seen) {
    const std::vector<std::uint32_t>& points = arrays.at(job);
    for (std::uint32_t task = 0; task < points.size(); ++task) {
      if (tasks[task]) continue;
      const auto record = records.find(points[task]);
      if (record == records.end() || record->second.job != job || record->second.task != task) continue;  // resubmitted since
      const TaskPhase phase = task_phase(record->second.state);
      if (phase != TaskPhase::kWaiting && phase != TaskPhase::kRunning) continue;  // its end is known
      if (const std::optional<SlurmTask> ended = task_from_trace(job, task, trace ? trace(job, task) : TaskTrace{})) {
        out.push_back({points[task], *ended});
      } else if (phase == TaskPhase::kWaiting) {
        out.push_back({points[task], {.job = job, .task = task, .state = "CANCELLED", .reason = "left the queue before it ran", .node = ""}});
      } else {
        out.push_back({points[task], {.job = job, .task = task, .state = "UNKNOWN", .reason = "ended, then forgotten by Slurm",
                                      .node = record->second.node}});
      }
    }
  }
  return out;
}

std::string slurm_note(const SlurmTask& t) {
  std::string note = "Slurm task " + std::to_string(t.job) + "_" + std::to_string(t.task);
  if (!t.node.empty()) note += " on node " + t.node;
  note += ": " + t.state;
  if (!t.reason.empty() && t.reason != "None") note += " (reason " + t.reason + ")";
  return note;
}

std::string task_record_line(std::uint32_t point, const SlurmTask& t) {
  return std::to_string(point) + "\t" + std::to_string(t.job) + "\t" + std::to_string(t.task) + "\t" + t.state + "\t" +
         t.reason + "\t" + t.node + "\n";
}

std::map<std::uint32_t, SlurmTask> read_task_records(std::string_view text) {
  std::map<std::uint32_t, SlurmTask> out;
  for (const std::string_view line : lines_of(text)) {
    const std::vector<std::string> f = split(line, '\t');
    if (f.size() != 6) continue;  // a torn last line of a killed submitter
    const auto point = number<std::uint32_t>(f[0]);
    const auto job = number<std::uint64_t>(f[1]);
    const auto task = number<std::uint32_t>(f[2]);
    if (!point || !job || !task) continue;
    out[*point] = {.job = *job, .task = *task, .state = f[3], .reason = f[4], .node = f[5]};
  }
  return out;
}

std::string points_file(std::span<const std::uint32_t> points) {
  std::string out;
  for (const std::uint32_t p : points) out += std::to_string(p) + "\n";
  return out;
}

std::vector<std::uint32_t> read_points_file(std::string_view text) {
  std::vector<std::uint32_t> out;
  for (const std::string_view line : lines_of(text)) {
    if (const auto p = number<std::uint32_t>(line)) out.push_back(*p);
  }
  return out;
}

std::string cluster_progress_line(const ClusterProgress& p) {
  constexpr std::size_t kWidth = 30;
  const std::size_t finished = p.done + p.failed;
  const std::size_t filled = kWidth * std::min(finished, p.total) / std::max<std::size_t>(1, p.total);
  const std::size_t left = p.total - std::min(finished, p.total);
  const std::string eta =
      p.done_this_time ? format_eta(p.elapsed_s / static_cast<double>(p.done_this_time) * static_cast<double>(left)) : "--";
  return "[" + std::string(filled, '#') + std::string(kWidth - filled, '.') + "] " + std::to_string(finished) + "/" +
         std::to_string(p.total) + " runs: " + std::to_string(p.done) + " done, " + std::to_string(p.running) +
         " running, " + std::to_string(p.pending) + " pending, " + std::to_string(p.failed) + " failed, ETA " + eta;
}

std::string sshlogin_line(const HostEntry& host, const std::string& ssh_command) {
  return (host.sweep_jobs > 0 ? std::to_string(host.sweep_jobs) + "/" : std::string()) + ssh_command + " " + host.ssh;
}

std::vector<JoblogEntry> parse_joblog(std::string_view text) {
  // Seq Host Starttime JobRuntime Send Receive Exitval Signal Command, tab-separated.
  std::vector<JoblogEntry> out;
  for (const std::string_view line : lines_of(text)) {
    const std::vector<std::string> f = split(line, '\t');
    if (f.size() < 9) continue;
    const auto seq = number<std::uint64_t>(f[0]);
    const auto exit_value = number<int>(f[6]);
    const auto signal = number<int>(f[7]);
    if (!seq || !exit_value || !signal) continue;  // the header
    std::string command = f[8];
    for (std::size_t i = 9; i < f.size(); ++i) command += "\t" + f[i];
    out.push_back({.seq = *seq, .host = f[1], .exit_value = *exit_value, .signal = *signal, .command = command,
                   .line = std::string(line)});
  }
  return out;
}

std::string pruned_joblog(std::string_view text, std::span<const std::uint32_t> points, const std::vector<bool>& done) {
  std::map<std::uint64_t, std::string> kept;  // by sequence number
  for (const JoblogEntry& e : parse_joblog(text)) {
    if (e.exit_value != 0 || e.signal != 0 || e.seq == 0 || e.seq > points.size()) continue;
    const std::uint32_t point = points[e.seq - 1];
    if (point < done.size() && done[point]) kept[e.seq] = e.line;
  }
  // A point done some other way (the pool, Slurm, an earlier grid) gets a successful line too,
  // which is all --resume-failed reads: the sequence number and the exit value.
  for (std::uint64_t seq = 1; seq <= points.size(); ++seq) {
    const std::uint32_t point = points[seq - 1];
    if (point < done.size() && done[point] && !kept.contains(seq)) {
      kept[seq] = std::to_string(seq) + "\t:\t0\t0\t0\t0\t0\t0\tarmada sweep: its result is in OUT already";
    }
  }
  std::string out = "Seq\tHost\tStarttime\tJobRuntime\tSend\tReceive\tExitval\tSignal\tCommand\n";
  for (const auto& [seq, line] : kept) out += line + "\n";
  return out;
}

std::string parallel_note(const JoblogEntry& e) {
  // The log's host is the whole sshlogin ("2//usr/bin/ssh -F cfg -o … h1"): its destination names it.
  std::string host = e.host;
  while (!host.empty() && host.back() == ' ') host.pop_back();
  host = host.substr(host.rfind(' ') == std::string::npos ? 0 : host.rfind(' ') + 1);
  std::string note = "GNU parallel job " + std::to_string(e.seq) + " on " + host + ": ";
  note += e.signal != 0 ? "killed by signal " + std::to_string(e.signal) : "exited " + std::to_string(e.exit_value);
  if (e.exit_value == 255) note += " (ssh could not reach the host, or the command was not found there)";
  return note;
}

}  // namespace armada::io
