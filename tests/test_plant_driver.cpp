// runtime::PlantDriver without DDS: the plant's run with an in-process controller as its
// transport, checked against core::ClosedLoop (armada sim); its start gate, tick clock and texts.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "armada/core/agent_core.hpp"
#include "armada/core/closed_loop.hpp"
#include "armada/io/exit_codes.hpp"
#include "armada/io/scenario.hpp"
#include "armada/io/trajectory_csv.hpp"
#include "armada/runtime/plant/plant_driver.hpp"

namespace armada::runtime {
namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<WireRevision> wire_revisions(const core::SystemSpec& spec) {
  std::vector<WireRevision> out;
  for (const core::FormationRevision& f : spec.formations) {
    WireRevision r{.revision = f.revision,
                   .t_effective_s = f.t_effective_s,
                   .revisions_scheduled = static_cast<std::uint32_t>(spec.formations.size()),
                   .edges = {}};
    for (const core::Edge& e : f.edges) r.edges.push_back({spec.arms[e.tail].id, spec.arms[e.head].id, e.distance_m});
    out.push_back(std::move(r));
  }
  return out;
}

// The agents in this process, answering every state at once as armada-agent does (its
// AgentCore, in the order ClosedLoop runs them); commands go to the driver as a listener would.
class InProcessAgents final : public PlantPorts {
 public:
  explicit InProcessAgents(const core::SystemSpec& spec) : spec_(spec) {
    for (const core::ArmSpec& arm : spec.arms) {
      neighbours_.push_back(core::all_neighbours(spec, arm.id));
      agents_.emplace_back(arm, spec.network, spec.control_period_s, neighbours_.back());
    }
  }
  void attach(PlantDriver& driver) { driver_ = &driver; }

  void send_states(std::int64_t k, double t, const std::vector<core::ArmState>& states) override {
    ++states_sent;
    if (silent_from && k >= *silent_from) return;
    const std::size_t n = agents_.size();
    Eigen::VectorXd p(2 * static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) {
      agents_[i].receive_state(k, states[i]);
      p.segment<2>(2 * static_cast<Eigen::Index>(i)) = agents_[i].position(k);
    }
    for (std::size_t i = 0; i < n; ++i) {
      for (std::uint32_t j : neighbours_[i]) {
        agents_[i].receive_neighbour(j, k, p.segment<2>(2 * static_cast<Eigen::Index>(spec_.index_of_id(j))));
      }
    }
    const core::FormationRevision& revision = spec_.revision_at(t);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t id = spec_.arms[i].id;
      armada_wire_TorqueCommand c =
          to_wire(id, k, agents_[i].command(k, core::incident_edges(spec_, revision, id)), revision.revision, 0, 0);
      if (corrupt_arm && *corrupt_arm == i && k == 3) c.tau_nm[0] = std::nan("");
      driver_->on_commands(i, [&](auto&& visit) {
        if (foreign_first) {  // the same step from a writer not of the arm's agent, first
          armada_wire_TorqueCommand forged = c;
          forged.tau_nm[0] += 1.0;
          visit(forged, false);
        }
        visit(c);
        if (duplicate) visit(c);  // a repeat is taken once, never stepped twice
      });
    }
  }
  void take_pending() override {}
  void progress(std::uint64_t, std::uint32_t) override {}
  void housekeeping(std::vector<WireRevision>&) override { ++housekeeping_calls; }

  std::optional<std::int64_t> silent_from;  // no answers from this step on
  std::optional<std::size_t> corrupt_arm;   // this arm's step-3 command is NaN
  bool duplicate = false;
  bool foreign_first = false;  // a foreign writer's command of each step comes before the agent's
  int states_sent = 0, housekeeping_calls = 0;

 private:
  const core::SystemSpec& spec_;
  std::vector<std::vector<std::uint32_t>> neighbours_;
  std::vector<core::AgentCore> agents_;
  PlantDriver* driver_ = nullptr;
};

// armada sim's trajectory of the scenario, written by the same writer.
std::string sim_trajectory(const io::LoadedScenario& scenario, const std::string& path) {
  {
    io::TrajectoryWriter sim(path, scenario.spec, 1);
    core::ClosedLoop loop(scenario.spec);
    for (std::int64_t k = 0; k <= scenario.spec.step_count(); ++k) {
      loop.compute_commands();
      sim.write(k, loop.time_s(), loop.states(), loop.tau_applied(), loop.p_world_true(), loop.formation());
      if (k < scenario.spec.step_count()) loop.advance();
    }
    sim.finish();
  }
  return read_file(path);
}

class PlantDriverTest : public ::testing::Test {
 protected:
  void SetUp() override {
    scenario_ = io::load_scenario(std::string(ARMADA_SOURCE_DIR) + "/scenarios/paper-case1.txtpb");
    scenario_.spec.duration_s = 0.2;  // 200 steps: enough to leave the start and cheap
    out_ = (std::filesystem::temp_directory_path() /
            ("armada-plant-driver-" + std::to_string(::getpid()) + "-" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name()))
               .string();
  }
  void TearDown() override { std::filesystem::remove_all(out_); }

  PlantDriverOptions options(bool realtime) const {
    return {.realtime = realtime,
            .mode_name = realtime ? "realtime" : "lockstep",
            .command_deadline_fraction = 0.6,
            .step_timeout_s = 0.3,
            .late_policy = core::LatePolicy::kZero,
            .out_dir = out_,
            .csv_every = 1};
  }

  // As armada-plant starts: the coordinator's revisions in, then listening.
  void listen(PlantDriver& driver, InProcessAgents& agents) const {
    agents.attach(driver);
    for (const WireRevision& r : wire_revisions(scenario_.spec)) driver.offer_revision(r);
    driver.start_listening();
  }

  io::LoadedScenario scenario_;
  std::string out_;
};

TEST_F(PlantDriverTest, LockstepWithInProcessAgentsEqualsTheClosedLoopBitForBit) {
  InProcessAgents agents(scenario_.spec);
  PlantDriver driver(scenario_, options(false), agents);
  agents.attach(driver);
  for (const WireRevision& r : wire_revisions(scenario_.spec)) driver.offer_revision(r);
  ASSERT_TRUE(driver.formation_complete());
  driver.start_listening();
  ASSERT_EQ(driver.run([] { return false; }), std::nullopt);
  EXPECT_EQ(driver.write_outputs(0.0), armada::kExitNotConverged);  // 0.2 s is far from converged
  EXPECT_EQ(agents.states_sent, scenario_.spec.step_count() + 1);

  const std::string run = read_file(out_ + "/trajectory.csv"), sim = sim_trajectory(scenario_, out_ + "/sim.csv");
  ASSERT_GT(run.size(), 1000u);
  EXPECT_EQ(run, sim);  // exact: the same core, the same commands in the same order
  EXPECT_NE(read_file(out_ + "/summary.json").find("\"ticks\": \"201\""), std::string::npos);
}

TEST_F(PlantDriverTest, LockstepRepeatedCommandsAreTakenOnceAndStepNothingTwice) {
  InProcessAgents agents(scenario_.spec);
  agents.duplicate = true;
  PlantDriver driver(scenario_, options(false), agents);
  listen(driver, agents);
  ASSERT_EQ(driver.run([] { return false; }), std::nullopt);
  (void)driver.write_outputs(0.0);
  EXPECT_EQ(agents.states_sent, scenario_.spec.step_count() + 1);
  EXPECT_EQ(driver.rejections().total(), 0u);  // a repeat is not malformed
  EXPECT_NE(read_file(out_ + "/summary.json").find("\"ticks\": \"201\""), std::string::npos);
}

// A well-formed command of the very step the plant waits at, from a writer not of the arm's
// agent (TopicOwner), arriving before the agent's: counted, and the run is the clean run's.
TEST_F(PlantDriverTest, LockstepCommandsOfAForeignWriterAreCountedAndNeverUsed) {
  std::string clean;
  {
    InProcessAgents agents(scenario_.spec);
    PlantDriver driver(scenario_, options(false), agents);
    listen(driver, agents);
    ASSERT_EQ(driver.run([] { return false; }), std::nullopt);
    (void)driver.write_outputs(0.0);
    clean = read_file(out_ + "/trajectory.csv");
  }
  InProcessAgents agents(scenario_.spec);
  agents.foreign_first = true;
  PlantDriver driver(scenario_, options(false), agents);
  listen(driver, agents);
  ASSERT_EQ(driver.run([] { return false; }), std::nullopt);
  (void)driver.write_outputs(0.0);
  EXPECT_EQ(read_file(out_ + "/trajectory.csv"), clean);
  const auto forged = static_cast<std::uint64_t>((scenario_.spec.step_count() + 1)) * scenario_.spec.arms.size();
  EXPECT_EQ(driver.rejections().of(kForeignWriter), forged);
  EXPECT_EQ(driver.rejections().total(), forged);
}

TEST_F(PlantDriverTest, LockstepNamesTheSilentAgentsAfterTheStepTimeout) {
  InProcessAgents agents(scenario_.spec);
  agents.silent_from = 5;
  PlantDriver driver(scenario_, options(false), agents);
  listen(driver, agents);
  const std::optional<std::string> failure = driver.run([] { return false; });
  ASSERT_TRUE(failure.has_value());
  EXPECT_EQ(*failure, "no command for step 5 from agent(s) 1, 2, 3, 4 within 0.3 s; in lockstep an agent waits for its "
                      "neighbours' positions, so one silent agent stalls the others (its log says which)");
  EXPECT_GE(agents.housekeeping_calls, 2);  // it looked after status while it waited (every 100 ms)
}

TEST_F(PlantDriverTest, NonFiniteCommandIsCountedNotUsed) {
  InProcessAgents agents(scenario_.spec);
  agents.corrupt_arm = 1;
  PlantDriver driver(scenario_, options(false), agents);
  listen(driver, agents);
  const std::optional<std::string> failure = driver.run([] { return false; });
  ASSERT_TRUE(failure.has_value());  // arm 2's step 3 never comes: lockstep cannot go on
  EXPECT_EQ(*failure, "no command for step 3 from agent(s) 2 within 0.3 s (1 samples rejected so far)");
  EXPECT_EQ(driver.rejections().total(), 1u);
}

TEST_F(PlantDriverTest, RealtimeRunsEveryTickAndAnswersInTimeAreNotLate) {
  scenario_.spec.duration_s = 0.05;  // 50 ticks of 1 ms
  InProcessAgents agents(scenario_.spec);
  PlantDriver driver(scenario_, options(true), agents);
  listen(driver, agents);
  ASSERT_EQ(driver.run([] { return false; }), std::nullopt);
  (void)driver.write_outputs(0.05);
  const std::string summary = read_file(out_ + "/summary.json");
  EXPECT_NE(summary.find("\"ticks\": \"51\""), std::string::npos) << summary;
  // Answers are given inside send_states, before the deadline is even looked at.
  EXPECT_NE(summary.find("\"late_commands\": \"0\""), std::string::npos) << summary;
}

TEST_F(PlantDriverTest, RevisionNamingAnUnknownArmIsRefusedAndLeavesTheFormationIncomplete) {
  InProcessAgents agents(scenario_.spec);
  PlantDriver driver(scenario_, options(false), agents);
  std::vector<WireRevision> revisions = wire_revisions(scenario_.spec);
  for (WireEdge& e : revisions.front().edges) {  // arm 4 relabelled 99: still rigid, but unknown here
    if (e.tail == 4) e.tail = 99;
    if (e.head == 4) e.head = 99;
  }
  driver.offer_revision(revisions.front());
  EXPECT_FALSE(driver.formation_complete());
  EXPECT_EQ(driver.rejections().total(), 1u);
}

TEST_F(PlantDriverTest, StopRequestEndsTheRunWithTheStep) {
  InProcessAgents agents(scenario_.spec);
  agents.silent_from = 2;
  PlantDriver driver(scenario_, options(false), agents);
  listen(driver, agents);
  EXPECT_EQ(driver.run([] { return true; }), "stopped by signal at step 2");
}

// The steps (first column: t) of a trajectory, in file order.
std::vector<double> trajectory_times(const std::string& csv) {
  std::vector<double> t;
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);  // the header
  while (std::getline(in, line)) t.push_back(std::stod(line.substr(0, line.find(','))));
  return t;
}

// A plant that dies mid-run (its agents stalled at step 120, then the process gone: the driver
// dropped with no outputs written) and a new one resumed from the checkpoint: the trajectory is
// sim's, bit for bit, every step once, and the summary says where it resumed.
TEST_F(PlantDriverTest, LockstepResumedFromItsCheckpointEqualsTheClosedLoopBitForBit) {
  InProcessAgents agents(scenario_.spec);  // the agents live on through the plant's death
  agents.silent_from = 120;
  {
    PlantDriver first(scenario_, options(false), agents);
    first.start_checkpoint(42);
    listen(first, agents);
    ASSERT_TRUE(first.run([] { return false; }).has_value());  // stalls at step 120 and fails
  }
  ASSERT_TRUE(std::filesystem::exists(out_ + "/plant.journal"));
  agents.silent_from.reset();
  PlantDriver resumed(scenario_, options(false), agents);
  resumed.resume_from(open_checkpoint(out_, scenario_, options(false)));
  listen(resumed, agents);
  resumed.prepare();
  EXPECT_EQ(resumed.resume_step(), 120);
  ASSERT_EQ(resumed.run([] { return false; }), std::nullopt);
  EXPECT_EQ(resumed.write_outputs(0.0), armada::kExitNotConverged);
  const std::string run = read_file(out_ + "/trajectory.csv");
  EXPECT_EQ(run, sim_trajectory(scenario_, out_ + "/sim.csv"));  // exact: the same inputs replayed in order
  const std::string summary = read_file(out_ + "/summary.json");
  EXPECT_NE(summary.find("\"ticks\": \"201\""), std::string::npos) << summary;  // each step counted once
  EXPECT_NE(summary.find("\"plant_resumes\""), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"step\": \"120\""), std::string::npos) << summary;
  EXPECT_FALSE(std::filesystem::exists(out_ + "/plant.journal"));  // a complete run leaves nothing to resume
}

// A checkpoint of another run (here: another duration) is refused with what differs, and a
// missing one says so; neither starts anything.
TEST_F(PlantDriverTest, ACheckpointOfAnotherRunOrNoneIsRefusedNamingWhy) {
  InProcessAgents agents(scenario_.spec);
  {
    PlantDriver first(scenario_, options(false), agents);
    first.start_checkpoint(7);
  }
  io::LoadedScenario longer = scenario_;
  longer.spec.duration_s = 0.3;
  try {
    (void)open_checkpoint(out_, longer, options(false));
    FAIL() << "a checkpoint of a 0.2 s run resumed as a 0.3 s one";
  } catch (const BadInput& e) {
    EXPECT_NE(std::string(e.what()).find("is the checkpoint of another run (duration: "), std::string::npos) << e.what();
  }
  try {
    (void)open_checkpoint(out_, scenario_, options(true));
    FAIL() << "a lockstep checkpoint resumed in real time";
  } catch (const BadInput& e) {
    EXPECT_NE(std::string(e.what()).find("mode: lockstep in the checkpoint, realtime now"), std::string::npos)
        << e.what();
  }
  std::filesystem::remove(out_ + "/plant.journal");
  EXPECT_THROW((void)open_checkpoint(out_, scenario_, options(false)), BadInput);
}

// Real time: stopped at about step 120 (as by a kill), resumed, the run ends with every step in
// its trajectory once, in order, and the resume in its summary.
TEST_F(PlantDriverTest, RealtimeResumedFromItsCheckpointHoldsEveryStepOnce) {
  InProcessAgents agents(scenario_.spec);
  {
    PlantDriver first(scenario_, options(true), agents);
    first.start_checkpoint(42);
    listen(first, agents);
    ASSERT_TRUE(first.run([&] { return first.step() >= 120; }).has_value());
  }
  PlantDriver resumed(scenario_, options(true), agents);
  resumed.resume_from(open_checkpoint(out_, scenario_, options(true)));
  listen(resumed, agents);
  resumed.prepare();
  EXPECT_GE(resumed.resume_step(), 120);
  ASSERT_EQ(resumed.run([] { return false; }), std::nullopt);
  (void)resumed.write_outputs(0.0);
  const std::vector<double> t = trajectory_times(read_file(out_ + "/trajectory.csv"));
  ASSERT_EQ(t.size(), static_cast<std::size_t>(scenario_.spec.step_count() + 1));
  for (std::size_t k = 0; k < t.size(); ++k) {
    // The file prints t to 1e-6 s, exact for k ms; a duplicate or a gap is off by a whole period.
    EXPECT_NEAR(t[k], scenario_.spec.time_of_step(static_cast<std::int64_t>(k)), 1e-9) << "row " << k;
  }
  const std::string summary = read_file(out_ + "/summary.json");
  EXPECT_NE(summary.find("\"ticks\": \"201\""), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"plant_resumes\""), std::string::npos) << summary;
}

TEST(TickClock, DeadlinesAreAbsoluteAndAnOverrunReanchorsInsteadOfBursting) {
  using std::chrono::microseconds;
  const SteadyClock::time_point start{};
  TickClock clock(microseconds(1000), 0.6, start);
  EXPECT_EQ(clock.due(3), start + microseconds(3000));
  EXPECT_EQ(clock.command_deadline(3), start + microseconds(3600));
  EXPECT_FALSE(clock.woke(3, start + microseconds(3900)));  // late, but by less than a period
  EXPECT_EQ(clock.due(4), start + microseconds(4000));       // so the schedule stands
  EXPECT_TRUE(clock.woke(4, start + microseconds(6500)));    // 2.5 periods late: an overrun
  EXPECT_EQ(clock.overruns(), 1u);
  EXPECT_EQ(clock.due(4), start + microseconds(6500));  // tick 4 is now, and the rest follow it
  EXPECT_EQ(clock.due(5), start + microseconds(7500));
  EXPECT_EQ(clock.command_deadline(5), start + microseconds(8100));
}

TEST(PlantStartBlocker, NamesWhatTheStartWaitsForInOrder) {
  PlantStartView view{.agents_not_ready = {2, 4},
                      .topics_matched = false,
                      .formation_complete = false,
                      .coordinator_ready = false,
                      .wait_for_recorder = true,
                      .recorder_ready = false};
  EXPECT_EQ(plant_start_blocker(view), "agents 2, 4 did not report ready");
  view.agents_not_ready = {3};
  EXPECT_EQ(plant_start_blocker(view), "agent 3 did not report ready");
  view.agents_not_ready.clear();
  EXPECT_EQ(plant_start_blocker(view), "no coordinator / complete formation");
  view.coordinator_ready = view.formation_complete = true;
  EXPECT_EQ(plant_start_blocker(view), "the recorder did not report ready");
  view.recorder_ready = true;
  EXPECT_EQ(plant_start_blocker(view), "agents (or the recorder) did not match the plant's topics");
  view.topics_matched = true;
  EXPECT_EQ(plant_start_blocker(view), std::nullopt);
}

TEST(PlantEventText, SaysWhatTheArmGetsAndWhy) {
  const core::WatchdogSpec watchdog{.timeout_s = 0.05, .safe = core::SafeTorque::kDamping};
  EXPECT_EQ(describe({.kind = core::PlantEvent::Kind::kWatchdogEngaged, .arm = 0, .command_step = 10}, 3, 0.1, 70,
                     watchdog),
            "arm 3: newest command is 60 steps old at t = 0.100 s (watchdog 0.05 s): applying the damping torque");
  EXPECT_EQ(describe({.kind = core::PlantEvent::Kind::kWatchdogEngaged, .arm = 0, .command_step = -1}, 3, 0.1, 70,
                     {.timeout_s = 0.05, .safe = core::SafeTorque::kZero}),
            "arm 3: newest command is missing at t = 0.100 s (watchdog 0.05 s): applying the zero torque");
  EXPECT_EQ(describe({.kind = core::PlantEvent::Kind::kJoint1Failed, .arm = 0, .command_step = 0}, 2, 1.5, 0, watchdog),
            "arm 2: joint 1 actuator failed at t = 1.500 s (scenario fault): it gets no torque from now on");
}

}  // namespace
}  // namespace armada::runtime
