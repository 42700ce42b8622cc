// Every way a plugin can fail to load gives a clear error naming the file and the cause.
#include <filesystem>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/plugin_registry.hpp"

namespace {
std::filesystem::path broken(const char* kind) {
  return std::filesystem::path(OMNIFLOW_BROKEN_PLUGIN_DIR) / kind;
}
std::string load_error(const std::filesystem::path& file) {
  std::string error;
  auto plugin = omniflow::load_plugin_file(file, error);
  CHECK(plugin == nullptr);
  return error;
}
}  // namespace

TEST_CASE("a missing .so file") {
  const auto file = broken("nowhere") / "omniflow_missing.so";
  const std::string error = load_error(file);
  CHECK_THAT(error, Catch::StartsWith(file.string()));
  CHECK_THAT(error, Catch::Contains("no such plugin file"));
}

TEST_CASE("an unresolved dependency of the .so") {
  const auto file = broken("missing_dependency") / "omniflow_broken_missing_dependency.so";
  const std::string error = load_error(file);
  CHECK_THAT(error, Catch::StartsWith(file.string()));
  CHECK_THAT(error, Catch::Contains("unresolved dependency"));
  CHECK_THAT(error, Catch::Contains("libomniflow_ghost.so"));
}

TEST_CASE("an unresolved symbol in the .so") {
  const auto file = broken("unresolved_symbol") / "omniflow_broken_unresolved_symbol.so";
  const std::string error = load_error(file);
  CHECK_THAT(error, Catch::Contains("unresolved symbol"));
  CHECK_THAT(error, Catch::Contains("omniflow_symbol_that_does_not_exist"));
}

TEST_CASE("a missing entry point") {
  const auto file = broken("no_entry") / "omniflow_broken_no_entry.so";
  CHECK_THAT(load_error(file),
             Catch::Contains(file.string() + ": no entry point 'omniflow_plugin_descriptor'"));
}

TEST_CASE("an ABI mismatch") {
  const auto file = broken("bad_abi") / "omniflow_broken_bad_abi.so";
  CHECK_THAT(load_error(file),
             Catch::Contains(file.string() + ": plugin ABI version 999, this framework expects " +
                             std::to_string(omniflow::kPluginAbiVersion)));
}

TEST_CASE("a port of an unknown message type") {
  const auto file = broken("bad_port_type") / "omniflow_broken_bad_port_type.so";
  CHECK_THAT(load_error(file),
             Catch::Contains("port 'out' has unknown message type 'omniflow.NoSuchType'"));
}

TEST_CASE("two plugins with one name") {
  const auto registry = omniflow::PluginRegistry::discover({broken("twin_a"), broken("twin_b")});
  REQUIRE(registry.problems().size() == 1);
  const std::string& problem = registry.problems()[0];
  CHECK_THAT(problem, Catch::Contains("two plugins named 'twin'"));
  CHECK_THAT(problem, Catch::Contains((broken("twin_a") / "omniflow_twin.so").string()));
  CHECK_THAT(problem, Catch::Contains((broken("twin_b") / "omniflow_twin.so").string()));
  // The first one found still works; the search order decides, and it is fixed.
  CHECK(registry.find("twin") != nullptr);
}

TEST_CASE("a broken file on the search path does not hide the good ones") {
  const auto registry = omniflow::PluginRegistry::discover(
      {broken("bad_abi"), omniflow::testing::fixture_plugin_dir()});
  CHECK(registry.find("counter_source") != nullptr);
  REQUIRE(registry.problems().size() == 1);
  CHECK_THAT(registry.problems()[0], Catch::Contains("ABI version 999"));
}

TEST_CASE("a graph that names a broken plugin file says why it did not load") {
  const auto file = broken("bad_abi") / "omniflow_broken_bad_abi.so";
  const std::string output = omniflow::testing::check_graph(
      "nodes:\n  - {name: x, plugin: " + file.string() + ", rate_hz: 10}\n");
  CHECK_THAT(output,
             Catch::Contains(":2:23: error: " + file.string() + ": plugin ABI version 999"));
}

TEST_CASE("the search path: graph setting, then OMNIFLOW_PLUGIN_PATH, then build directory") {
  setenv("OMNIFLOW_PLUGIN_PATH", "/tmp/omniflow-a:/tmp/omniflow-b", 1);
  const auto path = omniflow::plugin_search_path({"/graph/dir"});
  unsetenv("OMNIFLOW_PLUGIN_PATH");
  REQUIRE(path.size() >= 4);
  CHECK(path[0] == "/graph/dir");
  CHECK(path[1] == "/tmp/omniflow-a");
  CHECK(path[2] == "/tmp/omniflow-b");
  CHECK(path[3].string().find("lib/omniflow/plugins") != std::string::npos);
}
