// armada_pattern_floor SCENARIO: the lockstep message pattern of a scenario with no work in it —
// an anchor of deploy/bench.py beside ddsperf.
//
// ddsperf measures one message between two processes; a lockstep step of armada is many: the
// plant's state to each agent, each agent's position to each neighbour, each agent's command back
// (18 for Case 1). This runs exactly that pattern, one process for the plant and one per arm, on
// armada's topics, wire types, QoS and loopback profile, with samples handled in listeners on
// Cyclone's receive thread as armada does — and nothing else: no control law, no integration, no
// checks, no bookkeeping. Its steps/s is what the pattern itself allows on this host, so armada's
// lockstep rate over it is the share of a step armada's own work costs, and the 3-hop chain's rate
// (issue 9's target) over it says whether the pattern could reach that target at all.
//
// Output: one JSON line on stdout {"arms", "edges", "messages_per_step", "steps", "wall_s",
// "steps_per_s", "scheduling"}. Exit 0, or 2 for bad input, 3 when a process failed or timed out.
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "armada.h"
#include "armada/dds/dds.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/shared/realtime.hpp"
#include "armada/runtime/shared/formation_book.hpp"
#include "armada/runtime/shared/qos.hpp"

namespace {

using namespace armada;
using Clock = std::chrono::steady_clock;

struct Pattern {
  std::vector<std::uint32_t> ids;              // arm ids, by index
  std::vector<std::vector<int>> neighbours;    // by index
  std::size_t edges = 0;
};

Pattern pattern_of(const core::SystemSpec& spec) {
  Pattern p;
  for (const auto& arm : spec.arms) {
    p.ids.push_back(arm.id);
  }
  p.neighbours.resize(p.ids.size());
  for (const auto& e : spec.formations.front().edges) {
    p.neighbours[static_cast<std::size_t>(e.tail)].push_back(e.head);
    p.neighbours[static_cast<std::size_t>(e.head)].push_back(e.tail);
  }
  p.edges = spec.formations.front().edges.size();
  return p;
}

constexpr dds_duration_t kDiscoveryTimeout = DDS_SECS(30);
constexpr runtime::Mode kMode = runtime::Mode::kLockstep;

// Blocks SIGTERM (the parent's "stop") and waits for it.
void wait_for_stop() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  int signal_number = 0;
  sigwait(&set, &signal_number);
}

// Agent `index`: on its state of step k, writes its position of step k; once it holds its state
// and every neighbour's position of step k, writes its command of step k.
int run_agent(const Pattern& pattern, int index, dds_domainid_t domain, const std::string& dds_overlay) {
  const std::uint32_t id = pattern.ids[static_cast<std::size_t>(index)];
  const auto& neighbours = pattern.neighbours[static_cast<std::size_t>(index)];
  dds::Participant participant(domain, dds::default_config(dds_overlay));
  dds::Topic<armada_wire_JointState> state_topic(participant, armada_wire_JointState_desc, runtime::state_topic(id),
                                                 runtime::per_step_qos(kMode));
  dds::Topic<armada_wire_TorqueCommand> command_topic(participant, armada_wire_TorqueCommand_desc,
                                                      runtime::command_topic(id), runtime::per_step_qos(kMode));
  dds::Topic<armada_wire_EePosition> ee_topic(participant, armada_wire_EePosition_desc, runtime::ee_topic(id),
                                              runtime::per_step_qos(kMode));
  dds::Writer<armada_wire_EePosition> ee_writer(participant, ee_topic, runtime::per_step_qos(kMode));
  dds::Writer<armada_wire_TorqueCommand> command_writer(participant, command_topic, runtime::per_step_qos(kMode));

  std::mutex mutex;
  std::int64_t state_step = -1;
  armada_wire_JointState state{};
  std::vector<std::int64_t> neighbour_step(neighbours.size(), -1);
  std::int64_t commanded_step = -1;

  // Under the lock: whether step `state_step`'s command is due now; the write happens outside it.
  const auto command_due = [&]() {
    if (state_step <= commanded_step) {
      return false;
    }
    for (const std::int64_t s : neighbour_step) {
      if (s < state_step) {
        return false;
      }
    }
    commanded_step = state_step;
    return true;
  };
  const auto write_command = [&](const armada_wire_JointState& answered) {
    armada_wire_TorqueCommand c{};
    c.arm_id = id;
    c.step = answered.step;
    c.tau_nm[0] = answered.q_rad[0];
    c.tau_nm[1] = answered.q_rad[1];
    c.state_stamp_ns = answered.stamp_ns;
    c.stamp_ns = dds::now_realtime_ns();
    (void)command_writer.try_write(c);
  };

  std::vector<std::unique_ptr<dds::Topic<armada_wire_EePosition>>> neighbour_topics;
  std::vector<std::unique_ptr<dds::Reader<armada_wire_EePosition>>> neighbour_readers;
  for (std::size_t n = 0; n < neighbours.size(); ++n) {
    const std::uint32_t other = pattern.ids[static_cast<std::size_t>(neighbours[n])];
    neighbour_topics.push_back(std::make_unique<dds::Topic<armada_wire_EePosition>>(
        participant, armada_wire_EePosition_desc, runtime::ee_topic(other), runtime::per_step_qos(kMode)));
  }
  for (std::size_t n = 0; n < neighbours.size(); ++n) {
    auto* reader_slot = &neighbour_readers;
    neighbour_readers.push_back(std::make_unique<dds::Reader<armada_wire_EePosition>>(
        participant, *neighbour_topics[n], runtime::per_step_reader_qos(kMode), [&, n, reader_slot]() {
          std::int64_t newest = -1;
          (*reader_slot)[n]->take_with([&](const armada_wire_EePosition& p) {
            newest = std::max(newest, static_cast<std::int64_t>(p.step));
          });
          armada_wire_JointState answered{};
          bool due = false;
          {
            const std::lock_guard lock(mutex);
            neighbour_step[n] = std::max(neighbour_step[n], newest);
            due = command_due();
            answered = state;
          }
          if (due) {
            write_command(answered);
          }
        }));
  }
  std::unique_ptr<dds::Reader<armada_wire_JointState>> state_reader;
  state_reader = std::make_unique<dds::Reader<armada_wire_JointState>>(
      participant, state_topic, runtime::per_step_reader_qos(kMode), [&]() {
        armada_wire_JointState newest{};
        bool any = false;
        state_reader->take_with([&](const armada_wire_JointState& s) {
          newest = s;
          any = true;
        });
        if (!any) {
          return;
        }
        armada_wire_EePosition p{};
        p.arm_id = id;
        p.step = newest.step;
        p.p_world_m[0] = newest.q_rad[0];
        p.p_world_m[1] = newest.q_rad[1];
        p.stamp_ns = dds::now_realtime_ns();
        (void)ee_writer.try_write(p);
        bool due = false;
        {
          const std::lock_guard lock(mutex);
          state = newest;
          state_step = static_cast<std::int64_t>(newest.step);
          due = command_due();
        }
        if (due) {
          write_command(newest);
        }
      });
  wait_for_stop();
  state_reader->close();
  for (auto& r : neighbour_readers) {
    r->close();
  }
  return 0;
}

// The plant: once every arm's command of step k is in, writes every arm's state of step k + 1.
// Times steps [warmup, warmup + steps) and prints the result.
int run_plant(const Pattern& pattern, dds_domainid_t domain, std::int64_t warmup, std::int64_t steps,
              const std::string& scheduling, const std::string& dds_overlay) {
  const std::size_t n = pattern.ids.size();
  // Before the readers, so they outlive every listener call (the readers are destroyed first).
  std::mutex mutex;
  std::vector<std::int64_t> command_step(n, -1);
  std::int64_t step = 0;  // the step whose states are out
  Clock::time_point started{}, finished{};
  std::atomic<bool> done{false};
  std::mutex done_mutex;
  std::condition_variable done_cv;
  dds::Participant participant(domain, dds::default_config(dds_overlay));
  std::vector<std::unique_ptr<dds::Topic<armada_wire_JointState>>> state_topics;
  std::vector<std::unique_ptr<dds::Topic<armada_wire_TorqueCommand>>> command_topics;
  std::vector<std::unique_ptr<dds::Writer<armada_wire_JointState>>> state_writers;
  std::vector<std::unique_ptr<dds::Reader<armada_wire_TorqueCommand>>> command_readers;
  for (const std::uint32_t id : pattern.ids) {
    state_topics.push_back(std::make_unique<dds::Topic<armada_wire_JointState>>(
        participant, armada_wire_JointState_desc, runtime::state_topic(id), runtime::per_step_qos(kMode)));
    command_topics.push_back(std::make_unique<dds::Topic<armada_wire_TorqueCommand>>(
        participant, armada_wire_TorqueCommand_desc, runtime::command_topic(id), runtime::per_step_qos(kMode)));
    state_writers.push_back(std::make_unique<dds::Writer<armada_wire_JointState>>(participant, *state_topics.back(),
                                                                                  runtime::per_step_qos(kMode)));
  }


  const auto write_states = [&](std::int64_t k) {
    for (std::size_t i = 0; i < n; ++i) {
      armada_wire_JointState s{};
      s.arm_id = pattern.ids[i];
      s.step = static_cast<std::uint64_t>(k);
      s.t_s = static_cast<double>(k) * 1e-3;
      s.stamp_ns = dds::now_realtime_ns();
      (void)state_writers[i]->try_write(s);
    }
  };

  for (std::size_t i = 0; i < n; ++i) {
    command_readers.push_back(std::make_unique<dds::Reader<armada_wire_TorqueCommand>>(
        participant, *command_topics[i], runtime::per_step_reader_qos(kMode), [&, i]() {
          std::int64_t newest = -1;
          command_readers[i]->take_with([&](const armada_wire_TorqueCommand& c) {
            newest = std::max(newest, static_cast<std::int64_t>(c.step));
          });
          std::int64_t next = -1;
          {
            const std::lock_guard lock(mutex);
            command_step[i] = std::max(command_step[i], newest);
            for (const std::int64_t s : command_step) {
              if (s < step) {
                return;
              }
            }
            if (done.load()) {
              return;
            }
            next = ++step;
            if (next == warmup) {
              started = Clock::now();
            }
            if (next == warmup + steps) {
              finished = Clock::now();
              done.store(true);
            }
          }
          if (done.load()) {
            const std::lock_guard lock(done_mutex);
            done_cv.notify_all();
            return;
          }
          write_states(next);
        }));
  }

  // Every agent's readers and writers matched before the first state: discovery out of the timing.
  for (std::size_t i = 0; i < n; ++i) {
    if (!state_writers[i]->wait_for_readers(1, kDiscoveryTimeout) ||
        !command_readers[i]->wait_for_writers(1, kDiscoveryTimeout)) {
      std::fprintf(stderr, "armada_pattern_floor: error: agent of arm %u not matched in 30 s\n", pattern.ids[i]);
      return 3;
    }
  }
  // The agents' position readers match each other independently of the plant; give them the same
  // time (TRANSIENT_LOCAL delivers a position written before its reader matched, so none is lost).
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  if (warmup == 0) {
    started = Clock::now();
  }
  write_states(0);
  {
    std::unique_lock lock(done_mutex);
    const auto limit = std::chrono::seconds(600);
    if (!done_cv.wait_for(lock, limit, [&] { return done.load(); })) {
      std::fprintf(stderr, "armada_pattern_floor: error: the run did not finish in 600 s\n");
      return 3;
    }
  }
  for (auto& r : command_readers) {
    r->close();
  }
  const double wall = std::chrono::duration<double>(finished - started).count();
  std::size_t deliveries = 0;
  for (const auto& nb : pattern.neighbours) {
    deliveries += nb.size();
  }
  std::printf(
      "{\"arms\": %zu, \"edges\": %zu, \"messages_per_step\": %zu, \"steps\": %lld, \"wall_s\": %.6f, "
      "\"steps_per_s\": %.1f, \"scheduling\": \"%s\"}\n",
      n, pattern.edges, 2 * n + deliveries, static_cast<long long>(steps), wall, static_cast<double>(steps) / wall,
      scheduling.c_str());
  std::fflush(stdout);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The lockstep message pattern of a scenario over DDS with no work in it: the floor armada's "
               "lockstep rate is measured against (deploy/bench.py)."};
  std::string scenario_path;
  std::int64_t steps = 10000;
  std::int64_t warmup = 1000;
  int domain = 0;
  int rt_priority = 0;
  app.add_option("scenario", scenario_path, "scenario file: its arms and its first formation's edges")->required();
  app.add_option("--steps", steps, "steps timed")->check(CLI::Range(std::int64_t{1}, std::int64_t{100000000}));
  app.add_option("--warmup", warmup, "steps run before the timing starts")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1000000}));
  app.add_option("--domain", domain, "DDS domain id (loopback profile unless CYCLONEDDS_URI is set)")
      ->check(CLI::Range(0, 230));
  app.add_option("--rt-priority", rt_priority, "SCHED_FIFO priority of every process (0: normal scheduling)")
      ->check(CLI::Range(0, 98));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // --help, or a bad option: exit 2 like armada's tools
  }

  Pattern pattern;
  try {
    const io::LoadedScenario loaded = io::load_scenario(scenario_path, {.check_reachability = false});
    pattern = pattern_of(loaded.spec);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "armada_pattern_floor: error: %s\n", e.what());
    return 2;
  }

  // Each role is a child forked before any DDS entity exists (Cyclone's threads do not survive a
  // fork); each takes the scheduling before it creates its participant, so Cyclone's threads
  // inherit it, as in armada's processes.
  sigset_t stop_set;
  sigemptyset(&stop_set);
  sigaddset(&stop_set, SIGTERM);
  sigprocmask(SIG_BLOCK, &stop_set, nullptr);
  const pid_t parent = getpid();
  const auto start_role = [&](auto&& role) -> pid_t {
    const pid_t pid = fork();
    if (pid == 0) {
      // Ends with the parent, whatever ends it (a timeout's SIGKILL included): a role left
      // running would keep its TRANSIENT_LOCAL samples on the domain for the next run.
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (getppid() != parent) _exit(3);
      int rc = 3;
      try {
        runtime::SchedulingRequest request;
        request.priority = rt_priority;
        const runtime::SchedulingResult sched = runtime::apply_scheduling(request);
        if (!sched.problem.empty()) {
          std::fprintf(stderr, "armada_pattern_floor: %s\n", sched.problem.c_str());
        }
        // The DDS threads' scheduling goes with the participants this role creates.
        rc = role(sched.fifo ? "SCHED_FIFO " + std::to_string(rt_priority) : std::string("normal"), sched.dds_overlay);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "armada_pattern_floor: error: %s\n", e.what());
      }
      std::fflush(stdout);
      _exit(rc);
    }
    return pid;
  };

  std::vector<pid_t> agents;
  for (std::size_t i = 0; i < pattern.ids.size(); ++i) {
    agents.push_back(start_role([&, i](const std::string&, const std::string& dds_overlay) {
      return run_agent(pattern, static_cast<int>(i), static_cast<dds_domainid_t>(domain), dds_overlay);
    }));
  }
  const pid_t plant = start_role([&](const std::string& scheduling, const std::string& dds_overlay) {
    return run_plant(pattern, static_cast<dds_domainid_t>(domain), warmup, steps, scheduling, dds_overlay);
  });
  // The children wait for SIGTERM blocked (sigwait); the parent takes it as usual again, so
  // `kill` or `timeout` end the whole run (the children go with it).
  sigprocmask(SIG_UNBLOCK, &stop_set, nullptr);
  // The plant ends the run; an agent that ends before it would leave the plant waiting for its
  // commands, so that ends the run too.
  int status = 0;
  std::vector<pid_t> running = agents;
  for (;;) {
    int child_status = 0;
    const pid_t pid = wait(&child_status);
    if (pid == plant) {
      status = child_status;
      break;
    }
    if (pid < 0) {
      status = 3 << 8;
      break;
    }
    std::erase(running, pid);
    std::fprintf(stderr, "armada_pattern_floor: error: an agent process ended before the plant\n");
    kill(plant, SIGKILL);
    waitpid(plant, nullptr, 0);
    status = 3 << 8;
    break;
  }
  for (const pid_t pid : running) {
    kill(pid, SIGTERM);
  }
  bool agents_ok = running.size() == agents.size();
  for (const pid_t pid : running) {
    int agent_status = 0;
    waitpid(pid, &agent_status, 0);
    agents_ok = agents_ok && WIFEXITED(agent_status) && WEXITSTATUS(agent_status) == 0;
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return WIFEXITED(status) ? WEXITSTATUS(status) : 3;
  }
  return agents_ok ? 0 : 3;
}
