#include "map_file.hpp"

#include "omniflow/drivers/yaml_file.hpp"

#include <array>
#include <cmath>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>
#include <opencv2/imgcodecs.hpp>

namespace omniflow::mapping {
using drivers::fail_at;
using drivers::read_key;

OccupancyGrid load_map(const std::filesystem::path& yaml_path) {
  const YAML::Node root = drivers::load_yaml_file(yaml_path, "map description");
  if (!root.IsMap()) fail_at(yaml_path, root, "a map description is a YAML mapping");
  const auto image_name = read_key<std::string>(yaml_path, root, "image");
  const auto resolution = read_key<double>(yaml_path, root, "resolution");
  if (!(resolution > 0.0) || !std::isfinite(resolution)) {
    fail_at(yaml_path, root["resolution"], "resolution must be a positive number of metres");
  }
  const YAML::Node origin = root["origin"];
  if (!origin || !origin.IsSequence() || origin.size() != 3) {
    fail_at(yaml_path, origin ? origin : root, "origin must be [x, z, yaw]");
  }
  std::array<double, 3> pose{};
  for (std::size_t i = 0; i < 3; ++i) {
    try {
      pose[i] = origin[i].as<double>();
    } catch (const YAML::Exception&) {
      fail_at(yaml_path, origin[i], "origin must hold three numbers");
    }
  }
  const double origin_x = pose[0];
  const double origin_z = pose[1];
  if (pose[2] != 0.0) {
    fail_at(yaml_path, origin[2], "a rotated map origin (yaw != 0) is not supported");
  }
  const bool negate = read_key<int>(yaml_path, root, "negate", 0) != 0;
  const auto occupied = read_key<double>(yaml_path, root, "occupied_thresh", 0.65);
  const auto free = read_key<double>(yaml_path, root, "free_thresh", 0.196);
  if (!(free >= 0.0 && free <= occupied && occupied <= 1.0)) {
    fail_at(yaml_path, root, "need 0 <= free_thresh <= occupied_thresh <= 1");
  }
  const std::filesystem::path image_path = yaml_path.parent_path() / image_name;
  if (!std::filesystem::exists(image_path)) {
    fail_at(yaml_path, root["image"], fmt::format("image '{}' not found", image_path.string()));
  }
  const cv::Mat image = cv::imread(image_path.string(), cv::IMREAD_GRAYSCALE);
  if (image.empty()) {
    fail_at(
        yaml_path, root["image"],
        fmt::format("image '{}' could not be decoded (PGM or PNG expected)", image_path.string()));
  }
  OccupancyGrid grid;
  grid.header.frame = Frame::kWorld;
  grid.width_cells = static_cast<std::uint32_t>(image.cols);
  grid.height_cells = static_cast<std::uint32_t>(image.rows);
  grid.resolution_m = resolution;
  grid.origin_x_m = origin_x;
  grid.origin_z_m = origin_z;
  grid.cells.resize(static_cast<std::size_t>(image.cols) * static_cast<std::size_t>(image.rows));
  for (int row = 0; row < image.rows; ++row) {
    const std::uint8_t* pixels = image.ptr<std::uint8_t>(image.rows - 1 - row);
    for (int column = 0; column < image.cols; ++column) {
      const double value = pixels[column] / 255.0;
      const double p = negate ? value : 1.0 - value;
      grid.cells[static_cast<std::size_t>(row) * grid.width_cells +
                 static_cast<std::size_t>(column)] = p > occupied ? OccupancyGrid::kBlocked
                                                     : p < free   ? OccupancyGrid::kFree
                                                                  : OccupancyGrid::kUnknown;
    }
  }
  return grid;
}

}  // namespace omniflow::mapping
