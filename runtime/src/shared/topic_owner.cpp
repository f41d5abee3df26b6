#include "armada/runtime/shared/topic_owner.hpp"

#include <algorithm>

#include "armada/runtime/shared/status.hpp"

namespace armada::runtime {

std::string owner_tag(std::uint32_t role, std::uint32_t arm_id) { return "armada " + role_name(role, arm_id); }

dds::Qos owner_qos(std::uint32_t role, std::uint32_t arm_id) {
  dds::Qos qos;
  qos.user_data(owner_tag(role, arm_id));
  return qos;
}

TopicOwner::TopicOwner(std::uint32_t role, std::uint32_t arm_id)
    : tag_(owner_tag(role, arm_id)), name_(role_name(role, arm_id)) {}

bool TopicOwner::wrote(dds_entity_t reader, const dds_sample_info_t& info) {
  const std::lock_guard lock(mutex_);
  return owns(reader, info.publication_handle);
}

bool TopicOwner::alive(dds_entity_t reader, const std::vector<dds_instance_handle_t>& alive_writers) {
  const std::lock_guard lock(mutex_);
  return std::any_of(alive_writers.begin(), alive_writers.end(),
                     [&](dds_instance_handle_t writer) { return owns(reader, writer); });
}

bool TopicOwner::owns(dds_entity_t reader, dds_instance_handle_t publication) {
  const auto known =
      std::find_if(writers_.begin(), writers_.end(), [&](const auto& w) { return w.first == publication; });
  if (known != writers_.end()) return known->second;
  const std::optional<std::string> user_data = dds::matched_writer_user_data(reader, publication);
  const bool owner = user_data == tag_;
  if (!user_data) return false;  // gone before it was looked up: nothing to remember
  if (writers_.size() >= kRemembered) {
    // Many writers came and went (a rogue making short-lived ones): forget those no longer
    // matched, so the list stays as long as the writers there are.
    try {
      const std::vector<dds_instance_handle_t> matched = dds::matched_publications(reader);
      std::erase_if(writers_, [&](const auto& w) {
        return std::find(matched.begin(), matched.end(), w.first) == matched.end();
      });
    } catch (const dds::DdsError&) {
      // Not out of a listener (Cyclone's C frames): the list is only longer until the next try.
    }
  }
  // The owner's writer first: it is the one every step looks up.
  writers_.emplace(owner ? writers_.begin() : writers_.end(), publication, owner);
  return owner;
}

bool TopicOwner::matched(dds_entity_t reader) const {
  for (const dds_instance_handle_t publication : dds::matched_publications(reader)) {
    if (dds::matched_writer_user_data(reader, publication) == tag_) return true;
  }
  return false;
}

}  // namespace armada::runtime
