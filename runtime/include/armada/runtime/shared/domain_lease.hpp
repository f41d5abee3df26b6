// A DDS domain id this host's other armada runs are not using: each run holds an flock on
// /tmp/armada-domain-<id>.lock for as long as it lives, so parallel runs (and parallel tests)
// never share a domain. The lock goes with the process, however it ends. The holder's pid is in
// the file, so a refusal can name it.
#pragma once

#include <string>

#include "armada/io/exit_codes.hpp"

namespace armada::runtime {

inline constexpr int kLastDomainId = 230;  // Cyclone's port mapping allows ids up to about 232

// Cyclone DDS's default port mapping gives domain d the UDP ports 7400 + 250·d + [0, 250)
// (discovery and data, multicast and unicast, every participant index). Where that block lies
// inside the kernel's ephemeral range (net.ipv4.ip_local_port_range, 32768-60999 by default:
// domains 102-214), any program's outgoing socket may hold one of those ports, and a process of
// the run then cannot start ("failed to bind to ANY:42151: address in use", domain 139, in CI
// beside a parallel test). True when the block is clear of this host's range.
[[nodiscard]] bool domain_ports_clear_of_ephemeral_range(int domain_id);
// "ports 42150-42399 lie in this host's ephemeral range 32768-60999" for a warning.
[[nodiscard]] std::string domain_ports_conflict(int domain_id);

// Exit 2: the operator chooses another domain, or ends the runs holding them.
class DomainInUse : public BadInput {
 public:
  using BadInput::BadInput;
};

class DomainLease {
 public:
  // Tries ids from `first` upwards (wrapping within [1, 230]), first those whose ports are clear of
  // the ephemeral range, then the others; throws when all are taken.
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
