#include "armada/runtime/observe/watcher.hpp"

#include "armada/runtime/shared/adapters.hpp"

namespace armada::runtime {

Watcher::Watcher(const core::SystemSpec& spec, const std::string& scenario_name, int domain_id)
    : state_(spec, scenario_name, domain_id),
      participant_(domain_id),
      formation_topic_(participant_, armada_wire_Formation_desc, kFormationTopic, formation_qos()),
      status_topic_(participant_, armada_wire_Status_desc, kStatusTopic, status_writer_qos()),
      formation_reader_(participant_, formation_topic_, formation_reader_qos()),
      board_(participant_, status_topic_) {
  for (const core::ArmSpec& arm : spec.arms) {
    Watch w;
    w.id = arm.id;
    w.topic = std::make_unique<dds::Topic<armada_wire_ArmWatch>>(participant_, armada_wire_ArmWatch_desc,
                                                                 watch_topic(arm.id), watch_qos());
    w.reader = std::make_unique<dds::Reader<armada_wire_ArmWatch>>(participant_, *w.topic, watch_qos());
    w.owner = std::make_unique<TopicOwner>(armada_wire_ROLE_AGENT, arm.id);
    watches_.push_back(std::move(w));
  }
}

void Watcher::poll() {
  const std::int64_t now = steady_now_ns();
  board_.poll();
  std::lock_guard lock(mutex_);
  for (Watch& w : watches_) {
    (void)w.reader->take_with([&](const armada_wire_ArmWatch& sample, const dds_sample_info_t& info) {
      if (w.owner->wrote(w.reader->handle(), info) && check(sample, w.id) == nullptr) state_.take_watch(sample, now);
      else ++rejected_;
    });
  }
  (void)formation_reader_.take_with([&](const armada_wire_Formation& f, const dds_sample_info_t& info) {
    if (formation_owner_.wrote(formation_reader_.handle(), info)) state_.take_revision(from_wire(f));
    else ++rejected_;
  });
  state_.take_processes(board_.present(), SteadyClock::now());
}

std::string Watcher::state_json() {
  std::lock_guard lock(mutex_);
  return state_.state_json(steady_now_ns());
}

double Watcher::t_s() {
  std::lock_guard lock(mutex_);
  return state_.t_s();
}

std::optional<double> Watcher::max_error_m() {
  std::lock_guard lock(mutex_);
  return state_.max_error_m();
}

}  // namespace armada::runtime
