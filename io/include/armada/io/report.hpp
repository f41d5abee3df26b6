// `armada report`: what the figures need that only the model knows, prepared for the renderer
// (tools/report/armada_report.py, matplotlib). For a run directory (the output of `sim` or
// `run`: summary.json, trajectory.csv, scenario.txtpb) it writes into the report directory
//   series.csv        per trajectory row: V, U = K_P V + kinetic (empty if the K_P differ),
//                     the kinetic energy, and f(q2) of each PA arm (Lemma 2.1's curve);
//   report-data.json  the arms' bases, link lengths and PA reachable curves, the revisions with
//                     their settle times, the desired formation realised next to the final
//                     positions, events (faults, revisions, process kills), link statistics and
//                     the summary itself.
// For a sweep directory (results.json) it writes report-data.json with the results.
// Every problem with the inputs is a ReportError naming the file and what is wrong (exit 2).
#pragma once

#include <stdexcept>
#include <string>

#include "armada/core/formation.hpp"
#include "armada/io/exit_codes.hpp"

namespace armada::io {

// Exit 2: the directory is not a run's or a sweep's.
class ReportError : public BadInput {
 public:
  using BadInput::BadInput;
};

// True when DIR holds a sweep's results.json rather than a run's summary.json.
[[nodiscard]] bool is_sweep_directory(const std::string& dir);

// Writes series.csv and report-data.json into out_dir; returns report-data.json's path.
std::string prepare_run_report(const std::string& run_dir, const std::string& out_dir);
std::string prepare_sweep_report(const std::string& sweep_dir, const std::string& out_dir);

// The desired formation's points nearest to `x` (stacked 2N): Levenberg–Marquardt on the
// distance residuals ‖z_k‖ − d_k started at x, so translation and rotation stay where the arms
// are. Returns x itself when it already fits to `tolerance_m`.
[[nodiscard]] Eigen::VectorXd realise_formation(const core::Formation& formation, const Eigen::VectorXd& x,
                                                double tolerance_m = 1e-12);

}  // namespace armada::io
