// Remote commands from DDS into the graph: goal (RViz's "2D Goal Pose" on goal_pose, or
// `omniflow monitor goal`), cancel, stop, resume. A source node: what it emits is recorded,
// and replay feeds it from the log, so a run steered from afar replays bit for bit.
//
// Threads. An intake thread (started in start()) takes DDS samples, refuses what it can judge
// alone (NaN, frame, stamp, robot) and queues the rest without allocating; tick() checks goals
// against the latest map, emits one command per tick and queues the answer; the intake thread
// publishes every answer on command_status. tick() neither blocks nor allocates.
#include <time.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <thread>

#include <fmt/format.h>

#include "command_validation.hpp"
#include "omniflow/dds/dds.hpp"
#include "omniflow/dds/reader.hpp"
#include "omniflow/dds/ros2_conversions.hpp"
#include "omniflow/plugin.hpp"
#include "spsc_queue.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
using omniflow::RemoteCommandKind;
using omniflow::remote::Verdict;

constexpr omniflow::ParamDecl kParams[] = {
    {"max_age_s", ParamType::kDouble, "s", "2.0", 0.01, 3600.0, nullptr,
     "A request stamped longer ago than this (or this far in the future) is refused as stale"},
    {"clearance_m", ParamType::kDouble, "m", "0.3", 0.0, 10.0, nullptr,
     "A goal with a blocked cell within this distance is refused (the robot's footprint "
     "radius: the planner could not reach it)"},
};

constexpr omniflow::PortDecl kPorts[] = {
    {"grid", PortDirection::kInput, omniflow::OccupancyGrid::kTypeName, true,
     "The map goals are checked against (the planner's: known, or being built)"},
    {"command", PortDirection::kOutput, omniflow::RemoteCommand::kTypeName, false,
     "Validated commands, one per tick at most, world frame"},
};

std::int64_t realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

/// A command on its way from the intake thread to tick().
struct Pending {
  std::uint32_t request_id;
  RemoteCommandKind kind;
  double x_m, z_m, theta_rad;
  std::int64_t received_monotonic_ns;
};

/// An answer on its way from tick() to the intake thread.
struct Answer {
  std::uint32_t request_id;
  RemoteCommandKind kind;
  Verdict verdict;
  std::int64_t graph_time_ns;
};

class RemoteCommands final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto dds = context.dds();
    enabled_ = dds.enabled;
    if (!enabled_) {
      // DDS switched off for this run (dds.enabled: false): no commands can come, and the
      // node emits nothing. Said, so that nobody waits for a goal that cannot arrive.
      fmt::print(stderr, "remote_commands: DDS is off in this graph: no remote commands\n");
    }
    domain_id_ = dds.domain_id;
    robot_ = std::string(dds.robot_namespace);
    config_ = std::string(dds.config_file);
    avoid_cpu_ = dds.avoid_cpu;
    prefix_ = robot_.empty() ? "rt/" : "rt/" + robot_ + "/";
    max_age_s_ = context.params().get_double("max_age_s");
    clearance_m_ = context.params().get_double("clearance_m");
    grid_in_ = context.input<omniflow::OccupancyGrid>("grid");
    command_out_ = context.output<omniflow::RemoteCommand>("command");
    return omniflow::Status::ok();
  }

  omniflow::Status start() override {
    if (!enabled_) return omniflow::Status::ok();
    // The intake thread and any DDS thread made here stay off the control loop's CPU.
    const omniflow::dds::AvoidCpu off_the_control_cpu(avoid_cpu_);
    try {
      participant_ = omniflow::dds::create_participant(
          domain_id_, config_, robot_.empty() ? "omniflow" : "omniflow/" + robot_);
      goal_reader_ = std::make_unique<omniflow::dds::TopicReader>(
          participant_.get(), prefix_ + "goal_pose", "geometry_msgs::msg::dds_::PoseStamped_",
          /*reliable=*/true, /*transient_local=*/false, 16);
      request_reader_ = std::make_unique<omniflow::dds::TopicReader>(
          participant_.get(), prefix_ + "command", "omniflow::RemoteRequest", true, false, 64);
      status_writer_ = std::make_unique<omniflow::dds::TopicWriter>(
          participant_.get(), prefix_ + "command_status", "omniflow::CommandStatus",
          omniflow::dds::WriterQos{true, false, 64});
      // One wait for both readers: a command is taken the moment it arrives.
      waitset_ = omniflow::dds::Entity(
          omniflow::dds::checked(dds_create_waitset(participant_.get()), "DDS waitset"));
      omniflow::dds::checked(dds_waitset_attach(waitset_.get(), goal_reader_->read_condition(), 0),
                             "waitset");
      omniflow::dds::checked(
          dds_waitset_attach(waitset_.get(), request_reader_->read_condition(), 1), "waitset");
    } catch (const std::exception& e) {
      return omniflow::Status::error(fmt::format("DDS: {}", e.what()));
    }
    thread_ = std::thread([this] { intake_loop(); });
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext& context) override {
    if (auto pending = inbox_.pop()) {
      Verdict verdict = Verdict::kAccepted;
      if (pending->kind == RemoteCommandKind::kGoal) {
        const omniflow::OccupancyGrid* grid = grid_in_.get();
        verdict = grid == nullptr ? Verdict::kNoMap
                                  : omniflow::remote::check_goal_on_map(*grid, pending->x_m,
                                                                        pending->z_m, clearance_m_);
      }
      if (omniflow::remote::accepted(verdict)) {
        omniflow::RemoteCommand& out = command_out_.write();
        out.header = {context.time_ns, ++emitted_, omniflow::Frame::kWorld};
        out.request_id = pending->request_id;
        out.kind = pending->kind;
        out.x_m = pending->x_m;
        out.z_m = pending->z_m;
        out.theta_rad = pending->theta_rad;
        record_latency(monotonic_ns() - pending->received_monotonic_ns);
      }
      if (!outbox_.push({pending->request_id, pending->kind, verdict, context.time_ns})) {
        lost_answers_.fetch_add(1, std::memory_order_relaxed);
      }
    }
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    if (!enabled_) return omniflow::Status::ok();
    stopping_.store(true, std::memory_order_release);
    if (thread_.joinable()) thread_.join();
    const std::size_t n = std::min<std::size_t>(latency_count_, latencies_.size());
    std::array<std::int64_t, 1024> sorted{};
    std::copy_n(latencies_.begin(), n, sorted.begin());
    std::sort(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(n));
    fmt::print("remote_commands: {} accepted, {} refused{}", accepted_.load(), refused_.load(),
               n > 0 ? fmt::format("; from receipt to the graph: median {:.2f} ms, max {:.2f} ms",
                                   static_cast<double>(sorted[n / 2]) * 1e-6,
                                   static_cast<double>(sorted[n - 1]) * 1e-6)
                     : std::string());
    fmt::print("{}\n", lost_answers_.load() > 0
                           ? fmt::format(" ({} answers lost: the answer queue was full)",
                                         lost_answers_.load())
                           : "");
    status_writer_.reset();
    waitset_.reset();
    request_reader_.reset();
    goal_reader_.reset();
    participant_.reset();
    return omniflow::Status::ok();
  }

 private:
  void record_latency(std::int64_t ns) {
    latencies_[latency_count_ % latencies_.size()] = ns;
    ++latency_count_;
  }

  void answer(std::uint32_t request_id, RemoteCommandKind kind, Verdict verdict,
              std::int64_t graph_time_ns) {
    (omniflow::remote::accepted(verdict) ? accepted_ : refused_)
        .fetch_add(1, std::memory_order_relaxed);
    omniflow::CommandStatus status;
    status.header = {graph_time_ns, request_id, omniflow::Frame::kWorld};
    status.robot = robot_;
    status.request_id = request_id;
    status.kind = kind;
    status.accepted = omniflow::remote::accepted(verdict);
    status.reason = omniflow::remote::describe(verdict);
    try {
      status_writer_->write(status);
    } catch (const std::exception& e) {
      fmt::print(stderr, "remote_commands: could not answer request {}: {}\n", request_id,
                 e.what());
    }
  }

  /// Refused here, or queued for tick().
  void admit(Pending pending, Verdict verdict) {
    if (omniflow::remote::accepted(verdict)) {
      if (inbox_.push(pending)) return;
      verdict = Verdict::kBusy;
    }
    answer(pending.request_id, pending.kind, verdict, -1);
  }

  void take_goal_poses() {
    for (const auto& sample : goal_reader_->take(0.0)) {
      Pending pending{++goal_poses_, RemoteCommandKind::kGoal, 0, 0, 0, monotonic_ns()};
      omniflow::ros2::PoseStamped goal;
      try {
        goal = omniflow::dds::decode<omniflow::ros2::PoseStamped>(sample.cdr);
      } catch (const std::exception&) {
        answer(pending.request_id, pending.kind, Verdict::kNotFinite, -1);
        continue;
      }
      const auto yaw = omniflow::dds::yaw_of(goal.pose.orientation);
      pending.x_m = goal.pose.position.x;
      pending.z_m = goal.pose.position.y;  // map y is world z (ros2_conversions.hpp)
      pending.theta_rad = yaw.yaw_rad;
      Verdict verdict = omniflow::remote::check_stamp(omniflow::dds::stamp_ns_of(goal.header.stamp),
                                                      realtime_ns(), max_age_s_);
      if (!omniflow::remote::finite(goal.pose.position.x, goal.pose.position.y,
                                    goal.pose.position.z) ||
          !std::isfinite(goal.pose.orientation.w) || !std::isfinite(goal.pose.orientation.z)) {
        verdict = Verdict::kNotFinite;
      } else if (goal.header.frame_id != "map") {
        verdict = Verdict::kWrongFrame;
      } else if (!yaw.unit || !yaw.planar) {
        verdict = Verdict::kNotPlanar;
      }
      admit(pending, verdict);
    }
  }

  void take_requests() {
    for (const auto& sample : request_reader_->take(0.0)) {
      omniflow::RemoteRequest request;
      try {
        request = omniflow::dds::decode<omniflow::RemoteRequest>(sample.cdr);
      } catch (const std::exception&) {
        continue;  // not a RemoteRequest at all: nothing to answer to
      }
      Pending pending{request.request_id, request.kind,      request.x_m,
                      request.z_m,        request.theta_rad, monotonic_ns()};
      Verdict verdict =
          omniflow::remote::check_stamp(request.header.stamp_ns, realtime_ns(), max_age_s_);
      if (request.robot.empty()) {
        verdict = Verdict::kNoRobot;
      } else if (request.robot != robot_) {
        verdict = Verdict::kUnknownRobot;
      } else if (request.kind == RemoteCommandKind::kNone ||
                 static_cast<int>(request.kind) > static_cast<int>(RemoteCommandKind::kResume)) {
        verdict = Verdict::kUnknownKind;
      } else if (request.kind == RemoteCommandKind::kGoal &&
                 !omniflow::remote::finite(request.x_m, request.z_m, request.theta_rad)) {
        verdict = Verdict::kNotFinite;
      } else if (request.kind == RemoteCommandKind::kGoal &&
                 request.header.frame != omniflow::Frame::kWorld) {
        verdict = Verdict::kWrongFrame;
      }
      admit(pending, verdict);
    }
  }

  void intake_loop() {
    while (!stopping_.load(std::memory_order_acquire)) {
      // Woken by data, or every 2 ms to send tick()'s answers.
      dds_waitset_wait(waitset_.get(), nullptr, 0, DDS_MSECS(2));
      take_goal_poses();
      take_requests();
      while (auto a = outbox_.pop())
        answer(a->request_id, a->kind, a->verdict, a->graph_time_ns);
    }
    while (auto a = outbox_.pop())
      answer(a->request_id, a->kind, a->verdict, a->graph_time_ns);
  }

  bool enabled_ = false;
  int avoid_cpu_ = -1;
  std::uint32_t domain_id_ = 0;
  std::string robot_;
  std::string config_;
  std::string prefix_;
  double max_age_s_ = 2.0;
  double clearance_m_ = 0.3;
  omniflow::Input<omniflow::OccupancyGrid> grid_in_;
  omniflow::Output<omniflow::RemoteCommand> command_out_;
  omniflow::dds::Entity participant_;
  std::unique_ptr<omniflow::dds::TopicReader> goal_reader_;
  std::unique_ptr<omniflow::dds::TopicReader> request_reader_;
  std::unique_ptr<omniflow::dds::TopicWriter> status_writer_;
  omniflow::dds::Entity waitset_;
  omniflow::remote::SpscQueue<Pending, 64> inbox_;
  omniflow::remote::SpscQueue<Answer, 256> outbox_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};
  std::uint32_t emitted_ = 0;
  std::uint32_t goal_poses_ = 0;
  std::atomic<std::uint64_t> accepted_{0}, refused_{0}, lost_answers_{0};
  std::array<std::int64_t, 1024> latencies_{};  ///< tick() only
  std::size_t latency_count_ = 0;
};

}  // namespace

OMNIFLOW_PLUGIN(RemoteCommands, "remote_commands", "0.1.0",
                "Goal, cancel, stop and resume from DDS, validated, into the graph (a source)",
                kParams, kPorts)
