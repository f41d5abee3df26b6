// An observer of a run over DDS: the agents' watch samples, the formation and the status topic,
// taken into a runtime::ViewState. Every observer reads through one: armada-view serves its
// state to the browser, armada run's progress line reads it, the coordinator judges the
// formation from its watch samples, the recorder records them.
//
// On its own participant it publishes nothing, so it never changes the run it watches; on a
// process's runtime::Node (the coordinator's, the recorder's) it shares that node's participant,
// topics and status board.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "armada/runtime/observe/view_state.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/node.hpp"
#include "armada/runtime/shared/qos.hpp"
#include "armada/runtime/shared/status.hpp"
#include "armada/runtime/shared/topic_owner.hpp"

namespace armada::runtime {

// What poll hands on besides the view state, each sample already checked (its writer the
// topic's process; a watch sample also runtime::check's): called on the polling thread with the
// watcher's lock held, so a hook must not call the watcher back (t_s, state_json, ...).
struct WatcherHooks {
  std::function<void(const armada_wire_ArmWatch&)> on_watch;
  std::function<void(const armada_wire_Formation&)> on_formation;
};

class Watcher {
 public:
  // On a participant of its own, configured by `dds_config` (dds::default_config's).
  Watcher(const core::SystemSpec& spec, const std::string& scenario_name, int domain_id,
          std::optional<std::string> dds_config = dds::default_config());
  // Whether it reads the formation topic: the coordinator, its writer, does not (under DDS
  // Security its permissions let it publish the formation only).
  enum class FormationReader { kRead, kNone };
  // On `node`'s participant, topics and status board (the caller polls the board).
  Watcher(const core::SystemSpec& spec, const std::string& scenario_name, int domain_id, Node& node,
          FormationReader formation = FormationReader::kRead);
  ~Watcher();
  Watcher(const Watcher&) = delete;
  Watcher& operator=(const Watcher&) = delete;

  // Takes what arrived (thread-safe against the readers below).
  void poll(const WatcherHooks& hooks = {});
  [[nodiscard]] std::string state_json();
  // The newest simulated time any agent reported, and the largest |‖z‖ − d| now (if known).
  [[nodiscard]] double t_s();
  [[nodiscard]] std::optional<double> max_error_m();
  // The plant's latest status, if it is present (for a runtime::PlantLife).
  [[nodiscard]] const PeerStatus* plant() const { return board_->plant(); }
  [[nodiscard]] std::uint64_t rejected() const { return rejected_; }

 private:
  struct Own;  // a participant, its topics and status board, when not on a node
  struct Watch {
    std::uint32_t id = 0;
    std::unique_ptr<dds::Topic<armada_wire_ArmWatch>> topic;
    std::unique_ptr<dds::Reader<armada_wire_ArmWatch>> reader;
    std::unique_ptr<TopicOwner> owner;  // the arm's agent: others' samples are only counted
  };
  void subscribe(const core::SystemSpec& spec, const dds::Participant& participant,
                 const dds::Topic<armada_wire_Formation>& formation_topic, FormationReader formation);

  std::mutex mutex_;
  ViewState state_;
  std::unique_ptr<Own> own_;
  StatusBoard* board_ = nullptr;
  std::unique_ptr<dds::Reader<armada_wire_Formation>> formation_reader_;  // none: FormationReader::kNone
  TopicOwner formation_owner_{armada_wire_ROLE_COORDINATOR, 0};
  std::vector<Watch> watches_;
  std::uint64_t rejected_ = 0;
};

}  // namespace armada::runtime
