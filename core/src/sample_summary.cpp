#include "armada/core/sample_summary.hpp"

#include <algorithm>

namespace armada::core {

SampleSummary::SampleSummary(std::size_t capacity) : capacity_(capacity) {}

void SampleSummary::add(double value) {
  max_ = count_ == 0 ? value : std::max(max_, value);
  sum_ += value;
  ++count_;
  if (reservoir_.size() < capacity_) {
    reservoir_.push_back(value);
    return;
  }
  // Keep the new value with probability capacity / count, in place of a random kept one.
  std::uniform_int_distribution<std::uint64_t> pick(0, count_ - 1);
  const std::uint64_t slot = pick(rng_);
  if (slot < capacity_) reservoir_[slot] = value;
}

double SampleSummary::percentile(double p) const {
  if (reservoir_.empty()) return 0.0;
  std::vector<double> sorted = reservoir_;
  const auto k = static_cast<std::size_t>(p * static_cast<double>(sorted.size() - 1));
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(k), sorted.end());
  return sorted[k];
}

}  // namespace armada::core
