// What the mission measures and draws: tracking error against the planned path (eq. 11) and
// a picture of the run. Plain code, tested without the framework.
#pragma once

#include <cstddef>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "omniflow/messages.hpp"

namespace omniflow::mission {

struct Point {
  double x_m = 0.0;
  double z_m = 0.0;
};

/// The point of the polyline's segments [first, last) (segment k joins waypoints k and k + 1)
/// nearest to p. A one-waypoint path is that waypoint.
Point nearest_on_path(std::span<const Waypoint> path, std::size_t first_segment,
                      std::size_t last_segment, Point p);

/// Eq. 11, the root mean square of the tracking error over N samples, from the true position
/// (x_k, z_k) to the desired position (x_k^d, z_k^d) on the planned path:
///
///     RMSE(x) = sqrt(1/N sum (x_k - x_k^d)^2),   RMSE(z) likewise,
///     RMSE(track) = sqrt(1/N sum ((x_k - x_k^d)^2 + (z_k - z_k^d)^2)).
class TrackingError final {
 public:
  void add(Point actual, Point desired) {
    const double dx = actual.x_m - desired.x_m, dz = actual.z_m - desired.z_m;
    sum_x_ += dx * dx;
    sum_z_ += dz * dz;
    ++samples_;
  }
  std::size_t samples() const { return samples_; }
  double rmse_x() const;
  double rmse_z() const;
  double rmse_track() const;

 private:
  double sum_x_ = 0.0;
  double sum_z_ = 0.0;
  std::size_t samples_ = 0;
};

struct Goal {
  std::string name;
  double x_m = 0.0;
  double z_m = 0.0;
  double theta_rad = 0.0;
};

/// Reads the goal list `goals: [{name, x_m, z_m, theta_rad}, ...]`. Throws std::runtime_error
/// naming the file, line and cause.
std::vector<Goal> load_goals(const std::filesystem::path& file);

struct Picture {
  const OccupancyGrid* grid = nullptr;
  std::span<const Point> planned;  ///< Waypoints of every plan, plans separated by NaN points.
  std::span<const Point> truth;
  std::span<const Point> estimate;
  std::span<const Goal> goals;
  std::span<const Point> collisions;
};

/// Draws the map (free white, blocked dark, unknown grey), plans (blue), the true trajectory
/// (green), the estimate (red), goals (numbered) and collisions, +z up, and writes a PNG.
/// Throws std::runtime_error if the file cannot be written.
void write_picture(const std::filesystem::path& file, const Picture& picture);

}  // namespace omniflow::mission
