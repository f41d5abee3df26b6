#include "armada/io/report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <vector>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "armada/core/arm.hpp"
#include "armada/core/format.hpp"
#include "armada/core/levenberg_marquardt.hpp"
#include "armada/io/files.hpp"
#include "armada/io/scenario.hpp"
#include "armada/io/telemetry.hpp"

namespace armada::io {
namespace {

using nlohmann::json;

constexpr int kCurveSamples = 721;  // the lemma curve every half degree of q2

// series.csv feeds plots and checks: every number reads back as the same double.
using core::format_exact;

std::string read_file(const std::string& path) {
  std::optional<std::string> text = read_text_file(path);
  if (!text) throw ReportError(path + ": cannot be read (is this the directory of a run?)");
  return std::move(*text);
}

json parse_json(const std::string& path) {
  try {
    return json::parse(read_file(path));
  } catch (const json::exception& e) {
    throw ReportError(path + ": not valid JSON (" + std::string(e.what()) + ")");
  }
}

// trajectory.csv, the columns the series need: t, revision, and each arm's q and q̇.
struct Trajectory {
  std::vector<double> t_s;
  std::vector<std::uint32_t> revision;
  std::vector<std::vector<core::ArmState>> states;  // per row, per arm
};

Trajectory read_trajectory(const std::string& path, const core::SystemSpec& spec) {
  std::ifstream in(path);
  if (!in) throw ReportError(path + ": cannot be read (a run that did not finish leaves trajectory.csv.partial)");
  std::string line;
  if (!std::getline(in, line)) throw ReportError(path + ": empty");
  std::map<std::string, std::size_t> column;
  {
    std::stringstream header(line);
    std::string name;
    for (std::size_t i = 0; std::getline(header, name, ','); ++i) column[name] = i;
  }
  const auto index = [&](const std::string& name) {
    const auto it = column.find(name);
    if (it == column.end()) throw ReportError(path + ": has no column " + name + " (not this scenario's trajectory?)");
    return it->second;
  };
  const std::size_t t_col = index("t_s"), revision_col = index("revision");
  // Every arm's columns and no others: a trajectory of another run beside this scenario (with an
  // arm more, say) would otherwise be drawn as if it were this one's.
  std::size_t arms_in_file = 0;
  for (const auto& [name, at] : column) arms_in_file += name.starts_with("arm") && name.ends_with("_q1_rad");
  if (arms_in_file != spec.arms.size()) {
    throw ReportError(path + ": has the columns of " + std::to_string(arms_in_file) + " arms, the scenario " +
                      std::to_string(spec.arms.size()) + " (not this scenario's trajectory?)");
  }
  std::vector<std::array<std::size_t, 4>> arm_cols;
  for (const core::ArmSpec& a : spec.arms) {
    const std::string p = "arm" + std::to_string(a.id) + "_";
    arm_cols.push_back({index(p + "q1_rad"), index(p + "q2_rad"), index(p + "q1_dot_rad_s"), index(p + "q2_dot_rad_s")});
  }
  Trajectory out;
  std::vector<double> fields;
  for (std::size_t row = 2; std::getline(in, line); ++row) {
    fields.clear();
    const char* c = line.c_str();
    while (true) {
      char* end = nullptr;
      fields.push_back(std::strtod(c, &end));
      if (end == c) fields.back() = std::nan("");  // an empty cell (an edge the revision lacks)
      c = end;
      while (*c != ',' && *c != '\0') ++c;
      if (*c == '\0') break;
      ++c;
    }
    if (fields.size() < column.size()) {
      throw ReportError(path + ": line " + std::to_string(row) + " has " + std::to_string(fields.size()) +
                        " fields, the header " + std::to_string(column.size()));
    }
    if (!std::isfinite(fields[t_col])) {
      throw ReportError(path + ": line " + std::to_string(row) + " has no time (t_s '" + line.substr(0, line.find(',')) + "')");
    }
    if (!out.t_s.empty() && fields[t_col] < out.t_s.back()) {
      throw ReportError(path + ": line " + std::to_string(row) + "'s time " + line.substr(0, line.find(',')) +
                        " is before the line above it (a trajectory's time never goes back)");
    }
    out.t_s.push_back(fields[t_col]);
    out.revision.push_back(static_cast<std::uint32_t>(fields[revision_col]));
    std::vector<core::ArmState>& states = out.states.emplace_back();
    for (const auto& cols : arm_cols) {
      core::ArmState s;
      s.q = core::Vec2(fields[cols[0]], fields[cols[1]]);
      s.q_dot = core::Vec2(fields[cols[2]], fields[cols[3]]);
      states.push_back(s);
    }
  }
  if (out.t_s.empty()) throw ReportError(path + ": has a header but no rows");
  return out;
}

const core::FormationRevision& revision_numbered(const core::SystemSpec& spec, std::uint32_t number) {
  for (const core::FormationRevision& r : spec.formations) {
    if (r.revision == number) return r;
  }
  return spec.formations.front();
}

std::optional<double> common_kp(const core::SystemSpec& spec) {
  const double kp = spec.arms.front().gains.kp;
  for (const core::ArmSpec& a : spec.arms) {
    if (a.gains.kp != kp) return std::nullopt;
  }
  return kp;
}

Eigen::VectorXd ee_positions(const core::SystemSpec& spec, const std::vector<core::ArmState>& states) {
  Eigen::VectorXd x(2 * spec.arm_count());
  for (std::size_t i = 0; i < states.size(); ++i) {
    x.segment<2>(2 * static_cast<Eigen::Index>(i)) = core::ee_position(spec.arms[i].model, states[i].q);
  }
  return x;
}

// series.csv: V, U, kinetic energy and each PA arm's f(q2) per trajectory row.
void write_series(const std::string& path, const core::SystemSpec& spec, const Trajectory& trajectory) {
  std::vector<std::optional<core::PaLemmaCurve>> curves;
  std::string text = "t_s,potential_V,lyapunov_U,kinetic_J";
  for (const core::ArmSpec& a : spec.arms) {
    if (a.actuation == core::Actuation::kPassiveActive) {
      curves.emplace_back(std::in_place, a.model, a.initial.q);
      text += ",arm" + std::to_string(a.id) + "_f_q2_rad";
    } else {
      curves.emplace_back();
    }
  }
  text += "\n";
  const std::optional<double> kp = common_kp(spec);
  std::map<std::uint32_t, core::Formation> graphs;
  for (const core::FormationRevision& r : spec.formations) graphs.emplace(r.revision, core::Formation(spec.arm_count(), r.edges));
  for (std::size_t row = 0; row < trajectory.t_s.size(); ++row) {
    const std::vector<core::ArmState>& states = trajectory.states[row];
    const auto graph = graphs.find(trajectory.revision[row]);
    const core::Formation& formation = graph != graphs.end() ? graph->second : graphs.begin()->second;
    const double potential = formation.potential(ee_positions(spec, states));
    double kinetic = 0.0;
    for (std::size_t i = 0; i < states.size(); ++i) {
      kinetic += 0.5 * states[i].q_dot.dot(core::mass_matrix(spec.arms[i].model, states[i].q) * states[i].q_dot);
    }
    text += format_exact(trajectory.t_s[row]) + "," + format_exact(potential) + ",";
    if (kp) text += format_exact(*kp * potential + kinetic);
    text += "," + format_exact(kinetic);
    for (std::size_t i = 0; i < curves.size(); ++i) {
      if (curves[i]) text += "," + format_exact(curves[i]->q1_of(states[i].q[1]));
    }
    text += "\n";
  }
  write_text_file(path, text);
}

json point(const core::Vec2& p) { return json::array({p.x(), p.y()}); }

}  // namespace

namespace {

// The desired shape's distance residuals in the stacked positions, for core::levenberg_marquardt.
class RealiseFormation : public core::LeastSquaresProblem {
 public:
  explicit RealiseFormation(const core::Formation& formation) : formation_(formation) {}
  [[nodiscard]] Eigen::VectorXd residual(const Eigen::VectorXd& x) const override { return formation_.distance_errors(x); }
  // ∂‖z_k‖/∂x: the rigidity matrix's row k (∂‖z_k‖²/∂x = 2 z_k ⊗ ±1) over 2‖z_k‖.
  [[nodiscard]] Eigen::SparseMatrix<double> jacobian(const Eigen::VectorXd& x) const override {
    const Eigen::VectorXd r = formation_.distance_errors(x);
    Eigen::MatrixXd rows = formation_.rigidity_matrix(x);
    for (Eigen::Index k = 0; k < r.size(); ++k) {
      const double distance = r[k] + formation_.edges()[static_cast<std::size_t>(k)].distance_m;
      rows.row(k) /= 2.0 * std::max(distance, 1e-12);
    }
    return rows.sparseView();
  }

 private:
  const core::Formation& formation_;
};

}  // namespace

Eigen::VectorXd realise_formation(const core::Formation& formation, const Eigen::VectorXd& x0, double tolerance_m) {
  const Eigen::VectorXd r = formation.distance_errors(x0);
  if (r.size() == 0 || r.cwiseAbs().maxCoeff() < tolerance_m) return x0;
  // Every residual within the tolerance once the cost is below its square; one start, never left.
  return core::levenberg_marquardt(RealiseFormation(formation), x0,
                                   {.max_iterations = 200, .window = 0, .min_window_gain = 0.0,
                                    .cost_reached = tolerance_m * tolerance_m})
      .x;
}

bool is_sweep_directory(const std::string& dir) {
  return std::filesystem::exists(dir + "/results.json") && !std::filesystem::exists(dir + "/summary.json");
}

namespace {

// Refuses a directory without a run's summary.json, saying what it holds instead.
void check_run_directory(const std::string& run_dir) {
  if (!std::filesystem::is_directory(run_dir)) throw ReportError(run_dir + ": not a directory");
  if (std::filesystem::exists(run_dir + "/summary.json")) return;
  // A sweep writes results.json when its last run ends: an interrupted one has runs/ only.
  if (std::filesystem::is_directory(run_dir + "/runs")) {
    throw ReportError(run_dir + ": a sweep without results.json (interrupted?): run the same armada sweep again "
                      "to finish it, or report one of its runs, " + run_dir + "/runs/NNNN");
  }
  // A run that did not finish (stopped, killed, failed) leaves its trajectory as .partial and
  // no summary: an output directory, of an interrupted run.
  if (std::filesystem::exists(run_dir + "/trajectory.csv.partial")) {
    throw ReportError(run_dir + ": a run that did not finish (trajectory.csv.partial, no summary.json): it was "
                      "stopped or failed before its end; see its logs/, and run it again to report it");
  }
  throw ReportError(run_dir + ": neither a run's summary.json nor a sweep's results.json: give the --out "
                    "directory of armada sim, run or sweep");
}

// The run's scenario.txtpb, refused when it is missing or of another scenario than the summary.
LoadedScenario load_run_scenario(const std::string& run_dir, const std::string& scenario_path, const json& summary) {
  if (!std::filesystem::exists(scenario_path)) {
    throw ReportError(scenario_path + ": missing (runs made before armada report existed lack it: run again)");
  }
  LoadOptions options;
  options.check_reachability = false;  // it ran: only its model is needed
  LoadedScenario scenario;
  try {
    scenario = load_scenario(scenario_path, options);
  } catch (const ScenarioError& e) {
    throw ReportError(e.what());
  }
  // (A scenario without a name is named by its path in the summary: nothing to compare.)
  if (!scenario.proto.name().empty() && summary.contains("scenario") && summary["scenario"].is_string() &&
      summary["scenario"] != scenario.proto.name()) {
    throw ReportError(run_dir + "/summary.json is of scenario " + summary["scenario"].get<std::string>() + ", " +
                      scenario_path + " is " + scenario.proto.name() + ": files of different runs");
  }
  return scenario;
}

// Per arm: base, link lengths, and a PA arm's reachable curve.
json arms_json(const core::SystemSpec& spec) {
  json arms = json::array();
  for (const core::ArmSpec& a : spec.arms) {
    json arm;
    arm["id"] = a.id;
    arm["actuation"] = actuation_label(a.actuation);
    arm["base_m"] = point(a.model.p_world_base);
    arm["link_lengths_m"] = json::array({a.model.link1.length_m, a.model.link2.length_m});
    json curve = json::array();
    if (a.actuation == core::Actuation::kPassiveActive) {
      // The reachable set at rest (Lemma 2.1): the end-effector on q1 = f(q2), over the branch
      // of q2 the arm starts on.
      const core::PaLemmaCurve lemma(a.model, a.initial.q);
      const double centre = 2.0 * M_PI * std::round(a.initial.q[1] / (2.0 * M_PI));
      for (int s = 0; s < kCurveSamples; ++s) {
        const double q2 = centre - M_PI + 2.0 * M_PI * s / (kCurveSamples - 1);
        curve.push_back(point(lemma.ee_position(q2)));
      }
    }
    arm["reachable_curve_m"] = curve;
    arms.push_back(arm);
  }
  return arms;
}

// Per formation revision: its start, edges, and from the summary whether and when it settled.
json revisions_json(const core::SystemSpec& spec, const json& summary) {
  json revisions = json::array();
  for (const core::FormationRevision& r : spec.formations) {
    json revision;
    revision["revision"] = r.revision;
    revision["t_start_s"] = r.t_effective_s;
    revision["settle_time_s"] = nullptr;
    revision["converged"] = false;
    for (const json& s : summary.value("revisions", json::array())) {
      if (s.value("revision", 0u) != r.revision) continue;
      revision["converged"] = s.value("converged", false);
      if (s.contains("settle_time_s")) revision["settle_time_s"] = s["settle_time_s"];
    }
    json edges = json::array();
    for (const core::Edge& e : r.edges) {
      edges.push_back({{"tail", spec.arms[static_cast<std::size_t>(e.tail)].id},
                       {"head", spec.arms[static_cast<std::size_t>(e.head)].id},
                       {"distance_m", e.distance_m}});
    }
    revision["edges"] = edges;
    revisions.push_back(revision);
  }
  return revisions;
}

// The desired shape drawn where the arms ended: the last row's revision, realised nearest to
// the final end-effector positions.
void add_desired_final(json& data, const core::SystemSpec& spec, const Trajectory& trajectory) {
  // A run that diverged ends in NaN rows: its shape is drawn where the arms last were.
  std::size_t last_row = trajectory.states.size() - 1;
  while (last_row > 0 && !ee_positions(spec, trajectory.states[last_row]).allFinite()) --last_row;
  const core::FormationRevision& last = revision_numbered(spec, trajectory.revision[last_row]);
  const Eigen::VectorXd x_final = ee_positions(spec, trajectory.states[last_row]);
  const Eigen::VectorXd desired = realise_formation(core::Formation(spec.arm_count(), last.edges), x_final);
  json desired_points = json::array();
  for (int i = 0; i < spec.arm_count(); ++i) desired_points.push_back(point(desired.segment<2>(2 * i)));
  data["desired_final_m"] = desired_points;
  data["desired_revision"] = last.revision;
}

// The scenario's scheduled events, then the processes' (kills, restarts) from the summary.
json events_json(const core::SystemSpec& spec, const json& summary) {
  json events = json::array();
  for (const armada::telemetry::Event& e : scheduled_events(spec)) events.push_back({{"t_s", e.t_s()}, {"label", e.text()}});
  for (const json& p : summary.value("process_events", json::array())) {
    events.push_back({{"t_s", p.value("t_s", 0.0)}, {"label", p.value("process", "") + " " + p.value("event", "")}});
  }
  return events;
}

// The links' counts and delays, or none when every link was ideal (nothing to plot).
json links_json(const json& summary) {
  json links = json::array();
  for (const json& l : summary.value("links", json::array())) {
    const auto count = [&](const char* key) {
      // protobuf's JSON prints 64-bit counts as strings
      const json& v = l.value(key, json(0));
      return v.is_string() ? std::strtod(v.get<std::string>().c_str(), nullptr) : v.get<double>();
    };
    links.push_back({{"name", l.value("name", "")},
                     {"sent", count("sent")},
                     {"delivered", count("delivered")},
                     {"dropped", count("dropped")},
                     {"delay_mean_s", l.value("delay_mean_s", 0.0)},
                     {"delay_p99_s", l.value("delay_p99_s", 0.0)},
                     {"delay_max_s", l.value("delay_max_s", 0.0)}});
  }
  const bool impaired = std::any_of(links.begin(), links.end(), [](const json& l) {
    return l["dropped"].get<double>() > 0 || l["delay_max_s"].get<double>() > 0;
  });
  return impaired ? links : json::array();
}

}  // namespace

std::string prepare_run_report(const std::string& run_dir, const std::string& out_dir) {
  check_run_directory(run_dir);
  const json summary = parse_json(run_dir + "/summary.json");
  if (!summary.is_object() || !summary.contains("arms")) throw ReportError(run_dir + "/summary.json: not a run's summary");
  const std::string scenario_path = run_dir + "/scenario.txtpb";
  const LoadedScenario scenario = load_run_scenario(run_dir, scenario_path, summary);
  const core::SystemSpec& spec = scenario.spec;
  const Trajectory trajectory = read_trajectory(run_dir + "/trajectory.csv", spec);
  ensure_directory(out_dir);
  write_series(out_dir + "/series.csv", spec, trajectory);

  json data;
  data["kind"] = "run";
  data["scenario"] = summary.value("scenario", scenario.proto.name());
  data["source"] = summary.value("source", "sim");
  data["run_dir"] = std::filesystem::absolute(run_dir).lexically_normal().string();
  data["trajectory_csv"] = std::filesystem::absolute(run_dir + "/trajectory.csv").lexically_normal().string();
  data["series_csv"] = std::filesystem::absolute(out_dir + "/series.csv").lexically_normal().string();
  data["summary"] = summary;
  data["scenario_text"] = read_file(scenario_path);
  data["control_period_s"] = spec.control_period_s;
  data["tolerance_m"] = spec.tolerance_m;
  data["arms"] = arms_json(spec);
  data["revisions"] = revisions_json(spec, summary);
  add_desired_final(data, spec, trajectory);
  data["events"] = events_json(spec, summary);
  data["links"] = links_json(summary);
  const std::string path = out_dir + "/report-data.json";
  write_text_file(path, data.dump(1) + "\n");
  return path;
}

std::string prepare_sweep_report(const std::string& sweep_dir, const std::string& out_dir) {
  const json results = parse_json(sweep_dir + "/results.json");
  if (!results.is_object() || !results.contains("parameters")) throw ReportError(sweep_dir + "/results.json: not a sweep's results");
  ensure_directory(out_dir);
  json data;
  data["kind"] = "sweep";
  data["sweep"] = results.value("sweep", "");
  data["results"] = results;
  const std::string path = out_dir + "/report-data.json";
  write_text_file(path, data.dump(1) + "\n");
  return path;
}

}  // namespace armada::io
