// The direct_vo node: camera images in (with their intrinsics), optionally the encoders' wheel
// speeds; camera pose, robot pose (eq. 7), finished keyframes' points (eq. 4) and a tracking
// status out. The method is in visual_odometry.hpp; README.md documents it.
#include <cmath>
#include <memory>
#include <optional>
#include <string>

#include <fmt/format.h>

#include <Eigen/Geometry>

#include "omniflow/omni_geometry_params.hpp"
#include "omniflow/plugin.hpp"
#include "visual_odometry.hpp"

namespace {

using omniflow::ParamType;
using omniflow::PortDirection;
namespace vo = omniflow::direct_vo;

constexpr omniflow::ParamDecl kOwnParams[] = {
    {"pyramid_levels", ParamType::kInt, "", "4", 1, 6, nullptr,
     "Image pyramid levels for coarse-to-fine tracking"},
    {"point_count", ParamType::kInt, "", "2000", 100, 20000, nullptr,
     "Pixels selected per keyframe"},
    {"block_px", ParamType::kInt, "px", "32", 4, 512, nullptr,
     "Block over which the gradient median that raises T_g is taken"},
    {"gradient_threshold", ParamType::kDouble, "grey levels/px", "7", 0, 255, nullptr,
     "T_g of eq. 2, above the block's median gradient"},
    {"photometric_noise", ParamType::kDouble, "grey levels", "3", 0.1, 100, nullptr,
     "sigma_I of eq. 2"},
    {"huber_threshold", ParamType::kDouble, "", "2", 0.1, 100, nullptr,
     "Huber k on the eq. 2-weighted residual"},
    {"outlier_threshold", ParamType::kDouble, "grey levels", "20", 1, 255, nullptr,
     "RMS residual over a point's pattern above which it is an outlier"},
    {"max_iterations", ParamType::kInt, "", "8", 1, 100, nullptr,
     "Levenberg-Marquardt iterations per pyramid level"},
    {"initial_inverse_depth", ParamType::kDouble, "1/m", "1.0", 0.01, 10, nullptr,
     "mu of a new point without a propagated depth (the paper's 1)"},
    {"initial_inverse_depth_stddev", ParamType::kDouble, "1/m", "1.0", 0.01, 10, nullptr,
     "sigma of a new point without a propagated depth"},
    {"min_inverse_depth", ParamType::kDouble, "1/m", "0.01", 1e-4, 1, nullptr,
     "Farthest depth searched (1/m)"},
    {"max_inverse_depth", ParamType::kDouble, "1/m", "10", 0.1, 1000, nullptr,
     "Nearest depth searched (1/m)"},
    {"epipolar_line_stddev_px", ParamType::kDouble, "px", "0.5", 0, 10, nullptr,
     "Pose error as a shift of the epipolar line (sigma_geo)"},
    {"max_search_px", ParamType::kDouble, "px", "80", 4, 1000, nullptr,
     "Longest epipolar segment searched"},
    {"min_parallax_rad", ParamType::kDouble, "rad", "0.005", 0, 1, nullptr,
     "No depth update for a smaller angle between the rays (pure rotation gives 0)"},
    {"max_depth_disagreements", ParamType::kInt, "", "3", 1, 255, nullptr,
     "A point whose epipolar search fails (no match, or beyond 3 sigma) this many times in a row "
     "restarts from the initial inverse depth"},
    {"converged_relative_stddev", ParamType::kDouble, "", "0.1", 0.001, 1, nullptr,
     "sigma / mu under which an inverse depth counts as converged"},
    {"keyframe_distance_m", ParamType::kDouble, "m", "0.4", 0.01, 100, nullptr,
     "The paper's rule: a new keyframe after this distance"},
    {"keyframe_parallax_px", ParamType::kDouble, "px", "30", 1, 1000, nullptr,
     "...or after this mean translational flow"},
    {"keyframe_min_visible_share", ParamType::kDouble, "", "0.7", 0, 1, nullptr,
     "...or when fewer of the keyframe's points are in view"},
    {"keyframe_max_brightness_ratio", ParamType::kDouble, "", "2", 1.01, 1e6, nullptr,
     "New keyframe when the affine brightness gain against the keyframe (alpha of eq. 2) leaves "
     "[1/ratio, ratio], as DSO counts exposure change: a gain that drifts toward 0 explains the "
     "image by its mean and no longer constrains the pose"},
    {"min_inlier_share", ParamType::kDouble, "", "0.5", 0, 1, nullptr,
     "Tracking check: share of the visible points that must be inliers"},
    {"min_inliers", ParamType::kInt, "", "60", 6, 100000, nullptr,
     "Tracking check: inliers needed"},
    {"max_residual_rms", ParamType::kDouble, "grey levels", "15", 0.1, 255, nullptr,
     "Tracking check: RMS residual of the inliers"},
    {"max_lost_frames", ParamType::kInt, "", "10", 0, 100000, nullptr,
     "Frames lost in a row before reinitialising"},
    {"init_converged_share", ParamType::kDouble, "", "0.4", 0.01, 1, nullptr,
     "Share of the first keyframe's points that must converge before poses are published"},
    {"scale_drift_per_keyframe", ParamType::kDouble, "", "0.02", 1e-4, 1, nullptr,
     "Prior standard deviation of the map's relative scale change over one keyframe"},
    {"wheel_scale_stddev", ParamType::kDouble, "", "0.03", 1e-4, 1, nullptr,
     "Relative standard deviation of one keyframe interval's wheel-odometry length (slip)"},
    {"min_scale_baseline_m", ParamType::kDouble, "m", "0.1", 0.001, 100, nullptr,
     "Wheel baseline an interval needs to count toward the scale"},
    {"floor_scale", ParamType::kBool, "", "true", 0, 0, nullptr,
     "Also measure the scale on the floor plane, from camera_height_m"},
    {"min_floor_points", ParamType::kInt, "", "30", 3, 100000, nullptr,
     "Floor-plane inliers a floor measurement needs"},
    {"camera_height_m", ParamType::kDouble, "m", "0.3", 0, 10, nullptr,
     "Optical centre above the floor (the camera sits at the robot's centre, level)"},
    {"planar_motion", ParamType::kBool, "", "false", 0, 0, nullptr,
     "Track only the motions of a level camera on a floor (x, z, yaw): the robot's case. "
     "false: full SE(3), as the paper and as hand-held or driving sequences need"},
    {"lost_is_failure", ParamType::kBool, "", "true", 0, 0, nullptr,
     "A frame lost, or no image at all, makes the run fail at stop (non-zero exit), with when "
     "and how often"},
    {"map_point_relative_stddev", ParamType::kDouble, "", "0.03", 0.001, 1, nullptr,
     "keyframe_points carries only converged points with sigma / mu at most this (a depth "
     "certain to 3 %: 9 cm at 3 m)"},
    {"adapt_to_noise", ParamType::kBool, "", "true", 0, 0, nullptr,
     "T_g rises to 3.5 noise-gradient standard deviations and sigma_I to the noise, as measured "
     "on each keyframe image (Immerkaer's estimate, with the median)"},
    {"two_view_initialisation", ParamType::kBool, "", "true", 0, 0, nullptr,
     "Without wheels: the first motion from matched ORB features (essential matrix), the first "
     "depths triangulated on it; false: the paper's mu = 1 start only"},
    {"two_view_min_parallax_rad", ParamType::kDouble, "rad", "0.005", 0.0001, 1, nullptr,
     "Median ray angle the two views' triangulated features need (pure rotation gives 0)"},
    {"two_view_max_homography_share", ParamType::kDouble, "", "0.6", 0.05, 1, nullptr,
     "Two views are refused as a rotation (or a plane) when a homography explains this share of "
     "the essential matrix's inliers"},
    {"two_view_max_frames", ParamType::kInt, "", "30", 0, 100000, nullptr,
     "Without wheels, the paper's start may finish the initialisation only after two views have "
     "not qualified for this many frames (it may be at rest before: a still camera is tracked)"},
    {"max_wheel_disagreement", ParamType::kDouble, "", "0.3", 0, 10, nullptr,
     "With wheels: a frame whose distance from its keyframe differs from the wheels' by more "
     "than this share is tracked again with its optical centre from the wheels (a keyframe "
     "whose depths converged wrong); 0: off"},
    {"manhattan_heading", ParamType::kBool, "", "false", 0, 0, nullptr,
     "Beyond the paper: correct each new keyframe's heading toward the building's axes as the "
     "vanishing directions of its image's horizontal lines show them (rack beams, shelf edges, "
     "the foot of the walls); bounds the heading's drift. Needs planar_motion (a level camera)"},
    {"manhattan_axes_yaw_rad", ParamType::kDouble, "rad", "0", -3.15, 3.15, nullptr,
     "The building's axes in the world frame: world x turned by this"},
    {"manhattan_search_rad", ParamType::kDouble, "rad", "0.07", 0.005, 0.7, nullptr,
     "Largest heading error searched for in one keyframe's lines (under 45 degrees)"},
    {"manhattan_stddev_rad", ParamType::kDouble, "rad", "0.007", 1e-5, 1, nullptr,
     "Standard deviation of one keyframe's heading measurement"},
    {"manhattan_min_contrast", ParamType::kDouble, "", "1", 0, 1000, nullptr,
     "A measurement's histogram peak over its mean, minus 1, at least this (too few of the "
     "building's lines in view otherwise)"},
    {"heading_drift_per_keyframe_rad", ParamType::kDouble, "rad", "0.002", 1e-6, 1, nullptr,
     "Standard deviation of VO's heading drift over one keyframe (the heading filter's process "
     "noise)"},
    {"map_correction_gain", ParamType::kDouble, "", "0.5", 0, 1, nullptr,
     "Beyond the paper: the share of a position_correction (grid_mapper's match of a keyframe's "
     "points to the older map) that the next keyframe's position takes"},
    {"max_map_correction_m", ParamType::kDouble, "m", "0.02", 0, 10, nullptr,
     "The most one position_correction moves a keyframe (the filter sees VO's pose step)"},
    {"keyframe_points_every_frames", ParamType::kInt, "", "6", 0, 100000, nullptr,
     "Also publish the current keyframe's converged points every this many tracked frames "
     "(same sequence number: a mapper replaces them), so that obstacles ahead are mapped before "
     "the keyframe is replaced; 0: finished keyframes only"},
    {"origin_x_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr,
     "Robot x at the first frame, world (the start of the wheel odometry too)"},
    {"origin_z_m", ParamType::kDouble, "m", "0", -1e6, 1e6, nullptr, "Robot z at the first frame"},
    {"origin_theta_rad", ParamType::kDouble, "rad", "0", -10, 10, nullptr,
     "Robot heading at the first frame"},
};
constexpr auto kParams = omniflow::join_params(kOwnParams, omniflow::kOmniGeometryParams);

constexpr omniflow::PortDecl kPorts[] = {
    {"image", PortDirection::kInput, omniflow::Image::kTypeName, true,
     "Mono8 camera frames with their pinhole intrinsics (trigger this node with it)"},
    {"wheel_speeds", PortDirection::kInput, omniflow::WheelSpeeds::kTypeName, false,
     "Encoder wheel speeds: metric scale and motion prior (without them the scale is "
     "arbitrary)"},
    {"position_correction", PortDirection::kInput, omniflow::PlanarPose::kTypeName, false,
     "Offsets (world x, z, metres) that move a keyframe's points onto an older map, sequence "
     "number: that keyframe (grid_mapper's position_correction); the next keyframe takes "
     "map_correction_gain of each"},
    {"camera_pose", PortDirection::kOutput, omniflow::Pose3::kTypeName, false,
     "The camera's pose in the world frame, metres (child frame: camera), trusted frames only"},
    {"robot_pose", PortDirection::kOutput, omniflow::PlanarPose::kTypeName, false,
     "Eq. 7: the robot's planar pose, world frame, trusted frames only"},
    {"keyframe_points", PortDirection::kOutput, omniflow::PointSet::kTypeName, false,
     "Eq. 4: converged points of each finished keyframe (and, every keyframe_points_every_frames, "
     "of the current one so far), world frame, metres; viewpoint: its optical centre; sequence "
     "number: its index"},
    {"status", PortDirection::kOutput, omniflow::VisualOdometryStatus::kTypeName, false,
     "State, residual, points, inliers, scale: every frame"},
};

class DirectVoNode final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    settings_.pyramid_levels = static_cast<int>(p.get_int("pyramid_levels"));
    settings_.point_count = static_cast<int>(p.get_int("point_count"));
    settings_.block_px = static_cast<int>(p.get_int("block_px"));
    settings_.gradient_threshold = p.get_double("gradient_threshold");
    settings_.photometric_noise = p.get_double("photometric_noise");
    settings_.huber_threshold = p.get_double("huber_threshold");
    settings_.outlier_threshold = p.get_double("outlier_threshold");
    settings_.max_iterations = static_cast<int>(p.get_int("max_iterations"));
    settings_.initial_inverse_depth = p.get_double("initial_inverse_depth");
    settings_.initial_inverse_depth_stddev = p.get_double("initial_inverse_depth_stddev");
    settings_.min_inverse_depth = p.get_double("min_inverse_depth");
    settings_.max_inverse_depth = p.get_double("max_inverse_depth");
    settings_.epipolar_line_stddev_px = p.get_double("epipolar_line_stddev_px");
    settings_.max_search_px = p.get_double("max_search_px");
    settings_.min_parallax_rad = p.get_double("min_parallax_rad");
    settings_.max_depth_disagreements = static_cast<int>(p.get_int("max_depth_disagreements"));
    settings_.converged_relative_stddev = p.get_double("converged_relative_stddev");
    settings_.keyframe_distance_m = p.get_double("keyframe_distance_m");
    settings_.keyframe_parallax_px = p.get_double("keyframe_parallax_px");
    settings_.keyframe_min_visible_share = p.get_double("keyframe_min_visible_share");
    settings_.keyframe_max_brightness_ratio = p.get_double("keyframe_max_brightness_ratio");
    settings_.min_inlier_share = p.get_double("min_inlier_share");
    settings_.min_inliers = static_cast<int>(p.get_int("min_inliers"));
    settings_.max_residual_rms = p.get_double("max_residual_rms");
    settings_.max_lost_frames = static_cast<int>(p.get_int("max_lost_frames"));
    settings_.init_converged_share = p.get_double("init_converged_share");
    settings_.scale_drift_per_keyframe = p.get_double("scale_drift_per_keyframe");
    settings_.wheel_scale_stddev = p.get_double("wheel_scale_stddev");
    settings_.floor_scale = p.get_bool("floor_scale");
    settings_.min_floor_points = static_cast<int>(p.get_int("min_floor_points"));
    settings_.min_scale_baseline_m = p.get_double("min_scale_baseline_m");
    settings_.camera_height_m = p.get_double("camera_height_m");
    settings_.planar_motion = p.get_bool("planar_motion");
    settings_.map_point_relative_stddev = p.get_double("map_point_relative_stddev");
    settings_.two_view_initialisation = p.get_bool("two_view_initialisation");
    settings_.adapt_to_noise = p.get_bool("adapt_to_noise");
    settings_.two_view_min_parallax_rad = p.get_double("two_view_min_parallax_rad");
    settings_.two_view_max_homography_share = p.get_double("two_view_max_homography_share");
    settings_.two_view_max_frames = static_cast<int>(p.get_int("two_view_max_frames"));
    settings_.max_wheel_disagreement = p.get_double("max_wheel_disagreement");
    settings_.manhattan_heading = p.get_bool("manhattan_heading");
    settings_.manhattan.axes_yaw_rad = p.get_double("manhattan_axes_yaw_rad");
    settings_.manhattan.search_rad = p.get_double("manhattan_search_rad");
    settings_.manhattan.min_contrast = p.get_double("manhattan_min_contrast");
    settings_.manhattan_stddev_rad = p.get_double("manhattan_stddev_rad");
    settings_.heading_drift_per_keyframe_rad = p.get_double("heading_drift_per_keyframe_rad");
    settings_.map_correction_gain = p.get_double("map_correction_gain");
    settings_.max_map_correction_m = p.get_double("max_map_correction_m");
    if (settings_.manhattan_heading && !settings_.planar_motion) {
      return omniflow::Status::error(
          "manhattan_heading needs planar_motion: true (the heading it corrects is a turn about "
          "the floor's normal)");
    }
    if (settings_.min_inverse_depth >= settings_.max_inverse_depth) {
      return omniflow::Status::error(
          fmt::format("min_inverse_depth ({}) must be below max_inverse_depth ({})",
                      settings_.min_inverse_depth, settings_.max_inverse_depth));
    }
    if (settings_.point_count < 3 * settings_.min_inliers) {
      // A quarter turn takes a third of the points out of view and the outlier test some more:
      // below this, every turn in place would lose track (tested at point_count 100).
      return omniflow::Status::error(fmt::format(
          "point_count ({}) must be at least 3 x min_inliers ({}): lower min_inliers to {} or "
          "below to select so few points",
          settings_.point_count, settings_.min_inliers, settings_.point_count / 3));
    }
    lost_is_failure_ = p.get_bool("lost_is_failure");
    points_every_frames_ = static_cast<std::uint64_t>(p.get_int("keyframe_points_every_frames"));
    origin_ = {p.get_double("origin_x_m"), p.get_double("origin_z_m"),
               p.get_double("origin_theta_rad")};
    odometry_ = origin_;
    kinematics_.emplace(omniflow::omni_kinematics_from(p));
    image_in_ = context.input<omniflow::Image>("image");
    wheels_in_ = context.input<omniflow::WheelSpeeds>("wheel_speeds");
    correction_in_ = context.input<omniflow::PlanarPose>("position_correction");
    camera_pose_out_ = context.output<omniflow::Pose3>("camera_pose");
    robot_pose_out_ = context.output<omniflow::PlanarPose>("robot_pose");
    points_out_ = context.output<omniflow::PointSet>("keyframe_points");
    status_out_ = context.output<omniflow::VisualOdometryStatus>("status");
    return omniflow::Status::ok();
  }

  omniflow::Status stop() override {
    fmt::print(
        stderr,
        "direct_vo: {} frames, {} with a pose ({:.1f} %), {} lost, {} keyframes, {} with the "
        "position from the wheels, last scale correction {:.4f} +- {:.4f}, {} depths restarted, {} "
        "two-view initialisations, {} frames with the position from the wheels because the "
        "images disagreed, image noise {:.2f} grey levels{}\n",
        frames_, tracked_, frames_ ? 100.0 * tracked_ / frames_ : 0.0, lost_, keyframes_,
        wheel_assisted_, last_scale_, last_scale_stddev_, vo_ ? vo_->depth_resets() : 0,
        vo_ ? vo_->two_view_initialisations() : 0, vo_ ? vo_->wheel_overrides() : 0,
        vo_ ? vo_->image_noise() : 0.0,
        settings_.manhattan_heading && vo_
            ? fmt::format(", {} heading corrections from the building's axes ({} refused, {} "
                          "resets after three refusals on one side)",
                          vo_->heading_corrections(), vo_->heading_rejections(),
                          vo_->heading_resets())
            : std::string());
    if (vo_ && vo_->position_corrections() > 0) {
      fmt::print(stderr, "direct_vo: {} keyframes moved onto the older map, {:.3f} m in all\n",
                 vo_->position_corrections(), vo_->position_correction_sum_m());
    }
    if (frames_ == 0 && lost_is_failure_) {
      // Not one image in the whole run: whatever drove the robot, it was not vision (in
      // realtime, a camera that misses its deadline on every frame delivers none).
      return omniflow::Status::error(
          "no image arrived in the whole run: see the camera node's deadline misses and skipped "
          "releases in the end-of-run table (lost_is_failure: false accepts it)");
    }
    if (lost_ > 0 && lost_is_failure_) {
      return omniflow::Status::error(fmt::format(
          "tracking was lost on {} of {} frames (the first: frame {}); see the status port for "
          "each (lost_is_failure: false accepts it)",
          lost_, frames_, first_lost_frame_));
    }
    return omniflow::Status::ok();
  }

  omniflow::Status tick(const omniflow::TickContext&) override {
    if (!image_in_.fresh() || image_in_.get() == nullptr) return omniflow::Status::ok();
    const omniflow::Image& image = *image_in_.get();
    if (image.format != omniflow::PixelFormat::kMono8) {
      return omniflow::Status::error(
          fmt::format("direct_vo takes Mono8 images; frame {} has format {}",
                      image.header.sequence_number, static_cast<int>(image.format)));
    }
    if (!(image.intrinsics.fx_px > 0.0) || !(image.intrinsics.fy_px > 0.0)) {
      return omniflow::Status::error(fmt::format(
          "frame {} carries no intrinsics (fx = {}, fy = {}): direct_vo needs a calibrated "
          "camera (camera_sequence, camera_v4l2 and camera_sim give them)",
          image.header.sequence_number, image.intrinsics.fx_px, image.intrinsics.fy_px));
    }
    if (image.data.size() < static_cast<std::size_t>(image.stride_bytes) * image.height_px ||
        image.stride_bytes < image.width_px) {
      return omniflow::Status::error(fmt::format(
          "frame {}: {} bytes do not hold {}x{} pixels at stride {}", image.header.sequence_number,
          image.data.size(), image.width_px, image.height_px, image.stride_bytes));
    }
    if (!vo_) {
      // The first frame fixes the size: this is the one tick that allocates.
      try {
        vo_ = std::make_unique<vo::DirectVisualOdometry>(
            settings_, static_cast<int>(image.width_px), static_cast<int>(image.height_px),
            vo::Intrinsics{image.intrinsics.fx_px, image.intrinsics.fy_px, image.intrinsics.cx_px,
                           image.intrinsics.cy_px});
      } catch (const std::exception& e) {
        return omniflow::Status::error(fmt::format("frame {} ({}x{}): {}",
                                                   image.header.sequence_number, image.width_px,
                                                   image.height_px, e.what()));
      }
    } else if (static_cast<int>(image.width_px) != vo_->width() ||
               static_cast<int>(image.height_px) != vo_->height()) {
      return omniflow::Status::error(
          fmt::format("frame {} is {}x{}, the earlier ones {}x{}: one camera per direct_vo node",
                      image.header.sequence_number, image.width_px, image.height_px, vo_->width(),
                      vo_->height()));
    }
    if (correction_in_.fresh() && correction_in_.get() != nullptr) {
      const omniflow::PlanarPose& offset = *correction_in_.get();
      vo_->offer_position_correction(offset.header.sequence_number, offset.x_m, offset.z_m);
    }
    const vo::GroundPose* odometry = integrate_wheels(image.header.stamp_ns);
    const vo::FrameResult result =
        vo_->process(image.data.data(), static_cast<int>(image.stride_bytes), odometry, origin_);
    ++frames_;
    tracked_ += result.pose_valid ? 1 : 0;
    wheel_assisted_ += result.wheel_assisted ? 1 : 0;
    if (result.state == omniflow::VisualOdometryState::kLost) {
      if (lost_ == 0) first_lost_frame_ = image.header.sequence_number;
      ++lost_;
    }
    last_scale_ = result.scale;
    last_scale_stddev_ = result.scale_stddev;
    keyframes_ = result.keyframe_index + 1;
    const omniflow::Header world_header{image.header.stamp_ns, image.header.sequence_number,
                                        omniflow::Frame::kWorld};
    // A keyframe's points are stamped with its own image's time: that is when they were seen
    // from its viewpoint.
    if (result.keyframe_index != keyframe_of_stamp_) {
      finished_keyframe_stamp_ns_ = keyframe_stamp_ns_;
      keyframe_stamp_ns_ = image.header.stamp_ns;
      keyframe_of_stamp_ = result.keyframe_index;
    }
    if (result.pose_valid) {
      omniflow::Pose3& pose = camera_pose_out_.write();
      pose.header = world_header;
      pose.child_frame = omniflow::Frame::kCamera;
      const Eigen::Vector3d& t = result.world_from_camera.translation;
      pose.position_m = {t.x(), t.y(), t.z()};
      const Eigen::Quaterniond q(result.world_from_camera.rotation);
      pose.orientation_wxyz = {q.w(), q.x(), q.y(), q.z()};
      omniflow::PlanarPose& robot = robot_pose_out_.write();
      robot.header = world_header;
      robot.x_m = result.robot.x_m;
      robot.z_m = result.robot.z_m;
      robot.theta_rad = result.robot.theta_rad;
    }
    // Sets at least keyframe_points_every_frames apart, a finished keyframe's included, so that
    // a mapper polling at a lower rate than the camera's misses none.
    ++frames_since_points_;
    if (!result.keyframe_finished && result.pose_valid && points_every_frames_ > 0 &&
        frames_since_points_ >= points_every_frames_) {
      frames_since_points_ = 0;
      const auto& points = vo_->current_keyframe_points();
      if (!points.empty()) {
        publish_points(world_header, keyframe_stamp_ns_, vo_->current_keyframe_index(),
                       vo_->current_keyframe_centre(), points);
      }
    }
    if (result.keyframe_finished) {
      frames_since_points_ = 0;
      publish_points(world_header, finished_keyframe_stamp_ns_, result.keyframe_index - 1,
                     vo_->finished_keyframe_centre(), vo_->finished_keyframe_points());
    }
    omniflow::VisualOdometryStatus& status = status_out_.write();
    status.header = {image.header.stamp_ns, image.header.sequence_number, omniflow::Frame::kCamera};
    status.state = result.state;
    status.keyframe_index = result.keyframe_index;
    status.points = result.points;
    status.inliers = result.inliers;
    status.converged_points = result.converged_points;
    status.residual_rms = result.residual_rms;
    status.scale = result.scale;
    status.scale_stddev = result.scale_stddev;
    status.lost_frames = result.lost_frames;
    status.wheel_assisted = result.wheel_assisted;
    return omniflow::Status::ok();
  }

 private:
  /// One keyframe's points (eq. 4) on keyframe_points, stamped with the keyframe's own image.
  void publish_points(const omniflow::Header& header, std::int64_t keyframe_stamp_ns,
                      std::uint32_t keyframe_index, const Eigen::Vector3d& centre,
                      const std::vector<Eigen::Vector3f>& points) {
    omniflow::PointSet& set = points_out_.write();
    set.header = header;
    set.header.stamp_ns = keyframe_stamp_ns;
    set.header.sequence_number = keyframe_index;
    set.viewpoint = {static_cast<float>(centre.x()), static_cast<float>(centre.y()),
                     static_cast<float>(centre.z())};
    set.points.clear();
    for (const Eigen::Vector3f& p : points)
      set.points.push_back({p.x(), p.y(), p.z()});
  }

  /// Wheel odometry at the image's stamp: eq. 6 inverted, integrated by the trapezoid rule
  /// between frames (the encoder rate is higher than the camera's, but the motors' lag keeps the
  /// speeds smooth over a frame). nullptr when no encoder is connected.
  const vo::GroundPose* integrate_wheels(std::int64_t stamp_ns) {
    const omniflow::WheelSpeeds* wheels = wheels_in_.get();
    if (wheels == nullptr) return nullptr;
    const omniflow::BodyTwist twist = kinematics_->twist(wheels->wheel_rad_per_s);
    if (last_stamp_ns_) {
      const double dt = static_cast<double>(stamp_ns - *last_stamp_ns_) * 1e-9;
      const double vx = 0.5 * (twist.vx_m_per_s + last_twist_.vx_m_per_s);
      const double vz = 0.5 * (twist.vz_m_per_s + last_twist_.vz_m_per_s);
      const double omega = 0.5 * (twist.omega_rad_per_s + last_twist_.omega_rad_per_s);
      const double heading = odometry_.theta_rad + 0.5 * omega * dt;
      // Robot frame: vx forward, vz to the left; world: forward (cos t, sin t), left
      // (-sin t, cos t).
      odometry_.x_m += (vx * std::cos(heading) - vz * std::sin(heading)) * dt;
      odometry_.z_m += (vx * std::sin(heading) + vz * std::cos(heading)) * dt;
      odometry_.theta_rad += omega * dt;
    }
    last_stamp_ns_ = stamp_ns;
    last_twist_ = twist;
    return &odometry_;
  }

  vo::Settings settings_;
  bool lost_is_failure_ = true;
  std::uint64_t points_every_frames_ = 6, frames_since_points_ = 0;
  std::uint32_t keyframe_of_stamp_ = 0;
  std::int64_t keyframe_stamp_ns_ = 0, finished_keyframe_stamp_ns_ = 0;
  std::uint64_t frames_ = 0, tracked_ = 0, lost_ = 0, wheel_assisted_ = 0;
  std::uint32_t first_lost_frame_ = 0, keyframes_ = 0;
  double last_scale_ = 1.0, last_scale_stddev_ = 0.0;
  vo::GroundPose origin_, odometry_;
  std::optional<omniflow::OmniKinematics> kinematics_;
  std::optional<std::int64_t> last_stamp_ns_;
  omniflow::BodyTwist last_twist_;
  std::unique_ptr<vo::DirectVisualOdometry> vo_;
  omniflow::Input<omniflow::Image> image_in_;
  omniflow::Input<omniflow::WheelSpeeds> wheels_in_;
  omniflow::Input<omniflow::PlanarPose> correction_in_;
  omniflow::Output<omniflow::Pose3> camera_pose_out_;
  omniflow::Output<omniflow::PlanarPose> robot_pose_out_;
  omniflow::Output<omniflow::PointSet> points_out_;
  omniflow::Output<omniflow::VisualOdometryStatus> status_out_;
};

}  // namespace

OMNIFLOW_PLUGIN(DirectVoNode, "direct_vo", "0.1.0",
                "Direct monocular visual odometry (paper section II.A-B), metric scale from the "
                "wheels",
                kParams, kPorts)
