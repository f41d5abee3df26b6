// An observer of a run over DDS: the agents' watch samples, the formation and the status topic,
// taken into a runtime::ViewState. It publishes nothing, so it never changes the run it
// watches. armada-view serves its state to the browser; armada run's progress line reads it.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "armada/runtime/shared/status.hpp"
#include "armada/runtime/shared/topic_owner.hpp"
#include "armada/runtime/observe/view_state.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"

namespace armada::runtime {

class Watcher {
 public:
  Watcher(const core::SystemSpec& spec, const std::string& scenario_name, int domain_id);

  // Takes what arrived (thread-safe against the readers below).
  void poll();
  [[nodiscard]] std::string state_json();
  // The newest simulated time any agent reported, and the largest |‖z‖ − d| now (if known).
  [[nodiscard]] double t_s();
  [[nodiscard]] std::optional<double> max_error_m();
  [[nodiscard]] std::uint64_t rejected() const { return rejected_; }

 private:
  struct Watch {
    std::uint32_t id = 0;
    std::unique_ptr<dds::Topic<armada_wire_ArmWatch>> topic;
    std::unique_ptr<dds::Reader<armada_wire_ArmWatch>> reader;
    std::unique_ptr<TopicOwner> owner;  // the arm's agent: others' samples are only counted
  };

  std::mutex mutex_;
  ViewState state_;
  dds::Participant participant_;
  dds::Topic<armada_wire_Formation> formation_topic_;
  dds::Topic<armada_wire_Status> status_topic_;
  dds::Reader<armada_wire_Formation> formation_reader_;
  TopicOwner formation_owner_{armada_wire_ROLE_COORDINATOR, 0};
  StatusBoard board_;
  std::vector<Watch> watches_;
  std::uint64_t rejected_ = 0;
};

}  // namespace armada::runtime
