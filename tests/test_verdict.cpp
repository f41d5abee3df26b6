// Verdicts (core/verdict.hpp): each one produced by a scenario built for it, and none that is not
// deserved on the paper's cases and the shipped scenarios that converge.
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "armada/core/closed_loop.hpp"
#include "armada/core/delay_analysis.hpp"
#include "armada/core/explain.hpp"
#include "armada/core/verdict.hpp"
#include "armada/io/scenario.hpp"

namespace armada::core {
namespace {

std::string source(const std::string& relative) { return std::string(ARMADA_SOURCE_DIR) + "/" + relative; }

std::string text_of(const std::string& relative) {
  std::ifstream in(source(relative));
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Case 1 with its timing line replaced.
SystemSpec case1_with(const std::string& timing) {
  const std::string text = std::regex_replace(text_of("scenarios/paper-case1.txtpb"), std::regex("timing \\{[^}]*\\}"), timing);
  return io::parse_scenario(text, "case1 variant").spec;
}

// Three FA arms pulled 2.5 m apart at once (joints reach 1,300 rad/s in the first steps), without
// its timing line.
constexpr const char* kFastTransient = R"(name: "fast-transient"
gains { kp: 800 kd: 600 }
arms { id: 1 actuation: FULLY_ACTUATED base { x: 0 y: 0 } q0_rad: [-0.6, 1.0] }
arms { id: 2 actuation: FULLY_ACTUATED base { x: 1 y: 0 } q0_rad: [0.0, 1.0] }
arms { id: 3 actuation: FULLY_ACTUATED base { x: 2 y: 0 } q0_rad: [0.6, 1.0] }
formation {
  edges { tail: 1 head: 2 distance_m: 3.0 }
  edges { tail: 2 head: 3 distance_m: 3.0 }
  edges { tail: 3 head: 1 distance_m: 3.0 }
}
)";

VerdictReport judged(const SystemSpec& spec, std::optional<double> critical = std::nullopt) {
  return judge(spec, simulate(spec), critical);
}

TEST(Verdict, ConvergedRunsOfShippedScenariosGetNoWarning) {
  for (const char* name : {"paper-case1", "paper-case2", "paper-case3", "paper-case1-resize", "triangle3", "hexa6-mixed",
                           "faults/case1-actuator-at-rest", "faults/case1-restarts"}) {
    const SystemSpec spec = io::load_scenario(source(std::string("scenarios/") + name + ".txtpb")).spec;
    const RunStats stats = simulate(spec);
    const VerdictReport r = judge(spec, stats);
    if (!stats.converged) continue;  // those are judged below or are not meant to converge
    EXPECT_EQ(r.verdict, Verdict::kConverged) << name << ": " << r.text;
    EXPECT_TRUE(r.warnings.empty()) << name << ": " << (r.warnings.empty() ? "" : r.warnings.front());
  }
}

TEST(Verdict, StillConvergingEstimatesTheTimeLeft) {
  SystemSpec spec = case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 5 }");
  const VerdictReport r = judged(spec);
  ASSERT_EQ(r.verdict, Verdict::kStillConverging) << r.text;
  ASSERT_TRUE(r.time_left_s.has_value());
  // The full run settles at 13.83 s; an exponential at the last fifth's rate says within a second.
  EXPECT_NEAR(5.0 + *r.time_left_s, 13.83, 1.0) << r.text;
}

TEST(Verdict, EnergyPumpingNamesTheRiseAndAPeriodThatHolds) {
  // Case 1 is stable below about 1.18 ms (where a finer run settles); at 1.2 ms U grows.
  const SystemSpec spec = case1_with("timing { control_period_s: 0.0012 substeps: 4 integrator: RK4 duration_s: 20 }");
  const SettledStability settled = settled_stability(spec);
  ASSERT_TRUE(settled.fine_run_converged);
  const VerdictReport r = judged(spec, settled.critical_period_s);
  ASSERT_EQ(r.verdict, Verdict::kEnergyPumping) << r.text;
  ASSERT_TRUE(r.suggested_period_s.has_value());
  EXPECT_LT(*r.suggested_period_s, 0.0012);
  EXPECT_GT(*r.suggested_period_s, 0.001);  // Case 1 converges at 1 ms
  EXPECT_NE(r.text.find("U rose by"), std::string::npos) << r.text;
  // And the period it names does hold: Case 1 at 1 ms converges without a pumping warning.
  const SystemSpec shorter = case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 20 }");
  const VerdictReport fine = judged(shorter);
  EXPECT_EQ(fine.verdict, Verdict::kConverged) << fine.text;
}

TEST(Verdict, DivergedWhenTheLoopBlowsUp) {
  const VerdictReport r = judged(case1_with("timing { control_period_s: 0.004 substeps: 4 integrator: RK4 duration_s: 2 }"));
  EXPECT_EQ(r.verdict, Verdict::kDiverged) << r.text;
}

TEST(Verdict, InaccurateIntegrationNamesTheArmAndTheDrift) {
  // One semi-implicit Euler step per period: the PA arm's conserved joint-1 momentum drifts.
  const VerdictReport r =
      judged(case1_with("timing { control_period_s: 0.001 substeps: 1 integrator: SEMI_IMPLICIT_EULER duration_s: 5 }"));
  ASSERT_EQ(r.verdict, Verdict::kInaccurate) << r.text;
  EXPECT_NE(r.text.find("arm 4"), std::string::npos) << r.text;
  EXPECT_NE(r.text.find("with SEMI_IMPLICIT_EULER x 1 at 1 ms"), std::string::npos) << r.text;  // how it integrated
  EXPECT_EQ(r.text.find("raise substeps"), std::string::npos) << r.text;  // no remedy before a rerun shows one
  // Converged but drifting: a warning, not a verdict.
  const VerdictReport converged =
      judged(case1_with("timing { control_period_s: 0.001 substeps: 1 integrator: SEMI_IMPLICIT_EULER duration_s: 20 }"));
  EXPECT_EQ(converged.verdict, Verdict::kConverged) << converged.text;
  ASSERT_EQ(converged.warnings.size(), 1u);
  EXPECT_NE(converged.warnings.front().find("joint-1 momentum"), std::string::npos) << converged.warnings.front();
}

// Links that carry nothing the control law can use: every position lost, every command delayed
// past the run's end, every state lost. The arms then stall, spin or pump energy, but the cause
// is the network, and the verdict names the kind of link and why (they had read as "stalled at an
// equilibrium" or "pumps energy: try a shorter period").
TEST(Verdict, NoDataWhenAKindOfLinkDeliversNothing) {
  const std::string base = std::regex_replace(text_of("scenarios/paper-case1.txtpb"), std::regex("timing \\{[^}]*\\}"),
                                              "timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 0.5 }");
  for (const auto& [network, says] : std::vector<std::pair<std::string, std::string>>{
           {"network { neighbour { loss: 1 } }", "not one position between neighbours was delivered in the run, on any of the 10 links (agent 2 -> agent 1: all 501 lost)"},
           {"network { agent_to_plant { delay_s: 100 } }", "not one command from an agent to the plant was delivered in the run, on any of the 4 links (agent 1 -> plant: in flight at the end: a delay longer than the run)"},
           {"network { plant_to_agent { loss: 1 } }", "not one joint state from the plant to an agent was delivered"}}) {
    const SystemSpec spec = io::parse_scenario(base + "\n" + network + "\n", "cut off").spec;
    const VerdictReport r = judged(spec);
    EXPECT_EQ(r.verdict, Verdict::kNoData) << network << ": " << r.text;
    EXPECT_NE(r.text.find(says), std::string::npos) << r.text;
    EXPECT_STREQ(verdict_name(r.verdict), "no-data");
  }
  // One neighbour link cut, the others through: judged as before, with the silent link named.
  const SystemSpec one = io::parse_scenario(base + "\nnetwork { links { kind: NEIGHBOUR from: 2 to: 1 impairment { loss: 1 } } }\n", "one cut").spec;
  const VerdictReport r = judged(one);
  EXPECT_NE(r.verdict, Verdict::kNoData) << r.text;
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.back().find("1 link(s) delivered nothing in the run: agent 2 -> agent 1 (all 501 lost)"), std::string::npos)
      << r.warnings.back();
}

// An arm whose commands stop coming is held on the watchdog's torque: that is the run's verdict
// (before, the same run read "still converging", with the time left to go).
TEST(Verdict, HeldWhenAnArmsCommandsStopComing) {
  const std::string base = std::regex_replace(text_of("scenarios/paper-case1.txtpb"), std::regex("timing \\{[^}]*\\}"),
                                              "timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 5 }");
  const SystemSpec spec = io::parse_scenario(
      base + "\nnetwork { links { kind: AGENT_TO_PLANT from: 2 impairment { outages { t_start_s: 1.5 t_end_s: 100 } } } }\n",
      "arm 2 cut off").spec;
  const RunStats stats = simulate(spec);
  const VerdictReport r = judge(spec, stats);
  ASSERT_EQ(r.verdict, Verdict::kHeld) << r.text;
  EXPECT_STREQ(verdict_name(r.verdict), "held");
  // Cut at 1.5 s, the watchdog takes over 50 ms later: 3,451 of the 5,001 steps (69 %).
  EXPECT_NE(r.text.find("arm 2 was held on the plant's watchdog torque for 3451 of 5001 steps (69 %"), std::string::npos)
      << r.text;
  // A short cut, in a run that converges: a warning, not the verdict (cut at 1.5 s, held from
  // 1.55 s to 2 s).
  const std::string long_base = std::regex_replace(base, std::regex("duration_s: 5"), "duration_s: 20");
  const SystemSpec brief = io::parse_scenario(
      long_base + "\nnetwork { links { kind: AGENT_TO_PLANT from: 2 impairment { outages { t_start_s: 1.5 t_end_s: 2 } } } }\n",
      "arm 2 cut briefly").spec;
  const VerdictReport b = judged(brief);
  ASSERT_EQ(b.verdict, Verdict::kConverged) << b.text;
  ASSERT_FALSE(b.warnings.empty());
  EXPECT_NE(b.warnings.front().find("arm 2 was held on the plant's watchdog torque for 450 of 20001 steps"), std::string::npos)
      << b.warnings.front();
}

TEST(Verdict, StalledAtAnEquilibriumThatIsNotTheFormation) {
  const SystemSpec spec = io::load_scenario(source("scenarios/verdicts/stalled-collinear.txtpb")).spec;
  const RunStats stats = simulate(spec);
  const VerdictReport r = judge(spec, stats);
  ASSERT_EQ(r.verdict, Verdict::kStalled) << r.text;
  EXPECT_GT(stats.max_distance_error_m, 0.2);  // 0.5 m sides; the ends stand 0.577 m apart
}

// Three FA arms pulled 2.5 m apart at once: joints reach 1,300 rad/s in the first steps. RK4 with
// 4 substeps misses the period's energy balance by hundreds of J; the error-controlled
// integrator keeps it, and the only warning left is the turn per period.
TEST(Verdict, EnergyBalanceTellsTheIntegratorsApart) {
  const std::string base = kFastTransient;
  const SystemSpec rk4 = io::parse_scenario(base + "timing { control_period_s: 0.001 substeps: 4 duration_s: 5 }", "rk4").spec;
  const SystemSpec dopri = io::parse_scenario(
      base + "timing { control_period_s: 0.001 substeps: 4 integrator: DORMAND_PRINCE_45 duration_s: 5 }", "dopri").spec;
  const RunStats a = simulate(rk4);
  const RunStats b = simulate(dopri);
  EXPECT_GT(a.energy_balance_error_j, 1.0);   // 506 J measured
  EXPECT_LT(b.energy_balance_error_j, 1e-3);  // 2.8e-5 J measured
  const VerdictReport ra = judge(rk4, a);
  const VerdictReport rb = judge(dopri, b);
  const auto mentions = [](const VerdictReport& r, const std::string& what) {
    bool found = r.text.find(what) != std::string::npos;
    for (const std::string& w : r.warnings) found = found || w.find(what) != std::string::npos;
    return found;
  };
  EXPECT_TRUE(mentions(ra, "energy balance")) << ra.text;
  EXPECT_FALSE(mentions(rb, "energy balance")) << rb.text;
  EXPECT_TRUE(mentions(rb, "in one control period")) << rb.text;
}

// The fallback, from statistics built by hand: still moving, the error not falling, no energy
// rise, nothing drifting (no natural scenario sits there for long: a loop that keeps moving
// without damping its energy away is pumping it).
// Early times are given to the millisecond: a rise from 6 to 12 ms had read "from t = 0.01 s to
// 0.01 s" (rounded to 10 ms).
TEST(Verdict, EarlyTimesAreNotRoundedIntoOneInstant) {
  const SystemSpec spec = case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 10 }");
  RunStats stats;
  stats.converged = false;
  stats.energy_initial = 10.0;
  stats.energy_rise_base = 10.0;
  stats.energy_rise = 5.0;  // half of U(0): pumping
  stats.energy_rise_from_s = 0.006;
  stats.energy_rise_to_s = 0.012;
  stats.energy_final = 15.0;
  stats.energy_min_last = 10.0;
  stats.kinetic_final_j = 1.0;
  for (int i = 0; i <= 100; ++i) {
    stats.trend.push_back({.t_s = 0.1 * i, .potential = 0.01, .energy = 10.0, .kinetic_j = 1.0, .max_error_m = 0.05,
                           .revision = 1, .q = {}});
  }
  stats.arms.resize(spec.arms.size());
  const VerdictReport r = judge(spec, stats);
  ASSERT_EQ(r.verdict, Verdict::kEnergyPumping) << r.text;
  EXPECT_NE(r.text.find("from t = 0.006 s to 0.012 s"), std::string::npos) << r.text;
  // Within one millisecond: in ms, still two times.
  stats.energy_rise_from_s = 0.0061;
  stats.energy_rise_to_s = 0.0064;
  EXPECT_NE(judge(spec, stats).text.find("from t = 6.1 ms to 6.4 ms"), std::string::npos) << judge(spec, stats).text;
}

TEST(Verdict, NotConvergedWhenNoCauseIsSeen) {
  const SystemSpec spec = case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 10 }");
  RunStats stats;
  stats.converged = false;
  stats.max_distance_error_m = 0.05;
  stats.energy_initial = 10.0;
  stats.energy_final = 10.0;
  stats.energy_min_last = 10.0;
  stats.kinetic_final_j = 1.0;  // moving
  for (int i = 0; i <= 100; ++i) {
    stats.trend.push_back({.t_s = 0.1 * i, .potential = 0.01, .energy = 10.0, .kinetic_j = 1.0, .max_error_m = 0.05,
                           .revision = 1, .q = {}});
  }
  stats.arms.resize(spec.arms.size());
  const VerdictReport r = judge(spec, stats);
  EXPECT_EQ(r.verdict, Verdict::kNotConverged) << r.text;
  EXPECT_NE(r.text.find("still moving"), std::string::npos) << r.text;
  // The same at rest is a stall; with the error falling, still converging.
  stats.kinetic_final_j = 0.0;
  EXPECT_EQ(judge(spec, stats).verdict, Verdict::kStalled);
  stats.kinetic_final_j = 1.0;
  stats.trend.back().max_error_m = 0.04;
  EXPECT_EQ(judge(spec, stats).verdict, Verdict::kStillConverging);
}

// ---- The cause confirmed by rerun (core/explain.hpp): one purpose-built run per case. ----

VerdictReport confirmed(const SystemSpec& spec, bool converged_too = false) {
  const RunStats stats = simulate(spec);
  const VerdictReport first = judge(spec, stats);
  EXPECT_TRUE(converged_too || first.verdict != Verdict::kConverged) << first.text;
  return confirm(spec, stats, first, rerun_finer_and_shorter(spec));
}

bool mentions(const VerdictReport& r, const std::string& what) {
  bool found = r.text.find(what) != std::string::npos;
  for (const std::string& w : r.warnings) found = found || w.find(what) != std::string::npos;
  return found;
}

// A far start of Case 1: joints turn radians in one period with the torque held. RK4 x 64 at
// 1 ms fails as RK4 x 4 does; 0.1 ms converges. The sampled loop, not the integration.
TEST(Explain, ARunOnlyAShorterPeriodSavesIsSampling) {
  const SystemSpec spec = io::load_scenario(source("scenarios/verdicts/case1-far-sampling.txtpb")).spec;
  const VerdictReport r = confirmed(spec);
  ASSERT_EQ(r.verdict, Verdict::kSampling) << r.text;
  EXPECT_NE(r.text.find("in one control period of 1 ms with the torque held"), std::string::npos) << r.text;
  EXPECT_NE(r.text.find("at RK4 x 64: not converged"), std::string::npos) << r.text;
  EXPECT_NE(r.text.find("at 0.1 ms: converged in"), std::string::npos) << r.text;
  EXPECT_NE(r.text.find("shorten the control period"), std::string::npos) << r.text;
  // Advice that holds: nothing the reruns did not show to help.
  EXPECT_EQ(r.text.find("substeps:"), std::string::npos) << r.text;
  EXPECT_EQ(r.text.find("DORMAND_PRINCE_45"), std::string::npos) << r.text;
  ASSERT_TRUE(r.suggested_period_s.has_value());
  EXPECT_DOUBLE_EQ(*r.suggested_period_s, 1e-4);
  EXPECT_STREQ(verdict_name(r.verdict), "sampling");
  EXPECT_EQ(r.check, "confirmed by rerun");
}

// The violent transient of EnergyBalanceTellsTheIntegratorsApart, run with --explain (it
// converges): at RK4 x 4 the integration is confirmed to matter (RK4 x 64 ends the arms
// 4.2e-4 m away, measured), and the turn per period is a note (0.1 ms converges as well).
// Dormand–Prince has no integration warning, and its finer rerun is not tried: it is
// error-controlled already.
TEST(Explain, AViolentTransientIsAnIntegrationMatterForRk4x4AndNotForDormandPrince) {
  const std::string base = kFastTransient;
  const SystemSpec rk4 = io::parse_scenario(base + "timing { control_period_s: 0.001 substeps: 4 duration_s: 5 }", "rk4").spec;
  const VerdictReport r = confirmed(rk4, true);
  ASSERT_EQ(r.verdict, Verdict::kConverged) << r.text;
  EXPECT_TRUE(mentions(r, "integration inaccurate, confirmed by rerun (at RK4 x 64 the arms end 0.00042 m")) << r.warnings.size();
  EXPECT_TRUE(mentions(r, "a note (at 0.1 ms it converges as well")) << r.warnings.size();
  const SystemSpec dopri = io::parse_scenario(
      base + "timing { control_period_s: 0.001 substeps: 4 integrator: DORMAND_PRINCE_45 duration_s: 5 }", "dopri").spec;
  const VerdictReport d = confirmed(dopri, true);
  ASSERT_EQ(d.verdict, Verdict::kConverged) << d.text;
  EXPECT_FALSE(mentions(d, "integration inaccurate")) << d.text;
  ASSERT_EQ(d.reruns.size(), 2u);
  EXPECT_NE(d.reruns[0].find("not tried (the run is error-controlled already"), std::string::npos) << d.reruns[0];
}

// A far start of Case 1 at 0.5 ms comes to rest away from the formation; on the way a joint
// turned 0.95 rad in one period and the PA arm's Lemma 2.1 deviation reached 1.4e-6 rad, just
// past its bound. Neither rerun changes the outcome: stalled, with both as notes.
TEST(Explain, AStallWithASmallDeviationIsAStallAndTheDeviationANote) {
  const SystemSpec spec = io::load_scenario(source("scenarios/verdicts/case1-far-stall.txtpb")).spec;
  const RunStats stats = simulate(spec);
  ASSERT_TRUE(stats.arms[3].lemma_deviation_max_rad.has_value());
  EXPECT_GT(*stats.arms[3].lemma_deviation_max_rad, kLemmaDriftRad);
  EXPECT_LT(*stats.arms[3].lemma_deviation_max_rad, 10 * kLemmaDriftRad);  // small: 1.4e-6 rad measured
  EXPECT_EQ(judge(spec, stats).verdict, Verdict::kSampling);  // what the monitors alone said
  const VerdictReport r = confirm(spec, stats, judge(spec, stats), rerun_finer_and_shorter(spec));
  ASSERT_EQ(r.verdict, Verdict::kStalled) << r.text;
  ASSERT_GE(r.warnings.size(), 2u);
  EXPECT_EQ(r.warnings[0].rfind("a note, not the cause (a finer integration and a shorter period did not change the outcome): "
                                "sampling: a joint turned 0.949 rad",
                                0),
            0u)
      << r.warnings[0];
  EXPECT_NE(r.warnings[1].find("integration inaccurate: arm 4's |q1 - f(q2)| reached 1.4e-06 rad"), std::string::npos)
      << r.warnings[1];
  EXPECT_EQ(r.reruns, (std::vector<std::string>{"at RK4 x 64: not converged (sampling)",
                                                "at 0.05 ms: not converged (stalled)"}));
}

// Case 1 at 1.2 ms pumps energy; a tenth of the period converges: the verdict stays energy
// pumping (what the loop does), its remedy now one a rerun showed, and no text calls the period
// untried.
TEST(Explain, EnergyPumpingIsConfirmedByTheShorterPeriod) {
  const VerdictReport r = confirmed(case1_with("timing { control_period_s: 0.0012 substeps: 4 integrator: RK4 duration_s: 20 }"));
  ASSERT_EQ(r.verdict, Verdict::kEnergyPumping) << r.text;
  EXPECT_NE(r.text.find("confirmed by rerun"), std::string::npos) << r.text;
  EXPECT_NE(r.text.find("at 0.12 ms: converged in"), std::string::npos) << r.text;
  EXPECT_FALSE(mentions(r, kPeriodNotTried)) << r.text;
  // Unconfirmed (--no-explain), the period is named as not tried.
  const SystemSpec spec = case1_with("timing { control_period_s: 0.0012 substeps: 4 integrator: RK4 duration_s: 20 }");
  EXPECT_NE(judged(spec).text.find("is not tried by a rerun"), std::string::npos) << judged(spec).text;
}

// Case 1 stopped at 5 s is still converging: neither rerun converges in 5 s either, so that
// stays the verdict, with what each gave.
TEST(Explain, AStillConvergingRunStaysSoWithWhatTheRerunsGave) {
  const VerdictReport r = confirmed(case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 5 }"));
  ASSERT_EQ(r.verdict, Verdict::kStillConverging) << r.text;
  ASSERT_EQ(r.reruns.size(), 2u);
  EXPECT_EQ(r.reruns[0], "at RK4 x 64: not converged (still-converging)");
  EXPECT_EQ(r.reruns[1], "at 0.1 ms: not converged (still-converging)");
  EXPECT_NE(r.text.find("(at RK4 x 64: not converged"), std::string::npos) << r.text;
  EXPECT_EQ(r.check, "checked by rerun (neither rerun converges)");
}

// A rerun beyond kRerunWork is not tried, and says so: 1,000 s of Case 1 would be 2.6e8
// arm-substeps at RK4 x 64.
TEST(Explain, ARerunBeyondItsWorkIsNotTriedAndSaysSo) {
  const Explanation e =
      rerun_finer_and_shorter(case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 1000 }"));
  EXPECT_FALSE(e.finer.tried);
  EXPECT_FALSE(e.shorter.tried);
  EXPECT_EQ(describe(e.finer), "at RK4 x 64: not tried (it would integrate 256e6 arm-substeps, more than the 50e6 a rerun may)");
  EXPECT_EQ(finer_spec(case1_with("timing { control_period_s: 0.001 substeps: 8 integrator: RK4 duration_s: 1 }")).substeps, 128);
}

// The error-controlled integrator is an option, not the default: on the paper's Case 1 it and the
// default (RK4, 4 substeps) agree to well within the 1e-9 m the reproduction is held to.
TEST(Integration, ErrorControlledCase1AgreesWithTheDefault) {
  const SystemSpec rk4 = case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: RK4 duration_s: 20 }");
  const SystemSpec dopri =
      case1_with("timing { control_period_s: 0.001 substeps: 4 integrator: DORMAND_PRINCE_45 duration_s: 20 }");
  const RunStats a = simulate(rk4);
  const RunStats b = simulate(dopri);
  ASSERT_TRUE(a.converged && b.converged);
  for (std::size_t i = 0; i < a.arms.size(); ++i) {
    EXPECT_LT((a.arms[i].p_world_ee_final - b.arms[i].p_world_ee_final).norm(), 1e-9) << "arm " << a.arms[i].id;
  }
  EXPECT_EQ(a.settle_time_s, b.settle_time_s);
}

}  // namespace
}  // namespace armada::core
