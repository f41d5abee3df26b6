// The machine's own floor for keeping a real-time step's deadlines, measured beside a real-time
// run: a bare thread that wakes every period, as cyclictest does, and hands a token to a second
// thread and back (as a step's state goes out and its command comes back; the scheduler usually
// puts the second thread on the other CPU, though nothing pins either), doing nothing else, one
// SCHED_FIFO priority above armada's step threads so that armada never delays it. On a shared
// host that runs its virtual CPUs late, no program keeps a deadline this probe misses; the
// real-time test's bounds add what it saw to what armada is allowed on a quiet host
// (docs/performance.md, "The real-time test on a host like this one").
#pragma once

#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <cerrno>

#include <condition_variable>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

#include <fmt/format.h>

namespace armada::test {

struct WakeupCounts {
  std::uint64_t wakeups = 0;
  std::uint64_t late_over_period = 0;    // the timer's wake-up over a period late: what the plant counts as an overrun
  std::uint64_t late_over_deadline = 0;  // the token back past the deadline: a late command whatever armada does
  std::int64_t max_latency_us = 0;
  bool fifo = false;                     // false: SCHED_FIFO refused, measured at normal priority

  // Counts one period: the timer woke the probe `woke_ns` after the period began and the token was
  // back `answered_ns` after it. Like the plant's tick, a wake-up more than a period late is an
  // overrun, and a hand-off back at or after the deadline a late command. Returns true for an
  // overrun: the caller then re-anchors its clock at that wake-up, as the plant does, so the
  // periods one stall missed count once.
  bool count(std::int64_t period_ns, std::int64_t deadline_ns, std::int64_t woke_ns, std::int64_t answered_ns) {
    ++wakeups;
    if (answered_ns / 1000 > max_latency_us) max_latency_us = answered_ns / 1000;
    if (answered_ns >= deadline_ns) ++late_over_deadline;
    if (woke_ns <= period_ns) return false;
    ++late_over_period;
    return true;
  }
  // The overruns the probe saw, scaled to a run of `ticks` periods (the probe also ran through the
  // run's start and end).
  std::uint64_t late_over_period_in(std::uint64_t ticks) const {
    return wakeups <= ticks ? late_over_period : late_over_period * ticks / wakeups;
  }
  double late_over_deadline_fraction() const {
    return wakeups == 0 ? 0.0 : static_cast<double>(late_over_deadline) / static_cast<double>(wakeups);
  }
  std::string describe() const {
    return fmt::format("the machine's wake-up floor ({}): {} periods, {} woken over a period late, {} with the "
                       "hand-off back past the deadline, max {} us",
                       fifo ? "SCHED_FIFO" : "normal priority", wakeups, late_over_period, late_over_deadline,
                       max_latency_us);
  }
};

class WakeupFloor {
 public:
  WakeupFloor(std::chrono::nanoseconds period, std::chrono::nanoseconds deadline, int priority)
      : echo_([this, priority] { echo(priority); }),
        ticker_([this, period, deadline, priority] { tick(period, deadline, priority); }) {}
  WakeupFloor(const WakeupFloor&) = delete;
  WakeupFloor& operator=(const WakeupFloor&) = delete;
  ~WakeupFloor() { stop(); }

  WakeupCounts stop() {
    {
      const std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    changed_.notify_all();
    if (ticker_.joinable()) ticker_.join();
    if (echo_.joinable()) echo_.join();
    counts_.fifo = counts_.fifo && echo_fifo_;  // read after the joins: no race
    return counts_;
  }

 private:
  static std::int64_t ns(const timespec& t) { return t.tv_sec * 1'000'000'000LL + t.tv_nsec; }
  static timespec at(std::int64_t t) {
    return {static_cast<time_t>(t / 1'000'000'000LL), static_cast<long>(t % 1'000'000'000LL)};
  }
  static std::int64_t now_ns() {
    timespec now{};
    clock_gettime(CLOCK_MONOTONIC, &now);
    return ns(now);
  }
  static bool make_fifo(int priority) {
    sched_param param{};
    param.sched_priority = priority;
    return pthread_setschedparam(pthread_self(), SCHED_FIFO, &param) == 0;
  }

  // The second thread: answers each token at once (a mutex and a condition variable: futex
  // wake-ups, no spinning, like a blocked receive thread).
  void echo(int priority) {
    echo_fifo_ = make_fifo(priority);
    std::unique_lock lock(mutex_);
    while (true) {
      changed_.wait(lock, [this] { return stopping_ || token_ == kSent; });
      if (stopping_) return;
      token_ = kAnswered;
      changed_.notify_all();
    }
  }

  void tick(std::chrono::nanoseconds period, std::chrono::nanoseconds deadline, int priority) {
    counts_.fifo = make_fifo(priority);
    std::int64_t next = now_ns();
    while (true) {
      next += period.count();
      const timespec wake = at(next);
      while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake, nullptr) == EINTR) {
      }
      const std::int64_t woke = now_ns() - next;
      std::unique_lock lock(mutex_);
      if (stopping_) return;
      token_ = kSent;
      changed_.notify_all();
      changed_.wait(lock, [this] { return stopping_ || token_ == kAnswered; });
      if (stopping_) return;
      lock.unlock();
      const std::int64_t answered = now_ns() - next;
      if (counts_.count(period.count(), deadline.count(), woke, answered)) next += woke;
    }
  }

  enum Token { kIdle, kSent, kAnswered };
  std::mutex mutex_;
  std::condition_variable changed_;
  Token token_ = kIdle;
  bool stopping_ = false;
  bool echo_fifo_ = false;
  WakeupCounts counts_;
  std::thread echo_;    // the threads last: they start once the members they use exist
  std::thread ticker_;
};

}  // namespace armada::test
