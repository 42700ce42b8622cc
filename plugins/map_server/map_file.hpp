// Occupancy maps on disk in the ROS map_server format: a YAML description next to a PGM or PNG
// image. Robotics tools read and write it, so maps drawn or recorded elsewhere load here as
// they are.
#pragma once

#include <filesystem>
#include <string>

#include "omniflow/messages.hpp"

namespace omniflow::mapping {

/// Loads `yaml_path`:
///
///     image: warehouse.pgm        # relative to the YAML file
///     resolution: 0.1             # metres per pixel
///     origin: [-1.0, -2.0, 0.0]   # world (x, z, yaw) of the lower-left pixel; yaw must be 0
///     negate: 0                   # 1: white is occupied
///     occupied_thresh: 0.65       # p > this: blocked
///     free_thresh: 0.196          # p < this: free; otherwise unknown
///
/// with p = (255 - v) / 255 for a pixel value v (or v / 255 when negated). The image's top row
/// is the largest z, so rows are flipped into the grid (row 0 at origin z).
/// Throws std::runtime_error naming the file, the line where the YAML has one, and the cause.
OccupancyGrid load_map(const std::filesystem::path& yaml_path);

}  // namespace omniflow::mapping
