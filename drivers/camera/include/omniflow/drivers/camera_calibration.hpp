// Camera calibration in the ROS camera_info YAML layout (what camera_calibration writes and
// OpenCV users already have), and undistortion to a pinhole image with known K.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "omniflow/messages.hpp"

namespace omniflow::drivers {

enum class DistortionModel { kPlumbBob, kEquidistant };

/// One camera's calibration:
///
///     image_width: 640
///     image_height: 480
///     camera_name: tum_fr1
///     camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
///     distortion_model: plumb_bob          # or equidistant (OpenCV fisheye, k1..k4)
///     distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
///     projection_matrix: {rows: 3, cols: 4, data: [...]}   # optional: K of the undistorted image
///
/// The undistorted image's K is projection_matrix's left 3x3 when given (as ROS image_proc
/// does), and camera_matrix otherwise. rectification_matrix, if present, must be the identity
/// (a monocular camera).
struct CameraCalibration {
  std::string camera_name;
  int width_px = 0;
  int height_px = 0;
  cv::Matx33d camera_matrix = cv::Matx33d::eye();
  DistortionModel model = DistortionModel::kPlumbBob;
  std::vector<double> distortion;  ///< plumb_bob: 4, 5 or 8; equidistant: 4.
  cv::Matx33d undistorted_matrix = cv::Matx33d::eye();

  PinholeIntrinsics undistorted_intrinsics() const {
    return {undistorted_matrix(0, 0), undistorted_matrix(1, 1), undistorted_matrix(0, 2),
            undistorted_matrix(1, 2)};
  }
  bool has_distortion() const;
};

/// Loads and checks a calibration; throws std::runtime_error naming the file, line and cause.
CameraCalibration load_camera_calibration(const std::filesystem::path& file);

/// Undistorts whole images with maps built once (OpenCV initUndistortRectifyMap, or its fisheye
/// twin), so each frame costs one remap. Without distortion and with K unchanged, apply() is a
/// copy.
class Undistorter final {
 public:
  explicit Undistorter(const CameraCalibration& calibration);
  /// `source` must be calibration-sized 8-bit grey; `target` is written (same size).
  void apply(const cv::Mat& source, cv::Mat& target) const;
  bool is_identity() const { return identity_; }

 private:
  cv::Mat map_x_;
  cv::Mat map_y_;
  bool identity_ = false;
};

}  // namespace omniflow::drivers
