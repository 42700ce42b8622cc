// The planner's search: optimal on every MovingAI query, valid paths, reasons instead of crashes.
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>

#include <catch2/catch.hpp>

#include "grid_search.hpp"

using namespace omniflow::planning;

namespace {

std::filesystem::path movingai_dir() {
  if (const char* dir = std::getenv("OMNIFLOW_SHARED_DATA"))
    return std::filesystem::path(dir) / "movingai";
  return std::filesystem::path(OMNIFLOW_SOURCE_DIR) / ".." / "shared" / "data" / "movingai";
}

Grid parse(const std::vector<std::string>& rows) {
  Grid grid(static_cast<int>(rows[0].size()), static_cast<int>(rows.size()));
  for (int y = 0; y < grid.height(); ++y) {
    for (int x = 0; x < grid.width(); ++x)
      grid.set_blocked({x, y},
                       rows[static_cast<std::size_t>(y)][static_cast<std::size_t>(x)] == '@');
  }
  return grid;
}

void check_valid(const Grid& grid, const PlanResult& result, Cell start, Cell goal,
                 Connectivity c) {
  std::string why;
  const double recomputed = validate_path(grid, result.cells, start, goal, c, why);
  INFO(why);
  REQUIRE(why.empty());
  CHECK(recomputed == Approx(result.length).epsilon(1e-12));
}

}  // namespace

TEST_CASE("A*, JPS and JPS+ are optimal on every query of every MovingAI scenario file") {
  const auto dir = movingai_dir();
  if (!std::filesystem::is_directory(dir)) {
    if (std::getenv("CI") != nullptr) FAIL("MovingAI data not found at " << dir);
    WARN("MovingAI data not found at " << dir << "; skipped (set OMNIFLOW_SHARED_DATA)");
    return;
  }
  // Under the sanitizers everything runs about ten times slower; there every 10th query runs.
#ifdef OMNIFLOW_SANITIZE_BUILD
  const std::size_t stride = 10;
#else
  const std::size_t stride = 1;
#endif
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir / "scen"))
    files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  REQUIRE(files.size() >= 10);
  std::size_t queries = 0;
  for (const auto& file : files) {
    const auto scenarios = load_movingai_scenarios(file);
    REQUIRE(!scenarios.empty());
    const Grid grid =
        load_movingai_map(dir / "maps" / std::filesystem::path(scenarios.front().map).filename());
    GridSearch search(grid);
    for (std::size_t k = 0; k < scenarios.size(); k += stride) {
      const Scenario& s = scenarios[k];
      INFO(file.filename().string()
           << " query " << k << ": (" << s.start.x << "," << s.start.y << ") -> (" << s.goal.x
           << "," << s.goal.y << "), optimal " << s.optimal_length);
      const PlanResult astar = search.astar(s.start, s.goal, Connectivity::kEight);
      REQUIRE(astar.status == PlanStatus::kFound);
      CHECK(astar.length == Approx(s.optimal_length).epsilon(1e-5));
      check_valid(grid, astar, s.start, s.goal, Connectivity::kEight);
      const PlanResult jps = search.jump_point_search(s.start, s.goal);
      REQUIRE(jps.status == PlanStatus::kFound);
      CHECK(jps.length == Approx(s.optimal_length).epsilon(1e-5));
      check_valid(grid, jps, s.start, s.goal, Connectivity::kEight);
      // JPS+ reads the same jumps from its table: the same jump points, so the same expansions
      // and the same path, not merely the same length.
      const PlanResult jps_plus = search.jump_point_search_plus(s.start, s.goal);
      REQUIRE(jps_plus.status == PlanStatus::kFound);
      CHECK(jps_plus.stats.expanded == jps.stats.expanded);
      CHECK(jps_plus.length == jps.length);
      CHECK((jps_plus.cells == jps.cells));
      ++queries;
    }
  }
  WARN("checked " << queries << " queries (every " << stride << ")");
  CHECK(queries > 1000);
}

TEST_CASE("every variant finds the same optimal lengths on a warehouse map") {
  const auto dir = movingai_dir();
  if (!std::filesystem::is_directory(dir)) {
    if (std::getenv("CI") != nullptr) FAIL("MovingAI data not found at " << dir);
    return;
  }
  const auto scenarios =
      load_movingai_scenarios(dir / "scen" / "warehouse-10-20-10-2-1-random-1.scen");
  const Grid grid =
      load_movingai_map(dir / "maps" / std::filesystem::path(scenarios.front().map).filename());
  GridSearch search(grid);
  for (std::size_t k = 0; k < scenarios.size(); k += 25) {
    const Scenario& s = scenarios[k];
    const double optimal = s.optimal_length;
    const auto hashed = search.astar(s.start, s.goal, Connectivity::kEight, ClosedSet::kHashed);
    // Both heap updates, with both closed sets: the same lengths, and the same paths wherever
    // the closed set is the only difference (it decides nothing, it only stores).
    for (const HeapUpdate update : {HeapUpdate::kDecreaseKey, HeapUpdate::kLazyDeletion}) {
      const auto indexed =
          search.astar(s.start, s.goal, Connectivity::kEight, ClosedSet::kIndexed, update);
      const auto hashed_too =
          search.astar(s.start, s.goal, Connectivity::kEight, ClosedSet::kHashed, update);
      CHECK(indexed.length == Approx(optimal).epsilon(1e-5));
      CHECK((indexed.cells == hashed_too.cells));
      CHECK(indexed.stats.expanded == hashed_too.stats.expanded);
      check_valid(grid, indexed, s.start, s.goal, Connectivity::kEight);
    }
    const auto dijkstra = search.dijkstra(s.start, s.goal, Connectivity::kEight);
    const auto list = search.astar_list(s.start, s.goal, Connectivity::kEight);
    CHECK(hashed.length == Approx(optimal).epsilon(1e-5));
    CHECK(dijkstra.length == Approx(optimal).epsilon(1e-5));
    CHECK(list.length == Approx(optimal).epsilon(1e-5));
    check_valid(grid, hashed, s.start, s.goal, Connectivity::kEight);
    check_valid(grid, list, s.start, s.goal, Connectivity::kEight);
    CHECK(dijkstra.stats.expanded >= hashed.stats.expanded);  // h = 0 expands at least as much
    // 4-connected: Manhattan heuristic, and never shorter than the 8-connected optimum.
    const auto four = search.astar(s.start, s.goal, Connectivity::kFour);
    const auto four_dijkstra = search.dijkstra(s.start, s.goal, Connectivity::kFour);
    REQUIRE(four.status == PlanStatus::kFound);
    CHECK(four.length == four_dijkstra.length);
    CHECK(four.length >= optimal - 1e-9);
    check_valid(grid, four, s.start, s.goal, Connectivity::kFour);
  }
}

// Small seeded random grids reach the corners of the jump rules that large maps rarely do:
// goals on the border, beside obstacles, on the start's row, column or diagonal.
TEST_CASE("on random small grids JPS+ takes exactly the JPS path, and both match A*") {
  std::mt19937 random(2024);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int compared = 0;
  for (int map = 0; map < 300; ++map) {
    const int width = 3 + static_cast<int>(unit(random) * 20);
    const int height = 3 + static_cast<int>(unit(random) * 20);
    const double density = 0.05 + 0.35 * unit(random);
    Grid grid(width, height);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x)
        grid.set_blocked({x, y}, unit(random) < density);
    }
    GridSearch search(grid);
    std::uniform_int_distribution<int> column(0, width - 1);
    std::uniform_int_distribution<int> row(0, height - 1);
    for (int query = 0; query < 20; ++query) {
      const Cell start{column(random), row(random)};
      const Cell goal{column(random), row(random)};
      INFO("map " << map << " (" << start.x << "," << start.y << ") -> (" << goal.x << "," << goal.y
                  << ")");
      const auto astar = search.astar(start, goal, Connectivity::kEight);
      const auto lazy = search.astar(start, goal, Connectivity::kEight, ClosedSet::kIndexed,
                                     HeapUpdate::kLazyDeletion);
      REQUIRE(lazy.status == astar.status);
      if (astar.status == PlanStatus::kFound) CHECK(lazy.length == Approx(astar.length));
      const auto jps = search.jump_point_search(start, goal);
      const auto jps_plus = search.jump_point_search_plus(start, goal);
      REQUIRE(jps.status == astar.status);
      REQUIRE(jps_plus.status == astar.status);
      if (astar.status != PlanStatus::kFound) continue;
      CHECK(jps.length == Approx(astar.length).epsilon(1e-12));
      CHECK((jps_plus.cells == jps.cells));
      CHECK(jps_plus.stats.expanded == jps.stats.expanded);
      check_valid(grid, jps_plus, start, goal, Connectivity::kEight);
      ++compared;
    }
  }
  CHECK(compared > 1000);
}

TEST_CASE("an updated search is the same as one rebuilt on the changed grid") {
  // Random grids, changed many times each: single cells, rectangles (a pallet put down or
  // taken away, a region first seen), cleared lines and the border. After every update the
  // padded grid, legal moves, bit lines and JPS+ table must equal a rebuild's, and queries too.
  std::mt19937 random(77);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int updates = 0;
  for (int map = 0; map < 60; ++map) {
    const int width = 2 + static_cast<int>(unit(random) * 40);
    const int height = 2 + static_cast<int>(unit(random) * 40);
    const double density = 0.4 * unit(random);
    Grid grid(width, height);
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x)
        grid.set_blocked({x, y}, unit(random) < density);
    }
    GridSearch search(grid);
    // Every fifth map builds its table only at the first query, on a grid already updated.
    if (map % 5 != 0) search.jump_point_search_plus({0, 0}, {width - 1, height - 1});
    std::uniform_int_distribution<int> column(0, width - 1);
    std::uniform_int_distribution<int> row(0, height - 1);
    for (int round = 0; round < 25; ++round) {
      std::vector<Cell> changed;
      const int kind = round % 4;
      const Cell corner{column(random), row(random)};
      const int w = kind == 0 ? 1 : 1 + static_cast<int>(unit(random) * 8);
      const int h = kind == 0 ? 1 : kind == 2 ? 1 : 1 + static_cast<int>(unit(random) * 8);
      const bool block = unit(random) < 0.5;
      for (int y = corner.y; y < std::min(height, corner.y + h); ++y) {
        for (int x = corner.x; x < std::min(width, corner.x + w); ++x) {
          const Cell c{x, y};
          // kind 3 toggles each cell, so one update both blocks and frees.
          const bool value = kind == 3 ? grid.free(c) : block;
          if (grid.blocked(c) == value) continue;
          grid.set_blocked(c, value);
          changed.push_back(c);
          if (unit(random) < 0.2) changed.push_back(c);  // listed twice: harmless
        }
      }
      search.update(changed);
      GridSearch rebuilt(grid);
      if (search.jump_table_bytes() > 0) rebuilt.jump_point_search_plus({0, 0}, {0, 0});
      INFO("map " << map << " (" << width << "x" << height << ") round " << round);
      REQUIRE(search.same_tables_as(rebuilt));
      for (int query = 0; query < 4; ++query) {
        const Cell start{column(random), row(random)};
        const Cell goal{column(random), row(random)};
        const auto updated = search.jump_point_search_plus(start, goal);
        const auto fresh = rebuilt.jump_point_search_plus(start, goal);
        REQUIRE(updated.status == fresh.status);
        CHECK((updated.cells == fresh.cells));
        CHECK(updated.stats.expanded == fresh.stats.expanded);
        const auto astar = search.astar(start, goal, Connectivity::kEight);
        CHECK((astar.cells == rebuilt.astar(start, goal, Connectivity::kEight).cells));
      }
      ++updates;
    }
  }
  CHECK(updates == 60 * 25);
}

TEST_CASE("an update that leaves the table untouched is recognised as a rebuild's") {
  // same_tables_as() must be able to fail, or the test above proves nothing.
  Grid grid(12, 9);
  GridSearch search(grid);
  search.jump_point_search_plus({0, 0}, {11, 8});
  grid.set_blocked({5, 4}, true);
  GridSearch rebuilt(grid);
  rebuilt.jump_point_search_plus({0, 0}, {11, 8});
  CHECK_FALSE(search.same_tables_as(rebuilt));
  const std::vector<Cell> changed{{5, 4}};
  search.update(changed);
  CHECK(search.same_tables_as(rebuilt));
}

TEST_CASE("JPS+ on a grid too long for its 16-bit table falls back to the online scan") {
  Grid grid(40000, 3);
  grid.set_blocked({20000, 1}, true);
  GridSearch search(grid);
  const auto online = search.jump_point_search({0, 1}, {39999, 1});
  const auto plus = search.jump_point_search_plus({0, 1}, {39999, 1});
  REQUIRE(plus.status == PlanStatus::kFound);
  CHECK((plus.cells == online.cells));
  CHECK(plus.length == Approx(39997.0 + 2.0 * std::sqrt(2.0)));
  CHECK(search.jump_table_bytes() == 0);
  // Within the limit the table is built, at 16 bytes per padded cell.
  const Grid short_grid(100, 3);
  GridSearch small(short_grid);
  small.jump_point_search_plus({0, 0}, {99, 2});
  CHECK(small.jump_table_bytes() == 102 * 5 * 16);
}

TEST_CASE("no corner cutting: a diagonal past an obstacle corner is not taken") {
  const Grid grid = parse({
      "..",
      "@.",
  });
  GridSearch search(grid);
  const auto result = search.astar({0, 0}, {1, 1}, Connectivity::kEight);
  REQUIRE(result.status == PlanStatus::kFound);
  CHECK(result.length == 2.0);  // around the corner, not sqrt(2) through it
  CHECK(search.jump_point_search({0, 0}, {1, 1}).length == 2.0);
  CHECK(search.jump_point_search_plus({0, 0}, {1, 1}).length == 2.0);
}

TEST_CASE("no path, blocked endpoints and out-of-map are results with a reason") {
  const Grid grid = parse({
      ".@.",
      ".@.",
      ".@.",
  });
  GridSearch search(grid);
  auto result = search.astar({0, 0}, {2, 2}, Connectivity::kEight);
  CHECK(result.status == PlanStatus::kNoPath);
  CHECK(result.cells.empty());
  CHECK(result.reason == "the goal is not reachable from the start");
  CHECK(search.jump_point_search({0, 0}, {2, 2}).status == PlanStatus::kNoPath);
  CHECK(search.jump_point_search_plus({0, 0}, {2, 2}).status == PlanStatus::kNoPath);
  CHECK(search.astar_list({0, 0}, {2, 2}, Connectivity::kFour).status == PlanStatus::kNoPath);
  result = search.astar({1, 0}, {2, 2}, Connectivity::kEight);
  CHECK(result.status == PlanStatus::kStartBlocked);
  CHECK(result.reason == "start (1, 0) is in a blocked cell");
  result = search.dijkstra({0, 0}, {1, 2}, Connectivity::kEight);
  CHECK(result.status == PlanStatus::kGoalBlocked);
  result = search.jump_point_search({0, 0}, {3, 0});
  CHECK(result.status == PlanStatus::kOutOfMap);
  CHECK(result.reason == "goal (3, 0) is outside the 3x3 map");
}

TEST_CASE("start equal to goal is a path of one cell") {
  const Grid grid = parse({"..."});
  GridSearch search(grid);
  for (const auto& result :
       {search.astar({1, 0}, {1, 0}, Connectivity::kEight),
        search.jump_point_search({1, 0}, {1, 0}), search.jump_point_search_plus({1, 0}, {1, 0})}) {
    CHECK(result.status == PlanStatus::kFound);
    CHECK(result.length == 0.0);
    CHECK(result.cells.size() == 1);
  }
}

TEST_CASE("repeated queries give identical paths (deterministic tie-breaking)") {
  Grid grid(40, 40);
  GridSearch search(grid);
  const auto first = search.astar({0, 0}, {39, 25}, Connectivity::kEight);
  for (int k = 0; k < 3; ++k) {
    const auto again = search.astar({0, 0}, {39, 25}, Connectivity::kEight);
    CHECK(again.cells == first.cells);
  }
  GridSearch other(grid);
  CHECK(other.astar({0, 0}, {39, 25}, Connectivity::kEight).cells == first.cells);
}

TEST_CASE("penalised cells cost more: the cheapest path and its geometric length") {
  // An open 21 x 9 grid whose rows 0-3 carry a penalty: start and goal on row 2.
  Grid grid(21, 9);
  GridSearch search(grid);
  const Cell start{0, 2}, goal{20, 2};
  const double straight = search.astar(start, goal, Connectivity::kEight).length;
  CHECK(straight == Approx(20.0));
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 21; ++x)
      search.set_penalty({x, y}, 1.0F);
  REQUIRE(search.has_penalties());
  // Through the band the 20 steps cost 40; down to row 4 and back costs about 26, so the
  // cheapest path leaves the band.
  for (const auto closed : {ClosedSet::kIndexed, ClosedSet::kHashed}) {
    const PlanResult result = search.astar(start, goal, Connectivity::kEight, closed);
    REQUIRE(result.status == PlanStatus::kFound);
    int in_band = 0;
    for (const Cell c : result.cells)
      in_band += c.y < 4 ? 1 : 0;
    CHECK(in_band <= 4);  // the two ends and the steps that leave and rejoin the band
    std::string why;
    const double length = validate_path(grid, result.cells, start, goal, Connectivity::kEight, why);
    CHECK(why.empty());
    CHECK(result.length == Approx(length).epsilon(1e-12));  // the length, not the cost
    CHECK(result.length > straight);
  }
  // Dijkstra finds a path of the same cost: penalties keep A*'s heuristic admissible.
  auto cost = [&](const PlanResult& r) {
    double total = 0.0;
    for (std::size_t k = 1; k < r.cells.size(); ++k) {
      const bool diagonal = r.cells[k].x != r.cells[k - 1].x && r.cells[k].y != r.cells[k - 1].y;
      total += (diagonal ? std::sqrt(2.0) : 1.0) * (r.cells[k].y < 4 ? 2.0 : 1.0);
    }
    return total;
  };
  const PlanResult a = search.astar(start, goal, Connectivity::kEight);
  const PlanResult d = search.dijkstra(start, goal, Connectivity::kEight);
  CHECK(cost(a) == Approx(cost(d)).epsilon(1e-12));
  // A penalty as high as the detour is long keeps the band only where nothing else is free.
  for (int x = 0; x < 21; ++x)
    for (int y = 0; y < 4; ++y)
      search.set_penalty({x, y}, 0.0F);
  CHECK(search.astar(start, goal, Connectivity::kEight).length == Approx(straight));
}

TEST_CASE("inflation blocks every cell within the radius of an obstacle") {
  Grid grid(9, 9);
  grid.set_blocked({4, 4}, true);
  const Grid inflated = inflate(grid, 2.0);
  int blocked = 0;
  for (int y = 0; y < 9; ++y) {
    for (int x = 0; x < 9; ++x) {
      const bool inside = (x - 4) * (x - 4) + (y - 4) * (y - 4) <= 4;
      CHECK(inflated.blocked({x, y}) == inside);
      blocked += inflated.blocked({x, y}) ? 1 : 0;
    }
  }
  CHECK(blocked == 13);
  CHECK(inflate(grid, 0.0).blocked({4, 3}) == false);
}

TEST_CASE("MovingAI loaders name the file, the line and the cause") {
  const auto dir =
      std::filesystem::temp_directory_path() / ("omniflow-movingai-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  auto write = [&](const char* name, const char* text) {
    std::ofstream(dir / name) << text;
    return dir / name;
  };
  auto message = [](auto&& load) -> std::string {
    try {
      load();
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "no error";
  };
  auto short_row = write("short.map", "type octile\nheight 2\nwidth 3\nmap\n...\n..\n");
  CHECK(message([&] { load_movingai_map(short_row); }) ==
        short_row.string() + ":6: row has 2 cells, expected 3");
  auto terrain = write("terrain.map", "type octile\nheight 1\nwidth 3\nmap\n.x.\n");
  CHECK(message([&] { load_movingai_map(terrain); }) ==
        terrain.string() + ":5: unknown terrain 'x' in column 2");
  auto truncated = write("truncated.map", "type octile\nheight 3\nwidth 1\nmap\n.\n");
  CHECK_THAT(message([&] { load_movingai_map(truncated); }),
             Catch::Contains(":6: map ends after 1 of 3 rows"));
  auto huge = write("huge.map", "type octile\nheight 64\nwidth 64000000\nmap\n...\n");
  CHECK(message([&] { load_movingai_map(huge); }) ==
        huge.string() + ":4: the header promises 64000000 x 64 cells, but only 4 bytes follow");
  auto no_map = write("no-map.map", "type octile\nheight 64\nwidth 64000000\n");
  CHECK(message([&] { load_movingai_map(no_map); }) ==
        no_map.string() + ":3: the header ends without a 'map' line");
  auto header = write("header.map", "type octile\nheight x\n");
  CHECK(message([&] { load_movingai_map(header); }) ==
        header.string() + ":2: expected 'height N' with N > 0");
  CHECK_THAT(message([&] { load_movingai_map(dir / "missing.map"); }),
             Catch::Contains("cannot open map file"));
  auto scen = write("bad.scen", "version 1\n0\tm.map\t3\t3\t0\t0\t2\n");
  CHECK_THAT(message([&] { load_movingai_scenarios(scen); }),
             Catch::Contains(":2: expected 9 fields"));
  auto version = write("version.scen", "version 2\n");
  CHECK(message([&] { load_movingai_scenarios(version); }) ==
        version.string() + ":1: expected 'version 1', got 'version 2'");
  std::filesystem::remove_all(dir);
}
