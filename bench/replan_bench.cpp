// Re-planning on a map being built (issue 12): the time from a changed occupancy grid to a new
// path, the planner's map layers and JPS+ table updated included, at the mapper's resolutions.
//
// The true warehouse (config/maps/warehouse.yaml) is resampled to each resolution. A robot
// starts at the loading bay with everything unknown and drives the tour's goals along its own
// plans, 0.3 m a keyframe; at each keyframe a 90-degree, 5 m camera view is ray-cast into the
// grid (free up to the first obstacle, that obstacle blocked), as the mapper's free-space
// carving does. The planner then plans again from the robot to the current goal, with the
// vision graph's rules (unknown free, unknown within 0.5 m of an obstacle blocked, 0.4 m
// inflation). Every --scratch-every keyframes the same grid is also planned from scratch (a new
// map, its layers counted, the search and its table built: what the node did before), and the
// two paths must be identical, or the benchmark fails.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "map_file.hpp"
#include "planning_map.hpp"

namespace {

using namespace omniflow::planning;
using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

double percentile(std::vector<double> values, double p) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const auto at = static_cast<std::size_t>(std::ceil(p / 100.0 * values.size())) - 1;
  return values[std::min(at, values.size() - 1)];
}

struct World {
  int width = 0;
  int height = 0;
  double resolution_m = 0.0;
  std::vector<std::uint8_t> blocked;  ///< The true map at this resolution.
};

/// The true map resampled to `resolution_m` (nearest cell centre).
World resample(const omniflow::OccupancyGrid& truth, double resolution_m) {
  World world;
  world.resolution_m = resolution_m;
  world.width =
      static_cast<int>(std::lround(truth.width_cells * truth.resolution_m / resolution_m));
  world.height =
      static_cast<int>(std::lround(truth.height_cells * truth.resolution_m / resolution_m));
  world.blocked.resize(static_cast<std::size_t>(world.width) * world.height);
  for (int r = 0; r < world.height; ++r) {
    for (int c = 0; c < world.width; ++c) {
      const auto tc = std::min<std::uint32_t>(
          truth.width_cells - 1,
          static_cast<std::uint32_t>((c + 0.5) * resolution_m / truth.resolution_m));
      const auto tr = std::min<std::uint32_t>(
          truth.height_cells - 1,
          static_cast<std::uint32_t>((r + 0.5) * resolution_m / truth.resolution_m));
      world.blocked[static_cast<std::size_t>(r) * world.width + c] =
          truth.cells[tr * truth.width_cells + tc] >= omniflow::OccupancyGrid::kBlocked ? 1 : 0;
    }
  }
  return world;
}

/// One camera view cast into `values`: cells along each ray free up to the first obstacle
/// within range, which is marked blocked. Returns how many cells changed.
std::size_t look(const World& world, double x, double z, double heading,
                 std::vector<std::uint8_t>& values) {
  constexpr double kRange = 5.0;
  constexpr double kHalfView = std::numbers::pi / 4.0;
  const double step = world.resolution_m / 2.0;
  const int rays = static_cast<int>(std::ceil(2.0 * kHalfView * kRange / world.resolution_m));
  std::size_t changed = 0;
  for (int k = 0; k <= rays; ++k) {
    const double angle = heading - kHalfView + 2.0 * kHalfView * k / rays;
    const double dx = std::cos(angle), dz = std::sin(angle);
    for (double s = 0.0; s <= kRange; s += step) {
      const int c = static_cast<int>(std::floor((x + s * dx) / world.resolution_m));
      const int r = static_cast<int>(std::floor((z + s * dz) / world.resolution_m));
      if (c < 0 || r < 0 || c >= world.width || r >= world.height) break;
      const std::size_t i = static_cast<std::size_t>(r) * world.width + c;
      const std::uint8_t seen = world.blocked[i] != 0 ? omniflow::OccupancyGrid::kBlocked
                                                      : omniflow::OccupancyGrid::kFree;
      if (values[i] != seen) {
        values[i] = seen;
        ++changed;
      }
      if (seen == omniflow::OccupancyGrid::kBlocked) break;
    }
  }
  return changed;
}

struct Goal {
  double x, z;
};

/// How the path is searched: online jumps, the JPS+ table, or A* with the clearance band.
enum class Search { kJps, kJpsPlus, kAstarBand };

int run(const omniflow::OccupancyGrid& truth, double resolution_m, const PlanningRules& rules_m,
        Search kind, int scratch_every) {
  const World world = resample(truth, resolution_m);
  const bool band = kind == Search::kAstarBand;
  const PlanningRules rules{rules_m.unknown_is_blocked,
                            rules_m.unknown_near_blocked_cells / resolution_m,
                            rules_m.inflation_cells / resolution_m,
                            rules_m.unknown_near_blocked_min_cells,
                            band ? rules_m.clearance_cells / resolution_m : 0.0,
                            band ? rules_m.clearance_penalty : 0.0F};
  auto plan = [&](PlanningMap& on, Cell from, Cell to) {
    switch (kind) {
      case Search::kJps:
        return on.search().jump_point_search(from, to);
      case Search::kJpsPlus:
        return on.search().jump_point_search_plus(from, to);
      case Search::kAstarBand:
        break;
    }
    return on.search().astar(from, to, Connectivity::kEight);
  };
  std::vector<std::uint8_t> values(world.blocked.size(), omniflow::OccupancyGrid::kUnknown);
  // The first map of a size also allocates and builds everything: timed on its own.
  const auto constructed = Clock::now();
  PlanningMap map(world.width, world.height, rules);
  double first_ms = ms_since(constructed);
  const std::vector<Goal> goals{{10.0, 5.25}, {19.0, 12.25}, {27.0, 17.0}, {2.0, 1.5}};
  double x = 2.0, z = 1.5, heading = 0.0;
  std::size_t goal_index = 0;
  std::vector<double> value_changes, searched_changes, update_ms, query_ms, total_ms, scratch_ms;
  int keyframes = 0, compared = 0, mismatches = 0;
  auto cell_of = [&](double px, double pz) {
    return Cell{static_cast<int>(std::floor(px / resolution_m)),
                static_cast<int>(std::floor(pz / resolution_m))};
  };
  while (goal_index < goals.size() && keyframes < 2000) {
    value_changes.push_back(static_cast<double>(look(world, x, z, heading, values)));
    const Cell start = cell_of(x, z);
    const Cell goal = cell_of(goals[goal_index].x, goals[goal_index].z);
    const auto started = Clock::now();
    searched_changes.push_back(static_cast<double>(map.update(values)));
    update_ms.push_back(ms_since(started));
    const auto queried = Clock::now();
    const PlanResult path = plan(map, start, goal);
    query_ms.push_back(ms_since(queried));
    total_ms.push_back(ms_since(started));
    if (keyframes == 0) {
      first_ms += total_ms.back();
      for (auto* series : {&value_changes, &searched_changes, &update_ms, &query_ms, &total_ms})
        series->clear();
    }
    if (scratch_every > 0 && keyframes % scratch_every == 0) {
      const auto fresh_start = Clock::now();
      PlanningMap fresh(world.width, world.height, rules);
      fresh.update(values);
      const PlanResult fresh_path =
          band ? plan(fresh, start, goal) : fresh.search().jump_point_search_plus(start, goal);
      scratch_ms.push_back(ms_since(fresh_start));
      ++compared;
      if (fresh_path.status != path.status || !(fresh_path.cells == path.cells)) ++mismatches;
    }
    ++keyframes;
    if (path.status != PlanStatus::kFound) {
      fmt::print(stderr, "  {:.2f} m cells: no path to goal {} from ({:.2f}, {:.2f}): {}\n",
                 resolution_m, goal_index + 1, x, z, path.reason);
      return 1;
    }
    // Drive 0.3 m along the plan (cell centres), facing along it.
    double remaining = 0.3;
    double px = x, pz = z;
    for (std::size_t k = 1; k < path.cells.size() && remaining > 0.0; ++k) {
      const double cx = (path.cells[k].x + 0.5) * resolution_m;
      const double cz = (path.cells[k].y + 0.5) * resolution_m;
      const double d = std::hypot(cx - px, cz - pz);
      if (d <= 1e-12) continue;
      const double t = std::min(1.0, remaining / d);
      heading = std::atan2(cz - pz, cx - px);
      px += t * (cx - px);
      pz += t * (cz - pz);
      remaining -= t * d;
    }
    x = px;
    z = pz;
    if (std::hypot(goals[goal_index].x - x, goals[goal_index].z - z) < 0.3) ++goal_index;
  }
  const bool reached = goal_index == goals.size();
  fmt::print(
      "  {:>5.2f} m {:>5}x{:<5} {:<5} {:>4} {:>8.0f} {:>10.0f} {:>7.2f} {:>7.2f} {:>7.2f} {:>7.2f} "
      "{:>7.2f} {:>7.2f} {:>7.1f} {:>8.1f} {:>8.1f}  {}\n",
      resolution_m, world.width, world.height,
      kind == Search::kJps       ? "JPS"
      : kind == Search::kJpsPlus ? "JPS+"
                                 : "A*+cl",
      keyframes, percentile(value_changes, 50), percentile(searched_changes, 50),
      percentile(update_ms, 50), percentile(query_ms, 50), percentile(total_ms, 50),
      percentile(total_ms, 99), *std::max_element(total_ms.begin(), total_ms.end()),
      percentile(update_ms, 99), first_ms, percentile(scratch_ms, 50),
      scratch_ms.empty() ? 0.0 : *std::max_element(scratch_ms.begin(), scratch_ms.end()),
      reached ? fmt::format("tour done, {} paths = scratch's", compared)
              : std::string("tour NOT done"));
  if (mismatches > 0) {
    fmt::print(stderr, "  MISMATCH: {} of {} incremental paths differ from a rebuild's\n",
               mismatches, compared);
    return 1;
  }
  return reached ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"omniflow re-planning benchmark: a changed map to a new path, incrementally"};
  std::string map_file = std::string(OMNIFLOW_SOURCE_DIR) + "/config/maps/warehouse.yaml";
  std::vector<double> resolutions{0.1, 0.05, 0.02};
  double inflation_m = 0.4, near_m = 0.5, clearance_m = 1.0, clearance_cost = 1.0;
  int scratch_every = 10;
  app.add_option("--map", map_file, "True map (map_server YAML)")->check(CLI::ExistingFile);
  app.add_option("--resolutions", resolutions, "Grid resolutions, m (comma-separated)")
      ->delimiter(',')
      ->check(CLI::Range(0.005, 1.0));
  app.add_option("--inflation-m", inflation_m, "Robot radius")->check(CLI::Range(0.0, 5.0));
  app.add_option("--unknown-near-blocked-m", near_m, "Unknown near an obstacle counts blocked")
      ->check(CLI::Range(0.0, 5.0));
  app.add_option("--clearance-m", clearance_m,
                 "The planner's clearance band for the A* rows (clearance_m); 0: no A* rows")
      ->check(CLI::Range(0.0, 5.0));
  app.add_option("--clearance-cost", clearance_cost, "Its extra cost per metre (clearance_cost)")
      ->check(CLI::Range(0.0, 1000.0));
  app.add_option("--scratch-every", scratch_every,
                 "Also plan from scratch every N keyframes (and compare the paths); 0: never")
      ->check(CLI::NonNegativeNumber);
  CLI11_PARSE(app, argc, argv);
  omniflow::OccupancyGrid truth;
  try {
    truth = omniflow::mapping::load_map(map_file);
  } catch (const std::exception& e) {
    fmt::print(stderr, "omniflow-bench-replan: {}\n", e.what());
    return 2;
  }
  fmt::print(
      "Re-planning on a map being built: {} (the tour from the loading bay, everything unknown "
      "at first; a 5 m, 90-degree view ray-cast every 0.3 m)\n"
      "rules: unknown free, unknown within {} m of an obstacle blocked, inflation {} m; "
      "A*+cl: a clearance band of {} m at cost {}. Times in ms; 'changed' per keyframe.\n\n",
      map_file, near_m, inflation_m, clearance_m, clearance_cost);
  fmt::print(
      "  {:>7} {:>11} {:<5} {:>4} {:>8} {:>10} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} "
      "{:>8}\n",
      "cell", "grid", "jumps", "kfs", "values", "searched", "update", "query", "total", "total",
      "total", "update", "first", "scratch", "scratch");
  fmt::print(
      "  {:>7} {:>11} {:<5} {:>4} {:>8} {:>10} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} "
      "{:>8}\n",
      "", "", "", "", "changed", "changed", "p50", "p50", "p50", "p99", "max", "p99", "map", "p50",
      "max");
  int failures = 0;
  for (const double resolution : resolutions) {
    const PlanningRules rules{false, near_m,      inflation_m,
                              1,     clearance_m, static_cast<float>(clearance_cost)};
    for (const Search kind : {Search::kJps, Search::kJpsPlus, Search::kAstarBand}) {
      if (kind == Search::kAstarBand && clearance_m <= 0.0) continue;
      failures += run(truth, resolution, rules, kind, scratch_every);
    }
  }
  fmt::print(
      "\n  JPS: online jumps (what the planner node runs on a map that keeps changing); JPS+: the\n"
      "  jump table updated in place at every change, then read; A*+cl: A* with the clearance\n"
      "  band kept incrementally (planner.clearance_m). 'scratch': a new map, its layers and the\n"
      "  search built from nothing, then JPS+ (A* for A*+cl; the node before incremental "
      "updates).\n"
      "  'first map': the planning map allocated, the first view brought in, the first path;\n"
      "  the other columns are over every later keyframe.\n"
      "  goal (issue 12): at 0.02 m, a changed grid to a new path in at most 5 ms\n");
  return failures == 0 ? 0 : 1;
}
