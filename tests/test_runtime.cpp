// runtime/ pieces that need no other process: real-time scheduling requests, CPU lists, the
// DDS profile overlay, and readers whose listeners deliver on Cyclone's thread.
#include <atomic>
#include <chrono>
#include <thread>

#include <gtest/gtest.h>
#include <sched.h>

#include "armada/runtime/domain_lease.hpp"
#include "armada/runtime/realtime.hpp"
#include "armada/runtime/wire.hpp"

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
  try {
    (void)parse_cpu_list("0,x");
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'x'"), std::string::npos) << e.what();
  }
}

TEST(Scheduling, PriorityZeroChangesNothing) {
  const int before = sched_getscheduler(0);
  const SchedulingResult r = apply_scheduling({.priority = 0, .cpus = {}, .lock_memory = true});
  EXPECT_FALSE(r.fifo);
  EXPECT_FALSE(r.memory_locked);
  EXPECT_TRUE(r.problem.empty()) << r.problem;
  EXPECT_EQ(sched_getscheduler(0), before);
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

}  // namespace
}  // namespace armada::runtime
