// The occupancy mapper on a recorded run: time per keyframe, and the built map against the true
// one (Table I, precision, recall) for a sweep of its parameters. The log needs the point sets
// (vo.keyframe_points), the true map (map.grid or world.grid) and the true path
// (robot.true_pose); record them with
//   omniflow run GRAPH --record run.mcap --record-channel vo.keyframe_points
//       --record-channel map.grid --record-channel robot.true_pose
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <initializer_list>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "mission_report.hpp"
#include "occupancy_mapper.hpp"
#include "omniflow/cdr.hpp"
#include "omniflow/mcap.hpp"
#include "omniflow/messages.hpp"
#include "position_matcher.hpp"

namespace {

namespace mapping = omniflow::grid_mapping;
using Clock = std::chrono::steady_clock;

struct Recorded {
  std::vector<omniflow::PointSet> sets;
  omniflow::OccupancyGrid truth;
  std::vector<omniflow::mission::Point> path;
  std::vector<std::int64_t> path_stamps;
};

Recorded load(const std::string& file, const std::string& points_channel) {
  const omniflow::mcap::Contents log = omniflow::mcap::read(file);
  Recorded r;
  for (const auto& m : log.messages) {
    const std::string& topic = log.channels.at(m.channel_id).topic;
    if (topic == points_channel) {
      omniflow::PointSet set;
      omniflow::cdr::deserialize(m.data, set);
      r.sets.push_back(std::move(set));
    } else if (topic == "map.grid" || topic == "world.grid") {
      omniflow::cdr::deserialize(m.data, r.truth);
    } else if (topic == "robot.true_pose") {
      omniflow::PlanarPose pose;
      omniflow::cdr::deserialize(m.data, pose);
      r.path.push_back({pose.x_m, pose.z_m});
      r.path_stamps.push_back(pose.header.stamp_ns);
    }
  }
  return r;
}

struct Case {
  std::string name;
  mapping::MapperSettings settings;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The occupancy mapper on a recorded run: time per keyframe and map quality"};
  std::string file, channel = "vo.keyframe_points", sweep = "default";
  double sight_m = 3.0;
  bool diagnose = false;
  app.add_option("log", file, "MCAP log with point sets, the true map and the true path")
      ->required();
  app.add_option("--channel", channel, "Point-set channel")->capture_default_str();
  app.add_option("--sweep", sweep, "default | all")->check(CLI::IsMember({"default", "all"}));
  app.add_option("--sight-range", sight_m, "Recall: true surfaces within this of the path, m")
      ->capture_default_str();
  app.add_flag("--diagnose", diagnose,
               "Where the band's points lie against the true obstacles along their rays");
  CLI11_PARSE(app, argc, argv);
  mapping::MapperSettings base;  // the node's defaults, with the warehouse's footprint
  Recorded recorded;
  try {
    recorded = load(file, channel);
  } catch (const std::exception& e) {
    fmt::print(stderr, "{}\n", e.what());
    return 2;
  }
  if (recorded.sets.empty() || recorded.truth.width_cells == 0 || recorded.path.empty()) {
    fmt::print(stderr,
               "{}: needs {} ({} sets), map.grid or world.grid ({}), robot.true_pose ({} poses)\n",
               file, channel, recorded.sets.size(),
               recorded.truth.width_cells ? "found" : "missing", recorded.path.size());
    return 2;
  }
  base.initial_max_x_m = 30.0;
  base.initial_max_z_m = 20.0;
  std::vector<Case> cases{{"defaults", base}};
  if (sweep == "all") {
    // One parameter changed at a time, over the values given.
    const auto sweep_double = [&](const char* name, double mapping::MapperSettings::*field,
                                  std::initializer_list<double> values) {
      for (double value : values) {
        Case c{fmt::format("{} {}", name, value), base};
        c.settings.*field = value;
        cases.push_back(c);
      }
    };
    sweep_double("max_range_m", &mapping::MapperSettings::max_range_m, {2.0, 3.0, 4.0, 8.0});
    sweep_double("carve_margin_m", &mapping::MapperSettings::carve_margin_m, {0.0, 0.05, 0.3, 0.5});
    sweep_double("carve_margin_fraction", &mapping::MapperSettings::carve_margin_fraction,
                 {0.0, 0.1, 0.2});
    {
      Case c{"no carve margin (the rays free up to their point)", base};
      c.settings.carve_margin_m = 0.0;
      c.settings.carve_margin_fraction = 0.0;
      cases.push_back(c);
      c.name = "no carve margin, no keyframe_hits_first (the textbook ray model)";
      c.settings.keyframe_hits_first = false;
      cases.push_back(c);
      Case d{"keyframe_hits_first false", base};
      d.settings.keyframe_hits_first = false;
      cases.push_back(d);
    }
    sweep_double("min_height_m", &mapping::MapperSettings::min_height_m, {0.1, 0.15});
    sweep_double("floor_tolerance_m", &mapping::MapperSettings::floor_tolerance_m,
                 {0.02, 0.2, 100.0});
    sweep_double("blocked_log_odds", &mapping::MapperSettings::blocked_log_odds,
                 {0.85, 1.5, 3.0, 5.0});
    sweep_double("miss_log_odds", &mapping::MapperSettings::miss_log_odds, {-0.05, -0.1, -0.4});
    sweep_double("resolution_m", &mapping::MapperSettings::resolution_m, {0.05, 0.2});
    for (std::uint32_t keyframes : {2U, 3U, 5U}) {
      Case c{fmt::format("blocked_min_keyframes {}", keyframes), base};
      c.settings.blocked_min_keyframes = keyframes;
      cases.push_back(c);
    }
    for (int t1 : {0, 2, 5, 10, 20}) {
      Case c{fmt::format("paper rule, T1 = {}", t1), base};
      c.settings.rule = mapping::MapRule::kPaperCount;
      c.settings.blocked_count = t1;
      cases.push_back(c);
    }
  }
  if (diagnose) {
    // Each point in the height band against the true map along its own ray: how far beyond
    // (+) or before (-) the first true obstacle it lies, by range. Only finished keyframes'
    // final sets count once: the last set of each keyframe index.
    const omniflow::OccupancyGrid& t = recorded.truth;
    auto blocked = [&](double x, double z) {
      const auto c = static_cast<long>(std::floor((x - t.origin_x_m) / t.resolution_m));
      const auto r = static_cast<long>(std::floor((z - t.origin_z_m) / t.resolution_m));
      if (c < 0 || r < 0 || c >= long(t.width_cells) || r >= long(t.height_cells)) return true;
      return t.cells[static_cast<std::size_t>(r * t.width_cells + c)] ==
             omniflow::OccupancyGrid::kBlocked;
    };
    std::map<std::uint32_t, const omniflow::PointSet*> last;
    for (const auto& set : recorded.sets)
      last[set.header.sequence_number] = &set;
    const double bins[] = {1, 2, 3, 4, 6, 100};
    std::vector<std::vector<double>> offsets(std::size(bins));
    for (const auto& [id, set] : last) {
      const double vx = set->viewpoint.x_m, vz = set->viewpoint.z_m;
      for (const auto& p : set->points) {
        const double height = -p.y_m;
        if (height < base.min_height_m || height > base.max_height_m) continue;
        const double dx = p.x_m - vx, dz = p.z_m - vz, range = std::hypot(dx, dz);
        if (range < 1e-6) continue;
        double surface = -1;
        for (double s = 0; s < range + 3.0; s += 0.01) {
          if (blocked(vx + dx / range * s, vz + dz / range * s)) {
            surface = s;
            break;
          }
        }
        if (surface < 0) continue;
        std::size_t b = 0;
        while (range > bins[b])
          ++b;
        offsets[b].push_back(range - surface);
      }
    }
    {
      // Heights of the points whose ray meets no true obstacle within range + 0.3 m: floor or
      // free space, so they should all lie on the floor.
      std::vector<double> floor_heights;
      for (const auto& [id, set] : last) {
        const double vx = set->viewpoint.x_m, vz = set->viewpoint.z_m;
        for (const auto& p : set->points) {
          const double dx = p.x_m - vx, dz = p.z_m - vz, range = std::hypot(dx, dz);
          if (range < 1e-6 || range > 3.0) continue;
          bool clear = true;
          for (double s = 0; s < range + 0.3 && clear; s += 0.01)
            clear = !blocked(vx + dx / range * s, vz + dz / range * s);
          if (clear) floor_heights.push_back(-p.y_m);
        }
      }
      std::sort(floor_heights.begin(), floor_heights.end());
      auto q = [&](double f) {
        return floor_heights[static_cast<std::size_t>(f * (floor_heights.size() - 1))];
      };
      if (!floor_heights.empty()) {
        fmt::print(
            "heights of {} points in free space within 3 m (should be 0): p5 {:+.3f} p25 "
            "{:+.3f} median {:+.3f} p75 {:+.3f} p95 {:+.3f}\n",
            floor_heights.size(), q(0.05), q(0.25), q(0.5), q(0.75), q(0.95));
      }
    }
    {
      // The keyframes' optical centres against the true pose at their image's stamp (only a
      // finished keyframe's centre is final; the sets carry the keyframe's own stamp).
      std::vector<double> errors;
      for (const auto& [id, set] : last) {
        const auto it = std::lower_bound(recorded.path_stamps.begin(), recorded.path_stamps.end(),
                                         set->header.stamp_ns);
        if (it == recorded.path_stamps.end()) continue;
        const auto& truth =
            recorded.path[static_cast<std::size_t>(it - recorded.path_stamps.begin())];
        errors.push_back(
            std::hypot(set->viewpoint.x_m - truth.x_m, set->viewpoint.z_m - truth.z_m));
      }
      std::sort(errors.begin(), errors.end());
      if (!errors.empty()) {
        fmt::print(
            "viewpoint error of {} keyframes (vs the true pose at the set's stamp): median "
            "{:.3f} p90 {:.3f} max {:.3f} m\n",
            errors.size(), errors[errors.size() / 2], errors[errors.size() * 9 / 10],
            errors.back());
      }
    }
    {
      // The points behind false obstacles: blocked cells of the default map with no true
      // obstacle within one cell. Their heights and ranges say which error made them.
      mapping::OccupancyMapper mapper(base);
      for (const auto& set : recorded.sets)
        mapper.integrate(set.header.sequence_number, set.viewpoint, set.points);
      auto near_true = [&](double x, double z) {
        for (int dh = -1; dh <= 1; ++dh)
          for (int dv = -1; dv <= 1; ++dv)
            if (blocked(x + dh * t.resolution_m, z + dv * t.resolution_m)) return true;
        return false;
      };
      // The false cells first, then one pass over the points that fall in them.
      const bool list = std::getenv("OMNIFLOW_BENCH_FALSE_CELLS") != nullptr;
      std::map<std::pair<std::int32_t, std::int32_t>, std::vector<std::string>> false_cells;
      const double res = base.resolution_m;
      for (std::int32_t v = 0; v < mapper.height_cells(); ++v)
        for (std::int32_t h = 0; h < mapper.width_cells(); ++h) {
          const mapping::CellIndex cell{mapper.origin().h + h, mapper.origin().v + v};
          if (mapper.classify(cell) != omniflow::OccupancyGrid::kBlocked) continue;
          if (near_true((cell.h + 0.5) * res, (cell.v + 0.5) * res)) continue;
          false_cells[{cell.v, cell.h}];
        }
      std::vector<double> heights, ranges;
      for (const auto& [id, set] : last)
        for (const auto& p : set->points) {
          if (-p.y_m < base.min_height_m || -p.y_m > base.max_height_m) continue;
          const mapping::CellIndex cell = mapper.cell_of(p.x_m, p.z_m);
          const auto found = false_cells.find({cell.v, cell.h});
          if (found == false_cells.end()) continue;
          heights.push_back(-p.y_m);
          ranges.push_back(std::hypot(p.x_m - set->viewpoint.x_m, p.z_m - set->viewpoint.z_m));
          if (list)
            found->second.push_back(fmt::format(
                "    keyframe {} from ({:.2f}, {:.2f}): point ({:.2f}, {:.2f}) at height {:.3f}",
                id, set->viewpoint.x_m, set->viewpoint.z_m, p.x_m, p.z_m, -p.y_m));
        }
      if (list) {
        for (const auto& [at, points] : false_cells) {
          const auto e = mapper.evidence({at.second, at.first});
          fmt::print("  false cell ({:.2f}, {:.2f}): {} hits, {} misses\n", (at.second + 0.5) * res,
                     (at.first + 0.5) * res, e.hits, e.misses);
          for (const std::string& line : points)
            fmt::print("{}\n", line);
        }
      }
      auto quantiles = [](std::vector<double> v) {
        if (v.empty()) return std::string("none");
        std::sort(v.begin(), v.end());
        auto q = [&](double f) { return v[static_cast<std::size_t>(f * (v.size() - 1))]; };
        return fmt::format("p10 {:+.3f} p50 {:+.3f} p90 {:+.3f}", q(0.1), q(0.5), q(0.9));
      };
      fmt::print("false obstacles: {} cells, {} points in them; height {}; range {}\n",
                 false_cells.size(), heights.size(), quantiles(heights), quantiles(ranges));
    }
    fmt::print("point beyond (+) the first true obstacle on its ray, metres, by range:\n");
    double low = 0;
    for (std::size_t b = 0; b < std::size(bins); ++b) {
      auto& v = offsets[b];
      if (v.empty()) continue;
      std::sort(v.begin(), v.end());
      auto q = [&](double f) { return v[static_cast<std::size_t>(f * (v.size() - 1))]; };
      fmt::print(
          "  {:4.1f}-{:4.1f} m: {:6} points, p10 {:+.3f} p25 {:+.3f} median {:+.3f} p75 "
          "{:+.3f} p90 {:+.3f}\n",
          low, bins[b], v.size(), q(0.1), q(0.25), q(0.5), q(0.75), q(0.9));
      low = bins[b];
    }
  }
  std::size_t points = 0;
  for (const auto& s : recorded.sets)
    points += s.points.size();
  fmt::print("{}: {} point sets ({} points), true map {}x{} at {} m, {} path samples\n", file,
             recorded.sets.size(), points, recorded.truth.width_cells, recorded.truth.height_cells,
             recorded.truth.resolution_m, recorded.path.size());
  fmt::print(
      "| case | blocked | precision | recall | length err | width err | ratio err | us/set p50 "
      "| p99 | max |\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Case& c : cases) {
    mapping::OccupancyMapper mapper(c.settings);
    std::vector<double> us;
    us.reserve(recorded.sets.size());
    for (const auto& set : recorded.sets) {
      const auto start = Clock::now();
      mapper.integrate(set.header.sequence_number, set.viewpoint, set.points);
      us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
    }
    omniflow::OccupancyGrid built;
    mapper.fill(built);
    const auto score = omniflow::mission::score_map(built, recorded.truth, recorded.path, sight_m);
    std::sort(us.begin(), us.end());
    auto at = [&](double q) { return us[static_cast<std::size_t>(q * (us.size() - 1))]; };
    fmt::print(
        "| {} | {} | {:.3f} | {:.3f} | {:.2f} % | {:.2f} % | {:.2f} % | {:.0f} | {:.0f} | {:.0f} "
        "|\n",
        c.name, score.built_blocked, score.precision(), score.recall(), 100 * score.length_error,
        100 * score.width_error, 100 * score.ratio_error, at(0.5), at(0.99), us.back());
  }
  // Matching each set against the older keyframes' map (match_lag_keyframes), on the same sets:
  // what it costs the mapping worker on top of integrating, and how often it answers. The sets
  // were recorded without corrections, so the offsets are VO's own drift against its old map.
  fmt::print(
      "\n| match_lag_keyframes | sets matched | corrections | of them x and z | mean offset "
      "| us/set p50 | p99 | max |\n|---|---|---|---|---|---|---|---|\n");
  for (const std::uint32_t lag : {5U, 10U, 20U}) {
    mapping::OlderMapMatcher matcher(base, mapping::MatcherSettings{}, lag);
    std::vector<double> us;
    int matched = 0, corrections = 0, both = 0;
    double offset_sum = 0.0;
    for (const auto& set : recorded.sets) {
      const auto start = Clock::now();
      const auto match = matcher.add(set);
      us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - start).count());
      matched += match ? 1 : 0;
      if (match && match->valid) {
        ++corrections;
        both += match->constrained_directions == 2 ? 1 : 0;
        offset_sum += match->offset.norm();
      }
    }
    std::sort(us.begin(), us.end());
    auto at = [&](double q) { return us[static_cast<std::size_t>(q * (us.size() - 1))]; };
    fmt::print("| {} | {} | {} | {} | {:.3f} m | {:.0f} | {:.0f} | {:.0f} |\n", lag, matched,
               corrections, both, corrections ? offset_sum / corrections : 0.0, at(0.5), at(0.99),
               us.back());
  }
  return 0;
}
