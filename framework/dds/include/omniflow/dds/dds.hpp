// omniflow on Eclipse Cyclone DDS (C API): RAII entities, the compiled type descriptors of
// framework/idl/omniflow.idl and framework/idl/ros2_messages.idl, and the bridge between the CDR
// bytes cdr.hpp writes and Cyclone's samples, so that every type is serialised by one visit()
// list whichever side of DDS it is on.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <dds/dds.h>

#include "omniflow/cdr.hpp"

namespace omniflow::dds {

/// A DDS call failed; what() names the call, the entity and Cyclone's reason.
class DdsError final : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Throws DdsError when `result` is a Cyclone error code; returns it otherwise.
dds_entity_t checked(dds_entity_t result, std::string_view what);

/// Owns one Cyclone entity (participant, topic, writer, reader): deleting it deletes its children.
class Entity final {
 public:
  Entity() = default;
  explicit Entity(dds_entity_t handle) : handle_(handle) {}
  ~Entity() { reset(); }
  Entity(Entity&& other) noexcept : handle_(std::exchange(other.handle_, 0)) {}
  Entity& operator=(Entity&& other) noexcept {
    if (this != &other) {
      reset();
      handle_ = std::exchange(other.handle_, 0);
    }
    return *this;
  }
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;
  dds_entity_t get() const { return handle_; }
  explicit operator bool() const { return handle_ > 0; }
  void reset() {
    if (handle_ > 0) dds_delete(handle_);
    handle_ = 0;
  }

 private:
  dds_entity_t handle_ = 0;
};

/// Owns a dds_qos_t.
class Qos final {
 public:
  Qos() : qos_(dds_create_qos()) {}
  ~Qos() { dds_delete_qos(qos_); }
  Qos(const Qos&) = delete;
  Qos& operator=(const Qos&) = delete;
  dds_qos_t* get() const { return qos_; }

 private:
  dds_qos_t* qos_;
};

/// While alive, the calling thread may not run on `cpu` (nothing happens for -1 or when it is
/// the only CPU allowed). Threads created meanwhile inherit that: Cyclone's own threads, made
/// with the first participant, and the publisher's, so that none of them shares the realtime
/// control loop's CPU (scheduler.control_cpu).
class AvoidCpu final {
 public:
  explicit AvoidCpu(int cpu);
  ~AvoidCpu();
  AvoidCpu(const AvoidCpu&) = delete;
  AvoidCpu& operator=(const AvoidCpu&) = delete;

 private:
  bool restored_ = true;
  std::vector<unsigned char> saved_;  ///< the cpu_set_t before, bytes
};

/// A domain participant. `config` is a Cyclone DDS XML file (config/cyclonedds.xml); empty
/// leaves it to CYCLONEDDS_URI and Cyclone's defaults.
Entity create_participant(std::uint32_t domain_id, const std::filesystem::path& config,
                          std::string_view name);

/// Puts ROS 2's `typehash=RIHS01_...;` for a ROS 2 type in an endpoint's USER_DATA (nothing for
/// omniflow's types).
void set_ros2_type_hash(dds_qos_t* qos, std::string_view dds_type);

/// The compiled descriptor of a DDS type name ("nav_msgs::msg::dds_::Odometry_",
/// "omniflow::FilterState"), or nullptr.
const dds_topic_descriptor_t* find_descriptor(std::string_view dds_type_name);
/// Every type omniflow can read or write, by DDS name.
std::vector<std::string_view> known_dds_types();

/// "nav_msgs/msg/Odometry" -> "nav_msgs::msg::dds_::Odometry_" (rmw_cyclonedds's naming).
std::string dds_type_name_of_ros(std::string_view ros_type);
/// The inverse, or "" for a name that is not ROS 2's.
std::string ros_type_of_dds_name(std::string_view dds_type_name);

/// A writable copy of one sample in Cyclone's in-memory form, filled from CDR and freed with
/// its contents. Reused from sample to sample (its sequences are freed each time).
class Sample final {
 public:
  explicit Sample(const dds_topic_descriptor_t& descriptor);
  ~Sample();
  Sample(const Sample&) = delete;
  Sample& operator=(const Sample&) = delete;
  void* get() const { return data_; }
  /// Fills the sample from little-endian XCDR1 bytes with their 4-byte encapsulation header, as
  /// cdr::serialize() writes them. Checks the bytes against the type first (Cyclone's
  /// normaliser): a mismatch throws DdsError instead of writing garbage.
  void from_cdr(std::span<const std::uint8_t> cdr);
  /// The sample's XCDR1 bytes, encapsulation header included.
  std::vector<std::uint8_t> to_cdr() const;
  void clear();

 private:
  const dds_topic_descriptor_t& descriptor_;
  void* data_;
  std::vector<std::uint8_t> scratch_;
};

struct WriterQos {
  bool reliable = false;
  bool transient_local = false;
  int depth = 1;
};

/// A topic and its writer, written from CDR bytes (cdr::serialize of a type whose DDS twin it
/// is). One thread at a time.
class TopicWriter final {
 public:
  TopicWriter(dds_entity_t participant, const std::string& topic, std::string_view dds_type,
              const WriterQos& qos);
  /// Throws DdsError when the bytes do not match the type or the write fails. `source_ns`: the
  /// sample's source timestamp (CLOCK_REALTIME ns); 0 takes the time of the write.
  void write_cdr(std::span<const std::uint8_t> cdr, std::int64_t source_ns = 0);
  template <class T>
  void write(const T& message);
  std::uint32_t matched_readers() const;
  const dds_topic_descriptor_t& descriptor() const { return *descriptor_; }

 private:
  const dds_topic_descriptor_t* descriptor_;
  Entity topic_;
  Entity writer_;
  std::unique_ptr<Sample> sample_;
};

/// XCDR1 bytes of a sample Cyclone handed out (a reader's), header included.
std::vector<std::uint8_t> sample_to_cdr(const void* sample, const dds_topic_descriptor_t& type);

template <class T>
void TopicWriter::write(const T& message) {
  write_cdr(cdr::serialize(message));
}

}  // namespace omniflow::dds
