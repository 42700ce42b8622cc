// Map files: the ROS map_server format loads with rows flipped and thresholds applied, the
// shipped warehouse map loads, and every broken description names its file, line and cause.
#include <fstream>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "map_file.hpp"

namespace {
using omniflow::OccupancyGrid;

std::filesystem::path write_map(const std::string& yaml, bool with_image = true) {
  const auto dir = omniflow::testing::make_temp_dir("map");
  if (with_image) {
    // 3 x 2 pixels; top row: black, grey, white; bottom row: white, white, black.
    std::ofstream image(dir / "tiny.pgm", std::ios::binary);
    image << "P5\n3 2\n255\n";
    const unsigned char pixels[] = {0, 128, 254, 254, 254, 0};
    image.write(reinterpret_cast<const char*>(pixels), sizeof pixels);
  }
  std::ofstream(dir / "tiny.yaml") << yaml;
  return dir / "tiny.yaml";
}
const char* kGood =
    "image: tiny.pgm\nresolution: 0.05\norigin: [1.0, -2.0, 0.0]\n"
    "occupied_thresh: 0.65\nfree_thresh: 0.196\n";
}  // namespace

TEST_CASE("a map loads bottom row first, with occupied, free and unknown cells") {
  const OccupancyGrid grid = omniflow::mapping::load_map(write_map(kGood));
  CHECK(grid.width_cells == 3);
  CHECK(grid.height_cells == 2);
  CHECK(grid.resolution_m == 0.05);
  CHECK(grid.origin_x_m == 1.0);
  CHECK(grid.origin_z_m == -2.0);
  // Row 0 (z = origin) is the image's bottom row.
  CHECK(grid.cells == std::vector<std::uint8_t>{OccupancyGrid::kFree, OccupancyGrid::kFree,
                                                OccupancyGrid::kBlocked, OccupancyGrid::kBlocked,
                                                OccupancyGrid::kUnknown, OccupancyGrid::kFree});
}

TEST_CASE("negate swaps black and white") {
  const OccupancyGrid grid =
      omniflow::mapping::load_map(write_map(std::string(kGood) + "negate: 1\n"));
  CHECK(grid.cells[0] == OccupancyGrid::kBlocked);
  CHECK(grid.cells[2] == OccupancyGrid::kFree);
}

TEST_CASE("the shipped warehouse map loads: 30 m x 20 m, walled") {
  const OccupancyGrid grid = omniflow::mapping::load_map(
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "config/maps/warehouse.yaml");
  CHECK(grid.width_cells == 300);
  CHECK(grid.height_cells == 200);
  CHECK(grid.resolution_m == 0.1);
  CHECK(grid.cells[0] == OccupancyGrid::kBlocked);              // corner wall
  CHECK(grid.cells[15 * 300 + 20] == OccupancyGrid::kFree);     // the start, (2.0, 1.5)
  CHECK(grid.cells[35 * 300 + 50] == OccupancyGrid::kBlocked);  // a rack at (5.0, 3.5)
}

TEST_CASE("broken map descriptions give the file, line and cause") {
  using Catch::Contains;
  auto error = [](const std::string& yaml, bool with_image = true) {
    const auto path = write_map(yaml, with_image);
    try {
      omniflow::mapping::load_map(path);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  CHECK_THAT(error("resolution: 0.05\norigin: [0, 0, 0]\n"), Contains("missing key 'image'"));
  CHECK_THAT(error("image: tiny.pgm\nresolution: -1\norigin: [0, 0, 0]\n"),
             Contains("tiny.yaml:2:13: resolution must be a positive number"));
  CHECK_THAT(error("image: tiny.pgm\nresolution: 0.1\norigin: [0, 0]\n"),
             Contains("tiny.yaml:3:9: origin must be [x, z, yaw]"));
  CHECK_THAT(error("image: tiny.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\n"),
             Contains("tiny.yaml:3:16: a rotated map origin"));
  CHECK_THAT(error("image: tiny.pgm\nresolution: 0.1\norigin: [0, zero, 0]\n"),
             Contains("tiny.yaml:3:13: origin must hold three numbers"));
  CHECK_THAT(error(kGood, false), Contains("tiny.yaml:1:8: image '"));
  CHECK_THAT(error(kGood, false), Contains("not found"));
  CHECK_THAT(error("image: [unclosed\n"), Contains("tiny.yaml:2:1:"));
  CHECK_THAT(error("image: tiny.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: 0.9\n"),
             Contains("need 0 <= free_thresh <= occupied_thresh"));
  CHECK_THAT(error("- a list\n"), Contains("a map description is a YAML mapping"));
  CHECK_THAT(omniflow::testing::check_graph(R"(
nodes:
  - {name: map, plugin: map_server, rate_hz: 1, params: {map: /no/such/map.yaml}}
)"),
             Contains("/no/such/map.yaml"));
}
