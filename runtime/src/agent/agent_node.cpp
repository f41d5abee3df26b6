#include "armada/runtime/agent/agent_node.hpp"

#include <algorithm>
#include <exception>
#include <set>
#include <stdexcept>
#include <thread>

#include <spdlog/spdlog.h>

#include "armada/io/exit_codes.hpp"
#include "armada/io/files.hpp"
#include "armada/io/summary.hpp"
#include "armada/runtime/shared/adapters.hpp"
#include "armada/runtime/shared/options.hpp"
#include "armada/runtime/shared/process.hpp"

namespace armada::runtime {

void add_agent_options(CLI::App& app, AgentOptions& options) {
  app.add_option("--id", options.arm_ids,
                 "Arm id(s) this process controls, as in the scenario: 3, or 1,3 for several agents in one process")
      ->required()
      ->delimiter(',')
      ->check(whole_number_at_least(0));  // each id: "" or "x" is not arm 0
  app.add_option("--idle-timeout", options.idle_timeout_s, "Stop when no joint state arrives for this long (s)")
      ->capture_default_str()
      ->check(number_above_at_most(0, kMaxWaitS));
  app.add_option("--plant-lost-timeout", options.plant_lost_timeout_s,
                 "Stop (exit 3) when the plant has been gone this long (s); until then wait for it, not commanding")
      ->capture_default_str()
      ->check(number_above_at_most(0, kMaxWaitS));
  app.add_option("--stats-file", options.stats_file,
                 "Write the agent's link records and rejected-sample counts here at the end (JSON); "
                 "{id} in the path becomes the arm id (required with several ids)");
}

AgentStepConfig agent_step_config(Mode mode, const AgentOptions& options, double period_s) {
  return AgentStepConfig{.mode = mode,
                         .neighbour_wait = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::duration<double>(options.neighbour_wait_s)),
                         .watch_every = watch_every_steps(period_s)};
}

void check_agent_ids(const AgentOptions& options) {
  std::set<std::uint32_t> unique;
  for (std::uint32_t id : options.arm_ids) {
    if (!unique.insert(id).second) throw StartRefused("--id lists arm " + std::to_string(id) + " twice");
  }
  if (options.arm_ids.size() > 1 && !options.stats_file.empty() && options.stats_file.find("{id}") == std::string::npos) {
    throw StartRefused("--stats-file needs {id} in its path when the process runs several agents");
  }
  // Written at the end of the run: a path that cannot be written is found now, not then.
  for (std::uint32_t id : options.arm_ids) {
    if (options.stats_file.empty()) break;
    std::string path = options.stats_file;
    if (const auto at = path.find("{id}"); at != std::string::npos) path.replace(at, 4, std::to_string(id));
    io::check_output_file(path, "--stats-file");
  }
}

void check_agent_arms(const AgentOptions& options, const core::SystemSpec& spec, const std::string& scenario_path) {
  for (std::uint32_t id : options.arm_ids) {
    if (spec.index_of_id(id) < 0) throw StartRefused("arm " + std::to_string(id) + " is not in " + scenario_path);
  }
}

int run_each_agent(const std::vector<std::uint32_t>& ids, const std::function<int(std::uint32_t)>& run_one) {
  if (ids.size() == 1) return run_one(ids.front());
  std::vector<int> codes(ids.size(), kExitOk);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    threads.emplace_back([&, i] {
      const std::uint32_t id = ids[i];
      try {
        codes[i] = run_one(id);
      } catch (const StartRefused& e) {
        spdlog::error("agent {}: {}", id, e.what());
        codes[i] = kExitBadInput;
      } catch (const std::exception& e) {
        spdlog::error("agent {}: {}", id, e.what());
        codes[i] = kExitRuntime;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  return *std::max_element(codes.begin(), codes.end());
}

std::optional<std::string> duplicate_refusal(std::uint32_t arm_id, const PeerStatus* older) {
  if (older == nullptr) return std::nullopt;
  return "arm " + std::to_string(arm_id) + " already has an agent (pid " + std::to_string(older->status.pid) + " on " +
         older->status.host + "); refusing to start a second one";
}

const std::vector<std::uint32_t>& AgentFormation::offer(const WireRevision& revision, Rejections& rejections,
                                                        spdlog::logger& log) {
  added_.clear();
  std::string why;
  if (!book_.offer(revision, &why)) {
    rejections.count(kBadRevision, why, log);
    return added_;
  }
  if (frozen_) return added_;
  incident_edges(revision, self_, edges_);
  for (const core::IncidentEdge& e : edges_) {
    const auto at = std::lower_bound(neighbours_.begin(), neighbours_.end(), e.neighbour);
    if (at != neighbours_.end() && *at == e.neighbour) continue;
    neighbours_.insert(at, e.neighbour);
    added_.push_back(e.neighbour);
  }
  return added_;
}

void AgentFormation::begin_wait(SteadyClock::time_point now, double timeout_s) {
  timeout_s_ = timeout_s;
  wait_until_ = now + std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(timeout_s));
}

bool AgentFormation::waiting(SteadyClock::time_point now, bool stop_requested) const {
  if (!book_.complete()) {
    if (stop_requested) throw std::runtime_error("stopped by signal before the run started");
    if (now > wait_until_) {
      throw std::runtime_error("no complete formation from the coordinator within " + fmt::format("{:g}", timeout_s_) +
                               " s");
    }
    return true;
  }
  std::vector<core::IncidentEdge> first;
  incident_edges(book_.revisions().front(), self_, first);
  if (first.empty()) throw StartRefused("arm " + std::to_string(self_) + " is in no edge of formation revision 1");
  return false;
}

void take_checked_state(AgentStep& step, const armada_wire_JointState& s, std::uint32_t arm_id, std::int64_t now_ns,
                        Rejections& rejections, spdlog::logger& log) {
  if (const char* reason = check(s, arm_id)) {
    rejections.count(reason, fmt::format("joint state step {} of arm {}", s.step, s.arm_id), log);
  } else if (step.take_state(s, now_ns) == StepOrder::kBackwards) {
    rejections.count(kStepBackwards, fmt::format("joint state step {} going backwards", s.step), log);
  }
}

void take_checked_neighbour(AgentStep& step, std::uint32_t neighbour, const armada_wire_EePosition& p,
                            std::int64_t now_ns, Rejections& rejections, spdlog::logger& log) {
  if (const char* reason = check(p, neighbour)) {
    rejections.count(reason, fmt::format("position of arm {} step {} claiming arm {}", neighbour, p.step, p.arm_id),
                     log);
  } else if (step.take_neighbour(neighbour, p, now_ns) == StepOrder::kBackwards) {
    rejections.count(kStepBackwards, fmt::format("position of arm {} step {} going backwards", neighbour, p.step), log);
  }
}

AgentHousekeeping::AgentHousekeeping(std::uint32_t arm_id, double idle_timeout_s, double plant_lost_timeout_s,
                                     spdlog::logger& log)
    : arm_id_(arm_id),
      idle_timeout_s_(idle_timeout_s),
      plant_lost_timeout_s_(plant_lost_timeout_s),
      log_(log),
      presence_(std::chrono::duration<double>(plant_lost_timeout_s)) {}

SteadyClock::time_point AgentHousekeeping::wake_at(SteadyClock::time_point now,
                                                   std::optional<std::int64_t> next_deadline_ns) {
  const SteadyClock::time_point wake = now + kHousekeepingPeriod;
  if (!next_deadline_ns) return wake;
  return std::min(wake, SteadyClock::time_point(std::chrono::nanoseconds(*next_deadline_ns)));
}

bool AgentHousekeeping::begins_running(bool answered_any) {
  if (!answered_any || running_) return false;
  running_ = true;
  return true;
}

AgentHousekeeping::Verdict AgentHousekeeping::update(SteadyClock::time_point now, const Peers& peers,
                                                     std::int64_t last_progress_ns) {
  Verdict v;
  // The plant's DONE or FAILED ends the agent (runtime::PlantLife, as every process of the run).
  if (life_.update(now, peers.plant) != PlantLife::End::kNone) {
    if (!life_.why().empty()) log_.error("{}", life_.why());
    v.exit_code = life_.exit_code();
    return v;
  }
  if (const PeerStatus* plant = peers.plant) {
    if (!plant_nonce_) plant_nonce_ = plant->status.nonce;
    if (*plant_nonce_ != plant->status.nonce) {
      log_.error("a new plant (pid {} on {}) started on this domain; this agent belongs to the previous run: "
                 "stopping (start it again to join the new run)",
                 plant->status.pid, plant->status.host);
      v.exit_code = kExitRuntime;
      return v;
    }
  }
  if (plant_nonce_) {  // before the plant was met, its presence is the start-up gate's job
    const auto heard = peers.plant ? std::optional(peers.plant->heard) : std::nullopt;
    switch (presence_.update(now, heard, peers.plant_writer_alive)) {
      case PlantPresence::Event::kLost:
        v.plant = PlantChange::kLost;
        log_.error("lost the plant ({}): stopped commanding; waiting {} s for it to return",
                   presence_.lost_by_liveliness() ? "its joint-state writer is no longer alive"
                                                   : fmt::format("no heartbeat for {:g} s", std::chrono::duration<double>(kPresenceTimeout).count()),
                   plant_lost_timeout_s_);
        v.note = "plant lost; not commanding";
        break;
      case PlantPresence::Event::kBack:
        v.plant = PlantChange::kBack;
        log_.warn("the plant is back after {:.2f} s; commanding again",
                  std::chrono::duration<double>(now - presence_.lost_since()).count());
        v.note = "";
        break;
      case PlantPresence::Event::kGone:
        log_.error("lost the plant: gone for {} s; stopping", plant_lost_timeout_s_);
        v.exit_code = kExitRuntime;
        return v;
      case PlantPresence::Event::kNone:
        break;
    }
  }
  if (peers.older_agent) {
    log_.error("another agent for arm {} is running; stopping", arm_id_);
    v.exit_code = kExitRuntime;
    return v;
  }
  const std::int64_t now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(now.time_since_epoch()).count();
  if (!presence_.lost() &&
      std::chrono::nanoseconds(now_ns - last_progress_ns) > std::chrono::duration<double>(idle_timeout_s_)) {
    log_.error("no joint state from the plant for {} s; stopping", idle_timeout_s_);
    v.exit_code = kExitRuntime;
  }
  return v;
}

std::string stats_path_for(const std::string& pattern, std::uint32_t id) {
  std::string out = pattern;
  if (const auto at = out.find("{id}"); at != std::string::npos) out.replace(at, 4, std::to_string(id));
  return out;
}

record::LinkReport agent_link_report(const AgentStep& step, double period_s, const Rejections& rejections,
                                     std::uint64_t times_plant_lost) {
  record::LinkReport report;
  for (const core::LinkStats& l : step.core().link_stats()) *report.add_links() = io::summarize_link(l, period_s);
  report.set_edge_terms_dropped(step.core().terms_dropped());
  rejections.add_to(report.mutable_rejections());
  report.set_plant_lost(times_plant_lost);
  return report;
}

bool write_agent_stats(const std::string& pattern, std::uint32_t id, const record::LinkReport& report,
                       spdlog::logger& log) {
  if (pattern.empty()) return true;
  try {
    io::write_text_file(stats_path_for(pattern, id), io::to_json(report));
    return true;
  } catch (const std::exception& e) {
    log.error("{}", e.what());
    return false;
  }
}

}  // namespace armada::runtime
