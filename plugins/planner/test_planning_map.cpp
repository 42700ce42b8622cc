// The planner's incremental map: after any sequence of changed occupancy grids it holds exactly
// what a rebuild from the last grid would (the node's former pass: threshold, unknown cells
// near obstacles, inflation), including the search's tables.
#include <random>
#include <stdexcept>
#include <vector>

#include <catch2/catch.hpp>

#include "planning_map.hpp"

using namespace omniflow::planning;

namespace {

/// The rules applied from scratch, with inflate(): the reference.
Grid rebuild(const std::vector<std::uint8_t>& values, int width, int height,
             const PlanningRules& rules, Grid& mapped) {
  Grid grid(width, height);
  for (std::size_t i = 0; i < values.size(); ++i) {
    const bool blocked = values[i] == PlanningMap::kUnknown ? rules.unknown_is_blocked
                                                            : values[i] >= PlanningMap::kBlocked;
    grid.set_blocked(grid.cell(i), blocked);
  }
  if (!rules.unknown_is_blocked && rules.unknown_near_blocked_cells > 0.0) {
    // Counted cell by cell, the slow way: the obstacles within the radius of each unknown cell.
    const Grid obstacles = grid;
    const double radius = rules.unknown_near_blocked_cells;
    const int reach = static_cast<int>(radius);
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (values[i] != PlanningMap::kUnknown) continue;
      const Cell c = grid.cell(i);
      std::uint32_t near = 0;
      for (int dy = -reach; dy <= reach; ++dy) {
        for (int dx = -reach; dx <= reach; ++dx) {
          const Cell other{c.x + dx, c.y + dy};
          if (dx * dx + dy * dy <= radius * radius && obstacles.inside(other) &&
              obstacles.blocked(other))
            ++near;
        }
      }
      if (near >= rules.unknown_near_blocked_min_cells) grid.set_blocked(c, true);
    }
  }
  mapped = grid;
  return inflate(grid, rules.inflation_cells);
}

bool same_grid(const Grid& a, const Grid& b) {
  if (a.width() != b.width() || a.height() != b.height()) return false;
  for (std::size_t i = 0; i < a.cell_count(); ++i) {
    if (a.blocked(a.cell(i)) != b.blocked(b.cell(i))) return false;
  }
  return true;
}

}  // namespace

TEST_CASE("an updated planning map equals a rebuild, through every layer and the search") {
  const PlanningRules rule_sets[] = {
      {true, 0.0, 0.0},
      {true, 0.0, 2.3},
      {false, 0.0, 1.0},
      {false, 1.5, 0.5},
      {false, 3.7, 2.0},
      {false, 2.0, 5.0},
      {false, 1.5, 0.5, 2},
      {false, 3.7, 2.0, 3},
      {false, 5.0, 4.0, 12},
      {true, 0.0, 1.0, 1, 3.0, 1.0F},
      {false, 1.5, 0.5, 2, 2.5, 0.5F},
      {false, 3.7, 2.0, 3, 6.0, 4.0F},
  };
  std::mt19937 random(11);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const std::uint8_t palette[] = {0, 30, 99, 100, 255};
  int rounds = 0;
  for (std::size_t r = 0; r < std::size(rule_sets); ++r) {
    const PlanningRules& rules = rule_sets[r];
    for (int map = 0; map < 6; ++map) {
      const int width = 1 + static_cast<int>(unit(random) * 45);
      const int height = 1 + static_cast<int>(unit(random) * 45);
      PlanningMap planning(width, height, rules);
      // A map being built: all unknown at first, then regions seen, obstacles found and lost.
      std::vector<std::uint8_t> values(static_cast<std::size_t>(width) * height,
                                       PlanningMap::kUnknown);
      std::uniform_int_distribution<int> column(0, width - 1);
      std::uniform_int_distribution<int> row(0, height - 1);
      for (int round = 0; round < 30; ++round) {
        if (round % 10 == 9) {  // everything changes: the layers are counted anew
          for (auto& v : values)
            v = palette[static_cast<std::size_t>(unit(random) * 5)];
        } else if (round > 0) {
          const int x0 = column(random), y0 = row(random);
          const int w = 1 + static_cast<int>(unit(random) * 10);
          const int h = 1 + static_cast<int>(unit(random) * 10);
          const bool mixed = unit(random) < 0.5;
          const std::uint8_t one = palette[static_cast<std::size_t>(unit(random) * 5)];
          for (int y = y0; y < std::min(height, y0 + h); ++y) {
            for (int x = x0; x < std::min(width, x0 + w); ++x) {
              values[static_cast<std::size_t>(y) * width + x] =
                  mixed ? palette[static_cast<std::size_t>(unit(random) * 5)] : one;
            }
          }
        }
        planning.search().jump_point_search_plus({0, 0}, {width - 1, height - 1});
        const std::size_t changes = planning.update(values);
        Grid mapped;
        const Grid searched = rebuild(values, width, height, rules, mapped);
        INFO("rules " << r << " map " << map << " (" << width << "x" << height << ") round "
                      << round << ", " << changes << " searched cells changed");
        REQUIRE(same_grid(planning.mapped(), mapped));
        REQUIRE(same_grid(planning.searched(), searched));
        GridSearch fresh(searched);
        if (planning.search().jump_table_bytes() > 0) fresh.jump_point_search_plus({0, 0}, {0, 0});
        REQUIRE(planning.search().same_tables_as(fresh));
        const Cell start{column(random), row(random)};
        const Cell goal{column(random), row(random)};
        const auto planned = planning.search().jump_point_search_plus(start, goal);
        const auto expected = fresh.jump_point_search_plus(start, goal);
        REQUIRE(planned.status == expected.status);
        CHECK((planned.cells == expected.cells));
        if (rules.clearance_cells > 0.0) {
          // The band is every cell within the radius of a mapped cell; A* on the updated map
          // pays exactly the penalties a fresh search given that band pays.
          const Grid band = inflate(mapped, rules.clearance_cells);
          bool same_band = true;
          for (std::size_t i = 0; i < band.cell_count(); ++i) {
            const Cell c = band.cell(i);
            same_band = same_band && planning.in_clearance_band(c) == band.blocked(c);
            if (band.blocked(c)) fresh.set_penalty(c, rules.clearance_penalty);
          }
          REQUIRE(same_band);
          const auto cheapest = planning.search().astar(start, goal, Connectivity::kEight);
          const auto reference = fresh.astar(start, goal, Connectivity::kEight);
          REQUIRE(cheapest.status == reference.status);
          CHECK((cheapest.cells == reference.cells));
          CHECK(cheapest.length == reference.length);
        }
        ++rounds;
      }
    }
  }
  CHECK(rounds == static_cast<int>(std::size(rule_sets)) * 6 * 30);
}

TEST_CASE("a planning map given the wrong number of values says so") {
  PlanningMap planning(4, 3, {});
  const std::vector<std::uint8_t> values(11, 0);
  CHECK_THROWS_WITH(planning.update(values), "planning map of 4x3 cells given 11 values");
  CHECK(planning.update(std::vector<std::uint8_t>(12, 0)) == 0);  // unchanged: nothing to do
}
