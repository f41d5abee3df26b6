// A failed run's cause confirmed by running it again, in this process: once integrated more
// finely at the same control period, and once at a tenth of the period with the same
// integration. What a finer integration changes is an integration matter; what a shorter period
// changes is a sampling matter (the torque held for a period). The verdict reported is the one
// the reruns support, with what each gave; a deviation that changed nothing is a note.
//
// The reruns are simulate() of the same spec but for the one setting, so they are deterministic
// (a lockstep run's summary still equals sim's), and bounded by work, not by wall time: a rerun
// that would integrate more than kRerunWork arm-substeps is not tried, and the text says so.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "armada/core/monitor.hpp"
#include "armada/core/system.hpp"
#include "armada/core/verdict.hpp"

namespace armada::core {

// The finer rerun's RK4 substeps: at least this, and at least kFinerFactor times the run's.
inline constexpr int kFinerMinSubsteps = 64;
inline constexpr int kFinerFactor = 16;
// The shorter rerun's period: the run's divided by this.
inline constexpr int kShorterDivisor = 10;
// Arm-substeps a rerun may integrate: about 15 s of CPU on the CI machine kind (Case 1 runs
// about 3e6 arm-substeps a second with RK4); both reruns of a 60 s Case 1 run at 0.5 ms fit
// (3.1e7 at RK4 x 64, 1.9e7 at 0.05 ms).
inline constexpr double kRerunWork = 5e7;
// A Dormand–Prince rerun's work, per period, as this many times its substeps (it adapts its steps).
inline constexpr double kDopriWorkFactor = 8.0;

struct Rerun {
  std::string setting;       // "RK4 x 64" (at the run's period), "0.1 ms" (with the run's integration)
  bool tried = false;
  std::string not_tried;     // why not, when not tried
  bool converged = false;
  std::optional<double> settle_time_s;
  Verdict verdict = Verdict::kNotConverged;  // its own (unconfirmed) verdict
  double max_error_final_m = 0.0;
  std::vector<Vec2> ee_final;  // each arm's end-effector at the end, world frame
};

// Two runs whose arms end further apart than this moved differently: a tenth of the tolerance
// (Case 1's 1 mm), far above the 1e-12 m sim and lockstep agree to, far below a formation's size.
[[nodiscard]] double motion_difference_m(const SystemSpec& spec);
// The largest distance between where the run and the rerun end an arm.
[[nodiscard]] double ends_apart_m(const RunStats& stats, const Rerun& rerun);

struct Explanation {
  Rerun finer;    // the same period, integrated more finely
  Rerun shorter;  // a tenth of the period, the same integration
};

// The two specs the reruns use (tests and docs name them).
[[nodiscard]] SystemSpec finer_spec(const SystemSpec& spec);
[[nodiscard]] SystemSpec shorter_spec(const SystemSpec& spec);

// Runs both reruns (each within kRerunWork, else not tried).
[[nodiscard]] Explanation rerun_finer_and_shorter(const SystemSpec& spec);

// "at RK4 x 64: converged in 12.3 s", "at 0.1 ms: not converged (stalled)", "...: not tried (…)".
[[nodiscard]] std::string describe(const Rerun& rerun);

// The verdict the reruns support, from the run's own (`first`, judge's):
//   finer converged              integration inaccurate, the finer setting as the remedy;
//   else shorter converged       sampling (or the run's energy-pumping / diverged verdict), the
//                                period as the remedy;
//   else, a deviation or a turn  a note: the verdict judged without the accuracy monitors
//   neither changed the outcome  (stalled, still converging, not converged…);
//   otherwise                    `first`, with what the reruns gave.
// A no-data or held run keeps its verdict. A converged run (rerun on request) keeps it too; its
// warnings are confirmed, or made notes, by whether the rerun moved the arms differently: an
// integration warning by the finer rerun's ends (more than motion_difference_m apart), a
// sampling one by the shorter rerun's outcome. The reruns' lines go to `reruns`.
[[nodiscard]] VerdictReport confirm(const SystemSpec& spec, const RunStats& stats, const VerdictReport& first,
                                    const Explanation& reruns, std::optional<double> critical_period_s = std::nullopt);

}  // namespace armada::core
