#include "armada/core/formation.hpp"

#include <random>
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

// Singular values only, by divide and conquer (BDCSVD): Jacobi's SVD took 21 s for the rigidity
// matrix of 400 arms, which every scenario of that size is checked with.
int Formation::rigidity_rank(const Eigen::VectorXd& x) const {
  if (edges_.empty()) return 0;
  Eigen::BDCSVD<Eigen::MatrixXd> svd(rigidity_matrix(x));
  // Relative threshold: entries scale with the formation size, rank must not.
  const double largest = svd.singularValues()[0];
  if (largest == 0.0) return 0;
  int rank = 0;
  for (Eigen::Index i = 0; i < svd.singularValues().size(); ++i) {
    if (svd.singularValues()[i] > 1e-9 * largest) ++rank;
  }
  return rank;
}

double Formation::rigidity_margin(const Eigen::VectorXd& x) const {
  if (edges_.empty() || arm_count_ < 2) return 0.0;
  const Eigen::Index needed = arm_count_ == 2 ? 1 : 2 * arm_count_ - 3;
  Eigen::BDCSVD<Eigen::MatrixXd> svd(rigidity_matrix(x));
  const Eigen::VectorXd& sigma = svd.singularValues();
  if (sigma.size() < needed || sigma[0] == 0.0) return 0.0;
  return sigma[needed - 1] / sigma[0];
}

bool Formation::infinitesimally_rigid(const Eigen::VectorXd& x) const {
  if (arm_count_ < 2) return false;
  if (arm_count_ == 2) return rigidity_rank(x) == 1;
  return rigidity_rank(x) == 2 * arm_count_ - 3;
}

bool Formation::generically_rigid(unsigned seed) const {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> coord(-1.0, 1.0);
  Eigen::VectorXd x(2 * arm_count_);
  for (Eigen::Index i = 0; i < x.size(); ++i) x[i] = coord(rng);
  return infinitesimally_rigid(x);
}

bool Formation::minimally_rigid(unsigned seed) const {
  const int needed = arm_count_ == 2 ? 1 : 2 * arm_count_ - 3;
  return static_cast<int>(edges_.size()) == needed && generically_rigid(seed);
}

}  // namespace armada::core
