#include "omniflow/dds/dds.hpp"
#include "omniflow/dds/ros2_type_hash.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <utility>

#include <dds/ddsi/ddsi_cdrstream.h>
#include <fmt/format.h>

#include "omniflow.h"       // idlc's output for framework/idl/omniflow.idl
#include "ros2_messages.h"  // and for framework/idl/ros2_messages.idl

namespace omniflow::dds {
namespace {

// The XCDR version of every omniflow sample: ROS 2 readers and Fast DDS 2.9 read XCDR1 only
// (../shared/recipes/dds-interop-facts.md).
constexpr std::uint32_t kXcdr1 = 1;
constexpr std::uint8_t kCdrLittleEndian[4] = {0x00, 0x01, 0x00, 0x00};

// Top-level types only: the ones a topic can carry. test_dds.cpp checks that every omniflow
// message type and every ROS 2 twin has its row.
const dds_topic_descriptor_t* const kDescriptors[] = {
    &omniflow_Scalar_desc,
    &omniflow_Image_desc,
    &omniflow_Pose3_desc,
    &omniflow_PlanarPose_desc,
    &omniflow_PlanarTwist_desc,
    &omniflow_WheelSpeeds_desc,
    &omniflow_WheelCommand_desc,
    &omniflow_PointSet_desc,
    &omniflow_OccupancyGrid_desc,
    &omniflow_Path_desc,
    &omniflow_FilterState_desc,
    &omniflow_TrackingStatus_desc,
    &omniflow_NodeHealth_desc,
    &omniflow_VisualOdometryStatus_desc,
    &omniflow_CanFrames_desc,
    &omniflow_DriveStatus_desc,
    &omniflow_RemoteCommand_desc,
    &omniflow_RemoteRequest_desc,
    &omniflow_CommandStatus_desc,
    &omniflow_MissionStatus_desc,
    &omniflow_DdsTopicHealth_desc,
    &geometry_msgs_msg_dds__PoseStamped__desc,
    &geometry_msgs_msg_dds__PoseWithCovarianceStamped__desc,
    &nav_msgs_msg_dds__Odometry__desc,
    &nav_msgs_msg_dds__OccupancyGrid__desc,
    &nav_msgs_msg_dds__Path__desc,
    &sensor_msgs_msg_dds__Image__desc,
    &sensor_msgs_msg_dds__JointState__desc,
};

}  // namespace

void set_ros2_type_hash(dds_qos_t* qos, std::string_view dds_type) {
  // As rmw_cyclonedds does: "typehash=RIHS01_<hex>;" in the endpoint's USER_DATA, so that ROS 2
  // Iron and later see the type's hash.
  const std::string hash = ros2_type_hash_of(dds_type);
  if (hash.empty()) return;
  const std::string user_data = "typehash=" + hash + ";";
  dds_qset_userdata(qos, user_data.data(), user_data.size());
}

AvoidCpu::AvoidCpu(int cpu) {
  if (cpu < 0) return;
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (pthread_getaffinity_np(pthread_self(), sizeof allowed, &allowed) != 0) return;
  if (!CPU_ISSET(cpu, &allowed) || CPU_COUNT(&allowed) < 2) return;
  saved_.resize(sizeof allowed);
  std::memcpy(saved_.data(), &allowed, sizeof allowed);
  CPU_CLR(cpu, &allowed);
  restored_ = pthread_setaffinity_np(pthread_self(), sizeof allowed, &allowed) != 0;
}

AvoidCpu::~AvoidCpu() {
  if (restored_) return;
  cpu_set_t saved;
  std::memcpy(&saved, saved_.data(), sizeof saved);
  pthread_setaffinity_np(pthread_self(), sizeof saved, &saved);
}

dds_entity_t checked(dds_entity_t result, std::string_view what) {
  if (result < 0) throw DdsError(fmt::format("{}: {}", what, dds_strretcode(result)));
  return result;
}

Entity create_participant(std::uint32_t domain_id, const std::filesystem::path& config,
                          std::string_view name) {
  if (!config.empty()) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(config, ec)) {
      throw DdsError(fmt::format("cannot read the DDS configuration {}", config.string()));
    }
    // Cyclone reads CYCLONEDDS_URI when it makes the domain, with the first participant, and
    // deletes that domain with the last one. (A domain made with dds_create_domain instead would
    // outlive its participants, and a second participant in the process could not share it.)
    const std::string uri = "file://" + std::filesystem::absolute(config).string();
    setenv("CYCLONEDDS_URI", uri.c_str(), 1);
  }
  Qos qos;
  // What ROS 2 tools show for a participant ("enclave" is how rmw names its security scope).
  const std::string user_data = "enclave=/;";
  dds_qset_userdata(qos.get(), user_data.data(), user_data.size());
  dds_qset_entity_name(qos.get(), std::string(name).c_str());
  return Entity(checked(dds_create_participant(domain_id, qos.get(), nullptr),
                        fmt::format("DDS participant on domain {}", domain_id)));
}

const dds_topic_descriptor_t* find_descriptor(std::string_view dds_type_name) {
  for (const dds_topic_descriptor_t* d : kDescriptors) {
    if (dds_type_name == d->m_typename) return d;
  }
  return nullptr;
}

std::vector<std::string_view> known_dds_types() {
  std::vector<std::string_view> names;
  for (const dds_topic_descriptor_t* d : kDescriptors)
    names.emplace_back(d->m_typename);
  return names;
}

std::string dds_type_name_of_ros(std::string_view ros_type) {
  const auto first = ros_type.find('/');
  const auto last = ros_type.rfind('/');
  if (first == std::string_view::npos || first == last) return {};
  return fmt::format("{}::{}::dds_::{}_", ros_type.substr(0, first),
                     ros_type.substr(first + 1, last - first - 1), ros_type.substr(last + 1));
}

std::string ros_type_of_dds_name(std::string_view dds_type_name) {
  const std::string_view marker = "::dds_::";
  const auto at = dds_type_name.find(marker);
  if (at == std::string_view::npos || !dds_type_name.ends_with('_')) return {};
  std::string prefix(dds_type_name.substr(0, at));
  std::replace(prefix.begin(), prefix.end(), ':', '/');
  // "pkg::msg" became "pkg//msg"
  std::string collapsed;
  for (char c : prefix) {
    if (c == '/' && !collapsed.empty() && collapsed.back() == '/') continue;
    collapsed += c;
  }
  const std::string_view name = dds_type_name.substr(at + marker.size());
  return fmt::format("{}/{}", collapsed, name.substr(0, name.size() - 1));
}

TopicWriter::TopicWriter(dds_entity_t participant, const std::string& topic,
                         std::string_view dds_type, const WriterQos& qos)
    : descriptor_(find_descriptor(dds_type)) {
  if (descriptor_ == nullptr) {
    throw DdsError(fmt::format("{}: no compiled DDS type {}", topic, dds_type));
  }
  topic_ =
      Entity(checked(dds_create_topic(participant, descriptor_, topic.c_str(), nullptr, nullptr),
                     fmt::format("DDS topic {} ({})", topic, dds_type)));
  Qos q;
  dds_qset_reliability(q.get(),
                       qos.reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT,
                       DDS_MSECS(100));
  dds_qset_durability(
      q.get(), qos.transient_local ? DDS_DURABILITY_TRANSIENT_LOCAL : DDS_DURABILITY_VOLATILE);
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, qos.depth);
  // XCDR1 only: what ROS 2 (rmw_cyclonedds) and Fast DDS 2.9 readers accept.
  const dds_data_representation_id_t xcdr1[] = {DDS_DATA_REPRESENTATION_XCDR1};
  dds_qset_data_representation(q.get(), 1, xcdr1);
  set_ros2_type_hash(q.get(), dds_type);
  writer_ = Entity(checked(dds_create_writer(participant, topic_.get(), q.get(), nullptr),
                           fmt::format("DDS writer on {}", topic)));
  sample_ = std::make_unique<Sample>(*descriptor_);
  if (descriptor_->m_nkeys == 0) {
    // A keyless topic has one instance. Unregistered, Cyclone frees it after every write of a
    // best-effort volatile writer and hands that to its garbage collector thread: a thread
    // wake inside each dds_write, 9-20 us on a VM instead of 1-2 us. Registered, it stays.
    dds_instance_handle_t instance = 0;
    checked(dds_register_instance(writer_.get(), &instance, sample_->get()),
            fmt::format("DDS instance of {}", topic));
  }
}

void TopicWriter::write_cdr(std::span<const std::uint8_t> cdr, std::int64_t source_ns) {
  sample_->from_cdr(cdr);
  const dds_return_t result = source_ns > 0 ? dds_write_ts(writer_.get(), sample_->get(), source_ns)
                                            : dds_write(writer_.get(), sample_->get());
  if (result < 0) throw DdsError(fmt::format("dds_write: {}", dds_strretcode(result)));
}

std::uint32_t TopicWriter::matched_readers() const {
  dds_publication_matched_status_t status{};
  dds_get_publication_matched_status(writer_.get(), &status);
  return status.current_count;
}

Sample::Sample(const dds_topic_descriptor_t& descriptor)
    : descriptor_(descriptor), data_(dds_alloc(descriptor.m_size)) {
  std::memset(data_, 0, descriptor.m_size);
}

Sample::~Sample() {
  dds_sample_free(data_, &descriptor_, DDS_FREE_ALL);
}

void Sample::clear() {
  dds_sample_free(data_, &descriptor_, DDS_FREE_CONTENTS);
  std::memset(data_, 0, descriptor_.m_size);
}

void Sample::from_cdr(std::span<const std::uint8_t> cdr) {
  if (cdr.size() < 4 || !std::equal(cdr.begin(), cdr.begin() + 4, kCdrLittleEndian)) {
    throw DdsError(fmt::format("{}: not little-endian XCDR1 data", descriptor_.m_typename));
  }
  // The normaliser checks (and would byte-swap) in place, so it works on a copy.
  scratch_.assign(cdr.begin() + 4, cdr.end());
  const auto size = static_cast<std::uint32_t>(scratch_.size());
  std::uint32_t offset = 0;
  if (dds_stream_normalize_data(reinterpret_cast<char*>(scratch_.data()), &offset, size, false,
                                kXcdr1, descriptor_.m_ops) == nullptr) {
    throw DdsError(fmt::format("{}: {} bytes of CDR that do not match the type",
                               descriptor_.m_typename, size));
  }
  clear();
  dds_istream_t in;
  dds_istream_init(&in, size, scratch_.data(), kXcdr1);
  dds_stream_read(&in, static_cast<char*>(data_), descriptor_.m_ops);
  dds_istream_fini(&in);
}

std::vector<std::uint8_t> Sample::to_cdr() const {
  return sample_to_cdr(data_, descriptor_);
}

std::vector<std::uint8_t> sample_to_cdr(const void* sample, const dds_topic_descriptor_t& type) {
  dds_ostream_t out;
  dds_ostream_init(&out, 0, kXcdr1);
  dds_stream_write(&out, static_cast<const char*>(sample), type.m_ops);
  std::vector<std::uint8_t> bytes(4 + out.m_index);
  std::memcpy(bytes.data(), kCdrLittleEndian, 4);
  if (out.m_index > 0) std::memcpy(bytes.data() + 4, out.m_buffer, out.m_index);
  dds_ostream_fini(&out);
  return bytes;
}

}  // namespace omniflow::dds
