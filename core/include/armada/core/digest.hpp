// Digests of the parts of a scenario each process depends on, so that processes started by hand
// with different scenario files are caught before they run a different system silently: every
// process announces its digests, and the plant compares them with its own (runtime/).
//
// A digest is FNV-1a over the exact bits of the values (doubles by their bit pattern), so any
// change — another gain, base, period, actuation — changes it, and equal files agree.
#pragma once

#include <array>
#include <string_view>
#include <cstdint>

#include "armada/core/system.hpp"

namespace armada::core {

// What an agent depends on of its own arm and of the run; the names are what a refusal says.
enum class ArmPart : std::uint8_t {
  kLinks,         // link masses, inertias, lengths, centres of mass
  kBase,          // base position
  kActuation,     // FA / PA, joint-1 encoder
  kGains,         // K_P, K_D
  kInitialState,  // q(0), q̇(0) (the PA lemma's curve)
  kTiming,        // control period
  kNetwork,       // the emulated links (delays, losses, seed, stale policy)
  kFaults,        // this arm's actuator fault, the watchdog
  kCount
};
inline constexpr std::size_t kArmPartCount = static_cast<std::size_t>(ArmPart::kCount);
[[nodiscard]] const char* arm_part_name(ArmPart part);  // "gains", "base", …

using ArmDigests = std::array<std::uint64_t, kArmPartCount>;
[[nodiscard]] ArmDigests arm_digests(const SystemSpec& spec, std::size_t arm_index);

// What the coordinator publishes: the formation schedule (revisions, times, edges by arm id,
// distances) and the tolerance it watches with.
[[nodiscard]] std::uint64_t formation_digest(const SystemSpec& spec);

// The same FNV-1a over bytes (a serialized scenario, for the plant's checkpoint).
[[nodiscard]] std::uint64_t bytes_digest(std::string_view bytes);

}  // namespace armada::core
