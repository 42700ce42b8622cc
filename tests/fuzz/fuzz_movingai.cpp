// Fuzz target: the MovingAI .map and .scen loaders (the planner's benchmarks and tests read the
// shared maps with them). The first byte picks the loader; any text must load or throw
// std::runtime_error naming the file and line.
#include <cstdint>
#include <stdexcept>

#include "common.hpp"
#include "grid_search.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::span<const std::uint8_t> text(data + 1, size - 1);
  try {
    if ((data[0] & 1U) == 0) {
      const auto grid =
          omniflow::planning::load_movingai_map(omniflow::fuzz::write_input("in.map", text));
      (void)grid;
    } else {
      const auto scenarios =
          omniflow::planning::load_movingai_scenarios(omniflow::fuzz::write_input("in.scen", text));
      (void)scenarios;
    }
  } catch (const std::runtime_error&) {
  }
  return 0;
}
