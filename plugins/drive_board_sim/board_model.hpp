// The drives' side of the two protocols, simulated: the paper's STM32 board (one board, three
// motors) and three CiA 402 drives. Each applies the setpoints it accepts, reports its encoders,
// and stops its motors on its own when the host falls silent.
#pragma once

#include <array>
#include <cstdint>
#include <memory>

#include "omniflow/drivers/can_bus.hpp"

namespace omniflow::drive_board {

inline constexpr int kWheels = 3;
using WheelSpeedArray = std::array<double, kWheels>;

using BoardFrameSink = drivers::CanFrameSink;

struct BoardParameters final {
  /// No setpoint or no host heartbeat for this long: motors to zero, watchdog fault.
  std::int64_t watchdog_timeout_ns = 50'000'000;
  std::int64_t status_period_ns = 10'000'000;  ///< board status / heartbeat
  double encoder_counts_per_rev = 65536.0;
  double supply_voltage_v = 24.0;
  /// Stall: |setpoint| above this while |speed| stays below stall_speed for stall_time.
  double stall_setpoint_rad_per_s = 1.0;
  double stall_speed_rad_per_s = 0.1;
  std::int64_t stall_time_ns = 100'000'000;
  // CiA 402 only.
  std::uint8_t first_node_id = 1;
  std::uint8_t host_node_id = 127;
  double velocity_units_per_rad_per_s = 10430.378350470453;
};

/// What the board drives its motors to, and what it knows.
class DriveBoard {
 public:
  virtual ~DriveBoard() = default;
  virtual void receive(const drivers::CanFrame& frame, std::int64_t now_ns) = 0;
  /// One cycle: the encoders' speeds in; feedback, status and heartbeats out.
  virtual void step(std::int64_t now_ns, const WheelSpeedArray& measured_rad_per_s, double dt_s,
                    BoardFrameSink& sink) = 0;
  /// The speed each motor is driven to now (zero when disabled or in fault).
  virtual WheelSpeedArray motor_command() const = 0;
  virtual bool faulted() const = 0;
  std::uint64_t frames_malformed() const { return frames_malformed_; }

 protected:
  std::uint64_t frames_malformed_ = 0;
};

std::unique_ptr<DriveBoard> make_stm32_board(const BoardParameters& parameters);
std::unique_ptr<DriveBoard> make_cia402_drives(const BoardParameters& parameters);

}  // namespace omniflow::drive_board
