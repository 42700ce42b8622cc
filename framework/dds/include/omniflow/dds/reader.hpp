// The reading side of omniflow's DDS topics, for `omniflow monitor` and the tests: discovery of
// what is published, a reader per topic with QoS that matches the writer's, and the decoding of
// every known type into text.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "omniflow/dds/dds.hpp"

namespace omniflow::dds {

/// A writer seen on the domain (DCPSPublication).
struct DiscoveredTopic {
  std::string topic;  ///< DDS name, "rt/robot1/odom"
  std::string type;   ///< DDS type name
  bool reliable = false;
  bool transient_local = false;
  int depth = 1;
  std::string participant;  ///< The writer's participant's entity name ("omniflow/robot1")
  bool known_type = false;  ///< This build can decode it
  std::string type_hash;    ///< From USER_DATA "typehash=...;" (ROS 2 Iron and later), or ""
};

/// The writers discovered within `wait_s`, sorted by topic, one row per topic and type.
std::vector<DiscoveredTopic> discover_topics(dds_entity_t participant, double wait_s);

struct ReceivedSample {
  std::vector<std::uint8_t> cdr;         ///< XCDR1 with its header
  std::int64_t source_timestamp_ns = 0;  ///< Writer's wall clock (CLOCK_REALTIME)
  std::int64_t received_ns = 0;          ///< This process's CLOCK_REALTIME at take
};

/// Reads one topic. reliable / transient_local as the writer offers them, so that a late
/// joiner gets a transient-local writer's history (the map at once).
class TopicReader final {
 public:
  TopicReader(dds_entity_t participant, const std::string& topic, std::string_view dds_type,
              bool reliable, bool transient_local, int depth = 16);
  /// Waits up to timeout_s for data, then takes everything there is.
  std::vector<ReceivedSample> take(double timeout_s);
  /// Writers currently matched.
  std::uint32_t matched_writers() const;
  const dds_topic_descriptor_t& descriptor() const { return *descriptor_; }
  /// Its read condition, to wait on several readers at once in one waitset.
  dds_entity_t read_condition() const { return condition_.get(); }

 private:
  const dds_topic_descriptor_t* descriptor_;
  Entity topic_;
  Entity reader_;
  Entity waitset_;
  Entity condition_;
};

/// A YAML-like rendering of a sample of a known type (sequences longer than `max_elements`
/// are cut, with their length said), or nothing when the type is unknown.
std::optional<std::string> sample_to_text(std::string_view dds_type,
                                          std::span<const std::uint8_t> cdr,
                                          std::size_t max_elements = 8);

/// Decodes a sample of an omniflow ROS 2 profile type or omniflow type into T (a type of
/// ros2_messages.hpp or messages.hpp). Throws on a mismatch.
template <class T>
T decode(std::span<const std::uint8_t> cdr);

}  // namespace omniflow::dds

#include "omniflow/cdr.hpp"

template <class T>
T omniflow::dds::decode(std::span<const std::uint8_t> cdr) {
  T value{};
  cdr::deserialize(cdr, value);
  return value;
}
