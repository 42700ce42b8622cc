// MCAP files (https://mcap.dev/spec): what `omniflow run --record` writes and `omniflow log`
// and replay read. Only what omniflow needs: chunks (zstd-compressed or not) with CRCs, schemas
// and channels
// up front (so a file cut short still names its channels), and a summary section (schemas,
// channels, statistics, chunk indexes) at the end, so standard tools seek in it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace omniflow::mcap {

/// Writes one MCAP file with plain POSIX writes: a finished chunk is in the kernel's hands
/// before the next begins, so a process killed at any point leaves every finished chunk
/// readable. Not thread-safe: the recorder calls it from its one writer thread.
class Writer final {
 public:
  enum class Compression { kNone, kZstd };
  struct Options {
    std::size_t chunk_bytes = 1 << 20;  ///< A chunk is closed once its records exceed this.
    /// zstd (level 3) stores the navigation tour's records in 2.4x less space and, writing
    /// less, records it faster. The CRC stays that of the uncompressed records, as MCAP says.
    Compression compression = Compression::kZstd;
    std::string profile;  ///< Header profile ("" : none).
    std::string library = "omniflow";
  };

  /// Creates (or truncates) the file. Throws std::runtime_error naming it and the cause.
  Writer(const std::filesystem::path& file, Options options);
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  std::uint16_t add_schema(const std::string& name, const std::string& encoding,
                           const std::string& data);
  std::uint16_t add_channel(std::uint16_t schema_id, const std::string& topic,
                            const std::string& message_encoding,
                            const std::map<std::string, std::string>& metadata);
  /// A Metadata record (name and key-value pairs), in the data section.
  void add_metadata(const std::string& name, const std::map<std::string, std::string>& values);
  void write_message(std::uint16_t channel_id, std::uint32_t sequence, std::uint64_t log_time_ns,
                     std::uint64_t publish_time_ns, std::span<const std::uint8_t> data);
  /// Closes the open chunk (if any) and hands it to the kernel.
  void flush();
  /// Writes the last chunk, Data End, the summary, the footer and the magic. Idempotent.
  void close();

  /// False once a write failed (disk full, I/O error); the reason is in error(). Later calls
  /// write nothing.
  bool ok() const { return error_.empty(); }
  const std::string& error() const { return error_; }
  std::uint64_t bytes_written() const { return offset_; }
  /// Messages in chunks that reached the file: after a failed write, fewer than were given.
  std::uint64_t messages_written() const { return messages_written_; }

 private:
  struct ChunkIndex {
    std::uint64_t start_time, end_time, offset, length, compressed_size, uncompressed_size;
    std::map<std::uint16_t, std::uint64_t> message_index_offsets;
    std::uint64_t message_index_length;
  };
  void write_raw(std::span<const std::uint8_t> bytes);
  void write_record(std::uint8_t opcode, const std::vector<std::uint8_t>& body);

  std::filesystem::path path_;
  Options options_;
  int fd_ = -1;
  std::uint64_t offset_ = 0;
  std::uint32_t data_crc_state_ = 0;  ///< Running CRC-32 of everything written so far.
  bool closed_ = false;
  std::string error_;
  std::vector<std::vector<std::uint8_t>> schema_records_;
  std::vector<std::vector<std::uint8_t>> channel_records_;
  std::vector<std::uint8_t> chunk_;       ///< Records of the open chunk.
  std::vector<std::uint8_t> compressed_;  ///< Reused output buffer for zstd.
  /// Per channel, (log time, offset in chunk_) of each message: the chunk's Message Index.
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_messages_;
  std::uint64_t chunk_start_ = 0, chunk_end_ = 0;
  bool chunk_has_messages_ = false;
  std::vector<ChunkIndex> chunk_indexes_;
  std::map<std::uint16_t, std::uint64_t> channel_counts_;
  std::uint64_t message_count_ = 0, first_time_ = 0, last_time_ = 0;
  std::uint64_t chunk_message_count_ = 0, messages_written_ = 0;
};

struct Schema {
  std::uint16_t id = 0;
  std::string name, encoding, data;
};
struct Channel {
  std::uint16_t id = 0;
  std::uint16_t schema_id = 0;
  std::string topic, message_encoding;
  std::map<std::string, std::string> metadata;
};
struct Message {
  std::uint16_t channel_id = 0;
  std::uint32_t sequence = 0;
  std::uint64_t log_time_ns = 0;
  std::uint64_t publish_time_ns = 0;
  std::vector<std::uint8_t> data;
};

/// An interval of log time whose messages were lost (a damaged chunk, a cut, a repaired file's
/// source): from the last instant read before the loss to the first one read after it, both
/// possibly partial. `to_ns` is UINT64_MAX when nothing was read after the loss.
struct Gap {
  std::uint64_t from_ns = 0;
  std::uint64_t to_ns = UINT64_MAX;
};

/// Metadata record that `omniflow log repair` adds: key `gaps_ns`, in format_gaps' form.
inline constexpr std::string_view kRepairMetadata = "omniflow.repair";

/// Everything readable in a file. A file cut short (a crash) or with a damaged chunk still
/// yields every complete chunk; `problems` says what was lost and where.
struct Contents {
  std::map<std::uint16_t, Schema> schemas;
  std::map<std::uint16_t, Channel> channels;
  std::vector<Message> messages;                                       ///< In file order.
  std::map<std::string, std::map<std::string, std::string>> metadata;  ///< By record name.
  std::uint64_t chunks = 0;
  std::uint64_t file_bytes = 0;
  std::uint64_t chunk_bytes_stored = 0;        ///< Records of readable chunks, as stored.
  std::uint64_t chunk_bytes_uncompressed = 0;  ///< The same records, uncompressed.
  std::string compression;                     ///< Of the chunks: "", "zstd", or "mixed".
  bool complete = false;  ///< Data End, footer and magic were found and every CRC held.
  /// When data was lost (a cut, a damaged chunk): the log time from which the streams may have
  /// gaps. Everything strictly before it is whole. UINT64_MAX when nothing was lost.
  std::uint64_t whole_until_ns = UINT64_MAX;
  std::vector<Gap> gaps;  ///< In log order; a repaired file's come from its metadata.
  bool indexed = false;   ///< The summary's chunk index was intact (CRC) and guided the walk.
  std::vector<std::string> problems;
};

/// Reads the data section record by record, holding the whole file in memory (a 300 s tour
/// with every channel is about 200 MB). Throws std::runtime_error (naming the file) only
/// when nothing can be recovered: no such file, or not an MCAP file.
///
/// Damage costs only the chunks it touches. When the footer and the summary are intact (the
/// summary CRC holds), the summary's chunk index says where every chunk starts, so a record
/// whose length was damaged is skipped to the next indexed chunk. Without an intact summary (a
/// file cut short, a damaged footer), the walk resynchronises on the next byte where a whole
/// chunk begins: its fixed fields must add up to its record length, and its CRC must hold.
Contents read(const std::filesystem::path& file);

/// The same from bytes in memory; `name` stands for the file in messages (fuzzing, tests).
Contents read_bytes(std::span<const std::uint8_t> bytes, const std::string& name);

/// "FROM-TO,FROM-TO" in ns ("FROM-" when open-ended), and back; nullopt for bad text.
std::string format_gaps(const std::vector<Gap>& gaps);
std::optional<std::vector<Gap>> parse_gaps(std::string_view text);

/// Adds every schema and channel of `from` to `to`; returns the new id of each old channel id.
/// For tools that rewrite a log (`log repair`, the fuzzing seeds, tests).
std::map<std::uint16_t, std::uint16_t> copy_channels(const Contents& from, Writer& to);

/// "none" or "zstd"; throws std::invalid_argument naming the choices for anything else.
Writer::Compression parse_compression(const std::string& name);

/// CRC-32 (IEEE 802.3, as MCAP and zlib use it).
std::uint32_t crc32(std::span<const std::uint8_t> bytes, std::uint32_t previous = 0);

}  // namespace omniflow::mcap
