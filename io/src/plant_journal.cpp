#include "armada/io/plant_journal.hpp"

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

#include "armada/io/exit_codes.hpp"

namespace armada::io {

namespace {

// "ARMADA" + journal format 1. Values are in this host's byte order: a journal is resumed by a
// plant on the host that wrote it (its out directory is there).
constexpr char kMagic[8] = {'A', 'R', 'M', 'J', 'R', 'N', 'L', '1'};
constexpr std::size_t kFrameBytes = 8;                   // payload length, CRC-32
constexpr std::uint32_t kMaxBatchBytes = 64u << 20;     // far above any step's; a larger length is corruption

template <class T>
void put(std::string& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

// Reads from a payload, refusing to run past its end (a corrupt length inside a whole batch).
class Cursor {
 public:
  explicit Cursor(const std::string& bytes) : bytes_(bytes) {}
  template <class T>
  bool get(T& value) {
    if (at_ + sizeof(T) > bytes_.size()) return false;
    std::memcpy(&value, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return true;
  }
  bool get_string(std::string& value) {
    std::uint32_t n = 0;
    if (!get(n) || at_ + n > bytes_.size()) return false;
    value.assign(bytes_.data() + at_, n);
    at_ += n;
    return true;
  }
  [[nodiscard]] bool done() const { return at_ == bytes_.size(); }

 private:
  const std::string& bytes_;
  std::size_t at_ = 0;
};

void put_string(std::string& out, const std::string& s) {
  put<std::uint32_t>(out, static_cast<std::uint32_t>(s.size()));
  out += s;
}

std::uint32_t crc_of(const char* data, std::size_t n) {
  return static_cast<std::uint32_t>(::crc32(0L, reinterpret_cast<const Bytef*>(data), static_cast<uInt>(n)));
}

// Fills the frame in front of a payload that starts kFrameBytes into `batch`.
void frame(std::string& batch) {
  const auto n = static_cast<std::uint32_t>(batch.size() - kFrameBytes);
  const std::uint32_t crc = crc_of(batch.data() + kFrameBytes, n);
  std::memcpy(batch.data(), &n, 4);
  std::memcpy(batch.data() + 4, &crc, 4);
}

std::string encode_header(const JournalHeader& h) {
  std::string out(kMagic, sizeof(kMagic));
  std::string payload(kFrameBytes, '\0');
  put(payload, h.run_nonce);
  put(payload, h.started_realtime_ns);
  put<std::uint32_t>(payload, static_cast<std::uint32_t>(h.fingerprint.size()));
  for (const auto& [name, value] : h.fingerprint) {
    put_string(payload, name);
    put_string(payload, value);
  }
  frame(payload);
  return out + payload;
}

void encode(std::string& out, const JournalEntry& e) {
  out += static_cast<char>(e.kind);
  switch (e.kind) {
    case JournalEntry::Kind::kCommand:
      put(out, e.arm);
      put(out, e.step);
      put(out, e.tau[0]);
      put(out, e.tau[1]);
      put(out, e.now_ns);
      put(out, e.round_trip_us);
      break;
    case JournalEntry::Kind::kRefresh:
      put(out, e.now_ns);
      break;
    case JournalEntry::Kind::kRejected:
      put(out, e.reason);
      break;
    case JournalEntry::Kind::kResumed:
      put(out, e.step);
      put(out, e.down_ns);
      put(out, e.replay_ns);
      put<std::uint8_t>(out, e.torn ? 1 : 0);
      break;
    case JournalEntry::Kind::kApply:
      put(out, e.now_ns);
      put<std::uint8_t>(out, e.overrun ? 1 : 0);
      break;
  }
}

bool decode(Cursor& in, JournalEntry& e) {
  std::uint8_t kind = 0;
  if (!in.get(kind)) return false;
  e = JournalEntry{};
  e.kind = static_cast<JournalEntry::Kind>(kind);
  switch (e.kind) {
    case JournalEntry::Kind::kCommand:
      return in.get(e.arm) && in.get(e.step) && in.get(e.tau[0]) && in.get(e.tau[1]) && in.get(e.now_ns) &&
             in.get(e.round_trip_us);
    case JournalEntry::Kind::kRefresh:
      return in.get(e.now_ns);
    case JournalEntry::Kind::kRejected:
      return in.get(e.reason);
    case JournalEntry::Kind::kResumed: {
      std::uint8_t torn = 0;
      if (!in.get(e.step) || !in.get(e.down_ns) || !in.get(e.replay_ns) || !in.get(torn)) return false;
      e.torn = torn != 0;
      return true;
    }
    case JournalEntry::Kind::kApply: {
      std::uint8_t overrun = 0;
      if (!in.get(e.now_ns) || !in.get(overrun)) return false;
      e.overrun = overrun != 0;
      return true;
    }
  }
  return false;  // an unknown kind: corruption
}

}  // namespace

JournalWriter JournalWriter::create(const std::string& path, const JournalHeader& header) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(path + ": cannot write the plant's checkpoint: " + std::strerror(errno));
  JournalWriter writer(path, fd, 0);
  writer.write_all(encode_header(header));
  return writer;
}

JournalWriter JournalWriter::append(const std::string& path, std::uint64_t valid_bytes) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(path + ": cannot write the plant's checkpoint: " + std::strerror(errno));
  if (::ftruncate(fd, static_cast<off_t>(valid_bytes)) != 0 ||
      ::lseek(fd, static_cast<off_t>(valid_bytes), SEEK_SET) < 0) {
    const int e = errno;
    ::close(fd);
    throw std::runtime_error(path + ": cannot cut the plant's checkpoint to its whole steps: " + std::strerror(e));
  }
  return JournalWriter(path, fd, valid_bytes);
}

JournalWriter::JournalWriter(JournalWriter&& other) noexcept
    : path_(std::move(other.path_)), fd_(other.fd_), bytes_(other.bytes_), batch_(std::move(other.batch_)) {
  other.fd_ = -1;
}

JournalWriter& JournalWriter::operator=(JournalWriter&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    path_ = std::move(other.path_);
    fd_ = other.fd_;
    bytes_ = other.bytes_;
    batch_ = std::move(other.batch_);
    other.fd_ = -1;
  }
  return *this;
}

JournalWriter::~JournalWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void JournalWriter::add(const JournalEntry& entry) {
  if (batch_.empty()) {
    batch_.reserve(4096);
    batch_.assign(kFrameBytes, '\0');
  }
  encode(batch_, entry);
}

void JournalWriter::apply(std::int64_t now_ns, bool overrun) {
  JournalEntry a;
  a.kind = JournalEntry::Kind::kApply;
  a.now_ns = now_ns;
  a.overrun = overrun;
  add(a);
  frame(batch_);
  write_all(batch_);
  batch_.clear();  // keeps its capacity: no allocation per step
}

void JournalWriter::write_all(const std::string& bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw std::runtime_error(path_ + ": checkpoint write failed: " + std::strerror(n < 0 ? errno : ENOSPC));
    done += static_cast<std::size_t>(n);
  }
  bytes_ += bytes.size();
}

void JournalWriter::remove() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  (void)::unlink(path_.c_str());
}

JournalReader::JournalReader(const std::string& path) : path_(path), file_(std::fopen(path.c_str(), "rb")) {
  if (file_ == nullptr) {
    throw BadInput(path + ": no plant checkpoint to resume from (" + std::strerror(errno) +
                   "): the run finished (a complete run leaves none), or its plant never started");
  }
  char magic[sizeof(kMagic)];
  std::uint32_t frame_words[2] = {0, 0};
  if (std::fread(magic, 1, sizeof(magic), file_) != sizeof(magic) || std::memcmp(magic, kMagic, 7) != 0) {
    throw BadInput(path + ": not a plant checkpoint (armada-plant writes plant.journal)");
  }
  if (magic[7] != kMagic[7]) {
    throw BadInput(path + ": a plant checkpoint of another armada version (format " + std::string(1, magic[7]) +
                   ", this build reads " + std::string(1, kMagic[7]) + ")");
  }
  if (std::fread(frame_words, 4, 2, file_) != 2 || frame_words[0] > kMaxBatchBytes) {
    throw BadInput(path + ": the plant checkpoint's header is cut short");
  }
  payload_.resize(frame_words[0]);
  if (std::fread(payload_.data(), 1, payload_.size(), file_) != payload_.size() ||
      crc_of(payload_.data(), payload_.size()) != frame_words[1]) {
    throw BadInput(path + ": the plant checkpoint's header is damaged");
  }
  Cursor in(payload_);
  std::uint32_t names = 0;
  bool ok = in.get(header_.run_nonce) && in.get(header_.started_realtime_ns) && in.get(names);
  for (std::uint32_t i = 0; ok && i < names; ++i) {
    std::string name, value;
    ok = in.get_string(name) && in.get_string(value);
    header_.fingerprint[name] = value;
  }
  if (!ok || !in.done()) throw BadInput(path + ": the plant checkpoint's header is damaged");
  valid_ = sizeof(kMagic) + kFrameBytes + payload_.size();
}

JournalReader::~JournalReader() {
  if (file_ != nullptr) std::fclose(file_);
}

bool JournalReader::next(std::vector<JournalEntry>& batch) {
  batch.clear();
  if (torn_) return false;
  std::uint32_t frame_words[2] = {0, 0};
  const std::size_t got = std::fread(frame_words, 4, 2, file_);
  if (got == 0 && std::feof(file_)) return false;  // the end, on a batch boundary
  torn_ = true;                                     // until the batch proves whole
  if (got != 2 || frame_words[0] == 0 || frame_words[0] > kMaxBatchBytes) return false;
  payload_.resize(frame_words[0]);
  if (std::fread(payload_.data(), 1, payload_.size(), file_) != payload_.size()) return false;
  if (crc_of(payload_.data(), payload_.size()) != frame_words[1]) return false;
  Cursor in(payload_);
  JournalEntry e;
  while (!in.done()) {
    if (!decode(in, e)) return false;
    batch.push_back(e);
  }
  if (batch.empty() || batch.back().kind != JournalEntry::Kind::kApply) return false;
  for (std::size_t i = 0; i + 1 < batch.size(); ++i) {
    if (batch[i].kind == JournalEntry::Kind::kApply) return false;  // one step per batch
  }
  torn_ = false;
  valid_ += kFrameBytes + payload_.size();
  return true;
}

std::string fingerprint_mismatch(const std::map<std::string, std::string>& journal,
                                 const std::map<std::string, std::string>& now) {
  std::string out;
  const auto say = [&](const std::string& name, const std::string& then, const std::string& here) {
    out += (out.empty() ? "" : "; ") + name + ": " + then + " in the checkpoint, " + here + " now";
  };
  for (const auto& [name, value] : now) {
    const auto it = journal.find(name);
    if (it == journal.end()) {
      say(name, "nothing", value);
    } else if (it->second != value) {
      say(name, it->second, value);
    }
  }
  for (const auto& [name, value] : journal) {
    if (!now.contains(name)) say(name, value, "nothing");
  }
  return out;
}

}  // namespace armada::io
