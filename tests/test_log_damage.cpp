// Damaged logs: one bad byte anywhere costs at most the chunk it falls in, whether the summary's
// index can guide the reader or not; the footer and summary are checked; `log repair` keeps
// every whole chunk and marks what was lost.
#include <algorithm>
#include <cstdint>
#include <fstream>
#include <map>
#include <random>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/mcap.hpp"

namespace {
using omniflow::mcap::Writer;
using omniflow::testing::run_cli;

constexpr int kMessages = 600;

/// A payload that tells its message apart from every other: the reader may only ever return
/// the bytes that were written.
std::vector<std::uint8_t> payload(std::uint32_t sequence) {
  std::vector<std::uint8_t> data(96);
  for (std::size_t i = 0; i < data.size(); ++i)
    data[i] = static_cast<std::uint8_t>((sequence * 131 + i * 7) & 0xFF);
  return data;
}

struct Log {
  std::vector<std::uint8_t> bytes;
  std::vector<std::uint64_t> chunk_offsets;  ///< From our own walk of the top-level records.
  std::map<std::uint64_t, int> messages_in_chunk;
};

std::uint64_t u64_at(const std::vector<std::uint8_t>& bytes, std::uint64_t at) {
  std::uint64_t value = 0;
  for (int i = 0; i < 8; ++i)
    value |= static_cast<std::uint64_t>(bytes[at + i]) << (8 * i);
  return value;
}

std::vector<std::uint8_t> read_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write_file(const std::filesystem::path& file, const std::vector<std::uint8_t>& bytes) {
  std::ofstream(file, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
}

/// 600 messages on two channels in 4 KiB chunks: about 15 chunks, each with its message index.
Log make_log(const std::filesystem::path& file, Writer::Compression compression) {
  {
    Writer::Options options;
    options.chunk_bytes = 4096;
    options.compression = compression;
    Writer writer(file, options);
    const auto schema = writer.add_schema("test::Bytes", "omgidl", "module test {};");
    const auto a = writer.add_channel(schema, "a", "cdr", {});
    const auto b = writer.add_channel(schema, "b", "cdr", {});
    for (std::uint32_t i = 0; i < kMessages; ++i) {
      writer.write_message(i % 3 == 0 ? b : a, i, std::uint64_t{i} * 10'000'000, 0, payload(i));
    }
    writer.close();
    REQUIRE(writer.ok());
  }
  Log log;
  log.bytes = read_file(file);
  std::uint64_t at = 8;
  while (at + 9 <= log.bytes.size() && log.bytes[at] != 0x0F) {  // up to Data End
    if (log.bytes[at] == 0x06) log.chunk_offsets.push_back(at);
    at += 9 + u64_at(log.bytes, at + 1);
  }
  const auto whole = omniflow::mcap::read(file);
  REQUIRE(whole.complete);
  REQUIRE(whole.indexed);
  REQUIRE(whole.messages.size() == kMessages);
  REQUIRE(whole.chunks == log.chunk_offsets.size());
  REQUIRE(log.chunk_offsets.size() >= 10);
  return log;
}

/// Every message read is one that was written, unchanged; returns how many were read.
std::size_t check_messages(const omniflow::mcap::Contents& contents) {
  for (const auto& m : contents.messages) {
    INFO("message " << m.sequence);
    REQUIRE(m.sequence < kMessages);
    REQUIRE(m.log_time_ns == std::uint64_t{m.sequence} * 10'000'000);
    REQUIRE(m.data == payload(m.sequence));
  }
  return contents.messages.size();
}

/// Removes the summary, the footer and the closing magic: what a crash leaves after Data End.
std::vector<std::uint8_t> without_summary(const std::vector<std::uint8_t>& bytes) {
  std::uint64_t at = 8;
  while (bytes[at] != 0x0F)
    at += 9 + u64_at(bytes, at + 1);
  return {bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(at + 13)};
}

omniflow::mcap::Contents read_damaged(const std::filesystem::path& dir,
                                      const std::vector<std::uint8_t>& bytes) {
  const auto file = dir / "damaged.mcap";
  write_file(file, bytes);
  return omniflow::mcap::read(file);
}

}  // namespace

TEST_CASE("a damaged chunk header costs that chunk only, with the summary's index or without") {
  const auto dir = omniflow::testing::make_temp_dir("chunk-header");
  for (const auto compression : {Writer::Compression::kZstd, Writer::Compression::kNone}) {
    const Log log = make_log(dir / "whole.mcap", compression);
    const std::size_t chunks = log.chunk_offsets.size();
    const std::uint64_t middle = log.chunk_offsets[chunks / 2];
    for (const bool indexed : {true, false}) {
      INFO((compression == Writer::Compression::kZstd ? "zstd" : "uncompressed")
           << (indexed ? ", with the summary" : ", no summary"));
      const auto base = indexed ? log.bytes : without_summary(log.bytes);
      // A bit flipped in the record length, making it longer and making it shorter.
      for (const int bit : {0, 3, 12, 40}) {
        INFO("length bit " << bit);
        auto bytes = base;
        bytes[middle + 1 + bit / 8] ^= static_cast<std::uint8_t>(1U << (bit % 8));
        const auto contents = read_damaged(dir, bytes);
        CHECK(contents.indexed == indexed);
        CHECK_FALSE(contents.complete);
        CHECK(contents.chunks == chunks - 1);
        const std::size_t read = check_messages(contents);
        CHECK(read < kMessages);
        CHECK(read > kMessages * 8 / 10);
        REQUIRE(contents.gaps.size() == 1);
        CHECK(contents.gaps[0].to_ns != UINT64_MAX);  // the chunks after it were kept
        CHECK(contents.whole_until_ns == contents.gaps[0].from_ns);
      }
      // The first chunk's header zeroed: every later chunk is kept.
      auto zeroed = base;
      std::fill_n(zeroed.begin() + static_cast<std::ptrdiff_t>(log.chunk_offsets[0]), 9, 0);
      const auto contents = read_damaged(dir, zeroed);
      CHECK(contents.chunks == chunks - 1);
      check_messages(contents);
      REQUIRE(!contents.problems.empty());
      CHECK_THAT(contents.problems[0], Catch::Contains("opcode 0x00 is no MCAP record"));
      CHECK(contents.whole_until_ns == 0);  // nothing before the loss: replay has nothing whole
    }
  }
}

TEST_CASE("one damaged byte anywhere loses at most one chunk and never a wrong byte") {
  const auto dir = omniflow::testing::make_temp_dir("random-byte");
  const Log log = make_log(dir / "whole.mcap", Writer::Compression::kZstd);
  const std::size_t chunks = log.chunk_offsets.size();
  std::mt19937_64 random(20261217);
  for (const bool indexed : {true, false}) {
    const auto base = indexed ? log.bytes : without_summary(log.bytes);
    std::uniform_int_distribution<std::size_t> where(0, base.size() - 1);
    std::uniform_int_distribution<int> value(1, 255);
    for (int trial = 0; trial < 150; ++trial) {
      auto bytes = base;
      const std::size_t at = where(random);
      bytes[at] = static_cast<std::uint8_t>(bytes[at] ^ value(random));
      INFO((indexed ? "with summary" : "no summary") << ", byte " << at);
      omniflow::mcap::Contents contents;
      try {
        contents = read_damaged(dir, bytes);
      } catch (const std::runtime_error& e) {
        CHECK(at < 8);  // only a damaged magic makes the file not MCAP at all
        continue;
      }
      check_messages(contents);
      // A damaged schema, channel or metadata record costs no chunk; only a chunk's own bytes do.
      CHECK(contents.chunks + 1 >= chunks);
      if (contents.chunks < chunks) {
        CHECK_FALSE(contents.complete);
        CHECK_FALSE(contents.gaps.empty());
      }
      if (contents.complete) CHECK(contents.messages.size() == kMessages);
    }
  }
}

TEST_CASE("a damaged footer or summary is reported, and every message is still read") {
  const auto dir = omniflow::testing::make_temp_dir("footer");
  const Log log = make_log(dir / "whole.mcap", Writer::Compression::kZstd);
  const std::size_t footer = log.bytes.size() - 8 - 29;
  const std::size_t summary_start = u64_at(log.bytes, footer + 9);

  auto summary = log.bytes;
  summary[(summary_start + footer) / 2] ^= 0x10;  // inside the summary section
  auto contents = read_damaged(dir, summary);
  CHECK_FALSE(contents.complete);
  CHECK_FALSE(contents.indexed);
  CHECK(contents.messages.size() == kMessages);
  bool said = false;
  for (const auto& p : contents.problems)
    said = said || p.find("the summary section fails its CRC") != std::string::npos;
  CHECK(said);
  std::string out;
  write_file(dir / "summary.mcap", summary);
  CHECK(run_cli("log info " + (dir / "summary.mcap").string(), out) == 5);
  CHECK_THAT(out, Catch::Contains("INCOMPLETE"));

  auto footer_bytes = log.bytes;
  footer_bytes[footer] = 0x07;  // no longer a Footer opcode
  contents = read_damaged(dir, footer_bytes);
  CHECK_FALSE(contents.complete);
  CHECK(contents.messages.size() == kMessages);
  REQUIRE(!contents.problems.empty());
  CHECK_THAT(contents.problems.back(), Catch::Contains("the footer at byte"));

  auto pointer = log.bytes;
  pointer[footer + 9 + 5] ^= 0x01;  // the summary start points far outside the file
  contents = read_damaged(dir, pointer);
  CHECK_FALSE(contents.complete);
  CHECK(contents.messages.size() == kMessages);
}

TEST_CASE("log repair keeps every whole chunk, after the damage too, and marks the gap") {
  const auto dir = omniflow::testing::make_temp_dir("repair");
  const Log log = make_log(dir / "whole.mcap", Writer::Compression::kZstd);
  auto bytes = log.bytes;
  const std::uint64_t middle = log.chunk_offsets[log.chunk_offsets.size() / 2];
  bytes[middle + 80] ^= 0x5A;  // inside the chunk's compressed records
  write_file(dir / "damaged.mcap", bytes);
  const auto damaged = omniflow::mcap::read(dir / "damaged.mcap");
  REQUIRE(damaged.gaps.size() == 1);

  std::string out;
  REQUIRE(run_cli(fmt::format("log repair {} {}", (dir / "damaged.mcap").string(),
                              (dir / "repaired.mcap").string()),
                  out) == 0);
  CHECK_THAT(out, Catch::Contains(fmt::format("repaired: {} messages", damaged.messages.size())));
  CHECK_THAT(out, Catch::Contains("lost: from"));
  const auto repaired = omniflow::mcap::read(dir / "repaired.mcap");
  CHECK(repaired.complete);  // a sound file, which indexed readers accept
  CHECK(repaired.messages.size() == damaged.messages.size());
  check_messages(repaired);
  REQUIRE(repaired.gaps.size() == 1);
  CHECK(repaired.gaps[0].from_ns == damaged.gaps[0].from_ns);
  CHECK(repaired.gaps[0].to_ns == damaged.gaps[0].to_ns);
  CHECK(repaired.whole_until_ns == damaged.whole_until_ns);  // replay still stops before it
  CHECK(run_cli("log info " + (dir / "repaired.mcap").string(), out) == 0);
  CHECK_THAT(out, Catch::Contains("gap:       messages lost from"));

  // Repairing the repaired file changes nothing that matters.
  REQUIRE(run_cli(fmt::format("log repair {} {}", (dir / "repaired.mcap").string(),
                              (dir / "again.mcap").string()),
                  out) == 0);
  const auto again = omniflow::mcap::read(dir / "again.mcap");
  CHECK(again.messages.size() == repaired.messages.size());
  REQUIRE(again.gaps.size() == 1);
  CHECK(again.gaps[0].from_ns == repaired.gaps[0].from_ns);

  // A whole file is copied as it is.
  REQUIRE(run_cli(fmt::format("log repair {} {}", (dir / "whole.mcap").string(),
                              (dir / "copy.mcap").string()),
                  out) == 0);
  CHECK_THAT(out, Catch::Contains("the input was already complete"));
}

TEST_CASE("gap lists round-trip, and bad ones are refused") {
  using omniflow::mcap::Gap;
  const std::vector<Gap> gaps = {{10, 20}, {30, UINT64_MAX}};
  const std::string text = omniflow::mcap::format_gaps(gaps);
  CHECK(text == "10-20,30-");
  const auto back = omniflow::mcap::parse_gaps(text);
  REQUIRE(back);
  REQUIRE(back->size() == 2);
  CHECK((*back)[1].to_ns == UINT64_MAX);
  for (const char* bad : {"10", "a-b", "20-10", "10-20,", "-5", "1-2-3"})
    CHECK_FALSE(omniflow::mcap::parse_gaps(bad));
}

TEST_CASE("what is not a log exits 2 with the file and the cause") {
  const auto dir = omniflow::testing::make_temp_dir("not-a-log");
  std::string out;
  write_file(dir / "empty.mcap", {});
  CHECK(run_cli("log info " + (dir / "empty.mcap").string(), out) == 2);
  CHECK_THAT(out, Catch::Contains("empty.mcap: not an MCAP file (it is empty)"));
  write_file(dir / "text.mcap", {'h', 'e', 'l', 'l', 'o', ' ', 'l', 'o', 'g', '\n'});
  CHECK(run_cli("log export " + (dir / "text.mcap").string() + " --channel a", out) == 2);
  CHECK_THAT(out, Catch::Contains("text.mcap: not an MCAP file (no MCAP magic at the start)"));
  CHECK(run_cli("log repair " + dir.string() + " " + (dir / "out.mcap").string(), out) == 2);
  CHECK_THAT(out, Catch::Contains("is a directory, not an MCAP file"));
}
