#include "position_matcher.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>

namespace omniflow::grid_mapping {

PositionMatcher::PositionMatcher(const MatcherSettings& settings) : settings_(settings) {
  if (!(settings.step_m > 0.0) || !(settings.search_m >= settings.step_m))
    throw std::invalid_argument("the match's step must be positive and at most its search range");
  if (!(settings.inlier_distance_m > 0.0))
    throw std::invalid_argument("the match's inlier distance must be positive");
  if (!(settings.min_constraining_points >= 1.0) || settings.max_points < 1)
    throw std::invalid_argument("the match needs at least one point");
}

bool PositionMatcher::set_reference(const OccupancyGrid& grid) {
  distance_.clear();
  width_ = static_cast<int>(grid.width_cells);
  height_ = static_cast<int>(grid.height_cells);
  resolution_m_ = grid.resolution_m;
  origin_x_m_ = grid.origin_x_m;
  origin_z_m_ = grid.origin_z_m;
  if (width_ == 0 || height_ == 0 ||
      std::none_of(grid.cells.begin(), grid.cells.end(),
                   [](std::uint8_t c) { return c == OccupancyGrid::kBlocked; })) {
    return false;
  }
  // distanceTransform measures to the nearest zero pixel: the blocked cells are the zeros.
  cv::Mat not_blocked(height_, width_, CV_8UC1);
  for (int r = 0; r < height_; ++r) {
    for (int c = 0; c < width_; ++c) {
      not_blocked.at<std::uint8_t>(r, c) =
          grid.cells[static_cast<std::size_t>(r) * width_ + c] == OccupancyGrid::kBlocked ? 0 : 255;
    }
  }
  cv::Mat cells_away;
  cv::distanceTransform(not_blocked, cells_away, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  distance_.resize(static_cast<std::size_t>(width_) * height_);
  for (int r = 0; r < height_; ++r) {
    for (int c = 0; c < width_; ++c) {
      distance_[static_cast<std::size_t>(r) * width_ + c] =
          static_cast<float>(cells_away.at<float>(r, c) * resolution_m_);
    }
  }
  return true;
}

double PositionMatcher::distance(double x_m, double z_m) const {
  const double far = settings_.inlier_distance_m;
  if (distance_.empty()) return far;
  // Bilinear between cell centres; beyond the outer centres the edge values hold.
  const double u = (x_m - origin_x_m_) / resolution_m_ - 0.5;
  const double v = (z_m - origin_z_m_) / resolution_m_ - 0.5;
  if (!(u > -1.0 && v > -1.0 && u < width_ && v < height_)) return far;
  const int c0 = static_cast<int>(std::floor(u)), r0 = static_cast<int>(std::floor(v));
  const double fu = u - c0, fv = v - r0;
  const auto at = [&](int r, int c) {
    r = std::clamp(r, 0, height_ - 1);
    c = std::clamp(c, 0, width_ - 1);
    return static_cast<double>(distance_[static_cast<std::size_t>(r) * width_ + c]);
  };
  const double top = at(r0, c0) * (1.0 - fu) + at(r0, c0 + 1) * fu;
  const double bottom = at(r0 + 1, c0) * (1.0 - fu) + at(r0 + 1, c0 + 1) * fu;
  return std::min(far, top * (1.0 - fv) + bottom * fv);
}

double PositionMatcher::cost(std::span<const Eigen::Vector2d> points, const Eigen::Vector2d& offset,
                             int* inliers) const {
  double sum = 0.0;
  int count = 0;
  for (const Eigen::Vector2d& p : points) {
    const double d = distance(p.x() + offset.x(), p.y() + offset.y());
    sum += d * d;
    count += d < settings_.inlier_distance_m ? 1 : 0;
  }
  if (inliers) *inliers = count;
  return sum;
}

PositionMatch PositionMatcher::match(std::span<const Eigen::Vector2d> all_points) const {
  PositionMatch result;
  if (distance_.empty() || all_points.empty()) return result;
  // A fixed stride keeps the thinning independent of anything but the set itself.
  std::vector<Eigen::Vector2d> points;
  const std::size_t stride = (all_points.size() + settings_.max_points - 1) /
                             static_cast<std::size_t>(settings_.max_points);
  for (std::size_t i = 0; i < all_points.size(); i += stride)
    points.push_back(all_points[i]);
  result.points = static_cast<int>(points.size());
  cost(points, Eigen::Vector2d::Zero(), &result.inliers_before);

  // Coarse: five fine steps apart over the whole window; fine: one coarse step round the best.
  // Ties keep the offset nearest zero, so a flat direction is not pushed to the window's edge.
  const double coarse = std::min(settings_.search_m, 5.0 * settings_.step_m);
  const auto search = [&](const Eigen::Vector2d& centre, double half, double step) {
    const int n = static_cast<int>(std::floor(half / step + 1e-9));
    Eigen::Vector2d best = centre;
    double best_cost = std::numeric_limits<double>::infinity();
    for (int i = -n; i <= n; ++i) {
      for (int j = -n; j <= n; ++j) {
        const Eigen::Vector2d offset = centre + Eigen::Vector2d(i * step, j * step);
        const double c = cost(points, offset, nullptr);
        if (c < best_cost || (c == best_cost && offset.squaredNorm() < best.squaredNorm())) {
          best_cost = c;
          best = offset;
        }
      }
    }
    return best;
  };
  const Eigen::Vector2d rough = search(Eigen::Vector2d::Zero(), settings_.search_m, coarse);
  const Eigen::Vector2d best = search(rough, coarse, settings_.step_m);
  cost(points, best, &result.inliers_after);

  // What the matched points constrain: the cost's curvature at the best offset, by second
  // differences half an inlier distance wide. A point on a surface adds d^2 = (n . offset)^2
  // with n the surface's normal, so half the curvature is the sum of n n^T: its eigenvalues
  // count the points that constrain each direction (a face's points all share its normal).
  const double delta = 0.5 * settings_.inlier_distance_m;
  const auto at = [&](double x, double z) {
    return cost(points, best + Eigen::Vector2d(x, z), nullptr);
  };
  const double centre = at(0.0, 0.0);
  Eigen::Matrix2d information;
  information(0, 0) = (at(delta, 0.0) - 2.0 * centre + at(-delta, 0.0)) / (2.0 * delta * delta);
  information(1, 1) = (at(0.0, delta) - 2.0 * centre + at(0.0, -delta)) / (2.0 * delta * delta);
  information(0, 1) = information(1, 0) =
      (at(delta, delta) - at(delta, -delta) - at(-delta, delta) + at(-delta, -delta)) /
      (8.0 * delta * delta);
  // A best offset on the window's edge may lie beyond it: no answer along that direction rather
  // than a wrong one (along a direction nothing constrains, any offset is as good).
  const double edge = std::floor(settings_.search_m / coarse + 1e-9) * coarse - 1e-9;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> directions(information);
  for (int k = 0; k < 2; ++k) {
    if (directions.eigenvalues()(k) < settings_.min_constraining_points) continue;
    const Eigen::Vector2d axis = directions.eigenvectors().col(k);
    const double along = axis.dot(best);
    if (std::abs(along) >= edge) {
      result.offset.setZero();
      result.constrained_directions = 0;
      break;
    }
    result.offset += along * axis;
    ++result.constrained_directions;
  }
  result.valid = result.constrained_directions > 0;
  if (!result.valid) result.offset.setZero();
  return result;
}

namespace {
MapperSettings all_keyframes(MapperSettings settings) {
  settings.window_keyframes = 0;
  return settings;
}
}  // namespace

OlderMapMatcher::OlderMapMatcher(const MapperSettings& mapper, const MatcherSettings& matcher,
                                 std::uint32_t lag_keyframes)
    : mapper_settings_(mapper),
      lag_(lag_keyframes),
      reference_(all_keyframes(mapper)),
      matcher_(matcher) {
  if (lag_keyframes == 0) throw std::invalid_argument("the older map needs a lag of 1 or more");
}

std::optional<PositionMatch> OlderMapMatcher::add(const PointSet& set) {
  const std::uint32_t keyframe = set.header.sequence_number;
  newest_keyframe_ = std::max(newest_keyframe_, keyframe);
  if (keyframe < reference_below_) {
    reference_.integrate(keyframe, set.viewpoint, set.points);
    reference_changed_ = true;
  } else {
    pending_[keyframe] = set;
  }
  while (!pending_.empty() && pending_.begin()->first + lag_ <= newest_keyframe_) {
    const PointSet& old = pending_.begin()->second;
    reference_.integrate(old.header.sequence_number, old.viewpoint, old.points);
    reference_below_ = old.header.sequence_number + 1;
    pending_.erase(pending_.begin());
    reference_changed_ = true;
  }
  if (reference_changed_) {
    reference_.fill(reference_grid_);
    matcher_.set_reference(reference_grid_);
    reference_changed_ = false;
  }
  // An older keyframe's set is already behind VO, which takes corrections for its newest only.
  if (!matcher_.has_reference() || keyframe != newest_keyframe_ || keyframe < reference_below_)
    return std::nullopt;
  obstacle_points_.clear();
  for (const Point3& point : set.points) {
    if (is_obstacle_point(mapper_settings_, set.viewpoint, point))
      obstacle_points_.emplace_back(point.x_m, point.z_m);
  }
  return matcher_.match(obstacle_points_);
}

}  // namespace omniflow::grid_mapping
