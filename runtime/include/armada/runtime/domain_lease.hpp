// A DDS domain id this host's other armada runs are not using: each run holds an flock on
// /tmp/armada-domain-<id>.lock for as long as it lives, so parallel runs (and parallel tests)
// never share a domain. The lock goes with the process, however it ends. The holder's pid is in
// the file, so a refusal can name it.
#pragma once

#include "armada/io/exit_codes.hpp"

namespace armada::runtime {

inline constexpr int kLastDomainId = 230;  // Cyclone's port mapping allows ids up to about 232

// Exit 2: the operator chooses another domain, or ends the runs holding them.
class DomainInUse : public BadInput {
 public:
  using BadInput::BadInput;
};

class DomainLease {
 public:
  // Tries ids from `first` upwards (wrapping within [1, 230]); throws when all are taken.
  explicit DomainLease(int first);
  // Exactly this id (an explicit --domain); throws DomainInUse naming the holder if another
  // process holds it — unless that is this process's parent, which leased it for this run.
  struct Exactly {};
  DomainLease(int domain_id, Exactly);
  ~DomainLease();
  DomainLease(const DomainLease&) = delete;
  DomainLease& operator=(const DomainLease&) = delete;

  [[nodiscard]] int domain_id() const { return domain_id_; }

 private:
  int domain_id_ = -1;
  int fd_ = -1;
};

}  // namespace armada::runtime
