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
  // Standard input: this process's own (empty), or a file. A child with a control socket reads
  // one end of a socket pair instead, whose other end start_child hands back: an ssh to another
  // host, whose remote side (armada tether) takes a letter on it as a signal and its end as
  // "the launcher is gone".
  std::string stdin_path;
  bool control_socket = false;
  std::string stdout_path;  // standard output apart from the log (a tar stream); empty: the log
  // A process group of its own: a terminal's Ctrl-C (SIGINT to the foreground group) then reaches
  // only the launcher, which stops its children once, in order, instead of each child taking the
  // terminal's signal and then the launcher's SIGTERM as a second, "exit now" one. Standard input
  // is then /dev/null (a background group reading the terminal would be stopped).
  bool own_process_group = false;
};

// Starts the child and returns its pid; throws std::runtime_error if fork or a socket pair
// fails. A child that cannot exec writes "cannot start BINARY" to its log and exits 127. With
// spec.control_socket, *control_fd is the launcher's end (close-on-exec), else -1.
pid_t start_child(const ChildSpec& spec, int* control_fd = nullptr);
// The child's wait status once it has ended (reaping it), nothing while it runs.
[[nodiscard]] std::optional<int> reap_child(pid_t pid);
// The first executable `name` in $PATH's directories (an empty PATH: /usr/bin:/bin), or empty.
[[nodiscard]] std::string find_on_path(const std::string& name);
// The directory this process's executable is in (where armada finds its processes and scripts).
[[nodiscard]] std::string executable_dir();

// Runs a child to its end and returns its exit code (128 + signal if killed); its output goes
// to this process's stdout/stderr when log_path is empty.
int run_child_to_end(const ChildSpec& spec);

// "exited with code 3", "killed by signal 9 (Killed)".
[[nodiscard]] std::string describe_exit(int status);

}  // namespace armada::runtime
