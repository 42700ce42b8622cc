#include "manhattan_heading.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

namespace omniflow::direct_vo {

namespace {

constexpr double kQuarterTurn = 0.5 * std::numbers::pi;

/// The direction psi (camera frame, about the vertical, from the optical axis) of the horizontal
/// line through the image point (x, y) with tangent (tx, ty); NaN when the edge's plane holds
/// every horizontal direction (the horizon itself).
double horizontal_direction(double x, double y, double tx, double ty) {
  const double nx = -ty, nz = x * ty - y * tx;
  if (std::abs(nx) + std::abs(nz) < 1e-12) return std::nan("");
  return std::atan2(-nz, nx);  // defined modulo pi: a line has two directions
}

/// Into (-pi/4, pi/4]: the offset from the nearest of four axes.
double wrap_quarter(double angle) {
  return angle - kQuarterTurn * std::round(angle / kQuarterTurn);
}

}  // namespace

ManhattanHeading::ManhattanHeading(const ManhattanSettings& settings, std::size_t max_edges)
    : settings_(settings) {
  if (!(settings_.bin_rad > 0.0) || !(settings_.search_rad >= 4.0 * settings_.bin_rad) ||
      !(settings_.search_rad < 0.5 * kQuarterTurn) || !(settings_.smoothing_rad >= 0.0)) {
    throw std::invalid_argument(
        "Manhattan heading: the bin must be positive and the search between four bins and 45 "
        "degrees");
  }
  directions_.reserve(max_edges);
  weights_.reserve(max_edges);
  const std::size_t bins =
      2 * static_cast<std::size_t>(std::ceil(settings_.search_rad / settings_.bin_rad)) + 1;
  histogram_.assign(bins, 0.0);
  smoothed_.assign(bins, 0.0);
  const double sigma_bins = settings_.smoothing_rad / settings_.bin_rad;
  const int half = static_cast<int>(std::ceil(3.0 * sigma_bins));
  kernel_.assign(2 * static_cast<std::size_t>(half) + 1, 0.0);
  for (int i = -half; i <= half; ++i) {
    kernel_[static_cast<std::size_t>(i + half)] =
        sigma_bins > 0.0 ? std::exp(-0.5 * i * i / (sigma_bins * sigma_bins)) : 1.0;
  }
}

void ManhattanHeading::add_edge(double x, double y, double tangent_x, double tangent_y,
                                double weight) {
  if (directions_.size() == directions_.capacity() || !(weight > 0.0)) return;
  const double angle = std::atan2(tangent_y, tangent_x);
  // A level camera sees the world's verticals as image verticals: their plane holds the viewing
  // ray's own horizontal direction, which says nothing of the building.
  if (std::abs(std::abs(angle) - kQuarterTurn) < settings_.min_vertical_rad) return;
  const double psi = horizontal_direction(x, y, tangent_x, tangent_y);
  if (!std::isfinite(psi)) return;
  // How much psi moves for a small error of the edge's direction.
  constexpr double kDelta = 0.01;
  const double turned = angle + kDelta;
  const double psi_turned = horizontal_direction(x, y, std::cos(turned), std::sin(turned));
  if (!std::isfinite(psi_turned)) return;
  double change = psi_turned - psi;
  change -= std::numbers::pi * std::round(change / std::numbers::pi);  // psi is modulo pi
  const double sensitivity = std::abs(change) / kDelta;
  if (!(sensitivity <= settings_.max_sensitivity)) return;
  directions_.push_back(static_cast<float>(-psi));
  weights_.push_back(static_cast<float>(weight / std::max(1.0, sensitivity * sensitivity)));
}

std::optional<HeadingMeasurement> ManhattanHeading::measure(double camera_heading_rad) {
  const int count = static_cast<int>(directions_.size());
  if (count < settings_.min_edges) return std::nullopt;
  std::fill(histogram_.begin(), histogram_.end(), 0.0);
  const int bins = static_cast<int>(histogram_.size());
  const double origin = -settings_.search_rad;
  int voted = 0;
  for (int i = 0; i < count; ++i) {
    const double error = wrap_quarter(
        camera_heading_rad + directions_[static_cast<std::size_t>(i)] - settings_.axes_yaw_rad);
    const double position = (error - origin) / settings_.bin_rad;
    if (!(position >= 0.0 && position < bins - 1)) continue;
    const int bin = static_cast<int>(position);
    const double fraction = position - bin;
    const double w = weights_[static_cast<std::size_t>(i)];
    histogram_[static_cast<std::size_t>(bin)] += (1.0 - fraction) * w;
    histogram_[static_cast<std::size_t>(bin) + 1] += fraction * w;
    ++voted;
  }
  if (voted < settings_.min_edges) return std::nullopt;
  const int half = static_cast<int>(kernel_.size() / 2);
  double mean = 0.0;
  int best = 0;
  for (int b = 0; b < bins; ++b) {
    double sum = 0.0;
    for (int k = -half; k <= half; ++k) {
      const int source = std::clamp(b + k, 0, bins - 1);
      sum += kernel_[static_cast<std::size_t>(k + half)] *
             histogram_[static_cast<std::size_t>(source)];
    }
    smoothed_[static_cast<std::size_t>(b)] = sum;
    mean += sum;
    if (sum > smoothed_[static_cast<std::size_t>(best)]) best = b;
  }
  mean /= bins;
  if (best == 0 || best == bins - 1 || !(mean > 0.0)) return std::nullopt;
  const double peak = smoothed_[static_cast<std::size_t>(best)];
  const double contrast = peak / mean - 1.0;
  if (!(contrast >= settings_.min_contrast)) return std::nullopt;
  const double left = smoothed_[static_cast<std::size_t>(best - 1)];
  const double right = smoothed_[static_cast<std::size_t>(best + 1)];
  const double curvature = left - 2.0 * peak + right;
  const double offset =
      curvature < 0.0 ? std::clamp(0.5 * (left - right) / curvature, -0.5, 0.5) : 0.0;
  return HeadingMeasurement{origin + (best + offset) * settings_.bin_rad, contrast, voted};
}

}  // namespace omniflow::direct_vo
