#include "omniflow/mcap.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <boost/crc.hpp>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <fstream>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>
#include <zstd.h>

namespace omniflow::mcap {
namespace {

constexpr std::uint8_t kMagic[] = {0x89, 'M', 'C', 'A', 'P', 0x30, '\r', '\n'};

enum Opcode : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kMetadata = 0x0C,
  kStatistics = 0x0B,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

/// Little-endian record building.
struct Bytes {
  std::vector<std::uint8_t> out;
  template <class T>
  void put(T value) {
    for (std::size_t i = 0; i < sizeof(T); ++i)
      out.push_back(static_cast<std::uint8_t>(static_cast<std::uint64_t>(value) >> (8 * i)));
  }
  void string(const std::string& text) {
    put(static_cast<std::uint32_t>(text.size()));
    out.insert(out.end(), text.begin(), text.end());
  }
  void raw(std::span<const std::uint8_t> bytes) {
    out.insert(out.end(), bytes.begin(), bytes.end());
  }
  /// map<string, string>: a uint32 byte length, then key and value strings.
  void string_map(const std::map<std::string, std::string>& values) {
    Bytes entries;
    for (const auto& [key, value] : values) {
      entries.string(key);
      entries.string(value);
    }
    put(static_cast<std::uint32_t>(entries.out.size()));
    raw(entries.out);
  }
};

/// Little-endian record parsing; every read is bounds-checked.
struct Cursor {
  std::span<const std::uint8_t> in;
  std::size_t at = 0;
  bool ok = true;
  template <class T>
  T get() {
    if (at + sizeof(T) > in.size()) {
      ok = false;
      return T{};
    }
    std::uint64_t value = 0;
    for (std::size_t i = 0; i < sizeof(T); ++i)
      value |= static_cast<std::uint64_t>(in[at + i]) << (8 * i);
    at += sizeof(T);
    return static_cast<T>(value);
  }
  std::span<const std::uint8_t> take(std::uint64_t size) {
    if (size > in.size() - std::min(at, in.size())) {
      ok = false;
      return {};
    }
    auto part = in.subspan(at, size);
    at += size;
    return part;
  }
  std::string string() {
    const auto part = take(get<std::uint32_t>());
    return {part.begin(), part.end()};
  }
  std::map<std::string, std::string> string_map() {
    Cursor entries{take(get<std::uint32_t>())};
    std::map<std::string, std::string> values;
    while (entries.ok && entries.at < entries.in.size()) {
      std::string key = entries.string();
      values[key] = entries.string();
    }
    ok = ok && entries.ok;
    return values;
  }
};

}  // namespace

std::uint32_t crc32(std::span<const std::uint8_t> bytes, std::uint32_t previous) {
  // Continue from a finished CRC: undo the final XOR, and give Boost its register in the
  // unreflected form it expects (it reflects the value it is reset to).
  std::uint32_t state = previous ^ 0xFFFFFFFFU;
  std::uint32_t unreflected = 0;
  for (int bit = 0; bit < 32; ++bit)
    unreflected |= ((state >> bit) & 1U) << (31 - bit);
  boost::crc_32_type crc;
  crc.reset(unreflected);
  crc.process_bytes(bytes.data(), bytes.size());
  return crc.checksum();
}

Writer::Writer(const std::filesystem::path& file, Options options)
    : path_(file), options_(std::move(options)) {
  fd_ = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) {
    throw std::runtime_error(
        fmt::format("{}: cannot create: {}", file.string(), std::strerror(errno)));
  }
  chunk_.reserve(options_.chunk_bytes + (64 << 10));
  write_raw(kMagic);
  Bytes header;
  header.string(options_.profile);
  header.string(options_.library);
  write_record(kHeader, header.out);
  if (!ok()) throw std::runtime_error(error_);
}

Writer::~Writer() {
  close();
}

void Writer::write_raw(std::span<const std::uint8_t> bytes) {
  if (!ok() || fd_ < 0) return;
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      error_ = fmt::format("{}: write failed at byte {}: {}", path_.string(), offset_ + done,
                           std::strerror(errno));
      return;
    }
    done += static_cast<std::size_t>(n);
  }
  data_crc_state_ = crc32(bytes, data_crc_state_);
  offset_ += bytes.size();
}

void Writer::write_record(std::uint8_t opcode, const std::vector<std::uint8_t>& body) {
  Bytes record;
  record.put(opcode);
  record.put(static_cast<std::uint64_t>(body.size()));
  record.raw(body);
  write_raw(record.out);
}

std::uint16_t Writer::add_schema(const std::string& name, const std::string& encoding,
                                 const std::string& data) {
  const auto id = static_cast<std::uint16_t>(schema_records_.size() + 1);  // 0 means "none"
  Bytes body;
  body.put(id);
  body.string(name);
  body.string(encoding);
  body.put(static_cast<std::uint32_t>(data.size()));
  body.out.insert(body.out.end(), data.begin(), data.end());
  schema_records_.push_back(body.out);
  // Outside any chunk, so a file cut short still describes its channels.
  write_record(kSchema, body.out);
  return id;
}

std::uint16_t Writer::add_channel(std::uint16_t schema_id, const std::string& topic,
                                  const std::string& message_encoding,
                                  const std::map<std::string, std::string>& metadata) {
  const auto id = static_cast<std::uint16_t>(channel_records_.size());
  Bytes body;
  body.put(id);
  body.put(schema_id);
  body.string(topic);
  body.string(message_encoding);
  body.string_map(metadata);
  channel_records_.push_back(body.out);
  write_record(kChannel, body.out);
  return id;
}

void Writer::add_metadata(const std::string& name,
                          const std::map<std::string, std::string>& values) {
  Bytes body;
  body.string(name);
  body.string_map(values);
  write_record(kMetadata, body.out);
}

void Writer::write_message(std::uint16_t channel_id, std::uint32_t sequence,
                           std::uint64_t log_time_ns, std::uint64_t publish_time_ns,
                           std::span<const std::uint8_t> data) {
  if (!ok()) return;
  if (!chunk_has_messages_) {
    chunk_start_ = chunk_end_ = log_time_ns;
    chunk_has_messages_ = true;
  }
  chunk_start_ = std::min(chunk_start_, log_time_ns);
  chunk_end_ = std::max(chunk_end_, log_time_ns);
  if (message_count_ == 0) first_time_ = log_time_ns;
  first_time_ = std::min(first_time_, log_time_ns);
  last_time_ = std::max(last_time_, log_time_ns);
  ++message_count_;
  ++chunk_message_count_;
  ++channel_counts_[channel_id];
  chunk_messages_[channel_id].emplace_back(log_time_ns, chunk_.size());
  Bytes head;
  head.put(kMessage);
  head.put(static_cast<std::uint64_t>(2 + 4 + 8 + 8 + data.size()));
  head.put(channel_id);
  head.put(sequence);
  head.put(log_time_ns);
  head.put(publish_time_ns);
  chunk_.insert(chunk_.end(), head.out.begin(), head.out.end());
  chunk_.insert(chunk_.end(), data.begin(), data.end());
  if (chunk_.size() >= options_.chunk_bytes) flush();
}

void Writer::flush() {
  if (!chunk_has_messages_ || !ok()) return;
  Bytes body;
  body.put(chunk_start_);
  body.put(chunk_end_);
  body.put(static_cast<std::uint64_t>(chunk_.size()));
  body.put(crc32(chunk_));
  std::span<const std::uint8_t> stored = chunk_;
  if (options_.compression == Compression::kZstd) {
    compressed_.resize(ZSTD_compressBound(chunk_.size()));
    const std::size_t size =
        ZSTD_compress(compressed_.data(), compressed_.size(), chunk_.data(), chunk_.size(), 3);
    if (ZSTD_isError(size) != 0U) {
      error_ =
          fmt::format("{}: zstd compression failed: {}", path_.string(), ZSTD_getErrorName(size));
      return;
    }
    stored = std::span<const std::uint8_t>(compressed_.data(), size);
    body.string("zstd");
  } else {
    body.string("");
  }
  body.put(static_cast<std::uint64_t>(stored.size()));
  body.raw(stored);
  const std::uint64_t at = offset_;
  write_record(kChunk, body.out);
  if (ok()) messages_written_ += chunk_message_count_;
  chunk_message_count_ = 0;
  ChunkIndex index{chunk_start_, chunk_end_, at, offset_ - at, stored.size(), chunk_.size(), {}, 0};
  // Message Index records, one per channel, right after their chunk: indexed readers need them.
  const std::uint64_t indexes_start = offset_;
  for (const auto& [channel, entries] : chunk_messages_) {
    Bytes record;
    record.put(channel);
    record.put(static_cast<std::uint32_t>(entries.size() * 16));
    for (const auto& [time, position] : entries) {
      record.put(time);
      record.put(position);
    }
    index.message_index_offsets[channel] = offset_;
    write_record(kMessageIndex, record.out);
  }
  index.message_index_length = offset_ - indexes_start;
  chunk_indexes_.push_back(std::move(index));
  chunk_messages_.clear();
  chunk_.clear();
  chunk_has_messages_ = false;
}

void Writer::close() {
  if (closed_ || fd_ < 0) return;
  closed_ = true;
  flush();
  Bytes data_end;
  data_end.put(data_crc_state_);
  write_record(kDataEnd, data_end.out);

  // Summary: schemas, channels, statistics, chunk indexes; then an offset per group.
  const std::uint64_t summary_start = offset_;
  data_crc_state_ = 0;  // from here on the running CRC is the summary CRC
  struct Group {
    std::uint8_t opcode;
    std::uint64_t start, length;
  };
  std::vector<Group> groups;
  auto group = [&](std::uint8_t opcode, const std::vector<std::vector<std::uint8_t>>& records) {
    if (records.empty()) return;
    const std::uint64_t start = offset_;
    for (const auto& r : records)
      write_record(opcode, r);
    groups.push_back({opcode, start, offset_ - start});
  };
  group(kSchema, schema_records_);
  group(kChannel, channel_records_);
  Bytes statistics;
  statistics.put(message_count_);
  statistics.put(static_cast<std::uint16_t>(schema_records_.size()));
  statistics.put(static_cast<std::uint32_t>(channel_records_.size()));
  statistics.put(std::uint32_t{0});  // attachments
  statistics.put(std::uint32_t{0});  // metadata
  statistics.put(static_cast<std::uint32_t>(chunk_indexes_.size()));
  statistics.put(first_time_);
  statistics.put(last_time_);
  Bytes counts;
  for (const auto& [channel, count] : channel_counts_) {
    counts.put(channel);
    counts.put(count);
  }
  statistics.put(static_cast<std::uint32_t>(counts.out.size()));
  statistics.raw(counts.out);
  group(kStatistics, {statistics.out});
  std::vector<std::vector<std::uint8_t>> indexes;
  for (const auto& c : chunk_indexes_) {
    Bytes index;
    index.put(c.start_time);
    index.put(c.end_time);
    index.put(c.offset);
    index.put(c.length);
    index.put(static_cast<std::uint32_t>(c.message_index_offsets.size() * 10));
    for (const auto& [channel, offset] : c.message_index_offsets) {
      index.put(channel);
      index.put(offset);
    }
    index.put(c.message_index_length);
    index.string(options_.compression == Compression::kZstd ? "zstd" : "");
    index.put(c.compressed_size);
    index.put(c.uncompressed_size);
    indexes.push_back(index.out);
  }
  group(kChunkIndex, indexes);
  const std::uint64_t summary_offset_start = offset_;
  for (const auto& g : groups) {
    Bytes offset;
    offset.put(g.opcode);
    offset.put(g.start);
    offset.put(g.length);
    write_record(kSummaryOffset, offset.out);
  }
  // The footer's CRC covers the summary up to and including summary_offset_start.
  Bytes footer_head;
  footer_head.put(kFooter);
  footer_head.put(std::uint64_t{20});
  footer_head.put(summary_start);
  footer_head.put(summary_offset_start);
  const std::uint32_t summary_crc = crc32(footer_head.out, data_crc_state_);
  write_raw(footer_head.out);
  Bytes crc;
  crc.put(summary_crc);
  write_raw(crc.out);
  write_raw(kMagic);
  if (::close(fd_) != 0 && ok()) {
    error_ = fmt::format("{}: close failed: {}", path_.string(), std::strerror(errno));
  }
  fd_ = -1;
}

namespace {

constexpr std::uint64_t kRecordHead = 1 + 8;         // opcode, then a uint64 body length
constexpr std::uint64_t kFooterRecord = 1 + 8 + 20;  // summary start, offset start, CRC
constexpr std::uint64_t kDataEndRecord = 1 + 8 + 4;

/// Opcodes a data section may hold: the spec's (0x01-0x0F) and private ones (0x80 and up).
/// 0x00 and the reserved 0x10-0x7F never occur in a sound file, so they mark damage.
bool known_opcode(std::uint8_t opcode) {
  return (opcode >= kHeader && opcode <= kDataEnd) || opcode >= 0x80;
}

std::uint64_t read_u64(std::span<const std::uint8_t> file, std::uint64_t at) {
  Cursor c{file, static_cast<std::size_t>(at)};
  return c.get<std::uint64_t>();
}

/// A chunk's fixed fields. `consistent` when they add up exactly to the record's length: a
/// record length or size field that a damaged byte changed never does.
struct ChunkHeader {
  std::uint64_t start_time = 0, end_time = 0, uncompressed_size = 0;
  std::uint32_t crc = 0;
  std::string compression;
  std::span<const std::uint8_t> stored;
  bool consistent = false;
};

ChunkHeader parse_chunk_header(std::span<const std::uint8_t> body) {
  Cursor c{body};
  ChunkHeader h;
  h.start_time = c.get<std::uint64_t>();
  h.end_time = c.get<std::uint64_t>();
  h.uncompressed_size = c.get<std::uint64_t>();
  h.crc = c.get<std::uint32_t>();
  h.compression = c.string();
  h.stored = c.take(c.get<std::uint64_t>());
  h.consistent = c.ok && c.at == body.size() && h.start_time <= h.end_time;
  return h;
}

/// The records other than chunks and Data End, which the walk handles itself.
void parse_one(std::uint8_t opcode, std::span<const std::uint8_t> body, Contents& out) {
  Cursor c{body};
  switch (opcode) {
    case kSchema: {
      Schema s;
      s.id = c.get<std::uint16_t>();
      s.name = c.string();
      s.encoding = c.string();
      const auto data = c.take(c.get<std::uint32_t>());
      s.data.assign(data.begin(), data.end());
      if (c.ok) out.schemas[s.id] = s;
      break;
    }
    case kChannel: {
      Channel ch;
      ch.id = c.get<std::uint16_t>();
      ch.schema_id = c.get<std::uint16_t>();
      ch.topic = c.string();
      ch.message_encoding = c.string();
      ch.metadata = c.string_map();
      if (c.ok) out.channels[ch.id] = ch;
      break;
    }
    case kMetadata: {
      const std::string name = c.string();
      auto values = c.string_map();
      if (c.ok) out.metadata[name] = std::move(values);
      break;
    }
    case kMessage: {
      Message m;
      m.channel_id = c.get<std::uint16_t>();
      m.sequence = c.get<std::uint32_t>();
      m.log_time_ns = c.get<std::uint64_t>();
      m.publish_time_ns = c.get<std::uint64_t>();
      if (!c.ok) break;
      m.data.assign(body.begin() + static_cast<std::ptrdiff_t>(c.at), body.end());
      out.messages.push_back(std::move(m));
      break;
    }
    default:
      break;  // records we do not use (and future ones) are skipped, as the spec asks
  }
}

void parse_records(std::span<const std::uint8_t> records, Contents& out) {
  Cursor c{records};
  while (c.at < records.size()) {
    const auto opcode = c.get<std::uint8_t>();
    const auto length = c.get<std::uint64_t>();
    const auto body = c.take(length);
    if (!c.ok) {
      // The chunk's CRC held, so it was written this way: a bug in its writer, not damage.
      out.problems.push_back("a chunk ends inside a record (its writer is at fault)");
      return;
    }
    if (opcode != kChunk) parse_one(opcode, body, out);
  }
}

/// Walks a file's data section, guided by its summary when the summary is intact, and
/// resynchronises after damage on the next chunk that is whole, so one bad byte costs one chunk.
class LogReader final {
 public:
  LogReader(std::span<const std::uint8_t> file, Contents& out)
      : file_(file), out_(out), data_limit_(file.size()) {}

  void read() {
    read_summary();
    walk();
    finish();
  }

 private:
  /// Footer and summary: checked by the summary CRC, then used as the index of chunk offsets.
  void read_summary() {
    const std::uint64_t size = file_.size();
    tail_magic_ = size >= 2 * sizeof kMagic + kFooterRecord &&
                  std::equal(std::begin(kMagic), std::end(kMagic), file_.end() - sizeof kMagic);
    if (!tail_magic_) return;
    const std::uint64_t footer_at = size - sizeof kMagic - kFooterRecord;
    if (file_[footer_at] != kFooter || read_u64(file_, footer_at + 1) != 20) {
      footer_problem_ = fmt::format("the footer at byte {} is damaged", footer_at);
      return;
    }
    const std::uint64_t summary_start = read_u64(file_, footer_at + 9);
    const std::uint64_t summary_offsets = read_u64(file_, footer_at + 17);
    Cursor crc_field{file_, static_cast<std::size_t>(footer_at + 25)};
    const auto summary_crc = crc_field.get<std::uint32_t>();
    if (summary_start == 0) {
      data_limit_ = footer_at;  // no summary: the footer follows the data section
      return;
    }
    if (summary_start < sizeof kMagic || summary_start > footer_at ||
        (summary_offsets != 0 &&
         (summary_offsets < summary_start || summary_offsets > footer_at))) {
      footer_problem_ =
          fmt::format("the footer is damaged: it places the summary at byte {} of a {}-byte file",
                      summary_start, size);
      return;
    }
    // The CRC covers the summary section and the footer up to its own CRC field.
    const auto covered = file_.subspan(summary_start, footer_at + 25 - summary_start);
    if (summary_crc != 0 && crc32(covered) != summary_crc) {
      footer_problem_ = "the summary section fails its CRC (damaged): its index is not used";
      return;
    }
    std::vector<std::uint64_t> chunks;
    Cursor c{file_.subspan(summary_start, footer_at - summary_start)};
    while (c.at < c.in.size()) {
      const auto opcode = c.get<std::uint8_t>();
      Cursor body{c.take(c.get<std::uint64_t>())};
      if (!c.ok) {
        footer_problem_ = "the summary section ends inside a record: its index is not used";
        return;
      }
      if (opcode == kChunkIndex) {
        body.get<std::uint64_t>();  // start and end time
        body.get<std::uint64_t>();
        const auto offset = body.get<std::uint64_t>();
        if (!body.ok || offset < sizeof kMagic || offset >= summary_start) {
          footer_problem_ = "the summary indexes a chunk outside the data section: not used";
          return;
        }
        chunks.push_back(offset);
      } else if (opcode == kStatistics) {
        summary_messages_ = body.get<std::uint64_t>();
        if (!body.ok) summary_messages_.reset();
      }
    }
    std::sort(chunks.begin(), chunks.end());
    indexed_chunks_ = std::move(chunks);
    indexed_ = true;
    data_limit_ = summary_start;
  }

  /// True when a whole, self-consistent chunk record starts at `at`: the resync target.
  bool chunk_starts_at(std::uint64_t at) const {
    if (file_[at] != kChunk || at + kRecordHead > data_limit_) return false;
    const std::uint64_t length = read_u64(file_, at + 1);
    if (length > data_limit_ - at - kRecordHead) return false;
    const ChunkHeader h = parse_chunk_header(file_.subspan(at + kRecordHead, length));
    return h.consistent && (h.compression.empty() || h.compression == "zstd") &&
           h.uncompressed_size <= (std::uint64_t{1} << 30);
  }

  bool data_end_starts_at(std::uint64_t at) const {
    return file_[at] == kDataEnd && at + kDataEndRecord <= data_limit_ &&
           read_u64(file_, at + 1) == 4 &&
           (at + kDataEndRecord == data_limit_ || known_opcode(file_[at + kDataEndRecord]));
  }

  /// The next place at or after `from` where the walk can go on: an indexed chunk when the
  /// index is intact, else the next byte where a whole chunk (or Data End) begins.
  std::optional<std::uint64_t> resync(std::uint64_t from) const {
    if (indexed_) {
      const auto next = std::lower_bound(indexed_chunks_.begin(), indexed_chunks_.end(), from);
      if (next != indexed_chunks_.end()) return *next;
      const std::uint64_t data_end = data_limit_ - kDataEndRecord;
      if (data_limit_ >= kDataEndRecord && data_end >= from && data_end_starts_at(data_end))
        return data_end;
      return std::nullopt;
    }
    for (std::uint64_t at = from; at + kRecordHead <= data_limit_; ++at) {
      if (chunk_starts_at(at) || data_end_starts_at(at)) return at;
    }
    return std::nullopt;
  }

  /// Data was lost from here on: the streams are whole only strictly before the last instant
  /// read so far (it may continue in what was lost).
  void open_gap() {
    if (gap_open_) return;
    gap_open_ = true;
    gap_from_ = last_time_;
    out_.whole_until_ns = std::min(out_.whole_until_ns, last_time_);
  }
  void close_gap(std::uint64_t next_time) {
    if (!gap_open_) return;
    out_.gaps.push_back({gap_from_, next_time});
    gap_open_ = false;
  }

  /// Damage at `at`: say what and where, and go on at the next readable record, if any.
  std::optional<std::uint64_t> skip_damage(std::uint64_t at, const std::string& cause) {
    open_gap();
    const auto next = resync(at + 1);
    if (next) {
      out_.problems.push_back(
          fmt::format("bytes {}..{} are damaged ({}): skipped to the next {} at byte {}", at, *next,
                      cause, file_[*next] == kChunk ? "chunk" : "Data End record", *next));
    } else {
      out_.problems.push_back(
          fmt::format("the record at byte {} is damaged ({}), and no whole chunk follows it: "
                      "everything before it was recovered",
                      at, cause));
    }
    return next;
  }

  /// A chunk whose fields are consistent: its messages, or a problem when it does not
  /// decompress or fails its CRC (its length is trusted, so the walk goes on after it).
  void read_chunk(std::uint64_t at, const ChunkHeader& h) {
    auto skipped = [&](const std::string& why) {
      out_.problems.push_back(fmt::format("chunk at byte {} {}", at, why));
      open_gap();
    };
    if (!h.compression.empty() && h.compression != "zstd") {
      skipped(fmt::format(
          "is compressed with '{}', which this reader does not support (only zstd): skipped",
          h.compression));
      return;
    }
    std::span<const std::uint8_t> records = h.stored;
    std::vector<std::uint8_t> decompressed;
    if (h.compression == "zstd") {
      // The size comes from the file: it must agree with the zstd frame's own header, and
      // stay under 1 GiB (chunks are about 1 MiB), before anything is allocated for it.
      const bool plausible =
          h.uncompressed_size <= (std::uint64_t{1} << 30) &&
          ZSTD_getFrameContentSize(h.stored.data(), h.stored.size()) == h.uncompressed_size;
      std::size_t size = 0;
      if (plausible) {
        decompressed.resize(h.uncompressed_size);
        size = ZSTD_decompress(decompressed.data(), decompressed.size(), h.stored.data(),
                               h.stored.size());
      }
      if (!plausible || ZSTD_isError(size) != 0U || size != h.uncompressed_size) {
        skipped("does not decompress (damaged): its messages are skipped");
        return;
      }
      records = decompressed;
    }
    if (records.size() != h.uncompressed_size || (h.crc != 0 && crc32(records) != h.crc)) {
      skipped("fails its CRC (damaged): its messages are skipped");
      return;
    }
    out_.compression =
        out_.chunks == 0 || out_.compression == h.compression ? h.compression : "mixed";
    ++out_.chunks;
    out_.chunk_bytes_stored += h.stored.size();
    out_.chunk_bytes_uncompressed += records.size();
    const std::size_t first = out_.messages.size();
    parse_records(records, out_);
    std::uint64_t earliest = UINT64_MAX;
    for (std::size_t i = first; i < out_.messages.size(); ++i) {
      earliest = std::min(earliest, out_.messages[i].log_time_ns);
      last_time_ = std::max(last_time_, out_.messages[i].log_time_ns);
    }
    if (earliest != UINT64_MAX) close_gap(earliest);
  }

  void walk() {
    std::uint64_t at = sizeof kMagic;
    while (!data_end_ && at < data_limit_) {
      if (at + kRecordHead > data_limit_) {
        cut_short(at);
        return;
      }
      const std::uint8_t opcode = file_[at];
      const std::uint64_t length = read_u64(file_, at + 1);
      const bool fits = length <= data_limit_ - at - kRecordHead;
      if (!known_opcode(opcode)) {
        const auto next = skip_damage(at, fmt::format("opcode 0x{:02x} is no MCAP record", opcode));
        if (!next) return;
        at = *next;
        continue;
      }
      if (!fits) {
        if (!indexed_ && !resync(at + 1)) {
          cut_short(at);
          return;
        }
        const auto next = skip_damage(at, "its length runs past the end of the data");
        if (!next) return;
        at = *next;
        continue;
      }
      const std::uint64_t end = at + kRecordHead + length;
      if (indexed_) {
        // A record that swallows an indexed chunk has a damaged length.
        const auto next = std::upper_bound(indexed_chunks_.begin(), indexed_chunks_.end(), at);
        if (next != indexed_chunks_.end() && *next < end) {
          open_gap();
          out_.problems.push_back(fmt::format(
              "the record at byte {} is damaged (its length runs over the chunk at byte {}): "
              "skipped to that chunk",
              at, *next));
          at = *next;
          continue;
        }
      }
      const auto body = file_.subspan(at + kRecordHead, length);
      if (opcode == kChunk) {
        const ChunkHeader header = parse_chunk_header(body);
        if (!header.consistent) {
          const auto next = skip_damage(at, "a chunk whose sizes do not add up");
          if (!next) return;
          at = *next;
          continue;
        }
        read_chunk(at, header);
      } else if (opcode == kDataEnd) {
        data_end_ = true;
        Cursor c{body};
        const auto expected = c.get<std::uint32_t>();
        if (expected != 0 && crc32(file_.subspan(0, at)) != expected)
          out_.problems.push_back("the data section fails its CRC");
      } else {
        parse_one(opcode, body, out_);
      }
      at = end;
    }
    if (!data_end_ && out_.problems.empty())
      out_.problems.push_back(
          "the file ends without a Data End record (cut short between records)");
  }

  void cut_short(std::uint64_t at) {
    out_.problems.push_back(fmt::format(
        "the file ends inside a record at byte {} (cut short, as by a crash): everything "
        "before it was recovered",
        at));
  }

  void finish() {
    if (!data_end_) {
      // Cut short: the last instant may have been split between the last chunk and a lost one.
      open_gap();
    }
    if (gap_open_) out_.gaps.push_back({gap_from_, UINT64_MAX});
    read_recorder_metadata();
    read_repair_metadata();
    if (!footer_problem_.empty()) out_.problems.push_back(footer_problem_);
    if (data_end_ && !tail_magic_)
      out_.problems.push_back("the file has no summary or closing magic");
    if (summary_messages_ && *summary_messages_ != out_.messages.size()) {
      out_.problems.push_back(fmt::format("the summary counts {} messages; {} were recovered",
                                          *summary_messages_, out_.messages.size()));
    }
    std::sort(out_.gaps.begin(), out_.gaps.end(),
              [](const Gap& a, const Gap& b) { return a.from_ns < b.from_ns; });
    out_.indexed = indexed_;
    out_.complete = data_end_ && tail_magic_ && out_.problems.empty();
  }

  void read_recorder_metadata() {
    const auto recorder = out_.metadata.find("omniflow.recorder");
    if (recorder == out_.metadata.end() || recorder->second.count("first_drop_ns") == 0) return;
    // The file's own metadata is input like any other: a bad value is a problem, not a throw.
    const std::string& text = recorder->second.at("first_drop_ns");
    std::uint64_t first_drop = 0;
    const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), first_drop);
    if (error != std::errc() || end != text.data() + text.size()) {
      out_.problems.push_back(fmt::format(
          "the recorder's metadata 'first_drop_ns' is '{}', not a time in ns: treating the "
          "whole log as having gaps",
          text));
      first_drop = 0;
    }
    out_.problems.push_back(fmt::format(
        "the recorder dropped {} messages from {:.6f} s on (its "
        "buffer was full): the streams have gaps from there",
        recorder->second.count("dropped_messages") != 0 ? recorder->second.at("dropped_messages")
                                                        : "some",
        static_cast<double>(first_drop) * 1e-9));
    out_.whole_until_ns = std::min(out_.whole_until_ns, first_drop);
    out_.gaps.push_back({first_drop, UINT64_MAX});  // drops are scattered from there on
  }

  /// A repaired file is complete as a file, but says which intervals its source had lost.
  void read_repair_metadata() {
    const auto repair = out_.metadata.find(std::string(kRepairMetadata));
    if (repair == out_.metadata.end()) return;
    const auto gaps = repair->second.find("gaps_ns");
    if (gaps == repair->second.end()) return;
    const auto parsed = parse_gaps(gaps->second);
    if (!parsed) {
      out_.problems.push_back(fmt::format(
          "the repair metadata 'gaps_ns' is '{}', not a list of FROM-TO times in ns: treating "
          "the whole log as having gaps",
          gaps->second));
      out_.whole_until_ns = 0;
      return;
    }
    for (const Gap& gap : *parsed) {
      out_.gaps.push_back(gap);
      out_.whole_until_ns = std::min(out_.whole_until_ns, gap.from_ns);
    }
  }

  std::span<const std::uint8_t> file_;
  Contents& out_;
  std::uint64_t data_limit_;  ///< The summary's start when the index is used, else the file end.
  bool tail_magic_ = false;
  std::string footer_problem_;
  bool indexed_ = false;
  std::vector<std::uint64_t> indexed_chunks_;  ///< Sorted chunk offsets from the summary.
  std::optional<std::uint64_t> summary_messages_;
  bool data_end_ = false;
  std::uint64_t last_time_ = 0;  ///< The latest log time read so far.
  bool gap_open_ = false;
  std::uint64_t gap_from_ = 0;
};

}  // namespace

std::string format_gaps(const std::vector<Gap>& gaps) {
  std::string text;
  for (const Gap& gap : gaps) {
    if (!text.empty()) text += ',';
    text += gap.to_ns == UINT64_MAX ? fmt::format("{}-", gap.from_ns)
                                    : fmt::format("{}-{}", gap.from_ns, gap.to_ns);
  }
  return text;
}

std::optional<std::vector<Gap>> parse_gaps(std::string_view text) {
  std::vector<Gap> gaps;
  while (!text.empty()) {
    const auto comma = text.find(',');
    const std::string_view item = text.substr(0, comma);
    text = comma == std::string_view::npos ? std::string_view{} : text.substr(comma + 1);
    if (comma != std::string_view::npos && text.empty()) return std::nullopt;  // "A-B,"
    const auto dash = item.find('-');
    if (dash == std::string_view::npos) return std::nullopt;
    Gap gap;
    auto number = [](std::string_view digits, std::uint64_t& value) {
      const auto [end, error] =
          std::from_chars(digits.data(), digits.data() + digits.size(), value);
      return error == std::errc() && end == digits.data() + digits.size();
    };
    if (!number(item.substr(0, dash), gap.from_ns)) return std::nullopt;
    const std::string_view to = item.substr(dash + 1);
    if (!to.empty() && !number(to, gap.to_ns)) return std::nullopt;
    if (gap.to_ns < gap.from_ns) return std::nullopt;
    gaps.push_back(gap);
  }
  return gaps;
}

Contents read(const std::filesystem::path& file) {
  std::error_code ec;
  const auto status = std::filesystem::status(file, ec);
  if (!std::filesystem::exists(status)) {
    throw std::runtime_error(fmt::format("{}: no such file", file.string()));
  }
  if (!std::filesystem::is_regular_file(status)) {
    throw std::runtime_error(
        fmt::format("{}: is {}, not an MCAP file", file.string(),
                    std::filesystem::is_directory(status) ? "a directory" : "not a regular file"));
  }
  std::ifstream stream(file, std::ios::binary);
  if (!stream) {
    throw std::runtime_error(
        fmt::format("{}: cannot open: {}", file.string(), std::strerror(errno)));
  }
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(stream)),
                                  std::istreambuf_iterator<char>());
  return read_bytes(bytes, file.string());
}

Contents read_bytes(std::span<const std::uint8_t> bytes, const std::string& name) {
  if (bytes.size() < sizeof kMagic ||
      !std::equal(std::begin(kMagic), std::end(kMagic), bytes.begin())) {
    throw std::runtime_error(
        fmt::format("{}: not an MCAP file ({})", name,
                    bytes.empty() ? "it is empty" : "no MCAP magic at the start"));
  }
  Contents out;
  out.file_bytes = bytes.size();
  LogReader(bytes, out).read();
  return out;
}

std::map<std::uint16_t, std::uint16_t> copy_channels(const Contents& from, Writer& to) {
  std::map<std::uint16_t, std::uint16_t> schemas, channels;
  for (const auto& [id, schema] : from.schemas)
    schemas[id] = to.add_schema(schema.name, schema.encoding, schema.data);
  for (const auto& [id, channel] : from.channels) {
    channels[id] = to.add_channel(schemas[channel.schema_id], channel.topic,
                                  channel.message_encoding, channel.metadata);
  }
  return channels;
}

Writer::Compression parse_compression(const std::string& name) {
  if (name == "zstd") return Writer::Compression::kZstd;
  if (name == "none") return Writer::Compression::kNone;
  throw std::invalid_argument(
      fmt::format("unknown compression '{}' (choose 'zstd' or 'none')", name));
}

}  // namespace omniflow::mcap
