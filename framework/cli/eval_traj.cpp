#include "eval_traj.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "omniflow/trajectory_eval.hpp"

namespace omniflow::cli {
namespace {

constexpr int kExitOk = 0;
constexpr int kExitFailed = 1;
constexpr int kExitUsage = 2;

/// Both trajectories seen from above: the plane of the ground truth's two widest axes, with a
/// 1-2-5 grid, a scale bar and a legend.
void plot(const evaluation::TrajectoryErrors& errors, const std::string& file,
          const std::string& title) {
  Eigen::Vector3d low = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d high = -low;
  for (const auto& [truth, estimate] : errors.pairs) {
    low = low.cwiseMin(truth).cwiseMin(estimate);
    high = high.cwiseMax(truth).cwiseMax(estimate);
  }
  const Eigen::Vector3d extent = high - low;
  int first = 0;
  for (int i = 1; i < 3; ++i)
    if (extent[i] > extent[first]) first = i;
  int second = first == 0 ? 1 : 0;
  for (int i = 0; i < 3; ++i)
    if (i != first && extent[i] > extent[second]) second = i;
  const int size = 800, margin = 60;
  const double span = std::max({extent[first], extent[second], 1e-3}) * 1.1;
  const double pixels_per_unit = (size - 2 * margin) / span;
  const Eigen::Vector3d centre = 0.5 * (low + high);
  auto to_pixel = [&](const Eigen::Vector3d& p) {
    return cv::Point2d(size / 2 + (p[first] - centre[first]) * pixels_per_unit,
                       size / 2 - (p[second] - centre[second]) * pixels_per_unit);
  };
  cv::Mat canvas(size, size, CV_8UC3, cv::Scalar(255, 255, 255));
  // Grid at a round spacing of about a tenth of the span.
  const double raw = span / 10.0;
  const double power = std::pow(10.0, std::floor(std::log10(raw)));
  const double step = raw / power < 2 ? power : raw / power < 5 ? 2 * power : 5 * power;
  for (double g = std::floor((centre[first] - span) / step) * step; g < centre[first] + span;
       g += step) {
    const double x = size / 2 + (g - centre[first]) * pixels_per_unit;
    cv::line(canvas, {static_cast<int>(x), 0}, {static_cast<int>(x), size},
             cv::Scalar(235, 235, 235));
  }
  for (double g = std::floor((centre[second] - span) / step) * step; g < centre[second] + span;
       g += step) {
    const double y = size / 2 - (g - centre[second]) * pixels_per_unit;
    cv::line(canvas, {0, static_cast<int>(y)}, {size, static_cast<int>(y)},
             cv::Scalar(235, 235, 235));
  }
  for (std::size_t k = 0; k < errors.pairs.size();
       k += std::max<std::size_t>(1, errors.pairs.size() / 200)) {
    cv::line(canvas, to_pixel(errors.pairs[k].first), to_pixel(errors.pairs[k].second),
             cv::Scalar(200, 200, 255));
  }
  for (std::size_t k = 1; k < errors.pairs.size(); ++k) {
    cv::line(canvas, to_pixel(errors.pairs[k - 1].first), to_pixel(errors.pairs[k].first),
             cv::Scalar(40, 160, 40), 2, cv::LINE_AA);
    cv::line(canvas, to_pixel(errors.pairs[k - 1].second), to_pixel(errors.pairs[k].second),
             cv::Scalar(40, 40, 220), 1, cv::LINE_AA);
  }
  const char* axes = "xyz";
  auto text = [&](const std::string& s, int y, const cv::Scalar& colour) {
    cv::putText(canvas, s, {20, y}, cv::FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv::LINE_AA);
  };
  text(title, 25, cv::Scalar(0, 0, 0));
  text("ground truth", 45, cv::Scalar(40, 160, 40));
  text(fmt::format("estimate ({} aligned), error lines light red",
                   errors.alignment == evaluation::Alignment::kSim3  ? "Sim(3)"
                   : errors.alignment == evaluation::Alignment::kSE3 ? "SE(3)"
                                                                     : "not"),
       65, cv::Scalar(40, 40, 220));
  text(fmt::format("ATE RMSE {:.4f} m; grid {} m; horizontal {}, vertical {}", errors.ate_rmse_m,
                   step, axes[first], axes[second]),
       size - 20, cv::Scalar(0, 0, 0));
  if (!cv::imwrite(file, canvas))
    throw std::runtime_error(fmt::format("{}: cannot write the plot", file));
}

}  // namespace

int eval_traj(const EvalTrajOptions& options) {
  evaluation::Alignment alignment = evaluation::Alignment::kSE3;
  if (options.align == "sim3") alignment = evaluation::Alignment::kSim3;
  if (options.align == "none") alignment = evaluation::Alignment::kNone;
  evaluation::TrajectoryErrors errors;
  try {
    const auto estimate = evaluation::read_tum_trajectory(options.estimate);
    const auto truth = evaluation::read_tum_trajectory(options.ground_truth);
    errors = evaluation::evaluate_trajectory(estimate, truth, alignment, options.max_dt_s);
  } catch (const std::runtime_error& e) {
    fmt::print(stderr, "eval-traj: {}\n", e.what());
    return kExitUsage;
  }
  fmt::print(
      "eval-traj: {} of {} estimated poses associated with {} ground-truth poses (within {} s)\n",
      errors.associated, errors.estimate_poses, errors.ground_truth_poses, options.max_dt_s);
  fmt::print(
      "alignment: {}{}\n", options.align,
      alignment == evaluation::Alignment::kSim3 ? fmt::format(", scale {:.6f}", errors.scale) : "");
  fmt::print("ATE (m):        rmse {:.4f}  mean {:.4f}  median {:.4f}  max {:.4f}\n",
             errors.ate_rmse_m, errors.ate_mean_m, errors.ate_median_m, errors.ate_max_m);
  fmt::print("RPE per second: translation rmse {:.4f} m, rotation rmse {:.3f} deg ({} pairs)\n",
             errors.rpe_second_translation_rmse_m, errors.rpe_second_rotation_rmse_deg,
             errors.rpe_second_pairs);
  fmt::print("RPE per metre:  translation rmse {:.4f} m, rotation rmse {:.3f} deg ({} pairs)\n",
             errors.rpe_metre_translation_rmse_m, errors.rpe_metre_rotation_rmse_deg,
             errors.rpe_metre_pairs);
  if (!options.plot.empty()) {
    try {
      plot(errors, options.plot,
           fmt::format("{} against {}", std::filesystem::path(options.estimate).filename().string(),
                       std::filesystem::path(options.ground_truth).filename().string()));
    } catch (const std::exception& e) {
      fmt::print(stderr, "eval-traj: {}\n", e.what());
      return kExitUsage;
    }
    fmt::print("plot: {}\n", options.plot);
  }
  if (options.max_ate_m && errors.ate_rmse_m > *options.max_ate_m) {
    fmt::print(stderr, "eval-traj: ATE RMSE {:.4f} m exceeds --max-ate {} m\n", errors.ate_rmse_m,
               *options.max_ate_m);
    return kExitFailed;
  }
  return kExitOk;
}

}  // namespace omniflow::cli
