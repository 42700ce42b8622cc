// The mission node: sends goals one after another, follows the tracker's progress, and at the
// end reports goals reached, time taken and eq. 11 RMSE, and draws the run (README.md).
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>

#include "mission_report.hpp"
#include "omniflow/plugin.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
using omniflow::TrackingState;
namespace mission = omniflow::mission;

constexpr omniflow::ParamDecl kParams[] = {
    {"goals", ParamType::kPath, "", nullptr, 0, 0, nullptr,
     "YAML goal list: goals: [{name, x_m, z_m, theta_rad}] (may be empty, goals: [], when goals "
     "come from `remote`)"},
    {"finish_when_done", ParamType::kBool, "", "true", 0, 0, nullptr,
     "End the run once the last goal is done; false: wait for more (remote goals)"},
    {"goal_timeout_s", ParamType::kDouble, "s", "300.0", 0.1, 1e9, nullptr,
     "A goal not reached within this long is given up"},
    {"max_replans", ParamType::kInt, "", "10", 0, 1e6, nullptr,
     "Re-plans allowed per goal before it is given up"},
    {"no_path_retry_s", ParamType::kDouble, "s", "0.0", 0.0, 3600.0, nullptr,
     "A goal the planner finds no path to is asked for again after this long, counted as a "
     "re-plan, while max_replans allows: on a map being built the next map may clear a false "
     "obstacle. 0: the first such answer gives the goal up"},
    {"report_png", ParamType::kString, "", "", 0, 0, nullptr,
     "Picture of the run written at the end ('' for none); relative to the working directory"},
    {"max_trace_points", ParamType::kInt, "", "200000", 1, 1e8, nullptr,
     "Trajectory samples kept for the picture (reserved up front; the report says if cut)"},
    {"map_sight_range_m", ParamType::kDouble, "m", "3.0", 0.1, 1000, nullptr,
     "Map recall counts the true obstacle surfaces within this range of the true path, in line "
     "of sight (reference_grid connected)"},
    {"drive_stop_timeout_s", ParamType::kDouble, "s", "5.0", 0.01, 1e9, nullptr,
     "The drives in safe stop this long (drive_status connected): the goal is given up"},
    {"failure_exit", ParamType::kBool, "", "true", 0, 0, nullptr,
     "A goal given up (no path, timed out, too many re-plans) or a collision fails the run "
     "(non-zero exit); a run stopped early (a duration, Ctrl-C) does not"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"status", PortDirection::kInput, omniflow::TrackingStatus::kTypeName, true,
     "Tracker progress"},
    {"estimate", PortDirection::kInput, omniflow::PlanarPose::kTypeName, true,
     "Estimated pose, world frame"},
    {"true_pose", PortDirection::kInput, omniflow::PlanarPose::kTypeName, false,
     "Ground truth (simulation or motion capture), for eq. 11"},
    {"path", PortDirection::kInput, omniflow::Path::kTypeName, false, "Plans, for eq. 11"},
    {"grid", PortDirection::kInput, omniflow::OccupancyGrid::kTypeName, false,
     "Map, for the picture"},
    {"collisions", PortDirection::kInput, omniflow::Scalar::kTypeName, false,
     "Collision count from the simulator"},
    {"reference_grid", PortDirection::kInput, omniflow::OccupancyGrid::kTypeName, false,
     "The true map (simulation): `grid`, the map navigation used, is scored against it "
     "(Table I, blocked-cell precision and recall) and drawn over it"},
    {"drive_status", PortDirection::kInput, omniflow::DriveStatus::kTypeName, false,
     "The drives' link (omni_drive): safe stops are reported, and one that lasts gives the goal "
     "up"},
    {"remote", PortDirection::kInput, omniflow::RemoteCommand::kTypeName, false,
     "Remote commands (remote_commands): a goal goes first (the active one is superseded), "
     "cancel gives the active goal up"},
    {"mission_status", PortDirection::kOutput, omniflow::MissionStatus::kTypeName, false,
     "Progress every tick: state, the active goal, goals reached and given up"},
    {"goal", PortDirection::kOutput, omniflow::PlanarPose::kTypeName, false,
     "Current goal, world frame; header.sequence_number numbers each request"},
};

enum class Outcome {
  kPending,
  kReached,
  kUnreachable,
  kTimedOut,
  kTooManyReplans,
  kDrivesStopped,
  kCancelled,   ///< a remote cancel: not a failure
  kSuperseded,  ///< a remote goal took its place: not a failure
};

/// A goal the mission failed at (a cancelled or superseded one is not).
bool given_up(Outcome outcome) {
  return outcome == Outcome::kUnreachable || outcome == Outcome::kTimedOut ||
         outcome == Outcome::kTooManyReplans || outcome == Outcome::kDrivesStopped;
}

/// Remote goals the mission makes room for up front (tick() must not allocate).
constexpr std::size_t kRemoteGoalCapacity = 256;

std::string_view to_string(Outcome outcome) {
  switch (outcome) {
    case Outcome::kPending:
      return "not attempted";
    case Outcome::kReached:
      return "reached";
    case Outcome::kUnreachable:
      return "no path";
    case Outcome::kTimedOut:
      return "timed out";
    case Outcome::kTooManyReplans:
      return "too many re-plans";
    case Outcome::kDrivesStopped:
      return "the drives stayed in safe stop";
    case Outcome::kCancelled:
      return "cancelled (remote)";
    case Outcome::kSuperseded:
      return "superseded by a remote goal";
  }
  return "?";
}

std::string_view path_status_name(omniflow::PathStatus status) {
  switch (status) {
    case omniflow::PathStatus::kValid:
      return "the tracker gave up";
    case omniflow::PathStatus::kNoPath:
      return "the goal is not reachable on the map";
    case omniflow::PathStatus::kStartBlocked:
      return "the robot is in an obstacle on the map";
    case omniflow::PathStatus::kGoalBlocked:
      return "the goal is in an obstacle";
    case omniflow::PathStatus::kOutOfMap:
      return "outside the map";
    case omniflow::PathStatus::kNoMap:
      return "no map";
    case omniflow::PathStatus::kNoPose:
      return "no pose";
    case omniflow::PathStatus::kApproach:
      return "the approach toward a blocked goal ended";
  }
  return "?";
}

/// How soon a goal is asked for again while the planner has no map or no pose yet.
constexpr std::int64_t kRetryNs = 100'000'000;

class Mission final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    try {
      goals_ = mission::load_goals(p.get_path("goals"), /*allow_empty=*/true);
    } catch (const std::runtime_error& e) {
      return omniflow::Status::error(e.what());
    }
    finish_when_done_ = p.get_bool("finish_when_done");
    if (goals_.empty() && finish_when_done_) {
      return omniflow::Status::error(fmt::format(
          "{}: the goal list is empty; with finish_when_done: true the mission would be over "
          "before it began (set it false to take goals from `remote`)",
          p.get_path("goals")));
    }
    goals_.reserve(goals_.size() + kRemoteGoalCapacity);
    results_.assign(goals_.size(), {});
    results_.reserve(goals_.capacity());
    remote_in_ = context.input<omniflow::RemoteCommand>("remote");
    timeout_ns_ = static_cast<std::int64_t>(p.get_double("goal_timeout_s") * 1e9);
    max_replans_ = static_cast<std::uint32_t>(p.get_int("max_replans"));
    no_path_retry_ns_ = static_cast<std::int64_t>(p.get_double("no_path_retry_s") * 1e9);
    report_png_ = p.get_string("report_png");
    const auto capacity = static_cast<std::size_t>(p.get_int("max_trace_points"));
    truth_.reserve(capacity);
    estimate_.reserve(capacity);
    planned_.reserve(capacity);
    path_.reserve(65536);
    collision_points_.reserve(1024);
    status_in_ = context.input<omniflow::TrackingStatus>("status");
    estimate_in_ = context.input<omniflow::PlanarPose>("estimate");
    truth_in_ = context.input<omniflow::PlanarPose>("true_pose");
    path_in_ = context.input<omniflow::Path>("path");
    grid_in_ = context.input<omniflow::OccupancyGrid>("grid");
    collisions_in_ = context.input<omniflow::Scalar>("collisions");
    reference_in_ = context.input<omniflow::OccupancyGrid>("reference_grid");
    sight_range_m_ = p.get_double("map_sight_range_m");
    failure_exit_ = p.get_bool("failure_exit");
    drive_stop_timeout_ns_ = static_cast<std::int64_t>(p.get_double("drive_stop_timeout_s") * 1e9);
    drive_in_ = context.input<omniflow::DriveStatus>("drive_status");
    goal_out_ = context.output<omniflow::PlanarPose>("goal");
    status_out_ = context.output<omniflow::MissionStatus>("mission_status");
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    const omniflow::Status status = advance(context);
    publish_status(context, status.is_finished());
    return status;
  }

  /// The mission's tick: the goal list, the planner's answers and the tracker's progress.
  omniflow::Status advance(const omniflow::TickContext& context) {
    now_ns_ = context.time_ns;
    if (grid_in_.fresh()) grid_ = *grid_in_.get();  // a new map: the one copy, for the picture
    if (reference_in_.fresh()) reference_ = *reference_in_.get();
    const omniflow::PlanarPose* estimate = estimate_in_.get();
    if (estimate == nullptr) return omniflow::Status::ok();  // wait for localisation
    if (path_in_.fresh()) take_path(*path_in_.get());
    record(*estimate);
    if (remote_in_.fresh()) {
      if (const omniflow::Status s = take_remote(*remote_in_.get()); !s.is_ok() || s.is_finished())
        return s;
    }
    const bool drives_stopped = watch_drives();
    if (current_ == goals_.size()) return omniflow::Status::ok();
    if (drives_stopped && requested_) return finish_goal(Outcome::kDrivesStopped);
    if (!requested_) {
      request(context, /*replan=*/false);
      return omniflow::Status::ok();
    }
    Result& result = results_[current_];
    // No map or no pose yet (a map that is built as the robot goes, a filter still starting):
    // not an answer about the goal. Ask again shortly, without counting a re-plan.
    const bool not_ready = path_answered_ && (answer_status_ == omniflow::PathStatus::kNoMap ||
                                              answer_status_ == omniflow::PathStatus::kNoPose);
    if (not_ready) {
      if (now_ns_ - answered_ns_ >= kRetryNs) request(context, /*replan=*/true);
      if (now_ns_ - result.started_ns > timeout_ns_) return finish_goal(Outcome::kTimedOut);
      return omniflow::Status::ok();
    }
    const omniflow::TrackingStatus* status = status_in_.get();
    if (status != nullptr && status->path_sequence == request_sequence_ && path_answered_) {
      if (status->state == TrackingState::kGoalReached) {
        if (answer_status_ != omniflow::PathStatus::kApproach)
          return finish_goal(Outcome::kReached);
        // The end of an approach toward a goal the map blocked: from here, with the closer
        // look on the map, the planner either finds the goal or says why not.
        ++result.approaches;
        if (++result.replans > max_replans_) return finish_goal(Outcome::kTooManyReplans);
        request(context, /*replan=*/true);
        return omniflow::Status::ok();
      }
      if (status->state == TrackingState::kNoPath) {
        result.answer = answer_status_;
        if (no_path_retry_ns_ == 0 || result.replans >= max_replans_)
          return finish_goal(Outcome::kUnreachable);
        if (now_ns_ - answered_ns_ >= no_path_retry_ns_) {
          ++result.replans;
          ++result.no_path_retries;
          request(context, /*replan=*/true);
          return omniflow::Status::ok();
        }
      }
      if (status->replan_requests > replans_seen_) {
        replans_seen_ = status->replan_requests;
        if (++result.replans > max_replans_) return finish_goal(Outcome::kTooManyReplans);
        request(context, /*replan=*/true);
        return omniflow::Status::ok();
      }
    }
    if (now_ns_ - result.started_ns > timeout_ns_) return finish_goal(Outcome::kTimedOut);
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    print_report();
    if (!report_png_.empty()) {
      try {
        mission::Picture picture{&grid_,    nullptr, planned_,         truth_,
                                 estimate_, goals_,  collision_points_};
        if (reference_.width_cells > 0) picture.reference = &reference_;
        mission::write_picture(report_png_, picture);
        fmt::print("  picture: {}\n", report_png_);
      } catch (const std::runtime_error& e) {
        return omniflow::Status::error(fmt::format("report picture: {}", e.what()));
      }
    }
    if (!failure_exit_) return omniflow::Status::ok();
    std::size_t goals_given_up = 0;
    for (const Result& r : results_)
      goals_given_up += given_up(r.outcome) ? 1 : 0;
    if (goals_given_up > 0 || collisions_ > 0) {
      return omniflow::Status::error(fmt::format(
          "the mission failed: {} goal(s) given up, {} collision(s) (failure_exit: false accepts "
          "it)",
          goals_given_up, collisions_));
    }
    return omniflow::Status::ok();
  }

 private:
  struct Result {
    Outcome outcome = Outcome::kPending;
    std::int64_t started_ns = 0;
    std::int64_t ended_ns = 0;
    std::uint32_t replans = 0;
    std::uint32_t no_path_retries = 0;  ///< Of the re-plans, those after a "no path" answer.
    std::uint32_t approaches = 0;       ///< Of the re-plans, those at the end of an approach path.
    omniflow::PathStatus answer = omniflow::PathStatus::kValid;  ///< Why there was no path.
    /// Where the robot truly stood when the goal ended, from the goal (NaN: no true pose).
    double true_distance_m = std::numeric_limits<double>::quiet_NaN();
    std::uint64_t collisions_before = 0;  ///< The simulator's count when the goal was first sent.
    std::uint64_t collisions = 0;         ///< Collisions on the way to it.
  };

  /// True when the drives have been in safe stop for drive_stop_timeout_s (the timer restarts
  /// with each goal, so that every goal given up waited as long).
  bool watch_drives() {
    if (!drive_in_.fresh() || drive_in_.get() == nullptr) {
      return safe_stop_since_ns_ >= 0 && now_ns_ - safe_stop_since_ns_ > drive_stop_timeout_ns_;
    }
    const omniflow::DriveStatus& status = *drive_in_.get();
    drives_ = status;
    drives_seen_ = true;
    if (status.state != omniflow::DriveLinkState::kSafeStop) {
      safe_stop_since_ns_ = -1;
      return false;
    }
    if (safe_stop_since_ns_ < 0) safe_stop_since_ns_ = now_ns_;
    return now_ns_ - safe_stop_since_ns_ > drive_stop_timeout_ns_;
  }

  void publish_status(const omniflow::TickContext& context, bool finished) {
    omniflow::MissionStatus& out = status_out_.write();
    out.header = {context.time_ns, static_cast<std::uint32_t>(context.release_index),
                  omniflow::Frame::kWorld};
    const bool active = current_ < goals_.size() && requested_;
    out.state = finished ? omniflow::MissionState::kDone
                : active ? omniflow::MissionState::kActive
                         : omniflow::MissionState::kWaiting;
    out.goal_number = active ? static_cast<std::uint32_t>(current_ + 1) : 0;
    out.goals_total = static_cast<std::uint32_t>(goals_.size());
    out.goals_reached = 0;
    out.goals_given_up = 0;
    for (const Result& r : results_) {
      out.goals_reached += r.outcome == Outcome::kReached ? 1 : 0;
      out.goals_given_up += given_up(r.outcome) ? 1 : 0;
    }
    out.goal_x_m = active ? goals_[current_].x_m : 0.0;
    out.goal_z_m = active ? goals_[current_].z_m : 0.0;
    out.goal_elapsed_s =
        active ? static_cast<double>(now_ns_ - results_[current_].started_ns) * 1e-9 : 0.0;
    out.goal_replans = active ? results_[current_].replans : 0;
  }

  /// A remote goal goes in front of the list; a cancel ends the active goal. The controller
  /// reads the same commands (its stop, resume and cancel).
  omniflow::Status take_remote(const omniflow::RemoteCommand& command) {
    const bool active = current_ < goals_.size() && requested_;
    if (command.kind == omniflow::RemoteCommandKind::kCancel) {
      if (!active) return omniflow::Status::ok();
      return finish_goal(Outcome::kCancelled);
    }
    if (command.kind != omniflow::RemoteCommandKind::kGoal) return omniflow::Status::ok();
    if (goals_.size() == goals_.capacity()) {
      ++remote_goals_refused_;  // said in the report; the reserve is kRemoteGoalCapacity
      return omniflow::Status::ok();
    }
    ++remote_goals_;
    // Short enough for the string's own buffer: inserting it does not allocate.
    mission::Goal goal{fmt::format("remote {}", remote_goals_ % 100000), command.x_m, command.z_m,
                       command.theta_rad};
    const std::size_t at = active ? current_ + 1 : current_;
    goals_.insert(goals_.begin() + static_cast<std::ptrdiff_t>(at), std::move(goal));
    results_.insert(results_.begin() + static_cast<std::ptrdiff_t>(at), Result{});
    if (active) return finish_goal(Outcome::kSuperseded);
    return omniflow::Status::ok();
  }

  void request(const omniflow::TickContext& context, bool replan) {
    if (!replan) {
      results_[current_].started_ns = now_ns_;
      results_[current_].collisions_before = collisions_;
    }
    requested_ = true;
    path_answered_ = false;
    ++request_sequence_;
    const mission::Goal& goal = goals_[current_];
    omniflow::PlanarPose& out = goal_out_.write();
    out.header = {context.time_ns, request_sequence_, omniflow::Frame::kWorld};
    out.x_m = goal.x_m;
    out.z_m = goal.z_m;
    out.theta_rad = goal.theta_rad;
  }

  omniflow::Status finish_goal(Outcome outcome) {
    Result& result = results_[current_];
    result.outcome = outcome;
    result.ended_ns = now_ns_;
    result.collisions = collisions_ - result.collisions_before;
    // A goal reached by the estimate is only as near in truth as the estimate is right.
    if (const omniflow::PlanarPose* truth = truth_in_.get(); truth != nullptr) {
      result.true_distance_m =
          std::hypot(truth->x_m - goals_[current_].x_m, truth->z_m - goals_[current_].z_m);
    }
    ++current_;
    requested_ = false;
    if (outcome == Outcome::kDrivesStopped)
      safe_stop_since_ns_ = now_ns_;  // the next goal waits too
    if (current_ < goals_.size() || !finish_when_done_) return omniflow::Status::ok();
    return omniflow::Status::finished(fmt::format("mission over, {}", reached_summary()));
  }

  /// A goal reached with a collision on the way is not counted as reached: it is said apart.
  std::string reached_summary() const {
    std::size_t clean = 0, collided = 0;
    for (const Result& r : results_) {
      if (r.outcome != Outcome::kReached) continue;
      ++(r.collisions == 0 ? clean : collided);
    }
    return fmt::format("{} of {} goals reached{}{}", clean, goals_.size(),
                       collided > 0 ? fmt::format(", {} more after a collision", collided) : "",
                       remote_goals_refused_ > 0
                           ? fmt::format(", {} remote goal(s) refused (more than {} in one run)",
                                         remote_goals_refused_, kRemoteGoalCapacity)
                           : "");
  }

  void take_path(const omniflow::Path& path) {
    if (path.header.sequence_number != request_sequence_) return;  // an answer to an older request
    path_answered_ = true;
    answer_status_ = path.status;
    answered_ns_ = now_ns_;
    path_.clear();
    if (path.status != omniflow::PathStatus::kValid &&
        path.status != omniflow::PathStatus::kApproach)
      return;
    path_.assign(path.waypoints.begin(), path.waypoints.end());
    for (const auto& w : path.waypoints)
      keep(planned_, {w.x_m, w.z_m});
    keep(planned_, {NAN, NAN});
  }

  void record(const omniflow::PlanarPose& estimate) {
    const omniflow::TrackingStatus* status = status_in_.get();
    const omniflow::PlanarPose* truth = truth_in_.get();
    keep(estimate_, {estimate.x_m, estimate.z_m});
    if (truth != nullptr) keep(truth_, {truth->x_m, truth->z_m});
    if (collisions_in_.fresh() && truth != nullptr) {
      if (collision_points_.size() < collision_points_.capacity()) {
        collision_points_.push_back({truth->x_m, truth->z_m});
      }
      collisions_ = static_cast<std::uint64_t>(collisions_in_.get()->value);
    }
    // Eq. 11 counts the samples where the robot follows the current plan.
    const bool tracking =
        status != nullptr && status->path_sequence == request_sequence_ &&
        (status->state == TrackingState::kTranslating || status->state == TrackingState::kRotating);
    if (!tracking || truth == nullptr || path_.empty()) return;
    const mission::Point actual{truth->x_m, truth->z_m};
    const std::size_t i = status->waypoint_index;
    // The segments around the tracker's target: the nearest point of a path that doubles back
    // on itself is taken from where the robot is, not from another pass.
    const mission::Point nearest =
        mission::nearest_on_path(path_, i >= 2 ? i - 2 : 0, i + 2, actual);
    cross_track_error_.add(actual, nearest);
    if (i < path_.size()) target_error_.add(actual, {path_[i].x_m, path_[i].z_m});
    const double dx = truth->x_m - estimate.x_m, dz = truth->z_m - estimate.z_m;
    estimation_sum_ += dx * dx + dz * dz;
  }

  void print_map_score() const {
    const mission::MapScore score = mission::score_map(grid_, reference_, truth_, sight_range_m_);
    fmt::print("  map (the paper's Table I: the built map against the true one, {} m cells):\n",
               grid_.resolution_m);
    auto extents = [](const mission::MapScore::Extents& e) {
      return e.any ? fmt::format("X ({}, {}) Z ({}, {}): {:.3f} x {:.3f} m, ratio {:.4f}", e.x_max,
                                 e.x_min, e.z_max, e.z_min, e.length_m, e.width_m,
                                 e.length_m / e.width_m)
                   : std::string("no blocked cell");
    };
    fmt::print("    built: {}\n    true:  {}\n", extents(score.built), extents(score.truth));
    if (score.built.any && score.truth.any) {
      fmt::print("    length error {:.2f} %, width error {:.2f} %, ratio error {:.2f} %\n",
                 100 * score.length_error, 100 * score.width_error, 100 * score.ratio_error);
    }
    fmt::print(
        "    blocked cells: {} built, precision {:.3f} (a true obstacle within one cell); recall "
        "{:.3f} of the {} true obstacle-surface cells in sight within {} m of the path\n",
        score.built_blocked, score.precision(), score.recall(), score.visible_surface,
        sight_range_m_);
  }

  void keep(std::vector<mission::Point>& trace, mission::Point p) {
    if (trace.size() < trace.capacity()) {
      trace.push_back(p);
    } else {
      trace_cut_ = true;
    }
  }

  void print_report() const {
    fmt::print("mission: {}, {:.1f} s of logical time\n", reached_summary(),
               static_cast<double>(now_ns_) * 1e-9);
    for (std::size_t k = 0; k < goals_.size(); ++k) {
      const Result& r = results_[k];
      const mission::Goal& g = goals_[k];
      if (r.outcome == Outcome::kPending && k == current_ && requested_) {
        // The run ended (a duration, a stop) while the robot was on its way.
        fmt::print(
            "  {}. {} ({:.2f}, {:.2f}): under way for {:.1f} s when the run ended, {} "
            "re-plan(s)\n",
            k + 1, g.name, g.x_m, g.z_m, static_cast<double>(now_ns_ - r.started_ns) * 1e-9,
            r.replans);
        continue;
      }
      if (r.outcome == Outcome::kPending) {
        fmt::print("  {}. {} ({:.2f}, {:.2f}): not attempted\n", k + 1, g.name, g.x_m, g.z_m);
        continue;
      }
      const std::string outcome =
          r.outcome == Outcome::kUnreachable
              ? fmt::format("{} ({})", to_string(r.outcome), path_status_name(r.answer))
              : std::string(to_string(r.outcome));
      const std::string truly = r.outcome == Outcome::kReached && std::isfinite(r.true_distance_m)
                                    ? fmt::format(", truly {:.2f} m from it", r.true_distance_m)
                                    : std::string();
      const std::string collided =
          r.collisions > 0 ? fmt::format(", {} collision(s) on the way", r.collisions) : "";
      const std::string retried = r.no_path_retries > 0
                                      ? fmt::format(" ({} after no path: {})", r.no_path_retries,
                                                    path_status_name(r.answer))
                                      : "";
      const std::string approached =
          r.approaches > 0
              ? fmt::format(" ({} at the end of an approach toward it: the map blocked it)",
                            r.approaches)
              : "";
      fmt::print(
          "  {}. {} ({:.2f}, {:.2f}): {} after {:.1f} s (at t = {:.1f} s), {} re-plan(s){}{}{}{}\n",
          k + 1, g.name, g.x_m, g.z_m, outcome,
          static_cast<double>(r.ended_ns - r.started_ns) * 1e-9,
          static_cast<double>(r.ended_ns) * 1e-9, r.replans, retried, approached, collided, truly);
    }
    const std::size_t n = cross_track_error_.samples();
    if (n > 0) {
      fmt::print("  tracking, eq. 11 (the true position, {} samples while the plan is followed):\n",
                 n);
      auto line = [](std::string_view what, const mission::TrackingError& e) {
        fmt::print("    {}: RMSE(x) = {:.4f} m, RMSE(z) = {:.4f} m, RMSE(track) = {:.4f} m\n", what,
                   e.rmse_x(), e.rmse_z(), e.rmse_track());
      };
      line("cross-track, to the nearest point of the plan", cross_track_error_);
      line("to the target cell centre O_i, the paper's P_e", target_error_);
      fmt::print("  estimation: RMSE of the estimated against the true position = {:.4f} m\n",
                 std::sqrt(estimation_sum_ / static_cast<double>(n)));
    } else {
      fmt::print("  tracking: no samples (no true_pose connected, or no plan was followed)\n");
    }
    fmt::print("  collisions: {}\n", collisions_);
    if (drives_seen_) {
      fmt::print("  drives: {} safe stop(s), {} recover(ies), faults seen: {}{}\n",
                 drives_.safe_stops, drives_.recoveries,
                 omniflow::drive_fault_names(drives_.fault_flags_seen),
                 drives_.state == omniflow::DriveLinkState::kSafeStop
                     ? fmt::format("; in safe stop at the end ({})",
                                   omniflow::drive_fault_names(drives_.fault_flags))
                     : std::string());
    }
    if (reference_.width_cells > 0 && grid_.width_cells > 0) print_map_score();
    if (trace_cut_) {
      fmt::print("  note: the picture's traces were cut at max_trace_points = {}\n",
                 truth_.capacity());
    }
  }

  std::vector<mission::Goal> goals_;
  std::vector<Result> results_;
  std::size_t current_ = 0;
  bool requested_ = false;
  bool path_answered_ = false;
  omniflow::PathStatus answer_status_ = omniflow::PathStatus::kValid;
  std::int64_t answered_ns_ = 0;
  std::uint32_t request_sequence_ = 0;
  std::uint32_t replans_seen_ = 0;
  std::uint32_t max_replans_ = 10;
  std::int64_t no_path_retry_ns_ = 0;
  std::int64_t timeout_ns_ = 0;
  std::int64_t now_ns_ = 0;
  std::string report_png_;
  std::vector<omniflow::Waypoint> path_;
  std::vector<mission::Point> truth_;
  std::vector<mission::Point> estimate_;
  std::vector<mission::Point> planned_;
  std::vector<mission::Point> collision_points_;
  bool trace_cut_ = false;
  std::uint64_t collisions_ = 0;
  mission::TrackingError cross_track_error_, target_error_;
  double estimation_sum_ = 0.0;
  omniflow::OccupancyGrid grid_, reference_;
  double sight_range_m_ = 3.0;
  bool failure_exit_ = true;
  bool finish_when_done_ = true;
  std::uint32_t remote_goals_ = 0;
  std::uint32_t remote_goals_refused_ = 0;
  omniflow::Input<omniflow::RemoteCommand> remote_in_;
  omniflow::Output<omniflow::MissionStatus> status_out_;
  std::int64_t drive_stop_timeout_ns_ = 0;
  std::int64_t safe_stop_since_ns_ = -1;
  omniflow::DriveStatus drives_;
  bool drives_seen_ = false;
  omniflow::Input<omniflow::DriveStatus> drive_in_;
  omniflow::Input<omniflow::TrackingStatus> status_in_;
  omniflow::Input<omniflow::PlanarPose> estimate_in_;
  omniflow::Input<omniflow::PlanarPose> truth_in_;
  omniflow::Input<omniflow::Path> path_in_;
  omniflow::Input<omniflow::OccupancyGrid> grid_in_, reference_in_;
  omniflow::Input<omniflow::Scalar> collisions_in_;
  omniflow::Output<omniflow::PlanarPose> goal_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(Mission, "mission", "0.1.0",
                "Drives a goal list through the planner and tracker; reports eq. 11 RMSE and a "
                "picture",
                kParams, kPorts)
