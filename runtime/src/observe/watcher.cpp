#include "armada/runtime/observe/watcher.hpp"

#include "armada/runtime/shared/adapters.hpp"

namespace armada::runtime {

struct Watcher::Own {
  Own(int domain_id, std::optional<std::string> dds_config)
      : participant(domain_id, std::move(dds_config)),
        formation_topic(participant, armada_wire_Formation_desc, kFormationTopic, formation_qos()),
        status_topic(participant, armada_wire_Status_desc, kStatusTopic, status_writer_qos()),
        board(participant, status_topic) {}

  dds::Participant participant;
  dds::Topic<armada_wire_Formation> formation_topic;
  dds::Topic<armada_wire_Status> status_topic;
  StatusBoard board;
};

Watcher::Watcher(const core::SystemSpec& spec, const std::string& scenario_name, int domain_id,
                 std::optional<std::string> dds_config)
    : state_(spec, scenario_name, domain_id), own_(std::make_unique<Own>(domain_id, std::move(dds_config))) {
  board_ = &own_->board;
  subscribe(spec, own_->participant, own_->formation_topic, FormationReader::kRead);
}

Watcher::Watcher(const core::SystemSpec& spec, const std::string& scenario_name, int domain_id, Node& node,
                 FormationReader formation)
    : state_(spec, scenario_name, domain_id) {
  board_ = &node.board;
  subscribe(spec, node.participant, node.formation_topic, formation);
}

Watcher::~Watcher() = default;

void Watcher::subscribe(const core::SystemSpec& spec, const dds::Participant& participant,
                        const dds::Topic<armada_wire_Formation>& formation_topic, FormationReader formation) {
  if (formation == FormationReader::kRead) {
    formation_reader_ = std::make_unique<dds::Reader<armada_wire_Formation>>(participant, formation_topic,
                                                                             formation_reader_qos());
  }
  for (const core::ArmSpec& arm : spec.arms) {
    Watch w;
    w.id = arm.id;
    w.topic = std::make_unique<dds::Topic<armada_wire_ArmWatch>>(participant, armada_wire_ArmWatch_desc,
                                                                 watch_topic(arm.id), watch_qos());
    w.reader = std::make_unique<dds::Reader<armada_wire_ArmWatch>>(participant, *w.topic, watch_qos());
    w.owner = std::make_unique<TopicOwner>(armada_wire_ROLE_AGENT, arm.id);
    watches_.push_back(std::move(w));
  }
}

void Watcher::poll(const WatcherHooks& hooks) {
  const std::int64_t now = steady_now_ns();
  if (own_) board_->poll();  // its own board; a node's is its process's to poll
  std::lock_guard lock(mutex_);
  for (Watch& w : watches_) {
    (void)w.reader->take_with([&](const armada_wire_ArmWatch& sample, const dds_sample_info_t& info) {
      if (!w.owner->wrote(w.reader->handle(), info) || check(sample, w.id) != nullptr) return (void)++rejected_;
      state_.take_watch(sample, now);
      if (hooks.on_watch) hooks.on_watch(sample);
    });
  }
  if (formation_reader_) {
    (void)formation_reader_->take_with([&](const armada_wire_Formation& f, const dds_sample_info_t& info) {
      if (!formation_owner_.wrote(formation_reader_->handle(), info)) return (void)++rejected_;
      state_.take_revision(from_wire(f));
      if (hooks.on_formation) hooks.on_formation(f);
    });
  }
  state_.take_processes(board_->present(), SteadyClock::now());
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
