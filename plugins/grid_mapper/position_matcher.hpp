// Beyond the paper: a keyframe's obstacle points matched against the map that older keyframes
// built, so that VO's position can be pulled back onto what it mapped before (README.md,
// "Matching keyframes to the map"). A plain class: the node and the tests drive it.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "occupancy_mapper.hpp"
#include "omniflow/messages.hpp"

namespace omniflow::grid_mapping {

struct MatcherSettings final {
  double search_m = 0.3;  ///< Offsets tried: the square [-search_m, search_m]^2, world x and z.
  double step_m = 0.01;   ///< The finest step of the search.
  /// A point counts as on a mapped surface within this distance of a blocked cell's centre;
  /// farther, it costs the same wherever it goes (a surface the reference has not seen).
  double inlier_distance_m = 0.15;
  /// A direction is corrected only when at least this many matched points constrain it (the
  /// eigenvalue of the sum of their unit distance gradients' outer products): the faces along
  /// an aisle say where across it the robot is, not where along it.
  double min_constraining_points = 40.0;
  int max_points = 1000;  ///< More points than this are thinned by a fixed stride.
};

/// The offset that moves a point set onto the reference's blocked cells, along the directions
/// the set constrains. World frame (x, z), metres.
struct PositionMatch final {
  bool valid = false;
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();  ///< To add to the set's (and VO's) x, z.
  int points = 0;                                    ///< Points matched (after thinning).
  int inliers_before = 0;                            ///< Within inlier_distance_m at zero offset...
  int inliers_after = 0;                             ///< ...and at the offset found.
  int constrained_directions = 0;  ///< 0, 1 (a face) or 2 (a corner, or two faces).
};

/// Truncated least squares of the distance to the nearest blocked cell, searched exhaustively on
/// a coarse then a fine lattice of offsets (no local minimum within the window is missed), then
/// projected onto the directions that the matched points' distance gradients constrain.
class PositionMatcher final {
 public:
  /// Throws std::invalid_argument for settings that cannot match.
  explicit PositionMatcher(const MatcherSettings& settings);

  /// The reference map: its blocked cells' Euclidean distance field. False when it has none.
  bool set_reference(const OccupancyGrid& grid);
  bool has_reference() const { return !distance_.empty(); }

  /// Ground points (x, z), world frame, metres.
  PositionMatch match(std::span<const Eigen::Vector2d> points) const;

  /// Distance from (x, z) to the nearest blocked cell's centre, metres, bilinear between cell
  /// centres; inlier_distance_m outside the grid.
  double distance(double x_m, double z_m) const;

 private:
  double cost(std::span<const Eigen::Vector2d> points, const Eigen::Vector2d& offset,
              int* inliers) const;

  MatcherSettings settings_;
  std::vector<float> distance_;  ///< Metres, row-major like OccupancyGrid::cells.
  int width_ = 0, height_ = 0;
  double resolution_m_ = 0.0, origin_x_m_ = 0.0, origin_z_m_ = 0.0;
};

/// Each keyframe's newest set matched against the map of the keyframes at least `lag` older
/// (the recent ones share the current drift: matched against them, a set would say "no offset").
/// A keyframe's last set joins that map once `lag` newer keyframes came; a set sent again for a
/// keyframe already in it replaces it there.
class OlderMapMatcher final {
 public:
  /// Throws std::invalid_argument for settings that cannot map or match, or a lag of 0.
  OlderMapMatcher(const MapperSettings& mapper, const MatcherSettings& matcher,
                  std::uint32_t lag_keyframes);

  /// Nothing for a set of a keyframe older than the newest seen, or before the older map has a
  /// blocked cell; otherwise the match of the set's obstacle points (the mapper's height band
  /// and range).
  std::optional<PositionMatch> add(const PointSet& set);

  std::size_t reference_keyframes() const { return reference_.keyframes(); }

 private:
  MapperSettings mapper_settings_;
  std::uint32_t lag_;
  OccupancyMapper reference_;
  PositionMatcher matcher_;
  std::map<std::uint32_t, PointSet> pending_;  ///< The latest set of each recent keyframe.
  std::uint32_t reference_below_ = 0;          ///< Keyframes below this index are in it.
  std::uint32_t newest_keyframe_ = 0;
  bool reference_changed_ = false;
  OccupancyGrid reference_grid_;
  std::vector<Eigen::Vector2d> obstacle_points_;
};

}  // namespace omniflow::grid_mapping
