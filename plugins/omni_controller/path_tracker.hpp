// The paper's path-tracking strategy (Fig. 4) as a plain class, driven by the omni_controller
// node and tested without the framework.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "omniflow/messages.hpp"
#include "omniflow/omni_kinematics.hpp"

namespace omniflow::control {

struct TrackerParameters {
  double speed_m_per_s = 0.3;           ///< kp1: translation speed toward O_i.
  double heading_gain_per_s = 3.0;      ///< kp2: omega = kp2 e_theta.
  double max_rate_rad_per_s = 1.5;      ///< |omega| limit.
  double arrival_radius_m = 0.03;       ///< r: O_i is reached inside this radius.
  double heading_tolerance_rad = 0.05;  ///< beta: rotation ends within +-beta.
  double approach_time_s = 0.5;         ///< Before a stop, speed <= distance / this.
  /// a_b: the deceleration the tracker plans its stops with. The approach above brakes at up to
  /// 2 a_b where it meets sqrt(2 a_b d), so 2 a_b must stay within the node's slew limit (the
  /// node gives 0.4 of it: 2 a_b is 0.8 of the limit, a margin for the discrete steps).
  double braking_deceleration_m_per_s2 = 0.4;
  double max_deviation_m = 0.3;  ///< Further than this from the segment: re-plan.
  /// A remaining waypoint where a disc of this radius (the footprint) overlaps a blocked cell
  /// blocks the path; 0: only a blocked cell under the waypoint itself.
  double path_clearance_m = 0.0;
};

/// Where the tracker is and what it asks of the base.
struct TrackerCommand {
  BodyTwist twist;  ///< Robot frame.
  TrackingState state = TrackingState::kIdle;
  std::uint32_t waypoint_index = 0;
  double distance_to_target_m = 0.0;
  double cross_track_error_m = 0.0;
};

/// Fig. 4. With the estimated pose p, heading theta and the current target O_i:
///
///   translate: outside radius r of O_i, move toward it in robot coordinates,
///                v_R = Rot(theta)^T kp1 (O_i - p) / |O_i - p|,
///              holding the heading of the segment O_{i-1} O_i with omega = kp2 e_theta,
///              e_theta = wrap(theta_d - theta). Before a stop (the goal, or a turn larger
///              than beta), at a distance d along the path (through every waypoint passed
///              without stopping), the speed is min(kp1, d / approach_time, sqrt(2 a_b d)):
///              it arrives instead of overshooting, and brakes at a_b from any speed;
///   rotate:    inside r, turn toward O_{i+1} (theta_d = atan2(O_{i+1} - O_i)) with
///              omega = kp2 e_theta and no translation, until |e_theta| <= beta; then i + 1;
///   stop:      inside r of the last waypoint.
///
/// Straying further than max_deviation from the segment, or a map that blocks the rest of the
/// path, stops the robot and asks for a new plan.
class PathTracker final {
 public:
  /// `capacity` waypoints are reserved up front, so paths up to that length never allocate.
  explicit PathTracker(const TrackerParameters& parameters, std::size_t capacity = 65536);

  /// Heads for O_0 first: for a path whose start has nothing to do with where the robot is.
  void set_path(std::span<const Waypoint> waypoints);
  /// A plan from the robot's own cell: its O_0 is that cell's centre, up to half a cell's
  /// diagonal away, often behind the robot. When the robot at (x_m, z_m) is no further from O_0
  /// than O_1 is, the path is joined at O_1: the robot translates straight to it instead of
  /// going back to O_0 to stop and turn there. It holds the heading of O_0 O_1 if theta_rad is
  /// within beta of it (as the turn at O_0 would have ended), its own heading otherwise (the
  /// turn comes at O_1). So a new plan while the robot drives (a re-plan) costs no stop unless
  /// the path itself turns.
  void set_path(std::span<const Waypoint> waypoints, double x_m, double z_m, double theta_rad);
  /// The planner found no path: stand still until a new one arrives.
  void set_no_path();
  /// Stand still and wait for a new path.
  void request_replan();
  /// Drop the path and stand still, idle (a remote cancel): no re-plan is asked for.
  void cancel();
  /// True if a remaining waypoint lies in a blocked cell of `grid`, or, with path_clearance_m,
  /// if a disc of that radius about it overlaps one. A cell that the disc about the robot
  /// itself, at (x_m, z_m), already overlaps does not count: the robot is against it, and a new
  /// plan starts there too (the planner's way out of the inflation), so asking again would only
  /// repeat the question.
  bool remaining_path_blocked(const OccupancyGrid& grid, double x_m, double z_m) const;

  /// One control step from the estimated pose (world frame).
  TrackerCommand update(double x_m, double z_m, double theta_rad);

  TrackingState state() const { return state_; }
  std::uint32_t replan_requests() const { return replan_requests_; }

 private:
  enum class Phase : std::uint8_t { kTranslate, kRotate };

  TrackerCommand stand_still(double x_m, double z_m);
  double turn_rate(double heading_error) const;
  double heading_to_next(std::size_t index) const;
  bool stops_at(std::size_t index, double theta_rad) const;
  /// Along the path from a robot `to_target` from O_i to the next waypoint it stops at; the
  /// walk ends once it is past `reach`, beyond which no stop limits the speed.
  double distance_to_stop(double to_target, double reach) const;
  double cross_track(double x_m, double z_m) const;

  TrackerParameters parameters_;
  std::vector<Waypoint> path_;
  std::size_t index_ = 0;
  Phase phase_ = Phase::kTranslate;
  TrackingState state_ = TrackingState::kIdle;
  double hold_heading_ = 0.0;
  bool hold_heading_set_ = false;
  std::uint32_t replan_requests_ = 0;
};

}  // namespace omniflow::control
