#include "omniflow/drivers/camera_calibration.hpp"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "omniflow/drivers/yaml_file.hpp"

namespace omniflow::drivers {
namespace {

/// A camera_info matrix {rows, cols, data}; checks the shape and that every entry is finite.
std::vector<double> read_matrix(const std::filesystem::path& file, const YAML::Node& root,
                                const char* key, int rows, int cols_or_zero) {
  const YAML::Node node = root[key];
  if (!node) fail_at(file, root, fmt::format("missing key '{}'", key));
  if (!node.IsMap()) fail_at(file, node, fmt::format("'{}' must be {{rows, cols, data}}", key));
  const int file_rows = read_key<int>(file, node, "rows");
  const int file_cols = read_key<int>(file, node, "cols");
  const auto data = read_key<std::vector<double>>(file, node, "data");
  if (file_rows != rows || (cols_or_zero > 0 && file_cols != cols_or_zero)) {
    fail_at(
        file, node,
        fmt::format("'{}' must be {}x{}, got {}x{}", key, rows,
                    cols_or_zero > 0 ? std::to_string(cols_or_zero) : "N", file_rows, file_cols));
  }
  if (static_cast<int>(data.size()) != file_rows * file_cols) {
    fail_at(
        file, node["data"],
        fmt::format("'{}' says {}x{} but has {} numbers", key, file_rows, file_cols, data.size()));
  }
  for (double value : data) {
    if (!std::isfinite(value)) fail_at(file, node["data"], fmt::format("'{}' has {}", key, value));
  }
  return data;
}

cv::Matx33d intrinsic_matrix(const std::filesystem::path& file, const YAML::Node& node,
                             const std::vector<double>& data, int stride) {
  cv::Matx33d k;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      k(r, c) = data[static_cast<std::size_t>(r * stride + c)];
  if (!(k(0, 0) > 0.0) || !(k(1, 1) > 0.0) || k(1, 0) != 0.0 || k(2, 0) != 0.0 || k(2, 1) != 0.0 ||
      k(2, 2) != 1.0) {
    fail_at(file, node, "not an intrinsic matrix [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
  }
  return k;
}

}  // namespace

bool CameraCalibration::has_distortion() const {
  for (double k : distortion)
    if (k != 0.0) return true;
  return false;
}

CameraCalibration load_camera_calibration(const std::filesystem::path& file) {
  const YAML::Node root = load_yaml_file(file, "camera calibration");
  if (!root.IsMap()) fail_at(file, root, "a camera calibration is a YAML mapping");
  CameraCalibration calibration;
  calibration.camera_name = read_key<std::string>(file, root, "camera_name", std::string{});
  calibration.width_px = read_key<int>(file, root, "image_width");
  calibration.height_px = read_key<int>(file, root, "image_height");
  if (calibration.width_px < 1 || calibration.width_px > 16384 || calibration.height_px < 1 ||
      calibration.height_px > 16384) {
    fail_at(file, root["image_width"], "image_width and image_height must be in [1, 16384]");
  }
  calibration.camera_matrix = intrinsic_matrix(file, root["camera_matrix"],
                                               read_matrix(file, root, "camera_matrix", 3, 3), 3);

  const auto model = read_key<std::string>(file, root, "distortion_model");
  const auto coefficients = read_matrix(file, root, "distortion_coefficients", 1, 0);
  if (model == "plumb_bob" || model == "rational_polynomial") {
    calibration.model = DistortionModel::kPlumbBob;
    if (coefficients.size() != 4 && coefficients.size() != 5 && coefficients.size() != 8) {
      fail_at(file, root["distortion_coefficients"],
              fmt::format("{} takes 4, 5 or 8 coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]), got {}",
                          model, coefficients.size()));
    }
  } else if (model == "equidistant" || model == "fisheye") {
    calibration.model = DistortionModel::kEquidistant;
    if (coefficients.size() != 4) {
      fail_at(file, root["distortion_coefficients"],
              fmt::format("equidistant takes 4 coefficients (k1 k2 k3 k4), got {}",
                          coefficients.size()));
    }
  } else {
    fail_at(file, root["distortion_model"],
            fmt::format("unknown distortion_model '{}' (plumb_bob, rational_polynomial or "
                        "equidistant)",
                        model));
  }
  calibration.distortion = coefficients;

  if (root["rectification_matrix"]) {
    const auto rectification = read_matrix(file, root, "rectification_matrix", 3, 3);
    for (int i = 0; i < 9; ++i) {
      if (rectification[static_cast<std::size_t>(i)] != (i % 4 == 0 ? 1.0 : 0.0)) {
        fail_at(file, root["rectification_matrix"],
                "rectification_matrix must be the identity for a monocular camera");
      }
    }
  }
  calibration.undistorted_matrix = calibration.camera_matrix;
  if (root["projection_matrix"]) {
    const auto projection = read_matrix(file, root, "projection_matrix", 3, 4);
    calibration.undistorted_matrix =
        intrinsic_matrix(file, root["projection_matrix"], projection, 4);
  }
  return calibration;
}

Undistorter::Undistorter(const CameraCalibration& calibration) {
  const cv::Size size(calibration.width_px, calibration.height_px);
  identity_ =
      !calibration.has_distortion() && calibration.camera_matrix == calibration.undistorted_matrix;
  if (identity_) return;
  const cv::Mat camera(calibration.camera_matrix);
  const cv::Mat target(calibration.undistorted_matrix);
  const cv::Mat coefficients(calibration.distortion, true);
  // Fixed-point maps (CV_16SC2 + interpolation table): the fastest remap OpenCV has.
  if (calibration.model == DistortionModel::kEquidistant) {
    cv::fisheye::initUndistortRectifyMap(camera, coefficients.reshape(1, 1), cv::Matx33d::eye(),
                                         target, size, CV_16SC2, map_x_, map_y_);
  } else {
    cv::initUndistortRectifyMap(camera, coefficients.reshape(1, 1), cv::Mat(), target, size,
                                CV_16SC2, map_x_, map_y_);
  }
}

void Undistorter::apply(const cv::Mat& source, cv::Mat& target) const {
  if (identity_) {
    source.copyTo(target);
    return;
  }
  cv::remap(source, target, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
}

}  // namespace omniflow::drivers
