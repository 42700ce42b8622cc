// Occupancy grid mapping from keyframe points (paper section II.C, eq. 4-5), with free space
// carved along the camera rays. A plain class: the node, the tests and the benchmark drive it.
#pragma once

#include <cmath>
#include <cstdint>
#include <map>
#include <span>
#include <vector>

#include "omniflow/messages.hpp"

namespace omniflow::grid_mapping {

/// How a cell's evidence becomes free, blocked or unknown.
enum class MapRule : std::uint8_t {
  /// Section II.C to the letter: a cell holding more than T1 points is blocked, every other cell
  /// inside the extents of eq. 5 is free. Nothing is unknown.
  kPaperCount,
  /// Log-odds of the points that fell in a cell (hits) and the rays that crossed it on their way
  /// to a point beyond (misses): blocked, free, or unknown while the evidence is weak either way.
  kEvidence,
};

struct MapperSettings final {
  MapRule rule = MapRule::kEvidence;
  double resolution_m = 0.1;   ///< H = V of eq. 5, metres.
  double min_height_m = 0.05;  ///< Points lower than this above the floor are floor.
  double max_height_m = 0.5;   ///< Points higher than this pass over the robot.
  double max_range_m = 6.0;    ///< Points farther from their viewpoint are left out.
  /// Points this far below the floor are depth errors, left out (not floor evidence).
  double floor_tolerance_m = 0.05;
  /// A ray is free evidence only up to this ground distance before its point, plus
  /// `carve_margin_fraction` of its range: the point's position is uncertain along the ray.
  double carve_margin_m = 0.15;
  double carve_margin_fraction = 0.05;
  /// Within one keyframe, a cell that holds points takes none of that keyframe's misses.
  bool keyframe_hits_first = true;
  int blocked_count = 3;          ///< T1 of the paper's rule: blocked when hits > T1.
  double hit_log_odds = 0.85;     ///< Evidence of one point in a cell.
  double miss_log_odds = -0.2;    ///< Evidence of one ray through a cell.
  double blocked_log_odds = 2.0;  ///< Evidence at or above this: blocked.
  double free_log_odds = -0.6;    ///< Evidence at or below this: free.
  /// Beyond the evidence: a cell is blocked only once this many keyframes put points in it
  /// (until then it is unknown). One keyframe's depths that converged wrong land as specks of a
  /// few points each; a surface is seen again from the next keyframes.
  std::uint32_t blocked_min_keyframes = 1;
  double growth_margin_m = 2.0;  ///< The grid grows by at least this much when it must.
  /// Only the newest this many keyframes (by index) count; 0: all of them. VO drifts, so
  /// what it mapped long ago is in a frame the current pose has left.
  std::uint32_t window_keyframes = 0;
  /// Extents the grid covers from the start (world frame); empty when max <= min. The planner can
  /// plan only to goals inside the grid, so a graph gives the building's footprint here.
  double initial_min_x_m = 0.0, initial_min_z_m = 0.0;
  double initial_max_x_m = 0.0, initial_max_z_m = 0.0;
};

/// Whether a point (world frame, y down) is an obstacle point: inside the height band and within
/// the range of its viewpoint. The map counts these as hits and the matcher matches them, so the
/// two agree on what an obstacle is.
inline bool is_obstacle_point(const MapperSettings& settings, const Point3& viewpoint,
                              const Point3& point) {
  const double height = -point.y_m;
  const double range = std::hypot(point.x_m - viewpoint.x_m, point.z_m - viewpoint.z_m);
  // Written so that a NaN anywhere fails every comparison and the point is left out.
  return height >= settings.min_height_m && height <= settings.max_height_m &&
         range <= settings.max_range_m;
}

/// The lattice of eq. 5: cell (h, v) = (floor(x / H), floor(z / V)), in whole cells of the world.
struct CellIndex final {
  std::int32_t h = 0, v = 0;
  friend bool operator==(const CellIndex&, const CellIndex&) = default;
};

/// What one keyframe added to a cell.
struct CellEvidence final {
  CellIndex cell;
  std::uint32_t hits = 0, misses = 0;
  /// In a cell's totals: how many keyframes put hits in it (one keyframe's entry: unused).
  std::uint32_t hit_keyframes = 0;
};

/// Points P_world (eq. 4, world frame of messages.hpp: floor at y = 0, y down, metres) in,
/// occupancy out. Each keyframe's contribution is kept, so that a keyframe published again (its
/// pose refined) replaces its first contribution instead of adding to it.
class OccupancyMapper final {
 public:
  /// Throws std::invalid_argument for settings that cannot make a map.
  explicit OccupancyMapper(const MapperSettings& settings);

  /// Adds (or replaces) keyframe `keyframe_id`'s points seen from `viewpoint`.
  /// Returns the number of points that counted as obstacle hits.
  std::size_t integrate(std::uint32_t keyframe_id, const Point3& viewpoint,
                        std::span<const Point3> points);

  /// The grid as the planner takes it (OccupancyGrid cell codes), world frame.
  void fill(OccupancyGrid& grid) const;

  /// Totals of a cell (zero outside the grid).
  CellEvidence evidence(CellIndex cell) const;
  /// The cell's class as fill() gives it.
  std::uint8_t classify(CellIndex cell) const;

  CellIndex origin() const { return origin_; }  ///< Lower-left cell of the grid.
  std::int32_t width_cells() const { return width_; }
  std::int32_t height_cells() const { return height_; }
  std::size_t keyframes() const { return contributions_.size(); }
  std::size_t keyframes_forgotten() const { return forgotten_; }
  std::size_t points_integrated() const { return points_integrated_; }
  const MapperSettings& settings() const { return settings_; }

  /// The cell holding world point (x, z).
  CellIndex cell_of(double x_m, double z_m) const;

 private:
  std::uint8_t classify_totals(std::uint32_t hits, std::uint32_t misses,
                               std::uint32_t hit_keyframes) const;
  void apply(const std::vector<CellEvidence>& evidence, int sign);
  void cover(CellIndex low, CellIndex high);
  void check_size(CellIndex low, CellIndex high) const;
  static constexpr std::int64_t kMaxCells = 100'000'000;
  void collect(const Point3& viewpoint, std::span<const Point3> points,
               std::vector<CellEvidence>& out, std::size_t& hits) const;

  MapperSettings settings_;
  CellIndex origin_;
  std::int32_t width_ = 0, height_ = 0;
  std::vector<std::uint32_t> hits_, misses_, hit_keyframes_;
  std::map<std::uint32_t, std::vector<CellEvidence>> contributions_;
  std::size_t points_integrated_ = 0;
  std::size_t forgotten_ = 0;
};

}  // namespace omniflow::grid_mapping
