// Trajectory evaluation as the VO literature does it (Sturm et al. 2012, the TUM RGB-D
// benchmark; Geiger et al. 2012, KITTI): TUM-format trajectories associated by time, aligned
// by Umeyama's method, absolute trajectory error (ATE) and relative pose error (RPE).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace omniflow::evaluation {

/// One pose of a trajectory: time, position, orientation (the body in the trajectory's frame).
struct StampedPose {
  double time_s = 0.0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
};

/// Reads "timestamp tx ty tz qx qy qz qw" lines ('#' comments and blank lines skipped), as TUM
/// and `omniflow log export --tum` write them. Throws std::runtime_error naming the file, the
/// line and the cause (wrong field count, not a number, a quaternion far from unit norm,
/// timestamps that do not increase, no poses at all).
std::vector<StampedPose> read_tum_trajectory(const std::filesystem::path& file);

enum class Alignment { kNone, kSE3, kSim3 };

struct TrajectoryErrors {
  std::size_t estimate_poses = 0;
  std::size_t ground_truth_poses = 0;
  std::size_t associated = 0;
  Alignment alignment = Alignment::kSE3;
  double scale = 1.0;  ///< Sim(3)'s scale (ground truth units per estimate unit); 1 otherwise.
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();  ///< Applied to the estimate.
  // ATE: |p_gt - (s R p_est + t)| over associated pairs (m).
  double ate_rmse_m = 0.0, ate_mean_m = 0.0, ate_median_m = 0.0, ate_max_m = 0.0;
  // RPE over 1 s of time and over 1 m of ground-truth path (translation, and rotation angle).
  std::size_t rpe_second_pairs = 0, rpe_metre_pairs = 0;
  double rpe_second_translation_rmse_m = 0.0, rpe_second_rotation_rmse_deg = 0.0;
  double rpe_metre_translation_rmse_m = 0.0, rpe_metre_rotation_rmse_deg = 0.0;
  /// The associated pairs, the estimate already aligned: for plotting.
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> pairs;  ///< (ground truth, estimate)
};

/// Pairs each estimate pose with the ground-truth pose nearest in time, if within max_dt_s
/// (each ground-truth pose used once, as TUM's associate.py), aligns (Umeyama: rotation and
/// translation, and for Sim(3) the scale), and computes the errors. Throws std::runtime_error
/// when fewer than 3 poses associate (no alignment is defined).
TrajectoryErrors evaluate_trajectory(const std::vector<StampedPose>& estimate,
                                     const std::vector<StampedPose>& ground_truth,
                                     Alignment alignment, double max_dt_s = 0.02);

}  // namespace omniflow::evaluation
