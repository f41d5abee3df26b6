#include "armada/runtime/shared/realtime.hpp"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <thread>

#include <fmt/format.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include "armada/dds/dds.hpp"

namespace armada::runtime {

namespace {

std::optional<long> read_long(const char* path) {
  std::ifstream in(path);
  long value = 0;
  if (in >> value) return value;
  return std::nullopt;
}

}  // namespace

std::string SchedulingResult::describe() const {
  std::string out = fifo ? "SCHED_FIFO" : "normal scheduling";
  if (memory_locked) out += ", memory locked";
  if (pinned) out += ", pinned";
  return out;
}

std::optional<std::string> realtime_refusal(int priority) {
  const int low = sched_get_priority_min(SCHED_FIFO), high = sched_get_priority_max(SCHED_FIFO);
  if (priority < low || priority > high) {
    return fmt::format("real-time priority {} is outside SCHED_FIFO's {}..{}", priority, low, high);
  }
  // Tried on a thread of its own: whether the kernel accepts it is the only reliable test
  // (capabilities, RLIMIT_RTPRIO and a container's cgroup all have a say).
  int error = 0;
  std::thread probe([&] {
    sched_param param{};
    param.sched_priority = priority;
    error = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  });
  probe.join();
  if (error == 0) {
    if (const auto runtime_us = read_long("/proc/sys/kernel/sched_rt_runtime_us"); runtime_us && *runtime_us == 0) {
      return "real-time scheduling is throttled to nothing (kernel.sched_rt_runtime_us = 0)";
    }
    return std::nullopt;
  }
  rlimit limit{};
  std::string why = std::strerror(error);
  if (getrlimit(RLIMIT_RTPRIO, &limit) == 0) {
    why += fmt::format("; needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {} (it is {})", priority,
                       limit.rlim_cur == RLIM_INFINITY ? std::string("unlimited") : std::to_string(limit.rlim_cur));
  }
  return fmt::format("SCHED_FIFO priority {} not permitted ({})", priority, why);
}

std::string thread_scheduling_xml(int priority) {
  // Cyclone 0.10 accepts only these names here; its unicast receive thread (recvUC, which runs
  // the listeners) cannot be named and inherits the creating thread's policy instead.
  std::string threads;
  for (const char* name : {"recv", "tev", "dq.user", "dq.builtins"}) {
    threads += fmt::format(
        "<Thread Name=\"{}\"><Scheduling><Class>realtime</Class><Priority>{}</Priority></Scheduling></Thread>", name,
        priority);
  }
  return "<CycloneDDS xmlns=\"https://cdds.io/config\"><Domain id=\"any\"><Threads>" + threads +
         "</Threads></Domain></CycloneDDS>";
}

std::vector<int> parse_cpu_list(const std::string& text) {
  std::vector<int> cpus;
  const int count = static_cast<int>(std::thread::hardware_concurrency());
  std::size_t at = 0;
  while (at <= text.size()) {
    const std::size_t comma = text.find(',', at);
    const std::string part = text.substr(at, comma == std::string::npos ? std::string::npos : comma - at);
    int first = 0, last = 0;
    char dash = 0;
    char extra = 0;
    const int n = std::sscanf(part.c_str(), "%d%c%d%c", &first, &dash, &last, &extra);
    if (n == 1) {
      last = first;
    } else if (!(n == 3 && dash == '-')) {
      throw std::invalid_argument("CPU list '" + text + "': '" + part + "' is not a CPU number or a range A-B");
    }
    if (first >= 0 && last >= 0 && last < first) {
      throw std::invalid_argument(fmt::format("CPU list '{}': '{}' runs backwards: write the range low to high, {}-{}",
                                              text, part, last, first));
    }
    if (first < 0 || last >= count) {
      throw std::invalid_argument(fmt::format("CPU list '{}': '{}' is outside this host's CPUs 0..{}", text, part, count - 1));
    }
    for (int c = first; c <= last; ++c) cpus.push_back(c);
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  return cpus;
}

SchedulingResult apply_scheduling(const SchedulingRequest& request) {
  SchedulingResult result;
  std::vector<std::string> problems;
  if (!request.cpus.empty()) {
    cpu_set_t set;
    CPU_ZERO(&set);
    for (int c : request.cpus) CPU_SET(c, &set);
    if (sched_setaffinity(0, sizeof set, &set) == 0) {
      result.pinned = true;
    } else {
      problems.push_back(std::string("CPU affinity refused: ") + std::strerror(errno));
    }
  }
  if (request.priority > 0) {
    if (const auto refusal = realtime_refusal(request.priority)) {
      problems.push_back(*refusal + ": running at normal priority");
    } else {
      sched_param param{};
      param.sched_priority = request.priority;
      if (const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param); rc == 0) {
        result.fifo = true;
        result.dds_overlay = thread_scheduling_xml(request.priority);
      } else {
        problems.push_back(std::string("SCHED_FIFO refused: ") + std::strerror(rc));
      }
      // MCL_ONFAULT: pages are locked as they are first touched, so the threads' reserved
      // stacks are not all made resident at once; step 0 (not timed) touches what the loop uses.
      if (request.lock_memory) {
        if (mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0) {
          result.memory_locked = true;
        } else {
          problems.push_back(std::string("mlockall refused: ") + std::strerror(errno));
        }
      }
    }
  }
  for (std::size_t i = 0; i < problems.size(); ++i) result.problem += (i ? "; " : "") + problems[i];
  return result;
}

}  // namespace armada::runtime
