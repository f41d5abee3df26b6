#include "armada/io/trajectory_csv.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <utility>

#include <fcntl.h>
#include <unistd.h>

namespace armada::io {

namespace {
constexpr std::size_t kRowBufferBytes = 64 * 1024;
}  // namespace

TrajectoryWriter::TrajectoryWriter(const std::string& path, const core::SystemSpec& spec, int every_n_steps)
    : path_(path),
      partial_(path + ".partial"),
      every_n_steps_(every_n_steps < 1 ? 1 : every_n_steps),
      last_step_(spec.step_count()),  // steps 0 … N: t = 0 to the duration
      arm_count_(spec.arm_count()) {
  std::error_code ignored;
  std::filesystem::remove(path_, ignored);  // an earlier run's, which this one does not describe
  fd_ = ::open(partial_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(partial_ + ": cannot write: " + std::strerror(errno));
  rows_.reserve(kRowBufferBytes + 4096);
  std::string header = "t_s,revision";
  for (const core::ArmSpec& arm : spec.arms) {
    const std::string p = "arm" + std::to_string(arm.id) + "_";
    for (const char* col : {"q1_rad", "q2_rad", "q1_dot_rad_s", "q2_dot_rad_s", "tau1_nm",
                            "tau2_nm", "x_m", "y_m"}) {
      header += "," + p + col;
    }
  }
  for (const core::FormationRevision& f : spec.formations) max_edges_ = std::max(max_edges_, f.edges.size());
  // Edge k of the revision in force (the edge set can change with the schedule; summary.json
  // names them): ‖z_k‖ − d_k.
  for (std::size_t k = 0; k < max_edges_; ++k) header += ",edge" + std::to_string(k + 1) + "_err_m";
  rows_ = header + "\n";
  flush_rows();  // a file that cannot be written fails now, before the run
}

TrajectoryWriter::~TrajectoryWriter() {
  if (fd_ < 0) return;
  try {
    flush_rows();
  } catch (const std::exception&) {
    // Unwinding or abandoned: finish() is where a failure is reported.
  }
  ::close(fd_);
}

void TrajectoryWriter::flush_rows() {
  std::size_t done = 0;
  while (done < rows_.size()) {
    const ssize_t n = ::write(fd_, rows_.data() + done, rows_.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? std::strerror(errno) : "nothing written";
      rows_.clear();
      throw std::runtime_error(partial_ + ": write failed: " + why);
    }
    done += static_cast<std::size_t>(n);
  }
  rows_.clear();
}

void TrajectoryWriter::finish() {
  if (fd_ < 0) return;
  flush_rows();
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) throw std::runtime_error(partial_ + ": write failed on close: " + std::strerror(errno));
  if (std::rename(partial_.c_str(), path_.c_str()) != 0) {
    throw std::runtime_error(path_ + ": cannot rename " + partial_ + " to it: " + std::strerror(errno));
  }
}

void TrajectoryWriter::write(std::int64_t step, double t_s, std::span<const core::ArmState> states,
                             std::span<const core::Vec2> tau_applied,
                             const Eigen::VectorXd& p_world_ee,
                             const core::FormationRevision& formation) {
  // Every Nth step and always the last: the trajectory's end is the run's end whatever N is.
  if ((step % every_n_steps_ != 0 && step != last_step_) || fd_ < 0) return;
  // std::to_chars with a precision prints exactly what printf's %.6f and %.9g print (the
  // standard defines it so) at a fraction of the cost: this runs once per plant step, and with
  // printf it took twice as long as the rest of a `sim` step.
  char cell[400];  // the longest fixed-point double with 6 decimals fits (309 digits + 8)
  auto put = [&](auto value, auto... format) {
    const std::to_chars_result r = std::to_chars(cell, cell + sizeof cell, value, format...);
    rows_.append(cell, r.ptr);
  };
  put(t_s, std::chars_format::fixed, 6);
  rows_ += ',';
  put(formation.revision);
  for (int i = 0; i < arm_count_; ++i) {
    const auto& s = states[static_cast<std::size_t>(i)];
    const auto& tau = tau_applied[static_cast<std::size_t>(i)];
    for (const double v : {s.q[0], s.q[1], s.q_dot[0], s.q_dot[1], tau[0], tau[1], p_world_ee[2 * i], p_world_ee[2 * i + 1]}) {
      rows_ += ',';
      put(v, std::chars_format::general, 9);
    }
  }
  for (std::size_t k = 0; k < max_edges_; ++k) {
    rows_ += ',';
    if (k < formation.edges.size()) put(core::distance_error(p_world_ee, formation.edges[k]), std::chars_format::general, 9);
  }
  rows_ += '\n';
  if (rows_.size() >= kRowBufferBytes) flush_rows();
}

}  // namespace armada::io
