// The host's side of the wheel drives' protocols, apart from the framework so that tests drive
// it frame by frame: what to send each control cycle, and what the drives' frames say.
#pragma once

#include <array>
#include <cstdint>
#include <memory>

#include "omniflow/drivers/can_bus.hpp"

namespace omniflow::drive {

inline constexpr int kWheels = 3;
using WheelSpeedArray = std::array<double, kWheels>;

using FrameSink = drivers::CanFrameSink;

/// What the host knows of its drives. Times are the host's clock in ns; -1: never.
struct DriveObservation final {
  std::array<std::int64_t, kWheels> feedback_ns{-1, -1, -1};   ///< last feedback, per wheel
  std::array<std::int64_t, kWheels> heartbeat_ns{-1, -1, -1};  ///< last status / heartbeat
  WheelSpeedArray speed_rad_per_s{};
  std::array<bool, kWheels> fresh{};  ///< feedback arrived since the caller last cleared it
  std::array<std::uint8_t, kWheels> wheel_faults{};  ///< the drives' own fault bits
  /// A drive reports a fault that the host may reset on its own: a communication fault (its
  /// watchdog fired because the host fell silent), which is over once frames flow again.
  bool communication_fault = false;
  /// A drive reports a fault that needs a person (stall, overcurrent, undervoltage): latched.
  bool drive_fault = false;
  bool all_enabled = false;  ///< every drive takes setpoints now
  std::uint64_t frames_malformed = 0;
};

/// One protocol's host side. receive() every frame that arrived, then send_cycle() once per
/// control period.
class DriveLink {
 public:
  virtual ~DriveLink() = default;
  virtual void receive(const drivers::CanFrame& frame, std::int64_t now_ns) = 0;
  /// This cycle's frames: the setpoints (zero when `hold_zero`), the host's heartbeat, and the
  /// steps that bring the drives to where they take setpoints.
  virtual void send_cycle(std::int64_t now_ns, const WheelSpeedArray& setpoint_rad_per_s,
                          bool hold_zero, FrameSink& sink) = 0;
  const DriveObservation& observation() const { return observation_; }
  void clear_fresh() { observation_.fresh = {}; }

 protected:
  DriveObservation observation_;
};

/// docs/stm32-drive-protocol.md: one board, three wheels.
std::unique_ptr<DriveLink> make_stm32_link();

struct Cia402LinkParameters final {
  std::uint8_t first_node_id = 1;  ///< wheels 1-3 are nodes first, first + 1, first + 2
  std::uint8_t host_node_id = 127;
  double velocity_units_per_rad_per_s = 10430.378350470453;  ///< 65536 counts / 2 pi
};
/// docs/cia402-drive-protocol.md: three CiA 402 drives in profile velocity mode.
std::unique_ptr<DriveLink> make_cia402_link(const Cia402LinkParameters& parameters);

/// Messages sent at the protocols' 10 ms housekeeping period (heartbeats, status, enables).
inline constexpr std::int64_t kHousekeepingPeriodNs = 10'000'000;

}  // namespace omniflow::drive
