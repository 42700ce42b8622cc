// omniflow's DDS layer without a network: the compiled type table against messages.hpp and the
// ROS 2 twins, our CDR against Cyclone's for every type (so the one visit() list per type is
// what goes on the wire), the ROS 2 conversions' frames and covariances, and the publisher's
// ring.
#include <catch2/catch.hpp>

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <optional>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "graph_harness.hpp"
#include "omniflow/cdr.hpp"
#include "omniflow/dds/dds.hpp"
#include "omniflow/dds/publisher.hpp"
#include "omniflow/dds/reader.hpp"
#include "omniflow/dds/ros2_conversions.hpp"
#include "omniflow/dds/ros2_type_hash.hpp"
#include "omniflow/dds_profile.hpp"
#include "omniflow/message_types.hpp"
#include "omniflow/scheduler.hpp"

namespace dds = omniflow::dds;
namespace ros2 = omniflow::ros2;

namespace {

using omniflow::cdr::detail::IsArray;
using omniflow::cdr::detail::IsVector;

/// Gives every field a distinct value (sequences get `n` elements), so that a layout that
/// swaps, drops or misaligns a field shows in the bytes.
struct Filler {
  int counter = 1;
  std::size_t n = 3;
  template <class T>
  void fill(T& value) {
    if constexpr (std::is_same_v<T, bool>) {
      value = (counter++ % 2) == 1;
    } else if constexpr (std::is_enum_v<T>) {
      value = static_cast<T>(counter++ % 3);
    } else if constexpr (std::is_floating_point_v<T>) {
      value = static_cast<T>(counter++) * T(1.25);
    } else if constexpr (std::is_integral_v<T>) {
      value = static_cast<T>(counter++);
    } else if constexpr (std::is_same_v<T, std::string>) {
      value = "field " + std::to_string(counter++);
    } else if constexpr (IsArray<T>::value) {
      for (auto& element : value)
        fill(element);
    } else if constexpr (IsVector<T>::value) {
      value.resize(n);
      for (auto& element : value)
        fill(element);
    } else {
      value.visit([&](std::string_view, const auto& field) {
        fill(const_cast<std::remove_cvref_t<decltype(field)>&>(field));
      });
    }
  }
};

/// Our bytes -> Cyclone's sample -> Cyclone's bytes: they must be ours, byte for byte.
template <class T>
void check_round_trip(const T& message, std::string_view dds_type) {
  INFO("type " << dds_type);
  const dds_topic_descriptor_t* descriptor = dds::find_descriptor(dds_type);
  REQUIRE(descriptor != nullptr);
  const std::vector<std::uint8_t> ours = omniflow::cdr::serialize(message);
  dds::Sample sample(*descriptor);
  sample.from_cdr(ours);
  const std::vector<std::uint8_t> theirs = sample.to_cdr();
  CHECK(theirs == ours);
  T back{};
  omniflow::cdr::deserialize(theirs, back);
  CHECK(omniflow::cdr::serialize(back) == ours);
}

template <class... Types>
void round_trip_all(omniflow::TypeList<Types...>) {
  (
      [] {
        for (std::size_t n : {0, 1, 5}) {
          Types message{};
          Filler filler;
          filler.n = n;
          filler.fill(message);
          check_round_trip(message, omniflow::cdr::idl_type_name<Types>());
        }
      }(),
      ...);
}

/// A 1 kHz counter read by a probe, run in realtime for `duration_s`, with `dds_rest` after the
/// `dds:` block's config line (the repository's loopback configuration).
std::optional<omniflow::ResolvedGraph> counter_graph(double duration_s, const std::string& dds_rest,
                                                     const std::vector<std::string>& overrides,
                                                     std::string& errors) {
  return omniflow::testing::resolve(
      "omniflow: 1\n"
      "scheduler: {mode: realtime, base_rate_hz: 1000, duration_s: " +
          std::to_string(duration_s) +
          ", threads: 1}\n"
          "nodes:\n"
          "  - {name: src, plugin: counter_source, rate_hz: 1000, deadline_s: 0}\n"
          "  - {name: probe, plugin: scalar_probe, rate_hz: 1000, deadline_s: 0}\n"
          "connections: [\"src.count -> probe.input\"]\n"
          "dds:\n"
          "  config: " +
          (std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "config/cyclonedds.xml").string() + "\n" +
          dds_rest,
      errors, overrides);
}

/// Waits up to 2 s for the reader to match its writer: reliability covers only what is
/// written after the match.
void require_matched(const dds::TopicReader& reader) {
  for (int k = 0; k < 200 && reader.matched_writers() == 0; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE(reader.matched_writers() == 1);
}

}  // namespace

TEST_CASE("every omniflow message type has its compiled DDS type") {
  for (const auto& type : omniflow::message_types()) {
    INFO(type.name);
    const dds_topic_descriptor_t* d = dds::find_descriptor(type.idl_type_name());
    REQUIRE(d != nullptr);
    CHECK(std::string(d->m_typename) == type.idl_type_name());
  }
}

TEST_CASE(
    "every ROS 2 twin has a converter and a compiled type, named as rmw_cyclonedds names it") {
  for (const auto& twin : dds::kRosTwins) {
    INFO(twin.omniflow_type << " -> " << twin.ros_type);
    CHECK(omniflow::find_message_type(twin.omniflow_type) != nullptr);
    CHECK(dds::has_ros_converter(twin.omniflow_type, twin.ros_type));
    const std::string dds_name = dds::dds_type_name_of_ros(twin.ros_type);
    CHECK(dds::find_descriptor(dds_name) != nullptr);
    CHECK(dds::ros_type_of_dds_name(dds_name) == twin.ros_type);
  }
  CHECK(dds::dds_type_name_of_ros("nav_msgs/msg/Odometry") == "nav_msgs::msg::dds_::Odometry_");
  CHECK(dds::ros_type_of_dds_name("omniflow::FilterState").empty());
  CHECK(dds::dds_type_name_of_ros("Odometry").empty());
}

TEST_CASE("our CDR is Cyclone's, byte for byte, for every omniflow type") {
  round_trip_all(omniflow::MessageTypes{});
}

TEST_CASE("our CDR is Cyclone's for every ROS 2 message we publish or read") {
  auto check = [](auto message) {
    Filler filler;
    filler.fill(message);
    check_round_trip(message, std::remove_cvref_t<decltype(message)>::kIdlName);
  };
  check(ros2::PoseStamped{});
  check(ros2::PoseWithCovarianceStamped{});
  check(ros2::Odometry{});
  check(ros2::OccupancyGrid{});
  check(ros2::Path{});
  check(ros2::Image{});
  check(ros2::JointState{});
}

TEST_CASE("bytes that do not match the type are refused, not written") {
  omniflow::FilterState state;
  auto bytes = omniflow::cdr::serialize(state);
  dds::Sample sample(*dds::find_descriptor("omniflow::FilterState"));
  bytes.resize(bytes.size() - 9);
  CHECK_THROWS_AS(sample.from_cdr(bytes), dds::DdsError);
  CHECK_THROWS_AS(sample.from_cdr(std::vector<std::uint8_t>{0, 0, 0, 0}), dds::DdsError);
  // A sequence longer than the data.
  omniflow::OccupancyGrid grid;
  grid.cells.assign(10, 0);
  auto grid_bytes = omniflow::cdr::serialize(grid);
  grid_bytes.resize(grid_bytes.size() - 5);
  dds::Sample grid_sample(*dds::find_descriptor("omniflow::OccupancyGrid"));
  CHECK_THROWS_AS(grid_sample.from_cdr(grid_bytes), dds::DdsError);
}

TEST_CASE("the ROS 2 profile maps the world's (x, z, theta) to map's (x, y, yaw)") {
  omniflow::PlanarPose pose;
  pose.header = {1'500'000'000, 7, omniflow::Frame::kWorld};
  pose.x_m = 3.0;
  pose.z_m = -2.0;
  pose.theta_rad = 2.5;
  const ros2::PoseStamped out = dds::to_ros_pose_stamped(pose, {});
  CHECK(out.header.frame_id == "map");
  CHECK(out.header.stamp.sec == 1);
  CHECK(out.header.stamp.nanosec == 500'000'000U);
  CHECK(out.pose.position.x == 3.0);
  CHECK(out.pose.position.y == -2.0);
  CHECK(out.pose.position.z == 0.0);
  const dds::Yaw yaw = dds::yaw_of(out.pose.orientation);
  CHECK(yaw.unit);
  CHECK(yaw.planar);
  CHECK(yaw.yaw_rad == Approx(2.5).margin(1e-12));
  // Negative logical time (never in a run, but the type allows it): nanosec stays in [0, 1e9).
  const ros2::Time before = dds::ros_time(-1);
  CHECK(before.sec == -1);
  CHECK(before.nanosec == 999'999'999U);
  CHECK(dds::stamp_ns_of(before) == -1);
}

TEST_CASE("a tilted or non-unit quaternion is not a ground robot's heading") {
  CHECK_FALSE(dds::yaw_of({0.0, 0.0, 0.0, 2.0}).unit);
  const double s = std::sin(0.1), c = std::cos(0.1);  // 0.2 rad about x
  CHECK_FALSE(dds::yaw_of({s, 0.0, 0.0, c}).planar);
  CHECK(dds::yaw_of({0.0, 0.0, s, c}).planar);
  CHECK_FALSE(dds::yaw_of({0.0, 0.0, 0.0, 0.0}).unit);
}

TEST_CASE("Odometry: the twist in base_link, its covariance rotated with it") {
  omniflow::FilterState state;
  state.state = {1.0, 0.5, 2.0, 0.0, std::numbers::pi / 2, 0.1};  // moving along world +x
  for (int i = 0; i < 6; ++i)
    state.covariance[static_cast<std::size_t>(i * 6 + i)] = 0.01 * (i + 1);
  state.covariance[1 * 6 + 3] = state.covariance[3 * 6 + 1] = 0.001;  // x', z' correlated
  const ros2::Odometry odom = dds::to_ros_odometry(state, {});
  CHECK(odom.child_frame_id == "base_link");
  // Heading +z (pi/2): world +x is the robot's right, -y in base_link.
  CHECK(odom.twist.twist.linear.x == Approx(0.0).margin(1e-12));
  CHECK(odom.twist.twist.linear.y == Approx(-0.5));
  CHECK(odom.twist.twist.angular.z == 0.1);
  // Var(v_x robot) = Var(z'), Var(v_y robot) = Var(x'), their covariance negated.
  CHECK(odom.twist.covariance[0] == Approx(0.04));
  CHECK(odom.twist.covariance[7] == Approx(0.02));
  CHECK(odom.twist.covariance[1] == Approx(-0.001));
  CHECK(odom.twist.covariance[35] == Approx(0.06));
  // The pose block: x, y (world z) and yaw.
  CHECK(odom.pose.covariance[0] == 0.01);
  CHECK(odom.pose.covariance[7] == 0.03);
  CHECK(odom.pose.covariance[35] == 0.05);
  CHECK(odom.pose.covariance[14] == 0.0);  // z: the ground fixes it
}

TEST_CASE("grid cells carry over: 0 free, 100 blocked, unknown 255 -> -1") {
  omniflow::OccupancyGrid grid;
  grid.width_cells = 3;
  grid.height_cells = 2;
  grid.resolution_m = 0.05;
  grid.origin_x_m = -1.0;
  grid.origin_z_m = 4.0;
  grid.cells = {0, 100, 255, 255, 0, 100};
  const ros2::OccupancyGrid out = dds::to_ros_occupancy_grid(grid, {});
  CHECK(out.info.width == 3);
  CHECK(out.info.height == 2);
  CHECK(out.info.resolution == 0.05F);
  CHECK(out.info.origin.position.x == -1.0);
  CHECK(out.info.origin.position.y == 4.0);
  CHECK(out.data == std::vector<std::int8_t>{0, 100, -1, -1, 0, 100});
}

TEST_CASE("monitor text: every known type renders, sequences are cut") {
  omniflow::OccupancyGrid grid;
  grid.cells.assign(100, 100);
  const auto text =
      dds::sample_to_text("omniflow::OccupancyGrid", omniflow::cdr::serialize(grid), 4);
  REQUIRE(text);
  CHECK(text->find("cells: [100, 100, 100, 100, ... (100 in all)]") != std::string::npos);
  CHECK_FALSE(dds::sample_to_text("no::SuchType", omniflow::cdr::serialize(grid)));
  // Every type `monitor echo` may meet renders, from the bytes of Cyclone's empty sample.
  for (const auto name : dds::known_dds_types()) {
    INFO(name);
    const dds::Sample empty(*dds::find_descriptor(name));
    const auto rendered = dds::sample_to_text(name, empty.to_cdr());
    REQUIRE(rendered.has_value());
    CHECK(rendered->find("header") != std::string::npos);
  }
}

namespace {
/// std_msgs/msg/String, for its published hash (the simplest test vector there is).
struct RosString {
  static constexpr std::string_view kIdlName = "std_msgs::msg::dds_::String_";
  std::string data;
  template <class Visitor>
  void visit(Visitor&& v) const {
    v("data", data);
  }
};
}  // namespace

TEST_CASE("ROS 2 type hashes (RIHS01) are the ones ROS 2 publishes for these types") {
  // Reference values: the hashes rosidl computes for the standard definitions (Iron and later).
  CHECK(dds::ros2_type_hash<RosString>() ==
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18");
  CHECK(dds::ros2_type_hash<ros2::Odometry>() ==
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0");
  CHECK(dds::ros2_type_hash<ros2::Path>() ==
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b");
  CHECK(dds::ros2_type_hash<ros2::OccupancyGrid>() ==
        "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7");
  CHECK(dds::ros2_type_hash<ros2::MapMetaData>() ==
        "RIHS01_2772d4b2000ef2b35dbaeb80fd3946c1369f817fb4f75677d916d27c17d763c8");
  // The description it is taken over, for the simplest type.
  dds::TypeDescriptions all;
  dds::detail::describe<RosString>(all);
  CHECK(
      dds::type_description_json("std_msgs/msg/String", all) ==
      R"({"type_description": {"type_name": "std_msgs/msg/String", "fields": [{"name": "data", )"
      R"("type": {"type_id": 17, "capacity": 0, "string_capacity": 0, "nested_type_name": ""}}]}, )"
      R"("referenced_type_descriptions": []})");
  CHECK(dds::ros2_type_hash_of("nav_msgs::msg::dds_::Odometry_") ==
        dds::ros2_type_hash<ros2::Odometry>());
  CHECK(dds::ros2_type_hash_of("omniflow::FilterState").empty());
}

TEST_CASE("a ROS 2 profile writer carries its type hash in USER_DATA as rmw_cyclonedds does") {
  const auto participant = dds::create_participant(
      0, std::string(OMNIFLOW_SOURCE_DIR) + "/config/cyclonedds.xml", "test_dds");
  const std::string topic = "rt/test_dds_" + std::to_string(getpid()) + "/odom";
  dds::TopicWriter writer(participant.get(), topic, "nav_msgs::msg::dds_::Odometry_", {});
  dds::TopicWriter plain(participant.get(), topic + "_state", "omniflow::FilterState", {});
  bool seen_odom = false, seen_state = false;
  for (int attempt = 0; attempt < 20 && !(seen_odom && seen_state); ++attempt) {
    for (const auto& t : dds::discover_topics(participant.get(), 0.1)) {
      if (t.topic == topic) {
        seen_odom = true;
        CHECK(t.type_hash == dds::ros2_type_hash<ros2::Odometry>());
      }
      if (t.topic == topic + "_state") {
        seen_state = true;
        CHECK(t.type_hash.empty());
      }
    }
  }
  CHECK(seen_odom);
  CHECK(seen_state);
}

TEST_CASE("the publisher delivers every message whichever way its threads wait") {
  // A 1 kHz counter in realtime mode, published reliably and read in this process: asleep
  // between messages, polling in a window around each tick, and polling throughout. Each way
  // must deliver every message once and in order, and dds_health must count them.
  const std::string spin = GENERATE(std::string("0"), std::string("0.0002"), std::string("0.01"));
  INFO("publisher_spin_s " << spin);
  const std::string robot = "publisher_" + std::to_string(getpid()) + "_" +
                            std::to_string(static_cast<int>(std::stod(spin) * 1e6));
  std::string errors;
  auto graph = counter_graph(0.6,
                             "  health_rate_hz: 20\n"
                             "  publish:\n"
                             "    - {channel: src.count, topic: count, profile: omniflow, "
                             "reliability: reliable, depth: 1000}\n",
                             {"dds.namespace=" + robot, "dds.publisher_spin_s=" + spin}, errors);
  INFO(errors);
  REQUIRE(graph);
  const auto participant = dds::create_participant(0, graph->spec.dds.config, "test_dds reader");
  dds::TopicReader counts(participant.get(), "rt/" + robot + "/count", "omniflow::Scalar", true,
                          false, 1000);
  dds::TopicReader topic_health(participant.get(), "rt/" + robot + "/dds_health",
                                "omniflow::DdsTopicHealth", true, false, 100);
  omniflow::Scheduler scheduler(std::move(*graph));
  dds::Publisher publisher(scheduler.graph(), scheduler);
  require_matched(counts);
  // Realtime on a loaded machine (a sanitizer build) may skip a release or leave the last
  // commit undone: what counts is what the graph published, counted on its way to the publisher.
  struct Counting final : omniflow::MessageObserver {
    Counting(omniflow::MessageObserver& next, int channel) : next(next), channel(channel) {}
    void on_publish(int c, std::int64_t time_ns, const void* message) override {
      if (c == channel) ++published;
      next.on_publish(c, time_ns, message);
    }
    omniflow::MessageObserver& next;
    int channel;
    std::uint64_t published = 0;
  };
  int count_channel = -1;
  for (std::size_t c = 0; c < scheduler.graph().channels.size(); ++c) {
    if (scheduler.graph().channel_name(static_cast<int>(c)) == "src.count")
      count_channel = static_cast<int>(c);
  }
  REQUIRE(count_channel >= 0);
  Counting counting(publisher, count_channel);
  scheduler.set_observer(&counting);
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  scheduler.run();
  REQUIRE(scheduler.stop().is_ok());
  publisher.finish();
  const std::uint64_t produced = counting.published;
  CHECK(produced >= 500);
  const auto statistics = publisher.statistics();
  REQUIRE(statistics.front().topic == "rt/" + robot + "/count");
  CHECK(statistics.front().queued == produced);
  CHECK(statistics.front().written == produced);
  CHECK(statistics.front().dropped == 0);
  std::vector<double> values;
  for (int k = 0; k < 100 && values.size() < produced; ++k) {
    for (const auto& sample : counts.take(0.05))
      values.push_back(dds::decode<omniflow::Scalar>(sample.cdr).value);
  }
  REQUIRE(values.size() == produced);
  CHECK(values.front() == 0.0);
  for (std::size_t k = 1; k < values.size(); ++k)
    CHECK(values[k] > values[k - 1]);  // in order, each once
  // Written while the run went on, not only by finish(): a thread that never woke would pass
  // the checks above.
  std::uint64_t mid_run = 0, final_written = 0;
  for (const auto& sample : topic_health.take(0.5)) {
    const auto h = dds::decode<omniflow::DdsTopicHealth>(sample.cdr);
    if (h.topic != "rt/" + robot + "/count") continue;
    CHECK(h.dropped == 0);
    if (h.written > 0 && h.written < produced) ++mid_run;
    final_written = std::max(final_written, h.written);
  }
  CHECK(mid_run >= 3);
  CHECK(final_written == produced);
}

TEST_CASE("node health keeps its rate when nothing else is published") {
  // The health thread's only reason to wake is the health rate itself: 100 Hz, the range's top.
  const std::string robot = "health_rate_" + std::to_string(getpid());
  std::string errors;
  auto graph = counter_graph(0.5, "  health_rate_hz: 100\n", {"dds.namespace=" + robot}, errors);
  INFO(errors);
  REQUIRE(graph);
  const auto participant = dds::create_participant(0, graph->spec.dds.config, "test_dds health");
  dds::TopicReader health(participant.get(), "rt/" + robot + "/health", "omniflow::NodeHealth",
                          true, false, 1000);
  omniflow::Scheduler scheduler(std::move(*graph));
  dds::Publisher publisher(scheduler.graph(), scheduler);
  require_matched(health);
  scheduler.set_observer(&publisher);
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  scheduler.run();
  REQUIRE(scheduler.stop().is_ok());
  publisher.finish();
  int rounds = 0;
  for (const auto& sample : health.take(0.5)) {
    if (dds::decode<omniflow::NodeHealth>(sample.cdr).node_name == "src") ++rounds;
  }
  // 50 at 100 Hz over 0.5 s; a thread that slept 50 ms at a time would send about 10.
  CHECK(rounds >= 30);
}
