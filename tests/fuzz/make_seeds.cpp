// Writes the seed corpora that are derived from a recorded log: small MCAP files (zstd and
// uncompressed, several chunks each, one cut short) and single CDR messages of every recorded
// channel. Usage: omniflow_fuzz_seeds LOG OUT_DIR   (writes OUT_DIR/mcap and OUT_DIR/cdr)
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <stdexcept>

#include <fmt/format.h>

#include "omniflow/mcap.hpp"

namespace {
void write_file(const std::filesystem::path& file, std::span<const std::uint8_t> bytes) {
  std::ofstream(file, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
}

/// The first `count` messages of the log in a new file with small chunks.
void write_small_log(const omniflow::mcap::Contents& log, const std::filesystem::path& file,
                     omniflow::mcap::Writer::Compression compression, std::size_t count) {
  omniflow::mcap::Writer::Options options;
  options.chunk_bytes = 2048;
  options.compression = compression;
  omniflow::mcap::Writer writer(file, options);
  for (const auto& [name, values] : log.metadata)
    writer.add_metadata(name, values);
  auto channels = omniflow::mcap::copy_channels(log, writer);
  std::size_t written = 0;
  for (const auto& m : log.messages) {
    if (m.data.size() > 4096) continue;  // maps and images: too big for a useful seed
    writer.write_message(channels[m.channel_id], m.sequence, m.log_time_ns, m.publish_time_ns,
                         m.data);
    if (++written == count) break;
  }
  writer.close();
  if (!writer.ok()) throw std::runtime_error(writer.error());
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: omniflow_fuzz_seeds LOG OUT_DIR\n");
    return 2;
  }
  try {
    const auto log = omniflow::mcap::read(argv[1]);
    const std::filesystem::path out(argv[2]);
    std::filesystem::create_directories(out / "mcap");
    std::filesystem::create_directories(out / "cdr");
    using Compression = omniflow::mcap::Writer::Compression;
    write_small_log(log, out / "mcap" / "zstd.mcap", Compression::kZstd, 120);
    write_small_log(log, out / "mcap" / "plain.mcap", Compression::kNone, 120);
    write_small_log(log, out / "mcap" / "tiny.mcap", Compression::kNone, 3);
    std::ifstream in(out / "mcap" / "plain.mcap", std::ios::binary);
    std::vector<std::uint8_t> plain{std::istreambuf_iterator<char>(in),
                                    std::istreambuf_iterator<char>()};
    plain.resize(plain.size() * 2 / 3);  // cut short, as by a crash
    write_file(out / "mcap" / "cut.mcap", plain);
    // Two messages of each channel, the large ones cut to 8 KiB (their structure is at the start).
    std::map<std::uint16_t, int> taken;
    for (const auto& m : log.messages) {
      if (taken[m.channel_id]++ >= 2) continue;
      const std::string topic = log.channels.at(m.channel_id).topic;
      std::span<const std::uint8_t> data = m.data;
      write_file(out / "cdr" / fmt::format("{}-{}", topic, taken[m.channel_id]),
                 data.first(std::min<std::size_t>(data.size(), 8192)));
    }
    std::printf("seeds: 4 MCAP files, %zu CDR messages\n", taken.size() * 2);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
