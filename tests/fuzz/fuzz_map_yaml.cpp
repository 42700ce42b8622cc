// Fuzz target: map_server's map description loader (the ROS map_server YAML), with a small
// valid image next to it. Any text must load a map or throw std::runtime_error naming the file.
#include <cstdint>
#include <stdexcept>

#include "common.hpp"
#include "map_file.hpp"

namespace {
/// A 4x3 binary PGM under the names the seeds use.
void write_images() {
  static const bool done = [] {
    const std::string pgm = std::string("P5\n4 3\n255\n") + std::string(12, '\xfe');
    const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(pgm.data()),
                                              pgm.size());
    omniflow::fuzz::write_input("warehouse.pgm", bytes);
    omniflow::fuzz::write_input("map.pgm", bytes);
    return true;
  }();
  (void)done;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  write_images();
  const auto file = omniflow::fuzz::write_input("map.yaml", {data, size});
  try {
    const auto grid = omniflow::mapping::load_map(file);
    if (grid.cells.size() != std::size_t{grid.width_cells} * grid.height_cells) __builtin_trap();
  } catch (const std::runtime_error&) {
  }
  return 0;
}
