#include "path_tracker.hpp"

#include <algorithm>
#include <cmath>

#include "omniflow/planar_geometry.hpp"

namespace omniflow::control {

PathTracker::PathTracker(const TrackerParameters& parameters, std::size_t capacity)
    : parameters_(parameters) {
  path_.reserve(capacity);
}

void PathTracker::set_path(std::span<const Waypoint> waypoints) {
  path_.assign(waypoints.begin(), waypoints.end());
  index_ = 0;
  phase_ = Phase::kTranslate;
  hold_heading_set_ = false;
  state_ = path_.empty() ? TrackingState::kNoPath : TrackingState::kTranslating;
}

void PathTracker::set_path(std::span<const Waypoint> waypoints, double x_m, double z_m,
                           double theta_rad) {
  set_path(waypoints);
  if (path_.size() < 2) return;
  const double to_start = std::hypot(path_[0].x_m - x_m, path_[0].z_m - z_m);
  const double first_segment = std::hypot(path_[1].x_m - path_[0].x_m, path_[1].z_m - path_[0].z_m);
  if (to_start > first_segment) return;
  index_ = 1;
  const double segment_heading = heading_to_next(0);
  hold_heading_ =
      std::abs(wrap_angle(segment_heading - theta_rad)) <= parameters_.heading_tolerance_rad
          ? segment_heading
          : theta_rad;
  hold_heading_set_ = true;
}

void PathTracker::set_no_path() {
  path_.clear();
  state_ = TrackingState::kNoPath;
}

void PathTracker::cancel() {
  path_.clear();
  index_ = 0;
  state_ = TrackingState::kIdle;
}

void PathTracker::request_replan() {
  if (state_ == TrackingState::kReplanRequested) return;
  state_ = TrackingState::kReplanRequested;
  ++replan_requests_;
}

bool PathTracker::remaining_path_blocked(const OccupancyGrid& grid, double x_m, double z_m) const {
  if (grid.resolution_m <= 0.0) return false;
  const double resolution = grid.resolution_m;
  const double clearance = parameters_.path_clearance_m;
  // Distance from a point to the nearest point of cell (c, r): the footprint overlaps the cell
  // when it is within the clearance.
  auto overlaps = [&](double px, double pz, long c, long r) {
    const double x0 = grid.origin_x_m + static_cast<double>(c) * resolution;
    const double z0 = grid.origin_z_m + static_cast<double>(r) * resolution;
    const double dx = std::max({x0 - px, 0.0, px - (x0 + resolution)});
    const double dz = std::max({z0 - pz, 0.0, pz - (z0 + resolution)});
    return dx * dx + dz * dz <= clearance * clearance;
  };
  const long reach = static_cast<long>(std::ceil(clearance / resolution));
  const long width = grid.width_cells;
  const long height = grid.height_cells;
  // The cell the robot stands in counts for nothing: a plan from a start in an obstacle (a false
  // one, or an estimate that drifted into one) begins there on its way out, and asking again
  // would bring the same plan back.
  const long robot_c = static_cast<long>(std::floor((x_m - grid.origin_x_m) / resolution));
  const long robot_r = static_cast<long>(std::floor((z_m - grid.origin_z_m) / resolution));
  for (std::size_t k = index_; k < path_.size(); ++k) {
    const double px = path_[k].x_m;
    const double pz = path_[k].z_m;
    const long c0 = static_cast<long>(std::floor((px - grid.origin_x_m) / resolution));
    const long r0 = static_cast<long>(std::floor((pz - grid.origin_z_m) / resolution));
    for (long r = std::max(0L, r0 - reach); r <= std::min(height - 1, r0 + reach); ++r) {
      for (long c = std::max(0L, c0 - reach); c <= std::min(width - 1, c0 + reach); ++c) {
        const std::uint8_t cell = grid.cells[static_cast<std::size_t>(r) * grid.width_cells +
                                             static_cast<std::size_t>(c)];
        if (cell == OccupancyGrid::kUnknown || cell < OccupancyGrid::kBlocked) continue;
        if (c == robot_c && r == robot_r) continue;
        const bool under = c == c0 && r == r0;
        if (!under && !overlaps(px, pz, c, r)) continue;
        if (clearance > 0.0 && overlaps(x_m, z_m, c, r)) continue;
        return true;
      }
    }
  }
  return false;
}

double PathTracker::turn_rate(double heading_error) const {
  return std::clamp(parameters_.heading_gain_per_s * heading_error, -parameters_.max_rate_rad_per_s,
                    parameters_.max_rate_rad_per_s);
}

double PathTracker::heading_to_next(std::size_t index) const {
  const Waypoint& a = path_[index];
  const Waypoint& b = path_[index + 1];
  return std::atan2(b.z_m - a.z_m, b.x_m - a.x_m);
}

bool PathTracker::stops_at(std::size_t index, double theta_rad) const {
  if (index + 1 >= path_.size()) return true;
  return std::abs(wrap_angle(heading_to_next(index) - theta_rad)) >
         parameters_.heading_tolerance_rad;
}

double PathTracker::distance_to_stop(double to_target, double reach) const {
  double total = to_target;
  double heading = hold_heading_;
  for (std::size_t k = index_; k + 1 < path_.size() && total < reach; ++k) {
    if (stops_at(k, heading)) break;
    heading = heading_to_next(k);
    total += std::hypot(path_[k + 1].x_m - path_[k].x_m, path_[k + 1].z_m - path_[k].z_m);
  }
  return total;
}

double PathTracker::cross_track(double x_m, double z_m) const {
  // Before the first segment there is nothing to stray from: a fresh path starts at the robot.
  if (index_ == 0) return 0.0;
  const Waypoint& a = path_[index_ - 1];
  const Waypoint& b = path_[index_];
  const PlanarVector q = closest_point_on_segment({a.x_m, a.z_m}, {b.x_m, b.z_m}, {x_m, z_m});
  return std::hypot(x_m - q.x, z_m - q.z);
}

TrackerCommand PathTracker::stand_still(double x_m, double z_m) {
  TrackerCommand command;
  command.state = state_;
  command.waypoint_index = static_cast<std::uint32_t>(index_);
  if (!path_.empty()) {
    command.distance_to_target_m = std::hypot(path_[index_].x_m - x_m, path_[index_].z_m - z_m);
  }
  return command;
}

TrackerCommand PathTracker::update(double x_m, double z_m, double theta_rad) {
  if (state_ != TrackingState::kTranslating && state_ != TrackingState::kRotating) {
    return stand_still(x_m, z_m);
  }
  if (!hold_heading_set_) {
    hold_heading_ = theta_rad;  // until the first rotation, keep the heading the path found
    hold_heading_set_ = true;
  }
  const double deviation = cross_track(x_m, z_m);
  if (deviation > parameters_.max_deviation_m) {
    request_replan();
    return stand_still(x_m, z_m);
  }
  // At most one waypoint change per step on the rotate side, but any number of pass-through
  // waypoints (turns within beta) on the translate side: the loop ends by returning.
  for (;;) {
    const Waypoint& target = path_[index_];
    const double dx = target.x_m - x_m, dz = target.z_m - z_m;
    const double distance = std::hypot(dx, dz);
    TrackerCommand command;
    command.waypoint_index = static_cast<std::uint32_t>(index_);
    command.distance_to_target_m = distance;
    command.cross_track_error_m = deviation;
    if (phase_ == Phase::kTranslate && distance <= parameters_.arrival_radius_m) {
      if (index_ + 1 == path_.size()) {
        state_ = TrackingState::kGoalReached;
        command.state = state_;
        return command;
      }
      phase_ = Phase::kRotate;
    }
    if (phase_ == Phase::kRotate) {
      const double desired = heading_to_next(index_);
      const double error = wrap_angle(desired - theta_rad);
      if (std::abs(error) > parameters_.heading_tolerance_rad) {
        state_ = TrackingState::kRotating;
        command.state = state_;
        command.twist.omega_rad_per_s = turn_rate(error);
        return command;
      }
      hold_heading_ = desired;
      ++index_;
      phase_ = Phase::kTranslate;
      continue;
    }
    state_ = TrackingState::kTranslating;
    // Fig. 4's approach, d / T (T = approach_time), capped by constant braking, sqrt(2 a_b d).
    // d / T brakes at v / T, which is 2 a_b where the two meet (v = 2 a_b T): with a_b 0.4 of the
    // node's slew limit, neither part asks for more than the limit lets through. Past `reach`
    // both exceed kp1, so the walk along the path is bounded by the braking distance, not by
    // the path's length.
    const double cruise = parameters_.speed_m_per_s;
    const double braking = parameters_.braking_deceleration_m_per_s2;
    const double reach =
        std::max(cruise * cruise / (2.0 * braking), cruise * parameters_.approach_time_s);
    const double to_stop = distance_to_stop(distance, reach);
    const double speed = std::min(
        {cruise, to_stop / parameters_.approach_time_s, std::sqrt(2.0 * braking * to_stop)});
    const PlanarVector velocity =
        robot_from_world(theta_rad, {speed * dx / distance, speed * dz / distance});
    command.state = state_;
    command.twist = {velocity.x, velocity.z, turn_rate(wrap_angle(hold_heading_ - theta_rad))};
    return command;
  }
}

}  // namespace omniflow::control
