// What armada-agent decides around its step (runtime/agent/agent_node.hpp), driven by hand with time
// passed in: no DDS, no waiting.
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include "armada/io/exit_codes.hpp"
#include "armada/io/scenario.hpp"
#include "armada/runtime/agent/agent_node.hpp"
#include "armada/runtime/shared/process.hpp"

namespace armada::runtime {
namespace {

using namespace std::chrono_literals;

// A logger whose lines a test reads back.
struct CapturedLog {
  std::ostringstream text;
  spdlog::logger log{"test", std::make_shared<spdlog::sinks::ostream_sink_st>(text)};
  [[nodiscard]] bool has(const std::string& s) const { return text.str().find(s) != std::string::npos; }
};

std::int64_t ns(SteadyClock::time_point t) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
}

// The 0.4 m square of arms 1–4 with its diagonal (1, 3).
WireRevision square(std::uint32_t number, double t_s) {
  return WireRevision{.revision = number, .t_effective_s = t_s, .revisions_scheduled = 2,
                      .edges = {{1, 2, 0.4}, {2, 3, 0.4}, {3, 4, 0.4}, {4, 1, 0.4}, {1, 3, 0.4 * std::sqrt(2.0)}}};
}
// The same square braced by the other diagonal (2, 4) instead.
WireRevision other_diagonal(std::uint32_t number, double t_s) {
  WireRevision r = square(number, t_s);
  r.edges.back() = {2, 4, 0.4 * std::sqrt(2.0)};
  return r;
}

TEST(AgentFormation, ARevisionAddsTheNeighboursOfItsIncidentEdgesOnce) {
  CapturedLog log;
  Rejections rejections("agent 4");
  AgentFormation formation(4);
  std::vector<std::uint32_t> added = formation.offer(square(1, 0.0), rejections, log.log);
  EXPECT_EQ(added, (std::vector<std::uint32_t>{3, 1}));  // edge order: (3, 4), then (4, 1)
  EXPECT_TRUE(formation.offer(square(1, 0.0), rejections, log.log).empty());  // a coordinator's repeat
  added = formation.offer(other_diagonal(2, 10.0), rejections, log.log);
  EXPECT_EQ(added, (std::vector<std::uint32_t>{2}));  // its diagonal reaches arm 4
  EXPECT_EQ(formation.neighbours(), (std::vector<std::uint32_t>{1, 2, 3}));
  EXPECT_EQ(rejections.total(), 0u);

  WireRevision rewrite = square(1, 0.0);
  rewrite.edges[0].distance_m = 0.5;
  EXPECT_TRUE(formation.offer(rewrite, rejections, log.log).empty());
  EXPECT_EQ(rejections.of(kBadRevision), 1u);
  EXPECT_TRUE(log.has("revisions are never rewritten"));
  EXPECT_EQ(formation.book().revisions().size(), 2u);
}

TEST(AgentFormation, OnceTheStepIsBuiltNoNeighbourIsAdded) {
  CapturedLog log;
  Rejections rejections("agent 4");
  AgentFormation formation(4);
  (void)formation.offer(square(1, 0.0), rejections, log.log);
  formation.freeze();
  EXPECT_TRUE(formation.offer(other_diagonal(2, 10.0), rejections, log.log).empty());
  EXPECT_EQ(formation.neighbours(), (std::vector<std::uint32_t>{1, 3}));
  EXPECT_EQ(formation.book().revisions().size(), 2u);  // still followed: the step reads the book
}

TEST(AgentFormation, TheStartUpWaitEndsWhenCompleteAndOtherwiseFailsSayingWhy) {
  CapturedLog log;
  Rejections rejections("agent 2");
  const SteadyClock::time_point t0{};
  AgentFormation formation(2);
  formation.begin_wait(t0, 2.5);
  EXPECT_TRUE(formation.waiting(t0 + 2500ms, false));  // the timeout itself still waits
  try {
    (void)formation.waiting(t0 + 2500ms + 1ns, false);
    ADD_FAILURE() << "no timeout";
  } catch (const StartRefused&) {
    ADD_FAILURE() << "a timeout is a failure while running (exit 3), not a refused start";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "no complete formation from the coordinator within 2.5 s");
  }
  EXPECT_THROW(
      {
        try {
          (void)formation.waiting(t0, true);
        } catch (const std::runtime_error& e) {
          EXPECT_STREQ(e.what(), "stopped by signal before the run started");
          throw;
        }
      },
      std::runtime_error);
  (void)formation.offer(square(2, 10.0), rejections, log.log);
  EXPECT_TRUE(formation.waiting(t0, false));  // revision 1 is missing
  (void)formation.offer(square(1, 0.0), rejections, log.log);
  EXPECT_FALSE(formation.waiting(t0 + 1h, true));  // complete: neither the time nor a signal matter now

  AgentFormation outsider(5);
  outsider.begin_wait(t0, 2.5);
  (void)outsider.offer(square(1, 0.0), rejections, log.log);
  (void)outsider.offer(square(2, 10.0), rejections, log.log);
  EXPECT_TRUE(outsider.neighbours().empty());
  try {
    (void)outsider.waiting(t0, false);
    ADD_FAILURE() << "arm 5 was accepted";
  } catch (const StartRefused& e) {
    EXPECT_STREQ(e.what(), "arm 5 is in no edge of formation revision 1");
  }
}

std::string this_host() {
  char host[65] = {};
  ::gethostname(host, sizeof host - 1);
  return host;
}

PeerStatus peer(std::uint32_t role, std::uint32_t arm_id, std::uint64_t nonce, std::int64_t started_ns,
                SteadyClock::time_point heard, std::int32_t pid, const std::string& host) {
  PeerStatus p;
  p.status.role = role;
  p.status.arm_id = arm_id;
  p.status.nonce = nonce;
  p.status.started_ns = started_ns;
  p.status.state = armada_wire_STATE_RUNNING;
  p.status.pid = pid;
  std::snprintf(p.status.host, sizeof p.status.host, "%s", host.c_str());
  p.heard = heard;
  return p;
}

PeerStatus agent_peer(std::uint32_t arm_id, std::uint64_t nonce, std::int64_t started_ns, SteadyClock::time_point heard,
                      std::int32_t pid, const std::string& host) {
  return peer(armada_wire_ROLE_AGENT, arm_id, nonce, started_ns, heard, pid, host);
}

// The board's decision, peer by peer: the older live agent of an arm keeps it; a dead one (gone
// from this host's pids, and silent for a few heartbeats) does not.
TEST(DuplicateAgent, TheOlderLiveAgentOfAnArmKeepsIt) {
  const SteadyClock::time_point now = SteadyClock::time_point{} + 1h;
  const Identity self{.role = armada_wire_ROLE_AGENT, .arm_id = 2, .nonce = 10, .started_ns = 1000};
  const std::int32_t alive = ::getpid();
  const std::int32_t no_such_pid = INT_MAX;  // above any pid_max: kill() finds no such process
  const std::string host = this_host();

  EXPECT_TRUE(is_older_agent_with_same_id(agent_peer(2, 11, 500, now - 100ms, alive, host), self, now));
  EXPECT_FALSE(is_older_agent_with_same_id(agent_peer(2, 11, 2000, now - 100ms, alive, host), self, now));  // younger
  EXPECT_TRUE(is_older_agent_with_same_id(agent_peer(2, 9, 1000, now, alive, host), self, now));  // a tie: nonce
  EXPECT_FALSE(is_older_agent_with_same_id(agent_peer(2, 11, 1000, now, alive, host), self, now));
  EXPECT_FALSE(is_older_agent_with_same_id(agent_peer(2, 10, 500, now, alive, host), self, now));  // itself
  EXPECT_FALSE(is_older_agent_with_same_id(agent_peer(3, 11, 500, now, alive, host), self, now));  // another arm
  // Silent for kPresenceTimeout: gone, whatever its pid.
  EXPECT_TRUE(is_older_agent_with_same_id(agent_peer(2, 11, 500, now - 1499ms, alive, host), self, now));
  EXPECT_FALSE(is_older_agent_with_same_id(agent_peer(2, 11, 500, now - 1500ms, alive, host), self, now));
  PeerStatus done = agent_peer(2, 11, 500, now, alive, host);
  done.status.state = armada_wire_STATE_DONE;
  EXPECT_FALSE(is_older_agent_with_same_id(done, self, now));
  // Restarted at once: its predecessor's pid is gone here, but that counts only after two
  // heartbeats of silence; on another host only the silence tells.
  EXPECT_TRUE(is_older_agent_with_same_id(agent_peer(2, 11, 500, now - 400ms, no_such_pid, host), self, now));
  EXPECT_FALSE(is_older_agent_with_same_id(agent_peer(2, 11, 500, now - 401ms, no_such_pid, host), self, now));
  EXPECT_TRUE(is_older_agent_with_same_id(agent_peer(2, 11, 500, now - 401ms, no_such_pid, "elsewhere"), self, now));
}

TEST(DuplicateAgent, TheRefusalNamesTheOtherAgentsPidAndHost) {
  EXPECT_FALSE(duplicate_refusal(2, nullptr).has_value());
  const PeerStatus other = agent_peer(2, 11, 500, SteadyClock::time_point{}, 4321, "hostB");
  EXPECT_EQ(duplicate_refusal(2, &other), "arm 2 already has an agent (pid 4321 on hostB); refusing to start a second one");
}

PeerStatus plant_peer(std::uint64_t nonce, SteadyClock::time_point heard) {
  return peer(armada_wire_ROLE_PLANT, 0, nonce, 0, heard, 42, "hostB");
}

// Every pass of the agent's thread for `plant` heard at `heard` (nullopt: not on the board).
struct HousekeepingDriver {
  CapturedLog log;
  AgentHousekeeping house;
  PeerStatus plant;
  HousekeepingDriver(double idle_s, double lost_s) : house(2, idle_s, lost_s, log.log), plant(plant_peer(7, {})) {}
  AgentHousekeeping::Verdict pass(SteadyClock::time_point now, std::optional<SteadyClock::time_point> heard,
                                  bool writer_alive, SteadyClock::time_point last_progress, bool older_agent = false) {
    if (heard) plant.heard = *heard;
    return house.update(now, {.plant = heard ? &plant : nullptr, .plant_writer_alive = writer_alive, .older_agent = older_agent},
                        ns(last_progress));
  }
};

TEST(AgentHousekeeping, TheIdleTimeoutFiresOnlyWhileThePlantIsNotLost) {
  const SteadyClock::time_point t0 = SteadyClock::time_point{} + 1h;
  HousekeepingDriver d(30.0, 60.0);
  EXPECT_FALSE(d.pass(t0, t0, true, t0).exit_code);
  EXPECT_FALSE(d.pass(t0 + 30s, t0 + 30s, true, t0).exit_code);  // 30 s exactly: not yet longer
  const AgentHousekeeping::Verdict idle = d.pass(t0 + 30s + 1ms, t0 + 30s, true, t0);
  EXPECT_EQ(idle.exit_code, kExitRuntime);
  EXPECT_TRUE(d.log.has("no joint state from the plant for 30 s; stopping")) << d.log.text.str();

  HousekeepingDriver lost(30.0, 60.0);
  EXPECT_FALSE(lost.pass(t0, t0, true, t0).exit_code);
  EXPECT_EQ(lost.pass(t0 + 1s, std::nullopt, false, t0).plant, AgentHousekeeping::PlantChange::kLost);
  // No joint state for 40 s, but the plant is lost: its own timeout (60 s) decides.
  EXPECT_FALSE(lost.pass(t0 + 40s, std::nullopt, false, t0).exit_code);
}

TEST(AgentHousekeeping, APlantThatReturnsWithinTheTimeoutIsCommandedAgain) {
  const SteadyClock::time_point t0 = SteadyClock::time_point{} + 1h;
  HousekeepingDriver d(30.0, 5.0);
  EXPECT_EQ(d.pass(t0, std::nullopt, false, t0).plant, AgentHousekeeping::PlantChange::kNone);  // not met yet
  EXPECT_EQ(d.pass(t0, t0, true, t0).plant, AgentHousekeeping::PlantChange::kNone);
  const AgentHousekeeping::Verdict lost = d.pass(t0 + 1s, t0 + 1s, false, t0 + 1s);  // its writer died
  EXPECT_EQ(lost.plant, AgentHousekeeping::PlantChange::kLost);
  EXPECT_EQ(lost.note, "plant lost; not commanding");
  EXPECT_FALSE(lost.exit_code);
  EXPECT_TRUE(d.log.has("lost the plant (its joint-state writer is no longer alive): stopped commanding; "
                        "waiting 5 s for it to return"))
      << d.log.text.str();
  EXPECT_EQ(d.pass(t0 + 2s, std::nullopt, false, t0 + 1s).plant, AgentHousekeeping::PlantChange::kNone);
  const AgentHousekeeping::Verdict back = d.pass(t0 + 3s, t0 + 3s, false, t0 + 1s);  // a fresh heartbeat
  EXPECT_EQ(back.plant, AgentHousekeeping::PlantChange::kBack);
  EXPECT_EQ(back.note, "");
  EXPECT_FALSE(back.exit_code);
  EXPECT_TRUE(d.log.has("the plant is back after 2.00 s; commanding again")) << d.log.text.str();
  EXPECT_FALSE(d.pass(t0 + 10s, t0 + 10s, true, t0 + 9s).exit_code);  // well past the 5 s: it is back
  EXPECT_EQ(d.house.times_plant_lost(), 1u);
}

TEST(AgentHousekeeping, APlantGoneForTheTimeoutEndsTheAgentWithExit3) {
  const SteadyClock::time_point t0 = SteadyClock::time_point{} + 1h;
  HousekeepingDriver d(30.0, 5.0);
  (void)d.pass(t0, t0, true, t0);
  const AgentHousekeeping::Verdict lost = d.pass(t0 + 1s, std::nullopt, true, t0 + 1s);  // off the board
  EXPECT_EQ(lost.plant, AgentHousekeeping::PlantChange::kLost);
  EXPECT_TRUE(d.log.has("lost the plant (no heartbeat for 1.5 s)")) << d.log.text.str();
  EXPECT_FALSE(d.pass(t0 + 6s, std::nullopt, false, t0 + 1s).exit_code);  // 5 s exactly: still waiting
  const AgentHousekeeping::Verdict gone = d.pass(t0 + 6s + 1ms, std::nullopt, false, t0 + 1s);
  EXPECT_EQ(gone.exit_code, kExitRuntime);
  EXPECT_TRUE(d.log.has("lost the plant: gone for 5 s; stopping")) << d.log.text.str();
}

TEST(AgentHousekeeping, ThePlantsEndAnotherRunsPlantAndAnOlderAgentEndTheAgent) {
  const SteadyClock::time_point t0 = SteadyClock::time_point{} + 1h;
  HousekeepingDriver done(30.0, 5.0);
  done.plant.status.state = armada_wire_STATE_DONE;
  EXPECT_EQ(done.pass(t0, t0, true, t0).exit_code, kExitOk);

  HousekeepingDriver failed(30.0, 5.0);
  failed.plant.status.state = armada_wire_STATE_FAILED;
  std::snprintf(failed.plant.status.text, sizeof failed.plant.status.text, "%s", "agent 4 did not report ready");
  EXPECT_EQ(failed.pass(t0, t0, true, t0).exit_code, kExitRuntime);
  EXPECT_TRUE(failed.log.has("the plant failed: agent 4 did not report ready")) << failed.log.text.str();

  HousekeepingDriver replaced(30.0, 5.0);
  EXPECT_FALSE(replaced.pass(t0, t0, true, t0).exit_code);
  replaced.plant.status.nonce = 8;  // another start of a plant
  EXPECT_EQ(replaced.pass(t0 + 1s, t0 + 1s, true, t0).exit_code, kExitRuntime);
  EXPECT_TRUE(replaced.log.has("a new plant (pid 42 on hostB) started on this domain")) << replaced.log.text.str();

  HousekeepingDriver duplicate(30.0, 5.0);
  EXPECT_EQ(duplicate.pass(t0, t0, true, t0, true).exit_code, kExitRuntime);
  EXPECT_TRUE(duplicate.log.has("another agent for arm 2 is running; stopping")) << duplicate.log.text.str();
}

TEST(AgentHousekeeping, RunningBeginsOnceAndTheThreadWakesForTheSoonerOfPeriodAndDeadline) {
  CapturedLog log;
  AgentHousekeeping house(2, 30.0, 5.0, log.log);
  EXPECT_FALSE(house.begins_running(false));
  EXPECT_FALSE(house.running());
  EXPECT_TRUE(house.begins_running(true));
  EXPECT_FALSE(house.begins_running(true));  // RUNNING is published once
  EXPECT_TRUE(house.running());
  const SteadyClock::time_point now = SteadyClock::time_point{} + 1h;
  EXPECT_EQ(AgentHousekeeping::wake_at(now, std::nullopt), now + kHousekeepingPeriod);
  EXPECT_EQ(AgentHousekeeping::wake_at(now, ns(now + 1ms)), now + 1ms);
  EXPECT_EQ(AgentHousekeeping::wake_at(now, ns(now + 1s)), now + kHousekeepingPeriod);
}

// Arm 1 of Case 1 with its neighbours 2, 3 and 4, the formation of the scenario.
struct StepFixture {
  io::LoadedScenario scenario = io::load_scenario(std::string(ARMADA_SOURCE_DIR) + "/scenarios/paper-case1.txtpb");
  AgentStep step{scenario.spec.arms[0], scenario.spec.network, 1e-3, {2, 3, 4}, std::nullopt, AgentStepConfig{}};
  CapturedLog log;
  Rejections rejections{"agent 1"};
  armada_wire_JointState state(std::uint32_t arm, std::int64_t k) const {
    return to_wire(arm, k, 1e-3 * static_cast<double>(k), scenario.spec.arms[0].initial, 0);
  }
};

TEST(AgentTake, RefusedSamplesAreCountedByReasonAndNeverUsed) {
  StepFixture f;
  take_checked_state(f.step, f.state(9, 5), 1, 0, f.rejections, f.log.log);
  EXPECT_EQ(f.rejections.of(kWrongId), 1u);
  EXPECT_TRUE(f.log.has("joint state step 5 of arm 9")) << f.log.text.str();
  take_checked_state(f.step, f.state(1, 3), 1, 0, f.rejections, f.log.log);
  take_checked_state(f.step, f.state(1, 3), 1, 0, f.rejections, f.log.log);  // a repeat: not refused
  take_checked_state(f.step, f.state(1, 2), 1, 0, f.rejections, f.log.log);
  EXPECT_EQ(f.rejections.of(kStepBackwards), 1u);
  EXPECT_TRUE(f.log.has("joint state step 2 going backwards")) << f.log.text.str();

  armada_wire_EePosition p = to_wire(2, 3, core::Vec2(1, 1), 0);
  take_checked_neighbour(f.step, 3, p, 0, f.rejections, f.log.log);  // arm 2's on arm 3's topic
  EXPECT_EQ(f.rejections.of(kWrongId), 2u);
  EXPECT_TRUE(f.log.has("position of arm 3 step 3 claiming arm 2")) << f.log.text.str();
  p.p_world_m[1] = std::numeric_limits<double>::quiet_NaN();
  take_checked_neighbour(f.step, 2, p, 0, f.rejections, f.log.log);
  EXPECT_EQ(f.rejections.of(kNonFinite), 1u);
  EXPECT_EQ(f.rejections.total(), 4u);

  // Only step 3 of arm 1 was taken: the step answers it.
  AgentOutbox out;
  FormationBook book;
  std::string why;
  ASSERT_TRUE(book.offer(square(1, 0.0), &why)) << why;
  f.step.step(book, 0, 0, out);
  ASSERT_TRUE(out.ee.has_value());
  EXPECT_EQ(out.ee->step, 3u);
  EXPECT_FALSE(out.command.has_value());  // no neighbour position taken: the refused one is not used
}

// Writers that note the order of the writes; `result` < 0 fails them.
struct WriteOrder {
  std::vector<std::string> names;
};
template <typename T>
struct FakeWriter {
  WriteOrder& order;
  const char* name;
  int result = 0;
  int try_write(const T&) {
    order.names.push_back(name);
    return result;
  }
};

TEST(AgentSend, LockstepWritesThePositionFirstRealTimeTheCommandAndFailuresAreLogged) {
  AgentOutbox out;
  out.ee = to_wire(1, 7, core::Vec2(1, 1), 0);
  out.command = to_wire(1, 7, core::Vec2(0, 0), 1, 0, 0);
  out.watch = armada_wire_ArmWatch{};
  CapturedLog log;
  WriteOrder order;
  FakeWriter<armada_wire_EePosition> ee{order, "ee"};
  FakeWriter<armada_wire_TorqueCommand> command{order, "command"};
  FakeWriter<armada_wire_ArmWatch> watch{order, "watch"};
  send_outbox(out, Mode::kLockstep, ee, command, watch, std::nullopt, log.log);
  EXPECT_EQ(order.names, (std::vector<std::string>{"ee", "command", "watch"}));  // the neighbours wait for it
  order.names.clear();
  send_outbox(out, Mode::kRealtime, ee, command, watch, std::nullopt, log.log);
  EXPECT_EQ(order.names, (std::vector<std::string>{"command", "ee", "watch"}));  // the plant's deadline waits for it
  EXPECT_TRUE(log.text.str().empty()) << log.text.str();

  ee.result = command.result = watch.result = -1;
  out.degraded_now = true;
  send_outbox(out, Mode::kLockstep, ee, command, watch, core::ActuatorFault{.arm_id = 1, .t_s = 2.5}, log.log);
  EXPECT_TRUE(log.has("end-effector write failed at step 7")) << log.text.str();
  EXPECT_TRUE(log.has("command write failed at step 7")) << log.text.str();
  EXPECT_TRUE(log.has("joint 1 actuator failed at t = 2.5 s (scenario fault): running the passive-active law "
                      "from step 7"))
      << log.text.str();
  EXPECT_FALSE(log.has("watch")) << log.text.str();  // best effort: not logged

  order.names.clear();
  send_outbox(AgentOutbox{}, Mode::kLockstep, ee, command, watch, std::nullopt, log.log);
  EXPECT_TRUE(order.names.empty());  // nothing decided, nothing written
}

TEST(AgentStats, ThePathTakesTheIdAndTheFileHoldsLinksRejectionsAndPlantLosses) {
  EXPECT_EQ(stats_path_for("/out/links/agent-{id}.json", 3), "/out/links/agent-3.json");
  EXPECT_EQ(stats_path_for("/out/agent.json", 3), "/out/agent.json");

  StepFixture f;
  take_checked_state(f.step, f.state(9, 0), 1, 0, f.rejections, f.log.log);
  const record::LinkReport report = agent_link_report(f.step, 1e-3, f.rejections, 2);
  EXPECT_EQ(report.links_size(), 4);  // the plant's link and one per neighbour
  EXPECT_EQ(report.plant_lost(), 2u);
  ASSERT_EQ(report.rejections_size(), 1);
  EXPECT_EQ(report.rejections(0).process(), "agent 1");

  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("armada-agent-stats-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(write_agent_stats((dir / "agent-{id}.json").string(), 1, report, f.log.log));
  std::ifstream in(dir / "agent-1.json");
  std::stringstream text;
  text << in.rdbuf();
  record::LinkReport back;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(text.str(), &back).ok()) << text.str();
  EXPECT_EQ(back.links_size(), 4);
  EXPECT_EQ(back.links(1).name(), report.links(1).name());
  EXPECT_EQ(back.plant_lost(), 2u);
  ASSERT_EQ(back.rejections_size(), 1);
  EXPECT_EQ(back.rejections(0).reason(), kWrongId);
  EXPECT_TRUE(write_agent_stats("", 1, report, f.log.log));  // no --stats-file: nothing to write
  EXPECT_FALSE(write_agent_stats((dir / "missing" / "agent-{id}.json").string(), 1, report, f.log.log));
  EXPECT_TRUE(f.log.has("agent-1.json: cannot write")) << f.log.text.str();
  std::filesystem::remove_all(dir);
}

TEST(AgentLaunch, SeveralIdsRunEachOnItsOwnThreadAndTheWorstExitCodeIsReturned) {
  std::mutex mutex;
  std::set<std::thread::id> threads;
  const auto run = [&](std::uint32_t id) -> int {
    {
      const std::lock_guard lock(mutex);
      threads.insert(std::this_thread::get_id());
    }
    if (id == 2) throw StartRefused("refused");
    if (id == 3) throw std::runtime_error("failed");
    return id == 4 ? kExitNotConverged : kExitOk;
  };
  EXPECT_EQ(run_each_agent({1, 2, 3}, run), kExitRuntime);
  EXPECT_EQ(threads.size(), 3u);
  EXPECT_EQ(threads.count(std::this_thread::get_id()), 0u);
  EXPECT_EQ(run_each_agent({1, 2}, run), kExitBadInput);  // a refused start is exit 2
  EXPECT_EQ(run_each_agent({1, 4}, run), kExitNotConverged);
  threads.clear();
  EXPECT_EQ(run_each_agent({4}, run), kExitNotConverged);
  EXPECT_EQ(threads.count(std::this_thread::get_id()), 1u);  // one id: on this thread
  EXPECT_THROW((void)run_each_agent({2}, run), StartRefused);  // its exceptions reach run_process
}

TEST(AgentLaunch, TheStepConfigHasTheModeTheNeighbourWaitInNanosecondsAndTheWatchPeriod) {
  AgentOptions options;
  options.neighbour_wait_s = 3e-4;
  const AgentStepConfig config = agent_step_config(Mode::kRealtime, options, 1e-3);
  EXPECT_EQ(config.mode, Mode::kRealtime);
  EXPECT_EQ(config.neighbour_wait, 300us);
  EXPECT_EQ(config.watch_every, 20);  // 20 ms of simulated time at 1 kHz
  EXPECT_EQ(agent_step_config(Mode::kLockstep, options, 5e-3).watch_every, 4);
}

TEST(AgentLaunch, IdsTwiceAStatsFileWithoutIdAndAnUnknownArmAreRefused) {
  AgentOptions options;
  options.arm_ids = {1, 3};
  options.stats_file = "agent-{id}.json";
  EXPECT_NO_THROW(check_agent_ids(options));
  options.stats_file = "agent.json";
  EXPECT_THROW(check_agent_ids(options), StartRefused);
  options.arm_ids = {1};
  EXPECT_NO_THROW(check_agent_ids(options));  // one agent: one file
  // Written at the run's end: a file that cannot be written is refused at the start.
  options.stats_file = "/nonexistent-dir/agent-{id}.json";
  try {
    check_agent_ids(options);
    ADD_FAILURE() << "a stats file in a missing directory was accepted";
  } catch (const BadInput& e) {
    EXPECT_STREQ(e.what(), "--stats-file /nonexistent-dir/agent-1.json: directory /nonexistent-dir does not exist");
  }
  options.stats_file = "agent.json";
  options.arm_ids = {1, 3, 1};
  try {
    check_agent_ids(options);
    ADD_FAILURE() << "an id twice was accepted";
  } catch (const StartRefused& e) {
    EXPECT_STREQ(e.what(), "--id lists arm 1 twice");
  }
  const StepFixture f;
  options.arm_ids = {1, 9};
  try {
    check_agent_arms(options, f.scenario.spec, "case1.txtpb");
    ADD_FAILURE() << "arm 9 was accepted";
  } catch (const StartRefused& e) {
    EXPECT_STREQ(e.what(), "arm 9 is not in case1.txtpb");
  }
}

}  // namespace
}  // namespace armada::runtime
