// An MCAP file writer (https://mcap.dev/spec, major version 0) for protobuf messages. No MCAP
// library is packaged for Debian, and the format is small: this writes the subset Foxglove,
// PlotJuggler and the reference readers index — the data section with Schema and Channel
// records and uncompressed Chunks, each followed by its Message Index records; a Data End with
// the data section's CRC; a Summary section (Schemas, Channels, Statistics, Chunk Indexes) with
// Summary Offsets, and a Footer with the summary's CRC. Nothing is compressed.
//
// Usage: add every schema and channel, write messages in any time order (readers sort by log
// time through the indexes), then finish(). A writer not finished leaves `path.partial`.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace google::protobuf {
class Descriptor;
class Message;
}  // namespace google::protobuf

namespace armada::io {

// Refuses (armada::BadInput, one line naming the problem) a record file that is not a file one
// may write: empty, a directory, in a directory that does not exist or cannot be written, the
// scenario `protected_path` itself, or an existing file that is not an MCAP record (so a slip in
// --out never replaces the user's notes or scenario).
void check_record_destination(const std::string& path, const std::string& protected_path);

// What McapWriter found of a record it continues.
struct McapContinued {
  bool continued = false;          // there was a .partial to go on with
  std::uint64_t messages = 0;      // whole in it, kept
  std::uint64_t last_log_time_ns = 0;
  std::uint64_t bytes_cut = 0;     // after its last whole chunk: the messages a kill lost with its buffer
};

class McapWriter {
 public:
  // Opens `path`.partial for writing; throws std::runtime_error naming the file if it cannot.
  // `path` itself is left alone until finish() (an earlier record there survives abandon()).
  // With `continue_partial`, a `path`.partial that a killed writer left is gone on with instead:
  // its whole records are kept (schemas, channels, chunks and their indexes), it is cut after
  // the last whole chunk, and the summary at finish() covers all of it; the schemas and channels
  // added again get their earlier ids. One that is not such a record is refused (BadInput).
  explicit McapWriter(const std::string& path, std::size_t chunk_bytes = 1u << 20, bool continue_partial = false);
  ~McapWriter();  // closes without finishing: the .partial file says the record is incomplete
  McapWriter(const McapWriter&) = delete;
  McapWriter& operator=(const McapWriter&) = delete;

  // A protobuf schema: the message's full name and a FileDescriptorSet of its file and every
  // file it imports. Returns its id (1, 2, …); the same descriptor twice gives the same id.
  std::uint16_t add_schema(const google::protobuf::Descriptor& descriptor);
  // A channel of protobuf messages of that schema on `topic`; returns its id (0, 1, …).
  std::uint16_t add_channel(std::uint16_t schema_id, const std::string& topic,
                            const std::map<std::string, std::string>& metadata = {});
  // One message; times in ns (log time: when it is to be shown, publish time: when it was made).
  void write(std::uint16_t channel_id, std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
             const google::protobuf::Message& message);
  // Writes the last chunk, the summary and the footer, and renames the file to its final name;
  // with whole = false it keeps the `.partial` name: a readable record of a run that did not
  // finish, named as that run's other files are (trajectory.csv.partial). Throws
  // std::runtime_error if any write failed.
  void finish(bool whole = true);
  // Closes and deletes `path`.partial: nothing was recorded worth keeping.
  void abandon();

  [[nodiscard]] std::uint64_t message_count() const { return message_count_; }
  [[nodiscard]] const McapContinued& continued() const { return continued_; }
  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  struct ChunkIndexEntry {
    std::uint64_t start_time = 0, end_time = 0, offset = 0, length = 0;
    std::map<std::uint16_t, std::uint64_t> message_index_offsets;
    std::uint64_t message_index_length = 0, size = 0;
  };

  void write_out(const std::string& bytes);  // to the file, updating the data CRC and offset
  void close_chunk();
  // Reads the .partial's whole records into this writer's state; returns where they end.
  std::uint64_t recover(const std::string& bytes);

  std::string path_;
  std::string partial_;
  int fd_ = -1;
  bool failed_ = false;
  bool finished_ = false;
  std::size_t chunk_bytes_;
  std::uint64_t offset_ = 0;         // bytes written so far
  std::uint32_t data_crc_ = 0;       // CRC-32 of everything written before Data End
  std::vector<std::string> schema_records_;   // kept for the summary
  std::vector<std::string> channel_records_;
  std::map<std::string, std::uint16_t> schema_ids_;  // by message full name
  std::uint16_t channel_count_ = 0;
  std::map<std::pair<std::uint16_t, std::string>, std::uint16_t> channel_ids_;  // by (schema, topic)
  McapContinued continued_;
  // The open chunk: its records, its time range and each channel's (log time, offset) pairs.
  std::string chunk_;
  std::uint64_t chunk_start_ = 0, chunk_end_ = 0;
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_index_;
  std::vector<ChunkIndexEntry> chunk_indexes_;
  std::map<std::uint16_t, std::uint32_t> sequence_;
  std::map<std::uint16_t, std::uint64_t> channel_message_counts_;
  std::uint64_t message_count_ = 0;
  std::uint64_t first_time_ = 0, last_time_ = 0;
};

}  // namespace armada::io
