// Distance-based formation on an undirected graph (Section II-C, III of the paper).
// Arms are indexed 0..N−1 here; scenario ids are mapped to indices at the edge of the system.
//   z_k = x_tail − x_head,  e_k = ‖z_k‖² − d_k²,  V = ½ Σ e_k²,  ê_i = ∂V/∂x_i = Σ_k b_ik 2 z_k e_k.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "armada/core/arm.hpp"

namespace armada::core {

struct Edge {
  int tail = 0;
  int head = 0;
  double distance_m = 0.0;  // d_k
};

// A formation revision: from t_effective_s on, these edges and distances apply.
struct FormationRevision {
  std::uint32_t revision = 1;
  double t_effective_s = 0.0;
  std::vector<Edge> edges;
};

// The revision in force at time t: the last one effective by then (revisions sorted by
// t_effective_s, the first effective from the start). Throws std::logic_error when empty.
[[nodiscard]] const FormationRevision& revision_at(std::span<const FormationRevision> revisions, double t_s);

// One of an agent's edges by arm id: the arm at the other end and the desired distance.
struct IncidentEdge {
  std::uint32_t neighbour = 0;  // arm id at the other end
  double distance_m = 0.0;
};

// One edge as seen from one agent: the neighbour's end-effector and the desired distance.
// This is all an agent needs for its share of the gradient (b_ik z_k = x_i − x_j either way).
struct NeighbourTerm {
  Vec2 p_world_neighbour = Vec2::Zero();
  double distance_m = 0.0;
};

// ‖z_k‖ − d_k of one edge for stacked positions x: the distance error in metres. Free, so a
// per-step writer needs no Formation (and no allocation) for it.
[[nodiscard]] double distance_error(const Eigen::VectorXd& x, const Edge& edge);

// ê_i from local data only: Σ_j 2 (x_i − x_j)(‖x_i − x_j‖² − d_ij²).
[[nodiscard]] Vec2 local_gradient(const Vec2& p_world_self, std::span<const NeighbourTerm> terms);

class Formation {
 public:
  Formation(int arm_count, std::vector<Edge> edges);

  [[nodiscard]] int arm_count() const { return arm_count_; }
  [[nodiscard]] const std::vector<Edge>& edges() const { return edges_; }

  // B ∈ R^{N×|E|}: +1 at the tail, −1 at the head.
  [[nodiscard]] Eigen::MatrixXd incidence() const;
  // e_k for stacked positions x = col(x_1, …, x_N).
  [[nodiscard]] Eigen::VectorXd edge_errors(const Eigen::VectorXd& x) const;
  // ‖z_k‖ − d_k: what a user reads as the distance error in metres.
  [[nodiscard]] Eigen::VectorXd distance_errors(const Eigen::VectorXd& x) const;
  [[nodiscard]] double potential(const Eigen::VectorXd& x) const;
  // ê = B̄ D(z) e, stacked.
  [[nodiscard]] Eigen::VectorXd gradient(const Eigen::VectorXd& x) const;
  // The terms arm i sees: one per incident edge.
  [[nodiscard]] std::vector<NeighbourTerm> neighbour_terms(int arm, const Eigen::VectorXd& x) const;
  [[nodiscard]] std::vector<int> neighbours(int arm) const;

  // R(x) = d f_G / dx with f_G = col(‖z_k‖²); |E| × 2N.
  [[nodiscard]] Eigen::MatrixXd rigidity_matrix(const Eigen::VectorXd& x) const;
  [[nodiscard]] int rigidity_rank(const Eigen::VectorXd& x) const;
  // rank R(x) = 2N − 3 (planar).
  [[nodiscard]] bool infinitesimally_rigid(const Eigen::VectorXd& x) const;
  // How far x is from losing infinitesimal rigidity: the (2N−3)-th singular value of the
  // rigidity matrix over the largest, in [0, 1]. Near 0 the configuration is nearly degenerate
  // (e.g. a triangle close to collinear): rank tests pass, but the law can barely hold it.
  [[nodiscard]] double rigidity_margin(const Eigen::VectorXd& x) const;
  // Both of the above from one singular value decomposition (the costly part at many arms).
  struct RigidityAt {
    int rank = 0;
    bool infinitesimally_rigid = false;
    double margin = 0.0;
  };
  [[nodiscard]] RigidityAt rigidity_at(const Eigen::VectorXd& x) const;
  // The rank of the graph's generic rigidity matroid (what rank R(x) is at almost every x): the
  // size of its largest (2, 3)-sparse edge set, by the pebble game. Exact, a property of the
  // graph alone, O(N·|E|).
  [[nodiscard]] int generic_rigidity_rank() const;
  // Rigid at a generic placement (Laman): generic_rigidity_rank() = 2N − 3, N ≥ 2.
  [[nodiscard]] bool generically_rigid() const;
  // Generically rigid and |E| = 2N − 3.
  [[nodiscard]] bool minimally_rigid() const;

 private:
  int arm_count_;
  std::vector<Edge> edges_;
};

}  // namespace armada::core
