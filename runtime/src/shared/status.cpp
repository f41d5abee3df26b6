#include "armada/runtime/shared/status.hpp"

#include <algorithm>
#include <cstring>
#include <cerrno>
#include <csignal>
#include <random>

#include <unistd.h>

namespace armada::runtime {

namespace {
template <std::size_t N>
void copy_string(char (&dst)[N], const std::string& src) {
  const std::size_t n = std::min(src.size(), N - 1);
  std::memcpy(dst, src.data(), n);
  dst[n] = '\0';
}
std::string this_host() {
  char host[65] = {};
  ::gethostname(host, sizeof host - 1);
  return host;
}

bool local_process_gone(const armada_wire_Status& s) {
  static const std::string host = this_host();
  return host == s.host && s.pid > 0 && ::kill(s.pid, 0) != 0 && errno == ESRCH;
}
}  // namespace

Identity make_identity(std::uint32_t role, std::uint32_t arm_id, std::optional<std::uint64_t> nonce) {
  if (!nonce) {
    std::random_device rd;
    nonce = (static_cast<std::uint64_t>(rd()) << 32) ^ rd() ^ static_cast<std::uint64_t>(::getpid());
  }
  return Identity{role, arm_id, *nonce, dds::now_realtime_ns()};
}

const char* role_label(std::uint32_t role) {
  switch (role) {
    case armada_wire_ROLE_PLANT: return "plant";
    case armada_wire_ROLE_AGENT: return "agent";
    case armada_wire_ROLE_COORDINATOR: return "coordinator";
    case armada_wire_ROLE_RECORDER: return "recorder";
    default: return "unknown";
  }
}

const char* state_name(std::uint32_t state) {
  switch (state) {
    case armada_wire_STATE_STARTING: return "STARTING";
    case armada_wire_STATE_READY: return "READY";
    case armada_wire_STATE_RUNNING: return "RUNNING";
    case armada_wire_STATE_DONE: return "DONE";
    case armada_wire_STATE_FAILED: return "FAILED";
    default: return "UNKNOWN";
  }
}

std::string role_name(std::uint32_t role, std::uint32_t arm_id) {
  switch (role) {
    case armada_wire_ROLE_PLANT: return "plant";
    case armada_wire_ROLE_COORDINATOR: return "coordinator";
    case armada_wire_ROLE_RECORDER: return "recorder";
    case armada_wire_ROLE_AGENT: return "agent " + std::to_string(arm_id);
    default: return "unknown role " + std::to_string(role);
  }
}

StatusPublisher::StatusPublisher(const dds::Participant& participant,
                                 const dds::Topic<armada_wire_Status>& topic, Identity identity)
    : writer_(participant, topic, status_writer_qos(identity.role, identity.arm_id)), identity_(identity) {
  last_.role = identity.role;
  last_.arm_id = identity.arm_id;
  last_.nonce = identity.nonce;
  last_.started_ns = identity.started_ns;
  last_.pid = static_cast<std::int32_t>(::getpid());
  char host[65] = {};
  ::gethostname(host, sizeof host - 1);
  copy_string(last_.host, host);
}

bool StatusPublisher::publish(std::uint32_t state, std::uint64_t step, std::uint32_t revision,
                              const std::string& text) {
  last_.state = state;
  last_.step = step;
  last_.formation_revision = revision;
  copy_string(last_.text, text);
  last_.stamp_ns = dds::now_realtime_ns();
  last_sent_ = SteadyClock::now();
  return writer_.try_write(last_) >= 0;
}

void StatusPublisher::set_digests(const std::uint64_t* digests, std::size_t count, std::size_t first) {
  for (std::size_t i = 0; i < count && first + i < std::size(last_.scenario_digest); ++i) {
    last_.scenario_digest[first + i] = digests[i];
  }
}

void StatusPublisher::note(const std::string& text) {
  copy_string(last_.text, text);
  last_sent_ = {};  // goes out with the next heartbeat() call
}

void StatusPublisher::heartbeat() {
  if (SteadyClock::now() - last_sent_ < kHeartbeatPeriod) return;
  send_now();
}

void StatusPublisher::send_now() {
  last_.stamp_ns = dds::now_realtime_ns();
  last_sent_ = SteadyClock::now();
  (void)writer_.try_write(last_);
}

StatusBoard::StatusBoard(const dds::Participant& participant,
                         const dds::Topic<armada_wire_Status>& topic, const dds::Qos& qos)
    : reader_(participant, topic, qos) {}

void StatusBoard::attach_to(dds::WaitSet& waitset, dds_attach_t tag) {
  reader_.set_status_mask(DDS_DATA_AVAILABLE_STATUS);
  waitset.attach(reader_.handle(), tag);
}

bool StatusBoard::from_its_partition(const armada_wire_Status& s, dds_instance_handle_t writer) {
  auto known = writer_partition_.find(writer);
  if (known == writer_partition_.end()) {
    const std::optional<std::vector<std::string>> partitions = dds::matched_writer_partitions(reader_.handle(), writer);
    // A writer already gone when its last sample is taken (a process's DONE, then its exit) can
    // no longer be looked up: its sample is taken as it says, as before partitions existed.
    if (!partitions) return true;
    known = writer_partition_.emplace(writer, partitions->size() == 1 ? partitions->front() : std::string()).first;
  }
  return known->second == status_partition(s.role, s.arm_id);
}

void StatusBoard::poll() {
  const auto now = SteadyClock::now();
  (void)reader_.take_with([&](const armada_wire_Status& s, const dds_sample_info_t& info) {
    // A status counts only from its role's own partition: under DDS Security a process may
    // write only in its own, so an authenticated agent cannot claim to be the plant (or another
    // arm's agent) to a reader of every partition.
    if (!from_its_partition(s, info.publication_handle)) {
      ++rejected_;
      return;
    }
    PeerStatus& p = peers_[{s.role, s.arm_id, s.nonce}];
    p.status = s;
    p.heard = now;
  });
}

std::vector<PeerStatus> StatusBoard::present() const {
  const auto now = SteadyClock::now();
  std::vector<PeerStatus> out;
  for (const auto& [key, p] : peers_) {
    if (now - p.heard < kPresenceTimeout) out.push_back(p);
  }
  return out;
}

std::vector<std::uint32_t> StatusBoard::agents_not_ready(const std::vector<std::uint32_t>& ids) const {
  std::vector<std::uint32_t> missing;
  const std::vector<PeerStatus> live = present();
  for (std::uint32_t id : ids) {
    const bool ready = std::any_of(live.begin(), live.end(), [id](const PeerStatus& p) {
      return p.status.role == armada_wire_ROLE_AGENT && p.status.arm_id == id &&
             (p.status.state == armada_wire_STATE_READY || p.status.state == armada_wire_STATE_RUNNING);
    });
    if (!ready) missing.push_back(id);
  }
  return missing;
}

bool is_older_agent_with_same_id(const PeerStatus& p, const Identity& self, SteadyClock::time_point now) {
  const armada_wire_Status& s = p.status;
  if (s.role != armada_wire_ROLE_AGENT || s.arm_id != self.arm_id || s.nonce == self.nonce) return false;
  if (now - p.heard >= kPresenceTimeout) return false;
  if (s.state == armada_wire_STATE_DONE || s.state == armada_wire_STATE_FAILED) return false;
  // A supervisor may restart an agent before its predecessor's last heartbeat is 1.5 s old.
  // On this host the pid tells at once that it is gone — but only together with a few
  // heartbeats of silence, because a live agent in another PID namespace (a container
  // sharing the host name) has a pid this process cannot see. Elsewhere only silence tells.
  if (now - p.heard > 2 * kHeartbeatPeriod && local_process_gone(s)) return false;
  return s.started_ns < self.started_ns || (s.started_ns == self.started_ns && s.nonce < self.nonce);
}

const PeerStatus* StatusBoard::older_agent_with_same_id(const Identity& self) const {
  const auto now = SteadyClock::now();
  for (const auto& [key, p] : peers_) {
    if (is_older_agent_with_same_id(p, self, now)) return &p;
  }
  return nullptr;
}

const PeerStatus* StatusBoard::other_plant(const Identity& self) const {
  const auto now = SteadyClock::now();
  for (const auto& [key, p] : peers_) {
    const armada_wire_Status& s = p.status;
    if (s.role != armada_wire_ROLE_PLANT || s.nonce == self.nonce || now - p.heard >= kPresenceTimeout) continue;
    if (s.state == armada_wire_STATE_DONE || s.state == armada_wire_STATE_FAILED) continue;
    if (now - p.heard > 2 * kHeartbeatPeriod && local_process_gone(s)) continue;  // as for agents
    return &p;
  }
  return nullptr;
}

const PeerStatus* StatusBoard::plant() const {
  const PeerStatus* latest = nullptr;
  const auto now = SteadyClock::now();
  for (const auto& [key, p] : peers_) {
    if (p.status.role != armada_wire_ROLE_PLANT || now - p.heard >= kPresenceTimeout) continue;
    if (latest == nullptr || p.status.started_ns > latest->status.started_ns) latest = &p;
  }
  return latest;
}

namespace {
const PeerStatus* newest_present(const std::map<std::tuple<std::uint32_t, std::uint32_t, std::uint64_t>, PeerStatus>& peers,
                                 std::uint32_t role, std::uint32_t arm_id) {
  const PeerStatus* newest = nullptr;
  const auto now = SteadyClock::now();
  for (const auto& [key, p] : peers) {
    if (p.status.role != role || p.status.arm_id != arm_id || now - p.heard >= kPresenceTimeout) continue;
    if (newest == nullptr || p.status.started_ns > newest->status.started_ns) newest = &p;
  }
  return newest;
}
}  // namespace

const PeerStatus* StatusBoard::agent(std::uint32_t id) const { return newest_present(peers_, armada_wire_ROLE_AGENT, id); }

const PeerStatus* StatusBoard::coordinator() const { return newest_present(peers_, armada_wire_ROLE_COORDINATOR, 0); }

bool StatusBoard::recorder_ready() const {
  const std::vector<PeerStatus> live = present();
  return std::any_of(live.begin(), live.end(), [](const PeerStatus& p) {
    return p.status.role == armada_wire_ROLE_RECORDER &&
           (p.status.state == armada_wire_STATE_READY || p.status.state == armada_wire_STATE_RUNNING);
  });
}

bool StatusBoard::coordinator_ready() const {
  const std::vector<PeerStatus> live = present();
  return std::any_of(live.begin(), live.end(), [](const PeerStatus& p) {
    return p.status.role == armada_wire_ROLE_COORDINATOR &&
           (p.status.state == armada_wire_STATE_READY || p.status.state == armada_wire_STATE_RUNNING);
  });
}

}  // namespace armada::runtime
