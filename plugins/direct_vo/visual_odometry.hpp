// Direct monocular visual odometry (paper section II.A-B): SE(3) tracking by Levenberg-Marquardt
// on the weighted photometric error of eq. 2, per-pixel inverse depth N(mu, sigma^2) refined by
// epipolar stereo and fused by eq. 3, keyframes chained as in Fig. 1 and eq. 4, the robot pose of
// eq. 7, and metric scale from the wheel odometry. The plain class the node, the tests and the
// benchmark drive; README.md says where it follows the paper and where it goes further.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "image_pyramid.hpp"
#include "manhattan_heading.hpp"
#include "omniflow/messages.hpp"
#include "point_selection.hpp"
#include "se3.hpp"
#include "two_view.hpp"

namespace omniflow::direct_vo {

/// An inverse depth N(mu, sigma^2).
struct InverseDepth final {
  double mean;
  double variance;
};

/// Eq. 3: the fusion of a prior N(mu_p, sigma_p^2) with an observation N(mu_o, sigma_o^2),
/// N((sigma_p^2 mu_o + sigma_o^2 mu_p) / (sigma_p^2 + sigma_o^2),
///   sigma_p^2 sigma_o^2 / (sigma_p^2 + sigma_o^2)).
inline InverseDepth fuse(const InverseDepth& prior, const InverseDepth& observation) {
  const double sum = prior.variance + observation.variance;
  return {(prior.variance * observation.mean + observation.variance * prior.mean) / sum,
          prior.variance * observation.variance / sum};
}

/// Every tunable of the method, in the units of the node's parameters (README.md).
struct Settings final {
  int pyramid_levels = 4;
  int point_count = 2000;
  int block_px = 32;
  double gradient_threshold = 7.0;     ///< T_g, grey levels per pixel above the block median.
  double photometric_noise = 3.0;      ///< sigma_I of eq. 2, grey levels.
  double huber_threshold = 2.0;        ///< Huber k on the eq. 2-weighted residual.
  double outlier_threshold = 20.0;     ///< RMS residual over a point's pattern, grey levels.
  int max_iterations = 8;              ///< LM iterations per pyramid level.
  double initial_inverse_depth = 1.0;  ///< mu at creation, 1/m (the paper's 1).
  double initial_inverse_depth_stddev = 1.0;  ///< sigma at creation, 1/m.
  double min_inverse_depth = 0.01;            ///< 1/m: nothing beyond 100 m.
  double max_inverse_depth = 10.0;            ///< 1/m: nothing nearer than 0.1 m.
  double epipolar_line_stddev_px = 0.5;       ///< Pose error as a shift of the epipolar line.
  double max_search_px = 80.0;
  double min_parallax_rad = 0.005;  ///< No depth update below this angle.
  /// A point whose search fails (no match, or one beyond 3 sigma) this many times in a row has
  /// a wrong depth, not an occlusion: it starts again from the initial N(mu_0, sigma_0^2).
  int max_depth_disagreements = 3;
  double converged_relative_stddev = 0.1;   ///< sigma / mu under which a depth is converged.
  double keyframe_distance_m = 0.4;         ///< The paper's rule: a fixed distance travelled.
  double keyframe_parallax_px = 30.0;       ///< Mean translational flow since the keyframe.
  double keyframe_min_visible_share = 0.7;  ///< New keyframe when fewer points are in view.
  /// New keyframe when the brightness gain alpha leaves [1/ratio, ratio].
  double keyframe_max_brightness_ratio = 2.0;
  double min_inlier_share = 0.5;            ///< Tracking checks: share of visible points...
  int min_inliers = 60;                     ///< ...and count that must pass the outlier test.
  double max_residual_rms = 15.0;           ///< ...and the inliers' RMS residual, grey levels.
  int max_lost_frames = 10;                 ///< Lost this long: reinitialise.
  double init_converged_share = 0.4;        ///< Initialised when this share has converged.
  double scale_drift_per_keyframe = 0.02;   ///< Prior std of the map's scale change, per KF.
  double wheel_scale_stddev = 0.03;         ///< Std of one interval's wheel/VO length ratio.
  double min_scale_baseline_m = 0.1;        ///< Wheel baseline an interval needs to count.
  bool floor_scale = true;                  ///< Also measure the scale on the floor plane.
  int min_floor_points = 30;                ///< Floor inliers a floor measurement needs.
  double camera_height_m = 0.3;             ///< Optical centre above the floor.
  bool planar_motion = false;               ///< Track x, z, yaw only (a robot on a floor).
  double map_point_relative_stddev = 0.03;  ///< Published points: sigma / mu at most this.
  /// Without wheels, the first keyframe's motion to a later frame from matched features (the
  /// essential matrix) and its depths triangulated on that baseline, searched along the whole
  /// epipolar line; the paper's mu = 1 start remains for when two views do not suffice.
  bool two_view_initialisation = true;
  double two_view_min_parallax_rad = 0.005;    ///< Median ray angle of the triangulated features.
  double two_view_max_homography_share = 0.6;  ///< Refused as a rotation from this share on.
  int two_view_max_frames = 30;  ///< Frames two views have before the paper's start may finish.
  /// T_g and sigma_I rise with the keyframe image's measured noise (make_keyframe()).
  bool adapt_to_noise = true;
  /// With wheels: a frame whose distance from its keyframe differs from the wheels' by more than
  /// this share (and the wheels moved at least min_scale_baseline_m) is tracked again with its
  /// optical centre from the wheels; 0 turns the check off.
  double max_wheel_disagreement = 0.3;
  /// Beyond the paper: each new keyframe's heading is corrected toward the building's axes as
  /// its image's lines show them (manhattan_heading.hpp), which bounds the heading's drift. Needs
  /// planar_motion (a level camera: the horizon is known).
  bool manhattan_heading = false;
  ManhattanSettings manhattan;
  double manhattan_stddev_rad = 0.007;            ///< One measurement's error.
  double heading_drift_per_keyframe_rad = 0.002;  ///< VO's heading random walk per keyframe.
  /// Beyond the paper: the share of a map-matching offset (offer_position_correction()) that the
  /// next keyframe's position takes, and the most it moves for one, metres.
  double map_correction_gain = 0.5;
  double max_map_correction_m = 0.02;
};

struct FrameResult final {
  VisualOdometryState state = VisualOdometryState::kWaitingForImage;
  bool pose_valid = false;  ///< False: the tracker does not trust this frame; publish nothing.
  SE3 world_from_camera;    ///< Metres, world frame (the first keyframe's robot pose given).
  GroundPose robot;         ///< Eq. 7.
  std::uint32_t keyframe_index = 0;
  std::uint32_t points = 0, inliers = 0, converged_points = 0;
  double residual_rms = 0.0;
  double scale = 1.0, scale_stddev = 0.0;
  std::uint32_t lost_frames = 0;
  bool keyframe_finished = false;  ///< finished_keyframe_points() holds a replaced keyframe.
  bool wheel_assisted = false;     ///< The optical centre came from the wheels this frame.
  /// manhattan_heading: the new keyframe's measured heading error, and the correction applied
  /// (radians; the keyframe is turned by -correction).
  std::optional<HeadingMeasurement> heading_measurement;
  double heading_correction_rad = 0.0;
  /// The map-matching offset the new keyframe's position took (world x, z; metres).
  Eigen::Vector2d position_correction_m = Eigen::Vector2d::Zero();
};

class DirectVisualOdometry final {
 public:
  static constexpr int kPatternSize = 8;

  /// Allocates everything a run needs for images of this size.
  DirectVisualOdometry(const Settings& settings, int width, int height,
                       const Intrinsics& intrinsics);

  /// One camera frame (8-bit grey, row stride in bytes). `odometry` is the wheel-odometry pose
  /// of the robot at the image's stamp (world frame), or nullptr without wheels. `origin` is the
  /// robot's pose at the first keyframe when there is no odometry. Allocates nothing.
  FrameResult process(const std::uint8_t* image, int stride_bytes, const GroundPose* odometry,
                      const GroundPose& origin = {});

  /// Converged points of the keyframe that the last process() replaced (eq. 4: world frame,
  /// metres). Valid until the next process().
  const std::vector<Eigen::Vector3f>& finished_keyframe_points() const { return finished_; }
  /// The optical centre of that keyframe, world frame, metres.
  const Eigen::Vector3d& finished_keyframe_centre() const { return finished_centre_; }

  /// The current keyframe's converged points so far (eq. 4: world frame, metres, at the scale
  /// of the last correction), so that a mapper sees what is ahead before the keyframe is
  /// replaced; finished_keyframe_points() later gives the same keyframe's final version.
  /// Valid until the next call. Allocates nothing.
  const std::vector<Eigen::Vector3f>& current_keyframe_points();
  /// The current keyframe's optical centre, world frame, metres.
  const Eigen::Vector3d& current_keyframe_centre() const {
    return world_from_keyframe_.translation;
  }
  std::uint32_t current_keyframe_index() const { return keyframe_index_; }

  /// An offset (world x, z, metres) that moves keyframe `measured_on_keyframe`'s points onto an
  /// older map (grid_mapper's matching). The next new keyframe's position takes
  /// map_correction_gain of it, at most max_map_correction_m. One measured on a keyframe older
  /// than the last correction's is stale (its points did not have that correction) and ignored.
  void offer_position_correction(std::uint32_t measured_on_keyframe, double dx_m, double dz_m);
  /// Corrections applied since construction, and the sum of their lengths, metres.
  std::uint64_t position_corrections() const { return position_corrections_; }
  double position_correction_sum_m() const { return position_correction_sum_m_; }

  /// Gives the current keyframe's points the depths of a depth image (metres along the optical
  /// axis, row-major, width x height; 0 or non-finite: unknown), times `depth_factor`, with
  /// variance `relative_stddev` of mu squared, converged or (`converged` false) still a prior.
  /// For an RGB-D camera, and for tests that need exact (or wrong) depths.
  void set_keyframe_depths(const float* depth_m, double relative_stddev, bool converged = true,
                           double depth_factor = 1.0);

  const Settings& settings() const { return settings_; }
  int width() const { return width_; }
  int height() const { return height_; }

  /// For tests: the current keyframe's points (keyframe camera frame, internal units).
  struct Point final {
    float u, v;    ///< Level-0 pixel in the keyframe.
    float xn, yn;  ///< (u - cx) / fx, (v - cy) / fy.
    float inverse_depth, variance;
    float gradient_x, gradient_y;
    std::array<float, kPatternSize> reference;  ///< Level-0 pattern intensities.
    std::uint16_t observations;
    std::uint8_t disagreements;  ///< Failed searches in a row (max_depth_disagreements).
    bool converged;
    bool visible;  ///< In the last evaluated frame.
  };
  const std::vector<Point>& keyframe_points() const { return points_; }
  int depth_updates_last_frame() const { return depth_updates_; }
  /// Points restarted by max_depth_disagreements since construction.
  std::uint64_t depth_resets() const { return depth_resets_; }
  /// Initialisations by two views (two_view_initialisation) since construction.
  std::uint64_t two_view_initialisations() const { return two_view_initialisations_; }
  /// The heading error that the current keyframe image's lines show for a camera at
  /// `world_from_camera` (manhattan_heading.hpp), with the settings' manhattan part; nothing
  /// without manhattan_heading or when the lines do not tell. Allocates nothing.
  std::optional<HeadingMeasurement> measure_heading(const SE3& world_from_camera);
  /// Frames whose optical centre came from the wheels because the images disagreed with them by
  /// more than max_wheel_disagreement.
  std::uint64_t wheel_overrides() const { return wheel_overrides_; }
  /// manhattan_heading: measurements that corrected the heading, and those refused by the gate.
  std::uint64_t heading_corrections() const { return heading_corrections_; }
  std::uint64_t heading_rejections() const { return heading_rejections_; }
  /// ...and the times three refusals in a row on one side reset the heading's variance.
  std::uint64_t heading_resets() const { return heading_resets_; }
  /// The current keyframe image's measured noise standard deviation, grey levels.
  double image_noise() const { return image_noise_; }

 private:
  struct Evaluation final {
    double energy = 0.0;
    int visible = 0, inliers = 0;
    /// Of those, the points that constrain the translation (converged, or all while too few
    /// are): the tracking checks' share. A point still at its prior projects wrong under any
    /// translation and fails the outlier test however good the pose.
    int visible_with_depth = 0, inliers_with_depth = 0;
    /// Visible points whose residual passes the outlier test once eq. 2's weight has taken out
    /// what their depth's variance explains (so at least the inliers).
    int consistent_within_depth = 0;
    double residual_squared_sum = 0.0;
    int residual_count = 0;
  };

  Evaluation evaluate(int level, const SE3& frame_from_keyframe, double alpha, double beta,
                      double outlier_threshold, Eigen::Matrix<double, 8, 8>* hessian,
                      Eigen::Matrix<double, 8, 1>* gradient);
  Evaluation optimize_level(int level, SE3& pose, double& alpha, double& beta,
                            double outlier_threshold);
  bool track(const SE3& prediction_a, const SE3& prediction_b, SE3& pose, double& alpha,
             double& beta, Evaluation& final_evaluation);
  void estimate_affine_only(const SE3& pose, double& alpha, double& beta);
  void update_depths(const SE3& frame_from_keyframe, double alpha, double beta,
                     double max_search_px);
  /// Without wheels: tries the two-view initialisation on this frame; true when it succeeded
  /// (the keyframe's depths are triangulated, the result filled in).
  bool initialise_from_two_views(const std::uint8_t* image, int stride_bytes, FrameResult& result);
  /// A new initial keyframe without wheels is the two-view initialisation's first view.
  void begin_two_view_initialisation(const std::uint8_t* image, int stride_bytes);
  void make_keyframe(const std::optional<SE3>& new_from_old);
  void finish_keyframe(double correction);
  /// manhattan_heading: measures the new keyframe's heading error from its edges, fuses it into
  /// the heading's error estimate and turns the keyframe by the correction; returns it (radians).
  double correct_heading(FrameResult& result);
  /// The mappable points of the current keyframe in the world frame (eq. 4), their depths
  /// times `correction`.
  void mappable_points_in_world(double correction, std::vector<Eigen::Vector3f>& out) const;
  void prepare_references();
  double mean_translational_flow(const SE3& frame_from_keyframe) const;
  int mark_visible(const SE3& frame_from_keyframe);
  int count_converged() const;
  /// Certain enough for the map (map_point_relative_stddev), beyond converged for tracking.
  bool mappable(const Point& point) const {
    const double limit = settings_.map_point_relative_stddev * point.inverse_depth;
    return point.converged && point.variance <= limit * limit;
  }
  struct ScaleMeasurement final {
    double log_scale;  ///< log(metres per map unit)
    double variance;
  };
  std::optional<ScaleMeasurement> measure_floor() const;
  /// Metres per map unit over the keyframe interval that ends now, from the wheels and the
  /// floor, fused with the prior that the unit drifted little since the last correction.
  double estimate_scale_correction(const GroundPose* odometry, const SE3& frame_from_keyframe);
  SE3 odometry_motion(const GroundPose& from, const GroundPose& to) const;

  Settings settings_;
  int width_, height_;
  Intrinsics intrinsics_;
  std::array<Intrinsics, ImagePyramid::kMaxLevels> level_intrinsics_;
  std::array<Eigen::Vector2f, kPatternSize> pattern_;
  ImagePyramid frame_, keyframe_image_;
  PixelSelector selector_;
  std::vector<SelectedPixel> selected_;
  std::vector<Point> points_, next_points_;
  /// Pattern intensities of every point at every level, NaN where the pattern leaves the image.
  std::array<std::vector<float>, ImagePyramid::kMaxLevels> references_;
  std::vector<std::int32_t> propagation_grid_;
  std::vector<float> propagated_inverse_depth_, propagated_variance_, scratch_;
  std::vector<Eigen::Vector3f> finished_;
  Eigen::Vector3d finished_centre_ = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3f> current_;

  VisualOdometryState state_ = VisualOdometryState::kWaitingForImage;
  bool have_keyframe_ = false;
  std::uint32_t keyframe_index_ = 0;
  SE3 world_from_keyframe_;    ///< Metric.
  SE3 frame_from_keyframe_;    ///< Internal units: the last trusted (or predicted) frame.
  SE3 previous_frame_motion_;  ///< frame_k_T_frame_k-1, internal units, for a constant velocity.
  double alpha_ = 1.0, beta_ = 0.0;
  std::optional<GroundPose> keyframe_odometry_, last_odometry_;
  bool has_odometry_ = false;
  int consecutive_lost_ = 0;
  std::uint32_t lost_frames_ = 0;
  int depth_updates_ = 0;
  std::uint64_t depth_resets_ = 0;
  bool translation_from_all_points_ = true;
  bool fix_translation_ = false;
  double scale_ = 1.0, scale_stddev_ = 0.0;  ///< The last correction and its std.
  int last_rejected_wheel_sign_ = 0;
  double drift_per_keyframe_ = 0.0;  ///< Learnt log drift of the map's unit per keyframe.
  bool metric_ = false;              ///< The map's unit has been tied to metres (wheels or floor).
  std::unique_ptr<TwoViewInitializer> two_view_;
  bool two_view_pending_ = false;  ///< The keyframe is a first view still waiting for a second.
  int frames_since_keyframe_ = 0;
  std::uint64_t two_view_initialisations_ = 0;
  std::optional<ManhattanHeading> manhattan_;
  double heading_variance_ = 0.0;  ///< Of the heading's error since the last correction, rad^2.
  static constexpr int kRefusalsBeforeReset = 3;
  int refused_in_a_row_ = 0;
  double refused_sum_rad_ = 0.0;
  std::uint64_t wheel_overrides_ = 0;
  std::uint64_t heading_corrections_ = 0, heading_rejections_ = 0, heading_resets_ = 0;
  std::optional<Eigen::Vector2d> pending_position_correction_;
  std::uint32_t corrections_valid_from_keyframe_ = 0;
  std::uint64_t position_corrections_ = 0;
  double position_correction_sum_m_ = 0.0;
  std::vector<std::uint32_t> noise_histogram_;
  double image_noise_ = 0.0;        ///< The current keyframe's measured noise, grey levels.
  double photometric_noise_ = 3.0;  ///< sigma_I in use (settings, or the measured noise).
};

}  // namespace omniflow::direct_vo
