#include "log_commands.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>

#include <fmt/format.h>

#include "omniflow/mcap.hpp"
#include "omniflow/message_types.hpp"

namespace omniflow::cli {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitFailed = 1;
constexpr int kExitNotALog = 2;  ///< Like eval-traj's input that is not a trajectory.
constexpr int kExitLogIncomplete = 5;

void print_problems(const std::string& file, const mcap::Contents& contents) {
  for (const auto& problem : contents.problems)
    fmt::print(stderr, "WARNING: {}: {}\n", file, problem);
}

/// The message type a recorded channel holds, checked against this build's schema.
const MessageTypeInfo& channel_type(const std::string& file, const mcap::Channel& channel) {
  const auto type_name = channel.metadata.find("omniflow.type");
  if (type_name == channel.metadata.end()) {
    throw std::runtime_error(
        fmt::format("{}: channel '{}' was not written by omniflow (no "
                    "omniflow.type metadata)",
                    file, channel.topic));
  }
  const MessageTypeInfo* type = find_message_type(type_name->second);
  if (type == nullptr) {
    throw std::runtime_error(
        fmt::format("{}: channel '{}' holds '{}', a type this build does not "
                    "know",
                    file, channel.topic, type_name->second));
  }
  const std::string idl = type->idl_schema();
  const std::string hash = fmt::format("{:016x}", XXH3_64bits(idl.data(), idl.size()));
  const auto recorded = channel.metadata.find("omniflow.schema_hash");
  if (recorded == channel.metadata.end() || recorded->second != hash) {
    throw std::runtime_error(fmt::format(
        "{}: channel '{}' was recorded with another schema of {} (schema hash {}, this build "
        "has {}): the log predates a change to the message type; re-record it",
        file, channel.topic, type->name,
        recorded == channel.metadata.end() ? "none" : recorded->second, hash));
  }
  return *type;
}

int export_channel(const std::string& file, const std::string& channel_name, bool tum,
                   const std::string& output);

}  // namespace

int log_info(const std::string& file) {
  mcap::Contents contents;
  try {
    contents = mcap::read(file);
  } catch (const std::runtime_error& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return kExitNotALog;
  }
  print_problems(file, contents);
  std::map<std::uint16_t, std::pair<std::uint64_t, std::uint64_t>> per_channel;  // count, bytes
  std::uint64_t first = UINT64_MAX, last = 0;
  for (const auto& m : contents.messages) {
    auto& [count, bytes] = per_channel[m.channel_id];
    ++count;
    bytes += m.data.size();
    first = std::min(first, m.log_time_ns);
    last = std::max(last, m.log_time_ns);
  }
  const double duration =
      contents.messages.empty() ? 0.0 : static_cast<double>(last - first) * 1e-9;
  fmt::print("file:      {}\n", file);
  fmt::print("size:      {:.2f} MiB ({} bytes), {} chunks\n",
             static_cast<double>(contents.file_bytes) / (1 << 20), contents.file_bytes,
             contents.chunks);
  if (contents.chunk_bytes_stored > 0) {
    fmt::print("chunks:    {}, {:.2f} MiB of records stored as {:.2f} MiB ({:.1f}x)\n",
               contents.compression.empty() ? "uncompressed" : contents.compression,
               static_cast<double>(contents.chunk_bytes_uncompressed) / (1 << 20),
               static_cast<double>(contents.chunk_bytes_stored) / (1 << 20),
               static_cast<double>(contents.chunk_bytes_uncompressed) /
                   static_cast<double>(contents.chunk_bytes_stored));
  }
  fmt::print("state:     {}{}\n",
             contents.complete ? "complete" : "INCOMPLETE: recovered what was readable",
             contents.indexed ? "" : " (read without the summary's index)");
  for (const auto& gap : contents.gaps) {
    const std::string to = gap.to_ns == UINT64_MAX
                               ? std::string("the end")
                               : fmt::format("{:.6f} s", static_cast<double>(gap.to_ns) * 1e-9);
    fmt::print("gap:       messages lost from {:.6f} s to {}\n",
               static_cast<double>(gap.from_ns) * 1e-9, to);
  }
  fmt::print("messages:  {}\n", contents.messages.size());
  if (!contents.messages.empty()) {
    fmt::print("duration:  {:.3f} s of logical time ({:.3f} .. {:.3f} s)\n", duration,
               static_cast<double>(first) * 1e-9, static_cast<double>(last) * 1e-9);
  }
  fmt::print("\n{:<32} {:<24} {:>10} {:>10} {:>12}\n", "channel", "type", "messages", "rate Hz",
             "KiB");
  for (const auto& [id, channel] : contents.channels) {
    const auto it = per_channel.find(id);
    const std::uint64_t count = it == per_channel.end() ? 0 : it->second.first;
    const std::uint64_t bytes = it == per_channel.end() ? 0 : it->second.second;
    const auto type = channel.metadata.find("omniflow.type");
    const double rate = duration > 0 && count > 1 ? static_cast<double>(count - 1) / duration : 0.0;
    fmt::print("{:<32} {:<24} {:>10} {:>10.1f} {:>12.1f}\n", channel.topic,
               type == channel.metadata.end() ? "?" : type->second, count, rate,
               static_cast<double>(bytes) / 1024.0);
  }
  return contents.complete ? kExitOk : kExitLogIncomplete;
}

int log_export(const std::string& file, const std::string& channel_name, bool tum,
               const std::string& output) {
  try {
    return export_channel(file, channel_name, tum, output);
  } catch (const std::runtime_error& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return kExitNotALog;
  }
}

namespace {
int export_channel(const std::string& file, const std::string& channel_name, bool tum,
                   const std::string& output) {
  const mcap::Contents contents = mcap::read(file);
  print_problems(file, contents);
  const mcap::Channel* channel = nullptr;
  std::string known;
  for (const auto& [id, c] : contents.channels) {
    if (c.topic == channel_name) channel = &c;
    known += (known.empty() ? "" : ", ") + c.topic;
  }
  if (channel == nullptr) {
    fmt::print(stderr, "error: {}: no channel '{}' (the log has: {})\n", file, channel_name, known);
    return kExitNotALog;
  }
  const MessageTypeInfo& type = channel_type(file, *channel);
  const bool planar = type.name == PlanarPose::kTypeName;
  if (tum && !planar && type.name != Pose3::kTypeName) {
    fmt::print(stderr, "error: --tum needs a pose channel; '{}' holds {}\n", channel_name,
               type.name);
    return kExitNotALog;
  }
  std::ofstream file_out;
  if (!output.empty()) {
    file_out.open(output);
    if (!file_out) {
      fmt::print(stderr, "error: {}: cannot write\n", output);
      return kExitFailed;
    }
  }
  std::ostream& out = output.empty() ? std::cout : file_out;
  auto storage = type.make_storage(1);
  void* message = storage->slot(0);
  bool header_done = false;
  std::size_t rows = 0;
  for (const auto& m : contents.messages) {
    if (m.channel_id != channel->id) continue;
    try {
      type.deserialize(m.data, message);
    } catch (const std::runtime_error& e) {
      fmt::print(stderr, "error: {}: message {} of '{}' does not decode: {}\n", file, rows,
                 channel_name, e.what());
      return kExitLogIncomplete;
    }
    const std::vector<cdr::Leaf> leaves = type.flatten(message, false);
    if (tum) {
      // TUM: time tx ty tz qx qy qz qw. The time is the pose's own stamp (when it was true),
      // not when it was published: a VO pose comes out a deadline after its image, and the log
      // time would pair it with a later ground-truth pose. The ground plane is (x, z) with y
      // down, and theta turns +x toward +z, which is a rotation of -theta about +y.
      if (planar) {
        const auto& pose = *static_cast<const PlanarPose*>(message);
        const double stamp = static_cast<double>(pose.header.stamp_ns) * 1e-9;
        out << fmt::format("{:.9f} {:.9f} 0 {:.9f} 0 {:.9f} 0 {:.9f}\n", stamp, pose.x_m, pose.z_m,
                           std::sin(-pose.theta_rad / 2), std::cos(-pose.theta_rad / 2));
      } else {
        const auto& pose = *static_cast<const Pose3*>(message);
        const auto& q = pose.orientation_wxyz;
        const double stamp = static_cast<double>(pose.header.stamp_ns) * 1e-9;
        out << fmt::format("{:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f} {:.9f}\n", stamp,
                           pose.position_m[0], pose.position_m[1], pose.position_m[2], q[1], q[2],
                           q[3], q[0]);
      }
    } else {
      if (!header_done) {
        out << "log_time_ns";
        for (const auto& leaf : leaves)
          out << ',' << leaf.path;
        out << '\n';
        header_done = true;
      }
      out << m.log_time_ns;
      for (const auto& leaf : leaves)
        out << ',' << fmt::format("{}", leaf.value);
      out << '\n';
    }
    ++rows;
  }
  fmt::print(stderr, "exported {} messages of '{}'\n", rows, channel_name);
  return contents.complete ? kExitOk : kExitLogIncomplete;
}
}  // namespace

int log_repair(const std::string& input, const std::string& output) {
  try {
    const mcap::Contents contents = mcap::read(input);
    print_problems(input, contents);
    mcap::Writer writer(output, {});
    for (auto [name, values] : contents.metadata) {
      // What was lost is restated as the repaired file's gaps, which include the drops.
      if (name == mcap::kRepairMetadata) continue;
      if (name == "omniflow.recorder") {
        values.erase("first_drop_ns");
        values.erase("dropped_messages");
      }
      writer.add_metadata(name, values);
    }
    if (!contents.gaps.empty())
      writer.add_metadata(std::string(mcap::kRepairMetadata),
                          {{"gaps_ns", mcap::format_gaps(contents.gaps)}, {"source", input}});
    auto channel_ids = mcap::copy_channels(contents, writer);
    // Every recovered message is kept, after a gap too; the file's repair metadata marks the
    // gaps, so a replay of it still stops before the first one.
    for (const auto& m : contents.messages)
      writer.write_message(channel_ids[m.channel_id], m.sequence, m.log_time_ns, m.publish_time_ns,
                           m.data);
    writer.close();
    if (!writer.ok()) {
      fmt::print(stderr, "error: {}\n", writer.error());
      return kExitFailed;
    }
    if (contents.complete && contents.gaps.empty()) {
      fmt::print("repaired: the input was already complete; {} messages copied to {}\n",
                 contents.messages.size(), output);
      return kExitOk;
    }
    fmt::print("repaired: {} messages from {} whole chunks written to {}, a complete file\n",
               contents.messages.size(), contents.chunks, output);
    for (const auto& gap : contents.gaps) {
      if (gap.to_ns == UINT64_MAX) {
        fmt::print("  lost: from {:.6f} s to the end\n", static_cast<double>(gap.from_ns) * 1e-9);
      } else {
        fmt::print("  lost: from {:.6f} s to {:.6f} s\n", static_cast<double>(gap.from_ns) * 1e-9,
                   static_cast<double>(gap.to_ns) * 1e-9);
      }
    }
    if (contents.whole_until_ns != UINT64_MAX) {
      fmt::print("  a replay of it stops before {:.6f} s, the first instant that may be partial\n",
                 static_cast<double>(contents.whole_until_ns) * 1e-9);
    }
    return kExitOk;
  } catch (const std::runtime_error& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return kExitNotALog;
  }
}

}  // namespace omniflow::cli
