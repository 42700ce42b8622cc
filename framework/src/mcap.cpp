#include "omniflow/mcap.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <boost/crc.hpp>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <fstream>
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

void parse_records(std::span<const std::uint8_t> records, std::uint64_t base, bool in_chunk,
                   Contents& out, bool& data_end);

void parse_one(std::uint8_t opcode, std::span<const std::uint8_t> body, std::uint64_t at,
               bool in_chunk, Contents& out, bool& data_end, std::span<const std::uint8_t> file) {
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
    case kChunk: {
      if (in_chunk) break;
      const auto start_time = c.get<std::uint64_t>();
      c.get<std::uint64_t>();
      const auto uncompressed_size = c.get<std::uint64_t>();
      const auto expected_crc = c.get<std::uint32_t>();
      const std::string compression = c.string();
      const auto stored = c.take(c.get<std::uint64_t>());
      if (!c.ok) {
        out.problems.push_back(fmt::format("chunk at byte {} is malformed: skipped", at));
        out.whole_until_ns = std::min(out.whole_until_ns, start_time);
        break;
      }
      if (!compression.empty() && compression != "zstd") {
        out.problems.push_back(
            fmt::format("chunk at byte {} is compressed with '{}', which this reader does not "
                        "support (only zstd): skipped",
                        at, compression));
        out.whole_until_ns = std::min(out.whole_until_ns, start_time);
        break;
      }
      std::span<const std::uint8_t> records = stored;
      std::vector<std::uint8_t> decompressed;
      if (compression == "zstd") {
        // The size comes from the file: it must agree with the zstd frame's own header, and
        // stay under 1 GiB (chunks are about 1 MiB), before anything is allocated for it.
        const bool plausible =
            uncompressed_size <= (std::uint64_t{1} << 30) &&
            ZSTD_getFrameContentSize(stored.data(), stored.size()) == uncompressed_size;
        std::size_t size = 0;
        if (plausible) {
          decompressed.resize(uncompressed_size);
          size = ZSTD_decompress(decompressed.data(), decompressed.size(), stored.data(),
                                 stored.size());
        }
        if (!plausible || ZSTD_isError(size) != 0U || size != uncompressed_size) {
          out.problems.push_back(fmt::format(
              "chunk at byte {} does not decompress (damaged): its messages are skipped", at));
          out.whole_until_ns = std::min(out.whole_until_ns, start_time);
          break;
        }
        records = decompressed;
      }
      out.compression = out.chunks == 0 || out.compression == compression ? compression : "mixed";
      if (records.size() != uncompressed_size ||
          (expected_crc != 0 && crc32(records) != expected_crc)) {
        out.problems.push_back(
            fmt::format("chunk at byte {} fails its CRC (damaged): its messages are skipped", at));
        out.whole_until_ns = std::min(out.whole_until_ns, start_time);
        break;
      }
      ++out.chunks;
      out.chunk_bytes_stored += stored.size();
      out.chunk_bytes_uncompressed += records.size();
      parse_records(records, 0, true, out, data_end);
      break;
    }
    case kDataEnd: {
      data_end = true;
      const auto expected = c.get<std::uint32_t>();
      if (expected != 0 && crc32(file.subspan(0, at)) != expected) {
        out.problems.push_back("the data section fails its CRC");
      }
      break;
    }
    default:
      break;  // records we do not use (and future ones) are skipped, as the spec asks
  }
}

void parse_records(std::span<const std::uint8_t> records, std::uint64_t base, bool in_chunk,
                   Contents& out, bool& data_end) {
  Cursor c{records};
  while (!data_end && c.at < records.size()) {
    const std::uint64_t at = base + c.at;
    const auto opcode = c.get<std::uint8_t>();
    const auto length = c.get<std::uint64_t>();
    const auto body = c.take(length);
    if (!c.ok) {
      out.problems.push_back(
          in_chunk ? "a chunk ends inside a record"
                   : fmt::format("the file ends inside a record at byte {} (cut short, as by a "
                                 "crash): everything before it was recovered",
                                 at));
      return;
    }
    parse_one(opcode, body, at, in_chunk, out, data_end,
              in_chunk ? std::span<const std::uint8_t>{} : records);
  }
}

}  // namespace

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
    throw std::runtime_error(fmt::format("{}: cannot open (permission denied?)", file.string()));
  }
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(stream)),
                                  std::istreambuf_iterator<char>());
  Contents out;
  out.file_bytes = bytes.size();
  if (bytes.size() < sizeof kMagic ||
      !std::equal(std::begin(kMagic), std::end(kMagic), bytes.begin())) {
    throw std::runtime_error(
        fmt::format("{}: not an MCAP file (no MCAP magic at the start)", file.string()));
  }
  bool data_end = false;
  const std::span<const std::uint8_t> all(bytes);
  // Records are parsed with offsets from the file's start, so CRC ranges are file ranges.
  Cursor c{all, sizeof kMagic};
  while (!data_end && c.at < all.size()) {
    const std::uint64_t at = c.at;
    const auto opcode = c.get<std::uint8_t>();
    const auto length = c.get<std::uint64_t>();
    const auto body = c.take(length);
    if (!c.ok) {
      out.problems.push_back(fmt::format(
          "the file ends inside a record at byte {} (cut short, as by a crash): everything "
          "before it was recovered",
          at));
      break;
    }
    parse_one(opcode, body, at, false, out, data_end, all);
  }
  if (!data_end && out.problems.empty()) {
    out.problems.push_back("the file ends without a Data End record (cut short between records)");
  }
  if (const auto recorder = out.metadata.find("omniflow.recorder");
      recorder != out.metadata.end() && recorder->second.count("first_drop_ns") != 0) {
    // The file's own metadata is input like any other: a bad value is a problem, not a throw.
    const std::string& text = recorder->second.at("first_drop_ns");
    std::uint64_t first_drop = 0;
    const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), first_drop);
    if (error != std::errc() || end != text.data() + text.size()) {
      out.problems.push_back(fmt::format(
          "the recorder's metadata 'first_drop_ns' is '{}', not a time in ns: treating the "
          "whole log as having gaps",
          text));
      first_drop = 0;
    }
    out.problems.push_back(fmt::format(
        "the recorder dropped {} messages from {:.6f} s on (its "
        "buffer was full): the streams have gaps from there",
        recorder->second.count("dropped_messages") != 0 ? recorder->second.at("dropped_messages")
                                                        : "some",
        static_cast<double>(first_drop) * 1e-9));
    out.whole_until_ns = std::min(out.whole_until_ns, first_drop);
  }
  if (!data_end) {
    // Cut short: the last instant may have been split between the last chunk and a lost one.
    std::uint64_t last = 0;
    for (const auto& m : out.messages)
      last = std::max(last, m.log_time_ns);
    out.whole_until_ns = std::min(out.whole_until_ns, last);
  }
  const bool tail_ok =
      bytes.size() >= 2 * sizeof kMagic &&
      std::equal(std::begin(kMagic), std::end(kMagic), bytes.end() - sizeof kMagic);
  if (data_end && !tail_ok) out.problems.push_back("the file has no summary or closing magic");
  out.complete = data_end && tail_ok && out.problems.empty();
  return out;
}

Writer::Compression parse_compression(const std::string& name) {
  if (name == "zstd") return Writer::Compression::kZstd;
  if (name == "none") return Writer::Compression::kNone;
  throw std::invalid_argument(
      fmt::format("unknown compression '{}' (choose 'zstd' or 'none')", name));
}

}  // namespace omniflow::mcap
