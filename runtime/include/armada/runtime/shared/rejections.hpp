// Received samples a process refused to use, counted by reason. The first few of each reason are
// logged in full; after that only the count grows, so a flood of bad data cannot flood the log.
// The counts go into the run record (summary.json: rejections). Thread-safe: rejections are
// rare, and a process counts them on Cyclone's threads and its own.
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <string>

#include <spdlog/logger.h>

#include "record.pb.h"

namespace armada::runtime {

// Reasons, as they appear in the record.
inline constexpr const char* kNonFinite = "non-finite value";
inline constexpr const char* kWrongId = "claims another arm's id";
inline constexpr const char* kStepBackwards = "step went backwards";
inline constexpr const char* kStepAhead = "step ahead of the plant";
inline constexpr const char* kBadRevision = "formation revision refused";
// A sample of a writer that is not the topic's process (runtime/topic_owner.hpp).
inline constexpr const char* kForeignWriter = "from a writer not the topic's owner";

class Rejections {
 public:
  explicit Rejections(std::string process) : process_(std::move(process)) {}

  // Counts one rejection; logs `detail` for the first kLoggedPerReason of each reason.
  void count(const char* reason, const std::string& detail, spdlog::logger& log);
  [[nodiscard]] std::uint64_t total() const;
  [[nodiscard]] std::uint64_t of(const char* reason) const;
  void add_to(google::protobuf::RepeatedPtrField<record::Rejection>* out) const;

  static constexpr std::uint64_t kLoggedPerReason = 5;

 private:
  std::string process_;
  mutable std::mutex mutex_;
  std::map<std::string, std::uint64_t> counts_;
};

}  // namespace armada::runtime
