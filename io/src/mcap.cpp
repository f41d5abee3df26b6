#include "armada/io/mcap.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>

#include "armada/io/exit_codes.hpp"

#include <fcntl.h>
#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>
#include <google/protobuf/message.h>
#include <unistd.h>
#include <zlib.h>

namespace armada::io {
namespace {

// Record opcodes (spec § Records).
enum Op : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kStatistics = 0x0B,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

constexpr char kMagic[] = "\x89MCAP0\r\n";  // 8 bytes; the terminating NUL is not written

// Little-endian primitives, strings and maps as the spec lays them out.
void put_u8(std::string& out, std::uint8_t v) { out.push_back(static_cast<char>(v)); }
template <typename T>
void put_le(std::string& out, T v) {
  for (std::size_t i = 0; i < sizeof(T); ++i) out.push_back(static_cast<char>((static_cast<std::uint64_t>(v) >> (8 * i)) & 0xff));
}
void put_string(std::string& out, const std::string& s) {
  put_le<std::uint32_t>(out, static_cast<std::uint32_t>(s.size()));
  out += s;
}
std::string record(std::uint8_t op, const std::string& content) {
  std::string out;
  out.reserve(content.size() + 9);
  put_u8(out, op);
  put_le<std::uint64_t>(out, content.size());
  out += content;
  return out;
}
std::uint32_t crc32_of(std::uint32_t crc, const std::string& bytes) {
  return static_cast<std::uint32_t>(
      ::crc32(crc, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(bytes.size())));
}

// The message's file and every file it depends on, dependencies first, as a reader rebuilds them.
void add_file(const google::protobuf::FileDescriptor* file, std::set<std::string>& seen,
              google::protobuf::FileDescriptorSet& set) {
  if (!seen.insert(file->name()).second) return;
  for (int i = 0; i < file->dependency_count(); ++i) add_file(file->dependency(i), seen, set);
  file->CopyTo(set.add_file());
}

}  // namespace

void check_record_destination(const std::string& path, const std::string& protected_path) {
  namespace fs = std::filesystem;
  if (path.empty()) throw BadInput("--out is empty: give the record's file name, e.g. --out record.mcap");
  std::error_code ec;
  if (path.back() == '/' || fs::is_directory(path, ec)) {
    throw BadInput("--out " + path + " is a directory: give a file name, e.g. --out " +
                   (fs::path(path) / "record.mcap").lexically_normal().string());
  }
  const fs::path parent = fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path();
  if (!fs::is_directory(parent, ec)) throw BadInput("--out " + path + ": directory " + parent.string() + " does not exist");
  if (::access(parent.c_str(), W_OK | X_OK) != 0) {
    throw BadInput("--out " + path + ": directory " + parent.string() + " is not writable: " + std::strerror(errno));
  }
  if (!fs::exists(path, ec)) return;
  if (!protected_path.empty() && fs::equivalent(path, protected_path, ec)) {
    throw BadInput("--out " + path + " is the scenario file itself: give the record another name");
  }
  std::ifstream in(path, std::ios::binary);
  char magic[8] = {};
  if (!in.read(magic, sizeof magic) || std::string(magic, 8) != std::string(kMagic, 8)) {
    throw BadInput("--out " + path + " exists and is not an MCAP record: not replacing it (remove it, or give another name)");
  }
}

McapWriter::McapWriter(const std::string& path, std::size_t chunk_bytes, bool continue_partial)
    : path_(path), partial_(path + ".partial"), chunk_bytes_(chunk_bytes) {
  if (continue_partial) {
    if (std::ifstream in{partial_, std::ios::binary}) {
      const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      const std::uint64_t whole = recover(bytes);
      fd_ = ::open(partial_.c_str(), O_WRONLY | O_CLOEXEC);
      if (fd_ < 0 || ::ftruncate(fd_, static_cast<off_t>(whole)) != 0 ||
          ::lseek(fd_, static_cast<off_t>(whole), SEEK_SET) < 0) {
        throw std::runtime_error("cannot continue " + partial_ + ": " + std::strerror(errno));
      }
      data_crc_ = crc32_of(0, bytes.substr(0, whole));
      offset_ = whole;
      continued_.continued = true;
      continued_.messages = message_count_;
      continued_.last_log_time_ns = last_time_;
      continued_.bytes_cut = bytes.size() - whole;
      return;
    }
  }
  fd_ = ::open(partial_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error("cannot write " + partial_ + ": " + std::strerror(errno));
  std::string header;
  put_string(header, "");        // profile: none of the well-known ones (ros1, ros2)
  put_string(header, "armada");  // library
  write_out(std::string(kMagic, 8) + record(kHeader, header));
}

McapWriter::~McapWriter() {
  if (fd_ >= 0) ::close(fd_);
}

namespace {

// Reads little-endian values from a span of bytes, failing (false) rather than running past it.
class Reader {
 public:
  Reader(const std::string& bytes, std::size_t begin, std::size_t end) : bytes_(bytes), at_(begin), end_(end) {}
  template <typename T>
  bool le(T& v) {
    if (end_ - at_ < sizeof(T)) return false;
    std::uint64_t x = 0;
    for (std::size_t i = 0; i < sizeof(T); ++i) x |= static_cast<std::uint64_t>(static_cast<unsigned char>(bytes_[at_ + i])) << (8 * i);
    v = static_cast<T>(x);
    at_ += sizeof(T);
    return true;
  }
  bool string(std::string& s) {
    std::uint32_t n = 0;
    if (!le(n) || end_ - at_ < n) return false;
    s.assign(bytes_, at_, n);
    at_ += n;
    return true;
  }
  [[nodiscard]] std::size_t at() const { return at_; }
  [[nodiscard]] std::size_t left() const { return end_ - at_; }
  void skip(std::size_t n) { at_ += n; }

 private:
  const std::string& bytes_;
  std::size_t at_, end_;
};

}  // namespace

std::uint64_t McapWriter::recover(const std::string& bytes) {
  if (bytes.size() < 8 || bytes.compare(0, 8, std::string(kMagic, 8)) != 0) {
    throw BadInput(partial_ + " is not an MCAP record: cannot continue it (remove it, or give another --out)");
  }
  std::size_t whole = 8;
  Reader in(bytes, 8, bytes.size());
  while (in.left() >= 9) {
    std::uint8_t op = 0;
    std::uint64_t length = 0;
    const std::size_t start = in.at();
    (void)in.le(op);
    (void)in.le(length);
    if (in.left() < length) break;  // cut short by the kill
    const std::size_t body = in.at(), end = body + length;
    Reader r(bytes, body, end);
    const std::string whole_record = bytes.substr(start, end - start);
    if (op == kDataEnd || op == kFooter) break;  // a finished .partial: gone on with before its end
    if (op == kSchema) {
      std::uint16_t id = 0;
      std::string name;
      if (!r.le(id) || !r.string(name)) break;
      schema_ids_[name] = id;
      schema_records_.push_back(whole_record);
    } else if (op == kChannel) {
      std::uint16_t id = 0, schema = 0;
      std::string topic;
      if (!r.le(id) || !r.le(schema) || !r.string(topic)) break;
      channel_ids_[{schema, topic}] = id;
      channel_count_ = std::max<std::uint16_t>(channel_count_, static_cast<std::uint16_t>(id + 1));
      channel_records_.push_back(whole_record);
    } else if (op == kChunk) {
      std::uint64_t first = 0, last = 0, size = 0, records_length = 0;
      std::uint32_t crc = 0;
      std::string compression;
      if (!r.le(first) || !r.le(last) || !r.le(size) || !r.le(crc) || !r.string(compression) || !r.le(records_length) ||
          !compression.empty() || records_length != r.left() ||
          crc32_of(0, bytes.substr(r.at(), records_length)) != crc) {
        break;
      }
      // Its messages: the counts, sequences and time range the summary gives.
      Reader m(bytes, r.at(), end);
      bool ok = true;
      while (ok && m.left() > 0) {
        std::uint8_t mop = 0;
        std::uint64_t mlength = 0;
        std::uint16_t channel = 0;
        std::uint32_t sequence = 0;
        std::uint64_t log_time = 0;
        ok = m.le(mop) && m.le(mlength) && m.left() >= mlength && mop == kMessage && mlength >= 14;
        if (!ok) break;
        const std::size_t next = m.at() + mlength;
        (void)m.le(channel);
        (void)m.le(sequence);
        (void)m.le(log_time);
        if (message_count_ == 0) first_time_ = last_time_ = log_time;
        first_time_ = std::min(first_time_, log_time);
        last_time_ = std::max(last_time_, log_time);
        ++message_count_;
        ++channel_message_counts_[channel];
        sequence_[channel] = sequence + 1;
        m.skip(next - m.at());
      }
      if (!ok) break;
      chunk_indexes_.push_back({.start_time = first,
                                .end_time = last,
                                .offset = start,
                                .length = end - start,
                                .message_index_offsets = {},
                                .message_index_length = 0,
                                .size = size});
    } else if (op == kMessageIndex) {
      std::uint16_t channel = 0;
      if (chunk_indexes_.empty() || !r.le(channel)) break;
      chunk_indexes_.back().message_index_offsets[channel] = start;
      chunk_indexes_.back().message_index_length += end - start;
    }
    // kHeader, and any other record, is kept as it is.
    in.skip(length);
    whole = end;
  }
  return whole;
}

void McapWriter::abandon() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  finished_ = true;
  std::remove(partial_.c_str());
}

void McapWriter::write_out(const std::string& bytes) {
  data_crc_ = crc32_of(data_crc_, bytes);
  offset_ += bytes.size();
  std::size_t done = 0;
  while (done < bytes.size() && !failed_) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) failed_ = true;
    else done += static_cast<std::size_t>(n);
  }
}

std::uint16_t McapWriter::add_schema(const google::protobuf::Descriptor& descriptor) {
  if (const auto it = schema_ids_.find(descriptor.full_name()); it != schema_ids_.end()) return it->second;
  const auto id = static_cast<std::uint16_t>(schema_ids_.size() + 1);  // 0 means "no schema"
  google::protobuf::FileDescriptorSet set;
  std::set<std::string> seen;
  add_file(descriptor.file(), seen, set);
  std::string content;
  put_le<std::uint16_t>(content, id);
  put_string(content, descriptor.full_name());
  put_string(content, "protobuf");
  put_string(content, set.SerializeAsString());
  schema_records_.push_back(record(kSchema, content));
  close_chunk();  // a schema goes between chunks, before any message that needs it
  write_out(schema_records_.back());
  schema_ids_.emplace(descriptor.full_name(), id);
  return id;
}

std::uint16_t McapWriter::add_channel(std::uint16_t schema_id, const std::string& topic,
                                      const std::map<std::string, std::string>& metadata) {
  if (schema_id == 0 || schema_id > schema_ids_.size()) throw std::invalid_argument("MCAP channel with an unknown schema");
  // Added again (a continued record): the channel it already has.
  if (const auto it = channel_ids_.find({schema_id, topic}); it != channel_ids_.end()) return it->second;
  const std::uint16_t id = channel_count_++;
  channel_ids_[{schema_id, topic}] = id;
  std::string content;
  put_le<std::uint16_t>(content, id);
  put_le<std::uint16_t>(content, schema_id);
  put_string(content, topic);
  put_string(content, "protobuf");
  std::string map;
  for (const auto& [key, value] : metadata) {
    put_string(map, key);
    put_string(map, value);
  }
  put_le<std::uint32_t>(content, static_cast<std::uint32_t>(map.size()));
  content += map;
  channel_records_.push_back(record(kChannel, content));
  close_chunk();
  write_out(channel_records_.back());
  return id;
}

void McapWriter::write(std::uint16_t channel_id, std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
                       const google::protobuf::Message& message) {
  if (channel_id >= channel_count_) throw std::invalid_argument("MCAP message on an unknown channel");
  std::string content;
  put_le<std::uint16_t>(content, channel_id);
  put_le<std::uint32_t>(content, sequence_[channel_id]++);
  put_le<std::uint64_t>(content, log_time_ns);
  put_le<std::uint64_t>(content, publish_time_ns);
  content += message.SerializeAsString();
  if (chunk_.empty()) {
    chunk_start_ = chunk_end_ = log_time_ns;
  }
  chunk_start_ = std::min(chunk_start_, log_time_ns);
  chunk_end_ = std::max(chunk_end_, log_time_ns);
  chunk_index_[channel_id].emplace_back(log_time_ns, chunk_.size());
  chunk_ += record(kMessage, content);
  if (message_count_ == 0) first_time_ = last_time_ = log_time_ns;
  first_time_ = std::min(first_time_, log_time_ns);
  last_time_ = std::max(last_time_, log_time_ns);
  ++message_count_;
  ++channel_message_counts_[channel_id];
  if (chunk_.size() >= chunk_bytes_) close_chunk();
}

void McapWriter::close_chunk() {
  if (chunk_.empty()) return;
  ChunkIndexEntry entry;
  entry.start_time = chunk_start_;
  entry.end_time = chunk_end_;
  entry.offset = offset_;
  entry.size = chunk_.size();
  std::string content;
  put_le<std::uint64_t>(content, chunk_start_);
  put_le<std::uint64_t>(content, chunk_end_);
  put_le<std::uint64_t>(content, chunk_.size());             // uncompressed size
  put_le<std::uint32_t>(content, crc32_of(0, chunk_));       // uncompressed CRC
  put_string(content, "");                                   // compression: none
  put_le<std::uint64_t>(content, chunk_.size());             // records' byte length
  content += chunk_;
  const std::string chunk_record = record(kChunk, content);
  entry.length = chunk_record.size();
  write_out(chunk_record);
  // One Message Index per channel in the chunk, offsets into the chunk's records.
  const std::uint64_t indexes_start = offset_;
  for (const auto& [channel, entries] : chunk_index_) {
    std::string index;
    put_le<std::uint16_t>(index, channel);
    put_le<std::uint32_t>(index, static_cast<std::uint32_t>(entries.size() * 16));
    for (const auto& [time, at] : entries) {
      put_le<std::uint64_t>(index, time);
      put_le<std::uint64_t>(index, at);
    }
    entry.message_index_offsets[channel] = offset_;
    write_out(record(kMessageIndex, index));
  }
  entry.message_index_length = offset_ - indexes_start;
  chunk_indexes_.push_back(std::move(entry));
  chunk_.clear();
  chunk_index_.clear();
}

void McapWriter::finish(bool whole) {
  if (finished_) return;
  close_chunk();
  std::string data_end;
  put_le<std::uint32_t>(data_end, data_crc_);
  write_out(record(kDataEnd, data_end));

  // Summary: each group's records, remembered for the Summary Offsets.
  const std::uint64_t summary_start = offset_;
  std::string summary;
  struct Group {
    std::uint8_t op;
    std::uint64_t start, length;
  };
  std::vector<Group> groups;
  const auto add_group = [&](std::uint8_t op, const std::vector<std::string>& records) {
    if (records.empty()) return;
    Group g{op, summary_start + summary.size(), 0};
    for (const std::string& r : records) summary += r;
    g.length = summary_start + summary.size() - g.start;
    groups.push_back(g);
  };
  add_group(kSchema, schema_records_);
  add_group(kChannel, channel_records_);
  std::string stats;
  put_le<std::uint64_t>(stats, message_count_);
  put_le<std::uint16_t>(stats, static_cast<std::uint16_t>(schema_records_.size()));
  put_le<std::uint32_t>(stats, channel_count_);
  put_le<std::uint32_t>(stats, 0);  // attachments
  put_le<std::uint32_t>(stats, 0);  // metadata
  put_le<std::uint32_t>(stats, static_cast<std::uint32_t>(chunk_indexes_.size()));
  put_le<std::uint64_t>(stats, first_time_);
  put_le<std::uint64_t>(stats, last_time_);
  std::string counts;
  for (const auto& [channel, count] : channel_message_counts_) {
    put_le<std::uint16_t>(counts, channel);
    put_le<std::uint64_t>(counts, count);
  }
  put_le<std::uint32_t>(stats, static_cast<std::uint32_t>(counts.size()));
  stats += counts;
  add_group(kStatistics, {record(kStatistics, stats)});
  std::vector<std::string> chunk_index_records;
  for (const ChunkIndexEntry& c : chunk_indexes_) {
    std::string content;
    put_le<std::uint64_t>(content, c.start_time);
    put_le<std::uint64_t>(content, c.end_time);
    put_le<std::uint64_t>(content, c.offset);
    put_le<std::uint64_t>(content, c.length);
    std::string offsets;
    for (const auto& [channel, at] : c.message_index_offsets) {
      put_le<std::uint16_t>(offsets, channel);
      put_le<std::uint64_t>(offsets, at);
    }
    put_le<std::uint32_t>(content, static_cast<std::uint32_t>(offsets.size()));
    content += offsets;
    put_le<std::uint64_t>(content, c.message_index_length);
    put_string(content, "");
    put_le<std::uint64_t>(content, c.size);  // compressed size = uncompressed: no compression
    put_le<std::uint64_t>(content, c.size);
    chunk_index_records.push_back(record(kChunkIndex, content));
  }
  add_group(kChunkIndex, chunk_index_records);
  const std::uint64_t summary_offset_start = summary_start + summary.size();
  for (const Group& g : groups) {
    std::string content;
    put_u8(content, g.op);
    put_le<std::uint64_t>(content, g.start);
    put_le<std::uint64_t>(content, g.length);
    summary += record(kSummaryOffset, content);
  }
  // Footer: its summary CRC covers the summary, the offsets and the footer up to the CRC.
  std::string footer;
  put_u8(footer, kFooter);
  put_le<std::uint64_t>(footer, 8 + 8 + 4);
  put_le<std::uint64_t>(footer, summary_start);
  put_le<std::uint64_t>(footer, summary_offset_start);
  const std::uint32_t summary_crc = crc32_of(crc32_of(0, summary), footer);
  put_le<std::uint32_t>(footer, summary_crc);
  write_out(summary + footer + std::string(kMagic, 8));

  finished_ = true;
  const bool closed = ::close(fd_) == 0;
  fd_ = -1;
  if (failed_ || !closed) throw std::runtime_error("writing " + partial_ + " failed (disk full?)");
  if (!whole) return;
  if (std::rename(partial_.c_str(), path_.c_str()) != 0) {
    throw std::runtime_error("cannot rename " + partial_ + " to " + path_ + ": " + std::strerror(errno));
  }
}

}  // namespace armada::io
