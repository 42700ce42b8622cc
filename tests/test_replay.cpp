// Replay: the warehouse tour replays bit for bit at any thread count; a one-ULP parameter change
// and an edited graph are located; damaged logs give a partial replay or a clear error; and the
// golden log in tests/data still replays identically.
#include <fstream>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/cdr.hpp"
#include "omniflow/mcap.hpp"

namespace {
using Catch::Contains;
using omniflow::testing::run_cli;
const std::filesystem::path kSource(OMNIFLOW_SOURCE_DIR);
const std::filesystem::path kGraph = kSource / "graphs/warehouse_sim.yaml";

/// One recording shared by the tests: 20 s of the tour, every channel.
const std::filesystem::path& tour_log() {
  static const std::filesystem::path file = [] {
    const auto path = omniflow::testing::make_temp_dir("replay") / "tour.mcap";
    std::string out;
    const int code = run_cli(fmt::format("run -q {} --duration 20 --set mission.report_png=\"''\" "
                                         "--record {}",
                                         kGraph.string(), path.string()),
                             out);
    if (code != 0) throw std::runtime_error("recording failed: " + out);
    return path;
  }();
  return file;
}

std::vector<std::uint8_t> bytes_of(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
std::filesystem::path write_copy(const std::string& name, const std::vector<std::uint8_t>& bytes) {
  const auto path = tour_log().parent_path() / name;
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
  return path;
}
}  // namespace

TEST_CASE("a recorded tour replays identically with one thread and with two") {
  for (int threads : {1, 2}) {
    INFO(threads << " threads");
    std::string out;
    CHECK(run_cli(fmt::format("replay {} --verify --threads {}", tour_log().string(), threads),
                  out) == 0);
    CHECK_THAT(out, Contains("sources from the log: map, remote, robot"));
    CHECK_THAT(out, Contains("verify: 8 channels identical, 0 differ"));
  }
}

TEST_CASE("a one-ULP change of a parameter is detected and located") {
  std::string out;
  CHECK(run_cli(fmt::format("replay {} --verify --set controller.speed_m_per_s=0.30000000000000004",
                            tour_log().string()),
                out) == 6);
  CHECK_THAT(out, Contains("first divergence: node 'controller', port 'command'"));
  CHECK_THAT(out, Contains("field wheel_rad_per_s["));
  CHECK_THAT(out, Contains("ulp)"));
  CHECK_THAT(out, Contains("DIFFERS  controller.command"));
  // The robot is played from the log, so nothing but the controller's outputs can change.
  CHECK_THAT(out, !Contains("DIFFERS  filter.estimate"));
}

TEST_CASE("an edited graph replays and reports what changed downstream") {
  std::string out;
  CHECK(run_cli(fmt::format("replay {} --verify --set filter.k3=5.0", tour_log().string()), out) ==
        6);
  CHECK_THAT(out, Contains("DIFFERS  filter.state"));
  CHECK_THAT(out, Contains("DIFFERS  filter.estimate"));
  CHECK_THAT(out, Contains("DIFFERS  controller.command"));
  CHECK_THAT(out, Contains("first divergence: node 'filter'"));
  // Without --verify a replay just runs.
  CHECK(run_cli(fmt::format("replay {} --set filter.k3=5.0", tour_log().string()), out) == 0);
}

TEST_CASE("a cut or damaged log gives a partial replay, a foreign one a clear error") {
  const auto bytes = bytes_of(tour_log());
  std::string out;
  auto cut = bytes;
  cut.resize(bytes.size() / 2);
  CHECK(run_cli(fmt::format("replay {} --verify", write_copy("cut.mcap", cut).string()), out) == 0);
  CHECK_THAT(out, Contains("replaying the"));
  CHECK_THAT(out, Contains("recovered from an incomplete log"));
  CHECK_THAT(out, Contains("0 differ"));

  // log repair turns the cut file into a complete one that replays the same.
  const auto repaired = tour_log().parent_path() / "repaired.mcap";
  CHECK(run_cli(fmt::format("log repair {} {}", (tour_log().parent_path() / "cut.mcap").string(),
                            repaired.string()),
                out) == 0);
  CHECK_THAT(out, Contains("a complete file"));
  CHECK(omniflow::mcap::read(repaired).complete);
  CHECK(run_cli(fmt::format("replay {} --verify", repaired.string()), out) == 0);
  CHECK_THAT(out, Contains("0 differ"));

  auto damaged = bytes;
  damaged[bytes.size() / 3] ^= 0x40;
  CHECK(run_cli(fmt::format("replay {} --verify", write_copy("damaged.mcap", damaged).string()),
                out) == 0);
  CHECK_THAT(out, Contains("fails its CRC"));
  CHECK_THAT(out, Contains("0 differ"));

  CHECK(run_cli(
            fmt::format("replay {} --verify",
                        write_copy("junk.mcap", {'n', 'o', 't', ' ', 'm', 'c', 'a', 'p'}).string()),
            out) == 2);
  CHECK_THAT(out, Contains("not an MCAP file"));
  cut.resize(200);  // magic, header and a few schema bytes: nothing to replay
  CHECK(run_cli(fmt::format("replay {} --verify", write_copy("stub.mcap", cut).string()), out) ==
        1);
  CHECK_THAT(out, Contains("error: replay of"));
}

TEST_CASE("a recorded source message that does not decode fails the replay, named") {
  // A map cut in half: the CDR decoder refuses it, and the replay must say so (channel, message,
  // cause) and fail, with or without --verify.
  const auto log = omniflow::mcap::read(tour_log());
  const auto path = tour_log().parent_path() / "undecodable.mcap";
  std::string map_topic;
  {
    omniflow::mcap::Writer writer(path, {});
    for (const auto& [name, values] : log.metadata)
      writer.add_metadata(name, values);
    auto channels = omniflow::mcap::copy_channels(log, writer);
    for (const auto& [id, channel] : log.channels) {
      if (channel.metadata.at("omniflow.type") == "omniflow.OccupancyGrid")
        map_topic = channel.topic;
    }
    REQUIRE(!map_topic.empty());
    for (auto m : log.messages) {
      // Half the map: its cell sequence now claims more cells than the message holds.
      if (log.channels.at(m.channel_id).topic == map_topic) m.data.resize(m.data.size() / 2);
      writer.write_message(channels[m.channel_id], m.sequence, m.log_time_ns, m.publish_time_ns,
                           m.data);
    }
    writer.close();
    REQUIRE(writer.ok());
  }
  std::string out;
  for (const char* verify : {"", " --verify"}) {
    CHECK(run_cli(fmt::format("replay {}{}", path.string(), verify), out) == 1);
    CHECK_THAT(out, Contains(fmt::format(
                        "recorded message 0 of '{}' (at 0.000000 s) does not decode", map_topic)));
    CHECK_THAT(out, Contains("replay of"));
    CHECK_THAT(out, !Contains("first divergence"));
  }
}

TEST_CASE("a log from an older schema is refused with the reason") {
  const auto path = tour_log().parent_path() / "old.mcap";
  {
    omniflow::mcap::Writer writer(path, {});
    writer.add_metadata("omniflow.run", {{"graph", kGraph.string()}});
    const auto schema = writer.add_schema("omniflow::PlanarPose", "omgidl", "module omniflow {};");
    for (const char* topic : {"robot.true_pose", "robot.pose_sensor"}) {
      const auto channel = writer.add_channel(
          schema, topic, "cdr",
          {{"omniflow.type", "omniflow.PlanarPose"}, {"omniflow.schema_hash", "0000000000000000"}});
      writer.write_message(channel, 1, 0, 0, omniflow::cdr::serialize(omniflow::PlanarPose{}));
    }
    writer.close();
  }
  std::string out;
  CHECK(run_cli("replay " + path.string() + " --verify", out) == 1);
  CHECK_THAT(out, Contains("was recorded with another schema of omniflow.PlanarPose"));
}

TEST_CASE("the golden log still replays bit for bit") {
  // Re-record with scripts/record-golden when a behaviour change is intended, in the same
  // commit, and say why in the commit message.
  const auto golden = kSource / "tests/data/warehouse_golden.mcap";
  REQUIRE(std::filesystem::exists(golden));
  CHECK(std::filesystem::file_size(golden) < 2'000'000);
  std::string out;
  CHECK(run_cli(fmt::format("replay {} --graph {} --verify", golden.string(), kGraph.string()),
                out) == 0);
  CHECK_THAT(out, Contains(" 0 differ"));
  CHECK_THAT(out, Contains("channels identical"));
}
