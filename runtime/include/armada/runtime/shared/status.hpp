// Life cycle and presence over the Status topic. Every process publishes its state on changes
// and as a heartbeat; a StatusBoard remembers what it heard, so a process can tell which peers
// are present, ready or done, and whether another agent already serves its arm id.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "armada/runtime/shared/peers.hpp"
#include "armada/runtime/shared/qos.hpp"

namespace armada::runtime {

class StatusPublisher {
 public:
  StatusPublisher(const dds::Participant& participant, const dds::Topic<armada_wire_Status>& topic,
                  Identity identity);

  // Publishes now (a state change); returns false if DDS refused the write.
  bool publish(std::uint32_t state, std::uint64_t step, std::uint32_t revision,
               const std::string& text = {});
  // Republishes the last state when a heartbeat period has passed; cheap to call every step.
  void heartbeat();
  // Republishes the last state now, with the progress set since (the heartbeat period then
  // starts again).
  void send_now();
  // Updates the step and revision the next heartbeat reports (no publish): observers follow a
  // run's progress from heartbeats.
  void progress(std::uint64_t step, std::uint32_t revision) {
    last_.step = step;
    last_.formation_revision = revision;
  }
  // The scenario digests every later status carries (see Status.scenario_digest).
  void set_digests(const std::uint64_t* digests, std::size_t count, std::size_t first = 0);
  // Sets the text the next heartbeat carries (e.g. "plant lost"), without a state change.
  void note(const std::string& text);
  [[nodiscard]] const Identity& identity() const { return identity_; }

 private:
  dds::Writer<armada_wire_Status> writer_;
  Identity identity_;
  armada_wire_Status last_{};
  SteadyClock::time_point last_sent_{};
};

class StatusBoard {
 public:
  // qos: status_reader_qos() hears every process, agent_status_reader_qos(id) what an agent needs.
  StatusBoard(const dds::Participant& participant, const dds::Topic<armada_wire_Status>& topic,
              const dds::Qos& qos = status_reader_qos());

  // Takes what arrived; call regularly.
  void poll();
  // Peers heard within kPresenceTimeout.
  [[nodiscard]] std::vector<PeerStatus> present() const;
  // Agents for these arm ids that are READY or RUNNING; the ids missing.
  [[nodiscard]] std::vector<std::uint32_t> agents_not_ready(const std::vector<std::uint32_t>& ids) const;
  // Another live agent serving `self.arm_id` that started before `self` (the older one keeps it).
  [[nodiscard]] const PeerStatus* older_agent_with_same_id(const Identity& self) const;
  // A live plant other than `self` (another run's, on this domain), if one is present.
  [[nodiscard]] const PeerStatus* other_plant(const Identity& self) const;
  // The plant's latest state, if a plant is present.
  [[nodiscard]] const PeerStatus* plant() const;
  [[nodiscard]] bool coordinator_ready() const;
  // A recorder that hears every writer it records (armada run --record waits for it).
  [[nodiscard]] bool recorder_ready() const;
  // The newest present agent of arm `id`, and the newest present coordinator.
  [[nodiscard]] const PeerStatus* agent(std::uint32_t id) const;
  [[nodiscard]] const PeerStatus* coordinator() const;
  // Wakes `waitset` when status samples arrive.
  void attach_to(dds::WaitSet& waitset, dds_attach_t tag);
  // Samples refused because their writer's partition is not the one of the role they claim.
  [[nodiscard]] std::uint64_t rejected() const { return rejected_; }

 private:
  bool from_its_partition(const armada_wire_Status& s, dds_instance_handle_t writer);

  dds::Reader<armada_wire_Status> reader_;
  std::map<dds_instance_handle_t, std::string> writer_partition_;  // its only partition; "" if not one
  std::uint64_t rejected_ = 0;
  std::map<std::tuple<std::uint32_t, std::uint32_t, std::uint64_t>, PeerStatus> peers_;
};

}  // namespace armada::runtime
