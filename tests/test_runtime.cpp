// runtime/ pieces that need no other process: real-time scheduling requests, CPU lists, the
// DDS profile overlay, and readers whose listeners deliver on Cyclone's thread.
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <limits>
#include <chrono>
#include <thread>

#include <cmath>

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sched.h>
#include <sys/socket.h>
#include <unistd.h>

#include "armada/io/scenario.hpp"
#include "armada/runtime/shared/adapters.hpp"
#include "armada/runtime/shared/domain_lease.hpp"
#include "armada/runtime/shared/plant_presence.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/rejections.hpp"
#include "armada/runtime/plant/scenario_check.hpp"
#include "armada/runtime/shared/realtime.hpp"
#include "armada/runtime/observe/tcp_listen.hpp"
#include "armada/runtime/observe/view_state.hpp"
#include "armada/runtime/shared/topic_owner.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"

namespace armada::runtime {
namespace {

TEST(CpuList, ParsesNumbersAndRangesAndNamesWhatIsWrong) {
  EXPECT_EQ(parse_cpu_list("0"), std::vector<int>{0});
  if (std::thread::hardware_concurrency() >= 2) {
    EXPECT_EQ(parse_cpu_list("0-1"), (std::vector<int>{0, 1}));
  }
  for (const char* bad : {"", "a", "1-", "-1", "0,,1", "1-0", "999"}) {
    EXPECT_THROW((void)parse_cpu_list(bad), std::invalid_argument) << bad;
  }
  const auto message = [](const char* list) {
    try {
      (void)parse_cpu_list(list);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message("0,x").find("'x'"), std::string::npos) << message("0,x");
  EXPECT_EQ(message("1-0"), "CPU list '1-0': '1-0' runs backwards: write the range low to high, 0-1");
  EXPECT_NE(message("999").find("outside this host's CPUs"), std::string::npos) << message("999");
}

TEST(Scheduling, PriorityZeroChangesNothing) {
  const int before = sched_getscheduler(0);
  const SchedulingResult r = apply_scheduling({.priority = 0, .cpus = {}, .lock_memory = true});
  EXPECT_FALSE(r.fifo);
  EXPECT_FALSE(r.memory_locked);
  EXPECT_TRUE(r.problem.empty()) << r.problem;
  EXPECT_EQ(sched_getscheduler(0), before);
}

TEST(Scheduling, EachModeHasItsDefaultPriorityAndAnExplicitOneWins) {
  CommonOptions options;  // --rt-priority not given: the sentinel -1
  options.shared.mode = "realtime";
  EXPECT_EQ(effective_rt_priority(options), kDefaultRealtimePriority);
  options.shared.mode = "lockstep";
  // Lockstep is CPU-bound: at SCHED_FIFO by default it would starve the host's normal work.
  EXPECT_EQ(effective_rt_priority(options), 0);
  EXPECT_EQ(kDefaultLockstepPriority, 0);
  // The priority the docs suggest for a faster lockstep run never takes the CPU from a real-time one.
  EXPECT_GT(kSuggestedLockstepPriority, 0);
  EXPECT_LT(kSuggestedLockstepPriority, kDefaultRealtimePriority);
  options.shared.rt_priority = 0;
  EXPECT_EQ(effective_rt_priority(options), 0);
  options.shared.rt_priority = 7;
  options.shared.mode = "realtime";
  EXPECT_EQ(effective_rt_priority(options), 7);
}

TEST(Scheduling, TheLoopsProcessesTakeTheModesPriorityTheRecorderInLockstepOnly) {
  const ProcessInfo plant{.program = "armada-plant", .about = "", .log_name = {}, .in_the_loop = true};
  const ProcessInfo recorder{
      .program = "armada record", .about = "", .log_name = {}, .in_the_loop = false, .keeps_up_in_lockstep = true};
  const ProcessInfo coordinator{.program = "armada-coordinator", .about = "", .log_name = {}};
  EXPECT_TRUE(takes_the_loop_priority(plant, Mode::kLockstep));
  EXPECT_TRUE(takes_the_loop_priority(plant, Mode::kRealtime));
  EXPECT_TRUE(takes_the_loop_priority(recorder, Mode::kLockstep));
  EXPECT_FALSE(takes_the_loop_priority(recorder, Mode::kRealtime));  // an observer below a real-time loop
  EXPECT_FALSE(takes_the_loop_priority(coordinator, Mode::kLockstep));
  EXPECT_FALSE(takes_the_loop_priority(coordinator, Mode::kRealtime));
}

TEST(Scheduling, AnImpossiblePriorityIsRefusedInOneLine) {
  const auto refusal = realtime_refusal(200);
  ASSERT_TRUE(refusal.has_value());
  EXPECT_NE(refusal->find("outside SCHED_FIFO"), std::string::npos) << *refusal;
  EXPECT_EQ(refusal->find('\n'), std::string::npos);
}

TEST(Scheduling, RefusalOrFifoOnAThreadOfItsOwn) {
  // Either the kernel grants SCHED_FIFO (root, CAP_SYS_NICE) or the refusal says why; the
  // probing thread leaves the caller's scheduling as it was.
  const int before = sched_getscheduler(0);
  const auto refusal = realtime_refusal(10);
  if (refusal) {
    EXPECT_NE(refusal->find("SCHED_FIFO"), std::string::npos) << *refusal;
  }
  EXPECT_EQ(sched_getscheduler(0), before);
}

TEST(Scheduling, TheThreadsSectionNamesOnlyThreadsCycloneAccepts) {
  const std::string xml = thread_scheduling_xml(42);
  // Cyclone 0.10 refuses a domain whose config names an unknown thread (recvUC is one).
  EXPECT_EQ(xml.find("recvUC"), std::string::npos);
  EXPECT_NE(xml.find("<Thread Name=\"recv\"><Scheduling><Class>realtime</Class><Priority>42</Priority>"),
            std::string::npos);
}

TEST(Scheduling, CycloneRunsItsThreadsAtThePriorityTheOverlayGives) {
  // Where SCHED_FIFO is refused, Cyclone would abort on creating such a thread: that is why the
  // overlay is only set once the priority has been granted.
  if (const auto refusal = realtime_refusal(10)) GTEST_SKIP() << *refusal;
  const DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  dds::Participant participant(lease.domain_id(), dds::loopback_config() + "," + thread_scheduling_xml(10));
  EXPECT_GT(participant.handle(), 0);
}

// Restores CYCLONEDDS_URI and removes the profile, however the test ends.
class ProfileInCycloneddsUri {
 public:
  explicit ProfileInCycloneddsUri(const std::string& path) : path_(path) {
    if (const char* before = std::getenv("CYCLONEDDS_URI")) saved_ = before;
    std::ofstream(path_) << dds::loopback_config();
    ::setenv("CYCLONEDDS_URI", ("file://" + path_).c_str(), 1);
  }
  ~ProfileInCycloneddsUri() {
    if (saved_) {
      ::setenv("CYCLONEDDS_URI", saved_->c_str(), 1);
    } else {
      ::unsetenv("CYCLONEDDS_URI");
    }
    std::remove(path_.c_str());
  }
  ProfileInCycloneddsUri(const ProfileInCycloneddsUri&) = delete;
  ProfileInCycloneddsUri& operator=(const ProfileInCycloneddsUri&) = delete;

 private:
  std::string path_;
  std::optional<std::string> saved_;
};

TEST(Scheduling, TheOverlayAddsToAProfileGivenInCycloneddsUri) {
  // A host's profile comes in CYCLONEDDS_URI (multi-host, DDS Security, the systemd units); the
  // real-time overlay is added to it. Cyclone does not expand "${CYCLONEDDS_URI}" in the list
  // dds_create_domain is given, so such a process could not start at SCHED_FIFO until the value
  // itself went in. The overlay here asks for default scheduling: it needs no privilege.
  const ProfileInCycloneddsUri profile(::testing::TempDir() + "armada-overlay-profile.xml");
  const std::string overlay =
      "<CycloneDDS xmlns=\"https://cdds.io/config\"><Domain id=\"any\"><Threads><Thread Name=\"tev\"><Scheduling>"
      "<Class>default</Class></Scheduling></Thread></Threads></Domain></CycloneDDS>";
  const std::optional<std::string> config = dds::default_config(overlay);
  ASSERT_TRUE(config.has_value());
  EXPECT_EQ(config->find("${"), std::string::npos) << *config;
  EXPECT_EQ(config->rfind("file://", 0), 0u) << *config;
  const DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  dds::Participant participant(lease.domain_id(), config);  // throws, naming dds_create_domain, if refused
  EXPECT_GT(participant.handle(), 0);
}

TEST(WatchTopic, SamplesEveryTwentyMillisecondsOfSimulatedTime) {
  EXPECT_EQ(watch_every_steps(1e-3), 20);
  EXPECT_EQ(watch_every_steps(5e-4), 40);
  EXPECT_EQ(watch_every_steps(0.05), 1);  // never less than every step
}

// A listener runs the callback for each sample without any thread of ours waiting (here the
// writer is in this process, so Cyclone delivers on the writing thread).
TEST(Listener, DeliversEverySampleAndNoneAfterClose) {
  const DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  dds::Participant participant(lease.domain_id());
  dds::Topic<armada_wire_EePosition> topic(participant, armada_wire_EePosition_desc, "armada_test_listener",
                                           per_step_qos(Mode::kLockstep));
  std::atomic<int> received{0};
  std::atomic<std::uint64_t> last_step{0};
  dds::Reader<armada_wire_EePosition>* reader_ptr = nullptr;
  dds::Reader<armada_wire_EePosition> reader(participant, topic, per_step_reader_qos(Mode::kLockstep), [&] {
    if (reader_ptr == nullptr) return;
    (void)reader_ptr->take_with([&](const armada_wire_EePosition& p) {
      last_step = p.step;
      ++received;
    });
  });
  reader_ptr = &reader;
  dds::Writer<armada_wire_EePosition> writer(participant, topic);
  ASSERT_TRUE(writer.wait_for_readers(1, DDS_SECS(5)));
  for (std::uint64_t k = 1; k <= 100; ++k) {
    armada_wire_EePosition p{};
    p.arm_id = 1;
    p.step = k;
    writer.write(p);
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (last_step.load() < k && std::chrono::steady_clock::now() < until) std::this_thread::yield();
  }
  EXPECT_EQ(received.load(), 100);  // reliable, and each one taken as it came
  EXPECT_EQ(last_step.load(), 100u);
  reader.close();
  const int after_close = received.load();
  armada_wire_EePosition p{};
  p.step = 101;
  writer.write(p);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(received.load(), after_close);  // closed: no callback any more
}

// A reader uses only the samples of the topic's own process: a writer that says (user_data) it
// is agent 2's, on agent 2's topic. An untagged writer and one claiming agent 3 are foreign,
// in this participant (local delivery) and in another one (Cyclone's receive path alike), and
// a writer is told apart by its own handle, not by its participant.
TEST(TopicOwner, OnlyTheWriterOfTheTopicsProcessIsUsed) {
  const DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  dds::Participant participant(lease.domain_id());
  dds::Participant other(lease.domain_id());
  dds::Topic<armada_wire_EePosition> topic(participant, armada_wire_EePosition_desc, "armada_test_owner",
                                           per_step_qos(Mode::kLockstep));
  dds::Topic<armada_wire_EePosition> other_topic(other, armada_wire_EePosition_desc, "armada_test_owner",
                                                 per_step_qos(Mode::kLockstep));
  dds::Reader<armada_wire_EePosition> reader(participant, topic, per_step_reader_qos(Mode::kLockstep));
  EXPECT_EQ(owner_tag(armada_wire_ROLE_AGENT, 2), "armada agent 2");
  // step: which writer wrote it.
  const dds::Writer<armada_wire_EePosition> own(participant, topic, owner_qos(armada_wire_ROLE_AGENT, 2));
  const dds::Writer<armada_wire_EePosition> untagged(participant, topic);
  const dds::Writer<armada_wire_EePosition> other_agent(participant, topic, owner_qos(armada_wire_ROLE_AGENT, 3));
  const dds::Writer<armada_wire_EePosition> remote_own(other, other_topic, owner_qos(armada_wire_ROLE_AGENT, 2));
  const dds::Writer<armada_wire_EePosition> remote_untagged(other, other_topic);
  const std::vector<const dds::Writer<armada_wire_EePosition>*> writers = {&own, &untagged, &other_agent, &remote_own,
                                                                          &remote_untagged};
  for (const auto* w : writers) ASSERT_TRUE(w->wait_for_readers(1, DDS_SECS(10)));
  TopicOwner owner(armada_wire_ROLE_AGENT, 2);
  EXPECT_EQ(owner.name(), "agent 2");
  std::map<std::uint64_t, int> used, refused;  // by step (writer), twice each: the second from the cache
  for (int round = 0; round < 2; ++round) {
    for (std::uint64_t k = 0; k < writers.size(); ++k) {
      armada_wire_EePosition p{};
      p.arm_id = 2;
      p.step = k;
      writers[k]->write(p);
    }
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    int taken = 0;
    while (taken < static_cast<int>(writers.size()) && std::chrono::steady_clock::now() < until) {
      taken += reader.take_with([&](const armada_wire_EePosition& p, const dds_sample_info_t& info) {
        ++(owner.wrote(reader.handle(), info) ? used : refused)[p.step];
      });
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ASSERT_EQ(taken, static_cast<int>(writers.size()));
  }
  EXPECT_EQ(used, (std::map<std::uint64_t, int>{{0, 2}, {3, 2}}));
  EXPECT_EQ(refused, (std::map<std::uint64_t, int>{{1, 2}, {2, 2}, {4, 2}}));
  EXPECT_TRUE(owner.matched(reader.handle()));
  EXPECT_FALSE(TopicOwner(armada_wire_ROLE_AGENT, 5).matched(reader.handle()));  // stray writers are not its
  // A handle no writer has (one gone before it was looked up) is foreign.
  dds_sample_info_t unknown{};
  unknown.publication_handle = 12345;
  EXPECT_FALSE(owner.wrote(reader.handle(), unknown));
}

// An agent tells a lost plant by its joint-state writer's liveliness. A stray participant's live
// writer on the same topic must not keep a dead plant alive: Cyclone's status counts every
// writer, the reader's WriterLiveliness says which. Here the plant's writer goes both ways a
// writer stops being alive: deleted (a plant ended), and silent past its lease (a plant killed
// or stuck, whose participant Cyclone still lists).
TEST(TopicOwner, AStrayWritersLivelinessDoesNotKeepADeadOwnerAlive) {
  const DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  dds::Participant participant(lease.domain_id());
  dds::Participant stray_participant(lease.domain_id());
  dds::Participant plant_participant(lease.domain_id());
  const auto topic_in = [](dds::Participant& p) {
    return dds::Topic<armada_wire_JointState>(p, armada_wire_JointState_desc, "armada_test_liveliness",
                                              per_step_qos(Mode::kLockstep));
  };
  auto topic = topic_in(participant);
  auto stray_topic = topic_in(stray_participant);
  auto plant_topic = topic_in(plant_participant);
  dds::Reader<armada_wire_JointState> reader(participant, topic, per_step_reader_qos(Mode::kLockstep), [] {});
  TopicOwner plant(armada_wire_ROLE_PLANT, 0);
  const auto wait_for = [&](auto&& done) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (!done() && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    return done();
  };
  const dds::Writer<armada_wire_JointState> stray(stray_participant, stray_topic);
  auto own = std::make_unique<dds::Writer<armada_wire_JointState>>(plant_participant, plant_topic,
                                                                   owner_qos(armada_wire_ROLE_PLANT, 0));
  ASSERT_TRUE(wait_for([&] { return reader.alive_writer_handles().size() == 2; }));
  EXPECT_EQ(reader.alive_writers(), 2u);
  EXPECT_TRUE(plant.alive(reader.handle(), reader.alive_writer_handles()));

  own.reset();  // the plant's writer deleted: the stray one lives on
  ASSERT_TRUE(wait_for([&] { return reader.alive_writer_handles().size() == 1; }));
  EXPECT_EQ(reader.alive_writers(), 1u);  // what the agent asked before: "alive"
  EXPECT_FALSE(plant.alive(reader.handle(), reader.alive_writer_handles()));

  // A plant's writer whose liveliness is asserted only by writing, silent after one sample.
  dds::Qos silent_qos = owner_qos(armada_wire_ROLE_PLANT, 0);
  silent_qos.liveliness_manual_by_topic(DDS_MSECS(200));
  const dds::Writer<armada_wire_JointState> silent(plant_participant, plant_topic, silent_qos);
  ASSERT_TRUE(silent.wait_for_readers(1, DDS_SECS(10)));
  silent.write(armada_wire_JointState{});
  ASSERT_TRUE(wait_for([&] { return plant.alive(reader.handle(), reader.alive_writer_handles()); }));
  // Its 200 ms lease runs out while it stays matched.
  ASSERT_TRUE(wait_for([&] { return !plant.alive(reader.handle(), reader.alive_writer_handles()); }));
  EXPECT_TRUE(plant.matched(reader.handle()));
  EXPECT_EQ(reader.alive_writers(), 1u);  // the stray one
}

// Cyclone calls the liveliness listener after releasing its reader's lock, so a lease running out
// (-1) and the writer's return (+1) may be delivered swapped: the writer's aliveness is the sum of
// its changes, whatever their order.
TEST(WriterLiveliness, ChangesDeliveredOutOfOrderSumToTheWritersState) {
  dds::WriterLiveliness live;
  live.update(7, +1);  // matched alive
  live.update(7, +1);  // back to alive, delivered before ...
  live.update(7, -1);  // ... the lease that ran out just before it
  EXPECT_EQ(live.alive(), std::vector<dds_instance_handle_t>{7});
  live.update(9, -1);  // another writer's loss, delivered before its being matched
  live.update(9, +1);
  EXPECT_EQ(live.alive(), std::vector<dds_instance_handle_t>{7});
  live.update(7, 0);  // matched not alive / unmatched while not alive: no change
  live.update(7, -1);
  EXPECT_TRUE(live.alive().empty());
}

// The live view's address and port are checked before it (or a run with --view) starts: each
// refusal names its cause. Only loopback is bound; 10.255.255.1 is refused by bind() itself (no
// traffic), and a malformed numeric address is never looked up over DNS.
TEST(TcpListen, SaysWhyAServerCouldNotListen) {
  EXPECT_EQ(tcp_listen_problem("127.0.0.1", 0), std::nullopt);
  const int held = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(held, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(held, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(held, 1), 0);
  socklen_t length = sizeof addr;
  ASSERT_EQ(::getsockname(held, reinterpret_cast<sockaddr*>(&addr), &length), 0);
  const int port = ntohs(addr.sin_port);
  EXPECT_EQ(tcp_listen_problem("127.0.0.1", port),
            "port " + std::to_string(port) + " on 127.0.0.1 is in use: choose another");
  ::close(held);
  EXPECT_EQ(tcp_listen_problem("", 8765), "--bind is empty: give an address, e.g. 127.0.0.1 (0.0.0.0 for every interface)");
  EXPECT_EQ(tcp_listen_problem("10.255.255.1", 8765), "--bind 10.255.255.1 is not an address of this host");
  const std::optional<std::string> malformed = tcp_listen_problem("999.1.1.1", 8765);
  ASSERT_TRUE(malformed.has_value());
  EXPECT_EQ(malformed->rfind("--bind 999.1.1.1 is not an address: ", 0), 0u) << *malformed;
}

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

TEST(Adapters, JointStateRoundTripsAndIsCheckedForIdAndFiniteness) {
  const core::ArmState state{core::Vec2(0.1, -0.2), core::Vec2(1.5, -2.5)};
  armada_wire_JointState s = to_wire(3, 42, 0.042, state, 7);
  EXPECT_EQ(s.arm_id, 3u);
  EXPECT_EQ(s.step, 42u);
  EXPECT_EQ(from_wire(s).q, state.q);
  EXPECT_EQ(from_wire(s).q_dot, state.q_dot);
  EXPECT_EQ(check(s, 3), nullptr);
  EXPECT_STREQ(check(s, 4), kWrongId);
  s.q_dot_rad_s[1] = kNan;
  EXPECT_STREQ(check(s, 3), kNonFinite);
  s.q_dot_rad_s[1] = 0;
  s.t_s = std::numeric_limits<double>::infinity();
  EXPECT_STREQ(check(s, 3), kNonFinite);
}

TEST(Adapters, CommandAndPositionRoundTripAndAreChecked) {
  const armada_wire_TorqueCommand c = to_wire(2, 9, core::Vec2(-3, 4), 1, 100, 200);
  EXPECT_EQ(torque_from_wire(c), core::Vec2(-3, 4));
  EXPECT_EQ(c.state_stamp_ns, 100);
  EXPECT_EQ(check(c, 2), nullptr);
  EXPECT_STREQ(check(c, 1), kWrongId);
  armada_wire_EePosition p = to_wire(5, 9, core::Vec2(1.25, -0.5), 0);
  EXPECT_EQ(position_from_wire(p), core::Vec2(1.25, -0.5));
  EXPECT_EQ(check(p, 5), nullptr);
  EXPECT_STREQ(check(p, 6), kWrongId);
  p.p_world_m[0] = kNan;
  EXPECT_STREQ(check(p, 5), kNonFinite);
}

TEST(Adapters, StepOrderAndIncidentEdges) {
  EXPECT_EQ(step_order(0, -1), StepOrder::kNew);
  EXPECT_EQ(step_order(5, 5), StepOrder::kRepeat);
  EXPECT_EQ(step_order(4, 5), StepOrder::kBackwards);
  const WireRevision r{.revision = 1, .t_effective_s = 0, .revisions_scheduled = 1,
                       .edges = {{1, 2, 0.4}, {2, 3, 0.5}, {3, 1, 0.6}}};
  std::vector<core::IncidentEdge> edges{{9, 9.0}};
  incident_edges(r, 1, edges);
  ASSERT_EQ(edges.size(), 2u);  // cleared first
  EXPECT_EQ(edges[0].neighbour, 2u);
  EXPECT_EQ(edges[1].neighbour, 3u);
  EXPECT_EQ(edges[1].distance_m, 0.6);
}

TEST(PlantPresence, LostByLivelinessBackByHeartbeatGoneAfterTheTimeout) {
  using namespace std::chrono_literals;
  PlantPresence p(5s);
  const SteadyClock::time_point t0{};
  EXPECT_EQ(p.update(t0, t0, false), PlantPresence::Event::kNone);  // writer not yet seen: not judged
  EXPECT_EQ(p.update(t0 + 1s, t0 + 1s, true), PlantPresence::Event::kNone);
  EXPECT_EQ(p.update(t0 + 2s, t0 + 1s, false), PlantPresence::Event::kLost);  // its writer died
  EXPECT_TRUE(p.lost());
  EXPECT_TRUE(p.lost_by_liveliness());
  EXPECT_EQ(p.update(t0 + 3s, t0 + 1s, false), PlantPresence::Event::kNone);  // an old heartbeat: not back
  EXPECT_EQ(p.update(t0 + 4s, t0 + 4s, false), PlantPresence::Event::kBack);  // its own word, writer lagging
  EXPECT_FALSE(p.lost());
  EXPECT_EQ(p.update(t0 + 5s, t0 + 5s, false), PlantPresence::Event::kNone);  // liveliness not trusted yet
  EXPECT_EQ(p.update(t0 + 5500ms, t0 + 5500ms, true), PlantPresence::Event::kNone);  // seen alive again
  EXPECT_EQ(p.update(t0 + 6s, std::nullopt, true), PlantPresence::Event::kLost);  // heartbeats stopped
  EXPECT_FALSE(p.lost_by_liveliness());
  EXPECT_EQ(p.update(t0 + 11s, std::nullopt, false), PlantPresence::Event::kNone);  // 5 s: not yet over
  EXPECT_EQ(p.update(t0 + 11s + 1ms, std::nullopt, false), PlantPresence::Event::kGone);
  EXPECT_EQ(p.times_lost(), 2u);
}

}  // namespace
}  // namespace armada::runtime

namespace armada::runtime {
namespace {

// A chosen domain's ports lie outside the kernel's ephemeral range, where another program's
// outgoing socket could hold one (CI: a plant failed to bind 42151 on domain 139).
TEST(DomainLease, AChosenDomainsPortsAreClearOfTheEphemeralRange) {
  for (const int first : {139, 150, 214}) {  // inside the default range (102-214)
    const DomainLease lease(first);
    EXPECT_TRUE(domain_ports_clear_of_ephemeral_range(lease.domain_id())) << "from " << first << ": " << lease.domain_id();
  }
  std::ifstream range_file("/proc/sys/net/ipv4/ip_local_port_range");
  int low = 0, high = 0;
  if (!(range_file >> low >> high) || low != 32768 || high != 60999) GTEST_SKIP() << "not the kernel's default range";
  EXPECT_TRUE(domain_ports_clear_of_ephemeral_range(100));   // 32400-32649
  EXPECT_FALSE(domain_ports_clear_of_ephemeral_range(101));  // 32650-32899
  EXPECT_FALSE(domain_ports_clear_of_ephemeral_range(214));  // 60900-61149
  EXPECT_TRUE(domain_ports_clear_of_ephemeral_range(215));   // 61150-61399
  const std::string why = domain_ports_conflict(139);
  EXPECT_NE(why.find("ports 42150-42399 lie in this host's ephemeral port range 32768-60999"), std::string::npos) << why;
  EXPECT_NE(why.find("domains 1-100 avoid it"), std::string::npos) << why;
}

TEST(DomainLease, AnExplicitDomainHeldElsewhereIsRefusedNamingTheHolder) {
  const DomainLease first(1 + static_cast<int>(::getpid() % 200));
  // A second lease of the same id (another open file: flock conflicts even within a process).
  try {
    const DomainLease second(first.domain_id(), DomainLease::Exactly{});
    FAIL() << "domain " << first.domain_id() << " leased twice";
  } catch (const DomainInUse& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("is in use by another armada run"), std::string::npos) << what;
    EXPECT_NE(what.find("pid " + std::to_string(::getpid())), std::string::npos) << what;
  }
  EXPECT_THROW(DomainLease(231, DomainLease::Exactly{}), DomainInUse);
  // An automatic lease skips it.
  const DomainLease other(first.domain_id());
  EXPECT_NE(other.domain_id(), first.domain_id());
}

}  // namespace
}  // namespace armada::runtime


namespace armada::runtime {
namespace {

io::LoadedScenario case1(const std::string& from = "", const std::string& to = "") {
  std::ifstream in(std::string(ARMADA_SOURCE_DIR) + "/scenarios/paper-case1.txtpb");
  std::stringstream text;
  text << in.rdbuf();
  std::string s = text.str();
  if (!from.empty()) s.replace(s.find(from), from.size(), to);
  return io::parse_scenario(s, "case1");
}

armada_wire_Status announced_by(const core::SystemSpec& spec, std::size_t arm) {
  armada_wire_Status s{};
  const core::ArmDigests d = core::arm_digests(spec, arm);
  std::copy(d.begin(), d.end(), s.scenario_digest);
  s.scenario_digest[kFormationDigestSlot] = core::formation_digest(spec);
  return s;
}

TEST(ScenarioCheck, TheSameFileAgreesAndEachChangedPartIsNamed) {
  const core::SystemSpec plant = case1().spec;
  for (std::size_t i = 0; i < 4; ++i) EXPECT_FALSE(agent_mismatch(plant, i, announced_by(plant, i))) << i;
  EXPECT_FALSE(coordinator_mismatch(plant, announced_by(plant, 0)));
  const struct {
    std::string from, to, part;
  } changes[] = {
      {"gains { kp: 800 kd: 600 }", "gains { kp: 801 kd: 600 }", "gains"},
      {"base { x: 5 y: 0 }", "base { x: 5.001 y: 0 }", "base"},
      {"arms { id: 2 actuation: FULLY_ACTUATED", "arms { id: 2 actuation: PASSIVE_ACTIVE", "actuation"},
      {"control_period_s: 0.001", "control_period_s: 0.0005", "control period"},
      {"seed: 1", "seed: 2", "network section"},
  };
  for (const auto& c : changes) {
    const core::SystemSpec other = case1(c.from, c.to).spec;
    const auto why = agent_mismatch(plant, 1, announced_by(other, 1));
    ASSERT_TRUE(why.has_value()) << c.part;
    EXPECT_NE(why->find("agent 2"), std::string::npos) << *why;
    EXPECT_NE(why->find(c.part), std::string::npos) << *why;
  }
  const core::SystemSpec resized = case1("tail: 1 head: 2 distance_m: 0.4", "tail: 1 head: 2 distance_m: 0.41").spec;
  const auto why = coordinator_mismatch(plant, announced_by(resized, 0));
  ASSERT_TRUE(why.has_value());
  EXPECT_NE(why->find("formation schedule differs"), std::string::npos) << *why;
  EXPECT_FALSE(agent_mismatch(plant, 0, armada_wire_Status{}));  // announced none: not judged
}

}  // namespace
}  // namespace armada::runtime

#include "armada/runtime/agent/agent_step.hpp"

namespace armada::runtime {
namespace {

// Arm 1 of Case 1 with neighbours 2, 3 and 4 (the square and its diagonal).
struct AgentStepFixture {
  io::LoadedScenario scenario = case1();
  FormationBook book;
  AgentStepFixture() {
    WireRevision r{.revision = 1, .t_effective_s = 0, .revisions_scheduled = 1, .edges = {}};
    for (const core::Edge& e : scenario.spec.formations.front().edges) {
      r.edges.push_back({scenario.spec.arms[static_cast<std::size_t>(e.tail)].id,
                         scenario.spec.arms[static_cast<std::size_t>(e.head)].id, e.distance_m});
    }
    std::string why;
    EXPECT_TRUE(book.offer(r, &why)) << why;
  }
  AgentStep make(Mode mode, std::chrono::nanoseconds wait = std::chrono::nanoseconds(0)) const {
    return AgentStep(scenario.spec.arms[0], scenario.spec.network, 1e-3, {2, 3, 4}, std::nullopt,
                     AgentStepConfig{.mode = mode, .neighbour_wait = wait, .watch_every = 20});
  }
  armada_wire_JointState state(std::int64_t k) const {
    return to_wire(1, k, 1e-3 * static_cast<double>(k), scenario.spec.arms[0].initial, 0);
  }
  static armada_wire_EePosition position(std::uint32_t id, std::int64_t k) { return to_wire(id, k, core::Vec2(1, 1), 0); }
};

TEST(AgentStep, LockstepSendsThePositionAtOnceAndTheCommandWhenEveryNeighbourIsIn) {
  const AgentStepFixture f;
  AgentStep agent = f.make(Mode::kLockstep);
  AgentOutbox out;
  EXPECT_EQ(agent.take_state(f.state(0), 0), StepOrder::kNew);
  agent.step(f.book, 0, 0, out);
  ASSERT_TRUE(out.ee.has_value());
  EXPECT_FALSE(out.watch.has_value());  // it goes with the command, which says how old its data was
  EXPECT_FALSE(out.command.has_value());
  for (std::uint32_t n : {2u, 3u}) {
    (void)agent.take_neighbour(n, f.position(n, 0), 0);
    AgentOutbox more;
    agent.step(f.book, 0, 0, more);
    EXPECT_FALSE(more.ee.has_value());  // once per state
    EXPECT_FALSE(more.command.has_value()) << "after neighbour " << n;
  }
  (void)agent.take_neighbour(4, f.position(4, 0), 0);
  AgentOutbox last;
  agent.step(f.book, 0, 0, last);
  ASSERT_TRUE(last.command.has_value());
  EXPECT_EQ(last.command->step, 0u);
  // Step 0 is a watch step: the state answered, the position sent, each neighbour's age.
  ASSERT_TRUE(last.watch.has_value());
  EXPECT_EQ(last.watch->step, 0u);
  EXPECT_EQ(last.watch->p_world_m[0], out.ee->p_world_m[0]);
  EXPECT_EQ(last.watch->q_rad[1], f.state(0).q_rad[1]);
  ASSERT_EQ(last.watch->neighbours._length, 3u);
  for (std::uint32_t i = 0; i < 3; ++i) EXPECT_EQ(last.watch->neighbours._buffer[i].steps_behind, 0) << i;
  EXPECT_EQ(check(*last.watch, 1), nullptr);
  EXPECT_NE(check(*last.watch, 2), nullptr);  // on another arm's topic
  EXPECT_EQ(agent.take_state(f.state(0), 0), StepOrder::kRepeat);
  EXPECT_EQ(agent.take_neighbour(4, f.position(4, 0), 0), StepOrder::kRepeat);
  (void)agent.take_state(f.state(3), 0);
  EXPECT_EQ(agent.take_state(f.state(2), 0), StepOrder::kBackwards);
}

TEST(AgentStep, RealTimeNeighbourWaitEndsAtItsDeadline) {
  const AgentStepFixture f;
  AgentStep agent = f.make(Mode::kRealtime, std::chrono::microseconds(300));
  (void)agent.take_state(f.state(5), 1'000'000);
  AgentOutbox out;
  agent.step(f.book, 1'000'000, 0, out);
  EXPECT_TRUE(out.ee.has_value());
  EXPECT_FALSE(out.command.has_value());  // waiting for the neighbours' step-5 positions
  ASSERT_TRUE(agent.next_deadline_ns().has_value());
  EXPECT_EQ(*agent.next_deadline_ns(), 1'300'000);
  AgentOutbox early;
  agent.step(f.book, 1'299'999, 0, early);
  EXPECT_FALSE(early.command.has_value());
  AgentOutbox due;
  agent.step(f.book, 1'300'000, 0, due);
  ASSERT_TRUE(due.command.has_value());  // with the neighbours' latest (none yet: edges left out)
  EXPECT_FALSE(agent.next_deadline_ns().has_value());

  AgentStep eager = f.make(Mode::kRealtime);  // --neighbour-wait 0: the command at once
  (void)eager.take_state(f.state(5), 1'000'000);
  AgentOutbox now;
  eager.step(f.book, 1'000'000, 0, now);
  EXPECT_TRUE(now.command.has_value());
}

TEST(AgentStep, RealTimeAnswersAStateOnlyOnceItsEmulatedDelayHasPassed) {
  AgentStepFixture f;
  f.scenario.spec.network.plant_to_agent.delay_s = 0.0005;  // 500 µs on the plant → agent link
  AgentStep agent = f.make(Mode::kRealtime);
  (void)agent.take_state(f.state(7), 2'000'000);
  AgentOutbox before;
  agent.step(f.book, 2'400'000, 0, before);
  EXPECT_FALSE(before.ee.has_value());
  ASSERT_TRUE(agent.next_deadline_ns().has_value());
  EXPECT_EQ(*agent.next_deadline_ns(), 2'500'000);
  AgentOutbox after;
  agent.step(f.book, 2'500'000, 0, after);
  ASSERT_TRUE(after.command.has_value());
  EXPECT_EQ(after.command->step, 7u);
}

TEST(AgentStep, WhileThePlantIsLostTheStateStaysPendingAndIsAnsweredWhenItIsBack) {
  const AgentStepFixture f;
  AgentStep agent = f.make(Mode::kLockstep);
  agent.set_plant_lost(true);
  (void)agent.take_state(f.state(0), 0);
  AgentOutbox lost;
  agent.step(f.book, 0, 0, lost);
  EXPECT_FALSE(lost.ee.has_value());
  agent.set_plant_lost(false);
  AgentOutbox back;
  agent.step(f.book, 0, 0, back);
  EXPECT_TRUE(back.ee.has_value());
}

}  // namespace
}  // namespace armada::runtime

namespace armada::runtime {
namespace {

WireRevision square(std::uint32_t number, double t_s, double side, std::uint32_t scheduled = 2) {
  return WireRevision{.revision = number, .t_effective_s = t_s, .revisions_scheduled = scheduled,
                      .edges = {{1, 2, side}, {2, 3, side}, {3, 4, side}, {4, 1, side}, {1, 3, side * std::sqrt(2.0)}}};
}

// The live view's state: nothing drawn before samples, edges measured once both ends are in,
// links graded by how far behind the neighbour's data was.
TEST(ViewState, ReportsArmsEdgesAndLinkHealthFromWatchSamples) {
  const AgentStepFixture f;
  ViewState view(f.scenario.spec, "paper-case1", 7);
  for (const WireRevision& r : f.book.revisions()) view.take_revision(r);
  const std::string empty = view.state_json(0);
  EXPECT_NE(empty.find("\"p_world_m\":null"), std::string::npos) << empty;
  EXPECT_NE(empty.find("\"max_error_m\":null"), std::string::npos) << empty;
  EXPECT_NE(empty.find("\"scenario\":\"paper-case1\""), std::string::npos) << empty;

  const auto watch = [](std::uint32_t id, std::uint64_t step, double x, double y,
                        std::vector<armada_wire_NeighbourAge>& ages) {
    armada_wire_ArmWatch w{};
    w.arm_id = id;
    w.step = step;
    w.t_s = 1e-3 * static_cast<double>(step);
    w.p_world_m[0] = x;
    w.p_world_m[1] = y;
    w.formation_revision = 1;
    w.neighbours._buffer = ages.data();
    w.neighbours._length = w.neighbours._maximum = static_cast<std::uint32_t>(ages.size());
    return w;
  };
  // Arm 1 at the origin, arm 2 0.5 m away (edge 1-2 wants 0.4 m: error +0.1 m).
  std::vector<armada_wire_NeighbourAge> ages1 = {{2, 0}, {3, 5}, {4, -1}};
  std::vector<armada_wire_NeighbourAge> ages2 = {{1, 1000}};
  const std::uint64_t before = view.sequence();
  view.take_watch(watch(1, 100, 0.0, 0.0, ages1), 0);
  view.take_watch(watch(2, 100, 0.5, 0.0, ages2), 0);
  EXPECT_EQ(view.sequence(), before + 2);
  const std::string json = view.state_json(1'000'000);  // 1 ms later
  EXPECT_NE(json.find("\"head\":2,\"tail\":1"), std::string::npos) << json;
  EXPECT_NE(json.find("\"error_m\":0.09999999999999998"), std::string::npos) << json;
  EXPECT_NE(json.find("\"max_error_m\":null"), std::string::npos) << "not every edge's ends are in: " << json;
  EXPECT_NE(json.find("{\"age_s\":0.0,\"from\":2,\"state\":\"ok\",\"to\":1}"), std::string::npos) << json;
  EXPECT_NE(json.find("{\"age_s\":0.005,\"from\":3,\"state\":\"late\",\"to\":1}"), std::string::npos) << json;
  EXPECT_NE(json.find("{\"age_s\":null,\"from\":4,\"state\":\"lost\",\"to\":1}"), std::string::npos) << json;
  EXPECT_NE(json.find("{\"age_s\":1.0,\"from\":1,\"state\":\"lost\",\"to\":2}"), std::string::npos) << json;
  // With all four in (a 0.5 × 0.4 rectangle), the largest error is known: 0.5 − 0.4 on 1-2 and 3-4.
  std::vector<armada_wire_NeighbourAge> none;
  view.take_watch(watch(3, 100, 0.5, 0.4, none), 0);
  view.take_watch(watch(4, 100, 0.0, 0.4, none), 0);
  ASSERT_TRUE(view.max_error_m().has_value());
  EXPECT_DOUBLE_EQ(*view.max_error_m(), 0.5 - 0.4);
  EXPECT_DOUBLE_EQ(view.t_s(), 0.1);
  // An older step than the newest is a late duplicate: ignored.
  view.take_watch(watch(1, 99, 9.0, 9.0, ages1), 0);
  EXPECT_EQ(view.state_json(0).find("9.0"), std::string::npos);
  // Every link of an arm silent for longer than kStaleAfter is lost.
  const std::string later = view.state_json(std::chrono::nanoseconds(kStaleAfter).count() + 1'000'000);
  EXPECT_EQ(later.find("\"state\":\"ok\""), std::string::npos) << later;
}

TEST(FormationBook, TakesRepeatsRefusesRewritesAndKnowsWhenItIsComplete) {
  FormationBook book;
  std::string why;
  EXPECT_TRUE(book.offer(square(2, 10.0, 0.5), &why)) << why;
  EXPECT_FALSE(book.complete());  // revision 1 is missing
  EXPECT_EQ(book.at(5.0), nullptr);
  EXPECT_TRUE(book.offer(square(1, 0.0, 0.4), &why)) << why;
  EXPECT_TRUE(book.complete());
  EXPECT_EQ(book.at(9.999)->revision, 1u);
  EXPECT_EQ(book.at(10.0)->revision, 2u);
  EXPECT_TRUE(book.offer(square(1, 0.0, 0.4), &why));  // a restarted coordinator's repeat
  EXPECT_FALSE(book.offer(square(1, 0.0, 0.41), &why));  // a rewrite
  EXPECT_NE(why.find("revisions are never rewritten"), std::string::npos) << why;
  EXPECT_EQ(book.at(0.0)->edges.front().distance_m, 0.4);  // the book is as it was
}

TEST(FormationBook, InvalidRevisionsAreRefusedWithTheReason) {
  std::string why;
  FormationBook book;
  WireRevision r = square(1, 0.0, 0.4, 1);
  r.edges.pop_back();  // a square without its diagonal bends
  EXPECT_FALSE(book.offer(r, &why));
  EXPECT_NE(why.find("not rigid"), std::string::npos) << why;
  r = square(1, 0.0, 0.4, 1);
  r.edges[0].distance_m = -1;
  EXPECT_FALSE(book.offer(r, &why));
  EXPECT_NE(why.find("edge (1, 2) has distance -1"), std::string::npos) << why;
  r = square(1, 0.0, 0.4, 1);
  r.edges.push_back({2, 1, 0.4});
  EXPECT_FALSE(book.offer(r, &why));
  EXPECT_NE(why.find("twice"), std::string::npos) << why;
  r = square(0, 0.0, 0.4, 1);
  EXPECT_FALSE(book.offer(r, &why));
  EXPECT_NE(why.find("start at 1"), std::string::npos) << why;
}

TEST(Rejections, CountByReasonAndLogOnlyTheFirstFew) {
  std::ostringstream sink_text;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(sink_text);
  spdlog::logger log("test", sink);
  Rejections r("agent 1");
  for (int i = 0; i < 12; ++i) r.count(kNonFinite, "sample " + std::to_string(i), log);
  r.count(kWrongId, "other", log);
  EXPECT_EQ(r.total(), 13u);
  EXPECT_EQ(r.of(kNonFinite), 12u);
  EXPECT_EQ(r.of(kStepAhead), 0u);
  const std::string text = sink_text.str();
  EXPECT_NE(text.find("sample 4"), std::string::npos);
  EXPECT_EQ(text.find("sample 5"), std::string::npos) << text;  // a flood does not flood the log
  google::protobuf::RepeatedPtrField<record::Rejection> out;
  r.add_to(&out);
  ASSERT_EQ(out.size(), 2);
  EXPECT_EQ(out[0].process(), "agent 1");
}

}  // namespace
}  // namespace armada::runtime

#include "armada/runtime/shared/status.hpp"

namespace armada::runtime {
namespace {

// The status board, fed by publishers on one in-process domain: who is present and ready, the
// older of two agents for one arm, another run's plant.
TEST(StatusBoard, TellsReadinessDuplicatesAndAnotherPlant) {
  const DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  dds::Participant participant(lease.domain_id());
  dds::Topic<armada_wire_Status> topic(participant, armada_wire_Status_desc, kStatusTopic, status_writer_qos());
  StatusBoard board(participant, topic);
  StatusPublisher first_agent(participant, topic, make_identity(armada_wire_ROLE_AGENT, 1));
  std::this_thread::sleep_for(std::chrono::milliseconds(2));  // a later start time
  StatusPublisher second_agent(participant, topic, make_identity(armada_wire_ROLE_AGENT, 1));
  StatusPublisher plant(participant, topic, make_identity(armada_wire_ROLE_PLANT, 0));
  StatusPublisher other_plant(participant, topic, make_identity(armada_wire_ROLE_PLANT, 0));
  ASSERT_TRUE(first_agent.publish(armada_wire_STATE_READY, 0, 0));
  ASSERT_TRUE(second_agent.publish(armada_wire_STATE_STARTING, 0, 0));
  ASSERT_TRUE(plant.publish(armada_wire_STATE_RUNNING, 0, 0));
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (board.present().size() < 3 && std::chrono::steady_clock::now() < until) {
    board.poll();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(board.present().size(), 3u);
  EXPECT_EQ(board.agents_not_ready({1, 2}), std::vector<std::uint32_t>{2});
  EXPECT_EQ(board.older_agent_with_same_id(first_agent.identity()), nullptr);  // it is the older
  ASSERT_NE(board.older_agent_with_same_id(second_agent.identity()), nullptr);
  EXPECT_EQ(board.older_agent_with_same_id(second_agent.identity())->status.nonce, first_agent.identity().nonce);
  EXPECT_EQ(board.other_plant(plant.identity()), nullptr);
  ASSERT_NE(board.other_plant(other_plant.identity()), nullptr);  // the other run's, RUNNING
  ASSERT_TRUE(plant.publish(armada_wire_STATE_DONE, 0, 0));
  const auto done_until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (board.other_plant(other_plant.identity()) != nullptr && std::chrono::steady_clock::now() < done_until) {
    board.poll();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(board.other_plant(other_plant.identity()), nullptr);  // a finished run is no obstacle
  EXPECT_FALSE(board.coordinator_ready());
}

// Statuses travel in a partition per process: an agent's board hears the plant and its own
// arm's agents (all it decides on) and nobody else, every other board hears everyone — so the
// heartbeats grow with N, not N² — and a status counts only from its own role's partition.
TEST(StatusBoard, AnAgentHearsOnlyThePlantAndItsOwnArm) {
  const DomainLease lease(1 + static_cast<int>(::getpid() % 200));
  dds::Participant participant(lease.domain_id());
  dds::Topic<armada_wire_Status> topic(participant, armada_wire_Status_desc, kStatusTopic, status_writer_qos());
  StatusBoard agent_board(participant, topic, agent_status_reader_qos(1));
  StatusBoard full_board(participant, topic);
  StatusPublisher plant(participant, topic, make_identity(armada_wire_ROLE_PLANT, 0));
  StatusPublisher agent1(participant, topic, make_identity(armada_wire_ROLE_AGENT, 1));
  StatusPublisher agent2(participant, topic, make_identity(armada_wire_ROLE_AGENT, 2));
  StatusPublisher coordinator(participant, topic, make_identity(armada_wire_ROLE_COORDINATOR, 0));
  for (StatusPublisher* p : {&plant, &agent1, &agent2, &coordinator}) ASSERT_TRUE(p->publish(armada_wire_STATE_READY, 0, 0));
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (full_board.present().size() < 4 && std::chrono::steady_clock::now() < until) {
    full_board.poll();
    agent_board.poll();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  agent_board.poll();
  EXPECT_EQ(full_board.present().size(), 4u);
  ASSERT_EQ(agent_board.present().size(), 2u);
  EXPECT_NE(agent_board.plant(), nullptr);
  EXPECT_NE(agent_board.agent(1), nullptr);
  EXPECT_EQ(agent_board.agent(2), nullptr);
  EXPECT_EQ(agent_board.coordinator(), nullptr);

  // A status whose role is not its writer's partition's is refused by every board: in agent 3's
  // partition (all an agent's credentials may write in under DDS Security), a "plant" that is done.
  dds::Writer<armada_wire_Status> forger(participant, topic, status_writer_qos(armada_wire_ROLE_AGENT, 3));
  armada_wire_Status forged{};
  forged.role = armada_wire_ROLE_PLANT;
  forged.nonce = 99;
  forged.state = armada_wire_STATE_DONE;
  ASSERT_GE(forger.try_write(forged), 0);
  const auto forged_until = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (full_board.rejected() == 0 && std::chrono::steady_clock::now() < forged_until) {
    full_board.poll();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(full_board.rejected(), 1u);
  ASSERT_NE(full_board.plant(), nullptr);
  EXPECT_EQ(full_board.plant()->status.nonce, plant.identity().nonce);  // the real plant, READY
  EXPECT_EQ(full_board.plant()->status.state, armada_wire_STATE_READY);
}

}  // namespace
}  // namespace armada::runtime
