// A distribution summarised in bounded memory: exact count, mean and max, and percentiles from
// a uniform reservoir of at most `capacity` values (Vitter's algorithm R, with a fixed-seed
// generator so the same inputs give the same summary). A run of hours at 1 kHz would otherwise
// keep every delay and latency it saw.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace armada::core {

class SampleSummary {
 public:
  explicit SampleSummary(std::size_t capacity = 1 << 16);

  void add(double value);

  [[nodiscard]] std::uint64_t count() const { return count_; }
  [[nodiscard]] double mean() const { return count_ ? sum_ / static_cast<double>(count_) : 0.0; }
  [[nodiscard]] double max() const { return max_; }
  // p in [0, 1]; exact while count() ≤ capacity, a uniform-sample estimate beyond.
  [[nodiscard]] double percentile(double p) const;

 private:
  std::size_t capacity_;
  std::vector<double> reservoir_;
  std::uint64_t count_ = 0;
  double sum_ = 0.0;
  double max_ = 0.0;
  std::mt19937_64 rng_{0x5eed};
};

}  // namespace armada::core
