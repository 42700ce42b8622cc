#include "mission_report.hpp"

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

std::vector<Goal> load_goals(const std::filesystem::path& file) {
  auto where = [&](const YAML::Node& node) {
    const YAML::Mark mark = node.Mark();
    return mark.line >= 0 ? fmt::format("{}:{}:{}", file.string(), mark.line + 1, mark.column + 1)
                          : file.string();
  };
  YAML::Node root;
  try {
    root = YAML::LoadFile(file.string());
  } catch (const YAML::BadFile&) {
    throw std::runtime_error(fmt::format("{}: cannot open the goal list", file.string()));
  } catch (const YAML::ParserException& e) {
    throw std::runtime_error(
        fmt::format("{}:{}:{}: {}", file.string(), e.mark.line + 1, e.mark.column + 1, e.msg));
  }
  const YAML::Node goals = root.IsMap() ? root["goals"] : YAML::Node();
  if (!goals || !goals.IsSequence() || goals.size() == 0) {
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
      const int top = height - static_cast<int>(r + 1) * scale;  // +z up
      cv::rectangle(image, cv::Rect(static_cast<int>(c) * scale, top, scale, scale), colour,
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
  int y = 24;
  for (const auto& [label, colour] : legend) {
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
