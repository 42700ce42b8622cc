// What the mission measures and draws: tracking error against the planned path (eq. 11) and
// a picture of the run. Plain code, tested without the framework.
#pragma once

#include <cstddef>
#include <cstdint>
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
std::vector<Goal> load_goals(const std::filesystem::path& file, bool allow_empty = false);

/// A built map against the true one: the paper's Table I (the extents of eq. 5 over the blocked
/// cells, length along x, width along z, their errors and the error of their ratio) and the
/// blocked cells' precision and recall.
struct MapScore {
  struct Extents {
    bool any = false;                      ///< Any blocked cell at all.
    std::int64_t x_min = 0, x_max = 0;     ///< Eq. 5's h of the blocked cells, min and max.
    std::int64_t z_min = 0, z_max = 0;     ///< Eq. 5's v.
    double length_m = 0.0, width_m = 0.0;  ///< (max - min + 1) cells, along x and z.
  };
  Extents built, truth;
  double length_error = 0.0, width_error = 0.0, ratio_error = 0.0;  ///< Relative, |.|.
  std::size_t built_blocked = 0;    ///< Blocked cells of the built map.
  std::size_t true_positives = 0;   ///< ...with a true blocked cell within the tolerance.
  std::size_t visible_surface = 0;  ///< True obstacle-surface cells in sight of the path.
  std::size_t surface_found = 0;    ///< ...with a built blocked cell within the tolerance.
  double precision() const { return built_blocked ? double(true_positives) / built_blocked : 0.0; }
  double recall() const { return visible_surface ? double(surface_found) / visible_surface : 0.0; }
};

/// Scores `built` against `truth` (both world frame; resolutions may differ).
/// - Precision: the share of built blocked cells with a true blocked cell whose centre is within
///   `tolerance_cells` built cells (Chebyshev) of theirs.
/// - Recall: of the true obstacle-surface cells (blocked, with a free 4-neighbour) that a
///   camera on the true path could have seen (within `sight_range_m` of a path sample, with no
///   true blocked cell on the straight line between), the share with a built blocked cell within
///   the tolerance. Field of view is not modelled: the robot turns in place at every cell.
MapScore score_map(const OccupancyGrid& built, const OccupancyGrid& truth,
                   std::span<const Point> true_path, double sight_range_m, int tolerance_cells = 1);

struct Picture {
  const OccupancyGrid* grid = nullptr;
  /// The true map, when known: its obstacles are drawn under the built map's (true and found:
  /// dark; true, not found: pink; found, not true: orange).
  const OccupancyGrid* reference = nullptr;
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
