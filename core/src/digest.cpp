#include "armada/core/digest.hpp"

#include <bit>
#include <cstring>

namespace armada::core {

namespace {

class Fnv {
 public:
  Fnv& add(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) {
      hash_ ^= (v >> (8 * i)) & 0xff;
      hash_ *= 0x100000001b3ULL;
    }
    return *this;
  }
  Fnv& add(double v) { return add(std::bit_cast<std::uint64_t>(v)); }
  Fnv& add_bytes(std::string_view bytes) {
    for (const char c : bytes) {
      hash_ ^= static_cast<unsigned char>(c);
      hash_ *= 0x100000001b3ULL;
    }
    return *this;
  }
  Fnv& add(const Vec2& v) { return add(v[0]).add(v[1]); }
  Fnv& add(const LinkImpairment& l) {
    add(l.delay_s).add(l.jitter_s).add(static_cast<std::uint64_t>(l.jitter)).add(l.loss);
    add(static_cast<std::uint64_t>(l.bursty)).add(l.p_good_to_bad).add(l.p_bad_to_good).add(l.loss_bad);
    for (const Outage& o : l.outages) add(o.t_start_s).add(o.t_end_s);
    return add(static_cast<std::uint64_t>(l.outages.size()));
  }
  [[nodiscard]] std::uint64_t value() const { return hash_; }

 private:
  std::uint64_t hash_ = 0xcbf29ce484222325ULL;
};

}  // namespace

const char* arm_part_name(ArmPart part) {
  switch (part) {
    case ArmPart::kLinks: return "link parameters";
    case ArmPart::kBase: return "base";
    case ArmPart::kActuation: return "actuation (FA/PA, joint-1 encoder)";
    case ArmPart::kGains: return "gains";
    case ArmPart::kInitialState: return "initial state";
    case ArmPart::kTiming: return "control period";
    case ArmPart::kNetwork: return "network section";
    case ArmPart::kFaults: return "faults";
    case ArmPart::kCount: break;
  }
  return "?";
}

ArmDigests arm_digests(const SystemSpec& spec, std::size_t arm_index) {
  const ArmSpec& arm = spec.arms[arm_index];
  ArmDigests d{};
  const auto link = [](Fnv& f, const LinkParams& l) {
    f.add(l.mass_kg).add(l.inertia_kg_m2).add(l.length_m).add(l.com_distance_m);
  };
  Fnv links;
  link(links, arm.model.link1);
  link(links, arm.model.link2);
  d[static_cast<std::size_t>(ArmPart::kLinks)] = links.value();
  d[static_cast<std::size_t>(ArmPart::kBase)] = Fnv().add(arm.model.p_world_base).value();
  d[static_cast<std::size_t>(ArmPart::kActuation)] =
      Fnv().add(static_cast<std::uint64_t>(arm.actuation)).add(static_cast<std::uint64_t>(arm.joint1_encoder)).value();
  d[static_cast<std::size_t>(ArmPart::kGains)] = Fnv().add(arm.gains.kp).add(arm.gains.kd).value();
  d[static_cast<std::size_t>(ArmPart::kInitialState)] = Fnv().add(arm.initial.q).add(arm.initial.q_dot).value();
  d[static_cast<std::size_t>(ArmPart::kTiming)] = Fnv().add(spec.control_period_s).value();
  Fnv network;
  network.add(spec.network.seed).add(spec.network.neighbour).add(spec.network.plant_to_agent).add(spec.network.agent_to_plant);
  for (const NetworkSpec::Override& o : spec.network.overrides) {
    network.add(static_cast<std::uint64_t>(o.link.kind)).add(std::uint64_t{o.link.from}).add(std::uint64_t{o.link.to});
    network.add(o.impairment);
  }
  network.add(static_cast<std::uint64_t>(spec.network.stale.kind)).add(spec.network.stale.timeout_s);
  d[static_cast<std::size_t>(ArmPart::kNetwork)] = network.value();
  Fnv faults;
  if (const ActuatorFault* f = spec.faults.actuator_fault(arm.id)) faults.add(f->t_s).add(f->detection_delay_s);
  faults.add(spec.faults.watchdog.timeout_s).add(static_cast<std::uint64_t>(spec.faults.watchdog.safe));
  d[static_cast<std::size_t>(ArmPart::kFaults)] = faults.value();
  return d;
}

std::uint64_t formation_digest(const SystemSpec& spec) {
  Fnv f;
  for (const FormationRevision& r : spec.formations) {
    f.add(std::uint64_t{r.revision}).add(r.t_effective_s);
    for (const Edge& e : r.edges) {
      f.add(std::uint64_t{spec.arms[static_cast<std::size_t>(e.tail)].id});
      f.add(std::uint64_t{spec.arms[static_cast<std::size_t>(e.head)].id}).add(e.distance_m);
    }
  }
  return f.add(spec.tolerance_m).value();
}

std::uint64_t bytes_digest(std::string_view bytes) { return Fnv().add_bytes(bytes).value(); }

}  // namespace armada::core
