// Heading from the building's lines, beyond the paper: a warehouse is a Manhattan world (rack
// beams, shelf edges, brick rows and the foot of every wall run along two perpendicular
// horizontal axes). To a level camera, a horizontal line of direction psi (camera frame, from the
// optical axis) projects through the vanishing point (cx + fx tan psi, cy) on the horizon, so an
// edge pixel's position and direction give the direction of the world line it lies on, with no
// depth needed. Turned into the world frame by the keyframe's heading, the edges of the
// building's lines cluster at its axes; their offset from the axes is the heading's error,
// measured against something that does not drift. README.md ("Heading from the building's
// lines") gives the method and what it assumes.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

namespace omniflow::direct_vo {

/// What a measurement needs; angles in radians.
struct ManhattanSettings final {
  double axes_yaw_rad = 0.0;       ///< The building's axes: world x turned by this (about -y).
  double search_rad = 0.07;        ///< Largest heading error looked for (the peak must lie inside).
  double bin_rad = 0.0005;         ///< Histogram bin of the edges' heading errors.
  double smoothing_rad = 0.003;    ///< Gaussian the histogram is smoothed with.
  double min_vertical_rad = 0.15;  ///< Image edges nearer vertical than this are left out.
  double max_sensitivity = 4.0;    ///< Edges whose direction error grows more than this fold.
  int min_edges = 40;              ///< Edges that a measurement needs.
  double min_contrast = 1.0;       ///< Peak over the mean of the smoothed histogram, minus 1.
};

/// One keyframe's heading error as its lines show it.
struct HeadingMeasurement final {
  double error_rad = 0.0;  ///< The keyframe's heading minus the one its lines show.
  double contrast = 0.0;   ///< Peak over the mean of the smoothed histogram, minus 1.
  int edges = 0;           ///< Edges that voted.
};

/// The edges of one image vote for the heading error. For an edge pixel at normalised image
/// coordinates (x, y) with tangent t (normalised units), the plane through the optical centre
/// and the edge has normal n = (x, y, 1) x (t_x, t_y, 0); the horizontal direction
/// (sin psi, 0, cos psi) in it has tan psi = -n_z / n_x, and its world direction is the camera's
/// heading minus psi. Each edge's offset of that from the nearest building axis (modulo 90 deg)
/// goes into a histogram with linear binning, weighted down where a small error of the edge's
/// direction moves psi much (near the horizon); the smoothed histogram's peak, refined by a
/// parabola, is the measurement. Image-vertical edges (the world's verticals) are left out.
class ManhattanHeading final {
 public:
  /// Allocates for up to `max_edges` edges; nothing allocates after.
  ManhattanHeading(const ManhattanSettings& settings, std::size_t max_edges);

  void clear() { directions_.clear(), weights_.clear(); }
  /// An edge pixel at normalised coordinates (x, y), tangent (t_x, t_y) in normalised units,
  /// with a weight (its coherence). Edges that cannot tell a heading are dropped here.
  void add_edge(double x, double y, double tangent_x, double tangent_y, double weight);
  /// The heading error of a camera whose heading (world frame, theta of messages.hpp) is
  /// `camera_heading_rad`, from the edges added since clear(); nothing when too few edges, no
  /// clear peak, or a peak at the search's edge.
  std::optional<HeadingMeasurement> measure(double camera_heading_rad);

  std::size_t edges() const { return directions_.size(); }
  const ManhattanSettings& settings() const { return settings_; }

 private:
  ManhattanSettings settings_;
  std::vector<float> directions_;  ///< -psi of each edge: its world direction minus the heading.
  std::vector<float> weights_;
  std::vector<double> histogram_, smoothed_, kernel_;
};

}  // namespace omniflow::direct_vo
