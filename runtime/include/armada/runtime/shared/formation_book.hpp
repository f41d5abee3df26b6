// The formation as it travels and as a process keeps it: revisions of edges between arm ids, the
// check each received revision passes, and the book of accepted ones. Nothing here needs DDS.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace armada::runtime {

// A formation revision as it travels: edges between arm ids.
struct WireEdge {
  std::uint32_t tail = 0;
  std::uint32_t head = 0;
  double distance_m = 0.0;
};

struct WireRevision {
  std::uint32_t revision = 0;
  double t_effective_s = 0.0;
  std::uint32_t revisions_scheduled = 0;
  std::vector<WireEdge> edges;
};

// Why a revision must not be used, or nothing: non-finite or non-positive distances, self or
// duplicate edges, a graph that is not rigid.
[[nodiscard]] std::optional<std::string> revision_problem(const WireRevision& r);

// The revisions a process has accepted, by number.
class FormationBook {
 public:
  // Returns false (and leaves the book as it was) when the revision is rejected: invalid, or
  // numbered like an accepted one but different (a restarted coordinator may repeat a revision,
  // never rewrite one; a new revision takes a new number).
  bool offer(const WireRevision& r, std::string* why_rejected);
  // The highest accepted revision with t_effective_s ≤ t; null before revision 1 arrived.
  [[nodiscard]] const WireRevision* at(double t_s) const;
  // Every revision the coordinator announced is here.
  [[nodiscard]] bool complete() const;
  [[nodiscard]] const std::vector<WireRevision>& revisions() const { return revisions_; }

 private:
  std::vector<WireRevision> revisions_;  // sorted by t_effective_s (revision order)
};

}  // namespace armada::runtime
