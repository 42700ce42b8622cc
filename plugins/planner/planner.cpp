// The planner node: occupancy grid + current pose + goal in, path out (docs in README.md).
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include <fmt/format.h>

#include "grid_search.hpp"
#include "omniflow/plugin.hpp"
#include "planning_map.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
namespace planning = omniflow::planning;

constexpr omniflow::ParamDecl kParams[] = {
    {"algorithm", ParamType::kString, "", "astar", 0, 0, "astar|jps|dijkstra",
     "Search: heap A* (Algorithm 1), jump point search with precomputed jumps (JPS+, "
     "8-connected only) or Dijkstra"},
    {"connectivity", ParamType::kInt, "", "8", 4, 8, nullptr, "4 or 8 neighbours"},
    {"inflation_radius_m", ParamType::kDouble, "m", "0.0", 0.0, 100.0, nullptr,
     "Robot radius r_b: cells within it of an obstacle count as blocked"},
    {"unknown_is_blocked", ParamType::kBool, "", "true", 0, 0, nullptr,
     "Treat cells of unknown occupancy (255) as blocked"},
    {"goal_tolerance_m", ParamType::kDouble, "m", "0.0", 0.0, 100.0, nullptr,
     "A goal in a blocked or inflated cell is moved to the nearest plannable cell within this "
     "distance (as Nav2's planners' tolerance); 0: such a goal is refused"},
    {"goal_approach_m", ParamType::kDouble, "m", "0.0", 0.0, 1000.0, nullptr,
     "A goal that is blocked (beyond goal_tolerance_m) or unreachable on this map is approached: "
     "the path leads to the reachable cell nearest it within this distance, if that is nearer "
     "than the start by more than goal_tolerance_m (and a cell's diagonal), with status "
     "approach. On a map being built a closer look may clear a false obstacle; with "
     "replan_blocked_path the goal is planned again as soon as a new map frees it. 0: refused"},
    {"look_past_specks_max_cells", ParamType::kInt, "", "0", 0, 1e6, nullptr,
     "When the goal is not reachable (and goal_approach_m finds no nearer cell), the map is "
     "searched once more with every obstacle of at most this many cells (8-connected, before "
     "inflation) left out. If the goal is reachable that way, the map is sealed by specks (on a "
     "built map, depths that converged wrong): the path leads along that search up to "
     "inflation_radius_m short of where it first enters a cell the whole map blocks, with status "
     "approach, so that the camera looks at the speck again from there. 0: off"},
    {"look_past_specks_min_detour_m", ParamType::kDouble, "m", "0.0", 0.0, 1e6, nullptr,
     "With look_past_specks_max_cells: a goal that is reachable, but only by a way at least this "
     "much longer than the way past the specks, is looked at in the same way (the path up to the "
     "first speck, status approach), once for a goal in a row, so that the robot does not swing "
     "between the speck and the way round. 0: off"},
    {"start_tolerance_m", ParamType::kDouble, "m", "0.0", 0.0, 100.0, nullptr,
     "A start in an obstacle of the map (a built map's false obstacle, or an estimate that "
     "drifted into a wall) first goes straight to the nearest plannable cell within this "
     "distance; 0: such a start is refused"},
    {"footprint_min_x_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr,
     "The building's footprint, world frame: a cell whose centre lies outside [footprint_min_x_m, "
     "footprint_max_x_m] x [footprint_min_z_m, footprint_max_z_m] is blocked for the search, so "
     "that no path leaves the building through a gap in a wall that a map being built has not "
     "closed yet; all four 0: none (any other empty footprint is refused)"},
    {"footprint_min_z_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr,
     "The footprint (see footprint_min_x_m)"},
    {"footprint_max_x_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr,
     "The footprint (see footprint_min_x_m)"},
    {"footprint_max_z_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr,
     "The footprint (see footprint_min_x_m)"},
    {"unknown_near_blocked_m", ParamType::kDouble, "m", "0.0", 0.0, 100.0, nullptr,
     "When unknown cells count as free: those within this distance of a blocked cell count as "
     "blocked (an obstacle seen from one side goes on behind its face)"},
    {"unknown_near_blocked_min_cells", ParamType::kInt, "", "1", 1, 10000, nullptr,
     "How many blocked cells within unknown_near_blocked_m make an unknown cell blocked: 1, "
     "any; more, only a face of several (one false obstacle in unexplored space then closes no "
     "aisle)"},
    {"clearance_m", ParamType::kDouble, "m", "0.0", 0.0, 100.0, nullptr,
     "A step into a cell within this distance of an obstacle (or of the unknown cells that "
     "count as one) costs clearance_cost more per metre: paths keep to the middle of a passage "
     "where it is wide enough, not at the inflation's edge. astar and dijkstra only; 0: off"},
    {"clearance_cost", ParamType::kDouble, "", "1.0", 0.0, 1000.0, nullptr,
     "The extra cost per metre inside clearance_m, relative to a metre's length: 1 doubles it, "
     "so a path may be up to twice as long in the open to stay out of the band"},
    {"replan_blocked_path", ParamType::kBool, "", "false", 0, 0, nullptr,
     "Plan again, to the same goal, when a new map puts a waypoint still ahead of the "
     "controller (tracking.waypoint_index on) in a cell this planner counts as blocked "
     "(inflation and unknown_near_blocked included), beyond inflation_radius_m of the robot; only "
     "a path found (or a look past specks) is sent. Needs rate_hz (it plans on a new goal then, "
     "not at every release) and "
     "the controller's status on tracking"},
    {"replan_min_interval_s", ParamType::kDouble, "s", "0.0", 0.0, 3600.0, nullptr,
     "replan_blocked_path waits this long after a path it sent before it sends another for "
     "the same goal: a map being built keeps blocking the path just found, and a new path "
     "that turns elsewhere turns the robot"},
    {"simplify_path", ParamType::kBool, "", "false", 0, 0, nullptr,
     "Send only the cells where the path turns: a cell centre is left out when the straight "
     "line past it crosses only free cells, and enters the clearance band only where the path "
     "already ran in it. Fig. 4's tracker turns on the spot at each waypoint whose next heading "
     "differs; an 8-connected path off the grid's axes is a staircase of such turns"},
    {"replan_lookahead_m", ParamType::kDouble, "m", "0.0", 0.0, 1000.0, nullptr,
     "replan_blocked_path looks this far along the path ahead of the controller's target "
     "waypoint; 0: to the goal. Far ahead, a map being built keeps changing what the path "
     "crosses, and re-planning for it changes the path the robot is following"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"grid", PortDirection::kInput, omniflow::OccupancyGrid::kTypeName, true, "Map, world frame"},
    {"pose", PortDirection::kInput, omniflow::PlanarPose::kTypeName, true, "Where the robot is"},
    {"goal", PortDirection::kInput, omniflow::PlanarPose::kTypeName, true, "Where it should go"},
    {"tracking", PortDirection::kInput, omniflow::TrackingStatus::kTypeName, false,
     "The controller's progress along the path (replan_blocked_path)"},
    {"path", PortDirection::kOutput, omniflow::Path::kTypeName, false,
     "Cell centres from the robot's cell to the goal's, world frame, with length_m; status: valid, "
     "no path, start blocked, goal blocked, out of map, no map or no pose (then no waypoints), or "
     "approach (toward a blocked goal: goal_approach_m, or up to specks that seal the map: "
     "look_past_specks_max_cells); "
     "header.sequence_number: the answered goal's"},
};

omniflow::PathStatus to_path_status(planning::PlanStatus status) {
  switch (status) {
    case planning::PlanStatus::kFound:
      return omniflow::PathStatus::kValid;
    case planning::PlanStatus::kStartBlocked:
      return omniflow::PathStatus::kStartBlocked;
    case planning::PlanStatus::kGoalBlocked:
      return omniflow::PathStatus::kGoalBlocked;
    case planning::PlanStatus::kOutOfMap:
      return omniflow::PathStatus::kOutOfMap;
    case planning::PlanStatus::kNoPath:
      break;
  }
  return omniflow::PathStatus::kNoPath;
}

class Planner final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    const std::string& algorithm = p.get_string("algorithm");
    algorithm_ = algorithm == "jps"        ? Algorithm::kJps
                 : algorithm == "dijkstra" ? Algorithm::kDijkstra
                                           : Algorithm::kAstar;
    const auto connectivity = p.get_int("connectivity");
    if (connectivity != 4 && connectivity != 8) {
      return omniflow::Status::error("connectivity must be 4 or 8");
    }
    connectivity_ =
        connectivity == 4 ? planning::Connectivity::kFour : planning::Connectivity::kEight;
    if (algorithm_ == Algorithm::kJps && connectivity_ == planning::Connectivity::kFour) {
      return omniflow::Status::error("jps is defined here for 8-connected grids; use astar for 4");
    }
    inflation_radius_m_ = p.get_double("inflation_radius_m");
    clearance_m_ = p.get_double("clearance_m");
    clearance_cost_ = p.get_double("clearance_cost");
    if (algorithm_ == Algorithm::kJps && clearance_m_ > 0.0 && clearance_cost_ > 0.0) {
      return omniflow::Status::error(
          "clearance_m needs astar or dijkstra: jump point search skips over cells, so it needs "
          "every cell to cost the same");
    }
    unknown_is_blocked_ = p.get_bool("unknown_is_blocked");
    unknown_near_blocked_m_ = p.get_double("unknown_near_blocked_m");
    unknown_near_blocked_min_cells_ =
        static_cast<std::uint32_t>(p.get_int("unknown_near_blocked_min_cells"));
    replan_blocked_path_ = p.get_bool("replan_blocked_path");
    replan_lookahead_m_ = p.get_double("replan_lookahead_m");
    simplify_path_ = p.get_bool("simplify_path");
    replan_min_interval_ns_ =
        static_cast<std::int64_t>(std::llround(p.get_double("replan_min_interval_s") * 1e9));
    if (replan_blocked_path_ && context.period_ns() == 0) {
      return omniflow::Status::error(
          "replan_blocked_path needs the planner to run at a rate (rate_hz), not on a trigger: it "
          "looks at each new map between goals");
    }
    footprint_min_x_m_ = p.get_double("footprint_min_x_m");
    footprint_min_z_m_ = p.get_double("footprint_min_z_m");
    footprint_max_x_m_ = p.get_double("footprint_max_x_m");
    footprint_max_z_m_ = p.get_double("footprint_max_z_m");
    const bool footprint_given = footprint_min_x_m_ != 0.0 || footprint_min_z_m_ != 0.0 ||
                                 footprint_max_x_m_ != 0.0 || footprint_max_z_m_ != 0.0;
    if (footprint_given && !has_footprint()) {
      return omniflow::Status::error(fmt::format(
          "footprint [{}, {}] x [{}, {}] m is empty: each footprint_max_* must exceed its "
          "footprint_min_* (or leave all four at 0 for no footprint)",
          footprint_min_x_m_, footprint_max_x_m_, footprint_min_z_m_, footprint_max_z_m_));
    }
    goal_tolerance_m_ = p.get_double("goal_tolerance_m");
    goal_approach_m_ = p.get_double("goal_approach_m");
    start_tolerance_m_ = p.get_double("start_tolerance_m");
    look_past_specks_max_cells_ =
        static_cast<std::uint32_t>(p.get_int("look_past_specks_max_cells"));
    look_past_specks_min_detour_m_ = p.get_double("look_past_specks_min_detour_m");
    if (look_past_specks_min_detour_m_ > 0.0 && look_past_specks_max_cells_ == 0) {
      return omniflow::Status::error(
          "look_past_specks_min_detour_m needs look_past_specks_max_cells above 0: it says which "
          "obstacles are specks");
    }
    grid_in_ = context.input<omniflow::OccupancyGrid>("grid");
    pose_in_ = context.input<omniflow::PlanarPose>("pose");
    goal_in_ = context.input<omniflow::PlanarPose>("goal");
    tracking_in_ = context.input<omniflow::TrackingStatus>("tracking");
    path_out_ = context.output<omniflow::Path>("path");
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    if (replan_blocked_path_ || goal_approach_m_ > 0.0 || look_past_specks_max_cells_ > 0) {
      fmt::print(
          "planner: {} plan(s) for goals, {} more because a new map blocked the path ahead; {} "
          "of them toward a blocked goal, {} up to specks that sealed the map, {} up to specks "
          "that made a detour\n",
          goal_plans_, blocked_path_plans_, approach_plans_, speck_plans_, detour_plans_);
    }
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    const omniflow::PlanarPose* pose = pose_in_.get();
    const omniflow::PlanarPose* goal = goal_in_.get();
    // A node at a rate sees a map fresh at one release only: it is taken at the next plan.
    if (grid_in_.fresh()) map_stale_ = true;
    if (goal == nullptr) return omniflow::Status::ok();
    const bool blocked_path_replan = replan_blocked_path_ && !goal_in_.fresh();
    if (blocked_path_replan) {
      if (context.time_ns - sent_ns_ < replan_min_interval_ns_ || !path_ahead_blocked())
        return omniflow::Status::ok();
      ++blocked_path_plans_;
    } else {
      ++goal_plans_;
    }
    // A re-plan for a blocked path is sent only when it finds one: the path it would replace
    // is still the best answer the controller has.
    omniflow::Path fallback_buffer;
    omniflow::Path& path = blocked_path_replan ? fallback_buffer : path_out_.write();
    // The path carries the goal's sequence, so whoever asked can tell which request it answers.
    path.header = {context.time_ns, goal->header.sequence_number, omniflow::Frame::kWorld};
    path.waypoints.clear();
    path.length_m = 0.0;
    if (pose == nullptr) {
      path.status = omniflow::PathStatus::kNoPose;
      return omniflow::Status::ok();
    }
    const omniflow::OccupancyGrid* grid = grid_in_.get();
    if (grid == nullptr || grid->width_cells == 0) {
      path.status = omniflow::PathStatus::kNoMap;
      return omniflow::Status::ok();
    }
    // A new map is diffed against the last: only changed cells and what they reach are
    // updated, the search's tables included (planning_map.hpp).
    if (map_stale_ || !map_) {
      if (grid->cells.size() != static_cast<std::size_t>(grid->width_cells) * grid->height_cells) {
        return omniflow::Status::error(fmt::format("grid of {}x{} cells carries {} values",
                                                   grid->width_cells, grid->height_cells,
                                                   grid->cells.size()));
      }
      take_map(*grid);
    }
    const planning::Grid& searched = map_->searched();
    const planning::Grid& mapped = map_->mapped();
    const planning::Cell robot_cell = cell_of(*grid, pose->x_m, pose->z_m);
    planning::Cell target = cell_of(*grid, goal->x_m, goal->z_m);
    if (searched.inside(target) && searched.blocked(target) && goal_tolerance_m_ > 0.0)
      target = nearest_free(target, goal_tolerance_m_ / grid->resolution_m);
    // A robot inside the inflation (pushed there, or a map that grew an obstacle beside it)
    // first leaves it by the shortest way through cells that are really free, as Nav2's
    // planners do; only a start in an obstacle itself is refused.
    escape_.clear();
    planning::Cell start = robot_cell;
    if (searched.inside(robot_cell) && searched.blocked(robot_cell) && mapped.free(robot_cell)) {
      find_escape(robot_cell);
      if (!escape_.empty()) start = escape_.back();
    } else if (searched.inside(robot_cell) && searched.blocked(robot_cell) &&
               start_tolerance_m_ > 0.0) {
      // The robot cannot stand in an obstacle, so the map (or the estimate) is wrong here: the
      // way out is the straight one to the nearest plannable cell.
      const planning::Cell out = nearest_free(robot_cell, start_tolerance_m_ / grid->resolution_m);
      if (out != robot_cell) {
        escape_.push_back(robot_cell);
        escape_.push_back(out);
        start = out;
      }
    }
    // JPS and JPS+ find the same path with the same expansions (tested), so which one runs is a
    // matter of speed only: the table once the map holds still, the online scan before.
    const bool use_table =
        map_->search().jump_table_bytes() > 0 || queries_on_map_ >= kQueriesBeforeTable;
    ++queries_on_map_;
    planning::PlanResult result = search_path(start, target, use_table);
    path.status = to_path_status(result.status);
    bool approach = false;
    const bool goal_blocked = path.status == omniflow::PathStatus::kGoalBlocked;
    // A path toward a closer look replaces the search's result; false when there is none.
    const auto take_as_approach = [&](planning::PlanResult&& toward, std::uint64_t& plans) {
      if (toward.status != planning::PlanStatus::kFound) return false;
      result = std::move(toward);
      approach = true;
      path.status = omniflow::PathStatus::kApproach;
      ++plans;
      return true;
    };
    if ((result.status == planning::PlanStatus::kGoalBlocked ||
         result.status == planning::PlanStatus::kNoPath) &&
        goal_approach_m_ > 0.0) {
      const planning::Cell goal_cell = cell_of(*grid, goal->x_m, goal->z_m);
      const planning::Cell nearer = nearest_reachable(start, goal_cell, grid->resolution_m);
      if (nearer != start) {
        take_as_approach(search_path(start, nearer, use_table), approach_plans_);
      }
    }
    if (result.status == planning::PlanStatus::kNoPath && !approach &&
        look_past_specks_max_cells_ > 0) {
      take_as_approach(look_past_specks(*grid, start, target, kNoBound), speck_plans_);
    }
    // A way round that is much longer than the way past a speck: the same look, once a goal. A
    // second look at the same goal would be made from the speck itself (refused) or from
    // somewhere along the way round, and the robot would turn back each time.
    const bool looked_at_this_goal =
        detour_looked_ && goal->x_m == detour_goal_x_m_ && goal->z_m == detour_goal_z_m_;
    if (result.status == planning::PlanStatus::kFound && !approach &&
        look_past_specks_min_detour_m_ > 0.0 && !looked_at_this_goal) {
      const double max_length = result.length - look_past_specks_min_detour_m_ / grid->resolution_m;
      if (take_as_approach(look_past_specks(*grid, start, target, max_length), detour_plans_)) {
        detour_looked_ = true;
        detour_goal_x_m_ = goal->x_m;
        detour_goal_z_m_ = goal->z_m;
      }
    }
    if (!blocked_path_replan) last_path_valid_ = result.status == planning::PlanStatus::kFound;
    // Once a new map has freed the goal, one plan is tried; if it finds no path, the robot
    // goes on with its approach and the mission asks again at its end.
    approach_for_blocked_goal_ = approach && goal_blocked;
    if (result.status != planning::PlanStatus::kFound) return omniflow::Status::ok();
    path.length_m = result.length * grid->resolution_m;
    if (!escape_.empty()) {
      for (std::size_t k = 1; k < escape_.size(); ++k) {
        const int dx = escape_[k].x - escape_[k - 1].x, dy = escape_[k].y - escape_[k - 1].y;
        path.length_m += std::hypot(dx, dy) * grid->resolution_m;
      }
      escape_.pop_back();  // the search's first cell
      result.cells.insert(result.cells.begin(), escape_.begin(), escape_.end());
    }
    // Each waypoint faces along its next step; the last one along its last step, or the goal's
    // heading when start and goal share a cell.
    const auto& cells = result.cells;
    kept_.clear();
    if (simplify_path_) {
      simplify(cells, escape_.size());
    } else {
      for (std::size_t k = 0; k < cells.size(); ++k)
        kept_.push_back(k);
    }
    for (std::size_t j = 0; j < kept_.size(); ++j) {
      const planning::Cell c = cells[kept_[j]];
      double heading = goal->theta_rad;
      if (j + 1 < kept_.size()) {
        const planning::Cell next = cells[kept_[j + 1]];
        heading = std::atan2(next.y - c.y, next.x - c.x);
      } else if (j > 0) {
        const planning::Cell before = cells[kept_[j - 1]];
        heading = std::atan2(c.y - before.y, c.x - before.x);
      }
      path.waypoints.push_back({grid->origin_x_m + (c.x + 0.5) * grid->resolution_m,
                                grid->origin_z_m + (c.y + 0.5) * grid->resolution_m, heading});
    }
    if (replan_blocked_path_) {
      sent_cells_.assign(cells.begin(), cells.end());
      sent_origin_x_m_ = grid->origin_x_m;
      sent_origin_z_m_ = grid->origin_z_m;
      sent_resolution_m_ = grid->resolution_m;
      sent_waypoint_cells_.assign(kept_.begin(), kept_.end());
      sent_sequence_ = goal->header.sequence_number;
      sent_ns_ = context.time_ns;
      if (blocked_path_replan) path_out_.write() = path;
    }
    return omniflow::Status::ok();
  }

 private:
  enum class Algorithm { kAstar, kJps, kDijkstra };

  planning::PlanResult search_path(planning::Cell start, planning::Cell target, bool use_table) {
    return search_on(map_->search(), start, target, use_table);
  }

  planning::PlanResult search_on(planning::GridSearch& search, planning::Cell start,
                                 planning::Cell target, bool use_table) const {
    return algorithm_ == Algorithm::kJps ? (use_table ? search.jump_point_search_plus(start, target)
                                                      : search.jump_point_search(start, target))
           : algorithm_ == Algorithm::kDijkstra ? search.dijkstra(start, target, connectivity_)
                                                : search.astar(start, target, connectivity_);
  }

  /// look_past_specks_max_cells: the search on the map without its specks (the obstacles of at
  /// most that many cells), cut where it comes within inflation_radius_m of a cell the whole map
  /// blocks, so that every cell sent is free on the map the robot plans on. Not found when the
  /// map has no such speck, the goal is unreachable without them too, or the cut leaves less
  /// than a step, or the path without the specks is longer than `max_length` cells, or it
  /// crosses no cell the whole map blocks. `grid` is the map apply() was last given.
  planning::PlanResult look_past_specks(const omniflow::OccupancyGrid& grid, planning::Cell start,
                                        planning::Cell target, double max_length) {
    planning::PlanResult none;
    none.status = planning::PlanStatus::kNoPath;
    const std::span<const std::uint8_t> values = applied_values(grid);
    speck_values_.assign(values.begin(), values.end());
    if (remove_specks(static_cast<int>(grid.width_cells), static_cast<int>(grid.height_cells)) == 0)
      return none;
    fit_map(speck_map_, speck_resolution_m_, grid);
    speck_map_->update(speck_values_);
    planning::PlanResult found = search_on(speck_map_->search(), start, target, false);
    if (found.status != planning::PlanStatus::kFound || found.length > max_length) return none;
    const planning::Grid& searched = map_->searched();
    // One past the last cell the whole map lets the search reach along this path: the cell free,
    // and a diagonal step into it with both cells beside it free (no corner cutting there either).
    const auto step_free = [&](planning::Cell from, planning::Cell to) {
      return searched.free(to) &&
             (from.x == to.x || from.y == to.y ||
              (searched.free({to.x, from.y}) && searched.free({from.x, to.y})));
    };
    std::size_t end = 1;
    while (end < found.cells.size() && step_free(found.cells[end - 1], found.cells[end]))
      ++end;
    if (end == found.cells.size()) return none;  // no speck on the way: nothing to look at
    // Back along the path by the inflation radius: the robot stops where the speck is in sight
    // ahead, not at the edge of its inflation.
    const double back_cells = inflation_radius_m_ / grid.resolution_m;
    double backed = 0.0;
    while (end > 1 && backed < back_cells) {
      const planning::Cell a = found.cells[end - 1], b = found.cells[end - 2];
      backed += std::hypot(a.x - b.x, a.y - b.y);
      --end;
    }
    if (end < 2) return none;
    found.cells.resize(end);
    found.length = 0.0;
    for (std::size_t k = 1; k < end; ++k)
      found.length += std::hypot(found.cells[k].x - found.cells[k - 1].x,
                                 found.cells[k].y - found.cells[k - 1].y);
    return found;
  }

  /// Sets the obstacles of speck_values_ (blocked, not unknown) that form 8-connected components
  /// of at most look_past_specks_max_cells cells to free; returns how many cells it freed.
  std::size_t remove_specks(int width, int height) {
    const auto obstacle = [&](std::size_t i) {
      return speck_values_[i] >= planning::PlanningMap::kBlocked &&
             speck_values_[i] != planning::PlanningMap::kUnknown;
    };
    speck_seen_.assign(speck_values_.size(), 0);
    std::size_t freed = 0;
    for (std::size_t seed = 0; seed < speck_values_.size(); ++seed) {
      if (speck_seen_[seed] != 0 || !obstacle(seed)) continue;
      speck_component_.clear();
      speck_component_.push_back(static_cast<std::uint32_t>(seed));
      speck_seen_[seed] = 1;
      for (std::size_t head = 0; head < speck_component_.size(); ++head) {
        const int x = static_cast<int>(speck_component_[head] % width);
        const int y = static_cast<int>(speck_component_[head] / width);
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            const int nx = x + dx, ny = y + dy;
            if (nx < 0 || ny < 0 || nx >= width || ny >= height) continue;
            const std::size_t n = static_cast<std::size_t>(ny) * width + nx;
            if (speck_seen_[n] != 0 || !obstacle(n)) continue;
            speck_seen_[n] = 1;
            speck_component_.push_back(static_cast<std::uint32_t>(n));
          }
        }
      }
      if (speck_component_.size() > look_past_specks_max_cells_) continue;
      for (const std::uint32_t i : speck_component_)
        speck_values_[i] = 0;
      freed += speck_component_.size();
    }
    return freed;
  }

  /// The cell reachable from `start` (breadth-first over the searched grid's free cells, with the
  /// search's connectivity and no corner cutting, so the search reaches it too) nearest `goal`
  /// within goal_approach_m, if it is nearer than `start` by more than goal_tolerance_m and a
  /// cell's diagonal; else `start`. Ties: the first in row order, so the choice is deterministic.
  planning::Cell nearest_reachable(planning::Cell start, planning::Cell goal, double resolution_m) {
    const planning::Grid& searched = map_->searched();
    if (!searched.free(start)) return start;
    const auto squared = [&](planning::Cell c) {
      const double dx = c.x - goal.x, dy = c.y - goal.y;
      return dx * dx + dy * dy;
    };
    const double reach = goal_approach_m_ / resolution_m;
    const double progress = std::max(goal_tolerance_m_ / resolution_m, std::sqrt(2.0));
    const double from_start = std::sqrt(squared(start)) - progress;
    if (from_start <= 0.0) return start;
    double best_squared = std::min(reach * reach, from_start * from_start) + 1e-9;
    planning::Cell best = start;
    reached_.assign(searched.cell_count(), 0);
    queue_.clear();
    queue_.push_back(start);
    reached_[searched.index(start)] = 1;
    const bool eight = connectivity_ == planning::Connectivity::kEight;
    for (std::size_t head = 0; head < queue_.size(); ++head) {
      const planning::Cell c = queue_[head];
      const double d = squared(c);
      if (d < best_squared || (d == best_squared && searched.index(c) < searched.index(best))) {
        best = c;
        best_squared = d;
      }
      for_each_step(searched, c, eight, [&](planning::Cell n) {
        if (reached_[searched.index(n)] != 0) return;
        reached_[searched.index(n)] = 1;
        queue_.push_back(n);
      });
    }
    return best;
  }

  /// Whether a new map blocks the last path sent, from the controller's target waypoint on. The
  /// cells within the inflation radius of the robot do not count: the robot is there already,
  /// and a new plan would start there too (as omni_controller's path_clearance_m).
  bool path_ahead_blocked() {
    if (!map_stale_ || !last_path_valid_ || sent_cells_.empty()) return false;
    const omniflow::TrackingStatus* tracking = tracking_in_.get();
    const omniflow::PlanarPose* pose = pose_in_.get();
    const omniflow::PlanarPose* goal = goal_in_.get();
    const omniflow::OccupancyGrid* grid = grid_in_.get();
    // The controller's progress must be along the path sent last, and be news of it: a status
    // older than that path counts waypoints of the one before.
    if (tracking == nullptr || pose == nullptr || grid == nullptr || grid->width_cells == 0 ||
        tracking->path_sequence != sent_sequence_ ||
        goal->header.sequence_number != sent_sequence_ || tracking->header.stamp_ns <= sent_ns_ ||
        (tracking->state != omniflow::TrackingState::kTranslating &&
         tracking->state != omniflow::TrackingState::kRotating)) {
      return false;
    }
    if (grid->cells.size() != static_cast<std::size_t>(grid->width_cells) * grid->height_cells)
      return false;  // the tick that plans reports it
    take_map(*grid);
    // A grid that grew since moved its origin by whole cells; one of another resolution is a
    // new map altogether, and the path is planned again on it.
    if (grid->resolution_m != sent_resolution_m_) return true;
    const planning::Grid& searched = map_->searched();
    if (approach_for_blocked_goal_) {
      const planning::Cell goal_at = cell_of(*grid, goal->x_m, goal->z_m);
      const bool goal_free =
          searched.free(goal_at) ||
          (goal_tolerance_m_ > 0.0 && searched.inside(goal_at) &&
           searched.free(nearest_free(goal_at, goal_tolerance_m_ / grid->resolution_m)));
      if (goal_free) return true;
    }
    const planning::Cell shift{
        static_cast<int>(std::lround((sent_origin_x_m_ - grid->origin_x_m) / grid->resolution_m)),
        static_cast<int>(std::lround((sent_origin_z_m_ - grid->origin_z_m) / grid->resolution_m))};
    const auto sent_cell = [&](std::size_t k) {
      return planning::Cell{sent_cells_[k].x + shift.x, sent_cells_[k].y + shift.y};
    };
    const double near_m = inflation_radius_m_ + grid->resolution_m;
    const planning::Cell goal_cell = sent_cell(sent_cells_.size() - 1);
    double ahead_cells = 0.0;
    const double lookahead_cells =
        replan_lookahead_m_ > 0.0 ? replan_lookahead_m_ / grid->resolution_m + 1e-9 : 1e300;
    // The controller counts waypoints; this counts the cells between them too.
    if (tracking->waypoint_index >= sent_waypoint_cells_.size()) return false;
    const std::size_t first = sent_waypoint_cells_[tracking->waypoint_index];
    // From the segment the robot is on: its target's predecessor onwards.
    const std::size_t from =
        tracking->waypoint_index > 0 ? sent_waypoint_cells_[tracking->waypoint_index - 1] : first;
    for (std::size_t k = from; k < sent_cells_.size(); ++k) {
      const planning::Cell c = sent_cell(k);
      if (k > first) {
        const planning::Cell b = sent_cell(k - 1);
        ahead_cells += std::hypot(c.x - b.x, c.y - b.y);
        if (ahead_cells > lookahead_cells) break;
      }
      const double x = grid->origin_x_m + (c.x + 0.5) * grid->resolution_m;
      const double z = grid->origin_z_m + (c.y + 0.5) * grid->resolution_m;
      if (std::hypot(x - pose->x_m, z - pose->z_m) <= near_m) continue;
      // The goal's own neighbourhood is goal_tolerance_m's: a map that grows a speck beside
      // the goal moves the goal at the next plan, and re-planning for each would keep the robot
      // from ever arriving.
      if (std::hypot(c.x - goal_cell.x, c.y - goal_cell.y) * grid->resolution_m <=
          goal_tolerance_m_)
        continue;
      if (!searched.inside(c) || searched.blocked(c)) return true;
    }
    return false;
  }

  /// kept_ = the indices of `cells` a straight line cannot skip: greedily, the farthest cell
  /// whose line from the last one kept crosses free cells only, and the clearance band only
  /// where the cells it replaces ran in the band too. The escape from an inflated start (its
  /// first `escape` cells, which are not free) is kept whole.
  void simplify(const std::vector<planning::Cell>& cells, std::size_t escape) {
    const std::size_t n = cells.size();
    for (std::size_t k = 0; k < std::min(escape, n); ++k)
      kept_.push_back(k);
    std::size_t at = kept_.empty() ? 0 : kept_.back();
    if (kept_.empty()) kept_.push_back(0);
    while (at + 1 < n) {
      std::size_t next = at + 1;
      bool band_so_far = map_->in_clearance_band(cells[at + 1]);
      for (std::size_t k = at + 2; k < n; ++k) {
        band_so_far = band_so_far && map_->in_clearance_band(cells[k - 1]);
        if (!line_clear(cells[at], cells[k], band_so_far)) break;
        next = k;
      }
      kept_.push_back(next);
      at = next;
    }
  }

  /// Whether the straight line between two cell centres crosses free cells only (sampled at a
  /// quarter cell, with both cells of a corner it passes through), and band cells only if
  /// `band_allowed`.
  bool line_clear(planning::Cell a, planning::Cell b, bool band_allowed) const {
    const planning::Grid& searched = map_->searched();
    const double dx = b.x - a.x, dy = b.y - a.y;
    const int steps = static_cast<int>(std::ceil(std::max(std::abs(dx), std::abs(dy)) * 4.0));
    for (int i = 1; i < steps; ++i) {
      const double t = static_cast<double>(i) / steps;
      const double x = a.x + 0.5 + t * dx, y = a.y + 0.5 + t * dy;
      // A sample on a cell boundary (or a corner) looks at the cells on both sides.
      constexpr double kOnBoundary = 1e-6;
      const int x0 = static_cast<int>(std::floor(x - kOnBoundary));
      const int x1 = static_cast<int>(std::floor(x + kOnBoundary));
      const int y0 = static_cast<int>(std::floor(y - kOnBoundary));
      const int y1 = static_cast<int>(std::floor(y + kOnBoundary));
      for (int cy = y0; cy <= y1; ++cy) {
        for (int cx = x0; cx <= x1; ++cx) {
          const planning::Cell c{cx, cy};
          if (!searched.free(c)) return false;
          if (!band_allowed && map_->in_clearance_band(c)) return false;
        }
      }
    }
    return true;
  }

  static planning::Cell cell_of(const omniflow::OccupancyGrid& grid, double x, double z) {
    return {static_cast<int>(std::floor((x - grid.origin_x_m) / grid.resolution_m)),
            static_cast<int>(std::floor((z - grid.origin_z_m) / grid.resolution_m))};
  }

  /// The searched grid's free cell nearest to `goal` within `radius` cells (ties: the first in row
  /// order, so the choice is deterministic), or `goal` itself when there is none.
  planning::Cell nearest_free(planning::Cell goal, double radius) const {
    const planning::Grid& searched = map_->searched();
    const int reach = static_cast<int>(std::floor(radius));
    planning::Cell best = goal;
    double best_squared = radius * radius + 1e-9;
    bool found = false;
    for (int dy = -reach; dy <= reach; ++dy) {
      for (int dx = -reach; dx <= reach; ++dx) {
        const planning::Cell c{goal.x + dx, goal.y + dy};
        const double squared = static_cast<double>(dx * dx + dy * dy);
        if (!searched.free(c) || squared > best_squared || (found && squared == best_squared))
          continue;
        best = c;
        best_squared = squared;
        found = true;
      }
    }
    return best;
  }

  /// Breadth-first, 8-connected without corner cutting, over cells free before inflation, from
  /// `from` to the nearest cell free after it; escape_ holds the cells from `from` to it, or
  /// nothing if the inflated region has no way out.
  void find_escape(planning::Cell from) {
    const planning::Grid& searched = map_->searched();
    const planning::Grid& mapped = map_->mapped();
    const int width = mapped.width();
    const auto index = [&](planning::Cell c) {
      return static_cast<std::size_t>(c.y) * width + c.x;
    };
    parent_.assign(static_cast<std::size_t>(width) * mapped.height(), -1);
    queue_.clear();
    queue_.push_back(from);
    parent_[index(from)] = static_cast<std::int64_t>(index(from));
    for (std::size_t head = 0; head < queue_.size(); ++head) {
      const planning::Cell c = queue_[head];
      if (searched.free(c)) {
        for (planning::Cell at = c;;) {
          escape_.push_back(at);
          const auto p = static_cast<std::size_t>(parent_[index(at)]);
          if (p == index(at)) break;
          at = {static_cast<int>(p % width), static_cast<int>(p / width)};
        }
        std::reverse(escape_.begin(), escape_.end());
        return;
      }
      for_each_step(mapped, c, /*eight=*/true, [&](planning::Cell n) {
        if (parent_[index(n)] >= 0) return;
        parent_[index(n)] = static_cast<std::int64_t>(index(c));
        queue_.push_back(n);
      });
    }
  }

  /// Calls `visit` for each neighbour of `c` free in `grid`, in row order: 8-connected without
  /// corner cutting (a diagonal step needs both cells beside it free), or 4-connected.
  template <class Visit>
  static void for_each_step(const planning::Grid& grid, planning::Cell c, bool eight,
                            Visit&& visit) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if ((dx == 0 && dy == 0) || (!eight && dx != 0 && dy != 0)) continue;
        const planning::Cell n{c.x + dx, c.y + dy};
        if (!grid.free(n)) continue;
        if (dx != 0 && dy != 0 && (!grid.free({c.x + dx, c.y}) || !grid.free({c.x, c.y + dy})))
          continue;
        visit(n);
      }
    }
  }

  void take_map(const omniflow::OccupancyGrid& grid) {
    map_stale_ = false;
    if (apply(grid) > 0) {
      // A map that changes before it has answered a few queries is being built: its JPS+
      // table would be updated at every change and read once (measured at 2 cm: 3-14 ms an
      // update against 0.04-0.8 ms an online search), so it goes, and jps searches online.
      if (queries_on_map_ < kQueriesBeforeTable) map_->search().drop_jump_table();
      queries_on_map_ = 0;
    }
  }

  bool has_footprint() const {
    return footprint_max_x_m_ > footprint_min_x_m_ && footprint_max_z_m_ > footprint_min_z_m_;
  }

  /// The map's values with the cells outside the footprint blocked (the map's own otherwise).
  std::span<const std::uint8_t> within_footprint(const omniflow::OccupancyGrid& map) {
    if (!has_footprint()) return map.cells;
    bounded_values_.assign(map.cells.begin(), map.cells.end());
    for (std::uint32_t row = 0; row < map.height_cells; ++row) {
      const double z = map.origin_z_m + (row + 0.5) * map.resolution_m;
      const bool row_outside = z < footprint_min_z_m_ || z > footprint_max_z_m_;
      for (std::uint32_t column = 0; column < map.width_cells; ++column) {
        const double x = map.origin_x_m + (column + 0.5) * map.resolution_m;
        if (row_outside || x < footprint_min_x_m_ || x > footprint_max_x_m_)
          bounded_values_[static_cast<std::size_t>(row) * map.width_cells + column] =
              planning::PlanningMap::kBlocked;
      }
    }
    return bounded_values_;
  }

  /// The values apply() last brought the planning map to, for the `map` it was given: the
  /// footprint's copy when there is a footprint, else the map's own.
  std::span<const std::uint8_t> applied_values(const omniflow::OccupancyGrid& map) const {
    if (!has_footprint()) return map.cells;
    return bounded_values_;
  }

  /// Makes `planning_map` anew for `map` when there is none yet or `map` has another size or
  /// resolution (radii are counted in cells, so either starts a new map); returns whether it
  /// did. The old map goes first, so that two never coexist at the peak.
  bool fit_map(std::unique_ptr<planning::PlanningMap>& planning_map, double& resolution_m,
               const omniflow::OccupancyGrid& map) const {
    const auto width = static_cast<int>(map.width_cells);
    const auto height = static_cast<int>(map.height_cells);
    if (planning_map && planning_map->width() == width && planning_map->height() == height &&
        map.resolution_m == resolution_m)
      return false;
    planning_map.reset();
    planning_map = std::make_unique<planning::PlanningMap>(width, height, rules(map));
    resolution_m = map.resolution_m;
    return true;
  }

  /// The rules of the searched grid, with radii in `map`'s cells.
  planning::PlanningRules rules(const omniflow::OccupancyGrid& map) const {
    return planning::PlanningRules{unknown_is_blocked_,
                                   unknown_near_blocked_m_ / map.resolution_m,
                                   inflation_radius_m_ / map.resolution_m,
                                   unknown_near_blocked_min_cells_,
                                   clearance_m_ / map.resolution_m,
                                   static_cast<float>(clearance_cost_)};
  }

  /// Brings the planning map to `map`; returns how many searched cells changed (all of them
  /// for a map of a new size or resolution).
  std::size_t apply(const omniflow::OccupancyGrid& map) {
    const std::span<const std::uint8_t> values = within_footprint(map);
    if (fit_map(map_, resolution_m_, map)) {
      map_->update(values);
      return map_->searched().cell_count();
    }
    return map_->update(values);
  }

  Algorithm algorithm_ = Algorithm::kAstar;
  planning::Connectivity connectivity_ = planning::Connectivity::kEight;
  double inflation_radius_m_ = 0.0;
  double clearance_m_ = 0.0;
  double clearance_cost_ = 1.0;
  bool unknown_is_blocked_ = true;
  double unknown_near_blocked_m_ = 0.0;
  std::uint32_t unknown_near_blocked_min_cells_ = 1;
  double footprint_min_x_m_ = 0.0, footprint_min_z_m_ = 0.0;
  double footprint_max_x_m_ = 0.0, footprint_max_z_m_ = 0.0;
  std::vector<std::uint8_t> bounded_values_;  ///< The last map's values, footprint applied.
  double goal_tolerance_m_ = 0.0;
  double goal_approach_m_ = 0.0;
  /// The last path sent leads toward a goal in an obstacle (goal_approach_m): a map that frees
  /// the goal is a reason to plan again.
  bool approach_for_blocked_goal_ = false;
  std::vector<std::uint8_t> reached_;  ///< nearest_reachable's visited cells.
  double start_tolerance_m_ = 0.0;
  std::uint32_t look_past_specks_max_cells_ = 0;
  /// look_past_specks(): the map's values without its specks, planned on in a map of its own
  /// (the search's tables belong to the map they were built on).
  std::vector<std::uint8_t> speck_values_, speck_seen_;
  std::vector<std::uint32_t> speck_component_;
  std::unique_ptr<planning::PlanningMap> speck_map_;
  double speck_resolution_m_ = 0.0;
  std::uint64_t speck_plans_ = 0;
  double look_past_specks_min_detour_m_ = 0.0;
  /// The goal a look at a detour's speck was made for (look_past_specks_min_detour_m).
  bool detour_looked_ = false;
  double detour_goal_x_m_ = 0.0, detour_goal_z_m_ = 0.0;
  std::uint64_t detour_plans_ = 0;
  static constexpr double kNoBound = std::numeric_limits<double>::infinity();
  bool replan_blocked_path_ = false;
  double replan_lookahead_m_ = 0.0;
  bool simplify_path_ = false;
  std::int64_t replan_min_interval_ns_ = 0;
  std::vector<std::size_t> kept_;  ///< The cells of the last plan sent as waypoints.
  std::vector<std::size_t> sent_waypoint_cells_;
  bool map_stale_ = false;  ///< A map arrived that the planning map has not taken yet.
  /// The cells of the last path sent, the goal it answered and when (replan_blocked_path).
  std::vector<planning::Cell> sent_cells_;  ///< In the grid of the origin and resolution below.
  double sent_origin_x_m_ = 0.0, sent_origin_z_m_ = 0.0, sent_resolution_m_ = 0.0;
  std::uint32_t sent_sequence_ = 0;
  std::int64_t sent_ns_ = 0;
  bool last_path_valid_ = false;
  std::uint64_t goal_plans_ = 0, blocked_path_plans_ = 0, approach_plans_ = 0;
  /// Queries a map answers unchanged before jps reads it through a JPS+ table.
  static constexpr std::uint64_t kQueriesBeforeTable = 3;
  std::unique_ptr<planning::PlanningMap> map_;
  std::uint64_t queries_on_map_ = 0;  ///< Answered since the map last changed.

  double resolution_m_ = 0.0;
  std::vector<planning::Cell> escape_, queue_;
  std::vector<std::int64_t> parent_;
  omniflow::Input<omniflow::OccupancyGrid> grid_in_;
  omniflow::Input<omniflow::PlanarPose> pose_in_;
  omniflow::Input<omniflow::PlanarPose> goal_in_;
  omniflow::Input<omniflow::TrackingStatus> tracking_in_;
  omniflow::Output<omniflow::Path> path_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(
    Planner, "planner", "0.1.0",
    "Grid path planner: time-optimised A*, JPS or Dijkstra on an inflated occupancy grid", kParams,
    kPorts)
