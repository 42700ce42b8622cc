// The warehouse as the camera sees it: the simulation's occupancy map extruded to heights, with
// floor, ceiling and textured surfaces, described by a world file in config/worlds/.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "omniflow/messages.hpp"

namespace omniflow::camera_sim {

/// A square grey tile that repeats every size_m metres, with its mip chain (level L is
/// (N >> L) texels a side) so that distant surfaces are filtered rather than aliased.
struct Texture {
  std::string name;
  int size_log2 = 8;
  double texels_per_metre = 64.0;
  std::vector<std::vector<float>> levels;  ///< Grey levels 0-255, row-major.
};

/// A world: per-cell height and texture on the map's grid, floor and ceiling.
///
///     map: ../maps/warehouse.yaml       # ROS map_server description, relative to this file
///     ceiling_height_m: 8.0             # everything is below it; walls may reach it
///     floor_texture: concrete
///     ceiling_texture: ceiling
///     obstacle: {height_m: 1.2, texture: crates}   # blocked cells outside every region
///     outside_texture: wall             # what surrounds the map (as tall as the ceiling)
///     regions:                          # the first that holds a blocked cell's centre wins
///       - {name: racks, x_m: [4, 24], z_m: [3, 14.5], height_m: 3.0, texture: rack}
///     textures:
///       concrete: {procedural: noise, size_m: 4, mean: 120, contrast: 50, seed: 1}
///       wall: {procedural: bricks, size_m: 2}
///       rack: {procedural: rack, size_m: 3}
///       flat: {procedural: flat, mean: 128}
///       crates: {image: textures/tum_keyboard.png, size_m: 1.0}   # relative to this file
///
/// Unknown map cells count as blocked: the world is closed.
struct World {
  OccupancyGrid grid;                ///< The map itself, as map_server publishes it.
  std::vector<float> cell_height_m;  ///< 0 for free cells.
  std::vector<std::uint16_t> cell_texture;
  double ceiling_height_m = 8.0;
  std::uint16_t floor_texture = 0;
  std::uint16_t ceiling_texture = 0;
  std::uint16_t outside_texture = 0;
  std::vector<Texture> textures;
};

/// Loads a world file; throws std::runtime_error naming the file, line and cause.
World load_world(const std::filesystem::path& file);

}  // namespace omniflow::camera_sim
