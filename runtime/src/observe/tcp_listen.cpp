#include "armada/runtime/observe/tcp_listen.hpp"

#include <cerrno>
#include <cstring>

#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

namespace armada::runtime {

void reuse_address_only(int socket_fd) {
  const int yes = 1;
  (void)::setsockopt(socket_fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
}

std::optional<std::string> tcp_listen_problem(const std::string& address, int port) {
  // An empty host is the wildcard for the server library: every interface, which must be asked
  // for by name (0.0.0.0), never reached by leaving the option blank.
  if (address.empty()) return "--bind is empty: give an address, e.g. 127.0.0.1 (0.0.0.0 for every interface)";
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE;
  // Digits and dots are a numeric address, right or wrong: never a name to look up over DNS.
  if (address.find_first_not_of("0123456789.") == std::string::npos) hints.ai_flags |= AI_NUMERICHOST;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int rc = ::getaddrinfo(address.c_str(), service.c_str(), &hints, &found); rc != 0 || found == nullptr) {
    return "--bind " + address + " is not an address: " + ::gai_strerror(rc);
  }
  // As the server does: every address the name gives, the first that binds serves; each with
  // SO_REUSEADDR alone (the view sets its socket so), which binds over connections of an earlier
  // server in TIME_WAIT but not beside a server listening now.
  int error = 0;
  bool bound = false;
  for (const addrinfo* candidate = found; candidate != nullptr && !bound; candidate = candidate->ai_next) {
    const int fd = ::socket(candidate->ai_family, candidate->ai_socktype | SOCK_CLOEXEC, candidate->ai_protocol);
    if (fd < 0) {
      if (error == 0) error = errno;
      continue;
    }
    const int yes = 1;
    (void)::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    if (::bind(fd, candidate->ai_addr, candidate->ai_addrlen) == 0) {
      bound = true;
    } else if (error == 0) {
      error = errno;
    }
    ::close(fd);
  }
  ::freeaddrinfo(found);
  if (bound) return std::nullopt;
  if (error == EADDRINUSE) {
    return "port " + service + " on " + address + " is in use: choose another";
  }
  if (error == EADDRNOTAVAIL) return "--bind " + address + " is not an address of this host";
  if (error == EACCES) return "port " + service + " on " + address + " needs privileges: choose one above 1023";
  return "cannot listen on " + address + ":" + service + ": " + std::strerror(error);
}

}  // namespace armada::runtime
