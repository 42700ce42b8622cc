#include "omniflow/recorder.hpp"

#include <time.h>

#include <chrono>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

namespace omniflow {

namespace {
std::int64_t wall_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
}  // namespace

Recorder::Recorder(const ResolvedGraph& graph, Options options)
    : graph_(graph), ring_(options.ring_bytes) {
  std::vector<bool> wanted(graph.channels.size(), options.channels.empty());
  for (const std::string& name : options.channels) {
    bool found = false;
    for (std::size_t c = 0; c < graph.channels.size(); ++c) {
      if (graph.channel_name(static_cast<int>(c)) == name) {
        wanted[c] = true;
        found = true;
      }
    }
    if (!found) {
      std::string known;
      for (std::size_t c = 0; c < graph.channels.size(); ++c)
        known += (c ? ", " : "") + graph.channel_name(static_cast<int>(c));
      throw std::invalid_argument(
          fmt::format("--record-channel {}: no such channel (the graph has: {})", name, known));
    }
  }
  writer_ = std::make_unique<mcap::Writer>(
      options.file,
      mcap::Writer::Options{options.chunk_bytes, options.compression, "", "omniflow"});
  if (!options.run_metadata.empty()) writer_->add_metadata("omniflow.run", options.run_metadata);
  std::map<std::string, std::uint16_t> schema_ids;
  mcap_channel_.assign(graph.channels.size(), -1);
  for (std::size_t c = 0; c < graph.channels.size(); ++c) {
    if (!wanted[c]) continue;
    const MessageTypeInfo& type = *graph.channels[c].type;
    const std::string type_name(type.name);
    auto it = schema_ids.find(type_name);
    const std::string idl = type.idl_schema();
    if (it == schema_ids.end()) {
      it = schema_ids.emplace(type_name, writer_->add_schema(type.idl_type_name(), "omgidl", idl))
               .first;
    }
    const ResolvedChannel& channel = graph.channels[c];
    mcap_channel_[c] = writer_->add_channel(
        it->second, graph.channel_name(static_cast<int>(c)), "cdr",
        {{"omniflow.type", type_name},
         {"omniflow.schema_hash", fmt::format("{:016x}", XXH3_64bits(idl.data(), idl.size()))},
         {"omniflow.producer", graph.nodes[static_cast<std::size_t>(channel.producer)].name},
         {"omniflow.port", channel.port}});
  }
  if (!writer_->ok()) throw std::runtime_error(writer_->error());
  sequence_.assign(graph.channels.size(), 0);
  wait_when_full_ = options.wait_when_full;
  if (options.background_writer) thread_ = std::thread([this] { writer_loop(); });
}

Recorder::~Recorder() {
  finish();
}

void Recorder::on_publish(int channel, std::int64_t time_ns, const void* message) {
  const int mcap_channel = mcap_channel_[static_cast<std::size_t>(channel)];
  if (mcap_channel < 0) return;
  const MessageTypeInfo& type = *graph_.channels[static_cast<std::size_t>(channel)].type;
  const std::size_t payload = type.serialized_size(message);
  auto drop = [&] {
    if (first_drop_ns_ < 0) first_drop_ns_ = time_ns;
    dropped_.fetch_add(1, std::memory_order_relaxed);
  };
  if (!ring_.fits(payload)) {
    // Larger than the whole ring: it can never fit, however fast the disk. Named for the
    // report (once: the string is built on the first such message only).
    if (oversize_++ == 0) {
      oversize_channel_ = graph_.channel_name(channel);
      oversize_bytes_ = payload;
    }
    drop();
    return;
  }
  MessageRing::Header header;
  header.tag = static_cast<std::uint32_t>(mcap_channel);
  header.sequence = sequence_[static_cast<std::size_t>(channel)] + 1;
  header.time_ns = time_ns;
  header.wall_ns = wall_ns();
  std::uint8_t* slot = ring_.reserve(payload, header);
  // Simulated runs wait for the writer thread (time is logical there); realtime ones drop.
  const bool may_wait = wait_when_full_ && thread_.joinable();
  while (slot == nullptr && may_wait) {
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    slot = ring_.reserve(payload, header);
  }
  if (slot == nullptr) {
    drop();
    return;
  }
  ++sequence_[static_cast<std::size_t>(channel)];
  type.serialize(message, slot);
  ring_.commit();
  recorded_.fetch_add(1, std::memory_order_relaxed);
}

void Recorder::drain() {
  ring_.drain([&](const MessageRing::Header& header, std::span<const std::uint8_t> payload) {
    // Logical time is the log time (the timeline tools show); capture time is the publish time.
    writer_->write_message(static_cast<std::uint16_t>(header.tag), header.sequence,
                           static_cast<std::uint64_t>(header.time_ns),
                           static_cast<std::uint64_t>(header.wall_ns), payload);
  });
}

void Recorder::writer_loop() {
  while (!stopping_.load(std::memory_order_acquire)) {
    drain();
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  drain();
}

void Recorder::finish() {
  if (finished_) return;
  finished_ = true;
  stopping_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
  drain();
  if (dropped_.load() > 0) {
    // Said in the file too, so a reader knows the streams have a gap from then on.
    writer_->flush();
    writer_->add_metadata("omniflow.recorder",
                          {{"dropped_messages", std::to_string(dropped_.load())},
                           {"first_drop_ns", std::to_string(first_drop_ns_)}});
  }
  writer_->close();
}

std::string Recorder::error() const {
  return writer_->error();
}

std::uint64_t Recorder::bytes_written() const {
  return writer_->bytes_written();
}

}  // namespace omniflow
