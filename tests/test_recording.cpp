// Recording: CDR and IDL from the visit() lists, MCAP files that a crash, a damaged chunk or
// an older schema cannot turn into a crash or silent loss, and `omniflow log`.
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <map>
#include <thread>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/cdr.hpp"
#include "omniflow/mcap.hpp"
#include "omniflow/message_types.hpp"
#include "omniflow/recorder.hpp"

extern char** environ;

namespace {
using omniflow::testing::run_cli;
const std::filesystem::path kGraph =
    std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim.yaml";

std::filesystem::path record_tour(const std::string& label, double seconds,
                                  const std::string& options = "") {
  const auto file = omniflow::testing::make_temp_dir(label) / "tour.mcap";
  std::string out;
  const int code = run_cli(fmt::format("run -q {} --duration {} --set mission.report_png=\"''\" "
                                       "--record {} {}",
                                       kGraph.string(), seconds, file.string(), options),
                           out);
  INFO(out);
  REQUIRE(code == 0);
  return file;
}

std::vector<std::uint8_t> bytes_of(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write_bytes(const std::filesystem::path& file, const std::vector<std::uint8_t>& bytes) {
  std::ofstream(file, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
}
}  // namespace

TEST_CASE("CDR puts each field at its aligned offset behind the little-endian header") {
  omniflow::PlanarPose pose;
  pose.header = {-5, 7, omniflow::Frame::kWorld};
  pose.x_m = 1.5;
  pose.z_m = -2.0;
  pose.theta_rad = 0.25;
  const auto bytes = omniflow::cdr::serialize(pose);
  // 4 header + int64 (0..8) + uint32 (8..12) + uint8 (12) + pad to 16 + 3 doubles = 44.
  REQUIRE(bytes.size() == 44);
  CHECK(bytes[0] == 0x00);
  CHECK(bytes[1] == 0x01);
  double x = 0;
  std::memcpy(&x, bytes.data() + 4 + 16, 8);
  CHECK(x == 1.5);
  CHECK(bytes[4 + 12] == 1);  // frame = world
  std::int64_t stamp = 0;
  std::memcpy(&stamp, bytes.data() + 4, 8);
  CHECK(stamp == -5);
}

TEST_CASE("every message type survives CDR bit for bit") {
  omniflow::Path path;
  path.header = {123, 4, omniflow::Frame::kWorld};
  path.status = omniflow::PathStatus::kValid;
  path.length_m = 3.25;
  path.waypoints = {{0.05, 0.15, 0.0}, {0.15, 0.25, 0.7853981633974483}, {-0.0, 1e-300, -3.1}};
  omniflow::Image image;
  image.width_px = 3;
  image.height_px = 1;
  image.stride_bytes = 3;
  image.data = {1, 2, 255};
  omniflow::FilterState state;
  for (std::size_t i = 0; i < 36; ++i)
    state.covariance[i] = 1.0 / static_cast<double>(i + 1);
  omniflow::PointSet points;
  points.points = {{1.0F, -2.0F, 3.5F}};
  auto round_trip = [](const auto& message) {
    using T = std::remove_cvref_t<decltype(message)>;
    T back;
    omniflow::cdr::deserialize(omniflow::cdr::serialize(message), back);
    return omniflow::hash_message(back) == omniflow::hash_message(message);
  };
  CHECK(round_trip(path));
  CHECK(round_trip(image));
  CHECK(round_trip(state));
  CHECK(round_trip(points));
  CHECK(round_trip(omniflow::TrackingStatus{}));
  // A truncated or foreign buffer is an error, not a crash.
  auto bytes = omniflow::cdr::serialize(path);
  bytes.resize(bytes.size() - 9);
  omniflow::Path back;
  CHECK_THROWS_WITH(omniflow::cdr::deserialize(bytes, back), Catch::Contains("ends inside"));
  bytes[1] = 0x00;
  CHECK_THROWS_WITH(omniflow::cdr::deserialize(bytes, back), Catch::Contains("encapsulation"));
}

TEST_CASE("the IDL schema declares nested types first, in module omniflow") {
  const std::string idl = omniflow::cdr::idl_schema<omniflow::Path>();
  CHECK_THAT(idl, Catch::Contains("module omniflow {"));
  CHECK(idl.find("struct Header") < idl.find("struct Waypoint"));
  CHECK(idl.find("struct Waypoint") < idl.find("struct Path"));
  CHECK_THAT(idl, Catch::Contains("sequence<Waypoint> waypoints;"));
  CHECK_THAT(omniflow::cdr::idl_schema<omniflow::Pose3>(),
             Catch::Contains("double position_m[3];"));
  CHECK(omniflow::cdr::idl_type_name<omniflow::Path>() == "omniflow::Path");
}

TEST_CASE("a recorded tour holds every channel, with the streams the run produced") {
  const auto file = record_tour("record", 5);
  const omniflow::mcap::Contents log = omniflow::mcap::read(file);
  CHECK(log.complete);
  CHECK(log.problems.empty());
  const auto run = omniflow::testing::run_graph_file(
      kGraph, {"scheduler.duration_s=5", "mission.report_png=''"});
  REQUIRE(run.error.empty());
  REQUIRE(log.channels.size() == run.scheduler->graph().channels.size());
  std::map<std::string, std::uint16_t> ids;
  for (const auto& [id, channel] : log.channels) {
    ids[channel.topic] = id;
    const auto schema = log.schemas.at(channel.schema_id);
    CHECK(schema.encoding == "omgidl");
    CHECK(channel.message_encoding == "cdr");
    CHECK_THAT(schema.data, Catch::Contains("module omniflow"));
  }
  // The true pose stream, decoded, equals what the same run captured in memory.
  const auto& captured = run.poses.at("robot.true_pose");
  std::size_t k = 0;
  for (const auto& m : log.messages) {
    if (m.channel_id != ids.at("robot.true_pose")) continue;
    omniflow::PlanarPose pose;
    omniflow::cdr::deserialize(m.data, pose);
    REQUIRE(k < captured.size());
    CHECK(omniflow::hash_message(pose) == omniflow::hash_message(captured[k]));
    CHECK(m.log_time_ns == static_cast<std::uint64_t>(captured[k].header.stamp_ns));
    CHECK(m.sequence == k + 1);
    ++k;
  }
  CHECK(k == captured.size());

  std::string out;
  CHECK(run_cli("log info " + file.string(), out) == 0);
  CHECK_THAT(out, Catch::Contains("state:     complete"));
  CHECK_THAT(out, Catch::Contains("robot.true_pose"));
  CHECK_THAT(out, Catch::Contains("1000.0"));  // its rate
  CHECK(run_cli("log export " + file.string() + " --channel robot.pose_sensor --tum", out) == 0);
  CHECK_THAT(out, Catch::Contains("0.000000000 2."));
  CHECK(run_cli("log export " + file.string() + " --channel controller.status", out) == 0);
  CHECK_THAT(out, Catch::StartsWith("log_time_ns,header.stamp_ns,header.sequence_number"));
  CHECK(run_cli("log export " + file.string() + " --channel nowhere.port", out) == 2);
  CHECK_THAT(out, Catch::Contains("no channel 'nowhere.port' (the log has: map.grid"));
  CHECK(run_cli("log export " + file.string() + " --channel controller.status --tum", out) == 2);
  CHECK_THAT(out, Catch::Contains("--tum needs a pose channel"));
}

TEST_CASE("only the chosen channels are recorded, and a wrong name is a usage error") {
  const auto dir = omniflow::testing::make_temp_dir("choose");
  std::string out;
  CHECK(run_cli(fmt::format("run -q {} --duration 1 --set mission.report_png=\"''\" --record {} "
                            "--record-channel robot.true_pose --record-channel controller.command",
                            kGraph.string(), (dir / "two.mcap").string()),
                out) == 0);
  const auto log = omniflow::mcap::read(dir / "two.mcap");
  CHECK(log.channels.size() == 2);
  CHECK(log.messages.size() == 1000 + 100);
  CHECK(run_cli(fmt::format("run -q {} --duration 1 --record {} --record-channel robot.pose",
                            kGraph.string(), (dir / "bad.mcap").string()),
                out) == 2);
  CHECK_THAT(out, Catch::Contains("--record-channel robot.pose: no such channel (the graph has:"));
}

TEST_CASE("zstd chunks hold exactly the messages of uncompressed ones, in less space") {
  const auto zstd_file = record_tour("zstd", 5);
  const auto plain_file = record_tour("plain", 5, "--record-compression none");
  const auto zstd_log = omniflow::mcap::read(zstd_file);
  const auto plain_log = omniflow::mcap::read(plain_file);
  CHECK(zstd_log.complete);
  CHECK(zstd_log.compression == "zstd");
  CHECK(plain_log.compression.empty());
  REQUIRE(zstd_log.messages.size() == plain_log.messages.size());
  for (std::size_t k = 0; k < zstd_log.messages.size(); ++k) {
    INFO("message " << k);
    CHECK(zstd_log.messages[k].log_time_ns == plain_log.messages[k].log_time_ns);
    CHECK(zstd_log.messages[k].channel_id == plain_log.messages[k].channel_id);
    CHECK((zstd_log.messages[k].data == plain_log.messages[k].data));
  }
  CHECK(zstd_log.chunk_bytes_uncompressed == plain_log.chunk_bytes_stored);
  CHECK(zstd_log.chunk_bytes_stored < plain_log.chunk_bytes_stored);
  std::string out;
  CHECK(run_cli("log info " + zstd_file.string(), out) == 0);
  CHECK_THAT(out, Catch::Contains("chunks:    zstd,"));
  CHECK(run_cli("run -q " + kGraph.string() + " --record x.mcap --record-compression lz4", out) ==
        2);  // a usage error, like every bad option
  CHECK_THAT(out, Catch::Contains("--record-compression"));
}

TEST_CASE("a log cut short, a damaged chunk and an older schema give clear errors, no crash") {
  const auto file = record_tour("damage", 20);
  const auto bytes = bytes_of(file);
  const auto complete = omniflow::mcap::read(file);
  REQUIRE(complete.chunks >= 4);
  const auto dir = file.parent_path();

  // Cut in the middle: every whole chunk before the cut is recovered.
  auto cut = bytes;
  cut.resize(bytes.size() / 2);
  write_bytes(dir / "cut.mcap", cut);
  const auto partial = omniflow::mcap::read(dir / "cut.mcap");
  CHECK_FALSE(partial.complete);
  CHECK(partial.chunks >= 1);
  CHECK(partial.messages.size() > 0);
  CHECK(partial.messages.size() < complete.messages.size());
  REQUIRE(!partial.problems.empty());
  CHECK_THAT(partial.problems[0], Catch::Contains("cut short"));
  std::string out;
  CHECK(run_cli("log info " + (dir / "cut.mcap").string(), out) == 5);
  CHECK_THAT(out, Catch::Contains("INCOMPLETE"));

  // One flipped byte inside a chunk: that chunk is dropped (it no longer decompresses, or its
  // CRC fails), the others are kept.
  auto damaged = bytes;
  damaged[bytes.size() / 4] ^= 0x40;
  write_bytes(dir / "damaged.mcap", damaged);
  const auto repaired = omniflow::mcap::read(dir / "damaged.mcap");
  CHECK_FALSE(repaired.complete);
  CHECK(repaired.chunks == complete.chunks - 1);
  bool damage_named = false;
  for (const auto& p : repaired.problems)
    damage_named |= p.find("(damaged): its messages are skipped") != std::string::npos;
  CHECK(damage_named);

  // The same in an uncompressed log: there only the CRC can tell.
  const auto plain_file = record_tour("damage-plain", 5, "--record-compression none");
  auto plain = bytes_of(plain_file);
  REQUIRE(omniflow::mcap::read(plain_file).compression.empty());
  plain[plain.size() / 4] ^= 0x40;
  write_bytes(dir / "damaged-plain.mcap", plain);
  bool crc_named = false;
  for (const auto& p : omniflow::mcap::read(dir / "damaged-plain.mcap").problems)
    crc_named |= p.find("fails its CRC (damaged)") != std::string::npos;
  CHECK(crc_named);

  // Not MCAP at all, and no file.
  write_bytes(dir / "junk.mcap", {1, 2, 3, 4, 5, 6, 7, 8, 9, 10});
  CHECK_THROWS_WITH(omniflow::mcap::read(dir / "junk.mcap"), Catch::Contains("not an MCAP file"));
  CHECK(run_cli("log info " + (dir / "nothing.mcap").string(), out) == 2);
  CHECK_THAT(out, Catch::Contains("nothing.mcap: no such file"));

  // A channel whose schema hash is not this build's: refused with the reason.
  {
    omniflow::mcap::Writer writer(dir / "old.mcap", {});
    const auto schema = writer.add_schema("omniflow::PlanarPose", "omgidl", "module omniflow {};");
    const auto channel = writer.add_channel(
        schema, "robot.true_pose", "cdr",
        {{"omniflow.type", "omniflow.PlanarPose"}, {"omniflow.schema_hash", "0123456789abcdef"}});
    const auto message = omniflow::cdr::serialize(omniflow::PlanarPose{});
    writer.write_message(channel, 1, 0, 0, message);
    writer.close();
    REQUIRE(writer.ok());
  }
  CHECK(run_cli("log export " + (dir / "old.mcap").string() + " --channel robot.true_pose", out) ==
        2);
  CHECK_THAT(out, Catch::Contains("was recorded with another schema of omniflow.PlanarPose"));
}

TEST_CASE("after kill -9 mid-run every finished chunk is readable") {
  const auto dir = omniflow::testing::make_temp_dir("kill");
  const auto file = dir / "killed.mcap";
  std::string cli = omniflow::testing::cli_path().string();
  std::vector<std::string> args = {
      cli,          "run", "-q",       kGraph.string(), "--mode", "realtime",
      "--duration", "30",  "--record", file.string(),   "--set",  "mission.report_png=''"};
  std::vector<char*> argv;
  for (auto& a : args)
    argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  REQUIRE(posix_spawn(&pid, cli.c_str(), &actions, nullptr, argv.data(), environ) == 0);
  posix_spawn_file_actions_destroy(&actions);
  // Kill once two chunks are on disk, however long a loaded machine takes to get there (about
  // 4 s when idle); the kill then lands while the third is being filled.
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  auto chunks_on_disk = [&]() -> std::uint64_t {
    if (!std::filesystem::exists(file)) return 0;
    try {
      return omniflow::mcap::read(file).chunks;
    } catch (const std::runtime_error&) {
      return 0;  // not even the magic yet
    }
  };
  while (chunks_on_disk() < 2 && std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  REQUIRE(kill(pid, SIGKILL) == 0);
  int status = 0;
  REQUIRE(waitpid(pid, &status, 0) == pid);
  REQUIRE(WIFSIGNALED(status));
  const auto log = omniflow::mcap::read(file);
  CHECK_FALSE(log.complete);
  CHECK(log.chunks >= 2);
  CHECK(log.channels.size() == 14);
  // Everything recovered decodes.
  for (const auto& m : log.messages) {
    const auto& channel = log.channels.at(m.channel_id);
    const auto* type = omniflow::find_message_type(channel.metadata.at("omniflow.type"));
    REQUIRE(type != nullptr);
    auto storage = type->make_storage(1);
    REQUIRE_NOTHROW(type->deserialize(m.data, storage->slot(0)));
  }
}

TEST_CASE("Foxglove's own MCAP and CDR libraries index and decode the log") {
  // An independent reader: @mcap/core's indexed reader (footer, summary, chunk and message
  // indexes, CRCs) and @foxglove/omgidl-serialization decoding with the schemas in the file.
  if (std::system("command -v node > /dev/null && command -v npm > /dev/null") != 0) {
    WARN("node and npm are not installed: the conformance check did not run");
    return;
  }
  const auto dir = omniflow::testing::make_temp_dir("conformance");
  const auto source = std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "tests/conformance";
  std::filesystem::copy_file(source / "package.json", dir / "package.json");
  std::filesystem::copy_file(source / "read_mcap.mjs", dir / "read_mcap.mjs");
  if (std::system(("cd " + dir.string() +
                   " && npm install --no-audit --no-fund --loglevel=error > npm.log 2>&1")
                      .c_str()) != 0) {
    // The registry is out of reach: an environment problem, not a finding about the log.
    WARN("npm install failed (see " << (dir / "npm.log").string()
                                    << "): the conformance check did not run");
    return;
  }
  const auto file = record_tour("conformance", 3);
  const auto json = dir / "out.json";
  REQUIRE(std::system(("node " + (dir / "read_mcap.mjs").string() + " " + file.string() + " > " +
                       json.string() + " 2> " + (dir / "node.log").string())
                          .c_str()) == 0);
  std::ifstream in(json);
  const std::string out((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto log = omniflow::mcap::read(file);
  std::map<std::uint16_t, std::size_t> counts;
  for (const auto& m : log.messages)
    ++counts[m.channel_id];
  CHECK_THAT(out, Catch::Contains(fmt::format("\"chunks\":{}", log.chunks)));
  CHECK_THAT(out, Catch::Contains("\"compression\":\"zstd\""));
  for (const auto& [id, channel] : log.channels) {
    if (counts[id] == 0) continue;  // no message, no entry
    INFO(channel.topic);
    CHECK_THAT(out,
               Catch::Contains(fmt::format("\"{}\":{{\"count\":{},", channel.topic, counts[id])));
  }
  // Decoded by the IDL alone: the robot starts at (2.0, 1.5) facing +x.
  CHECK_THAT(out, Catch::Contains("\"robot.true_pose\":{\"count\":3000,\"first\":{\"header\":{"
                                  "\"stamp_ns\":\"0\",\"sequence_number\":0,\"frame\":1},\"x_m\":2,"
                                  "\"z_m\":1.5,\"theta_rad\":0}"));
}

TEST_CASE("a full ring and a full disk are counted and reported, never silent") {
  // A 64 KiB ring that nobody drains during the run: the map alone nearly fills it.
  std::string errors;
  auto graph = omniflow::testing::resolve_file(kGraph, errors, {"mission.report_png=''"});
  REQUIRE(graph);
  omniflow::Scheduler scheduler(std::move(*graph));
  omniflow::Recorder::Options options;
  options.file = omniflow::testing::make_temp_dir("ring") / "small.mcap";
  options.ring_bytes = 64 << 10;
  options.background_writer = false;
  omniflow::Recorder recorder(scheduler.graph(), options);
  scheduler.set_observer(&recorder);
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  for (int i = 0; i < 500; ++i)
    REQUIRE(scheduler.step());
  REQUIRE(scheduler.stop().is_ok());
  recorder.finish();
  CHECK(recorder.dropped() > 0);
  CHECK(recorder.recorded() > 0);
  const auto log = omniflow::mcap::read(options.file);
  CHECK(log.messages.size() == recorder.recorded());  // what was kept is all there
  // The file itself says it has gaps, and from when, so replay stops before them.
  CHECK_FALSE(log.complete);
  REQUIRE(!log.problems.empty());
  CHECK_THAT(log.problems.back(), Catch::Contains("the recorder dropped"));
  CHECK(log.whole_until_ns < 500'000'000);

  std::string out;
  CHECK(run_cli(fmt::format("run -q {} --duration 1 --record /dev/full", kGraph.string()), out) ==
        1);
  CHECK_THAT(out, Catch::Contains("/dev/full: write failed"));
  CHECK_THAT(out, Catch::Contains("No space left on device"));

  // A disk that fills up mid-run (a 1 MiB file-size limit): the count printed is what reached
  // the file, and the file holds exactly that many.
  const auto full = omniflow::testing::make_temp_dir("fills-up") / "full.mcap";
  CHECK(omniflow::testing::run_cli_after(
            "trap '' XFSZ; ulimit -f 1024",
            fmt::format("run -q {} --duration 10 --set mission.report_png=\"''\" --record {}",
                        kGraph.string(), full.string()),
            out) == 1);
  INFO(out);
  const auto partial = omniflow::mcap::read(full);
  CHECK(partial.messages.size() > 0);
  CHECK_THAT(out, Catch::Contains(fmt::format("recorded {} messages", partial.messages.size())));
  CHECK_THAT(out, Catch::Contains(fmt::format("({} of ", partial.messages.size())));
  CHECK_THAT(out, Catch::Contains("File too large"));
}

TEST_CASE("a message larger than the recorder's ring is named, with the ring size it needs") {
  // A 1280x960 camera frame is 1.2 MiB; a 1 MiB ring can never hold it.
  const auto graph = std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/signal_demo.yaml";
  const auto file = omniflow::testing::make_temp_dir("oversize") / "big.mcap";
  std::string out;
  CHECK(run_cli(fmt::format("run -q {} --duration 0.2 --record {} --record-ring-mib 1 "
                            "--set camera.width_px=1280 --set camera.height_px=960",
                            graph.string(), file.string()),
                out) == 1);
  CHECK_THAT(out, Catch::Contains("dropped"));
  CHECK_THAT(out, Catch::Contains("larger than its ring buffer: 'camera.image' needs 1.2 MiB, the "
                                  "ring holds 1 MiB; record with --record-ring-mib 3 or more"));
  CHECK_THAT(out, !Catch::Contains("the disk is slower"));
  CHECK(run_cli(fmt::format("run -q {} --duration 0.2 --record {} --record-ring-mib 0",
                            graph.string(), file.string()),
                out) == 2);
}

TEST_CASE("the committed IDL file is what the message types generate") {
  // DDS tools (idlc) compile framework/idl/omniflow.idl; after a change to messages.hpp,
  // regenerate it with `build/bin/omniflow idl > framework/idl/omniflow.idl`.
  std::ifstream in(std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "framework/idl/omniflow.idl");
  const std::string committed((std::istreambuf_iterator<char>(in)),
                              std::istreambuf_iterator<char>());
  CHECK(committed == omniflow::message_types_idl());
  std::string out;
  CHECK(run_cli("idl", out) == 0);
  CHECK(out == committed);
}

TEST_CASE("a bad value in the recorder's own metadata, or a directory, is a clear error") {
  const auto dir = omniflow::testing::make_temp_dir("bad-metadata");
  const auto file = dir / "bad.mcap";
  {
    omniflow::mcap::Writer writer(file, {});
    writer.add_metadata("omniflow.recorder",
                        {{"first_drop_ns", "soon"}, {"dropped_messages", "3"}});
    writer.close();
  }
  const auto contents = omniflow::mcap::read(file);
  bool said = false;
  for (const auto& problem : contents.problems)
    said = said || problem.find("'first_drop_ns' is 'soon', not a time in ns") != std::string::npos;
  CHECK(said);
  std::string out;
  CHECK(omniflow::testing::run_cli("log info " + file.string(), out) != 4);  // not "internal error"
  CHECK_THAT(out, !Catch::Contains("internal error"));
  CHECK(omniflow::testing::run_cli("log info " + dir.string(), out) != 4);
  CHECK_THAT(out, Catch::Contains("is a directory, not an MCAP file"));
}
