// armada_inject: a rogue participant for tests. It joins a run's domain and, for --for seconds
// after --after seconds, writes malformed samples on armada's topics at about 50 Hz: non-finite
// joint states and commands, positions and commands claiming another arm's id, steps going
// backwards or from the future, a formation revision that is not rigid and one that rewrites
// revision 1. A correct run rejects and counts every one and is otherwise unchanged.
//
// By default its writers say nothing of whose they are, so every sample is refused as a foreign
// writer's (runtime/shared/topic_owner.hpp), whenever it comes. --as-owner makes each writer claim to be
// the topic's process, as an impersonator would, so the samples reach the checks of their
// content; such a rogue must start once the run is past step 0, whose well-formed samples it
// also writes.
//
// --try-writer TOPIC only tries to create a writer on one armada topic and exits 0 if DDS let it,
// 4 if DDS refused (e.g. DDS Security: NOT_ALLOWED_BY_SECURITY), printing the error.
#include <chrono>
#include <cmath>
#include <limits>
#include <thread>

#include <cstdio>

#include <CLI/CLI.hpp>

#include "armada/runtime/shared/topic_owner.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"

int main(int argc, char** argv) {
  CLI::App app{"armada_inject: writes malformed samples into a run (tests only)."};
  int domain = 0;
  std::string mode = "lockstep";
  double after_s = 1.0, for_s = 2.0;
  app.add_option("--domain", domain)->required();
  app.add_option("--mode", mode)->check(CLI::IsMember({"lockstep", "realtime"}));
  app.add_option("--after", after_s);
  app.add_option("--for", for_s);
  std::string try_writer;
  app.add_option("--try-writer", try_writer);
  bool as_owner = false;
  app.add_flag("--as-owner", as_owner);
  CLI11_PARSE(app, argc, argv);
  using namespace armada;
  const runtime::Mode m = mode == "realtime" ? runtime::Mode::kRealtime : runtime::Mode::kLockstep;
  if (!try_writer.empty()) {
    try {
      dds::Participant participant(domain);
      if (try_writer.rfind("armada_command_", 0) == 0) {
        dds::Topic<armada_wire_TorqueCommand> t(participant, armada_wire_TorqueCommand_desc, try_writer, runtime::per_step_qos(m));
        dds::Writer<armada_wire_TorqueCommand> w(participant, t);
      } else if (try_writer.rfind("armada_ee_", 0) == 0) {
        dds::Topic<armada_wire_EePosition> t(participant, armada_wire_EePosition_desc, try_writer, runtime::per_step_qos(m));
        dds::Writer<armada_wire_EePosition> w(participant, t);
      } else {
        std::fprintf(stderr, "--try-writer: armada_command_N or armada_ee_N\n");
        return 2;
      }
      std::printf("writer on %s created\n", try_writer.c_str());
      return 0;
    } catch (const std::exception& e) {
      std::printf("refused: %s\n", e.what());
      return 4;
    }
  }
  dds::Participant participant(domain);
  dds::Topic<armada_wire_JointState> state1(participant, armada_wire_JointState_desc, runtime::state_topic(1),
                                            runtime::per_step_qos(m));
  dds::Topic<armada_wire_TorqueCommand> command1(participant, armada_wire_TorqueCommand_desc,
                                                 runtime::command_topic(1), runtime::per_step_qos(m));
  dds::Topic<armada_wire_EePosition> ee2(participant, armada_wire_EePosition_desc, runtime::ee_topic(2),
                                         runtime::per_step_qos(m));
  dds::Topic<armada_wire_Formation> formation(participant, armada_wire_Formation_desc, runtime::kFormationTopic,
                                              runtime::formation_qos());
  const auto claim = [&](std::uint32_t role, std::uint32_t arm_id) {
    return as_owner ? runtime::owner_qos(role, arm_id) : dds::Qos{};
  };
  dds::Writer<armada_wire_JointState> state_writer(participant, state1, claim(armada_wire_ROLE_PLANT, 0));
  dds::Writer<armada_wire_TorqueCommand> command_writer(participant, command1, claim(armada_wire_ROLE_AGENT, 1));
  dds::Writer<armada_wire_EePosition> ee_writer(participant, ee2, claim(armada_wire_ROLE_AGENT, 2));
  dds::Writer<armada_wire_Formation> formation_writer(participant, formation, claim(armada_wire_ROLE_COORDINATOR, 0));

  std::this_thread::sleep_for(std::chrono::duration<double>(after_s));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(for_s);
  bool formations_sent = false;
  while (std::chrono::steady_clock::now() < until) {
    armada_wire_JointState s{};
    s.arm_id = 1;
    s.step = 1u << 30;
    s.q_rad[0] = nan;  // non-finite
    (void)state_writer.try_write(s);
    s.arm_id = 3;      // another arm's id, on arm 1's topic
    s.q_rad[0] = 0.1;
    (void)state_writer.try_write(s);

    armada_wire_TorqueCommand c{};
    c.arm_id = 1;
    c.step = 0;
    c.tau_nm[0] = std::numeric_limits<double>::infinity();  // non-finite
    (void)command_writer.try_write(c);
    c.tau_nm[0] = 1e9;  // huge but finite: refused only as a step gone backwards, never for its size
    (void)command_writer.try_write(c);
    c.tau_nm[0] = 1.0;
    c.step = 1u << 30;  // from the future
    (void)command_writer.try_write(c);
    c.step = 0;  // backwards, once the run is past step 0
    (void)command_writer.try_write(c);
    c.arm_id = 2;  // another arm's id
    (void)command_writer.try_write(c);

    armada_wire_EePosition p{};
    p.arm_id = 2;
    p.step = 0;  // backwards
    p.p_world_m[0] = 1.0;
    (void)ee_writer.try_write(p);
    p.p_world_m[1] = nan;  // non-finite
    (void)ee_writer.try_write(p);
    p.p_world_m[1] = 0.0;
    p.arm_id = 4;  // another arm's id
    (void)ee_writer.try_write(p);

    if (!formations_sent) {
      // Revision 1 rewritten, and a revision 9 on two edges among four arms (not rigid).
      armada_wire_FormationEdge edges[2] = {{1, 2, 0.5}, {3, 4, 0.5}};
      armada_wire_Formation f{};
      f.revision = 9;
      f.revisions_scheduled = 1;
      f.edges._buffer = edges;
      f.edges._length = f.edges._maximum = 2;
      (void)formation_writer.try_write(f);
      armada_wire_FormationEdge square[5] = {{1, 2, 0.3}, {2, 3, 0.3}, {3, 4, 0.3}, {4, 1, 0.3}, {1, 3, 0.3 * std::sqrt(2.0)}};
      f.revision = 1;
      f.edges._buffer = square;
      f.edges._length = f.edges._maximum = 5;
      (void)formation_writer.try_write(f);
      formations_sent = true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return 0;
}
