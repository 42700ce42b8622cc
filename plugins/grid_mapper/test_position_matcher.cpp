// PositionMatcher: the offset that puts a shifted copy of a mapped surface back on it, only along
// the directions the surface constrains, and no answer where there is nothing to match.
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>

#include "position_matcher.hpp"

namespace {

using omniflow::OccupancyGrid;
using omniflow::grid_mapping::MatcherSettings;
using omniflow::grid_mapping::PositionMatch;
using omniflow::grid_mapping::PositionMatcher;

/// 10 x 10 m at 0.1 m, free, with the given cells blocked by a predicate on their centre.
template <class Blocked>
OccupancyGrid grid_where(Blocked blocked) {
  OccupancyGrid grid;
  grid.width_cells = grid.height_cells = 100;
  grid.resolution_m = 0.1;
  grid.cells.assign(100 * 100, OccupancyGrid::kFree);
  for (std::uint32_t r = 0; r < 100; ++r) {
    for (std::uint32_t c = 0; c < 100; ++c) {
      if (blocked(0.1 * c + 0.05, 0.1 * r + 0.05))
        grid.cells[r * 100 + c] = OccupancyGrid::kBlocked;
    }
  }
  return grid;
}

/// Points along the segment (x0, z0)-(x1, z1), every 2 cm, moved by (dx, dz), with N(0, noise).
void add_face(std::vector<Eigen::Vector2d>& points, double x0, double z0, double x1, double z1,
              double dx, double dz, double noise_m, std::mt19937& random) {
  std::normal_distribution<double> jitter(0.0, noise_m);
  const int n = static_cast<int>(std::hypot(x1 - x0, z1 - z0) / 0.02);
  for (int i = 0; i <= n; ++i) {
    const double t = static_cast<double>(i) / n;
    points.emplace_back(x0 + t * (x1 - x0) + dx + jitter(random),
                        z0 + t * (z1 - z0) + dz + jitter(random));
  }
}

// A rack as VO maps it: its faces, one cell thick, the cells whose centres lie on the outline of
// [3.05, 6.95] x [4.05, 5.95] (its inside is never seen).
bool rack(double x, double z) {
  const bool inside = x > 3.0 && x < 7.0 && z > 4.0 && z < 6.0;
  const bool interior = x > 3.1 && x < 6.9 && z > 4.1 && z < 5.9;
  return inside && !interior;
}

}  // namespace

TEST_CASE("a shifted view of a rack's corner is moved back onto it in x and z") {
  PositionMatcher matcher({});
  REQUIRE(matcher.set_reference(grid_where(rack)));
  std::mt19937 random(3);
  for (const auto& [dx, dz] : {std::pair{0.12, -0.07}, std::pair{-0.2, 0.15}, std::pair{0.0, 0.0},
                               std::pair{0.05, 0.22}}) {
    CAPTURE(dx, dz);
    // The south face (z = 4.05, the blocked cells' centres) and the west face (x = 3.05).
    std::vector<Eigen::Vector2d> points;
    add_face(points, 3.05, 4.05, 6.95, 4.05, dx, dz, 0.01, random);
    add_face(points, 3.05, 4.05, 3.05, 5.95, dx, dz, 0.01, random);
    const PositionMatch match = matcher.match(points);
    REQUIRE(match.valid);
    CHECK(match.constrained_directions == 2);
    CHECK(match.offset.x() == Approx(-dx).margin(0.02));
    CHECK(match.offset.y() == Approx(-dz).margin(0.02));
    CHECK(match.inliers_after >= match.inliers_before);
  }
}

TEST_CASE("a long face alone is corrected across it and not along it") {
  PositionMatcher matcher({});
  REQUIRE(matcher.set_reference(grid_where(rack)));
  std::mt19937 random(5);
  std::vector<Eigen::Vector2d> points;
  // The middle of the south face, seen 0.1 m too far north and 0.15 m too far east.
  add_face(points, 4.0, 4.05, 6.0, 4.05, 0.15, 0.1, 0.01, random);
  const PositionMatch match = matcher.match(points);
  REQUIRE(match.valid);
  CHECK(match.constrained_directions == 1);
  CHECK(match.offset.y() == Approx(-0.1).margin(0.02));
  CHECK(match.offset.x() == Approx(0.0).margin(1e-9));
}

TEST_CASE("no match without a reference, without points near it, or beyond the search window") {
  MatcherSettings settings;
  PositionMatcher matcher(settings);
  const std::vector<Eigen::Vector2d> near_rack{{4.0, 4.0}, {5.0, 4.0}};
  CHECK_FALSE(matcher.match(near_rack).valid);  // no reference yet
  CHECK_FALSE(matcher.set_reference(grid_where([](double, double) { return false; })));
  CHECK_FALSE(matcher.has_reference());
  REQUIRE(matcher.set_reference(grid_where(rack)));
  std::mt19937 random(7);
  // Far from every blocked cell: nothing to say.
  std::vector<Eigen::Vector2d> open_floor;
  add_face(open_floor, 1.0, 8.0, 9.0, 8.0, 0.0, 0.0, 0.01, random);
  CHECK_FALSE(matcher.match(open_floor).valid);
  // Too few points to constrain a direction (min_constraining_points 40).
  std::vector<Eigen::Vector2d> few;
  add_face(few, 4.0, 4.05, 4.4, 4.05, 0.0, 0.05, 0.0, random);
  REQUIRE(few.size() < 40);
  CHECK_FALSE(matcher.match(few).valid);
  // The south face 0.4 m off, beyond the 0.3 m window but within its reach (the inlier distance
  // 0.15 m): the best offset lies on the window's edge, and the true one may lie beyond.
  std::vector<Eigen::Vector2d> far_off;
  add_face(far_off, 3.5, 4.05, 6.5, 4.05, 0.0, -0.4, 0.0, random);
  const PositionMatch match = matcher.match(far_off);
  CHECK_FALSE(match.valid);
  CHECK(match.offset.isZero());
  // The same face 0.2 m off is inside the window, and corrected.
  std::vector<Eigen::Vector2d> near_off;
  add_face(near_off, 3.5, 4.05, 6.5, 4.05, 0.0, -0.2, 0.0, random);
  const PositionMatch near_match = matcher.match(near_off);
  REQUIRE(near_match.valid);
  CHECK(near_match.offset.y() == Approx(0.2).margin(0.02));
}

TEST_CASE("the search window's declared edges: 2 cm finds a 1 cm offset and 1 m one of 0.8 m") {
  std::mt19937 random(11);
  for (const auto& [search, shift] : {std::pair{0.02, 0.01}, std::pair{1.0, 0.8}}) {
    CAPTURE(search, shift);
    MatcherSettings settings;
    settings.search_m = search;
    settings.inlier_distance_m = std::max(0.15, 0.5 * search);  // reaches a face 0.8 m off
    PositionMatcher matcher(settings);
    REQUIRE(matcher.set_reference(grid_where(rack)));
    std::vector<Eigen::Vector2d> points;
    add_face(points, 3.05, 4.05, 6.95, 4.05, shift, -shift, 0.0, random);
    add_face(points, 3.05, 4.05, 3.05, 5.95, shift, -shift, 0.0, random);
    const PositionMatch match = matcher.match(points);
    REQUIRE(match.valid);
    CHECK(match.offset.x() == Approx(-shift).margin(0.011));
    CHECK(match.offset.y() == Approx(shift).margin(0.011));
  }
}

TEST_CASE("the matcher refuses settings that cannot match") {
  MatcherSettings s;
  s.step_m = 0.0;
  CHECK_THROWS_AS(PositionMatcher(s), std::invalid_argument);
  s = {};
  s.search_m = 0.001;  // below the step
  CHECK_THROWS_AS(PositionMatcher(s), std::invalid_argument);
  s = {};
  s.inlier_distance_m = 0.0;
  CHECK_THROWS_AS(PositionMatcher(s), std::invalid_argument);
  s = {};
  s.max_points = 0;
  CHECK_THROWS_AS(PositionMatcher(s), std::invalid_argument);
}

TEST_CASE("the distance field is the distance to the nearest blocked cell's centre") {
  PositionMatcher matcher({});
  REQUIRE(matcher.set_reference(grid_where(rack)));
  CHECK(matcher.distance(5.05, 4.05) == Approx(0.0).margin(1e-6));   // on a blocked centre
  CHECK(matcher.distance(5.05, 3.95) == Approx(0.1).margin(1e-4));   // one cell south
  CHECK(matcher.distance(5.05, 3.90) == Approx(0.15).margin(1e-4));  // capped at the inliers'
  CHECK(matcher.distance(-5.0, -5.0) == Approx(0.15));               // outside the grid
}

namespace {

using omniflow::PointSet;
using omniflow::grid_mapping::MapperSettings;
using omniflow::grid_mapping::OlderMapMatcher;

/// Keyframe `index`'s view of a wall along x at z = 5.05 (0.2-0.4 m high, in the mapper's band)
/// and of its west end at x = 3.05, from (x_view, 3), shifted by (dx, dz) as a drifted VO would.
PointSet wall_view(std::uint32_t index, double x_view, double dx, double dz) {
  PointSet set;
  set.header.sequence_number = index;
  set.header.frame = omniflow::Frame::kWorld;
  set.viewpoint = {static_cast<float>(x_view + dx), -0.3F, static_cast<float>(3.0 + dz)};
  for (int i = 0; i <= 150; ++i) {
    for (const float height : {0.2F, 0.4F}) {
      set.points.push_back(
          {static_cast<float>(3.05 + 0.02 * i + dx), -height, static_cast<float>(5.05 + dz)});
      if (i <= 50)
        set.points.push_back(
            {static_cast<float>(3.05 + dx), -height, static_cast<float>(5.05 - 0.02 * i + dz)});
    }
  }
  return set;
}

}  // namespace

TEST_CASE("a keyframe is matched against the keyframes at least the lag older, not the recent") {
  const std::uint32_t lag = GENERATE(1U, 3U);
  INFO("lag " << lag);
  OlderMapMatcher matcher(MapperSettings{}, MatcherSettings{}, lag);
  // Keyframes 0 .. lag - 1 see the wall where it is: nothing older to match against.
  for (std::uint32_t k = 0; k < lag; ++k)
    CHECK_FALSE(matcher.add(wall_view(k, 3.5, 0.0, 0.0)));
  // Keyframe `lag` drifted by (0.1, -0.08): keyframe 0 is older by the lag, and says so.
  const auto drifted = matcher.add(wall_view(lag, 3.5, 0.1, -0.08));
  REQUIRE(drifted);
  REQUIRE(drifted->valid);
  CHECK(drifted->constrained_directions == 2);
  CHECK(drifted->offset.x() == Approx(-0.1).margin(0.02));
  CHECK(drifted->offset.y() == Approx(0.08).margin(0.02));
  CHECK(matcher.reference_keyframes() == 1);
  // Sent again with the same drift (a refined version of the newest keyframe): the same answer,
  // its first version being in no reference.
  const auto again = matcher.add(wall_view(lag, 3.5, 0.1, -0.08));
  REQUIRE(again);
  CHECK(again->offset.isApprox(drifted->offset));
  // A set of an older keyframe than the newest: VO is past it, no answer.
  if (lag > 1) CHECK_FALSE(matcher.add(wall_view(lag - 1, 3.5, 0.0, 0.0)));
  // The drifted keyframes join the reference in their turn, lag keyframes later.
  for (std::uint32_t k = lag + 1; k <= 2 * lag; ++k)
    matcher.add(wall_view(k, 3.5, 0.1, -0.08));
  CHECK(matcher.reference_keyframes() == lag + 1);
}

TEST_CASE("the older map's matcher refuses a lag of 0") {
  CHECK_THROWS_AS(OlderMapMatcher(MapperSettings{}, MatcherSettings{}, 0), std::invalid_argument);
}
