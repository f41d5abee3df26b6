#include "armada/runtime/wire.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "armada/core/formation.hpp"
#include "armada/core/format.hpp"

namespace armada::runtime {


std::string state_topic(std::uint32_t arm_id) { return "armada_state_" + std::to_string(arm_id); }
std::string command_topic(std::uint32_t arm_id) { return "armada_command_" + std::to_string(arm_id); }
std::string ee_topic(std::uint32_t arm_id) { return "armada_ee_" + std::to_string(arm_id); }
std::string watch_topic(std::uint32_t arm_id) { return "armada_watch_" + std::to_string(arm_id); }

dds::Qos watch_qos() {
  dds::Qos q;
  q.best_effort().keep_last(1).volatile_();
  return q;
}

dds::Qos per_step_qos(Mode mode) {
  dds::Qos q;
  if (mode == Mode::kLockstep) {
    q.reliable(DDS_SECS(1)).keep_last(1).transient_local();
  } else {
    q.best_effort().keep_last(1).volatile_();
  }
  q.liveliness_automatic(kPerStepLease);
  return q;
}

dds::Qos per_step_reader_qos(Mode mode) {
  dds::Qos q = per_step_qos(mode);
  if (mode == Mode::kLockstep) {
    // KEEP_ALL: a burst of stray samples on an arm's instance cannot push the genuine one out
    // before it is taken (lockstep would wait for it forever). The limit bounds memory under a
    // flood; past it a reliable sample is refused and resent, never lost.
    q.keep_all().resource_limits(4096, 64, 1024);
  } else {
    q.keep_last(32);  // real time: a lost sample is superseded next tick; the watchdog covers more
  }
  return q;
}

dds::Qos formation_qos() {
  dds::Qos q;
  q.reliable(DDS_SECS(1)).keep_last(1).transient_local();
  return q;
}

dds::Qos formation_reader_qos() {
  dds::Qos q = formation_qos();
  // KEEP_ALL, as per_step_reader_qos: a stray writer's revision 1 is the same instance as the
  // coordinator's, and with KEEP_LAST 1 it replaced the coordinator's before it was taken (an
  // agent then never had the formation). The limit bounds memory under a flood; past it a
  // reliable sample is refused and resent, never lost.
  q.keep_all().resource_limits(4096, DDS_LENGTH_UNLIMITED, 64);
  return q;
}

dds::Qos status_writer_qos() {
  dds::Qos q;
  q.reliable(DDS_SECS(1)).keep_last(1).transient_local().liveliness_automatic(DDS_MSECS(1000));
  return q;
}

dds::Qos status_reader_qos() {
  dds::Qos q;
  q.reliable(DDS_SECS(1)).keep_last(16).transient_local().liveliness_automatic(DDS_MSECS(1000));
  q.partition("*");
  return q;
}

std::string status_partition(std::uint32_t role, std::uint32_t arm_id) {
  switch (role) {
    case armada_wire_ROLE_PLANT: return "armada-plant";
    case armada_wire_ROLE_AGENT: return "armada-agent-" + std::to_string(arm_id);
    case armada_wire_ROLE_COORDINATOR: return "armada-coordinator";
    case armada_wire_ROLE_RECORDER: return "armada-recorder";
    default: return "armada-role-" + std::to_string(role);
  }
}

dds::Qos status_writer_qos(std::uint32_t role, std::uint32_t arm_id) {
  dds::Qos q = status_writer_qos();
  q.partition(status_partition(role, arm_id));
  return q;
}

dds::Qos agent_status_reader_qos(std::uint32_t arm_id) {
  dds::Qos q = status_reader_qos();
  q.partitions({status_partition(armada_wire_ROLE_PLANT, 0), status_partition(armada_wire_ROLE_AGENT, arm_id)});
  return q;
}

WireRevision from_wire(const armada_wire_Formation& f) {
  WireRevision r;
  r.revision = f.revision;
  r.t_effective_s = f.t_effective_s;
  r.revisions_scheduled = f.revisions_scheduled;
  r.edges.reserve(f.edges._length);
  for (std::uint32_t i = 0; i < f.edges._length; ++i) {
    const armada_wire_FormationEdge& e = f.edges._buffer[i];
    r.edges.push_back({e.tail, e.head, e.distance_m});
  }
  return r;
}

bool all_finite(const double* values, int count) {
  for (int i = 0; i < count; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

std::optional<std::string> revision_problem(const WireRevision& r) {
  const std::string name = "formation revision " + std::to_string(r.revision);
  if (r.revision == 0) return name + ": revision numbers start at 1";
  if (!std::isfinite(r.t_effective_s) || r.t_effective_s < 0.0) {
    return name + ": t_effective_s is not a finite time >= 0";
  }
  if (r.edges.empty()) return name + ": has no edges";
  std::map<std::uint32_t, int> index;
  std::set<std::pair<std::uint32_t, std::uint32_t>> seen;
  for (const WireEdge& e : r.edges) {
    if (!std::isfinite(e.distance_m) || e.distance_m <= 0.0) {
      return name + ": edge (" + std::to_string(e.tail) + ", " + std::to_string(e.head) +
             ") has distance " + core::format_number(e.distance_m);
    }
    if (e.tail == e.head) return name + ": edge joins arm " + std::to_string(e.tail) + " to itself";
    if (!seen.insert({std::min(e.tail, e.head), std::max(e.tail, e.head)}).second) {
      return name + ": edge (" + std::to_string(e.tail) + ", " + std::to_string(e.head) + ") twice";
    }
    index.emplace(e.tail, static_cast<int>(index.size()));
    index.emplace(e.head, static_cast<int>(index.size()));
  }
  std::vector<core::Edge> edges;
  for (const WireEdge& e : r.edges) edges.push_back({index.at(e.tail), index.at(e.head), e.distance_m});
  if (!core::Formation(static_cast<int>(index.size()), edges).generically_rigid()) {
    return name + ": graph is not rigid";
  }
  return std::nullopt;
}

bool FormationBook::offer(const WireRevision& r, std::string* why_rejected) {
  if (const auto problem = revision_problem(r)) {
    if (why_rejected) *why_rejected = *problem;
    return false;
  }
  const auto same = std::find_if(revisions_.begin(), revisions_.end(),
                                 [&](const WireRevision& x) { return x.revision == r.revision; });
  if (same != revisions_.end()) {
    const bool identical = same->t_effective_s == r.t_effective_s && same->edges.size() == r.edges.size() &&
                           std::equal(r.edges.begin(), r.edges.end(), same->edges.begin(),
                                      [](const WireEdge& a, const WireEdge& b) {
                                        return a.tail == b.tail && a.head == b.head && a.distance_m == b.distance_m;
                                      });
    if (!identical) {
      if (why_rejected) {
        *why_rejected = "formation revision " + std::to_string(r.revision) +
                        ": differs from the accepted revision of that number (revisions are never rewritten)";
      }
      return false;
    }
    same->revisions_scheduled = std::max(same->revisions_scheduled, r.revisions_scheduled);
    return true;  // a restarted coordinator republishes what it published before
  } else {
    revisions_.push_back(r);
  }
  std::sort(revisions_.begin(), revisions_.end(),
            [](const WireRevision& a, const WireRevision& b) { return a.revision < b.revision; });
  return true;
}

const WireRevision* FormationBook::at(double t_s) const {
  const WireRevision* current = nullptr;
  for (const WireRevision& r : revisions_) {
    if (r.t_effective_s <= t_s) current = &r;
  }
  return current;
}

bool FormationBook::complete() const {
  if (revisions_.empty()) return false;
  const std::uint32_t expected = revisions_.back().revisions_scheduled;
  if (revisions_.size() < expected) return false;
  for (std::uint32_t i = 0; i < expected; ++i) {
    if (revisions_[i].revision != i + 1) return false;
  }
  return true;
}

}  // namespace armada::runtime
