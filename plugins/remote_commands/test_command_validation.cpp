// Every refusal of command_validation.hpp, and the edges of its parameters.
#include <catch2/catch.hpp>

#include <limits>

#include "command_validation.hpp"

using omniflow::OccupancyGrid;
using omniflow::remote::check_goal_on_map;
using omniflow::remote::check_stamp;
using omniflow::remote::Verdict;

namespace {
/// 10 x 5 cells of 0.5 m from (-1, 2), free but for cell (column 4, row 2).
OccupancyGrid small_grid() {
  OccupancyGrid grid;
  grid.width_cells = 10;
  grid.height_cells = 5;
  grid.resolution_m = 0.5;
  grid.origin_x_m = -1.0;
  grid.origin_z_m = 2.0;
  grid.cells.assign(50, OccupancyGrid::kFree);
  grid.cells[2 * 10 + 4] = OccupancyGrid::kBlocked;
  grid.cells[0] = OccupancyGrid::kUnknown;
  return grid;
}
constexpr std::int64_t kNow = 1'800'000'000'000'000'000;
}  // namespace

TEST_CASE("a stamp is checked against max_age_s on both sides, and 0 is unstamped") {
  CHECK(check_stamp(kNow, kNow, 2.0) == Verdict::kAccepted);
  CHECK(check_stamp(kNow - 1'999'000'000, kNow, 2.0) == Verdict::kAccepted);
  CHECK(check_stamp(kNow - 2'001'000'000, kNow, 2.0) == Verdict::kStale);
  CHECK(check_stamp(kNow + 2'001'000'000, kNow, 2.0) == Verdict::kFromTheFuture);
  CHECK(check_stamp(0, kNow, 2.0) == Verdict::kAcceptedUnstamped);
  // The parameter's edges: 0.01 s and an hour.
  CHECK(check_stamp(kNow - 20'000'000, kNow, 0.01) == Verdict::kStale);
  CHECK(check_stamp(kNow - 3599LL * 1'000'000'000, kNow, 3600.0) == Verdict::kAccepted);
}

TEST_CASE("a goal must lie inside the map") {
  const OccupancyGrid grid = small_grid();
  CHECK(check_goal_on_map(grid, -0.9, 2.1, 0.0) == Verdict::kAccepted);
  CHECK(check_goal_on_map(grid, -1.01, 2.1, 0.0) == Verdict::kOutsideMap);
  CHECK(check_goal_on_map(grid, 3.99, 4.49, 0.0) == Verdict::kAccepted);
  CHECK(check_goal_on_map(grid, 4.0, 3.0, 0.0) == Verdict::kOutsideMap);  // x = origin + 5 m
  CHECK(check_goal_on_map(grid, 0.0, 4.5, 0.0) == Verdict::kOutsideMap);
  CHECK(check_goal_on_map(grid, 0.0, 1.99, 0.0) == Verdict::kOutsideMap);
  OccupancyGrid empty;
  CHECK(check_goal_on_map(empty, 0.0, 0.0, 0.0) == Verdict::kNoMap);
}

TEST_CASE(
    "a goal on a blocked cell or within clearance of one is refused but an unknown cell passes") {
  const OccupancyGrid grid = small_grid();
  // Blocked cell (4, 2) spans x [1, 1.5), z [3, 3.5).
  CHECK(check_goal_on_map(grid, 1.25, 3.25, 0.0) == Verdict::kBlockedCell);
  CHECK(check_goal_on_map(grid, 1.75, 3.25, 0.0) == Verdict::kAccepted);
  CHECK(check_goal_on_map(grid, 1.75, 3.25, 0.24) == Verdict::kAccepted);  // 0.25 m away
  CHECK(check_goal_on_map(grid, 1.75, 3.25, 0.26) == Verdict::kBlockedCell);
  CHECK(check_goal_on_map(grid, 1.80, 3.25, 0.29) == Verdict::kAccepted);  // 0.30 m away
  CHECK(check_goal_on_map(grid, 1.80, 3.25, 0.31) == Verdict::kBlockedCell);
  // Diagonal: the corner (1.5, 3.5) is 0.5 m from (1.8, 3.9).
  CHECK(check_goal_on_map(grid, 1.8, 3.9, 0.49) == Verdict::kAccepted);
  CHECK(check_goal_on_map(grid, 1.8, 3.9, 0.51) == Verdict::kBlockedCell);
  CHECK(check_goal_on_map(grid, -0.75, 2.25, 0.0) == Verdict::kAccepted);  // unknown cell
  // clearance at its upper edge (10 m) reaches the blocked cell from anywhere.
  CHECK(check_goal_on_map(grid, -0.9, 2.1, 10.0) == Verdict::kBlockedCell);
}

TEST_CASE("every verdict has its own words") {
  for (int v = 0; v <= static_cast<int>(Verdict::kBusy); ++v) {
    const std::string text = omniflow::remote::describe(static_cast<Verdict>(v));
    CHECK(!text.empty());
    CHECK((text.starts_with("accepted") == omniflow::remote::accepted(static_cast<Verdict>(v))));
  }
  CHECK(!omniflow::remote::finite(std::numeric_limits<double>::quiet_NaN(), 0, 0));
  CHECK(!omniflow::remote::finite(0, std::numeric_limits<double>::infinity(), 0));
}
