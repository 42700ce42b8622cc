#include "omniflow/dds/reader.hpp"

#include <time.h>

#include <algorithm>
#include <map>
#include <thread>
#include <type_traits>

#include <fmt/format.h>

#include "omniflow/cdr.hpp"
#include "omniflow/dds/ros2_messages.hpp"
#include "omniflow/messages.hpp"

namespace omniflow::dds {
namespace {

std::int64_t realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

using cdr::detail::IsArray;
using cdr::detail::IsVector;

/// Renders one value; nested structs indent by two spaces a level.
class TextWriter {
 public:
  explicit TextWriter(std::size_t max_elements) : max_elements_(max_elements) {}
  std::string text;

  template <class T>
  void field(std::string_view name, const T& value, int indent) {
    const std::string pad(static_cast<std::size_t>(indent) * 2, ' ');
    if constexpr (requires { value.visit([](std::string_view, const auto&) {}); }) {
      text += fmt::format("{}{}:\n", pad, name);
      value.visit([&](std::string_view child, const auto& v) { field(child, v, indent + 1); });
    } else if constexpr (IsArray<T>::value || IsVector<T>::value) {
      using Element = typename T::value_type;
      if constexpr (requires(const Element& e) { e.visit([](std::string_view, const auto&) {}); }) {
        text += fmt::format("{}{}: # {} elements\n", pad, name, value.size());
        for (std::size_t k = 0; k < std::min(value.size(), max_elements_); ++k)
          field(fmt::format("[{}]", k), value[k], indent + 1);
        if (value.size() > max_elements_) text += fmt::format("{}  ...\n", pad);
      } else {
        std::string items;
        for (std::size_t k = 0; k < std::min(value.size(), max_elements_); ++k)
          items += (k ? ", " : "") + scalar(value[k]);
        if (value.size() > max_elements_) items += fmt::format(", ... ({} in all)", value.size());
        text += fmt::format("{}{}: [{}]\n", pad, name, items);
      }
    } else {
      text += fmt::format("{}{}: {}\n", pad, name, scalar(value));
    }
  }

 private:
  template <class T>
  static std::string scalar(const T& value) {
    if constexpr (std::is_same_v<T, std::string>) {
      return fmt::format("\"{}\"", value);
    } else if constexpr (std::is_enum_v<T>) {
      return fmt::format("{}", static_cast<int>(value));
    } else if constexpr (std::is_same_v<T, bool>) {
      return value ? "true" : "false";
    } else if constexpr (std::is_same_v<T, std::int8_t> || std::is_same_v<T, std::uint8_t>) {
      return fmt::format("{}", static_cast<int>(value));
    } else if constexpr (std::is_floating_point_v<T>) {
      return fmt::format("{:.9g}", value);
    } else {
      return fmt::format("{}", value);
    }
  }
  std::size_t max_elements_;
};

template <class T>
std::string render(std::span<const std::uint8_t> cdr, std::size_t max_elements) {
  const T value = decode<T>(cdr);
  TextWriter writer(max_elements);
  value.visit([&](std::string_view name, const auto& v) { writer.field(name, v, 0); });
  return writer.text;
}

using Renderer = std::string (*)(std::span<const std::uint8_t>, std::size_t);

template <class... Types>
void add_omniflow(std::map<std::string, Renderer>& out, TypeList<Types...>) {
  (out.emplace(cdr::idl_type_name<Types>(), &render<Types>), ...);
}

const std::map<std::string, Renderer>& renderers() {
  static const std::map<std::string, Renderer> table = [] {
    std::map<std::string, Renderer> out;
    add_omniflow(out, MessageTypes{});
    out.emplace(std::string(ros2::PoseStamped::kIdlName), &render<ros2::PoseStamped>);
    out.emplace(std::string(ros2::PoseWithCovarianceStamped::kIdlName),
                &render<ros2::PoseWithCovarianceStamped>);
    out.emplace(std::string(ros2::Odometry::kIdlName), &render<ros2::Odometry>);
    out.emplace(std::string(ros2::OccupancyGrid::kIdlName), &render<ros2::OccupancyGrid>);
    out.emplace(std::string(ros2::Path::kIdlName), &render<ros2::Path>);
    out.emplace(std::string(ros2::Image::kIdlName), &render<ros2::Image>);
    out.emplace(std::string(ros2::JointState::kIdlName), &render<ros2::JointState>);
    return out;
  }();
  return table;
}

}  // namespace

std::optional<std::string> sample_to_text(std::string_view dds_type,
                                          std::span<const std::uint8_t> cdr,
                                          std::size_t max_elements) {
  const auto& table = renderers();
  const auto it = table.find(std::string(dds_type));
  if (it == table.end()) return std::nullopt;
  return it->second(cdr, max_elements);
}

std::vector<DiscoveredTopic> discover_topics(dds_entity_t participant, double wait_s) {
  Entity reader(
      checked(dds_create_reader(participant, DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr),
              "DCPSPublication reader"));
  std::map<std::pair<std::string, std::string>, DiscoveredTopic> found;
  std::map<std::string, std::string> participant_names;
  Entity participants(
      checked(dds_create_reader(participant, DDS_BUILTIN_TOPIC_DCPSPARTICIPANT, nullptr, nullptr),
              "DCPSParticipant reader"));
  const std::int64_t end = realtime_ns() + static_cast<std::int64_t>(wait_s * 1e9);
  do {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    void* samples[64] = {};
    dds_sample_info_t infos[64];
    int n = dds_read(participants.get(), samples, infos, 64, 64);
    for (int k = 0; k < n; ++k) {
      if (!infos[k].valid_data) continue;
      const auto* p = static_cast<const dds_builtintopic_participant_t*>(samples[k]);
      char* name = nullptr;
      if (p->qos != nullptr && dds_qget_entity_name(p->qos, &name) && name != nullptr) {
        participant_names[fmt::format("{:02x}", fmt::join(p->key.v, ""))] = name;
        dds_free(name);
      }
    }
    if (n > 0) dds_return_loan(participants.get(), samples, n);
    n = dds_read(reader.get(), samples, infos, 64, 64);
    for (int k = 0; k < n; ++k) {
      if (!infos[k].valid_data) continue;
      const auto* e = static_cast<const dds_builtintopic_endpoint_t*>(samples[k]);
      DiscoveredTopic topic;
      topic.topic = e->topic_name;
      topic.type = e->type_name;
      if (topic.topic.starts_with("DCPS")) continue;  // Cyclone's own
      dds_reliability_kind_t reliability = DDS_RELIABILITY_BEST_EFFORT;
      dds_duration_t blocking = 0;
      if (dds_qget_reliability(e->qos, &reliability, &blocking))
        topic.reliable = reliability == DDS_RELIABILITY_RELIABLE;
      dds_durability_kind_t durability = DDS_DURABILITY_VOLATILE;
      if (dds_qget_durability(e->qos, &durability))
        topic.transient_local = durability == DDS_DURABILITY_TRANSIENT_LOCAL;
      dds_history_kind_t history = DDS_HISTORY_KEEP_LAST;
      std::int32_t depth = 1;
      if (dds_qget_history(e->qos, &history, &depth)) topic.depth = std::max(1, depth);
      const auto who =
          participant_names.find(fmt::format("{:02x}", fmt::join(e->participant_key.v, "")));
      if (who != participant_names.end()) topic.participant = who->second;
      topic.known_type = find_descriptor(topic.type) != nullptr;
      void* user_data = nullptr;
      std::size_t user_data_size = 0;
      if (dds_qget_userdata(e->qos, &user_data, &user_data_size) && user_data != nullptr) {
        const std::string text(static_cast<const char*>(user_data), user_data_size);
        const auto at = text.find("typehash=");
        if (at != std::string::npos) {
          const auto end = text.find(';', at);
          topic.type_hash = text.substr(at + 9, end == std::string::npos ? end : end - at - 9);
        }
        dds_free(user_data);
      }
      found[{topic.topic, topic.type}] = topic;
    }
    if (n > 0) dds_return_loan(reader.get(), samples, n);
  } while (realtime_ns() < end);
  std::vector<DiscoveredTopic> out;
  for (auto& [key, topic] : found)
    out.push_back(std::move(topic));
  return out;
}

TopicReader::TopicReader(dds_entity_t participant, const std::string& topic,
                         std::string_view dds_type, bool reliable, bool transient_local, int depth)
    : descriptor_(find_descriptor(dds_type)) {
  if (descriptor_ == nullptr) {
    throw DdsError(fmt::format("{}: type {} is not one this build knows", topic, dds_type));
  }
  topic_ =
      Entity(checked(dds_create_topic(participant, descriptor_, topic.c_str(), nullptr, nullptr),
                     fmt::format("DDS topic {}", topic)));
  Qos qos;
  dds_qset_reliability(qos.get(), reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT,
                       DDS_MSECS(100));
  dds_qset_durability(qos.get(),
                      transient_local ? DDS_DURABILITY_TRANSIENT_LOCAL : DDS_DURABILITY_VOLATILE);
  dds_qset_history(qos.get(), DDS_HISTORY_KEEP_LAST, depth);
  const dds_data_representation_id_t xcdr1[] = {DDS_DATA_REPRESENTATION_XCDR1};
  dds_qset_data_representation(qos.get(), 1, xcdr1);
  set_ros2_type_hash(qos.get(), dds_type);
  reader_ = Entity(checked(dds_create_reader(participant, topic_.get(), qos.get(), nullptr),
                           fmt::format("DDS reader on {}", topic)));
  waitset_ = Entity(checked(dds_create_waitset(participant), "DDS waitset"));
  condition_ =
      Entity(checked(dds_create_readcondition(reader_.get(), DDS_ANY_STATE), "DDS read condition"));
  checked(dds_waitset_attach(waitset_.get(), condition_.get(), 0), "DDS waitset attach");
}

std::vector<ReceivedSample> TopicReader::take(double timeout_s) {
  std::vector<ReceivedSample> out;
  dds_waitset_wait(waitset_.get(), nullptr, 0, static_cast<dds_duration_t>(timeout_s * 1e9));
  for (;;) {
    void* samples[16] = {};
    dds_sample_info_t infos[16];
    const int n = dds_take(reader_.get(), samples, infos, 16, 16);
    if (n <= 0) break;
    const std::int64_t now = realtime_ns();
    for (int k = 0; k < n; ++k) {
      if (!infos[k].valid_data) continue;
      out.push_back({sample_to_cdr(samples[k], *descriptor_), infos[k].source_timestamp, now});
    }
    dds_return_loan(reader_.get(), samples, n);
  }
  return out;
}

std::uint32_t TopicReader::matched_writers() const {
  dds_subscription_matched_status_t status{};
  dds_get_subscription_matched_status(reader_.get(), &status);
  return status.current_count;
}

}  // namespace omniflow::dds
