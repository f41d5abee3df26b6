// armada-coordinator SCENARIO: publishes the desired formation and watches it form.
// Every revision of the scenario's schedule is published at start, each as its own durable
// instance with the simulated time it takes effect (agents switch by time, so lockstep runs stay
// deterministic and late or restarted agents get all of them). It then follows the agents'
// end-effector positions on the watch topics (every agent samples the same steps, 50 Hz of
// simulated time: the coordinator is not in the loop and adds nothing to it) and reports, per
// revision, when every distance came within tolerance.
#include <map>
#include <memory>
#include <optional>

#include <spdlog/spdlog.h>

#include "armada/io/scenario.hpp"
#include "armada/runtime/observe/watcher.hpp"
#include "armada/runtime/plant/scenario_check.hpp"
#include "armada/runtime/shared/node.hpp"
#include "armada/runtime/shared/plant_life.hpp"
#include "armada/runtime/shared/process.hpp"
#include "armada/runtime/shared/topic_owner.hpp"

namespace armada {
namespace {

using runtime::SteadyClock;


struct RevisionProgress {
  std::optional<double> within_since_s;  // start of the current stretch within tolerance
  double max_error_m = 0.0;              // at the last evaluated step
  bool seen = false;
};

class Coordinator {
 public:
  Coordinator(const runtime::CommonOptions& common, const io::LoadedScenario& scenario, dds::ShutdownSignal& shutdown)
      : common_(common),
        spec_(scenario.spec),
        shutdown_(shutdown),
        node_(common, armada_wire_ROLE_COORDINATOR, 0, shutdown),
        formation_writer_(node_.participant, node_.formation_topic, runtime::owner_qos(armada_wire_ROLE_COORDINATOR, 0)),
        watcher_(spec_, scenario.proto.name(), common.domain_id(), node_, runtime::Watcher::FormationReader::kNone),
        latest_(spec_.arms.size()) {
    progress_.resize(spec_.formations.size());
    const std::uint64_t digest = core::formation_digest(spec_);  // the plant checks it against its own
    node_.status.set_digests(&digest, 1, runtime::kFormationDigestSlot);
  }

  int run() {
    node_.status.publish(armada_wire_STATE_STARTING, 0, 0);
    publish_schedule();
    node_.status.publish(armada_wire_STATE_READY, 0, 1);
    spdlog::info("published {} formation revision(s) for {} arms", spec_.formations.size(), spec_.arm_count());
    const int code = watch();
    report();
    node_.status.publish(armada_wire_STATE_DONE, last_step_, 0);
    return code;
  }

 private:
  void publish_schedule() {
    for (const core::FormationRevision& r : spec_.formations) {
      std::vector<armada_wire_FormationEdge> edges;
      for (const core::Edge& e : r.edges) {
        edges.push_back({spec_.arms[static_cast<std::size_t>(e.tail)].id,
                         spec_.arms[static_cast<std::size_t>(e.head)].id, e.distance_m});
      }
      armada_wire_Formation f{};
      f.revision = r.revision;
      f.t_effective_s = r.t_effective_s;
      f.revisions_scheduled = static_cast<std::uint32_t>(spec_.formations.size());
      f.edges._buffer = edges.data();
      f.edges._length = f.edges._maximum = static_cast<std::uint32_t>(edges.size());
      f.edges._release = false;
      f.stamp_ns = dds::now_realtime_ns();
      formation_writer_.write(f);
    }
  }

  void evaluate(std::uint64_t step) {
    const double t = spec_.time_of_step(static_cast<std::int64_t>(step));
    const core::FormationRevision& revision = spec_.revision_at(t);
    Eigen::VectorXd p(2 * spec_.arm_count());
    for (std::size_t i = 0; i < latest_.size(); ++i) {
      p.segment<2>(2 * static_cast<Eigen::Index>(i)) = latest_[i]->p;
    }
    const double err = core::Formation(spec_.arm_count(), revision.edges).distance_errors(p).cwiseAbs().maxCoeff();
    RevisionProgress& pr = progress_[revision.revision - 1];
    pr.seen = true;
    pr.max_error_m = err;
    if (err < spec_.tolerance_m) {
      if (!pr.within_since_s) {
        pr.within_since_s = t;
        spdlog::info("revision {}: every distance within {} m since t = {:.3f} s", revision.revision,
                     spec_.tolerance_m, t);
      }
    } else if (pr.within_since_s) {
      spdlog::info("revision {}: left the tolerance again at t = {:.3f} s (error {:.3g} m)", revision.revision, t, err);
      pr.within_since_s.reset();
    }
  }

  // Polls the positions every 100 ms instead of waking on each sample: the coordinator watches,
  // it is not in the loop, and on a small host every wake-up competes with the control loop.
  // Settle times it logs are therefore resolved to about 100 ms of wall time; the plant's
  // summary has them to the step.
  int watch() {
    runtime::PlantLife plant({.appear_within = std::chrono::duration<double>(common_.start_timeout_s()),
                              .gone_after = runtime::kPlantGoneAfter},
                             SteadyClock::now());
    const runtime::WatcherHooks hooks{.on_watch = [this](const armada_wire_ArmWatch& w) { take(w); },
                                      .on_formation = {}};
    while (!shutdown_.requested()) {
      (void)node_.waitset.wait(DDS_MSECS(100));
      watcher_.poll(hooks);
      evaluate_if_complete();
      node_.pump_status();
      if (plant.update(SteadyClock::now(), node_.board.plant()) != runtime::PlantLife::End::kNone) {
        if (!plant.why().empty()) spdlog::error("{}", plant.why());
        return plant.exit_code();
      }
    }
    return kExitOk;
  }

  // A checked watch sample (runtime::Watcher): the position only, the newest step of each arm.
  void take(const armada_wire_ArmWatch& w) {
    const auto i = static_cast<std::size_t>(spec_.index_of_id(w.arm_id));
    if (latest_[i] && w.step < latest_[i]->step) return;
    latest_[i] = Position{.step = w.step, .p = core::Vec2(w.p_world_m[0], w.p_world_m[1])};
  }

  // Once every arm has reported the same step, newer than the last evaluated.
  void evaluate_if_complete() {
    if (!std::all_of(latest_.begin(), latest_.end(), [](const auto& l) { return l.has_value(); })) return;
    const std::uint64_t step = latest_.front()->step;
    const bool same = std::all_of(latest_.begin(), latest_.end(), [step](const auto& l) { return l->step == step; });
    if (same && (step > last_step_ || !evaluated_any_)) {
      evaluate(step);
      last_step_ = step;
      evaluated_any_ = true;
    }
  }

  void report() {
    if (watcher_.rejected() > 0) spdlog::warn("{} watch samples rejected (another writer, or malformed)", watcher_.rejected());
    for (std::size_t r = 0; r < progress_.size(); ++r) {
      const RevisionProgress& pr = progress_[r];
      if (!pr.seen) {
        spdlog::info("revision {}: not reached", r + 1);
      } else if (pr.within_since_s) {
        spdlog::info("revision {}: converged, within tolerance since t = {:.3f} s", r + 1, *pr.within_since_s);
      } else {
        spdlog::info("revision {}: not converged, last max error {:.3g} m", r + 1, pr.max_error_m);
      }
    }
  }

  const runtime::CommonOptions& common_;
  const core::SystemSpec& spec_;
  dds::ShutdownSignal& shutdown_;
  runtime::Node node_;
  dds::Writer<armada_wire_Formation> formation_writer_;
  runtime::Watcher watcher_;
  struct Position {
    std::uint64_t step = 0;
    core::Vec2 p = core::Vec2::Zero();
  };
  std::vector<std::optional<Position>> latest_;  // per arm, in scenario order
  std::vector<RevisionProgress> progress_;
  std::uint64_t last_step_ = 0;
  bool evaluated_any_ = false;
};

}  // namespace
}  // namespace armada

int main(int argc, char** argv) {
  return armada::runtime::process_main(
      argc, argv,
      {.program = "armada-coordinator",
       .about = "armada-coordinator: publishes the desired formation (and its schedule) and watches convergence.",
       .log_name = [] { return std::string("coordinator"); },
       .in_the_loop = false,
       .keeps_up_in_lockstep = false,
       .role = armada::runtime::options::kCoordinator},
      {}, [](const armada::runtime::CommonOptions& common, armada::dds::ShutdownSignal& shutdown) {
        const armada::io::LoadedScenario scenario = armada::io::load_scenario(common.scenario_path);
        armada::Coordinator coordinator(common, scenario, shutdown);
        return coordinator.run();
      });
}
