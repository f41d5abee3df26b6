#include "armada/core/formation.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include <Eigen/SVD>

namespace armada::core {

namespace {
Vec2 position_of(const Eigen::VectorXd& x, int arm) { return x.segment<2>(2 * arm); }
}  // namespace

const FormationRevision& revision_at(std::span<const FormationRevision> revisions, double t_s) {
  if (revisions.empty()) throw std::logic_error("system has no formation");
  const FormationRevision* current = &revisions.front();
  for (const FormationRevision& r : revisions) {
    if (r.t_effective_s <= t_s) current = &r;
  }
  return *current;
}

double distance_error(const Eigen::VectorXd& x, const Edge& edge) {
  const Vec2 z = position_of(x, edge.tail) - position_of(x, edge.head);
  return z.norm() - edge.distance_m;
}

Vec2 local_gradient(const Vec2& p_world_self, std::span<const NeighbourTerm> terms) {
  Vec2 grad = Vec2::Zero();
  for (const NeighbourTerm& term : terms) {
    const Vec2 z = p_world_self - term.p_world_neighbour;
    const double e = z.squaredNorm() - term.distance_m * term.distance_m;
    grad += 2.0 * z * e;
  }
  return grad;
}

Formation::Formation(int arm_count, std::vector<Edge> edges)
    : arm_count_(arm_count), edges_(std::move(edges)) {
  for (const Edge& e : edges_) {
    if (e.tail < 0 || e.tail >= arm_count_ || e.head < 0 || e.head >= arm_count_ ||
        e.tail == e.head) {
      throw std::invalid_argument("formation edge (" + std::to_string(e.tail) + ", " +
                                  std::to_string(e.head) + ") does not join two distinct arms");
    }
  }
}

Eigen::MatrixXd Formation::incidence() const {
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(arm_count_, static_cast<Eigen::Index>(edges_.size()));
  for (std::size_t k = 0; k < edges_.size(); ++k) {
    b(edges_[k].tail, static_cast<Eigen::Index>(k)) = 1.0;
    b(edges_[k].head, static_cast<Eigen::Index>(k)) = -1.0;
  }
  return b;
}

Eigen::VectorXd Formation::edge_errors(const Eigen::VectorXd& x) const {
  Eigen::VectorXd e(static_cast<Eigen::Index>(edges_.size()));
  for (std::size_t k = 0; k < edges_.size(); ++k) {
    const Vec2 z = position_of(x, edges_[k].tail) - position_of(x, edges_[k].head);
    e[static_cast<Eigen::Index>(k)] = z.squaredNorm() - edges_[k].distance_m * edges_[k].distance_m;
  }
  return e;
}

Eigen::VectorXd Formation::distance_errors(const Eigen::VectorXd& x) const {
  Eigen::VectorXd err(static_cast<Eigen::Index>(edges_.size()));
  for (std::size_t k = 0; k < edges_.size(); ++k) err[static_cast<Eigen::Index>(k)] = distance_error(x, edges_[k]);
  return err;
}

double Formation::potential(const Eigen::VectorXd& x) const {
  return 0.5 * edge_errors(x).squaredNorm();
}

Eigen::VectorXd Formation::gradient(const Eigen::VectorXd& x) const {
  // B̄ D(z) e written edge by edge: edge k adds b_ik 2 z_k e_k to arm i.
  Eigen::VectorXd grad = Eigen::VectorXd::Zero(2 * arm_count_);
  const Eigen::VectorXd e = edge_errors(x);
  for (std::size_t k = 0; k < edges_.size(); ++k) {
    const Vec2 z = position_of(x, edges_[k].tail) - position_of(x, edges_[k].head);
    const Vec2 term = 2.0 * z * e[static_cast<Eigen::Index>(k)];
    grad.segment<2>(2 * edges_[k].tail) += term;
    grad.segment<2>(2 * edges_[k].head) -= term;
  }
  return grad;
}

std::vector<NeighbourTerm> Formation::neighbour_terms(int arm, const Eigen::VectorXd& x) const {
  std::vector<NeighbourTerm> terms;
  for (const Edge& e : edges_) {
    if (e.tail == arm) terms.push_back({position_of(x, e.head), e.distance_m});
    if (e.head == arm) terms.push_back({position_of(x, e.tail), e.distance_m});
  }
  return terms;
}

std::vector<int> Formation::neighbours(int arm) const {
  std::vector<int> out;
  for (const Edge& e : edges_) {
    if (e.tail == arm) out.push_back(e.head);
    if (e.head == arm) out.push_back(e.tail);
  }
  return out;
}

Eigen::MatrixXd Formation::rigidity_matrix(const Eigen::VectorXd& x) const {
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(edges_.size()), 2 * arm_count_);
  for (std::size_t k = 0; k < edges_.size(); ++k) {
    const auto row = static_cast<Eigen::Index>(k);
    const Vec2 z = position_of(x, edges_[k].tail) - position_of(x, edges_[k].head);
    r.block<1, 2>(row, 2 * edges_[k].tail) = 2.0 * z.transpose();
    r.block<1, 2>(row, 2 * edges_[k].head) = -2.0 * z.transpose();
  }
  return r;
}

namespace {

// Singular values only, by divide and conquer (BDCSVD): Jacobi's SVD took 21 s for the rigidity
// matrix of 400 arms.
Eigen::VectorXd singular_values(const Eigen::MatrixXd& m) {
  Eigen::BDCSVD<Eigen::MatrixXd> svd(m);
  return svd.singularValues();
}

int needed_rank(int arm_count) { return arm_count == 2 ? 1 : 2 * arm_count - 3; }

}  // namespace

Formation::RigidityAt Formation::rigidity_at(const Eigen::VectorXd& x) const {
  RigidityAt r;
  if (edges_.empty()) return r;
  const Eigen::VectorXd sigma = singular_values(rigidity_matrix(x));
  const double largest = sigma[0];
  if (largest == 0.0) return r;
  // Relative threshold: entries scale with the formation size, rank must not.
  for (Eigen::Index i = 0; i < sigma.size(); ++i) {
    if (sigma[i] > 1e-9 * largest) ++r.rank;
  }
  if (arm_count_ < 2) return r;
  const int needed = needed_rank(arm_count_);
  r.infinitesimally_rigid = r.rank == needed;
  if (sigma.size() >= needed) r.margin = sigma[needed - 1] / largest;
  return r;
}

int Formation::rigidity_rank(const Eigen::VectorXd& x) const { return rigidity_at(x).rank; }

double Formation::rigidity_margin(const Eigen::VectorXd& x) const { return rigidity_at(x).margin; }

bool Formation::infinitesimally_rigid(const Eigen::VectorXd& x) const { return rigidity_at(x).infinitesimally_rigid; }

// The (2, 3) pebble game (Jacobs and Hendrickson, J. Comput. Phys. 137, 1997; Lee and Streinu,
// Discrete Math. 308, 2008). Every vertex holds 2 pebbles; an accepted edge is directed away
// from a vertex and covered by one of its pebbles, so a vertex's free pebbles plus its
// out-degree is always 2. An edge (u, v) is independent of those accepted iff 4 pebbles can be
// gathered on u and v, moving free pebbles towards them by reversing directed paths; if not,
// the vertices reachable from u and v span as many accepted edges as 2k − 3 allows, and the
// edge would break (2, 3)-sparsity. Laman: the accepted count is the generic rank. This replaced
// the rank of a random placement's rigidity matrix, a dense SVD that took seconds at 1000 arms
// for every scenario check and every revision an agent received.
int Formation::generic_rigidity_rank() const {
  const auto n = static_cast<std::size_t>(arm_count_);
  std::vector<int> free_pebbles(n, 2);
  std::vector<std::vector<int>> out(n);  // out[a]: heads of the accepted edges directed a → head
  std::vector<int> parent(n);
  std::vector<char> seen(n);
  std::vector<int> stack;
  // Moves one free pebble to `from` along a directed path avoiding u and v (both marked seen);
  // false if none is reachable.
  const auto fetch_pebble = [&](int from, int u, int v) {
    std::fill(seen.begin(), seen.end(), 0);
    seen[static_cast<std::size_t>(u)] = seen[static_cast<std::size_t>(v)] = 1;
    stack.assign(1, from);
    while (!stack.empty()) {
      const int a = stack.back();
      stack.pop_back();
      for (const int b : out[static_cast<std::size_t>(a)]) {
        if (seen[static_cast<std::size_t>(b)]) continue;
        seen[static_cast<std::size_t>(b)] = 1;
        parent[static_cast<std::size_t>(b)] = a;
        if (free_pebbles[static_cast<std::size_t>(b)] > 0) {
          // b covers the last edge of the path with its pebble; every edge on the path turns
          // round, and `from` gets back the pebble of its first one.
          --free_pebbles[static_cast<std::size_t>(b)];
          for (int head = b; head != from;) {
            const int tail = parent[static_cast<std::size_t>(head)];
            auto& edges = out[static_cast<std::size_t>(tail)];
            edges.erase(std::find(edges.begin(), edges.end(), head));
            out[static_cast<std::size_t>(head)].push_back(tail);
            head = tail;
          }
          ++free_pebbles[static_cast<std::size_t>(from)];
          return true;
        }
        stack.push_back(b);
      }
    }
    return false;
  };
  int accepted = 0;
  for (const Edge& e : edges_) {
    const int u = e.tail, v = e.head;
    if (u == v) continue;  // a loop constrains nothing
    for (;;) {
      const auto pu = static_cast<std::size_t>(u), pv = static_cast<std::size_t>(v);
      if (free_pebbles[pu] + free_pebbles[pv] == 4) break;
      if (free_pebbles[pu] < 2 && fetch_pebble(u, u, v)) continue;
      if (free_pebbles[pv] < 2 && fetch_pebble(v, u, v)) continue;
      break;
    }
    if (free_pebbles[static_cast<std::size_t>(u)] + free_pebbles[static_cast<std::size_t>(v)] < 4) continue;
    --free_pebbles[static_cast<std::size_t>(u)];
    out[static_cast<std::size_t>(u)].push_back(v);
    ++accepted;
  }
  return accepted;
}

bool Formation::generically_rigid() const {
  return arm_count_ >= 2 && generic_rigidity_rank() == needed_rank(arm_count_);
}

bool Formation::minimally_rigid() const {
  return static_cast<int>(edges_.size()) == needed_rank(std::max(arm_count_, 2)) && generically_rigid();
}

}  // namespace armada::core
