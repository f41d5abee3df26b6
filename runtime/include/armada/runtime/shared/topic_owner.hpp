// Whose samples a reader uses. Every per-arm topic and the formation have one writing process:
// the plant writes the joint states, agent N its commands, positions and watch, the coordinator
// the formation. Each of armada's writers says whose it is in its user_data QoS (owner_qos),
// which travels with its discovery data; a reader takes samples from other writers (a stray or
// hostile participant on the domain, a tool writing on the wrong topic) only to count them
// (kForeignWriter in the record). Step order alone cannot do this: a well-formed sample of the
// step the plant waits at, written by anyone, would be used if it came first — at start-up,
// say, before any step had gone by.
//
// This is not authentication: a participant may claim any user_data. DDS Security is that
// (deploy/security-init.sh, docs/operations.md), and with it a stray writer never matches.
#pragma once

#include <cstdint>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "armada/dds/dds.hpp"

namespace armada::runtime {

// "armada plant", "armada agent 2", "armada coordinator": what a writer's user_data says.
[[nodiscard]] std::string owner_tag(std::uint32_t role, std::uint32_t arm_id);
// The QoS of a writer of that process (user_data only; the topic gives the rest).
[[nodiscard]] dds::Qos owner_qos(std::uint32_t role, std::uint32_t arm_id);

class TopicOwner {
 public:
  TopicOwner(std::uint32_t role, std::uint32_t arm_id);
  TopicOwner(const TopicOwner&) = delete;
  TopicOwner& operator=(const TopicOwner&) = delete;

  // Whether the writer of a sample `reader` took (info.publication_handle) is the owner's. A
  // writer is looked up once and remembered; one no longer matched (gone since it wrote) cannot
  // be told and counts as foreign. Thread-safe: a reader may be served by several of Cyclone's
  // threads (its receive thread, and a local writer's own thread). May be called in the
  // reader's listener (dds::matched_writer_user_data says when not).
  [[nodiscard]] bool wrote(dds_entity_t reader, const dds_sample_info_t& info);
  // Whether a writer of the owner is matched with `reader` now (a stray writer does not count).
  [[nodiscard]] bool matched(dds_entity_t reader) const;
  // Whether one of `alive_writers` (a reader's alive_writer_handles()) is the owner's: a live
  // stray writer on the topic does not make a dead owner look alive.
  [[nodiscard]] bool alive(dds_entity_t reader, const std::vector<dds_instance_handle_t>& alive_writers);
  // "plant", "agent 2", "coordinator": for messages.
  [[nodiscard]] const std::string& name() const { return name_; }

 private:
  [[nodiscard]] bool owns(dds_entity_t reader, dds_instance_handle_t publication);  // mutex_ held

  std::string tag_;
  std::string name_;
  std::mutex mutex_;
  static constexpr std::size_t kRemembered = 64;  // past this, writers no longer matched are forgotten
  std::vector<std::pair<dds_instance_handle_t, bool>> writers_;  // decided, by publication handle
};

}  // namespace armada::runtime
