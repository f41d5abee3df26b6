// The writer of trajectory.csv, the one armada sim and the plant both use (armada report reads it).
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include <Eigen/Core>

#include "armada/core/system.hpp"

namespace armada::io {

// trajectory.csv: t; per arm q1, q2, q̇1, q̇2, τ1, τ2, x, y; per edge the distance error.
// Rows are buffered and written whole (64 kB at a time), so a run that ends early — a killed
// plant — leaves no torn row; until finish() the file is PATH.partial, so such a run's output
// says it is incomplete, and an earlier run's PATH is removed at the start. Every write is
// checked: a failed one (a full disk, /dev/full) throws std::runtime_error naming the file,
// and so does finish().
class TrajectoryWriter {
 public:
  TrajectoryWriter(const std::string& path, const core::SystemSpec& spec, int every_n_steps);
  ~TrajectoryWriter();  // closes without checking: call finish() for a checked end
  TrajectoryWriter(const TrajectoryWriter&) = delete;
  TrajectoryWriter& operator=(const TrajectoryWriter&) = delete;

  void write(std::int64_t step, double t_s, std::span<const core::ArmState> states,
             std::span<const core::Vec2> tau_applied, const Eigen::VectorXd& p_world_ee,
             const core::FormationRevision& formation);
  // Writes what is buffered, closes the file and gives it its final name; throws if anything
  // failed.
  void finish();
  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  void flush_rows();

  std::string path_;     // the final name
  std::string partial_;  // the name while the run goes on
  int fd_ = -1;
  std::string rows_;  // whole rows not yet written
  int every_n_steps_;
  std::int64_t last_step_ = 0;  // written whatever --csv-every says
  int arm_count_;
  std::size_t max_edges_ = 0;
};

}  // namespace armada::io
