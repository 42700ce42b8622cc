// Message types that travel over ports.
//
// Every type is a plain value struct: SI units (metres, seconds, radians), the frame named in
// the header or in the field name, no pointers, no virtual functions. Each type lists its fields
// once, in visit(), and everything that needs reflection uses that list: stream hashing for the
// determinism tests today, CDR serialisation for recording and DDS later. Keep that list in the
// declaration order of the fields; serialised layouts depend on it.
//
// Ground-plane convention (from the paper): the robot moves in the x-z plane of the world frame,
// x to the right, z forward, theta the heading about the vertical axis, counter-clockwise.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace omniflow {

/// Named coordinate frames. A message's header says which frame its geometry is expressed in.
enum class Frame : std::uint8_t {
  kUnspecified = 0,
  kWorld = 1,   ///< Fixed warehouse frame; the occupancy grid and planned paths live here.
  kRobot = 2,   ///< Body frame of the TOMR, origin at the wheel-axis centre.
  kCamera = 3,  ///< Optical frame of the monocular camera: z forward, x right, y down.
};

std::string_view to_string(Frame frame);

/// Common to every message. stamp_ns is logical time (see docs/scheduler.md), not wall time.
struct Header {
  static constexpr std::string_view kIdlName = "Header";
  std::int64_t stamp_ns = 0;
  std::uint32_t sequence_number = 0;  ///< Not "sequence": that is an IDL keyword.
  Frame frame = Frame::kUnspecified;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("stamp_ns", stamp_ns);
    v("sequence_number", sequence_number);
    v("frame", frame);
  }
};

/// One number with a unit known from the port's documentation. Used by test and demo graphs.
struct Scalar {
  static constexpr std::string_view kTypeName = "omniflow.Scalar";
  Header header;
  double value = 0.0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("value", value);
  }
};

/// kDepth32F: one little-endian IEEE float per pixel, the depth in metres along the optical axis
/// (camera z, not the ray length), as sensor_msgs/Image's 32FC1.
enum class PixelFormat : std::uint8_t { kMono8 = 0, kRgb8 = 1, kMono16 = 2, kDepth32F = 3 };

/// Pinhole intrinsics of an undistorted image, in pixels: u = fx x/z + cx, v = fy y/z + cy in
/// the camera frame. All zero when unknown (a test pattern).
struct PinholeIntrinsics {
  static constexpr std::string_view kIdlName = "PinholeIntrinsics";
  double fx_px = 0.0;
  double fy_px = 0.0;
  double cx_px = 0.0;
  double cy_px = 0.0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("fx_px", fx_px);
    v("fy_px", fy_px);
    v("cx_px", cx_px);
    v("cy_px", cy_px);
  }
};

/// A camera frame. Row-major, row r starts at data[r * stride_bytes]. Large: moved between nodes
/// without copying (the consumer reads the producer's buffer). Camera nodes undistort before
/// they publish, so every image is pinhole with the intrinsics it carries: downstream nodes need
/// no second copy of the calibration.
struct Image {
  static constexpr std::string_view kTypeName = "omniflow.Image";
  Header header;  ///< frame = kCamera; stamp_ns = exposure mid-point.
  std::uint32_t camera_id = 0;
  std::uint32_t width_px = 0;
  std::uint32_t height_px = 0;
  std::uint32_t stride_bytes = 0;
  PixelFormat format = PixelFormat::kMono8;
  PinholeIntrinsics intrinsics;
  std::vector<std::uint8_t> data;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("camera_id", camera_id);
    v("width_px", width_px);
    v("height_px", height_px);
    v("stride_bytes", stride_bytes);
    v("format", format);
    v("intrinsics", intrinsics);
    v("data", data);
  }
};

/// Full SE(3) pose of child_frame expressed in header.frame.
struct Pose3 {
  static constexpr std::string_view kTypeName = "omniflow.Pose3";
  Header header;
  Frame child_frame = Frame::kUnspecified;
  std::array<double, 3> position_m{};
  std::array<double, 4> orientation_wxyz{1.0, 0.0, 0.0, 0.0};  ///< Unit quaternion.

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("child_frame", child_frame);
    v("position_m", position_m);
    v("orientation_wxyz", orientation_wxyz);
  }
};

/// Robot pose on the ground plane, in the world frame: position (x, z) and heading theta.
struct PlanarPose {
  static constexpr std::string_view kTypeName = "omniflow.PlanarPose";
  Header header;  ///< frame = kWorld.
  double x_m = 0.0;
  double z_m = 0.0;
  double theta_rad = 0.0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("x_m", x_m);
    v("z_m", z_m);
    v("theta_rad", theta_rad);
  }
};

/// Planar velocity. header.frame says whether it is in robot or world coordinates.
struct PlanarTwist {
  static constexpr std::string_view kTypeName = "omniflow.PlanarTwist";
  Header header;
  double vx_m_per_s = 0.0;
  double vz_m_per_s = 0.0;
  double omega_rad_per_s = 0.0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("vx_m_per_s", vx_m_per_s);
    v("vz_m_per_s", vz_m_per_s);
    v("omega_rad_per_s", omega_rad_per_s);
  }
};

/// Measured wheel angular velocities (from the encoders), wheels numbered as in eq. 6.
struct WheelSpeeds {
  static constexpr std::string_view kTypeName = "omniflow.WheelSpeeds";
  Header header;
  std::array<double, 3> wheel_rad_per_s{};

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("wheel_rad_per_s", wheel_rad_per_s);
  }
};

/// Commanded wheel angular velocities, sent to the motor controllers.
struct WheelCommand {
  static constexpr std::string_view kTypeName = "omniflow.WheelCommand";
  Header header;
  std::array<double, 3> wheel_rad_per_s{};

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("wheel_rad_per_s", wheel_rad_per_s);
  }
};

struct Point3 {
  static constexpr std::string_view kIdlName = "Point3";
  float x_m = 0.0F;
  float y_m = 0.0F;
  float z_m = 0.0F;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("x_m", x_m);
    v("y_m", y_m);
    v("z_m", z_m);
  }
};

/// A set of 3-D points (keyframe points from VO), in header.frame. `viewpoint` is where they
/// were seen from (the keyframe's optical centre), so that a mapper can tell the space between
/// the two as free.
struct PointSet {
  static constexpr std::string_view kTypeName = "omniflow.PointSet";
  Header header;
  Point3 viewpoint;
  std::vector<Point3> points;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("viewpoint", viewpoint);
    v("points", points);
  }
};

/// Ground-plane occupancy grid in the world frame. Cell (column c, row r) covers
/// x in [origin_x_m + c * resolution_m, +resolution_m) and z likewise from origin_z_m.
/// cells[r * width_cells + c]: 0 free, 100 blocked, 255 unknown.
struct OccupancyGrid {
  static constexpr std::string_view kTypeName = "omniflow.OccupancyGrid";
  static constexpr std::uint8_t kFree = 0;
  static constexpr std::uint8_t kBlocked = 100;
  static constexpr std::uint8_t kUnknown = 255;
  Header header;  ///< frame = kWorld.
  std::uint32_t width_cells = 0;
  std::uint32_t height_cells = 0;
  double resolution_m = 0.0;
  double origin_x_m = 0.0;
  double origin_z_m = 0.0;
  std::vector<std::uint8_t> cells;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("width_cells", width_cells);
    v("height_cells", height_cells);
    v("resolution_m", resolution_m);
    v("origin_x_m", origin_x_m);
    v("origin_z_m", origin_z_m);
    v("cells", cells);
  }
};

struct Waypoint {
  static constexpr std::string_view kIdlName = "Waypoint";
  double x_m = 0.0;
  double z_m = 0.0;
  double theta_rad = 0.0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("x_m", x_m);
    v("z_m", z_m);
    v("theta_rad", theta_rad);
  }
};

/// Whether a plan exists; a path that is neither kValid nor kApproach has no waypoints and says
/// why.
enum class PathStatus : std::uint8_t {
  kValid = 0,
  kNoPath = 1,        ///< The goal is not reachable from the start.
  kStartBlocked = 2,  ///< The start lies in a blocked (or inflated) cell.
  kGoalBlocked = 3,
  kOutOfMap = 4,
  kNoMap = 5,   ///< No occupancy grid has arrived yet.
  kNoPose = 6,  ///< No pose to plan from has arrived yet.
  /// The goal is blocked or unreachable on this map, and the path leads to the reachable cell
  /// nearest it: on a map being built, a closer look may clear the way (planner's
  /// goal_approach_m). Arriving is not reaching the goal.
  kApproach = 7,
};

/// A planned path of metric waypoints in the world frame (cell centres for grid plans).
/// header.sequence_number is the sequence number of the goal request it answers.
struct Path {
  static constexpr std::string_view kTypeName = "omniflow.Path";
  Header header;
  PathStatus status = PathStatus::kValid;
  double length_m = 0.0;
  std::vector<Waypoint> waypoints;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("status", status);
    v("length_m", length_m);
    v("waypoints", waypoints);
  }
};

/// Kalman filter state [x, x', z, z', theta, theta'] (m, m/s, m, m/s, rad, rad/s) in the world
/// frame, with its 6x6 covariance in row-major order.
struct FilterState {
  static constexpr std::string_view kTypeName = "omniflow.FilterState";
  Header header;
  std::array<double, 6> state{};
  std::array<double, 36> covariance{};

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("state", state);
    v("covariance", covariance);
  }
};

/// What the path tracker is doing (Fig. 4).
enum class TrackingState : std::uint8_t {
  kIdle = 0,             ///< No path yet.
  kTranslating = 1,      ///< Heading for the next cell centre O_i.
  kRotating = 2,         ///< Inside radius r of O_i, turning toward O_{i+1}.
  kGoalReached = 3,      ///< Inside radius r of the last waypoint; wheels stopped.
  kReplanRequested = 4,  ///< The path is blocked or the robot strayed; waiting for a new one.
  kNoPath = 5,           ///< The planner answered with a status other than valid.
  kStopped = 6,          ///< Held at zero by a remote stop until a resume; the path is kept.
};

/// Progress of the path tracker, for the mission and for monitoring.
struct TrackingStatus {
  static constexpr std::string_view kTypeName = "omniflow.TrackingStatus";
  Header header;
  TrackingState state = TrackingState::kIdle;
  std::uint32_t path_sequence = 0;    ///< header.sequence_number of the path being tracked.
  std::uint32_t waypoint_index = 0;   ///< i: index of the target O_i in that path.
  std::uint32_t replan_requests = 0;  ///< Count since start; a new request increments it.
  double distance_to_target_m = 0.0;  ///< From the estimated position to O_i.
  double cross_track_error_m = 0.0;   ///< From the estimated position to segment O_{i-1} O_i.

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("state", state);
    v("path_sequence", path_sequence);
    v("waypoint_index", waypoint_index);
    v("replan_requests", replan_requests);
    v("distance_to_target_m", distance_to_target_m);
    v("cross_track_error_m", cross_track_error_m);
  }
};

/// What visual odometry is doing.
enum class VisualOdometryState : std::uint8_t {
  kWaitingForImage = 0,  ///< No usable image yet.
  kInitializing = 1,     ///< First keyframe's depths are being estimated; no pose published.
  kTracking = 2,         ///< Pose published and trusted.
  kLost = 3,             ///< Tracking failed its checks; no pose published (coasting on wheels).
};

/// Health of visual odometry at one camera frame (plugins/direct_vo/README.md).
struct VisualOdometryStatus {
  static constexpr std::string_view kTypeName = "omniflow.VisualOdometryStatus";
  Header header;  ///< stamp_ns: the image's stamp.
  VisualOdometryState state = VisualOdometryState::kWaitingForImage;
  std::uint32_t keyframe_index = 0;
  std::uint32_t points = 0;   ///< Keyframe points that projected into this frame.
  std::uint32_t inliers = 0;  ///< Of those, the ones whose residual passed the outlier test.
  std::uint32_t converged_points = 0;  ///< Keyframe points with a converged inverse depth.
  double residual_rms = 0.0;           ///< RMS photometric residual of the inliers, grey levels.
  double scale = 1.0;                  ///< Metres per internal unit of the monocular map.
  double scale_stddev = 0.0;           ///< Its standard deviation (0: no estimate yet).
  std::uint32_t lost_frames = 0;       ///< Frames lost since start.
  /// The optical centre came from the wheel odometry (too few converged depths to measure the
  /// translation, as after a turn in place); the rotation is still VO's.
  bool wheel_assisted = false;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("state", state);
    v("keyframe_index", keyframe_index);
    v("points", points);
    v("inliers", inliers);
    v("converged_points", converged_points);
    v("residual_rms", residual_rms);
    v("scale", scale);
    v("scale_stddev", scale_stddev);
    v("lost_frames", lost_frames);
    v("wheel_assisted", wheel_assisted);
  }
};

enum class NodeState : std::uint8_t {
  kUnconfigured = 0,
  kConfigured = 1,
  kRunning = 2,
  kStopped = 3,
  kFailed = 4,
};

/// Health and timing of one node, as the scheduler sees it: what a remote monitor shows.
struct NodeHealth {
  static constexpr std::string_view kTypeName = "omniflow.NodeHealth";
  Header header;
  std::uint32_t node_index = 0;  ///< In execution order.
  std::string node_name;         ///< As in the graph file.
  NodeState state = NodeState::kUnconfigured;
  std::uint64_t ticks = 0;
  double rate_hz = 0.0;  ///< Ticks per second of wall time since the previous NodeHealth.
  std::uint64_t deadline_misses = 0;
  std::uint64_t skipped_releases = 0;
  std::int64_t execution_p50_ns = 0;
  std::int64_t execution_p99_ns = 0;
  std::int64_t execution_max_ns = 0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("node_index", node_index);
    v("node_name", node_name);
    v("state", state);
    v("ticks", ticks);
    v("rate_hz", rate_hz);
    v("deadline_misses", deadline_misses);
    v("skipped_releases", skipped_releases);
    v("execution_p50_ns", execution_p50_ns);
    v("execution_p99_ns", execution_p99_ns);
    v("execution_max_ns", execution_max_ns);
  }
};

/// One DDS topic's publisher counters (rt/<namespace>/dds_health), sent with NodeHealth: a
/// remote monitor sees what the run drops, not only the end-of-run table.
struct DdsTopicHealth {
  static constexpr std::string_view kTypeName = "omniflow.DdsTopicHealth";
  Header header;
  std::uint32_t topic_index = 0;    ///< In the graph file's dds.publish order; health last
  std::string topic;                ///< The DDS topic, "rt/robot1/odom"
  std::string channel;              ///< "node.port", or "(scheduler)" for the health topic
  std::uint64_t queued = 0;         ///< Handed from the tick to the publisher thread
  std::uint64_t written = 0;        ///< dds_write succeeded
  std::uint64_t dropped = 0;        ///< The queue was full: the publisher thread fell behind
  std::uint64_t failed = 0;         ///< Conversion or dds_write failed
  std::int64_t handoff_p50_ns = 0;  ///< From the tick's publish to dds_write's return
  std::int64_t handoff_p99_ns = 0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("topic_index", topic_index);
    v("topic", topic);
    v("channel", channel);
    v("queued", queued);
    v("written", written);
    v("dropped", dropped);
    v("failed", failed);
    v("handoff_p50_ns", handoff_p50_ns);
    v("handoff_p99_ns", handoff_p99_ns);
  }
};

/// One classic CAN frame as it crossed a bus (drivers/can's CanFrame, in a port's terms).
/// flags: kExtended for a 29-bit id; kError for an error frame, whose id and data carry the
/// controller's error classes as SocketCAN reports them (linux/can/error.h).
struct CanFrameRecord {
  static constexpr std::string_view kIdlName = "CanFrameRecord";
  static constexpr std::uint8_t kExtended = 1U << 0U;
  static constexpr std::uint8_t kError = 1U << 1U;
  std::int64_t timestamp_ns = 0;  ///< When it reached the bus (logical time in simulation).
  std::uint32_t id = 0;
  std::uint8_t flags = 0;
  std::uint8_t length = 0;  ///< Data bytes used, 0-8.
  std::array<std::uint8_t, 8> data{};

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("timestamp_ns", timestamp_ns);
    v("id", id);
    v("flags", flags);
    v("length", length);
    v("data", data);
  }
};

/// The CAN frames one node put on a bus in one tick, in send order. A port connection of this
/// type is the virtual CAN bus of a simulated graph, so that the bus is recorded and replayed
/// like every other stream.
struct CanFrames {
  static constexpr std::string_view kTypeName = "omniflow.CanFrames";
  Header header;
  std::vector<CanFrameRecord> frames;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("frames", frames);
  }
};

/// What a drive node (omni_drive) knows of its drives. kSafeStop: a watchdog or a fault holds
/// every wheel at zero until all is well again for the recovery time.
enum class DriveLinkState : std::uint8_t { kStarting = 0, kOperational = 1, kSafeStop = 2 };

/// Why a drive node holds its wheels at zero: the bits of DriveStatus::fault_flags.
enum DriveFault : std::uint32_t {
  kDriveFaultCommandTimeout = 1U << 0U,    ///< no fresh wheel command from the graph
  kDriveFaultFeedbackTimeout = 1U << 1U,   ///< a wheel's feedback is too old
  kDriveFaultHeartbeatTimeout = 1U << 2U,  ///< the board's status or a drive's heartbeat is too old
  kDriveFaultBusOff = 1U << 3U,
  kDriveFaultErrorPassive = 1U << 4U,
  kDriveFaultDriveReported = 1U << 5U,  ///< the drive says it is in fault (status, EMCY)
  kDriveFaultSendFailed = 1U << 6U,     ///< the bus refused a frame
};

/// The DriveFault bits in words ("command timeout, bus-off"), or "none". Inline: plugins see
/// only headers of the framework.
inline std::string drive_fault_names(std::uint32_t faults) {
  constexpr std::pair<std::uint32_t, std::string_view> kNames[] = {
      {kDriveFaultCommandTimeout, "command timeout"},
      {kDriveFaultFeedbackTimeout, "feedback timeout"},
      {kDriveFaultHeartbeatTimeout, "heartbeat timeout"},
      {kDriveFaultBusOff, "bus-off"},
      {kDriveFaultErrorPassive, "error passive"},
      {kDriveFaultDriveReported, "drive fault"},
      {kDriveFaultSendFailed, "send failed"},
  };
  std::string text;
  for (const auto& [bit, name] : kNames) {
    if ((faults & bit) == 0) continue;
    if (!text.empty()) text += ", ";
    text += name;
  }
  return text.empty() ? "none" : text;
}

/// Health of the link to the drives, from the host's side.
struct DriveStatus {
  static constexpr std::string_view kTypeName = "omniflow.DriveStatus";
  Header header;
  DriveLinkState state = DriveLinkState::kStarting;
  std::uint32_t fault_flags = 0;               ///< DriveFault bits active now
  std::uint32_t fault_flags_seen = 0;          ///< every DriveFault bit seen since start
  std::array<std::uint8_t, 3> wheel_faults{};  ///< the drives' own fault bits, wheels 1-3
  std::uint64_t frames_sent = 0;
  std::uint64_t frames_received = 0;
  std::uint64_t frames_malformed = 0;  ///< counted and ignored, never applied
  std::uint64_t safe_stops = 0;
  std::uint64_t recoveries = 0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("state", state);
    v("fault_flags", fault_flags);
    v("fault_flags_seen", fault_flags_seen);
    v("wheel_faults", wheel_faults);
    v("frames_sent", frames_sent);
    v("frames_received", frames_received);
    v("frames_malformed", frames_malformed);
    v("safe_stops", safe_stops);
    v("recoveries", recoveries);
  }
};

/// Where the mission stands (plugins/mission).
enum class MissionState : std::uint8_t {
  kWaiting = 0,  ///< No goal to pursue (none given yet, or all done and waiting for more)
  kActive = 1,   ///< A goal was sent to the planner and is being pursued
  kDone = 2,     ///< Every goal is done and the run ends
};

/// The mission's progress, for monitoring (rt/<namespace>/mission).
struct MissionStatus {
  static constexpr std::string_view kTypeName = "omniflow.MissionStatus";
  Header header;  ///< frame = kWorld
  MissionState state = MissionState::kWaiting;
  std::uint32_t goal_number = 0;  ///< 1-based number of the active goal in the list; 0 none
  std::uint32_t goals_total = 0;
  std::uint32_t goals_reached = 0;
  std::uint32_t goals_given_up = 0;  ///< no path, timed out, too many re-plans, drives stopped
  double goal_x_m = 0.0;             ///< The active goal, world frame
  double goal_z_m = 0.0;
  double goal_elapsed_s = 0.0;  ///< Time on the active goal so far
  std::uint32_t goal_replans = 0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("state", state);
    v("goal_number", goal_number);
    v("goals_total", goals_total);
    v("goals_reached", goals_reached);
    v("goals_given_up", goals_given_up);
    v("goal_x_m", goal_x_m);
    v("goal_z_m", goal_z_m);
    v("goal_elapsed_s", goal_elapsed_s);
    v("goal_replans", goal_replans);
  }
};

/// What an operator asks of a robot from afar (docs/dds.md, remote commands).
enum class RemoteCommandKind : std::uint8_t {
  kNone = 0,
  kGoal = 1,    ///< Go to (x_m, z_m, theta_rad): the active goal gives way to it.
  kCancel = 2,  ///< Give the active goal up; the robot stops where it is.
  kStop = 3,    ///< Wheels to zero at once, path kept, until kResume.
  kResume = 4,
};

/// A remote command that passed validation, entering the graph at the tick of header.stamp_ns
/// (remote_commands is a source: replay feeds these from the log).
struct RemoteCommand {
  static constexpr std::string_view kTypeName = "omniflow.RemoteCommand";
  Header header;                 ///< frame = kWorld; sequence_number counts commands from 1.
  std::uint32_t request_id = 0;  ///< The sender's id, answered in CommandStatus.
  RemoteCommandKind kind = RemoteCommandKind::kNone;
  double x_m = 0.0;  ///< kGoal only, world frame
  double z_m = 0.0;
  double theta_rad = 0.0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("request_id", request_id);
    v("kind", kind);
    v("x_m", x_m);
    v("z_m", z_m);
    v("theta_rad", theta_rad);
  }
};

/// A command as `omniflow monitor` sends it on DDS (rt/<namespace>/command). Never a port type:
/// remote_commands validates it into a RemoteCommand.
struct RemoteRequest {
  static constexpr std::string_view kTypeName = "omniflow.RemoteRequest";
  Header header;      ///< stamp_ns: the sender's CLOCK_REALTIME (stale ones are refused)
  std::string robot;  ///< The namespace it is meant for; another robot's is refused
  std::uint32_t request_id = 0;
  RemoteCommandKind kind = RemoteCommandKind::kNone;
  double x_m = 0.0;
  double z_m = 0.0;
  double theta_rad = 0.0;

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("robot", robot);
    v("request_id", request_id);
    v("kind", kind);
    v("x_m", x_m);
    v("z_m", z_m);
    v("theta_rad", theta_rad);
  }
};

/// The answer to every remote command (rt/<namespace>/command_status): accepted, or why not.
struct CommandStatus {
  static constexpr std::string_view kTypeName = "omniflow.CommandStatus";
  Header header;  ///< stamp_ns: the robot's logical time of the answer
  std::string robot;
  std::uint32_t request_id = 0;  ///< goal_pose commands: the count of goal_pose samples, from 1
  RemoteCommandKind kind = RemoteCommandKind::kNone;
  bool accepted = false;
  std::string reason;  ///< "accepted", or the refusal in words

  template <class Visitor>
  void visit(Visitor&& v) const {
    v("header", header);
    v("robot", robot);
    v("request_id", request_id);
    v("kind", kind);
    v("accepted", accepted);
    v("reason", reason);
  }
};

template <class... Types>
struct TypeList {};

/// Every type a port may carry. The framework creates channels, hashes and (later) serialises
/// by walking this list, so a new message type is added here and nowhere else.
using MessageTypes =
    TypeList<Scalar, Image, Pose3, PlanarPose, PlanarTwist, WheelSpeeds, WheelCommand, PointSet,
             OccupancyGrid, Path, FilterState, TrackingStatus, NodeHealth, VisualOdometryStatus,
             CanFrames, DriveStatus, RemoteCommand, RemoteRequest, CommandStatus, MissionStatus,
             DdsTopicHealth>;

}  // namespace omniflow
