#include "armada/runtime/shared/qos.hpp"

#include <string>

namespace armada::runtime {

dds::Qos watch_qos() {
  dds::Qos q;
  q.best_effort().keep_last(1).volatile_();
  return q;
}

dds::Qos per_step_qos(Mode mode) {
  dds::Qos q;
  if (mode == Mode::kLockstep) {
    q.reliable(DDS_SECS(1)).keep_last(1).transient_local();
  } else {
    q.best_effort().keep_last(1).volatile_();
  }
  q.liveliness_automatic(kPerStepLease);
  return q;
}

dds::Qos per_step_reader_qos(Mode mode) {
  dds::Qos q = per_step_qos(mode);
  if (mode == Mode::kLockstep) {
    // KEEP_ALL: a burst of stray samples on an arm's instance cannot push the genuine one out
    // before it is taken (lockstep would wait for it forever). The limit bounds memory under a
    // flood; past it a reliable sample is refused and resent, never lost.
    q.keep_all().resource_limits(4096, 64, 1024);
  } else {
    q.keep_last(32);  // real time: a lost sample is superseded next tick; the watchdog covers more
  }
  return q;
}

dds::Qos formation_qos() {
  dds::Qos q;
  q.reliable(DDS_SECS(1)).keep_last(1).transient_local();
  return q;
}

dds::Qos formation_reader_qos() {
  dds::Qos q = formation_qos();
  // KEEP_ALL, as per_step_reader_qos: a stray writer's revision 1 is the same instance as the
  // coordinator's, and with KEEP_LAST 1 it replaced the coordinator's before it was taken (an
  // agent then never had the formation). The limit bounds memory under a flood; past it a
  // reliable sample is refused and resent, never lost.
  q.keep_all().resource_limits(4096, DDS_LENGTH_UNLIMITED, 64);
  return q;
}

dds::Qos status_writer_qos() {
  dds::Qos q;
  q.reliable(DDS_SECS(1)).keep_last(1).transient_local().liveliness_automatic(DDS_MSECS(1000));
  return q;
}

dds::Qos status_reader_qos() {
  dds::Qos q;
  q.reliable(DDS_SECS(1)).keep_last(16).transient_local().liveliness_automatic(DDS_MSECS(1000));
  q.partition("*");
  return q;
}

dds::Qos status_writer_qos(std::uint32_t role, std::uint32_t arm_id) {
  dds::Qos q = status_writer_qos();
  q.partition(status_partition(role, arm_id));
  return q;
}

dds::Qos agent_status_reader_qos(std::uint32_t arm_id) {
  dds::Qos q = status_reader_qos();
  q.partitions({status_partition(armada_wire_ROLE_PLANT, 0), status_partition(armada_wire_ROLE_AGENT, arm_id)});
  return q;
}

}  // namespace armada::runtime
