// Whether a TCP server (the live view) could listen on an address and port, asked before it is
// started, so that a refusal names its cause: the address is empty or not one of this host's, or
// the port is taken. The view itself (cpp-httplib) says only that it could not bind.
#pragma once

#include <optional>
#include <string>

namespace armada::runtime {

// Nothing if a socket could bind `address`:`port` now (it is closed again at once; port 0 asks
// for any free port), else one line naming the problem and what to give instead. The server must
// set its sockets as this does: SO_REUSEADDR only (cpp-httplib's default adds SO_REUSEPORT,
// with which a second server would bind beside a running one).
[[nodiscard]] std::optional<std::string> tcp_listen_problem(const std::string& address, int port);
void reuse_address_only(int socket_fd);

}  // namespace armada::runtime
