#include "armada/io/scenario.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <string_view>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include "armada/core/analysis.hpp"
#include "armada/core/format.hpp"
#include "armada/io/limits.hpp"
#include "armada/io/parameters.hpp"

namespace armada::io {

namespace pb = google::protobuf;
using armada::scenario::Scenario;

namespace {

// Thresholds for a "singular start": closer than this and the law divides by almost nothing.
constexpr double kSingularStartMargin = 1e-3;

class FirstErrorCollector : public pb::io::ErrorCollector {
 public:
  void AddError(int line, pb::io::ColumnNumber column, const std::string& message) override {
    if (first_.empty()) {
      first_ = "line " + std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " + message;
    }
  }
  void AddWarning(int, pb::io::ColumnNumber, const std::string&) override {}
  [[nodiscard]] const std::string& first() const { return first_; }

 private:
  std::string first_;
};

// Walks every double in the message (reflection), so no field can carry a NaN or ∞ unnoticed.
void require_finite(const pb::Message& message, const std::string& where, const std::string& origin) {
  const pb::Reflection* reflection = message.GetReflection();
  std::vector<const pb::FieldDescriptor*> fields;
  reflection->ListFields(message, &fields);
  for (const pb::FieldDescriptor* field : fields) {
    const std::string path = where.empty() ? field->name() : where + "." + field->name();
    if (field->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE) {
      const int count = field->is_repeated() ? reflection->FieldSize(message, field) : 1;
      for (int i = 0; i < count; ++i) {
        const double v = field->is_repeated() ? reflection->GetRepeatedDouble(message, field, i)
                                              : reflection->GetDouble(message, field);
        if (!std::isfinite(v)) {
          throw ScenarioError(origin + ": " + path + " is not a finite number");
        }
      }
    } else if (field->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
      if (field->is_repeated()) {
        for (int i = 0; i < reflection->FieldSize(message, field); ++i) {
          require_finite(reflection->GetRepeatedMessage(message, field, i),
                         path + "[" + std::to_string(i) + "]", origin);
        }
      } else {
        require_finite(reflection->GetMessage(message, field), path, origin);
      }
    }
  }
}

core::LinkParams merge_link(const armada::scenario::Link& own, const armada::scenario::Link& shared,
                            const core::LinkParams& fallback) {
  auto pick = [](bool own_has, double own_v, bool shared_has, double shared_v, double fb) {
    return own_has ? own_v : (shared_has ? shared_v : fb);
  };
  return core::LinkParams{
      .mass_kg = pick(own.has_mass_kg(), own.mass_kg(), shared.has_mass_kg(), shared.mass_kg(),
                      fallback.mass_kg),
      .inertia_kg_m2 = pick(own.has_inertia_kg_m2(), own.inertia_kg_m2(),
                            shared.has_inertia_kg_m2(), shared.inertia_kg_m2(),
                            fallback.inertia_kg_m2),
      .length_m = pick(own.has_length_m(), own.length_m(), shared.has_length_m(),
                       shared.length_m(), fallback.length_m),
      .com_distance_m = pick(own.has_com_distance_m(), own.com_distance_m(),
                             shared.has_com_distance_m(), shared.com_distance_m(),
                             fallback.com_distance_m),
  };
}

// Physical parameters far outside any manipulator make the dynamics overflow into NaN rather
// than fail visibly; these bounds are generous (a 1000 t link, 1 km long) and refuse the rest.
constexpr double kMaxMassKg = 1e6, kMaxLengthM = 1e3, kMaxInertiaKgM2 = 1e9, kMaxGain = 1e9;
// Positions (bases, shape points) within 1000 km, angles within ±1000 rad (unwrapped, as given;
// the sine keeps 1e-13 rad there) and rates within ±1000 rad/s (10,000 rpm): beyond them the
// numbers overflow or lose their digits, which no study means.
constexpr double kMaxCoordinateM = 1e6, kMaxAngleRad = 1e3, kMaxRateRadS = 1e3;
// Above a tenth of the shortest desired distance "converged" would say little of the shape.
constexpr double kMaxToleranceShare = 0.1;

void check_link(const core::LinkParams& link, const std::string& what, const std::string& origin) {
  if (!(link.mass_kg > 0.0 && link.mass_kg <= kMaxMassKg)) {
    throw ScenarioError(origin + ": " + what + " mass_kg must be in (0, 1e6]");
  }
  if (!(link.length_m > 0.0 && link.length_m <= kMaxLengthM)) {
    throw ScenarioError(origin + ": " + what + " length_m must be in (0, 1000]");
  }
  if (!(link.com_distance_m > 0.0 && link.com_distance_m <= kMaxLengthM)) {
    throw ScenarioError(origin + ": " + what + " com_distance_m must be in (0, 1000]");
  }
  if (!(link.inertia_kg_m2 >= 0.0 && link.inertia_kg_m2 <= kMaxInertiaKgM2)) {
    throw ScenarioError(origin + ": " + what + " inertia_kg_m2 must be in [0, 1e9]");
  }
}

class Builder {
 public:
  Builder(const Scenario& proto, std::string origin) : proto_(proto), origin_(std::move(origin)) {}

  [[noreturn]] void fail(const std::string& message) const {
    throw ScenarioError(origin_ + ": " + message);
  }

  core::SystemSpec build(const LoadOptions& options, std::vector<std::string>& warnings) {
    core::SystemSpec spec;
    build_timing(spec);
    build_arms(spec);
    build_formations(spec);
    check_tolerance(spec);
    build_network(spec);
    warn_of_outages_after_the_end(spec, warnings);
    build_faults(spec, warnings);
    check_rigidity_and_reach(spec, options, warnings);
    return spec;
  }

 private:
  void build_timing(core::SystemSpec& spec) const {
    const auto& t = proto_.timing();
    spec.control_period_s = t.has_control_period_s() ? t.control_period_s() : 1e-3;
    if (!(spec.control_period_s >= kMinControlPeriodS && spec.control_period_s <= kMaxControlPeriodS)) {
      fail("timing.control_period_s is " + core::format_number(spec.control_period_s) + " s: must be in [" +
           core::format_number(kMinControlPeriodS) + ", " + core::format_number(kMaxControlPeriodS) + "] s");
    }
    const std::uint32_t substeps = t.has_substeps() ? t.substeps() : 4;
    if (substeps < 1 || substeps > kMaxSubsteps) {
      fail("timing.substeps is " + std::to_string(substeps) + ": must be in [1, " + std::to_string(kMaxSubsteps) + "]");
    }
    spec.substeps = static_cast<int>(substeps);
    spec.duration_s = t.has_duration_s() ? t.duration_s() : 20.0;
    if (spec.duration_s <= 0.0) fail("timing.duration_s must be > 0");
    if (const auto problem = run_length_problem(spec, 0)) fail(*problem);
    switch (t.integrator()) {
      case armada::scenario::SEMI_IMPLICIT_EULER: spec.integrator = core::Integrator::kSemiImplicitEuler; break;
      case armada::scenario::DORMAND_PRINCE_45: spec.integrator = core::Integrator::kDormandPrince45; break;
      case armada::scenario::RK4:
      case armada::scenario::INTEGRATOR_UNSPECIFIED: spec.integrator = core::Integrator::kRk4; break;
      default: fail("timing.integrator " + std::to_string(t.integrator()) + " is not one of RK4, SEMI_IMPLICIT_EULER, DORMAND_PRINCE_45");
    }
    spec.tolerance_m =
        proto_.has_convergence_tolerance_m() ? proto_.convergence_tolerance_m() : 1e-3;
    if (spec.tolerance_m <= 0.0) fail("convergence_tolerance_m must be > 0");
  }

  // A tolerance as large as a desired distance would call any run converged, a collapsed
  // formation included.
  void check_tolerance(const core::SystemSpec& spec) const {
    for (const core::FormationRevision& revision : spec.formations) {
      for (const core::Edge& e : revision.edges) {
        if (spec.tolerance_m >= kMaxToleranceShare * e.distance_m) {
          fail("convergence_tolerance_m = " + core::format_number(spec.tolerance_m) +
               " m is not below a tenth of the desired distance " + core::format_number(e.distance_m) +
               " m (formation revision " + std::to_string(revision.revision) +
               "): a collapsed formation would count as converged");
        }
      }
    }
  }

  void build_arms(core::SystemSpec& spec) {
    if (proto_.arms_size() < 2) fail("a formation needs at least 2 arms, found " +
                                     std::to_string(proto_.arms_size()));
    const core::Gains default_gains{
        .kp = proto_.gains().has_kp() ? proto_.gains().kp() : 800.0,
        .kd = proto_.gains().has_kd() ? proto_.gains().kd() : 600.0,
    };
    for (const auto& a : proto_.arms()) {
      const std::string name = "arm " + std::to_string(a.id());
      if (!ids_.insert(a.id()).second) fail("duplicate arm id " + std::to_string(a.id()));
      core::ArmSpec arm;
      arm.id = a.id();
      switch (a.actuation()) {
        case armada::scenario::FULLY_ACTUATED: arm.actuation = core::Actuation::kFullyActuated; break;
        case armada::scenario::PASSIVE_ACTIVE: arm.actuation = core::Actuation::kPassiveActive; break;
        default: fail(name + ": actuation must be FULLY_ACTUATED or PASSIVE_ACTIVE");
      }
      arm.model.link1 = merge_link(a.link1(), proto_.default_link1(), paper_link1());
      arm.model.link2 = merge_link(a.link2(), proto_.default_link2(), paper_link2());
      check_link(arm.model.link1, name + " link1", origin_);
      check_link(arm.model.link2, name + " link2", origin_);
      arm.model.p_world_base = core::Vec2(a.base().x(), a.base().y());
      if (!(arm.model.p_world_base.cwiseAbs().maxCoeff() <= kMaxCoordinateM)) {
        fail(name + ": base coordinates must be within ±1e6 m");
      }
      if (a.q0_rad_size() != 2) fail(name + ": q0_rad needs exactly 2 angles, found " +
                                     std::to_string(a.q0_rad_size()));
      arm.initial.q = core::Vec2(a.q0_rad(0), a.q0_rad(1));
      if (!(arm.initial.q.cwiseAbs().maxCoeff() <= kMaxAngleRad)) fail(name + ": q0_rad must be within ±1000 rad");
      if (a.q_dot0_rad_s_size() == 2) {
        arm.initial.q_dot = core::Vec2(a.q_dot0_rad_s(0), a.q_dot0_rad_s(1));
        if (!(arm.initial.q_dot.cwiseAbs().maxCoeff() <= kMaxRateRadS)) {
          fail(name + ": q_dot0_rad_s must be within ±1000 rad/s");
        }
      } else if (a.q_dot0_rad_s_size() != 0) {
        fail(name + ": q_dot0_rad_s needs 0 or 2 rates, found " +
             std::to_string(a.q_dot0_rad_s_size()));
      }
      arm.gains = default_gains;
      if (a.gains().has_kp()) arm.gains.kp = a.gains().kp();
      if (a.gains().has_kd()) arm.gains.kd = a.gains().kd();
      if (!(arm.gains.kp > 0.0 && arm.gains.kp <= kMaxGain)) fail(name + ": gain kp must be in (0, 1e9]");
      if (!(arm.gains.kd > 0.0 && arm.gains.kd <= kMaxGain)) fail(name + ": gain kd must be in (0, 1e9]");
      arm.joint1_encoder = a.has_joint1_encoder() ? a.joint1_encoder() : true;
      if (!arm.joint1_encoder && arm.actuation != core::Actuation::kPassiveActive) {
        fail(name + ": joint1_encoder: false only makes sense for a PASSIVE_ACTIVE arm");
      }
      const bool pa = arm.actuation == core::Actuation::kPassiveActive;
      if (pa && arm.initial.q_dot.norm() != 0.0 && !proto_.allow_pa_not_at_rest()) {
        fail(name + ": PA arm does not start at rest (Assumption 1); set allow_pa_not_at_rest: "
                    "true to run it anyway");
      }
      if (pa && !arm.joint1_encoder && arm.initial.q_dot.norm() != 0.0) {
        fail(name + ": joint1_encoder: false needs the arm to start at rest (Lemma 2.1)");
      }
      const double margin = pa ? core::pa_singularity_margin(arm.model, arm.initial.q)
                               : core::fa_singularity_margin(arm.initial.q);
      if (margin < kSingularStartMargin) {
        fail(name + (pa ? ": starts at a singular point of J̄ (J̄1·J̄2 = 0, Assumption A2)"
                        : ": starts singular (q2 = kπ, Assumption A1)"));
      }
      spec.arms.push_back(arm);
    }
  }

  std::vector<core::Edge> build_edges(const armada::scenario::Formation& f, const std::string& what,
                                      const core::SystemSpec& spec) const {
    if (f.edges_size() == 0) fail(what + " has no edges");
    std::map<std::uint32_t, core::Vec2> shape;
    for (const auto& p : f.shape()) {
      if (!ids_.count(p.arm())) fail(what + " shape names unknown arm " + std::to_string(p.arm()));
      if (!(std::abs(p.p().x()) <= kMaxCoordinateM && std::abs(p.p().y()) <= kMaxCoordinateM)) {
        fail(what + " shape point of arm " + std::to_string(p.arm()) + " must be within ±1e6 m");
      }
      if (!shape.emplace(p.arm(), core::Vec2(p.p().x(), p.p().y())).second) {
        fail(what + " shape gives arm " + std::to_string(p.arm()) + " twice");
      }
    }
    const double scale = f.has_scale() ? f.scale() : 1.0;
    if (scale <= 0.0) fail(what + " scale must be > 0");
    std::set<std::pair<std::uint32_t, std::uint32_t>> seen;
    std::vector<core::Edge> edges;
    for (const auto& e : f.edges()) {
      const std::string edge_name =
          what + " edge (" + std::to_string(e.tail()) + ", " + std::to_string(e.head()) + ")";
      if (!ids_.count(e.tail())) fail(edge_name + " names unknown arm " + std::to_string(e.tail()));
      if (!ids_.count(e.head())) fail(edge_name + " names unknown arm " + std::to_string(e.head()));
      if (e.tail() == e.head()) fail(edge_name + " joins an arm to itself");
      if (!seen.insert({std::min(e.tail(), e.head()), std::max(e.tail(), e.head())}).second) {
        fail(edge_name + " appears twice");
      }
      double d = 0.0;
      if (e.has_distance_m()) {
        if (!shape.empty()) fail(edge_name + " has distance_m although the shape gives distances");
        d = e.distance_m();
      } else if (!shape.empty()) {
        if (!shape.count(e.tail()) || !shape.count(e.head())) {
          fail(edge_name + " joins an arm the shape has no point for");
        }
        d = (shape.at(e.tail()) - shape.at(e.head())).norm();
      } else {
        fail(edge_name + " has no distance_m and the formation has no shape");
      }
      d *= scale;
      if (!(d > 0.0 && d <= kMaxCoordinateM)) fail(edge_name + " desired distance must be in (0, 1e6] m");
      edges.push_back(core::Edge{.tail = spec.index_of_id(e.tail()),
                                 .head = spec.index_of_id(e.head()),
                                 .distance_m = d});
    }
    return edges;
  }

  void build_formations(core::SystemSpec& spec) const {
    if (!proto_.has_formation()) fail("no formation given");
    spec.formations.push_back(core::FormationRevision{
        .revision = 1, .t_effective_s = 0.0,
        .edges = build_edges(proto_.formation(), "formation", spec)});
    double last_t = 0.0;
    for (int i = 0; i < proto_.schedule_size(); ++i) {
      const auto& change = proto_.schedule(i);
      const std::string what = "schedule[" + std::to_string(i) + "]";
      if (change.t_s() <= last_t) fail(what + " t_s must be after the previous change and > 0");
      if (change.t_s() >= spec.duration_s) {
        fail(what + " t_s = " + core::format_number(change.t_s()) +
             " s is not inside the run (duration " + core::format_number(spec.duration_s) + " s)");
      }
      last_t = change.t_s();
      const std::vector<core::Edge>& previous = spec.formations.back().edges;
      std::vector<core::Edge> edges;
      if (change.has_formation()) {
        if (change.has_scale()) fail(what + " gives both a formation and a scale");
        edges = build_edges(change.formation(), what + " formation", spec);
      } else if (change.has_scale()) {
        if (change.scale() <= 0.0) fail(what + " scale must be > 0");
        edges = previous;
        for (core::Edge& e : edges) {
          e.distance_m *= change.scale();
          if (!(e.distance_m <= kMaxCoordinateM)) fail(what + " scale makes a desired distance over 1e6 m");
        }
      } else {
        fail(what + " changes nothing: give a formation or a scale");
      }
      spec.formations.push_back(core::FormationRevision{
          .revision = static_cast<std::uint32_t>(i + 2), .t_effective_s = change.t_s(),
          .edges = std::move(edges)});
    }
  }

  core::LinkImpairment build_impairment(const armada::scenario::LinkImpairment& l, const std::string& what) const {
    core::LinkImpairment out;
    out.delay_s = l.delay_s();
    out.jitter_s = l.jitter_s();
    out.jitter = l.jitter() == armada::scenario::LinkImpairment::UNIFORM       ? core::JitterKind::kUniform
                 : l.jitter() == armada::scenario::LinkImpairment::EXPONENTIAL ? core::JitterKind::kExponential
                                                                               : core::JitterKind::kNone;
    out.loss = l.loss();
    // 1e6 s (11.6 days) is longer than any run may be; beyond it a delay only overflows.
    if (!(out.delay_s >= 0.0 && out.delay_s <= kMaxWaitS)) fail(what + " delay_s must be in [0, 1e6] s");
    if (!(out.jitter_s >= 0.0 && out.jitter_s <= kMaxWaitS)) fail(what + " jitter_s must be in [0, 1e6] s");
    if (out.jitter_s > 0.0 && out.jitter == core::JitterKind::kNone) {
      fail(what + " has jitter_s but no jitter distribution (UNIFORM or EXPONENTIAL)");
    }
    if (out.jitter_s == 0.0 && out.jitter != core::JitterKind::kNone) {
      fail(what + " has a jitter distribution but no jitter_s (its spread, s > 0)");
    }
    if (out.loss < 0.0 || out.loss > 1.0) fail(what + " loss must be in [0, 1]");
    if (l.has_p_good_to_bad() || l.has_p_bad_to_good() || l.has_loss_bad()) {
      out.bursty = true;
      out.p_good_to_bad = l.p_good_to_bad();
      out.p_bad_to_good = l.has_p_bad_to_good() ? l.p_bad_to_good() : 1.0;
      out.loss_bad = l.has_loss_bad() ? l.loss_bad() : 1.0;
      for (double p : {out.p_good_to_bad, out.p_bad_to_good, out.loss_bad}) {
        if (p < 0.0 || p > 1.0) fail(what + " Gilbert-Elliott probabilities must be in [0, 1]");
      }
      if (out.p_bad_to_good == 0.0 && out.p_good_to_bad > 0.0) {
        fail(what + " p_bad_to_good = 0 makes the first burst last forever");
      }
    }
    for (const auto& o : l.outages()) {
      if (o.t_end_s() <= o.t_start_s() || o.t_start_s() < 0.0) {
        fail(what + " outage [" + core::format_number(o.t_start_s()) + ", " + core::format_number(o.t_end_s()) +
             ") is empty or negative");
      }
      out.outages.push_back({o.t_start_s(), o.t_end_s()});
    }
    return out;
  }

  void build_faults(core::SystemSpec& spec, std::vector<std::string>& warnings) const {
    const auto& f = proto_.faults();
    core::FaultSpec& out = spec.faults;
    // Unset: 50 ms, or 50 control periods when the period is longer than 1 ms.
    out.watchdog.timeout_s = std::max(0.05, 50.0 * spec.control_period_s);
    if (f.watchdog().has_command_timeout_s()) {
      out.watchdog.timeout_s = f.watchdog().command_timeout_s();
      if (out.watchdog.timeout_s <= 0.0) fail("faults.watchdog.command_timeout_s must be > 0");
      if (out.watchdog.timeout_s < spec.control_period_s) {
        fail("faults.watchdog.command_timeout_s = " + core::format_number(out.watchdog.timeout_s) +
             " s is shorter than the control period: every command would count as stale");
      }
      if (out.watchdog.timeout_s > kMaxWaitS) fail("faults.watchdog.command_timeout_s must be <= 1e6 s");
    }
    switch (f.watchdog().safe_torque()) {
      case armada::scenario::DAMPING: out.watchdog.safe = core::SafeTorque::kDamping; break;
      case armada::scenario::ZERO: out.watchdog.safe = core::SafeTorque::kZero; break;
      default: fail("faults.watchdog.safe_torque must be DAMPING or ZERO");
    }
    for (int i = 0; i < f.actuators_size(); ++i) {
      const auto& a = f.actuators(i);
      const std::string what = "faults.actuators[" + std::to_string(i) + "]";
      const int index = spec.index_of_id(a.arm());
      if (index < 0) fail(what + " names unknown arm " + std::to_string(a.arm()));
      if (spec.arms[static_cast<std::size_t>(index)].actuation != core::Actuation::kFullyActuated) {
        fail(what + ": arm " + std::to_string(a.arm()) + " is PASSIVE_ACTIVE: its joint 1 has no actuator to fail");
      }
      if (out.actuator_fault(a.arm()) != nullptr) fail(what + ": arm " + std::to_string(a.arm()) + " already has a fault");
      if (a.t_s() < 0.0) fail(what + " t_s must be >= 0");
      if (!(a.detection_delay_s() >= 0.0 && a.detection_delay_s() <= kMaxWaitS)) {
        fail(what + " detection_delay_s must be in [0, 1e6] s");
      }
      if (a.t_s() > spec.duration_s) {
        warnings.push_back(what + " at t = " + core::format_number(a.t_s()) + " s is after the run ends");
      }
      out.actuators.push_back({a.arm(), a.t_s(), a.detection_delay_s()});
    }
    for (int i = 0; i < f.processes_size(); ++i) {
      const auto& p = f.processes(i);
      const std::string what = "faults.processes[" + std::to_string(i) + "]";
      core::ProcessFault fault;
      switch (p.kind()) {
        case armada::scenario::ProcessFault::KILL_AGENT:
          fault.kind = core::ProcessFaultKind::kKillAgent;
          if (!ids_.count(p.arm())) fail(what + " names unknown arm " + std::to_string(p.arm()));
          break;
        case armada::scenario::ProcessFault::KILL_COORDINATOR:
          fault.kind = core::ProcessFaultKind::kKillCoordinator;
          if (p.arm() != 0) fail(what + ": KILL_COORDINATOR takes no arm");
          break;
        default: fail(what + " needs kind KILL_AGENT or KILL_COORDINATOR");
      }
      if (p.t_s() <= 0.0 || p.t_s() >= spec.duration_s) {
        fail(what + " t_s must be inside the run, in (0, " + core::format_number(spec.duration_s) + ")");
      }
      if (p.has_restart_after_s()) {
        if (p.restart_after_s() < 0.0 || p.restart_after_s() > kMaxWaitS) fail(what + " restart_after_s must be in [0, 1e6] s");
        fault.restart_after_s = p.restart_after_s();
      }
      fault.arm_id = p.arm();
      fault.t_s = p.t_s();
      // A process is killed only while it runs: not twice at once, not after a kill it never came
      // back from. (restart_after_s is wall time and t_s simulated time, so how far apart two kills
      // must be depends on the run's pace; the launcher carries them out in order.)
      // Whatever the order they are listed in (the launcher carries them out in time order).
      for (const core::ProcessFault& other : out.processes) {
        if (other.kind != fault.kind || other.arm_id != fault.arm_id) continue;
        const core::ProcessFault& first = other.t_s <= fault.t_s ? other : fault;
        const core::ProcessFault& second = other.t_s <= fault.t_s ? fault : other;
        if (first.t_s == second.t_s || !first.restart_after_s) {
          fail(what + ": " +
               (fault.kind == core::ProcessFaultKind::kKillAgent ? "agent " + std::to_string(p.arm())
                                                                 : std::string("the coordinator")) +
               " is killed at t = " + core::format_number(second.t_s) + " s while down from a kill at " +
               core::format_number(first.t_s) + " s" + (first.restart_after_s ? "" : " that is never restarted"));
        }
      }
      out.processes.push_back(fault);
    }
  }

  // An outage that starts when the run is over cuts nothing: worth saying, as for faults (a
  // --duration shorter than the file's is the usual cause, and the study then lacks the outage).
  static void warn_of_outages_after_the_end(const core::SystemSpec& spec, std::vector<std::string>& warnings) {
    const auto warn = [&](const core::LinkImpairment& impairment, const std::string& what) {
      for (const auto& o : impairment.outages) {
        if (o.t_start_s >= spec.duration_s) {
          warnings.push_back(what + " outage [" + core::format_number(o.t_start_s) + ", " +
                             core::format_number(o.t_end_s) + ") starts after the run ends (" +
                             core::format_number(spec.duration_s) + " s): it cuts nothing");
        }
      }
    };
    const core::NetworkSpec& net = spec.network;
    warn(net.neighbour, "network.neighbour");
    warn(net.plant_to_agent, "network.plant_to_agent");
    warn(net.agent_to_plant, "network.agent_to_plant");
    for (const auto& o : net.overrides) warn(o.impairment, "network link " + o.link.name());
  }

  void build_network(core::SystemSpec& spec) const {
    const auto& n = proto_.network();
    core::NetworkSpec& net = spec.network;
    net.seed = n.has_seed() ? n.seed() : (proto_.has_seed() ? proto_.seed() : 1);
    net.neighbour = build_impairment(n.neighbour(), "network.neighbour");
    net.plant_to_agent = build_impairment(n.plant_to_agent(), "network.plant_to_agent");
    net.agent_to_plant = build_impairment(n.agent_to_plant(), "network.agent_to_plant");
    for (int i = 0; i < n.links_size(); ++i) {
      const auto& o = n.links(i);
      const std::string what = "network.links[" + std::to_string(i) + "]";
      core::LinkId link;
      switch (o.kind()) {
        case armada::scenario::NEIGHBOUR:
          link = {core::LinkKind::kNeighbour, o.from(), o.to()};
          if (!ids_.count(o.from()) || !ids_.count(o.to()) || o.from() == o.to()) {
            fail(what + " must join two different known arms, not " + std::to_string(o.from()) + " -> " +
                 std::to_string(o.to()));
          }
          if (!neighbours_in_some_revision(spec, o.from(), o.to())) {
            fail(what + " " + link.name() + " is not an edge of any formation revision: no position goes that way");
          }
          break;
        case armada::scenario::PLANT_TO_AGENT:
          link = {core::LinkKind::kPlantToAgent, 0, o.to()};
          if (!ids_.count(o.to())) fail(what + " names unknown arm " + std::to_string(o.to()));
          if (o.from() != 0) fail(what + " PLANT_TO_AGENT takes no from (the plant sends): only to, the agent's arm");
          break;
        case armada::scenario::AGENT_TO_PLANT:
          link = {core::LinkKind::kAgentToPlant, o.from(), 0};
          if (!ids_.count(o.from())) fail(what + " names unknown arm " + std::to_string(o.from()));
          if (o.to() != 0) fail(what + " AGENT_TO_PLANT takes no to (the plant receives): only from, the agent's arm");
          break;
        default: fail(what + " needs kind NEIGHBOUR, PLANT_TO_AGENT or AGENT_TO_PLANT");
      }
      for (std::size_t j = 0; j < net.overrides.size(); ++j) {
        if (net.overrides[j].link.key() == link.key()) {
          fail(what + " overrides " + link.name() + " again (network.links[" + std::to_string(j) + "] did): one override per link");
        }
      }
      net.overrides.push_back({link, build_impairment(o.impairment(), what)});
    }
    if (n.stale_policy() != armada::scenario::DROP_AFTER_TIMEOUT && n.has_stale_timeout_s()) {
      fail("network.stale_timeout_s applies to stale_policy DROP_AFTER_TIMEOUT only (HOLD_LAST keeps any age)");
    }
    if (n.stale_policy() == armada::scenario::DROP_AFTER_TIMEOUT) {
      if (!n.has_stale_timeout_s() || !(n.stale_timeout_s() > 0.0 && n.stale_timeout_s() <= kMaxWaitS)) {
        fail("network.stale_policy DROP_AFTER_TIMEOUT needs stale_timeout_s in (0, 1e6] s");
      }
      net.stale = {core::StalePolicy::Kind::kDropAfterTimeout, n.stale_timeout_s()};
    }
  }

  // Whether arms `a` and `b` (ids) are joined by an edge in some formation revision.
  static bool neighbours_in_some_revision(const core::SystemSpec& spec, std::uint32_t a, std::uint32_t b) {
    for (const core::FormationRevision& revision : spec.formations) {
      for (const core::Edge& e : revision.edges) {
        const std::uint32_t tail = spec.arms[static_cast<std::size_t>(e.tail)].id;
        const std::uint32_t head = spec.arms[static_cast<std::size_t>(e.head)].id;
        if ((tail == a && head == b) || (tail == b && head == a)) return true;
      }
    }
    return false;
  }

  void check_rigidity_and_reach(const core::SystemSpec& spec, const LoadOptions& options,
                                std::vector<std::string>& warnings) const {
    const std::uint64_t seed = proto_.has_seed() ? proto_.seed() : 1;
    std::vector<core::Vec2> previous_solution;  // the last revision's: a warm start for the next
    for (const core::FormationRevision& revision : spec.formations) {
      const std::string what = revision.revision == 1
                                   ? std::string("formation")
                                   : "formation revision " + std::to_string(revision.revision);
      const core::Formation graph(spec.arm_count(), revision.edges);
      if (!graph.generically_rigid()) {
        fail(what + " graph is not rigid: " + std::to_string(revision.edges.size()) +
             " edges on " + std::to_string(spec.arm_count()) + " arms leave it free to flex (need rank " +
             std::to_string(2 * spec.arm_count() - 3) + ")");
      }
      if (!graph.minimally_rigid()) {
        warnings.push_back(what + " is rigid but not minimally rigid (" +
                           std::to_string(revision.edges.size()) + " edges, minimal is " +
                           std::to_string(2 * spec.arm_count() - 3) +
                           "): the paper's convergence proof assumes minimal rigidity");
      }
      if (!options.check_reachability) continue;
      const core::ReachResult reach = core::find_reachable_configuration(
          spec, revision.edges, spec.tolerance_m, static_cast<unsigned>(seed), previous_solution);
      if (!reach.reachable) fail(what + " is unreachable: " + reach.reason);
      if (!reach.rigid_at_solution || reach.rigidity_margin < core::min_rigidity_margin(spec.arm_count())) {
        fail(what + " is not infinitesimally rigid at the reachable configuration found "
                    "(a degenerate shape, e.g. collinear points: rigidity margin " +
             core::format_number(reach.rigidity_margin) + ")");
      }
      previous_solution = reach.q_solution;
    }
  }

  const Scenario& proto_;
  std::string origin_;
  std::set<std::uint32_t> ids_;
};

}  // namespace

core::LinkParams paper_link1() {
  return core::LinkParams{.mass_kg = 1.2, .inertia_kg_m2 = 0.2250, .length_m = 1.5,
                          .com_distance_m = 0.75};
}

core::LinkParams paper_link2() {
  return core::LinkParams{.mass_kg = 1.0, .inertia_kg_m2 = 0.1875, .length_m = 1.5,
                          .com_distance_m = 0.75};
}

const char* actuation_label(core::Actuation actuation) {
  return actuation == core::Actuation::kPassiveActive ? "PA" : "FA";
}

std::optional<std::string> parse_text_format(std::string_view text, pb::Message& message) {
  pb::TextFormat::Parser parser;
  FirstErrorCollector errors;
  parser.RecordErrorsTo(&errors);  // the first error as the message, not protobuf's log lines
  if (parser.ParseFromString(std::string(text), &message)) return std::nullopt;
  return errors.first().empty() ? std::string("cannot parse") : errors.first();
}

std::string read_input_file(const std::string& path, std::string_view what) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) throw ScenarioError(path + ": is a directory, not a " + std::string(what));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ScenarioError(path + ": cannot open " + std::string(what));
  // Read at most one byte past the limit: /dev/zero or a log given by mistake is refused, not
  // read until memory runs out. In blocks, so a 2 kB scenario does not cost a zeroed buffer of
  // the limit's size (16 MiB, ≈ 50 ms of memset and page faults in every process that loads it).
  std::string text;
  std::array<char, 64 * 1024> block{};
  while (text.size() <= kMaxScenarioBytes && in) {
    const std::size_t want = std::min(block.size(), kMaxScenarioBytes + 1 - text.size());
    in.read(block.data(), static_cast<std::streamsize>(want));
    text.append(block.data(), static_cast<std::size_t>(in.gcount()));
  }
  if (text.size() > kMaxScenarioBytes) {
    throw ScenarioError(path + ": larger than " + std::to_string(kMaxScenarioBytes >> 20) + " MiB, not a " +
                        std::string(what));
  }
  return text;
}

namespace {
// Well-formed UTF-8 (RFC 3629): no overlong forms, no surrogates, nothing past U+10FFFF.
bool valid_utf8(std::string_view text) {
  std::size_t i = 0;
  while (i < text.size()) {
    const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(text[k]); };
    const unsigned char c = byte(i);
    std::size_t length = 0;
    std::uint32_t code = 0;
    if (c < 0x80) { ++i; continue; }
    if (c >= 0xC2 && c <= 0xDF) { length = 2; code = c & 0x1Fu; }
    else if (c >= 0xE0 && c <= 0xEF) { length = 3; code = c & 0x0Fu; }
    else if (c >= 0xF0 && c <= 0xF4) { length = 4; code = c & 0x07u; }
    else return false;
    if (i + length > text.size()) return false;
    for (std::size_t k = 1; k < length; ++k) {
      if ((byte(i + k) & 0xC0u) != 0x80u) return false;
      code = (code << 6) | (byte(i + k) & 0x3Fu);
    }
    if ((length == 3 && (code < 0x800 || (code >= 0xD800 && code <= 0xDFFF))) || (length == 4 && (code < 0x10000 || code > 0x10FFFF))) {
      return false;
    }
    i += length;
  }
  return true;
}
}  // namespace

LoadedScenario parse_scenario(const std::string& text, const std::string& origin,
                              const LoadOptions& options) {
  LoadedScenario out;
  out.path = origin;
  // Editors on some systems start a UTF-8 file with a byte-order mark; it is not the text.
  const std::string_view body = std::string_view(text).starts_with("\xEF\xBB\xBF") ? std::string_view(text).substr(3)
                                                                                   : std::string_view(text);
  if (const auto problem = parse_text_format(body, out.proto)) throw ScenarioError(origin + ": " + *problem);
  if (out.proto.arms_size() == 0) {
    throw ScenarioError(origin + ": defines no arms: not a scenario file" +
                        std::string(body.find_first_not_of(" \t\r\n") == std::string_view::npos ? " (it is empty)" : ""));
  }
  for (const auto& [field, value] : {std::pair{"name", &out.proto.name()}, {"description", &out.proto.description()}}) {
    // Printed in summaries and logs: a NUL would cut them short, a control character garble them.
    if (std::any_of(value->begin(), value->end(), [](char c) { return static_cast<unsigned char>(c) < 0x20 && c != '\t'; })) {
      throw ScenarioError(origin + ": " + field + " contains a control character (NUL, newline, ...)");
    }
    // The summary's and the wire's string fields are UTF-8: protobuf would log an error and
    // write the name as "".
    if (!valid_utf8(*value)) throw ScenarioError(origin + ": " + field + " is not valid UTF-8 text");
  }
  require_finite(out.proto, "", origin);
  Builder builder(out.proto, origin);
  out.spec = builder.build(options, out.warnings);
  out.seed = out.proto.has_seed() ? out.proto.seed() : 1;
  return out;
}

bool NetworkOverrides::any() const { return !values.empty() || seed; }

LoadedScenario with_overrides(const LoadedScenario& scenario, const NetworkOverrides& o, std::string* text) {
  armada::scenario::Scenario proto = scenario.proto;
  std::vector<const ScenarioParameter*> parameters;
  std::vector<double> values;
  for (const auto& [name, value] : o.values) {
    const ScenarioParameter* parameter = find_parameter(name);
    if (parameter == nullptr) throw std::invalid_argument("with_overrides: no parameter " + name);
    if (parameter->unfit) {
      if (const auto reason = parameter->unfit(proto, scenario.path)) {
        throw ScenarioError(scenario.path + ": " + name + " " + *reason);
      }
    }
    parameters.push_back(parameter);
    values.push_back(value);
  }
  apply_parameters(proto, parameters, values);
  if (o.seed) proto.mutable_network()->set_seed(*o.seed);
  std::string printed;
  pb::TextFormat::PrintToString(proto, &printed);
  if (text) *text = printed;
  return parse_scenario(printed, scenario.path + " (with command-line network options)");
}

LoadedScenario with_duration(const LoadedScenario& scenario, double duration_s, std::string* text) {
  armada::scenario::Scenario proto = scenario.proto;
  proto.mutable_timing()->set_duration_s(duration_s);
  std::string printed;
  pb::TextFormat::PrintToString(proto, &printed);
  if (text) *text = printed;
  LoadedScenario out = parse_scenario(printed, scenario.path + " (with --duration " + core::format_number(duration_s) + ")");
  out.path = scenario.path;
  return out;
}

std::string scenario_text(const LoadedScenario& scenario) {
  std::string printed;
  pb::TextFormat::PrintToString(scenario.proto, &printed);
  return printed;
}

std::optional<std::string> run_length_problem(const core::SystemSpec& spec, int csv_every) {
  if (!std::isfinite(spec.duration_s) || spec.duration_s <= 0.0) {
    return "the duration " + core::format_number(spec.duration_s) + " s is not a finite time > 0";
  }
  const double steps = spec.duration_s / spec.control_period_s;
  if (steps < 1.0) {
    return "the duration " + core::format_number(spec.duration_s) + " s is shorter than one control period (" +
           core::format_number(spec.control_period_s) + " s): the run would take no step";
  }
  if (!(steps <= kMaxSteps)) {
    return "duration " + core::format_number(spec.duration_s) + " s at a control period of " +
           core::format_number(spec.control_period_s) + " s is " + core::format_number(steps) +
           " steps, more than the limit of " + core::format_number(kMaxSteps) +
           " (27.8 h at 1 kHz): shorten the run or lengthen the period";
  }
  if (csv_every > 0) {
    const double arm_rows = (steps / csv_every + 1) * spec.arm_count();
    if (arm_rows > kMaxTrajectoryArmRows) {
      return "trajectory.csv would hold " + core::format_number(steps / csv_every + 1) + " rows of " +
             std::to_string(spec.arm_count()) + " arms (about " + core::format_number(arm_rows * 100 / 1e9) +
             " GB), more than the limit of " + core::format_number(kMaxTrajectoryArmRows) +
             " arm-rows: write every Nth step with --csv-every N (N >= " +
             std::to_string(static_cast<long long>(std::ceil(steps * spec.arm_count() / kMaxTrajectoryArmRows))) + ")";
    }
  }
  return std::nullopt;
}

void check_run_length(const core::SystemSpec& spec, int csv_every) {
  if (const auto problem = run_length_problem(spec, csv_every)) throw ScenarioError(*problem);
}

LoadedScenario load_scenario(const std::string& path, const LoadOptions& options) {
  return parse_scenario(read_input_file(path, "scenario file"), path, options);
}

}  // namespace armada::io
