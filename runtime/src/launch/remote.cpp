#include "armada/runtime/launch/remote.hpp"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <arpa/inet.h>
#include <fcntl.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include "armada/io/exit_codes.hpp"

namespace armada::runtime {

namespace {

using Clock = std::chrono::steady_clock;

double realtime_s() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

int signal_of_letter(char letter) {
  switch (letter) {
    case 'T': return SIGTERM;
    case 'I': return SIGINT;
    case 'K': return SIGKILL;
    case 'S': return SIGSTOP;
    case 'C': return SIGCONT;
    default: return 0;
  }
}

[[noreturn]] void tether_usage(const std::string& problem) {
  std::fprintf(stderr,
               "armada tether: error: %s\n"
               "usage: armada tether [--grace S] [--cd DIR] [--env NAME=VALUE]... -- PROGRAM [ARG...]\n"
               "(started by armada run --hosts over ssh; not meant to be run by hand)\n",
               problem.c_str());
  std::exit(kExitBadInput);
}

std::string host_name() {
  char name[256] = {};
  if (::gethostname(name, sizeof name - 1) != 0) return "?";
  return name;
}

}  // namespace

char tether_letter(int sig) {
  switch (sig) {
    case SIGTERM: return 'T';
    case SIGINT: return 'I';
    case SIGKILL: return 'K';
    case SIGSTOP: return 'S';
    case SIGCONT: return 'C';
    default: return '\0';
  }
}

namespace {

struct TetherArgs {
  double grace_s = kTetherGraceS;
  std::string cd;
  std::vector<std::string> env;
  std::vector<char*> child_argv;  // the program and its arguments, null-terminated
};

TetherArgs parse_tether_args(int argc, char** argv) {
  TetherArgs args;
  int i = 0;
  for (; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--") {
      ++i;
      break;
    }
    if (i + 1 >= argc) tether_usage(a + " needs a value, or '--' is missing");
    if (a == "--grace") {
      char* end = nullptr;
      args.grace_s = std::strtod(argv[++i], &end);
      if (end == argv[i] || *end != '\0' || !(args.grace_s >= 0 && args.grace_s <= 600)) tether_usage("--grace takes 0 to 600 s");
    } else if (a == "--cd") {
      args.cd = argv[++i];
    } else if (a == "--env") {
      args.env.emplace_back(argv[++i]);
      if (args.env.back().find('=') == std::string::npos) tether_usage("--env takes NAME=VALUE");
    } else {
      tether_usage("unknown option '" + a + "'");
    }
  }
  if (i >= argc) tether_usage("no program given");
  args.child_argv.assign(argv + i, argv + argc);
  args.child_argv.push_back(nullptr);
  return args;
}

// The program started, or the exit code tether ends with when it could not be (said on stderr).
struct Started {
  std::optional<pid_t> pid;
  int exit_code = 0;
};

// Starts the program in a process group of its own, tied to this one's life.
Started start_tethered(const TetherArgs& args) {
  const std::string program = args.child_argv.front();
  const int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  // Closed by a successful exec, or carrying its errno: tether knows which before it says anything.
  int exec_report[2];
  if (::pipe2(exec_report, O_CLOEXEC) != 0) {
    std::fprintf(stderr, "armada tether: error: pipe: %s\n", std::strerror(errno));
    return {.pid = std::nullopt, .exit_code = kExitRuntime};
  }
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) {
    std::fprintf(stderr, "armada tether: error: fork: %s\n", std::strerror(errno));
    return {.pid = std::nullopt, .exit_code = kExitRuntime};
  }
  if (pid == 0) {
    ::close(exec_report[0]);
    ::setpgid(0, 0);
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // tether killed outright: nothing of its may stay
    if (::getppid() != parent) ::_exit(127);
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::signal(SIGPIPE, SIG_DFL);
    if (null_fd >= 0) ::dup2(null_fd, STDIN_FILENO);
    for (const std::string& e : args.env) ::putenv(const_cast<char*>(e.c_str()));
    int error = 0;
    if (!args.cd.empty() && ::chdir(args.cd.c_str()) != 0) {
      error = errno;
    } else {
      ::execv(program.c_str(), args.child_argv.data());
      error = errno;
    }
    (void)!::write(exec_report[1], &error, sizeof error);
    ::_exit(127);
  }
  ::close(exec_report[1]);
  ::setpgid(pid, pid);  // also here: either call may come first
  int exec_error = 0;
  ssize_t reported = 0;
  do {
    reported = ::read(exec_report[0], &exec_error, sizeof exec_error);
  } while (reported < 0 && errno == EINTR);
  ::close(exec_report[0]);
  if (reported == static_cast<ssize_t>(sizeof exec_error)) {
    ::waitpid(pid, nullptr, 0);
    std::fprintf(stderr, "armada tether: error: cannot start %s%s: %s\n", program.c_str(),
                 args.cd.empty() ? "" : (" in " + args.cd).c_str(), std::strerror(exec_error));
    return {.pid = std::nullopt, .exit_code = 127};
  }
  std::fprintf(stderr, "armada tether: %s runs as pid %d on %s\n", program.c_str(), pid, host_name().c_str());
  return {.pid = pid, .exit_code = 0};
}

// Until the process ends: signals (SIGTERM, SIGINT, SIGHUP) and the channel's end begin its
// end (SIGTERM to its group, SIGKILL after the grace); the channel's letters are signals to it.
int follow_tethered(pid_t pid, const std::string& program, double grace_s, int signals) {
  std::optional<Clock::time_point> kill_at;  // SIGKILL to the group then, once ending began
  bool channel_open = true;
  const auto end_group = [&](const char* why) {
    if (kill_at) return;
    std::fprintf(stderr, "armada tether: %s: SIGTERM to %s, SIGKILL after %.1f s\n", why, program.c_str(), grace_s);
    ::kill(-pid, SIGTERM);
    kill_at = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(grace_s));
  };
  for (;;) {
    int status = 0;
    if (const pid_t r = ::waitpid(pid, &status, WNOHANG); r == pid) {
      ::kill(-pid, SIGKILL);  // whatever it left in its group
      if (WIFEXITED(status)) return WEXITSTATUS(status);
      const int sig = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
      std::fprintf(stderr, "armada tether: %s (pid %d) killed by signal %d (%s)\n", program.c_str(), pid, sig,
                   strsignal(sig));
      return 128 + sig;
    }
    pollfd fds[2] = {{.fd = signals, .events = POLLIN, .revents = 0},
                     {.fd = channel_open ? STDIN_FILENO : -1, .events = POLLIN, .revents = 0}};
    int timeout_ms = -1;
    if (kill_at) {
      timeout_ms = static_cast<int>(std::max<long>(
          0, std::chrono::duration_cast<std::chrono::milliseconds>(*kill_at - Clock::now()).count() + 1));
    }
    const int n = ::poll(fds, 2, timeout_ms);
    if (n < 0 && errno != EINTR) return kExitRuntime;
    if (kill_at && Clock::now() >= *kill_at) {
      ::kill(-pid, SIGKILL);
      kill_at = Clock::now() + std::chrono::hours(1);  // once
    }
    if (fds[0].revents & POLLIN) {
      signalfd_siginfo info{};
      if (::read(signals, &info, sizeof info) == sizeof info && info.ssi_signo != SIGCHLD) {
        end_group(strsignal(static_cast<int>(info.ssi_signo)));
      }
    }
    if (channel_open && (fds[1].revents & (POLLIN | POLLHUP | POLLERR))) {
      char buf[64];
      const ssize_t got = ::read(STDIN_FILENO, buf, sizeof buf);
      if (got <= 0) {
        channel_open = false;
        end_group("the launcher's connection ended");
      } else {
        for (ssize_t k = 0; k < got; ++k) {
          if (const int sig = signal_of_letter(buf[k]); sig != 0) ::kill(-pid, sig);
        }
      }
    }
  }
}

}  // namespace

int tether_main(int argc, char** argv) {
  const TetherArgs args = parse_tether_args(argc, argv);
  // Everything arrives through one poll: the channel (stdin) and these signals.
  sigset_t handled;
  sigemptyset(&handled);
  for (const int sig : {SIGCHLD, SIGTERM, SIGINT, SIGHUP}) sigaddset(&handled, sig);
  ::sigprocmask(SIG_BLOCK, &handled, nullptr);
  ::signal(SIGPIPE, SIG_IGN);  // a lost channel must not end tether before its process
  const int signals = ::signalfd(-1, &handled, SFD_CLOEXEC);
  if (signals < 0) {
    std::fprintf(stderr, "armada tether: error: signalfd: %s\n", std::strerror(errno));
    return kExitRuntime;
  }
  const Started started = start_tethered(args);
  if (!started.pid) return started.exit_code;
  return follow_tethered(*started.pid, args.child_argv.front(), args.grace_s, signals);
}

int clock_echo_main() {
  ::signal(SIGPIPE, SIG_IGN);
  std::string line;
  char c = 0;
  while (::read(STDIN_FILENO, &c, 1) == 1) {
    if (c != '\n') continue;
    timespec ts{};
    ::clock_gettime(CLOCK_REALTIME, &ts);
    char out[64];
    const int n = std::snprintf(out, sizeof out, "%lld.%09ld\n", static_cast<long long>(ts.tv_sec), ts.tv_nsec);
    if (::write(STDOUT_FILENO, out, static_cast<std::size_t>(n)) != n) return kExitRuntime;
  }
  return kExitOk;
}

std::string shell_quote(std::string_view word) {
  if (!word.empty() && std::all_of(word.begin(), word.end(), [](char c) {
        return std::isalnum(static_cast<unsigned char>(c)) || std::strchr("/._-=:,+@%", c) != nullptr;
      })) {
    return std::string(word);
  }
  std::string out = "'";
  for (const char c : word) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

std::string shell_command(const std::vector<std::string>& argv) {
  std::string out;
  for (const std::string& a : argv) out += (out.empty() ? "" : " ") + shell_quote(a);
  return out;
}

const std::string& ssh_binary() {
  static const std::string path = find_on_path("ssh");
  if (path.empty()) throw BadInput("no ssh client on this host's PATH (install openssh-client)");
  return path;
}

namespace {
// Never a password prompt; a dead connection ends within about 6 s.
constexpr std::array kSessionOptions = {"BatchMode=yes", "ServerAliveInterval=2", "ServerAliveCountMax=3", "ConnectTimeout=10"};
}  // namespace

namespace {
// The host's options, the multiplexing, the session options: what every ssh to it starts with.
std::vector<std::string> ssh_options(const io::HostEntry& host, const Multiplex& mux) {
  std::vector<std::string> args = host.ssh_options;
  if (!mux.control_dir.empty()) {
    args.insert(args.end(), {"-o", "ControlPath=" + mux.control_dir + "/%C", "-o",
                             mux.open_master ? "ControlMaster=auto" : "ControlMaster=no"});
    if (mux.open_master) args.insert(args.end(), {"-o", "ControlPersist=15"});
  }
  for (const char* option : kSessionOptions) args.insert(args.end(), {"-o", option});
  return args;
}
}  // namespace

std::vector<std::string> ssh_arguments(const io::HostEntry& host, const std::string& command, const Multiplex& mux) {
  std::vector<std::string> args = ssh_options(host, mux);
  args.insert(args.end(), {"-T", "--", host.ssh, command});
  return args;
}

std::string ssh_login_command(const io::HostEntry& host, const Multiplex& mux) {
  std::vector<std::string> words = ssh_options(host, mux);
  words.insert(words.begin(), ssh_binary());
  return shell_command(words);
}

std::vector<RemoteResult> run_on_hosts(const std::vector<RemoteCommand>& commands, std::chrono::seconds timeout,
                                       const std::string& scratch_dir, const sigset_t& interrupt, int* interrupted,
                                       const std::string& control_dir) {
  *interrupted = 0;
  struct Running {
    pid_t pid = -1;
    std::string log;
    bool done = false;
    int status = 0;
  };
  std::vector<Running> running(commands.size());
  for (std::size_t i = 0; i < commands.size(); ++i) {
    const RemoteCommand& c = commands[i];
    running[i].log = scratch_dir + "/" + c.host->name + "-" + std::to_string(i) + ".out";
    ChildSpec spec{.binary = ssh_binary(),
                   .args = ssh_arguments(*c.host, c.command, {.control_dir = control_dir, .open_master = c.open_master}),
                   .env = {},
                   .log_path = running[i].log,
                   .append_log = false,
                   .stdin_path = c.stdin_path.empty() ? "/dev/null" : c.stdin_path,
                   .control_socket = false,
                   .stdout_path = c.stdout_path,
                   .own_process_group = false};
    running[i].pid = start_child(spec);
  }
  const auto deadline = Clock::now() + timeout;
  const auto all_done = [&] { return std::all_of(running.begin(), running.end(), [](const Running& r) { return r.done; }); };
  while (!all_done()) {
    for (Running& r : running) {
      if (!r.done && ::waitpid(r.pid, &r.status, WNOHANG) == r.pid) r.done = true;
    }
    if (all_done()) break;
    const bool late = Clock::now() >= deadline;
    timespec ts{.tv_sec = 0, .tv_nsec = 20'000'000};
    const int sig = late ? 0 : ::sigtimedwait(&interrupt, nullptr, &ts);
    if (late || (sig > 0 && sig != SIGCHLD)) {
      if (sig > 0) *interrupted = sig;
      for (Running& r : running) {
        if (r.done) continue;
        ::kill(r.pid, SIGKILL);
        ::waitpid(r.pid, &r.status, 0);
        r.done = true;
        r.status = -1;
      }
    }
  }
  std::vector<RemoteResult> results;
  for (const Running& r : running) {
    std::ifstream in(r.log);
    std::stringstream text;
    text << in.rdbuf();
    std::remove(r.log.c_str());
    results.push_back({.exit_code = r.status < 0 ? -1 : WIFEXITED(r.status) ? WEXITSTATUS(r.status) : 128 + WTERMSIG(r.status),
                       .output = text.str()});
  }
  return results;
}

std::string ssh_failure(const io::HostEntry& host, const RemoteResult& result) {
  const std::string who = "host " + host.name + " (ssh " + host.ssh + ")";
  if (result.exit_code == -1) {
    return who + ": no answer over ssh in time; check that it is up and reachable from here";
  }
  std::string said;
  std::stringstream lines(result.output);
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line.rfind("armada-check:", 0) == 0) continue;
    said += (said.empty() ? "" : "; ") + line;
  }
  if (said.size() > 300) said = said.substr(0, 300) + "…";
  const auto has = [&](const char* text) { return result.output.find(text) != std::string::npos; };
  if (has("Permission denied")) {
    return who + ": ssh refused the login (" + said +
           "); authorize your key there (ssh-copy-id) or give ssh_option [\"-i\", \"KEY\"]: armada runs ssh in batch "
           "mode, never with a password prompt";
  }
  if (has("Host key verification failed") || has("REMOTE HOST IDENTIFICATION HAS CHANGED")) {
    return who + ": its host key is not known or has changed (" + said +
           "); connect once by hand to check and accept it (ssh " + host.ssh + "), or fix known_hosts";
  }
  if (has("Could not resolve hostname")) return who + ": the name does not resolve (" + said + "); fix ssh in the hosts file";
  if (has("Connection refused") || has("No route to host") || has("timed out") || has("Network is unreachable")) {
    return who + ": cannot be reached by ssh (" + said + "); check the address and that sshd runs there";
  }
  return who + ": ssh failed with code " + std::to_string(result.exit_code) + (said.empty() ? "" : " (" + said + ")");
}

void close_master(const io::HostEntry& host, const std::string& control_dir) {
  std::vector<std::string> args = host.ssh_options;
  args.insert(args.end(), {"-o", "ControlPath=" + control_dir + "/%C", "-o", "BatchMode=yes", "-O", "exit", "--", host.ssh});
  ChildSpec spec{.binary = ssh_binary(), .args = args, .env = {}, .log_path = "/dev/null", .append_log = true,
                 .stdin_path = "/dev/null", .control_socket = false, .stdout_path = {},
                 .own_process_group = false};
  (void)run_child_to_end(spec);
}

std::optional<ClockOffset> measure_clock(const io::HostEntry& host, const std::string& armada_binary, int samples,
                                         std::chrono::seconds timeout, const std::string& control_dir) {
  int pair[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, pair) != 0) return std::nullopt;
  std::vector<std::string> args =
      ssh_arguments(host, shell_command({armada_binary, "clock-echo"}), {.control_dir = control_dir, .open_master = false});
  args.insert(args.begin(), ssh_binary());
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const int null_fd = ::open("/dev/null", O_WRONLY | O_CLOEXEC);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(pair[0]);
    ::close(pair[1]);
    if (null_fd >= 0) ::close(null_fd);
    return std::nullopt;
  }
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::dup2(pair[1], STDIN_FILENO);
    ::dup2(pair[1], STDOUT_FILENO);
    if (null_fd >= 0) ::dup2(null_fd, STDERR_FILENO);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  ::close(pair[1]);
  if (null_fd >= 0) ::close(null_fd);
  const int fd = pair[0];
  const auto deadline = Clock::now() + timeout;
  std::optional<ClockOffset> best;
  std::string pending;
  for (int k = 0; k < samples && Clock::now() < deadline; ++k) {
    const double sent = realtime_s();
    if (::send(fd, "\n", 1, MSG_NOSIGNAL) != 1) break;
    std::optional<double> remote;
    while (!remote && Clock::now() < deadline) {
      pollfd p{.fd = fd, .events = POLLIN, .revents = 0};
      const int left = static_cast<int>(
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count() + 1);
      if (::poll(&p, 1, left) <= 0) break;
      char buf[128];
      const ssize_t got = ::read(fd, buf, sizeof buf);
      if (got <= 0) break;
      pending.append(buf, static_cast<std::size_t>(got));
      if (const std::size_t nl = pending.find('\n'); nl != std::string::npos) {
        remote = std::strtod(pending.substr(0, nl).c_str(), nullptr);
        pending.erase(0, nl + 1);
      }
    }
    const double received = realtime_s();
    if (!remote) break;
    const ClockOffset sample{.offset_s = *remote - 0.5 * (sent + received), .round_trip_s = received - sent};
    if (!best || sample.round_trip_s < best->round_trip_s) best = sample;
  }
  ::close(fd);  // clock-echo ends on its input's end, and ssh with it
  const auto wait_until = Clock::now() + std::chrono::seconds(2);
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) != pid) {
    if (Clock::now() >= wait_until) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      break;
    }
    ::usleep(10'000);
  }
  return best;
}

std::string hosts_profile(const io::HostsFile& hosts, const io::HostEntry& self, int max_index) {
  std::string peers;
  for (const io::HostEntry& h : hosts.hosts) peers += "        <Peer address=\"" + h.address + "\"/>\n";
  return "<!-- armada run --hosts: the Cyclone DDS profile of host '" + self.name + "' (" + self.address +
         "), written for this run from " + hosts.path +
         ".\n"
         "     DDS on this address only, no multicast: participants find each other by unicast discovery to\n"
         "     every host's address, at participant indices 0 .. MaxAutoParticipantIndex - 1 (Cyclone DDS 0.10.2\n"
         "     hands out exactly that many; docs/multi-host.md). -->\n"
         "<CycloneDDS xmlns=\"https://cdds.io/config\">\n"
         "  <Domain id=\"any\">\n"
         "    <Internal>\n"
         "      <WriterLingerDuration>200 ms</WriterLingerDuration>\n"
         "    </Internal>\n"
         "    <General>\n"
         "      <Interfaces>\n"
         "        <NetworkInterface address=\"" + self.address + "\"/>\n"
         "      </Interfaces>\n"
         "      <AllowMulticast>false</AllowMulticast>\n"
         "    </General>\n"
         "    <Discovery>\n"
         "      <ParticipantIndex>auto</ParticipantIndex>\n"
         "      <MaxAutoParticipantIndex>" + std::to_string(max_index) + "</MaxAutoParticipantIndex>\n"
         "      <Peers>\n" + peers +
         "      </Peers>\n"
         "    </Discovery>\n"
         "  </Domain>\n"
         "</CycloneDDS>\n";
}

std::vector<std::string> local_addresses() {
  std::vector<std::string> out;
  ifaddrs* list = nullptr;
  if (::getifaddrs(&list) != 0) return out;
  for (const ifaddrs* a = list; a != nullptr; a = a->ifa_next) {
    if (a->ifa_addr == nullptr || a->ifa_addr->sa_family != AF_INET) continue;
    char text[INET_ADDRSTRLEN] = {};
    const auto* in = reinterpret_cast<const sockaddr_in*>(a->ifa_addr);
    if (::inet_ntop(AF_INET, &in->sin_addr, text, sizeof text) != nullptr) out.emplace_back(text);
  }
  ::freeifaddrs(list);
  return out;
}

}  // namespace armada::runtime
