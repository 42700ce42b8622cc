// OccupancyMapper against hand-computed grids: eq. 5's binning and T1, the height band, free
// space along the rays, a keyframe counted once, and extents that grow.
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>

#include "occupancy_mapper.hpp"

namespace {

using omniflow::OccupancyGrid;
using omniflow::Point3;
using omniflow::grid_mapping::CellIndex;
using omniflow::grid_mapping::MapperSettings;
using omniflow::grid_mapping::MapRule;
using omniflow::grid_mapping::OccupancyMapper;

/// A point `height_m` above the floor (the world's y points down).
Point3 at(double x_m, double z_m, double height_m) {
  return {static_cast<float>(x_m), static_cast<float>(-height_m), static_cast<float>(z_m)};
}

std::uint8_t cell_in(const OccupancyGrid& grid, CellIndex cell) {
  const auto h = static_cast<std::int64_t>(std::llround(grid.origin_x_m / grid.resolution_m));
  const auto v = static_cast<std::int64_t>(std::llround(grid.origin_z_m / grid.resolution_m));
  const std::int64_t c = cell.h - h, r = cell.v - v;
  REQUIRE(c >= 0);
  REQUIRE(r >= 0);
  REQUIRE(c < grid.width_cells);
  REQUIRE(r < grid.height_cells);
  return grid.cells[static_cast<std::size_t>(r * grid.width_cells + c)];
}

}  // namespace

TEST_CASE("Eq. 5 bins points by floor(x / H), floor(z / V), and T1 blocks a cell") {
  MapperSettings s;
  s.rule = MapRule::kPaperCount;
  s.resolution_m = 0.5;
  s.blocked_count = 2;  // T1
  s.growth_margin_m = 0.0;
  OccupancyMapper mapper(s);
  // Three points in cell (2, 1) = (floor(1.2 / 0.5), floor(0.7 / 0.5)); two in (-1, 0).
  const std::vector<Point3> points{at(1.2, 0.7, 0.2), at(1.4, 0.55, 0.3), at(1.01, 0.99, 0.2),
                                   at(-0.3, 0.1, 0.2), at(-0.01, 0.49, 0.2)};
  const Point3 viewpoint = at(0.1, 0.1, 0.3);
  CHECK(mapper.integrate(0, viewpoint, points) == 5);
  CHECK(mapper.evidence({2, 1}).hits == 3);
  CHECK(mapper.evidence({-1, 0}).hits == 2);
  CHECK(mapper.classify({2, 1}) == OccupancyGrid::kBlocked);  // 3 > T1
  CHECK(mapper.classify({-1, 0}) == OccupancyGrid::kFree);    // 2 is not > T1
  // The extents of eq. 5: X_min..X_max and Z_min..Z_max of the cells, viewpoint included.
  CHECK(mapper.origin() == CellIndex{-1, 0});
  CHECK(mapper.width_cells() == 4);   // h = -1 .. 2
  CHECK(mapper.height_cells() == 2);  // v = 0 .. 1
  OccupancyGrid grid;
  mapper.fill(grid);
  CHECK(grid.origin_x_m == Approx(-0.5));
  CHECK(grid.origin_z_m == Approx(0.0));
  CHECK(grid.resolution_m == 0.5);
  CHECK(cell_in(grid, {2, 1}) == OccupancyGrid::kBlocked);
  std::size_t blocked = 0;
  for (const auto c : grid.cells)
    blocked += c == OccupancyGrid::kBlocked ? 1 : 0;
  CHECK(blocked == 1);
}

TEST_CASE("Only points within the height band are obstacles") {
  MapperSettings s;
  s.rule = MapRule::kPaperCount;
  s.blocked_count = 0;
  s.min_height_m = 0.05;
  s.max_height_m = 0.5;
  OccupancyMapper mapper(s);
  const Point3 viewpoint = at(0.05, 0.05, 0.3);
  mapper.integrate(0, viewpoint,
                   std::vector<Point3>{at(1.05, 0.05, 0.0),    // floor
                                       at(1.05, 1.05, 0.04),   // floor, just
                                       at(2.05, 0.05, 0.3),    // an obstacle
                                       at(2.05, 1.05, 0.5),    // the band's top
                                       at(3.05, 0.05, 0.51),   // over the robot
                                       at(3.05, 1.05, 2.0)});  // a rack's top shelf
  CHECK(mapper.classify(mapper.cell_of(1.05, 0.05)) == OccupancyGrid::kFree);
  CHECK(mapper.classify(mapper.cell_of(1.05, 1.05)) == OccupancyGrid::kFree);
  CHECK(mapper.classify(mapper.cell_of(2.05, 0.05)) == OccupancyGrid::kBlocked);
  CHECK(mapper.classify(mapper.cell_of(2.05, 1.05)) == OccupancyGrid::kBlocked);
  CHECK(mapper.classify(mapper.cell_of(3.05, 0.05)) == OccupancyGrid::kFree);
  CHECK(mapper.classify(mapper.cell_of(3.05, 1.05)) == OccupancyGrid::kFree);
  // A point too far from its viewpoint is left out altogether.
  MapperSettings near = s;
  near.max_range_m = 1.5;
  OccupancyMapper short_range(near);
  CHECK(short_range.integrate(0, viewpoint, std::vector<Point3>{at(2.05, 0.05, 0.3)}) == 0);
  CHECK(short_range.evidence(short_range.cell_of(2.05, 0.05)).hits == 0);
}

TEST_CASE(
    "Rays carve free space up to the margin before the point, under a high point only while low") {
  MapperSettings s;
  s.resolution_m = 0.1;
  s.hit_log_odds = 0.85;
  s.miss_log_odds = -0.2;
  s.blocked_log_odds = 2.0;
  s.free_log_odds = -0.6;
  s.carve_margin_m = 0.0;
  s.carve_margin_fraction = 0.0;
  OccupancyMapper mapper(s);
  const Point3 viewpoint = at(0.05, 0.05, 0.3);
  const std::vector<Point3> wall{at(1.05, 0.05, 0.2)};  // ten cells east, same row
  mapper.integrate(0, viewpoint, wall);
  for (int h = 0; h < 10; ++h) {
    CHECK(mapper.evidence({h, 0}).misses == 1);
    CHECK(mapper.evidence({h, 0}).hits == 0);
    CHECK(mapper.classify({h, 0}) == OccupancyGrid::kUnknown);  // -0.2: one ray is weak
  }
  CHECK(mapper.evidence({10, 0}).hits == 1);
  CHECK(mapper.evidence({10, 0}).misses == 0);
  CHECK(mapper.classify({10, 0}) == OccupancyGrid::kUnknown);  // 0.85 < 2
  CHECK(mapper.evidence({0, 1}).misses == 0);                  // off the ray
  for (std::uint32_t k = 1; k < 3; ++k)
    mapper.integrate(k, viewpoint, wall);
  CHECK(mapper.classify({5, 0}) == OccupancyGrid::kFree);      // 3 x -0.2 <= -0.6
  CHECK(mapper.classify({10, 0}) == OccupancyGrid::kBlocked);  // 3 x 0.85 >= 2
  CHECK(mapper.classify({0, 5}) == OccupancyGrid::kUnknown);   // never seen

  // The margin: 0.15 m + 5 % of the 1 m range leaves the ray's last 0.2 m alone, so the cells
  // left by x = 0.85 (0 to 7) are free evidence and 8 and 9 are not.
  MapperSettings with_margin = s;
  with_margin.carve_margin_m = 0.15;
  with_margin.carve_margin_fraction = 0.05;
  OccupancyMapper margin(with_margin);
  margin.integrate(0, viewpoint, wall);
  for (int h = 0; h < 8; ++h)
    CHECK(margin.evidence({h, 0}).misses == 1);
  CHECK(margin.evidence({8, 0}).misses == 0);
  CHECK(margin.evidence({9, 0}).misses == 0);
  CHECK(margin.evidence({10, 0}).hits == 1);
  // A margin longer than the ray: the point is a hit, and nothing is freed.
  with_margin.carve_margin_m = 2.0;
  OccupancyMapper long_margin(with_margin);
  long_margin.integrate(0, viewpoint, wall);
  CHECK(long_margin.evidence({0, 0}).misses == 0);
  CHECK(long_margin.evidence({10, 0}).hits == 1);

  // A point 3 m up and 2.7 m away: the ray leaves the band (0.5 m) at t = 0.2 / 2.7, 0.2 m
  // out, so cells 0 and 1 (left at x = 0.1 and 0.2) are free evidence and no others: cell 2
  // is only partly crossed below the band's top.
  OccupancyMapper high(s);
  high.integrate(0, viewpoint, std::vector<Point3>{at(2.75, 0.05, 3.0)});
  CHECK(high.evidence({0, 0}).misses == 1);
  CHECK(high.evidence({1, 0}).misses == 1);
  CHECK(high.evidence({2, 0}).misses == 0);
  CHECK(high.evidence({27, 0}).hits == 0);
}

TEST_CASE(
    "A surface seen a little long keeps its cell: margin, and hits before misses within a "
    "keyframe") {
  MapperSettings s;  // the defaults: margin 0.15 m + 5 %
  const Point3 viewpoint = at(0.05, 0.05, 0.3);
  // A wall in cell 10 (x 1.0-1.1), its points spread in depth by +-0.12 m, as VO's are.
  std::vector<Point3> wall;
  for (double x : {1.0, 1.03, 1.05, 1.08, 1.12, 1.15, 1.17, 1.2})
    wall.push_back(at(x, 0.05, 0.2));
  OccupancyMapper mapper(s);
  for (std::uint32_t k = 0; k < 3; ++k)
    mapper.integrate(k, viewpoint, wall);
  CHECK(mapper.evidence({10, 0}).misses == 0);
  CHECK(mapper.classify({10, 0}) == OccupancyGrid::kBlocked);
  CHECK(mapper.classify({11, 0}) == OccupancyGrid::kBlocked);
  CHECK(mapper.classify({5, 0}) == OccupancyGrid::kFree);
  // Without the margin, the points behind cell 10 free it as often as they hit it.
  s.carve_margin_m = 0.0;
  s.carve_margin_fraction = 0.0;
  OccupancyMapper bare(s);
  for (std::uint32_t k = 0; k < 3; ++k)
    bare.integrate(k, viewpoint, wall);
  CHECK(bare.evidence({10, 0}).hits == 12);   // four points a keyframe
  CHECK(bare.evidence({10, 0}).misses == 0);  // a keyframe's own hits outweigh its misses
  // From another keyframe, a ray through cell 10 to a point beyond does count against it.
  bare.integrate(9, viewpoint, std::vector<Point3>{at(1.55, 0.05, 0.2)});
  CHECK(bare.evidence({10, 0}).misses == 1);
  // The textbook model: the rays to the four points behind cell 10 free it, once a keyframe each.
  s.keyframe_hits_first = false;
  OccupancyMapper textbook(s);
  for (std::uint32_t k = 0; k < 3; ++k)
    textbook.integrate(k, viewpoint, wall);
  CHECK(textbook.evidence({10, 0}).hits == 12);
  CHECK(textbook.evidence({10, 0}).misses == 12);
}

TEST_CASE("A point far below the floor is a depth error, not free floor") {
  MapperSettings s;
  s.carve_margin_m = 0.0;
  s.carve_margin_fraction = 0.0;
  const Point3 viewpoint = at(0.05, 0.05, 0.3);
  OccupancyMapper mapper(s);
  // On the floor within 5 cm: the ray is free evidence.
  mapper.integrate(0, viewpoint, std::vector<Point3>{at(1.05, 0.05, -0.04)});
  CHECK(mapper.evidence({5, 0}).misses == 1);
  // 6 cm below it: nothing at all.
  mapper.integrate(1, viewpoint, std::vector<Point3>{at(1.05, 0.05, -0.06)});
  CHECK(mapper.evidence({5, 0}).misses == 1);
  CHECK(mapper.keyframes() == 2);
  s.floor_tolerance_m = 0.1;
  OccupancyMapper tolerant(s);
  tolerant.integrate(1, viewpoint, std::vector<Point3>{at(1.05, 0.05, -0.06)});
  CHECK(tolerant.evidence({5, 0}).misses == 1);
}

TEST_CASE("A ray visits a 4-connected chain of cells from its viewpoint to its point") {
  MapperSettings s;
  s.resolution_m = 0.1;
  s.max_range_m = 100.0;
  s.carve_margin_m = 0.0;  // the whole ray: this is about the traversal
  s.carve_margin_fraction = 0.0;
  std::mt19937 random(3);
  std::uniform_real_distribution<double> coordinate(-3.0, 3.0);
  for (int trial = 0; trial < 300; ++trial) {
    OccupancyMapper mapper(s);
    const Point3 viewpoint = at(coordinate(random), coordinate(random), 0.3);
    const Point3 point = at(coordinate(random), coordinate(random), 0.2);
    mapper.integrate(0, viewpoint, std::vector<Point3>{point});
    const CellIndex start = mapper.cell_of(viewpoint.x_m, viewpoint.z_m);
    const CellIndex end = mapper.cell_of(point.x_m, point.z_m);
    // Walk the marked cells from the start: each step goes to exactly one new neighbour.
    CellIndex cell = start;
    CellIndex previous{cell.h - 1000, cell.v};
    std::size_t steps = 0;
    const std::size_t expected =
        static_cast<std::size_t>(std::abs(end.h - start.h) + std::abs(end.v - start.v));
    while (!(cell == end) && steps <= expected) {
      int next_count = 0;
      CellIndex next{};
      for (const CellIndex d :
           {CellIndex{1, 0}, CellIndex{-1, 0}, CellIndex{0, 1}, CellIndex{0, -1}}) {
        const CellIndex n{cell.h + d.h, cell.v + d.v};
        if (n == previous) continue;
        const auto e = mapper.evidence(n);
        if (e.misses + e.hits > 0) {
          ++next_count;
          next = n;
        }
      }
      INFO("trial " << trial << " at (" << cell.h << ", " << cell.v << ")");
      REQUIRE(next_count == 1);
      previous = cell;
      cell = next;
      ++steps;
    }
    CHECK(steps == expected);  // the Manhattan distance: no cell skipped, none twice
    CHECK(mapper.evidence(end).hits == 1);
  }
}

TEST_CASE("A keyframe sent again replaces its first contribution") {
  MapperSettings s;
  OccupancyMapper mapper(s);
  const Point3 viewpoint = at(0.05, 0.05, 0.3);
  mapper.integrate(7, viewpoint, std::vector<Point3>{at(1.05, 0.05, 0.2), at(1.05, 0.05, 0.2)});
  CHECK(mapper.evidence({10, 0}).hits == 2);
  // Its pose refined: the points moved one cell north.
  mapper.integrate(7, viewpoint, std::vector<Point3>{at(1.05, 0.15, 0.2), at(1.05, 0.15, 0.2)});
  CHECK(mapper.evidence({10, 0}).hits == 0);
  CHECK(mapper.evidence({10, 1}).hits == 2);
  CHECK(mapper.evidence({5, 0}).misses == 2);  // two rays, counted once
  CHECK(mapper.keyframes() == 1);
  CHECK(mapper.points_integrated() == 2);
}

TEST_CASE("The grid starts at its initial extents and grows to what is seen, keeping cells") {
  MapperSettings s;
  s.resolution_m = 0.1;
  s.growth_margin_m = 1.0;
  s.initial_min_x_m = 0.0;
  s.initial_min_z_m = 0.0;
  s.initial_max_x_m = 2.0;
  s.initial_max_z_m = 1.0;
  OccupancyMapper mapper(s);
  CHECK(mapper.origin() == CellIndex{0, 0});
  CHECK(mapper.width_cells() == 20);
  CHECK(mapper.height_cells() == 10);
  mapper.integrate(0, at(0.55, 0.55, 0.3), std::vector<Point3>{at(1.55, 0.55, 0.2)});
  CHECK(mapper.width_cells() == 20);  // inside: no growth
  CHECK(mapper.evidence({15, 5}).hits == 1);
  mapper.integrate(1, at(1.55, 0.55, 0.3), std::vector<Point3>{at(5.05, 3.05, 0.2)});
  CHECK(mapper.origin() == CellIndex{0, 0});
  CHECK(mapper.width_cells() == 61);          // to cell 50, plus 10 cells of margin
  CHECK(mapper.height_cells() == 41);         // to cell 30, plus 10
  CHECK(mapper.evidence({15, 5}).hits == 1);  // kept in place
  CHECK(mapper.evidence({50, 30}).hits == 1);
  mapper.integrate(2, at(0.55, 0.55, 0.3), std::vector<Point3>{at(-0.95, 0.55, 0.2)});
  CHECK(mapper.origin() == CellIndex{-20, 0});  // cell -10, minus 10 of margin
  CHECK(mapper.evidence({15, 5}).hits == 1);
  CHECK(mapper.evidence({-10, 5}).hits == 1);
  OccupancyGrid grid;
  mapper.fill(grid);
  CHECK(grid.origin_x_m == Approx(-2.0));
  CHECK(grid.width_cells == 81);
}

TEST_CASE("Settings that cannot make a map are refused, and so is a point from far away") {
  MapperSettings s;
  s.resolution_m = 0.0;
  CHECK_THROWS_AS(OccupancyMapper(s), std::invalid_argument);
  s = {};
  s.min_height_m = 0.6;
  s.max_height_m = 0.5;
  CHECK_THROWS_AS(OccupancyMapper(s), std::invalid_argument);
  s = {};
  s.free_log_odds = 3.0;
  CHECK_THROWS_AS(OccupancyMapper(s), std::invalid_argument);
  s = {};
  s.max_range_m = 1e9;
  s.resolution_m = 0.01;
  OccupancyMapper mapper(s);
  CHECK_THROWS_AS(mapper.integrate(0, at(0, 0, 0.3), std::vector<Point3>{at(1e6, 1e6, 0.2)}),
                  std::runtime_error);
  // Not-a-number points are skipped, not binned.
  OccupancyMapper tolerant(MapperSettings{});
  const float nan = std::nanf("");
  CHECK(tolerant.integrate(0, at(0, 0, 0.3), std::vector<Point3>{{nan, 0.0F, 1.0F}}) == 0);
}

TEST_CASE("A window of keyframes forgets the oldest exactly") {
  MapperSettings s;
  s.window_keyframes = 2;
  OccupancyMapper windowed(s);
  s.window_keyframes = 0;
  OccupancyMapper everything(s);
  const Point3 viewpoint = at(0.05, 0.05, 0.3);
  // Keyframe k sees a point in cell (10 + k, 0).
  for (std::uint32_t k = 0; k < 4; ++k) {
    const std::vector<Point3> point{at(1.05 + 0.1 * k, 0.05, 0.2)};
    windowed.integrate(k, viewpoint, point);
    everything.integrate(k, viewpoint, point);
  }
  CHECK(windowed.keyframes() == 2);
  CHECK(windowed.keyframes_forgotten() == 2);
  CHECK(everything.keyframes() == 4);
  CHECK(windowed.evidence({10, 0}).hits == 0);
  CHECK(windowed.evidence({11, 0}).hits == 0);
  CHECK(windowed.evidence({12, 0}).hits == 1);
  CHECK(windowed.evidence({13, 0}).hits == 1);
  CHECK(everything.evidence({10, 0}).hits == 1);
  // What is left is what keyframes 2 and 3 alone make: nothing of 0 and 1 remains.
  MapperSettings fresh_settings;
  OccupancyMapper fresh(fresh_settings);
  for (std::uint32_t k = 2; k < 4; ++k)
    fresh.integrate(k, viewpoint, std::vector<Point3>{at(1.05 + 0.1 * k, 0.05, 0.2)});
  for (int h = 0; h < 15; ++h) {
    CHECK(windowed.evidence({h, 0}).hits == fresh.evidence({h, 0}).hits);
    CHECK(windowed.evidence({h, 0}).misses == fresh.evidence({h, 0}).misses);
  }
  // A refreshed old keyframe inside the window replaces itself; one older than the window is
  // forgotten as soon as it comes.
  windowed.integrate(3, viewpoint, std::vector<Point3>{at(1.05, 0.05, 0.2)});
  CHECK(windowed.evidence({13, 0}).hits == 0);
  CHECK(windowed.evidence({10, 0}).hits == 1);
  windowed.integrate(0, viewpoint, std::vector<Point3>{at(2.05, 0.05, 0.2)});
  CHECK(windowed.evidence({20, 0}).hits == 0);
  CHECK(windowed.keyframes() == 2);
}

TEST_CASE("blocked_min_keyframes keeps one keyframe's speck unknown until another sees it") {
  MapperSettings s;
  s.blocked_min_keyframes = 2;
  OccupancyMapper mapper(s);
  const Point3 viewpoint = at(0.05, 0.05, 0.3);
  // Four points of one keyframe in cell (10, 0): 4 x 0.85 is past blocked_log_odds 2.0.
  const std::vector<Point3> speck(4, at(1.05, 0.05, 0.2));
  mapper.integrate(0, viewpoint, speck);
  CHECK(mapper.evidence({10, 0}).hit_keyframes == 1);
  CHECK(mapper.classify({10, 0}) == OccupancyGrid::kUnknown);
  // The same keyframe sent again is still one keyframe.
  mapper.integrate(0, viewpoint, speck);
  CHECK(mapper.classify({10, 0}) == OccupancyGrid::kUnknown);
  // A second keyframe's one point there: two keyframes, and the evidence is past the threshold.
  mapper.integrate(1, at(0.05, 0.15, 0.3), std::vector<Point3>{at(1.05, 0.05, 0.2)});
  CHECK(mapper.evidence({10, 0}).hit_keyframes == 2);
  CHECK(mapper.classify({10, 0}) == OccupancyGrid::kBlocked);
  // Its pose refined away from the cell: one keyframe again.
  mapper.integrate(1, at(0.05, 0.15, 0.3), std::vector<Point3>{at(1.05, 0.25, 0.2)});
  CHECK(mapper.evidence({10, 0}).hit_keyframes == 1);
  CHECK(mapper.classify({10, 0}) == OccupancyGrid::kUnknown);
  // Weak evidence from two keyframes is not blocked: the count gates, it does not decide.
  OccupancyMapper weak(s);
  weak.integrate(0, viewpoint, std::vector<Point3>{at(1.05, 0.05, 0.2)});
  weak.integrate(1, viewpoint, std::vector<Point3>{at(1.05, 0.05, 0.2)});
  CHECK(weak.classify({10, 0}) == OccupancyGrid::kUnknown);  // 1.7 < 2.0
  // The grid that fill() gives agrees with classify(), and growing keeps the counts.
  mapper.integrate(2, viewpoint, std::vector<Point3>{at(1.05, 0.05, 0.2), at(-3.05, 0.05, 0.2)});
  CHECK(mapper.evidence({10, 0}).hit_keyframes == 2);
  OccupancyGrid grid;
  mapper.fill(grid);
  CHECK(cell_in(grid, {10, 0}) == OccupancyGrid::kBlocked);
  s.blocked_min_keyframes = 0;
  CHECK_THROWS_AS(OccupancyMapper(s), std::invalid_argument);
}
