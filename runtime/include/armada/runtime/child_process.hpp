// Child processes for the launcher (armada run), the sweep and the process tests: one way to
// start, reap and describe them. A child's stdout and stderr go to its log file; it gets
// SIGTERM if its parent dies, however (PR_SET_PDEATHSIG), so no process outlives its launcher;
// it starts with no signals blocked. Everything it needs is made before fork: between fork and
// exec only async-signal-safe calls are allowed (the parent's DDS threads may hold locks).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <sys/types.h>

namespace armada::runtime {

struct ChildSpec {
  std::string binary;
  std::vector<std::string> args;  // without argv[0]
  std::vector<std::string> env;   // NAME=value, added to (or replacing in) this process's environment
  std::string log_path;
  bool append_log = false;  // a restarted child adds to its log
};

// Starts the child and returns its pid; throws std::runtime_error if fork fails. A child that
// cannot exec writes "cannot start BINARY" to its log and exits 127.
pid_t start_child(const ChildSpec& spec);
// The child's wait status once it has ended (reaping it), nothing while it runs.
[[nodiscard]] std::optional<int> reap_child(pid_t pid);
// The directory this process's executable is in (where armada finds its processes and scripts).
[[nodiscard]] std::string executable_dir();

// Runs a child to its end and returns its exit code (128 + signal if killed); its output goes
// to this process's stdout/stderr when log_path is empty.
int run_child_to_end(const ChildSpec& spec);

// "exited with code 3", "killed by signal 9 (Killed)".
[[nodiscard]] std::string describe_exit(int status);

}  // namespace armada::runtime
