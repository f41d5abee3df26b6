#include "armada/runtime/shared/domain_lease.hpp"

#include <fstream>
#include <stdexcept>
#include <string>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace armada::runtime {

namespace {
constexpr int kFirstDomain = 1;
// Cyclone DDS 0.10's defaults (Discovery/Ports: Base 7400, DomainGain 250), which armada's
// profiles keep.
constexpr int kPortBase = 7400;
constexpr int kDomainGain = 250;

struct PortRange {
  int low = 32768;  // the kernel's default when /proc does not say
  int high = 60999;
};

PortRange ephemeral_ports() {
  PortRange range;
  std::ifstream in("/proc/sys/net/ipv4/ip_local_port_range");
  int low = 0, high = 0;
  if (in >> low >> high && low > 0 && low <= high) range = {low, high};
  return range;
}

int first_port(int domain_id) { return kPortBase + kDomainGain * domain_id; }
int last_port(int domain_id) { return first_port(domain_id) + kDomainGain - 1; }
// The highest domain whose whole block lies below the range (100 for the kernel's default).
int highest_clear_below(const PortRange& range) { return (range.low - 1 - kPortBase - (kDomainGain - 1)) / kDomainGain; }

// The domain's lock; ".run": the one a run takes inside a lease its parent holds (so that of
// two runs a test starts on its own leased domain, the second is refused too).
std::string lock_path(int id, const char* kind = "") {
  return "/tmp/armada-domain-" + std::to_string(id) + kind + ".lock";
}

// Locks the file without waiting and writes this process's pid into it; -1 if held.
int try_lock(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
  if (fd < 0) return -1;
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd);
    return -1;
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) == 0) (void)!::pwrite(fd, pid.data(), pid.size(), 0);
  return fd;
}

long holder_pid(const std::string& path) {
  std::ifstream in(path);
  long pid = 0;
  return in >> pid ? pid : 0;
}

// "pid 1234 (armada run …)" from the lock file and /proc, as far as they tell.
std::string holder(const std::string& path) {
  const long pid = holder_pid(path);
  if (pid <= 0) return "another process";
  std::ifstream cmdline("/proc/" + std::to_string(pid) + "/cmdline");
  std::string command;
  for (std::string part; std::getline(cmdline, part, '\0') && command.size() < 80;) {
    const auto slash = command.empty() ? part.rfind('/') : std::string::npos;
    command += (command.empty() ? "" : " ") + (slash == std::string::npos ? part : part.substr(slash + 1));
  }
  return "pid " + std::to_string(pid) + (command.empty() ? "" : " (" + command + ")");
}
}  // namespace

DomainLease::DomainLease(int domain_id, Exactly) {
  if (domain_id < 0 || domain_id > kLastDomainId) {
    throw DomainInUse("DDS domain " + std::to_string(domain_id) + " is outside 0.." + std::to_string(kLastDomainId));
  }
  std::string path = lock_path(domain_id);
  fd_ = try_lock(path);
  // Held by the process that started this one (a test, a script): it leased the domain for this
  // run, which still takes the run lock inside it.
  if (fd_ < 0 && holder_pid(path) == static_cast<long>(::getppid())) {
    path = lock_path(domain_id, ".run");
    fd_ = try_lock(path);
  }
  if (fd_ < 0) {
    throw DomainInUse("DDS domain " + std::to_string(domain_id) + " is in use by another armada run on this host, " +
                      holder(path) + ": choose another --domain, or leave it out to get a free one");
  }
  domain_id_ = domain_id;
}

bool domain_ports_clear_of_ephemeral_range(int domain_id) {
  const PortRange ephemeral = ephemeral_ports();
  return last_port(domain_id) < ephemeral.low || first_port(domain_id) > ephemeral.high;
}

std::string domain_ports_conflict(int domain_id) {
  const PortRange ephemeral = ephemeral_ports();
  return "DDS domain " + std::to_string(domain_id) + "'s ports " + std::to_string(first_port(domain_id)) + "-" +
         std::to_string(last_port(domain_id)) + " lie in this host's ephemeral port range " +
         std::to_string(ephemeral.low) + "-" + std::to_string(ephemeral.high) +
         ": another program's socket may hold one, and a process then fails to start ('address in use')" +
         (highest_clear_below(ephemeral) >= kFirstDomain ? "; domains " + std::to_string(kFirstDomain) + "-" +
                                                               std::to_string(highest_clear_below(ephemeral)) + " avoid it"
                                                         : std::string());
}

DomainLease::DomainLease(int first) {
  const int span = kLastDomainId - kFirstDomain + 1;
  for (const bool clear : {true, false}) {  // a domain clear of the ephemeral ports first
    for (int i = 0; i < span; ++i) {
      const int id = kFirstDomain + ((first - kFirstDomain + i) % span + span) % span;
      if (domain_ports_clear_of_ephemeral_range(id) != clear) continue;
      if (const int fd = try_lock(lock_path(id)); fd >= 0) {
        domain_id_ = id;
        fd_ = fd;
        return;
      }
    }
  }
  throw std::runtime_error("every DDS domain id 1..230 is in use by another armada run on this host");
}

DomainLease::~DomainLease() {
  if (fd_ >= 0) ::close(fd_);
}

}  // namespace armada::runtime
