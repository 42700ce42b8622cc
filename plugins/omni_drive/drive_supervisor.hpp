// The host's watchdogs over its drives: which faults hold now, and whether the wheels are held
// at zero. Plain logic on the host's clock, so tests drive it tick by tick.
#pragma once

#include <cstdint>

#include "drive_link.hpp"
#include "omniflow/messages.hpp"

namespace omniflow::drive {

struct SupervisorParameters final {
  std::int64_t command_timeout_ns = 50'000'000;     ///< graph's command older: wheels to zero
  std::int64_t feedback_timeout_ns = 5'000'000;     ///< any wheel's feedback older: safe stop
  std::int64_t heartbeat_timeout_ns = 50'000'000;   ///< status / heartbeat older: safe stop
  std::int64_t startup_timeout_ns = 2'000'000'000;  ///< drives not ready by then: safe stop
  std::int64_t recovery_time_ns = 100'000'000;      ///< all well this long before driving again
};

/// What the bus itself reported this tick.
struct BusCondition final {
  bool bus_off = false;
  bool error_passive = false;
  bool send_failed = false;
};

/// kStarting until every drive is enabled and reporting; kOperational while no fault holds;
/// kSafeStop from the tick a fault is observable (the same tick's setpoints are zero) until no
/// fault has held for the recovery time. Recovery is automatic: no restart, no operator.
class DriveSupervisor final {
 public:
  explicit DriveSupervisor(const SupervisorParameters& parameters) : parameters_(parameters) {}

  /// `last_command_ns`: when the graph's latest wheel command arrived (-1: none yet).
  void update(std::int64_t now_ns, std::int64_t last_command_ns, const DriveObservation& drives,
              const BusCondition& bus) {
    std::uint32_t faults = 0;
    const bool starting = state_ == DriveLinkState::kStarting;
    const bool late = now_ns >= parameters_.startup_timeout_ns;
    if (last_command_ns < 0 ? !starting : now_ns - last_command_ns > parameters_.command_timeout_ns)
      faults |= kDriveFaultCommandTimeout;
    for (int w = 0; w < kWheels; ++w) {
      const auto i = static_cast<std::size_t>(w);
      if (stale(drives.feedback_ns[i], now_ns, parameters_.feedback_timeout_ns, starting, late))
        faults |= kDriveFaultFeedbackTimeout;
      if (stale(drives.heartbeat_ns[i], now_ns, parameters_.heartbeat_timeout_ns, starting, late))
        faults |= kDriveFaultHeartbeatTimeout;
    }
    if (bus.bus_off) faults |= kDriveFaultBusOff;
    if (bus.error_passive) faults |= kDriveFaultErrorPassive;
    if (bus.send_failed) faults |= kDriveFaultSendFailed;
    if (drives.drive_fault || drives.communication_fault) faults |= kDriveFaultDriveReported;
    // A drive that drops out of operation while driving is a fault. In a safe stop, one that
    // the host is still bringing back only holds the recovery clock.
    const bool ready = drives.all_enabled;
    if (state_ == DriveLinkState::kOperational && !ready) faults |= kDriveFaultDriveReported;

    faults_ = faults;
    faults_seen_ |= faults;
    if (faults != 0) {
      last_fault_ns_ = now_ns;
      if (state_ == DriveLinkState::kOperational) {
        ++safe_stops_;
        state_ = DriveLinkState::kSafeStop;
      } else if (state_ == DriveLinkState::kStarting && late) {
        state_ = DriveLinkState::kSafeStop;
        ++safe_stops_;
      }
      return;
    }
    if (!ready && state_ == DriveLinkState::kSafeStop) last_fault_ns_ = now_ns;
    if (state_ == DriveLinkState::kStarting && ready) {
      state_ = DriveLinkState::kOperational;
    } else if (state_ == DriveLinkState::kSafeStop && ready &&
               now_ns - last_fault_ns_ >= parameters_.recovery_time_ns) {
      state_ = DriveLinkState::kOperational;
      ++recoveries_;
    }
  }

  DriveLinkState state() const { return state_; }
  bool hold_zero() const { return state_ != DriveLinkState::kOperational || faults_ != 0; }
  std::uint32_t faults() const { return faults_; }
  std::uint32_t faults_seen() const { return faults_seen_; }
  std::uint64_t safe_stops() const { return safe_stops_; }
  std::uint64_t recoveries() const { return recoveries_; }

 private:
  /// Before a first message, a source is only late once the start-up time is over.
  static bool stale(std::int64_t last_ns, std::int64_t now_ns, std::int64_t timeout_ns,
                    bool starting, bool late) {
    if (last_ns < 0) return !starting || late;
    return now_ns - last_ns > timeout_ns;
  }

  SupervisorParameters parameters_;
  DriveLinkState state_ = DriveLinkState::kStarting;
  std::uint32_t faults_ = 0;
  std::uint32_t faults_seen_ = 0;
  std::int64_t last_fault_ns_ = -1;
  std::uint64_t safe_stops_ = 0;
  std::uint64_t recoveries_ = 0;
};

}  // namespace omniflow::drive
