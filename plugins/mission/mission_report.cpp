#include "mission_report.hpp"

#include "omniflow/drivers/yaml_file.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include "omniflow/planar_geometry.hpp"

namespace omniflow::mission {

Point nearest_on_path(std::span<const Waypoint> path, std::size_t first_segment,
                      std::size_t last_segment, Point p) {
  if (path.empty()) return p;
  if (path.size() == 1) return {path[0].x_m, path[0].z_m};
  last_segment = std::min(last_segment, path.size() - 1);
  first_segment = std::min(first_segment, last_segment - 1);
  Point best{path[first_segment].x_m, path[first_segment].z_m};
  double best_distance = INFINITY;
  for (std::size_t k = first_segment; k < last_segment; ++k) {
    const PlanarVector closest = closest_point_on_segment(
        {path[k].x_m, path[k].z_m}, {path[k + 1].x_m, path[k + 1].z_m}, {p.x_m, p.z_m});
    const Point q{closest.x, closest.z};
    const double distance = std::hypot(p.x_m - q.x_m, p.z_m - q.z_m);
    if (distance < best_distance) {
      best_distance = distance;
      best = q;
    }
  }
  return best;
}

double TrackingError::rmse_x() const {
  return samples_ ? std::sqrt(sum_x_ / static_cast<double>(samples_)) : 0.0;
}
double TrackingError::rmse_z() const {
  return samples_ ? std::sqrt(sum_z_ / static_cast<double>(samples_)) : 0.0;
}
double TrackingError::rmse_track() const {
  return samples_ ? std::sqrt((sum_x_ + sum_z_) / static_cast<double>(samples_)) : 0.0;
}

std::vector<Goal> load_goals(const std::filesystem::path& file, bool allow_empty) {
  auto where = [&](const YAML::Node& node) {
    const YAML::Mark mark = node.Mark();
    return mark.line >= 0 ? fmt::format("{}:{}:{}", file.string(), mark.line + 1, mark.column + 1)
                          : file.string();
  };
  const YAML::Node root = drivers::load_yaml_file(file, "goal list");
  const YAML::Node goals = root.IsMap() ? root["goals"] : YAML::Node();
  if (!goals || !goals.IsSequence() || (goals.size() == 0 && !allow_empty)) {
    throw std::runtime_error(
        fmt::format("{}: expected 'goals:' with a list of at least one goal", where(root)));
  }
  std::vector<Goal> out;
  for (const YAML::Node& node : goals) {
    if (!node.IsMap()) {
      throw std::runtime_error(
          fmt::format("{}: a goal is {{name, x_m, z_m, theta_rad}}", where(node)));
    }
    for (const auto& entry : node) {
      const auto key = entry.first.as<std::string>();
      if (key != "name" && key != "x_m" && key != "z_m" && key != "theta_rad") {
        throw std::runtime_error(
            fmt::format("{}: unknown key '{}' (a goal has name, x_m, z_m, theta_rad)",
                        where(entry.first), key));
      }
    }
    Goal goal;
    goal.name =
        node["name"] ? node["name"].as<std::string>() : fmt::format("goal {}", out.size() + 1);
    for (auto [key, value] : {std::pair{"x_m", &goal.x_m}, std::pair{"z_m", &goal.z_m},
                              std::pair{"theta_rad", &goal.theta_rad}}) {
      const YAML::Node field = node[key];
      if (!field) {
        if (std::string(key) == "theta_rad") continue;
        throw std::runtime_error(
            fmt::format("{}: goal '{}' has no {}", where(node), goal.name, key));
      }
      try {
        *value = field.as<double>();
      } catch (const YAML::Exception&) {
        throw std::runtime_error(fmt::format("{}: {} must be a number", where(field), key));
      }
      if (!std::isfinite(*value)) {
        throw std::runtime_error(fmt::format("{}: {} must be finite", where(field), key));
      }
    }
    out.push_back(goal);
  }
  return out;
}

namespace {

/// A grid's cell codes looked up by world position.
class WorldGrid final {
 public:
  explicit WorldGrid(const OccupancyGrid& grid) : grid_(grid) {}
  std::int64_t column(double x_m) const {
    return static_cast<std::int64_t>(std::floor((x_m - grid_.origin_x_m) / grid_.resolution_m));
  }
  std::int64_t row(double z_m) const {
    return static_cast<std::int64_t>(std::floor((z_m - grid_.origin_z_m) / grid_.resolution_m));
  }
  bool inside(std::int64_t c, std::int64_t r) const {
    return c >= 0 && r >= 0 && c < grid_.width_cells && r < grid_.height_cells;
  }
  bool blocked(std::int64_t c, std::int64_t r) const {
    return inside(c, r) && grid_.cells[static_cast<std::size_t>(r * grid_.width_cells + c)] ==
                               OccupancyGrid::kBlocked;
  }
  bool free(std::int64_t c, std::int64_t r) const {
    return inside(c, r) &&
           grid_.cells[static_cast<std::size_t>(r * grid_.width_cells + c)] == OccupancyGrid::kFree;
  }
  double x_of(std::int64_t c) const { return grid_.origin_x_m + (c + 0.5) * grid_.resolution_m; }
  double z_of(std::int64_t r) const { return grid_.origin_z_m + (r + 0.5) * grid_.resolution_m; }
  /// Any blocked cell whose centre lies within `half_m` (Chebyshev) of (x, z).
  bool blocked_near(double x_m, double z_m, double half_m) const {
    for (std::int64_t r = row(z_m - half_m); r <= row(z_m + half_m); ++r) {
      for (std::int64_t c = column(x_m - half_m); c <= column(x_m + half_m); ++c) {
        if (blocked(c, r) && std::abs(x_of(c) - x_m) <= half_m + 1e-9 &&
            std::abs(z_of(r) - z_m) <= half_m + 1e-9) {
          return true;
        }
      }
    }
    return false;
  }
  /// No blocked cell between the centre of cell (c0, r0) and the point of cell (c1, r1) nearest
  /// to it (a face or corner of it is what a camera there sees), the two cells excluded.
  bool clear_line(std::int64_t c0, std::int64_t r0, std::int64_t c1, std::int64_t r1) const {
    const double x0 = c0 + 0.5, z0 = r0 + 0.5;  // in cells
    const double x1 = std::clamp(x0, c1 + 1e-3, c1 + 1.0 - 1e-3);
    const double z1 = std::clamp(z0, r1 + 1e-3, r1 + 1.0 - 1e-3);
    const std::int64_t steps = 8 * std::max(std::abs(c1 - c0), std::abs(r1 - r0)) + 1;
    for (std::int64_t k = 1; k < steps; ++k) {
      const double t = static_cast<double>(k) / static_cast<double>(steps);
      const auto c = static_cast<std::int64_t>(std::floor(x0 + t * (x1 - x0)));
      const auto r = static_cast<std::int64_t>(std::floor(z0 + t * (z1 - z0)));
      if (!(c == c1 && r == r1) && !(c == c0 && r == r0) && blocked(c, r)) return false;
    }
    return true;
  }
  const OccupancyGrid& grid() const { return grid_; }

 private:
  const OccupancyGrid& grid_;
};

MapScore::Extents extents_of(const OccupancyGrid& grid) {
  MapScore::Extents e;
  // Eq. 5's lattice: h = floor(x / H) in whole cells of the world, whatever the grid's origin.
  const auto h0 = static_cast<std::int64_t>(std::llround(grid.origin_x_m / grid.resolution_m));
  const auto v0 = static_cast<std::int64_t>(std::llround(grid.origin_z_m / grid.resolution_m));
  for (std::uint32_t r = 0; r < grid.height_cells; ++r) {
    for (std::uint32_t c = 0; c < grid.width_cells; ++c) {
      if (grid.cells[static_cast<std::size_t>(r) * grid.width_cells + c] != OccupancyGrid::kBlocked)
        continue;
      const std::int64_t h = h0 + c, v = v0 + r;
      if (!e.any) {
        e = {true, h, h, v, v, 0.0, 0.0};
      } else {
        e.x_min = std::min(e.x_min, h);
        e.x_max = std::max(e.x_max, h);
        e.z_min = std::min(e.z_min, v);
        e.z_max = std::max(e.z_max, v);
      }
    }
  }
  if (e.any) {
    e.length_m = static_cast<double>(e.x_max - e.x_min + 1) * grid.resolution_m;
    e.width_m = static_cast<double>(e.z_max - e.z_min + 1) * grid.resolution_m;
  }
  return e;
}

}  // namespace

MapScore score_map(const OccupancyGrid& built, const OccupancyGrid& truth,
                   std::span<const Point> true_path, double sight_range_m, int tolerance_cells) {
  MapScore score;
  score.built = extents_of(built);
  score.truth = extents_of(truth);
  if (score.built.any && score.truth.any) {
    score.length_error = std::abs(score.built.length_m / score.truth.length_m - 1.0);
    score.width_error = std::abs(score.built.width_m / score.truth.width_m - 1.0);
    const double built_ratio = score.built.length_m / score.built.width_m;
    const double true_ratio = score.truth.length_m / score.truth.width_m;
    score.ratio_error = std::abs(built_ratio / true_ratio - 1.0);
  }
  const WorldGrid b(built), t(truth);
  const double tolerance_m = tolerance_cells * built.resolution_m;
  for (std::uint32_t r = 0; r < built.height_cells; ++r) {
    for (std::uint32_t c = 0; c < built.width_cells; ++c) {
      if (!b.blocked(c, r)) continue;
      ++score.built_blocked;
      score.true_positives += t.blocked_near(b.x_of(c), b.z_of(r), tolerance_m) ? 1 : 0;
    }
  }
  // The path, one sample per cell of the true map.
  std::vector<std::pair<std::int64_t, std::int64_t>> samples;
  for (const Point& p : true_path) {
    if (std::isnan(p.x_m)) continue;
    const std::pair cell{t.column(p.x_m), t.row(p.z_m)};
    if (samples.empty() || samples.back() != cell) samples.push_back(cell);
  }
  std::sort(samples.begin(), samples.end());
  samples.erase(std::unique(samples.begin(), samples.end()), samples.end());
  const auto range_cells = static_cast<std::int64_t>(std::ceil(sight_range_m / truth.resolution_m));
  std::vector<std::uint8_t> visible(truth.cells.size(), 0);
  for (const auto& [sc, sr] : samples) {
    for (std::int64_t r = sr - range_cells; r <= sr + range_cells; ++r) {
      for (std::int64_t c = sc - range_cells; c <= sc + range_cells; ++c) {
        if (!t.blocked(c, r)) continue;
        const std::size_t index = static_cast<std::size_t>(r * truth.width_cells + c);
        if (visible[index]) continue;
        const bool surface =
            t.free(c + 1, r) || t.free(c - 1, r) || t.free(c, r + 1) || t.free(c, r - 1);
        if (!surface) continue;
        const double dx = (c - sc) * truth.resolution_m, dz = (r - sr) * truth.resolution_m;
        if (dx * dx + dz * dz > sight_range_m * sight_range_m) continue;
        if (t.clear_line(sc, sr, c, r)) visible[index] = 1;
      }
    }
  }
  for (std::size_t i = 0; i < visible.size(); ++i) {
    if (!visible[i]) continue;
    ++score.visible_surface;
    const auto c = static_cast<std::int64_t>(i % truth.width_cells);
    const auto r = static_cast<std::int64_t>(i / truth.width_cells);
    score.surface_found += b.blocked_near(t.x_of(c), t.z_of(r), tolerance_m) ? 1 : 0;
  }
  return score;
}

void write_picture(const std::filesystem::path& file, const Picture& picture) {
  if (picture.grid == nullptr || picture.grid->width_cells == 0) {
    throw std::runtime_error("no map to draw on");
  }
  const OccupancyGrid& grid = *picture.grid;
  const int scale = std::clamp(1600 / static_cast<int>(grid.width_cells), 1, 8);
  const int width = static_cast<int>(grid.width_cells) * scale;
  const int height = static_cast<int>(grid.height_cells) * scale;
  cv::Mat image(height, width, CV_8UC3);
  for (std::uint32_t r = 0; r < grid.height_cells; ++r) {
    for (std::uint32_t c = 0; c < grid.width_cells; ++c) {
      const std::uint8_t cell = grid.cells[r * grid.width_cells + c];
      const cv::Scalar colour = cell == OccupancyGrid::kUnknown   ? cv::Scalar(170, 170, 170)
                                : cell >= OccupancyGrid::kBlocked ? cv::Scalar(60, 60, 60)
                                                                  : cv::Scalar(255, 255, 255);
      cv::Scalar shown = colour;
      if (picture.reference != nullptr) {
        const WorldGrid truth(*picture.reference);
        const double x = grid.origin_x_m + (c + 0.5) * grid.resolution_m;
        const double z = grid.origin_z_m + (r + 0.5) * grid.resolution_m;
        const bool truly_blocked = truth.blocked(truth.column(x), truth.row(z));
        const bool built_blocked = cell == OccupancyGrid::kBlocked;
        if (truly_blocked && !built_blocked) shown = cv::Scalar(200, 180, 255);  // missed: pink
        if (!truly_blocked && built_blocked) shown = cv::Scalar(0, 120, 255);    // false: orange
      }
      const int top = height - static_cast<int>(r + 1) * scale;  // +z up
      cv::rectangle(image, cv::Rect(static_cast<int>(c) * scale, top, scale, scale), shown,
                    cv::FILLED);
    }
  }
  auto pixel = [&](Point p) {
    return cv::Point(
        static_cast<int>(std::lround((p.x_m - grid.origin_x_m) / grid.resolution_m * scale)),
        height -
            static_cast<int>(std::lround((p.z_m - grid.origin_z_m) / grid.resolution_m * scale)));
  };
  auto polyline = [&](std::span<const Point> points, const cv::Scalar& colour, int thickness) {
    std::vector<cv::Point> run;
    auto flush = [&] {
      if (run.size() >= 2) cv::polylines(image, run, false, colour, thickness, cv::LINE_AA);
      run.clear();
    };
    for (const Point& p : points) {
      if (std::isnan(p.x_m)) {
        flush();
      } else {
        run.push_back(pixel(p));
      }
    }
    flush();
  };
  polyline(picture.planned, cv::Scalar(220, 120, 30), 3);  // OpenCV colours are BGR
  polyline(picture.truth, cv::Scalar(40, 160, 40), 2);
  polyline(picture.estimate, cv::Scalar(30, 30, 220), 1);
  for (std::size_t k = 0; k < picture.goals.size(); ++k) {
    const cv::Point at = pixel({picture.goals[k].x_m, picture.goals[k].z_m});
    cv::circle(image, at, 3 * scale, cv::Scalar(0, 140, 255), 2, cv::LINE_AA);
    cv::putText(image, std::to_string(k + 1), at + cv::Point(4 * scale, -2 * scale),
                cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 100, 200), 2, cv::LINE_AA);
  }
  for (const Point& p : picture.collisions)
    cv::drawMarker(image, pixel(p), cv::Scalar(0, 0, 255), cv::MARKER_TILTED_CROSS, 6 * scale, 2);
  const std::pair<const char*, cv::Scalar> legend[] = {{"planned", cv::Scalar(220, 120, 30)},
                                                       {"true", cv::Scalar(40, 160, 40)},
                                                       {"estimated", cv::Scalar(30, 30, 220)},
                                                       {"goals", cv::Scalar(0, 140, 255)}};
  std::vector<std::pair<const char*, cv::Scalar>> entries(std::begin(legend), std::end(legend));
  if (picture.reference != nullptr) {
    entries.push_back({"obstacle missed", cv::Scalar(200, 180, 255)});
    entries.push_back({"false obstacle", cv::Scalar(0, 120, 255)});
  }
  int y = 24;
  for (const auto& [label, colour] : entries) {
    cv::line(image, {12, y - 5}, {42, y - 5}, colour, 3);
    cv::putText(image, label, {50, y}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
    y += 22;
  }
  if (!cv::imwrite(file.string(), image)) {
    throw std::runtime_error(fmt::format("{}: cannot write the picture", file.string()));
  }
}

}  // namespace omniflow::mission
