// Starting and watching armada's processes from tests, with time limits so a test never hangs.
#pragma once

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include "shell.hpp"
#include "armada/runtime/launch/child_process.hpp"
#include "record.pb.h"

namespace armada::test {

// Built with AddressSanitizer (deploy/sanitize.sh): processes start and run slower, which a few
// process tests allow for.
#if defined(__SANITIZE_ADDRESS__)
inline constexpr bool kSanitized = true;  // gcc's -fsanitize=address
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
inline constexpr bool kSanitized = true;  // clang's
#else
inline constexpr bool kSanitized = false;
#endif
#else
inline constexpr bool kSanitized = false;
#endif

struct Process {
  pid_t pid = -1;
  std::string log_path;
};

// `head` followed by `tail`: a process's common arguments plus its own.
inline std::vector<std::string> concat(std::vector<std::string> head, const std::vector<std::string>& tail) {
  head.insert(head.end(), tail.begin(), tail.end());
  return head;
}

inline std::string binary(const std::string& name) { return std::string(ARMADA_BINARY_DIR) + "/" + name; }

inline std::string scenario_file(const std::string& name) {
  return std::string(ARMADA_SOURCE_DIR) + "/scenarios/" + name + ".txtpb";
}

// The launcher's own way to start a child (runtime/launch/child_process.hpp): it also dies with the test.
inline Process spawn(const std::string& program, std::vector<std::string> args, const std::string& log_path) {
  return Process{runtime::start_child({.binary = program, .args = std::move(args), .env = {}, .log_path = log_path,
                                       .append_log = false,
                                       .stdin_path = {},
                                       .control_socket = false,
                                       .stdout_path = {},
                                       .own_process_group = false}),
                 log_path};
}

// The raw wait status, or -1 after killing the process when it outlived `limit`.
inline int wait_for(const Process& p, std::chrono::seconds limit) {
  const auto until = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < until) {
    int status = 0;
    if (::waitpid(p.pid, &status, WNOHANG) == p.pid) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(p.pid, SIGKILL);
  ::waitpid(p.pid, nullptr, 0);
  ADD_FAILURE() << "process " << p.pid << " did not end within " << limit.count() << " s; log "
                << p.log_path;
  return -1;
}

inline int exit_code(int status) { return WIFEXITED(status) ? WEXITSTATUS(status) : -1; }

inline std::string fresh_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("armada-test-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

// pids of armada processes on `domain` (armada's and the benchmark's armada_pattern_floor), found
// through /proc (the processes' command lines).
inline std::vector<pid_t> processes_on_domain(int domain) {
  std::vector<pid_t> out;
  const std::string needle = std::string("--domain") + '\0' + std::to_string(domain) + '\0';
  for (const auto& entry : std::filesystem::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    const std::string cmdline = slurp(entry.path().string() + "/cmdline");
    const bool armada = cmdline.find("armada-") != std::string::npos || cmdline.find("armada_pattern_floor") != std::string::npos;
    if (armada && cmdline.find(needle) != std::string::npos) {
      out.push_back(static_cast<pid_t>(std::stoi(name)));
    }
  }
  return out;
}

inline record::RunSummary read_summary(const std::string& dir) {
  record::RunSummary s;
  const auto status = google::protobuf::util::JsonStringToMessage(slurp(dir + "/summary.json"), &s);
  EXPECT_TRUE(status.ok()) << dir << "/summary.json: " << status.ToString();
  return s;
}

}  // namespace armada::test
