#include "armada/runtime/launch/child_process.hpp"

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include <fcntl.h>
#include <sched.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;  // POSIX: the process environment, copied for each child

namespace armada::runtime {

pid_t start_child(const ChildSpec& spec, int* control_fd) {
  if (control_fd != nullptr) *control_fd = -1;
  int pair[2] = {-1, -1};
  if (spec.control_socket && ::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, pair) != 0) {
    throw std::runtime_error("socketpair failed: " + std::string(std::strerror(errno)));
  }
  std::vector<std::string> args = spec.args;
  args.insert(args.begin(), spec.binary);
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_strings;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry(*e);
    const std::string name = entry.substr(0, entry.find('='));
    const bool replaced = std::any_of(spec.env.begin(), spec.env.end(), [&](const std::string& x) {
      return x.compare(0, name.size() + 1, name + "=") == 0;
    });
    if (!replaced) env_strings.push_back(entry);
  }
  env_strings.insert(env_strings.end(), spec.env.begin(), spec.env.end());
  std::vector<char*> envp;
  for (std::string& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  const std::string exec_failed = "cannot start " + spec.binary + "\n";
  const int flags = O_WRONLY | O_CREAT | O_CLOEXEC | (spec.append_log ? O_APPEND : O_TRUNC);
  const pid_t parent = ::getpid();
  const int inherited_policy = ::sched_getscheduler(0);  // the forking thread's, which the child gets
  const pid_t pid = ::fork();
  if (pid < 0) {
    if (spec.control_socket) {
      ::close(pair[0]);
      ::close(pair[1]);
    }
    throw std::runtime_error("fork failed: " + std::string(std::strerror(errno)));
  }
  if (pid == 0) {
    if (spec.own_process_group) ::setpgid(0, 0);
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);  // die with the launcher, whatever kills it
    if (::getppid() != parent) ::_exit(127);
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    // A child of a launcher at a real-time policy starts at normal scheduling and takes its own
    // (--rt-priority): the coordinator, recorder and view must not inherit SCHED_FIFO. Any other
    // policy (a user's SCHED_BATCH or SCHED_IDLE) is passed on as it is.
    if (inherited_policy == SCHED_FIFO || inherited_policy == SCHED_RR) {
      const sched_param normal{};
      ::sched_setscheduler(0, SCHED_OTHER, &normal);
    }
    const int fd = spec.log_path.empty() ? -1 : ::open(spec.log_path.c_str(), flags, 0644);
    if (fd >= 0) {
      ::dup2(fd, STDOUT_FILENO);
      ::dup2(fd, STDERR_FILENO);
    }
    if (!spec.stdout_path.empty()) {
      const int out = ::open(spec.stdout_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
      if (out < 0) ::_exit(127);
      ::dup2(out, STDOUT_FILENO);
    }
    if (spec.control_socket) {
      ::dup2(pair[1], STDIN_FILENO);  // dup2 clears close-on-exec on the copy
    } else if (!spec.stdin_path.empty() || spec.own_process_group) {
      const int in = ::open(spec.stdin_path.empty() ? "/dev/null" : spec.stdin_path.c_str(), O_RDONLY | O_CLOEXEC);
      if (in < 0) ::_exit(127);
      ::dup2(in, STDIN_FILENO);
    }
    ::execve(spec.binary.c_str(), argv.data(), envp.data());
    (void)!::write(STDERR_FILENO, exec_failed.data(), exec_failed.size());
    ::_exit(127);
  }
  if (spec.control_socket) {
    ::close(pair[1]);
    if (control_fd != nullptr) {
      *control_fd = pair[0];
    } else {
      ::close(pair[0]);
    }
  }
  return pid;
}

std::optional<int> reap_child(pid_t pid) {
  int status = 0;
  if (::waitpid(pid, &status, WNOHANG) == pid) return status;
  return std::nullopt;
}

std::string find_on_path(const std::string& name) {
  const char* env_path = std::getenv("PATH");
  std::stringstream dirs(env_path != nullptr && *env_path != '\0' ? env_path : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const std::string candidate = (dir.empty() ? "." : dir) + "/" + name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return {};
}

std::string executable_dir() {
  char buf[4096];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) throw std::runtime_error("cannot find the armada executable's directory");
  buf[n] = '\0';
  const std::string path(buf);
  return path.substr(0, path.rfind('/'));
}

int run_child_to_end(const ChildSpec& spec) {
  const pid_t pid = start_child(spec);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw std::runtime_error("waitpid failed: " + std::string(std::strerror(errno)));
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

std::string describe_exit(int status) {
  if (WIFEXITED(status)) return "exited with code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    return std::string("killed by signal ") + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
  }
  return "ended with status " + std::to_string(status);
}

}  // namespace armada::runtime
