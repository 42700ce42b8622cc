// The grid_mapper node: VO's keyframe point sets in, the occupancy grid that the planner plans
// on out (README.md). The mapping itself is occupancy_mapper.hpp.
#include <algorithm>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

#include "occupancy_mapper.hpp"
#include "omniflow/plugin.hpp"
#include "position_matcher.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
namespace mapping = omniflow::grid_mapping;

constexpr omniflow::ParamDecl kParams[] = {
    {"rule", ParamType::kString, "", "evidence", 0, 0, "evidence|paper",
     "evidence: log-odds of points (hits) and of the rays through a cell (misses), with unknown "
     "kept apart; paper: section II.C, blocked when a cell holds more than T1 points, else free"},
    {"resolution_m", ParamType::kDouble, "m", "0.1", 0.005, 10, nullptr,
     "Cell size, H = V of eq. 5"},
    {"min_height_m", ParamType::kDouble, "m", "0.05", -10, 100, nullptr,
     "Points lower than this above the floor are floor: free, never an obstacle"},
    {"max_height_m", ParamType::kDouble, "m", "0.5", -10, 100, nullptr,
     "Points higher than this pass over the robot (its height)"},
    {"max_range_m", ParamType::kDouble, "m", "6", 0.1, 1000, nullptr,
     "Points farther than this from their keyframe's optical centre are left out"},
    {"floor_tolerance_m", ParamType::kDouble, "m", "0.05", 0, 100, nullptr,
     "Points lower than this below the floor are depth errors: left out, not floor evidence"},
    {"carve_margin_m", ParamType::kDouble, "m", "0.15", 0, 100, nullptr,
     "A ray is free evidence only up to this ground distance before its point, plus "
     "carve_margin_fraction of its range (evidence rule)"},
    {"carve_margin_fraction", ParamType::kDouble, "", "0.05", 0, 0.99, nullptr,
     "The part of a ray's range before its point that is not free evidence (see carve_margin_m)"},
    {"keyframe_hits_first", ParamType::kBool, "", "true", 0, 0, nullptr,
     "Within one keyframe, a cell that holds points takes none of that keyframe's misses (the "
     "rays through it to points just behind are the same surface; evidence rule)"},
    {"blocked_count", ParamType::kInt, "", "3", 0, 1e9, nullptr,
     "T1 of the paper's rule: a cell holding more points than this is blocked"},
    {"hit_log_odds", ParamType::kDouble, "", "0.85", 1e-6, 100, nullptr,
     "Evidence that one point in a cell adds (evidence rule)"},
    {"miss_log_odds", ParamType::kDouble, "", "-0.2", -100, -1e-6, nullptr,
     "Evidence that one ray crossing a cell adds (evidence rule)"},
    {"blocked_log_odds", ParamType::kDouble, "", "2.0", -1000, 1000, nullptr,
     "A cell whose evidence reaches this is blocked (evidence rule)"},
    {"free_log_odds", ParamType::kDouble, "", "-0.6", -1000, 1000, nullptr,
     "A cell whose evidence is at most this is free; between the two, unknown (evidence rule)"},
    {"blocked_min_keyframes", ParamType::kInt, "", "1", 1, 1e6, nullptr,
     "Beyond the paper: a cell whose evidence says blocked stays unknown until this many "
     "keyframes have put points in it (one keyframe's wrong depths land as specks; a surface is "
     "seen again from the next); evidence rule"},
    {"window_keyframes", ParamType::kInt, "", "0", 0, 1e9, nullptr,
     "grid holds only the newest this many keyframes (by index): VO drifts, and what it mapped "
     "long ago no longer lines up with the current pose; 0 keeps all"},
    {"growth_margin_m", ParamType::kDouble, "m", "2", 0, 1000, nullptr,
     "When a point falls outside the grid, the grid grows to hold it and this much more"},
    {"min_x_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr,
     "Initial extents, world frame: the grid covers [min_x_m, max_x_m) x [min_z_m, max_z_m) "
     "from the start (none when max <= min); the planner needs its goals inside the grid"},
    {"min_z_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr, "Initial extents (see min_x_m)"},
    {"max_x_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr, "Initial extents (see min_x_m)"},
    {"max_z_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr, "Initial extents (see min_x_m)"},
    {"match_lag_keyframes", ParamType::kInt, "", "0", 0, 1e6, nullptr,
     "Beyond the paper: each set's obstacle points are matched against the map of the keyframes "
     "at least this many older, and the offset that puts them back onto it is published as "
     "position_correction (README.md, \"Matching keyframes to the map\"); 0: no matching"},
    {"match_search_m", ParamType::kDouble, "m", "0.3", 0.02, 1, nullptr,
     "Offsets tried in x and z: [-match_search_m, match_search_m] (searched exhaustively, so the "
     "time grows as its square: 1 m is 11 times 0.3 m's)"},
    {"match_inlier_distance_m", ParamType::kDouble, "m", "0.15", 0.001, 10, nullptr,
     "A point within this distance of an older blocked cell is on a mapped surface"},
    {"match_min_points", ParamType::kDouble, "", "40", 1, 1e6, nullptr,
     "Matched points a direction needs before it is corrected (a face constrains only its "
     "normal)"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"points", PortDirection::kInput, omniflow::PointSet::kTypeName, true,
     "Keyframe points (eq. 4), world frame, metres, with their viewpoint; the sequence number "
     "names the keyframe (a set sent again replaces the first)"},
    {"grid", PortDirection::kOutput, omniflow::OccupancyGrid::kTypeName, false,
     "The map, world frame: at the first release, then after every keyframe (the newest "
     "window_keyframes keyframes when it is set)"},
    {"full_grid", PortDirection::kOutput, omniflow::OccupancyGrid::kTypeName, false,
     "Every keyframe's evidence, whatever window_keyframes says, at the same instants as grid: "
     "the whole map built, for the report"},
    {"position_correction", PortDirection::kOutput, omniflow::PlanarPose::kTypeName, false,
     "With match_lag_keyframes: the offset (world x, z, metres; theta 0) that moves a set's "
     "obstacle points onto the older keyframes' map, along the directions they constrain; "
     "sequence number: the keyframe it was measured on. Only when a match was found"},
};

class GridMapperNode final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    mapping::MapperSettings s;
    s.rule = p.get_string("rule") == "paper" ? mapping::MapRule::kPaperCount
                                             : mapping::MapRule::kEvidence;
    s.resolution_m = p.get_double("resolution_m");
    s.min_height_m = p.get_double("min_height_m");
    s.max_height_m = p.get_double("max_height_m");
    s.max_range_m = p.get_double("max_range_m");
    s.floor_tolerance_m = p.get_double("floor_tolerance_m");
    s.carve_margin_m = p.get_double("carve_margin_m");
    s.carve_margin_fraction = p.get_double("carve_margin_fraction");
    s.keyframe_hits_first = p.get_bool("keyframe_hits_first");
    s.blocked_count = static_cast<int>(p.get_int("blocked_count"));
    s.hit_log_odds = p.get_double("hit_log_odds");
    s.miss_log_odds = p.get_double("miss_log_odds");
    s.blocked_log_odds = p.get_double("blocked_log_odds");
    s.free_log_odds = p.get_double("free_log_odds");
    s.blocked_min_keyframes = static_cast<std::uint32_t>(p.get_int("blocked_min_keyframes"));
    s.growth_margin_m = p.get_double("growth_margin_m");
    s.window_keyframes = static_cast<std::uint32_t>(p.get_int("window_keyframes"));
    s.initial_min_x_m = p.get_double("min_x_m");
    s.initial_min_z_m = p.get_double("min_z_m");
    s.initial_max_x_m = p.get_double("max_x_m");
    s.initial_max_z_m = p.get_double("max_z_m");
    lag_keyframes_ = static_cast<std::uint32_t>(p.get_int("match_lag_keyframes"));
    mapping::MatcherSettings m;
    m.search_m = p.get_double("match_search_m");
    m.step_m = std::min(0.01, m.search_m);
    m.inlier_distance_m = p.get_double("match_inlier_distance_m");
    m.min_constraining_points = p.get_double("match_min_points");
    try {
      if (lag_keyframes_ > 0) matcher_.emplace(s, m, lag_keyframes_);
      mapper_.emplace(s);
      if (s.window_keyframes > 0) {
        s.window_keyframes = 0;
        full_mapper_.emplace(s);
      }
    } catch (const std::exception& e) {
      return omniflow::Status::error(e.what());
    }
    points_in_ = context.input<omniflow::PointSet>("points");
    grid_out_ = context.output<omniflow::OccupancyGrid>("grid");
    full_grid_out_ = context.output<omniflow::OccupancyGrid>("full_grid");
    correction_out_ = context.output<omniflow::PlanarPose>("position_correction");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    bool changed = !published_;
    if (points_in_.fresh() && points_in_.get() != nullptr) {
      const omniflow::PointSet& set = *points_in_.get();
      if (set.header.frame != omniflow::Frame::kWorld) {
        return omniflow::Status::error(fmt::format(
            "point set {} is not in the world frame: grid_mapper takes eq. 4's world points",
            set.header.sequence_number));
      }
      // A gap in the channel's sequence is a set that was replaced before this node ran.
      if (last_channel_sequence_ && points_in_.sequence() > *last_channel_sequence_ + 1)
        missed_sets_ += points_in_.sequence() - *last_channel_sequence_ - 1;
      last_channel_sequence_ = points_in_.sequence();
      try {
        hits_ += mapper_->integrate(set.header.sequence_number, set.viewpoint, set.points);
        if (full_mapper_)
          full_mapper_->integrate(set.header.sequence_number, set.viewpoint, set.points);
      } catch (const std::runtime_error& e) {
        return omniflow::Status::error(
            fmt::format("keyframe {}: {}", set.header.sequence_number, e.what()));
      }
      ++sets_;
      changed = true;
      if (matcher_) {
        const std::optional<mapping::PositionMatch> match = matcher_->add(set);
        matched_sets_ += match ? 1 : 0;
        if (match && match->valid) {
          omniflow::PlanarPose& correction = correction_out_.write();
          correction.header = {context.time_ns, set.header.sequence_number,
                               omniflow::Frame::kWorld};
          correction.x_m = match->offset.x();
          correction.z_m = match->offset.y();
          correction.theta_rad = 0.0;
          ++corrections_;
          correction_sum_m_ += match->offset.norm();
          correction_max_m_ = std::max(correction_max_m_, match->offset.norm());
          both_directions_ += match->constrained_directions == 2 ? 1 : 0;
        }
      }
    }
    if (changed) {
      const omniflow::Header header{context.time_ns, static_cast<std::uint32_t>(sets_),
                                    omniflow::Frame::kWorld};
      omniflow::OccupancyGrid& grid = grid_out_.write();
      mapper_->fill(grid);
      grid.header = header;
      omniflow::OccupancyGrid& full = full_grid_out_.write();
      (full_mapper_ ? *full_mapper_ : *mapper_).fill(full);
      full.header = header;
      published_ = true;
    }
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    omniflow::OccupancyGrid grid;
    (full_mapper_ ? *full_mapper_ : *mapper_).fill(grid);
    std::size_t blocked = 0, free = 0;
    for (const std::uint8_t c : grid.cells) {
      blocked += c == omniflow::OccupancyGrid::kBlocked ? 1 : 0;
      free += c == omniflow::OccupancyGrid::kFree ? 1 : 0;
    }
    fmt::print(stderr,
               "grid_mapper: {} keyframes ({} point sets, {} missed), {} points, {} obstacle "
               "hits; {}x{} cells of {} m: {} blocked, {} free, {} unknown{}\n",
               full_mapper_ ? full_mapper_->keyframes() : mapper_->keyframes(), sets_, missed_sets_,
               mapper_->points_integrated(), hits_, grid.width_cells, grid.height_cells,
               grid.resolution_m, blocked, free, grid.cells.size() - blocked - free,
               full_mapper_ ? fmt::format("; the planning grid holds the newest {} ({} forgotten)",
                                          mapper_->keyframes(), mapper_->keyframes_forgotten())
                            : std::string());
    if (matcher_) {
      fmt::print(stderr,
                 "grid_mapper: matched {} sets against the keyframes {} or more older: {} "
                 "corrections ({} in both x and z), mean {:.3f} m, largest {:.3f} m\n",
                 matched_sets_, lag_keyframes_, corrections_, both_directions_,
                 corrections_ ? correction_sum_m_ / corrections_ : 0.0, correction_max_m_);
    }
    return omniflow::Status::ok();
  }

 private:
  std::optional<mapping::OccupancyMapper> mapper_;
  std::optional<mapping::OccupancyMapper> full_mapper_;  ///< Every keyframe, when windowed.
  bool published_ = false;
  std::uint64_t sets_ = 0, missed_sets_ = 0, hits_ = 0;
  std::optional<std::uint64_t> last_channel_sequence_;
  omniflow::Input<omniflow::PointSet> points_in_;
  omniflow::Output<omniflow::OccupancyGrid> grid_out_, full_grid_out_;
  omniflow::Output<omniflow::PlanarPose> correction_out_;
  std::uint32_t lag_keyframes_ = 0;
  std::optional<mapping::OlderMapMatcher> matcher_;
  std::uint64_t matched_sets_ = 0, corrections_ = 0, both_directions_ = 0;
  double correction_sum_m_ = 0.0, correction_max_m_ = 0.0;
};

}  // namespace

OMNIFLOW_PLUGIN(GridMapperNode, "grid_mapper", "0.1.0",
                "Occupancy grid from VO keyframe points (eq. 4-5), free space carved along the "
                "camera rays",
                kParams, kPorts)
