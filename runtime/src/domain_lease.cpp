#include "armada/runtime/domain_lease.hpp"

#include <stdexcept>
#include <string>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace armada::runtime {

namespace {
constexpr int kFirstDomain = 1;
constexpr int kLastDomain = 230;  // Cyclone's port mapping allows ids up to about 232
}  // namespace

DomainLease::DomainLease(int first) {
  const int span = kLastDomain - kFirstDomain + 1;
  for (int i = 0; i < span; ++i) {
    const int id = kFirstDomain + ((first - kFirstDomain + i) % span + span) % span;
    const std::string path = "/tmp/armada-domain-" + std::to_string(id) + ".lock";
    const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
    if (fd < 0) continue;
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0) {
      domain_id_ = id;
      fd_ = fd;
      return;
    }
    ::close(fd);
  }
  throw std::runtime_error("every DDS domain id 1..230 is in use by another armada run on this host");
}

DomainLease::~DomainLease() {
  if (fd_ >= 0) ::close(fd_);
}

}  // namespace armada::runtime
