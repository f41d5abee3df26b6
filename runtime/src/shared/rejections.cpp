#include "armada/runtime/shared/rejections.hpp"

namespace armada::runtime {

void Rejections::count(const char* reason, const std::string& detail, spdlog::logger& log) {
  std::uint64_t n = 0;
  {
    const std::lock_guard lock(mutex_);
    n = ++counts_[reason];
  }
  if (n <= kLoggedPerReason) {
    log.warn("rejected {} ({}){}", detail, reason, n == kLoggedPerReason ? "; further ones are only counted" : "");
  }
}

std::uint64_t Rejections::total() const {
  const std::lock_guard lock(mutex_);
  std::uint64_t sum = 0;
  for (const auto& [reason, n] : counts_) sum += n;
  return sum;
}

std::uint64_t Rejections::of(const char* reason) const {
  const std::lock_guard lock(mutex_);
  const auto it = counts_.find(reason);
  return it == counts_.end() ? 0 : it->second;
}

void Rejections::add_to(google::protobuf::RepeatedPtrField<record::Rejection>* out) const {
  const std::lock_guard lock(mutex_);
  for (const auto& [reason, n] : counts_) {
    record::Rejection* r = out->Add();
    r->set_process(process_);
    r->set_reason(reason);
    r->set_count(n);
  }
}

}  // namespace armada::runtime
