// A DDS domain id this host's other armada runs are not using: each run holds an flock on
// /tmp/armada-domain-<id>.lock for as long as it lives, so parallel runs (and parallel tests)
// never share a domain. The lock goes with the process, however it ends.
#pragma once

namespace armada::runtime {

class DomainLease {
 public:
  // Tries ids from `first` upwards (wrapping within [1, 230]); throws when all are taken.
  explicit DomainLease(int first);
  ~DomainLease();
  DomainLease(const DomainLease&) = delete;
  DomainLease& operator=(const DomainLease&) = delete;

  [[nodiscard]] int domain_id() const { return domain_id_; }

 private:
  int domain_id_ = -1;
  int fd_ = -1;
};

}  // namespace armada::runtime
