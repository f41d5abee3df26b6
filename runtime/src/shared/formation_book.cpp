#include "armada/runtime/shared/formation_book.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "armada/core/formation.hpp"
#include "armada/core/format.hpp"

namespace armada::runtime {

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
