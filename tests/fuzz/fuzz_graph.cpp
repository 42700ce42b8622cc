// Fuzz target: the graph file parser and checker (`omniflow check`) against the real plugins'
// descriptors, so port types, parameters, cycles and groups are all checked. Any input must give
// diagnostics or a graph, never a crash, a hang or a leak.
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "omniflow/diagnostics.hpp"
#include "omniflow/graph.hpp"
#include "omniflow/plugin_registry.hpp"

namespace {
omniflow::PluginRegistry& registry() {
  // The plugins of the normal build (scripts/fuzz points here); their descriptors are static
  // data, so which compiler built them does not matter.
  static omniflow::PluginRegistry plugins = [] {
    const char* dir = std::getenv("OMNIFLOW_PLUGIN_PATH");
    return omniflow::PluginRegistry::discover({dir != nullptr ? dir : OMNIFLOW_FUZZ_PLUGIN_DIR});
  }();
  return plugins;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  omniflow::Diagnostics diagnostics;
  // In graphs/, so relative `{file: ...}` parameters of the seed graphs resolve as they do there.
  auto spec = omniflow::parse_graph_text(
      text, std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs" / "fuzzed.yaml", diagnostics);
  if (spec) {
    omniflow::apply_override(*spec, "scheduler.duration_s=1", diagnostics);
    // As load_graph does: a graph comes out only when nothing at all was wrong.
    auto graph = omniflow::resolve_graph(*spec, registry(), diagnostics);
    if (graph && !diagnostics.has_errors()) (void)omniflow::to_dot(*graph);
  }
  std::ostringstream out;
  diagnostics.print(out);
  return 0;
}
