// runtime::PlantLife: how every process of a run but the plant follows the plant's life, with
// time passed in (no DDS, no waiting).
#include <chrono>
#include <cstring>

#include <gtest/gtest.h>

#include "armada/io/exit_codes.hpp"
#include "armada/runtime/shared/plant_life.hpp"

namespace armada::runtime {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;
using End = PlantLife::End;

PeerStatus plant_in(std::uint32_t state, const char* text = "") {
  PeerStatus p;
  p.status.role = armada_wire_ROLE_PLANT;
  p.status.state = state;
  std::strncpy(p.status.text, text, sizeof p.status.text - 1);
  return p;
}

const PlantLife::Limits kCoordinatorLimits{.appear_within = seconds(20), .gone_after = seconds(5)};

TEST(PlantLife, NoPlantWithinTheStartTimeoutEndsTheWaitAndSaysSo) {
  const auto t0 = SteadyClock::now();
  PlantLife life(kCoordinatorLimits, t0);
  EXPECT_EQ(life.update(t0 + seconds(19), nullptr), End::kNone);
  EXPECT_EQ(life.update(t0 + seconds(21), nullptr), End::kNeverAppeared);
  EXPECT_EQ(life.why(), "no plant appeared within 20 s");
  EXPECT_EQ(life.exit_code(), kExitRuntime);
  // An end stays the end, whatever is heard after it.
  const PeerStatus running = plant_in(armada_wire_STATE_RUNNING);
  EXPECT_EQ(life.update(t0 + seconds(22), &running), End::kNeverAppeared);
}

TEST(PlantLife, ItsDoneEndsWellAndItsFailureEndsWithItsReason) {
  const auto t0 = SteadyClock::now();
  PlantLife done(kCoordinatorLimits, t0);
  const PeerStatus running = plant_in(armada_wire_STATE_RUNNING), finished = plant_in(armada_wire_STATE_DONE);
  EXPECT_EQ(done.update(t0 + seconds(1), &running), End::kNone);
  EXPECT_TRUE(done.seen());
  EXPECT_EQ(done.update(t0 + seconds(2), &finished), End::kDone);
  EXPECT_EQ(done.exit_code(), kExitOk);
  EXPECT_TRUE(done.why().empty());

  PlantLife failed(kCoordinatorLimits, t0);
  const PeerStatus failure = plant_in(armada_wire_STATE_FAILED, "agent 4 did not report ready within 20 s");
  EXPECT_EQ(failed.update(t0 + seconds(1), &failure), End::kFailed);
  EXPECT_EQ(failed.why(), "the plant failed: agent 4 did not report ready within 20 s");
  EXPECT_EQ(failed.exit_code(), kExitRuntime);
}

TEST(PlantLife, APlantSilentPastItsLimitIsGoneAndUnsetLimitsWaitForEver) {
  const auto t0 = SteadyClock::now();
  const PeerStatus running = plant_in(armada_wire_STATE_RUNNING);
  PlantLife life(kCoordinatorLimits, t0);
  EXPECT_EQ(life.update(t0 + seconds(1), &running), End::kNone);
  // The board drops a plant unheard for 1.5 s; it may come back (a resumed plant) before 5 s.
  EXPECT_EQ(life.update(t0 + seconds(5), nullptr), End::kNone);
  EXPECT_EQ(life.update(t0 + seconds(5) + milliseconds(500), &running), End::kNone);
  EXPECT_EQ(life.update(t0 + seconds(10) + milliseconds(400), nullptr), End::kNone);
  EXPECT_EQ(life.update(t0 + seconds(10) + milliseconds(600), nullptr), End::kGone);
  EXPECT_EQ(life.why(), "the plant has been silent for 5 s: the run is over");

  // The view's (and the agent's, whose lost plant is PlantPresence's): no limit, no end but DONE/FAILED.
  PlantLife patient({.appear_within = std::nullopt, .gone_after = std::nullopt}, t0);
  EXPECT_EQ(patient.update(t0 + seconds(1000), nullptr), End::kNone);
  EXPECT_EQ(patient.update(t0 + seconds(1001), &running), End::kNone);
  EXPECT_EQ(patient.update(t0 + seconds(5000), nullptr), End::kNone);
}

}  // namespace
}  // namespace armada::runtime
