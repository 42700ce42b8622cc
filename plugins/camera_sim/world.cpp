#include "world.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "map_file.hpp"
#include "omniflow/drivers/yaml_file.hpp"

namespace omniflow::camera_sim {
namespace fs = std::filesystem;
using drivers::fail_at;
using drivers::read_key;

namespace {

constexpr int kTextureLog2 = 8;
constexpr int kTextureSize = 1 << kTextureLog2;

/// Periodic value noise: random lattice values, smoothstep-interpolated, wrapping at `period`.
class PeriodicNoise final {
 public:
  PeriodicNoise(int period, std::mt19937& random)
      : period_(period), values_(static_cast<std::size_t>(period * period)) {
    std::uniform_real_distribution<float> uniform(-1.0F, 1.0F);
    for (float& v : values_)
      v = uniform(random);
  }
  /// u, v in [0, 1): one period across the tile.
  float at(float u, float v) const {
    const float x = u * static_cast<float>(period_), y = v * static_cast<float>(period_);
    const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
    const float fx = smooth(x - static_cast<float>(x0)), fy = smooth(y - static_cast<float>(y0));
    auto value = [&](int i, int j) {
      return values_[static_cast<std::size_t>(((j % period_ + period_) % period_) * period_ +
                                              (i % period_ + period_) % period_)];
    };
    const float top = value(x0, y0) + fx * (value(x0 + 1, y0) - value(x0, y0));
    const float bottom = value(x0, y0 + 1) + fx * (value(x0 + 1, y0 + 1) - value(x0, y0 + 1));
    return top + fy * (bottom - top);
  }

 private:
  static float smooth(float t) { return t * t * (3.0F - 2.0F * t); }
  int period_;
  std::vector<float> values_;
};

/// Fractal sum of periodic noise, roughly in [-1, 1].
float fractal(const std::vector<PeriodicNoise>& octaves, float u, float v) {
  // Persistence 0.6 rather than 0.5: more fine detail, which gives direct VO gradients to use.
  float sum = 0.0F, amplitude = 0.5F;
  for (const auto& octave : octaves) {
    sum += amplitude * octave.at(u, v);
    amplitude *= 0.6F;
  }
  return sum;
}

std::vector<PeriodicNoise> make_octaves(std::mt19937& random, int first_period, int count) {
  std::vector<PeriodicNoise> octaves;
  for (int o = 0; o < count; ++o)
    octaves.emplace_back(first_period << o, random);
  return octaves;
}

cv::Mat procedural(const fs::path& file, const YAML::Node& node, const std::string& kind) {
  const double mean = read_key<double>(file, node, "mean", 120.0);
  const double contrast = read_key<double>(file, node, "contrast", 50.0);
  std::mt19937 random(read_key<unsigned>(file, node, "seed", 1U));
  cv::Mat tile(kTextureSize, kTextureSize, CV_32FC1);
  const auto noise = make_octaves(random, 8, 5);
  auto at = [&](int r, int c) -> float& { return tile.at<float>(r, c); };
  const float n = static_cast<float>(kTextureSize);
  if (kind == "flat") {
    tile.setTo(cv::Scalar(mean));
  } else if (kind == "noise") {
    for (int r = 0; r < kTextureSize; ++r)
      for (int c = 0; c < kTextureSize; ++c)
        at(r, c) = static_cast<float>(
            mean + contrast * fractal(noise, static_cast<float>(c) / n, static_cast<float>(r) / n));
  } else if (kind == "bricks") {
    // 4 bricks a row, 10 rows a tile, every other row shifted by half a brick; dark mortar.
    std::uniform_real_distribution<float> shade(-1.0F, 1.0F);
    std::vector<float> brick_shade(64);
    for (float& s : brick_shade)
      s = shade(random);
    for (int r = 0; r < kTextureSize; ++r) {
      const int row = r * 10 / kTextureSize;
      for (int c = 0; c < kTextureSize; ++c) {
        const int shifted = c + (row % 2) * kTextureSize / 8;
        const int column = (shifted * 4 / kTextureSize) % 4;
        const bool mortar =
            (r * 10) % kTextureSize < 10 * 3 || (shifted * 4) % kTextureSize < 4 * 3;
        const float detail = fractal(noise, static_cast<float>(c) / n, static_cast<float>(r) / n);
        at(r, c) =
            mortar ? static_cast<float>(mean - contrast) + 10.0F * detail
                   : static_cast<float>(
                         mean +
                         0.5 * contrast * brick_shade[static_cast<std::size_t>(row * 4 + column)] +
                         0.4 * contrast * detail);
      }
    }
  } else if (kind == "rack") {
    // Dark uprights at the tile's sides, orange-grey beams every third of it, boxes of random
    // shade between them, with noise: what a pallet rack looks like from an aisle.
    std::uniform_real_distribution<float> shade(-1.0F, 1.0F);
    for (int r = 0; r < kTextureSize; ++r) {
      for (int c = 0; c < kTextureSize; ++c) {
        const float u = static_cast<float>(c) / n, v = static_cast<float>(r) / n;
        const float detail = fractal(noise, u, v);
        const bool upright = u < 0.04F || u > 0.96F;
        const bool beam = std::fmod(v, 1.0F / 3.0F) < 0.035F;
        float value;
        if (upright) {
          value = static_cast<float>(mean - contrast) + 8.0F * detail;
        } else if (beam) {
          value = static_cast<float>(mean + 0.6 * contrast) + 8.0F * detail;
        } else {
          // Two boxes a bay, per shelf; a thin gap between them.
          const int shelf = static_cast<int>(v * 3.0F), box = u < 0.5F ? 0 : 1;
          const float local_u = std::fmod(u, 0.5F);
          const float gap = local_u < 0.03F || local_u > 0.47F || std::fmod(v, 1.0F / 3.0F) > 0.30F
                                ? -0.8F
                                : 0.0F;
          std::mt19937 box_random(static_cast<unsigned>(shelf * 2 + box + 17));
          value = static_cast<float>(mean + contrast * (0.6 * shade(box_random) + gap) +
                                     0.5 * contrast * detail);
        }
        at(r, c) = value;
      }
    }
  } else {
    fail_at(file, node["procedural"],
            fmt::format("unknown procedural texture '{}' (flat, noise, bricks or rack)", kind));
  }
  return tile;
}

Texture make_texture(const fs::path& file, const std::string& name, const YAML::Node& node) {
  if (!node.IsMap()) fail_at(file, node, fmt::format("texture '{}' must be a mapping", name));
  cv::Mat tile;
  if (node["image"]) {
    const fs::path image = file.parent_path() / read_key<std::string>(file, node, "image");
    std::error_code error;
    if (!fs::is_regular_file(image, error)) {
      fail_at(file, node["image"], fmt::format("texture image {} does not exist", image.string()));
    }
    const cv::Mat grey = cv::imread(image.string(), cv::IMREAD_GRAYSCALE);
    if (grey.empty())
      fail_at(file, node["image"],
              fmt::format("{} is not an image OpenCV can read", image.string()));
    cv::Mat resized;
    cv::resize(grey, resized, cv::Size(kTextureSize, kTextureSize), 0, 0,
               grey.cols >= kTextureSize ? cv::INTER_AREA : cv::INTER_CUBIC);
    resized.convertTo(tile, CV_32FC1);
  } else if (node["procedural"]) {
    tile = procedural(file, node, read_key<std::string>(file, node, "procedural"));
  } else {
    fail_at(file, node, fmt::format("texture '{}' needs 'image' or 'procedural'", name));
  }
  const double size_m = read_key<double>(file, node, "size_m", 2.0);
  if (!(size_m > 0.0) || !std::isfinite(size_m))
    fail_at(file, node["size_m"], "size_m must be positive");
  Texture texture;
  texture.name = name;
  texture.size_log2 = kTextureLog2;
  texture.texels_per_metre = kTextureSize / size_m;
  cv::min(cv::max(tile, 0.0), 255.0, tile);
  // Mip chain by 2x2 box averages (the tile wraps, so no border rule is needed).
  for (int size = kTextureSize; size >= 1; size /= 2) {
    texture.levels.emplace_back(tile.begin<float>(), tile.end<float>());
    if (size == 1) break;
    cv::Mat half(size / 2, size / 2, CV_32FC1);
    for (int r = 0; r < size / 2; ++r)
      for (int c = 0; c < size / 2; ++c)
        half.at<float>(r, c) =
            0.25F * (tile.at<float>(2 * r, 2 * c) + tile.at<float>(2 * r + 1, 2 * c) +
                     tile.at<float>(2 * r, 2 * c + 1) + tile.at<float>(2 * r + 1, 2 * c + 1));
    tile = half;
  }
  return texture;
}

}  // namespace

World load_world(const fs::path& file) {
  const YAML::Node root = drivers::load_yaml_file(file, "world");
  if (!root.IsMap()) fail_at(file, root, "a world file is a YAML mapping");
  World world;
  const fs::path map_file = file.parent_path() / read_key<std::string>(file, root, "map");
  try {
    world.grid = mapping::load_map(map_file);
  } catch (const std::runtime_error& e) {
    fail_at(file, root["map"], fmt::format("its map does not load: {}", e.what()));
  }
  world.ceiling_height_m = read_key<double>(file, root, "ceiling_height_m");
  if (!(world.ceiling_height_m > 0.0) || world.ceiling_height_m > 100.0) {
    fail_at(file, root["ceiling_height_m"], "ceiling_height_m must be in (0, 100] m");
  }

  const YAML::Node textures = root["textures"];
  if (!textures || !textures.IsMap() || textures.size() == 0) {
    fail_at(file, textures ? textures : root, "'textures' must map names to textures");
  }
  std::map<std::string, std::uint16_t> index;
  for (const auto& entry : textures) {
    const auto name = entry.first.as<std::string>();
    index[name] = static_cast<std::uint16_t>(world.textures.size());
    world.textures.push_back(make_texture(file, name, entry.second));
  }
  auto texture_of = [&](const YAML::Node& parent, const char* key) {
    const auto name = read_key<std::string>(file, parent, key);
    const auto it = index.find(name);
    if (it == index.end()) fail_at(file, parent[key], fmt::format("no texture named '{}'", name));
    return it->second;
  };
  world.floor_texture = texture_of(root, "floor_texture");
  world.ceiling_texture = texture_of(root, "ceiling_texture");
  const YAML::Node obstacle = root["obstacle"];
  if (!obstacle || !obstacle.IsMap())
    fail_at(file, root, "missing 'obstacle: {height_m, texture}'");
  const auto obstacle_height = read_key<double>(file, obstacle, "height_m");
  const auto obstacle_texture = texture_of(obstacle, "texture");
  world.outside_texture =
      root["outside_texture"] ? texture_of(root, "outside_texture") : obstacle_texture;

  struct Region {
    double x0, x1, z0, z1, height;
    std::uint16_t texture;
  };
  std::vector<Region> regions;
  auto check_height = [&](const YAML::Node& node, double height) {
    if (!(height > 0.0) || height > world.ceiling_height_m) {
      fail_at(file, node,
              fmt::format("height_m must be in (0, ceiling_height_m = {}] m, got {}",
                          world.ceiling_height_m, height));
    }
  };
  check_height(obstacle["height_m"], obstacle_height);
  if (const YAML::Node list = root["regions"]) {
    if (!list.IsSequence()) fail_at(file, list, "'regions' must be a list");
    for (const auto& node : list) {
      const auto x = read_key<std::vector<double>>(file, node, "x_m");
      const auto z = read_key<std::vector<double>>(file, node, "z_m");
      if (x.size() != 2 || z.size() != 2 || !(x[0] < x[1]) || !(z[0] < z[1])) {
        fail_at(file, node, "a region's x_m and z_m are [min, max] with min < max");
      }
      const auto height = read_key<double>(file, node, "height_m");
      check_height(node["height_m"], height);
      regions.push_back({x[0], x[1], z[0], z[1], height, texture_of(node, "texture")});
    }
  }
  const auto& g = world.grid;
  world.cell_height_m.assign(g.cells.size(), 0.0F);
  world.cell_texture.assign(g.cells.size(), world.floor_texture);
  for (std::uint32_t r = 0; r < g.height_cells; ++r) {
    for (std::uint32_t c = 0; c < g.width_cells; ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * g.width_cells + c;
      if (g.cells[i] == OccupancyGrid::kFree) continue;
      const double x = g.origin_x_m + (c + 0.5) * g.resolution_m;
      const double z = g.origin_z_m + (r + 0.5) * g.resolution_m;
      double height = obstacle_height;
      std::uint16_t texture = obstacle_texture;
      for (const Region& region : regions) {
        if (x >= region.x0 && x < region.x1 && z >= region.z0 && z < region.z1) {
          height = region.height;
          texture = region.texture;
          break;
        }
      }
      world.cell_height_m[i] = static_cast<float>(height);
      world.cell_texture[i] = texture;
    }
  }
  return world;
}

}  // namespace omniflow::camera_sim
