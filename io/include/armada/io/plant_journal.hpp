// The plant's checkpoint: OUT/plant.journal, a write-ahead log of everything that entered the
// plant's step from outside — each command it took (arm, step, torque, arrival time, round
// trip), each real-time refresh of the emulated links, each refused sample, each step's apply
// time — one checksummed batch per completed step, written with one write() at the step's end.
//
// Why a log of inputs and not a snapshot of state: the plant's step (core::PlantCore, the
// emulated links, the watchdog, the run monitor) is deterministic given its inputs, so replaying
// them through the same code rebuilds every bit of it — the arms' states, the impairments'
// random streams and queues, the counters, the trajectory rows — and no serializer per state
// object can drift out of step with the class it copies. The price is a file and a resume that
// grow with the steps (docs/operations.md gives both, measured).
//
// A batch is [u32 payload bytes][u32 CRC-32 of the payload][payload]. A resumed plant reads the
// batches up to the first torn or corrupt one (a host that crashed mid-write) and cuts the file
// there. A killed process loses nothing written: the file is in the page cache. A host crash may
// (no fsync per step: it would cost more than the step).
#pragma once

#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

namespace armada::io {

inline constexpr const char* kPlantJournalName = "plant.journal";

// What the run that wrote the journal was: a resume refuses a journal of another run.
struct JournalHeader {
  std::uint64_t run_nonce = 0;            // the first plant's status nonce: the run's identity on DDS
  std::int64_t started_realtime_ns = 0;   // CLOCK_REALTIME at the first plant's start
  // What the resumed run must agree on, by name ("scenario", "mode", "duration", …) → value.
  std::map<std::string, std::string> fingerprint;
};

struct JournalEntry {
  enum class Kind : std::uint8_t {
    kCommand = 'C',   // a command that passed the plant's checks, as handed to the core
    kRefresh = 'R',   // real time: the core's links brought up to now_ns
    kRejected = 'X',  // a sample refused before the core (reason: index into the reasons table)
    kResumed = 'S',   // a plant resumed here: step, down_ns (from the last apply to the resume), replay_ns, torn
    kApply = 'A',     // the step's torques decided at now_ns; ends the batch (the step completed)
  };
  Kind kind = Kind::kApply;
  std::uint32_t arm = 0;
  std::int64_t step = 0;
  double tau[2] = {0.0, 0.0};
  std::int64_t now_ns = 0;
  double round_trip_us = 0.0;
  std::uint8_t reason = 0;
  bool overrun = false;      // kApply in real time: this tick woke more than a period late
  std::int64_t down_ns = 0;    // kResumed
  std::int64_t replay_ns = 0;  // kResumed
  bool torn = false;           // kResumed: the journal it resumed from ended in a torn batch
};

// Appends batches. Every failed write throws std::runtime_error naming the file: a checkpoint
// that silently stopped would let a restart resume from long ago.
class JournalWriter {
 public:
  // A new journal at `path` (replacing any), beginning with `header`.
  static JournalWriter create(const std::string& path, const JournalHeader& header);
  // An existing journal, cut to its first `valid_bytes` (what read_journal found whole).
  static JournalWriter append(const std::string& path, std::uint64_t valid_bytes);
  JournalWriter(JournalWriter&& other) noexcept;
  JournalWriter& operator=(JournalWriter&& other) noexcept;
  JournalWriter(const JournalWriter&) = delete;
  JournalWriter& operator=(const JournalWriter&) = delete;
  ~JournalWriter();

  void add(const JournalEntry& entry);  // kept until the step's kApply
  // Adds the kApply entry and writes the batch.
  void apply(std::int64_t now_ns, bool overrun);
  // Closes the file and removes it: the run is complete, there is nothing to resume.
  void remove();

  [[nodiscard]] std::uint64_t bytes_written() const { return bytes_; }

 private:
  JournalWriter(std::string path, int fd, std::uint64_t bytes) : path_(std::move(path)), fd_(fd), bytes_(bytes) {}
  void write_all(const std::string& bytes);

  std::string path_;
  int fd_ = -1;
  std::uint64_t bytes_ = 0;
  std::string batch_;  // 8 bytes of frame, then the step's entries
};

// A journal read back: its header, and its whole batches one by one.
class JournalReader {
 public:
  // Throws BadInput (one line naming the file) when it is missing, not a plant journal, or of
  // another version.
  explicit JournalReader(const std::string& path);
  JournalReader(const JournalReader&) = delete;
  JournalReader& operator=(const JournalReader&) = delete;
  ~JournalReader();

  [[nodiscard]] const JournalHeader& header() const { return header_; }
  // The next whole batch (its entries, the last one kApply); false at the end, or at a torn or
  // corrupt batch, which torn() then says.
  bool next(std::vector<JournalEntry>& batch);
  [[nodiscard]] bool torn() const { return torn_; }
  // Bytes up to the end of the last whole batch read: where an append goes on.
  [[nodiscard]] std::uint64_t valid_bytes() const { return valid_; }

 private:
  std::string path_;
  std::FILE* file_ = nullptr;
  JournalHeader header_;
  std::uint64_t valid_ = 0;
  bool torn_ = false;
  std::string payload_;
};

// The names whose values differ between a journal's fingerprint and this run's, as one line
// ("duration: 20 in the journal, 30 now; mode: …"); empty when they agree.
[[nodiscard]] std::string fingerprint_mismatch(const std::map<std::string, std::string>& journal,
                                               const std::map<std::string, std::string>& now);

}  // namespace armada::io
