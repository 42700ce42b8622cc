// Malformed graphs: each must give its own clear message at the right file:line:column.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"

namespace {

// Line numbers below refer to this text.
const std::string kBase = R"(scheduler:
  base_rate_hz: 1000
  duration_s: 1
nodes:
  - name: src
    plugin: signal_generator
    rate_hz: 100
  - name: lpf
    plugin: low_pass_filter
    trigger: input
    params:
      cutoff_hz: 5
connections:
  - src.value -> lpf.input
)";

struct Case {
  const char* what;
  std::string from;  ///< Text in kBase to replace ("" appends `to` to the end).
  std::string to;
  std::string message;
  int line;
  int column;
};

std::string apply(const Case& c) {
  std::string yaml = kBase;
  if (c.from.empty()) return yaml + c.to;
  const auto at = yaml.find(c.from);
  REQUIRE(at != std::string::npos);
  yaml.replace(at, c.from.size(), c.to);
  return yaml;
}

/// True when one line of `output` has the location and contains the message.
bool has_error(const std::string& output, const Case& c) {
  const std::string where = fmt::format(":{}:{}: error: ", c.line, c.column);
  std::size_t start = 0;
  while (start < output.size()) {
    const auto end = output.find('\n', start);
    const std::string line = output.substr(start, end - start);
    if (line.find(where) != std::string::npos && line.find(c.message) != std::string::npos)
      return true;
    start = end == std::string::npos ? output.size() : end + 1;
  }
  return false;
}

}  // namespace

TEST_CASE("the base graph is valid") {
  CHECK(omniflow::testing::check_graph(kBase).empty());
}

TEST_CASE("malformed graphs are reported with location and cause") {
  const std::string config = std::string(OMNIFLOW_SOURCE_DIR) + "/config/robot.yaml";
  const std::vector<Case> cases = {
      {"YAML syntax", "    plugin: signal_generator\n", "   plugin: [signal_generator\n",
       "invalid YAML", 6, 4},
      {"format version", "", "omniflow: 2\n", "graph format version 2 is not supported", 15, 11},
      {"unknown top-level key", "connections:", "conections:",
       "unknown key 'conections' in the graph file, did you mean 'connections'?", 13, 1},
      {"unknown scheduler key", "  duration_s: 1", "  duration: 1",
       "unknown key 'duration' in scheduler, did you mean 'duration_s'?", 3, 3},
      {"bad scheduler mode", "  duration_s: 1", "  mode: fast",
       "scheduler mode 'fast' is not 'simulated' or 'realtime'", 3, 9},
      {"threads out of range", "  duration_s: 1", "  threads: 0",
       "threads must be within [1, 64], got 0", 3, 12},
      {"bad control CPU", "  duration_s: 1", "  control_cpu: -2",
       "control_cpu must be -1 (not pinned) or a CPU number, got -2", 3, 16},
      {"threads not a number", "  duration_s: 1", "  threads: two",
       "'threads' expects a thread count, got 'two'", 3, 12},
      {"base period not whole ns", "base_rate_hz: 1000", "base_rate_hz: 3000",
       "is not a whole number of nanoseconds", 2, 17},
      {"node without name", "  - name: lpf\n", "  - nme: lpf\n",
       "unknown key 'nme' in node, did you mean 'name'?", 8, 5},
      {"node without name (2)", "  - name: lpf\n", "  - nme: lpf\n", "node has no 'name'", 8, 5},
      {"node without plugin", "    plugin: low_pass_filter\n", "", "node 'lpf' has no 'plugin'", 8,
       5},
      {"duplicate node", "name: lpf", "name: src", "duplicate node 'src' (first defined at line 5)",
       8, 11},
      {"invalid node name", "name: lpf", "name: low-pass", "node name 'low-pass' must be letters",
       8, 11},
      {"unknown node key", "    rate_hz: 100\n", "    rate: 100\n",
       "unknown key 'rate' in node, did you mean 'rate_hz'?", 7, 5},
      {"unknown plugin", "plugin: signal_generator", "plugin: signal_generatr",
       "unknown plugin 'signal_generatr' for node 'src', did you mean 'signal_generator'? "
       "(available: ",
       6, 13},
      {"unknown parameter", "    rate_hz: 100\n", "    rate_hz: 100\n    params: {amplitdue: 2}\n",
       "unknown parameter 'amplitdue' for node 'src' (plugin signal_generator), did you mean "
       "'amplitude'?",
       8, 14},
      {"missing required parameter", "    params:\n      cutoff_hz: 5\n", "",
       "node 'lpf' is missing required parameter 'cutoff_hz' (double, Hz)", 8, 11},
      {"wrong parameter type", "cutoff_hz: 5", "cutoff_hz: fast",
       "parameter 'cutoff_hz' of node 'lpf' expects a number, got 'fast'", 12, 18},
      {"parameter out of range", "    rate_hz: 100\n",
       "    rate_hz: 100\n    params: {amplitude: -1}\n",
       "parameter 'amplitude' of node 'src' = -1 is out of range [0, 1e+308]", 8, 25},
      {"parameter not a choice", "    rate_hz: 100\n",
       "    rate_hz: 100\n    params: {waveform: sawtooth}\n",
       "parameter 'waveform' of node 'src' = 'sawtooth' is not one of sine|square|noise", 8, 24},
      {"parameter not a scalar", "cutoff_hz: 5", "cutoff_hz: [1, 2]",
       "parameter 'cutoff_hz' of node 'lpf' expects a single double value", 12, 18},
      {"integer parameter given a fraction", "    plugin: signal_generator\n    rate_hz: 100\n",
       "    plugin: synthetic_camera\n    rate_hz: 100\n    params: {width_px: 1.5}\n",
       "parameter 'width_px' of node 'src' expects an integer, got '1.5'", 8, 24},
      {"parameter file missing", "cutoff_hz: 5", "cutoff_hz: {file: no_such.yaml, key: a}",
       "no_such.yaml' not found", 12, 25},
      {"parameter file key missing", "cutoff_hz: 5",
       "cutoff_hz: {file: " + config + ", key: wheel.diameter_m}",
       "key 'wheel.diameter_m' not found in '" + config + "'", 12,
       32 + static_cast<int>(config.size())},
      {"parameter from file has wrong type", "cutoff_hz: 5",
       "cutoff_hz: {file: " + config + ", key: robot.name}",
       "parameter 'cutoff_hz' of node 'lpf' expects a number, got 'tomr-prototype'", 4, 9},
      {"both rate and trigger", "    trigger: input\n", "    trigger: input\n    rate_hz: 10\n",
       "node 'lpf' has both rate_hz and trigger", 10, 14},
      {"neither rate nor trigger", "    rate_hz: 100\n", "",
       "node 'src' needs rate_hz or a trigger input", 5, 11},
      {"rate does not divide base rate", "    rate_hz: 100\n", "    rate_hz: 300\n",
       "rate_hz 300 of node 'src' does not divide the base rate 1000 Hz", 7, 14},
      {"rate not positive", "    rate_hz: 100\n", "    rate_hz: 0\n",
       "rate_hz of node 'src' must be greater than 0", 7, 14},
      {"unknown trigger port", "trigger: input", "trigger: inptu",
       "trigger 'inptu' of node 'lpf' is not an input of plugin low_pass_filter, did you mean "
       "'input'?",
       10, 14},
      {"deadline longer than period", "    rate_hz: 100\n",
       "    rate_hz: 100\n    deadline_s: 0.02\n",
       "deadline_s 0.02 of node 'src' is longer than its period 0.01 s", 8, 17},
      {"deadline not whole base periods", "    rate_hz: 100\n",
       "    rate_hz: 100\n    deadline_s: 0.0005\n",
       "deadline_s 0.0005 of node 'src' is not a whole number of base periods", 8, 17},
      {"bad miss policy", "    rate_hz: 100\n", "    rate_hz: 100\n    on_miss: ignore\n",
       "on_miss 'ignore' is not skip, hold or stop", 8, 14},
      {"connection without arrow", "src.value -> lpf.input", "src.value lpf.input",
       "connection 'src.value lpf.input' must read 'from_node.port -> to_node.port'", 14, 5},
      {"connection end not node.port", "src.value -> lpf.input", "src -> lpf.input",
       "'src' is not of the form node.port", 14, 5},
      {"connection to unknown node", "src.value -> lpf.input", "srd.value -> lpf.input",
       "connection names unknown node 'srd', did you mean 'src'?", 14, 5},
      {"unknown output port", "src.value -> lpf.input", "src.valeu -> lpf.input",
       "node 'src' (plugin signal_generator) has no output port 'valeu', did you mean 'value'? "
       "(outputs: value)",
       14, 5},
      {"connection in the wrong direction", "src.value -> lpf.input", "lpf.input -> lpf.input",
       "'lpf.input' is an input, but a connection goes from an output to an input", 14, 5},
      {"port type mismatch (2)", "src.value -> lpf.input", "cam.image -> lpf.input",
       "port type mismatch: cam.image is omniflow.Image, lpf.input expects omniflow.Scalar", 15, 5},
      {"input connected twice", "  - src.value -> lpf.input\n",
       "  - src.value -> lpf.input\n  - lpf.output -> lpf.input\n",
       "input lpf.input is already connected (from src.value at line 14)", 15, 5},
      {"unconnected required input", "  - src.value -> lpf.input\n", "  []\n",
       "required input 'input' of node 'lpf' (omniflow.Scalar) is not connected", 8, 11},
      {"cycle without a delay", "    rate_hz: 100\n  - name: lpf",
       "    rate_hz: 100\n  - {name: a, plugin: scalar_probe, rate_hz: 100, deadline_s: 0}\n  - "
       "{name: b, plugin: scalar_probe, rate_hz: 100, deadline_s: 0}\n  - name: lpf",
       "cycle without a delay: a -> b -> a", 17, 5},
      // The dds: section (docs/dds.md). Appended after line 14, so it starts at line 15.
      {"dds: unknown key", "", "dds:\n  domain: 3\n",
       "unknown key 'domain' in dds, did you mean 'domain_id'?", 16, 3},
      {"dds: domain out of range", "", "dds:\n  domain_id: 300\n",
       "domain_id must be within [0, 232], got 300", 16, 14},
      {"dds: bad namespace", "", "dds:\n  namespace: /robot1\n",
       "namespace '/robot1' is not a ROS 2 name", 16, 14},
      {"dds: channel not in the graph", "",
       "dds:\n  publish:\n    - {channel: src.valu, topic: v}\n",
       "dds publishes 'src.valu', which is not a channel of this graph, did you mean 'src.value'?",
       17, 17},
      {"dds: no ROS 2 twin", "",
       "dds:\n  publish:\n    - {channel: src.value, topic: v, profile: ros2}\n",
       "'src.value' carries omniflow.Scalar, which has no ROS 2 twin: publish it with profile: "
       "omniflow",
       17, 47},
      {"dds: bad topic name", "", "dds:\n  publish:\n    - {channel: src.value, topic: 9v}\n",
       "topic '9v' is not a relative ROS 2 name", 17, 35},
      {"dds: a topic twice", "",
       "dds:\n  publish:\n    - {channel: src.value, topic: v}\n    - {channel: lpf.output, "
       "topic: v}\n",
       "topic 'rt/v' is published twice (also at line 17)", 18, 36},
      {"dds: health topic taken", "",
       "dds:\n  publish:\n    - {channel: src.value, topic: health}\n",
       "topic 'rt/health' is published twice", 17, 35},
      {"dds: publisher health topic taken", "",
       "dds:\n  publish:\n    - {channel: src.value, topic: dds_health}\n",
       "topic 'rt/dds_health' is published twice", 17, 35},
      {"dds: publisher spin out of range", "", "dds:\n  publisher_spin_s: 2\n",
       "publisher_spin_s must be within [0, 1]", 16, 21},
      {"dds: transient local over best effort", "",
       "dds:\n  publish:\n    - {channel: src.value, topic: v, reliability: best_effort, "
       "durability: transient_local}\n",
       "durability transient_local needs reliability reliable", 17, 7},
      {"dds: unknown profile", "",
       "dds:\n  publish:\n    - {channel: src.value, topic: v, profile: ros}\n",
       "profile 'ros' is not ros2 or omniflow", 17, 47},
      {"dds: publish entry without a topic", "", "dds:\n  publish:\n    - {channel: src.value}\n",
       "dds publish entry has no 'topic'", 17, 7},
      {"dds: depth out of range", "",
       "dds:\n  publish:\n    - {channel: src.value, topic: v, depth: 0}\n",
       "depth must be within [1, 1000], got 0", 17, 45},
  };
  for (const auto& c : cases) {
    std::string yaml = apply(c);
    if (std::string(c.what) == "port type mismatch (2)") {
      yaml += "";  // 'cam' is added below
      yaml.replace(yaml.find("nodes:\n"), 7,
                   "nodes:\n  - {name: cam, plugin: synthetic_camera, rate_hz: 10}\n");
    }
    if (std::string(c.what) == "cycle without a delay") {
      yaml += "  - a.seen -> b.input\n  - b.seen -> a.input\n";
    }
    const std::string output = omniflow::testing::check_graph(yaml);
    INFO("case: " << c.what << "\n--- graph:\n" << yaml << "--- check said:\n" << output);
    CHECK(has_error(output, c));
  }
  CHECK(cases.size() >= 25);
}

TEST_CASE("a cycle is accepted when it has a delay or a non-synchronous node") {
  const std::string two_probes = R"(
nodes:
  - {name: src, plugin: signal_generator, rate_hz: 100}
  - {name: a, plugin: scalar_probe, rate_hz: 100, deadline_s: 0}
  - {name: b, plugin: scalar_probe, rate_hz: 100, deadline_s: %s}
connections:
  - src.value -> a.aux
  - a.seen -> b.input
)";
  auto graph = [&](const char* deadline, const char* back_edge) {
    const auto hole = two_probes.find("%s");
    return two_probes.substr(0, hole) + deadline + two_probes.substr(hole + 2) + back_edge;
  };
  CHECK(omniflow::testing::check_graph(graph("0", "  - {from: b.seen, to: a.input, delay: true}\n"))
            .empty());
  CHECK(omniflow::testing::check_graph(graph("0.01", "  - b.seen -> a.input\n")).empty());
  CHECK_THAT(omniflow::testing::check_graph(graph("0", "  - b.seen -> a.input\n")),
             Catch::Contains("cycle without a delay: a -> b -> a"));
}

TEST_CASE("every error is listed, not only the first") {
  std::string yaml = kBase;
  yaml.replace(yaml.find("    rate_hz: 100"), 16, "    rate_hz: 300");
  yaml.replace(yaml.find("cutoff_hz: 5"), 12, "cutoff_hz: x");
  yaml += "  - src.value -> nobody.input\n";
  const std::string output = omniflow::testing::check_graph(yaml);
  CHECK_THAT(output, Catch::Contains("does not divide the base rate"));
  CHECK_THAT(output, Catch::Contains("expects a number, got 'x'"));
  CHECK_THAT(output, Catch::Contains("unknown node 'nobody'"));
}

TEST_CASE("a parameter can come from a file under config/") {
  const std::string config = std::string(OMNIFLOW_SOURCE_DIR) + "/config/robot.yaml";
  std::string yaml = kBase;
  yaml.replace(yaml.find("cutoff_hz: 5"), 12,
               "cutoff_hz: {file: " + config + ", key: wheel.radius_m}");
  CHECK(omniflow::testing::check_graph(yaml).empty());
}

TEST_CASE("command-line overrides are checked like the file") {
  CHECK(omniflow::testing::check_graph(kBase, {"lpf.cutoff_hz=7"}).empty());
  CHECK_THAT(omniflow::testing::check_graph(kBase, {"srx.amplitude=2"}),
             Catch::Contains("<command line>: error: --set srx.amplitude=2: no node named 'srx', "
                             "did you mean 'src'?"));
  CHECK_THAT(omniflow::testing::check_graph(kBase, {"lpf.cutoff_hz=fast"}),
             Catch::Contains("expects a number, got 'fast'"));
  CHECK_THAT(omniflow::testing::check_graph(kBase, {"scheduler.threads=0"}),
             Catch::Contains("threads must be within [1, 64], got 0"));
  CHECK_THAT(omniflow::testing::check_graph(kBase, {"lpf"}),
             Catch::Contains("must read node.param=value"));
}

namespace {

/// Same-instant edges of a random graph of synchronous probes, and the graph file for it.
struct RandomGraph {
  int nodes = 0;
  std::vector<std::pair<int, int>> edges;  ///< from -> to, without delay.
  std::string yaml;
};

RandomGraph random_probe_graph(std::mt19937& random) {
  RandomGraph graph;
  graph.nodes = std::uniform_int_distribution<int>(1, 9)(random);
  graph.yaml = "nodes:\n  - {name: src, plugin: signal_generator, rate_hz: 100}\n";
  // Names out of index order, so that an order by name and one by index disagree.
  auto name = [](int i) { return fmt::format("n{}", (i * 7) % 10); };
  for (int i = 0; i < graph.nodes; ++i) {
    graph.yaml += fmt::format(
        "  - {{name: {}, plugin: scalar_probe, rate_hz: 100, deadline_s: 0}}\n", name(i));
  }
  graph.yaml += "connections:\n";
  std::uniform_int_distribution<int> pick(0, graph.nodes - 1);
  std::bernoulli_distribution from_source(0.5);
  std::bernoulli_distribution delayed(0.2);
  for (int to = 0; to < graph.nodes; ++to) {
    for (const char* port : {"input", "aux"}) {
      const int from = from_source(random) ? -1 : pick(random);
      if (from < 0) {
        if (std::string(port) == "input")
          graph.yaml += fmt::format("  - src.value -> {}.input\n", name(to));
        continue;
      }
      if (delayed(random)) {
        graph.yaml += fmt::format("  - {{from: {}.seen, to: {}.{}, delay: true}}\n", name(from),
                                  name(to), port);
        continue;
      }
      graph.yaml += fmt::format("  - {}.seen -> {}.{}\n", name(from), name(to), port);
      graph.edges.emplace_back(from, to);
    }
  }
  return graph;
}

}  // namespace

TEST_CASE("the reported cycle is a real one, on random graphs, against Floyd-Warshall") {
  std::mt19937 random(20261215);
  int with_cycle = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const RandomGraph graph = random_probe_graph(random);
    // Independent finder: transitive closure; a cycle exists iff some node reaches itself.
    std::vector<std::vector<bool>> reaches(graph.nodes, std::vector<bool>(graph.nodes, false));
    for (auto [from, to] : graph.edges)
      reaches[from][to] = true;
    for (int k = 0; k < graph.nodes; ++k)
      for (int i = 0; i < graph.nodes; ++i)
        for (int j = 0; j < graph.nodes; ++j)
          if (reaches[i][k] && reaches[k][j]) reaches[i][j] = true;
    bool has_cycle = false;
    for (int i = 0; i < graph.nodes; ++i)
      has_cycle = has_cycle || reaches[i][i];

    const std::string output = omniflow::testing::check_graph(graph.yaml);
    INFO("graph:\n" << graph.yaml << "check said:\n" << output);
    const std::string marker = "cycle without a delay: ";
    const auto at = output.find(marker);
    REQUIRE((at != std::string::npos) == has_cycle);
    if (!has_cycle) {
      CHECK(output.empty());
      continue;
    }
    ++with_cycle;
    const std::string again = omniflow::testing::check_graph(graph.yaml);
    CHECK(again.substr(again.find(marker)) == output.substr(at));  // the same every time
    // Parse "nA -> nB -> ... -> nA" and check every step is a same-instant edge.
    std::vector<int> cycle;
    std::size_t cursor = at + marker.size();
    while (cursor < output.size() && output[cursor] == 'n') {
      const int digit = output[cursor + 1] - '0';
      int index = -1;
      for (int i = 0; i < graph.nodes; ++i)
        if ((i * 7) % 10 == digit) index = i;
      REQUIRE(index >= 0);
      cycle.push_back(index);
      cursor += 2;
      if (output.compare(cursor, 4, " -> ") != 0) break;
      cursor += 4;
    }
    REQUIRE(cycle.size() >= 2);
    CHECK(cycle.front() == cycle.back());
    for (std::size_t k = 0; k + 1 < cycle.size(); ++k) {
      const std::pair<int, int> step{cycle[k], cycle[k + 1]};
      CHECK(std::find(graph.edges.begin(), graph.edges.end(), step) != graph.edges.end());
      for (std::size_t other = k + 1; other + 1 < cycle.size(); ++other)
        CHECK(cycle[k] != cycle[other]);  // a simple cycle
    }
  }
  CHECK(with_cycle > 50);  // the generator does produce cycles, and not only
  CHECK(with_cycle < 350);
}

TEST_CASE("the warehouse graph without its delay names the control loop") {
  std::ifstream file(std::string(OMNIFLOW_SOURCE_DIR) + "/graphs/warehouse_sim.yaml");
  std::stringstream text;
  text << file.rdbuf();
  std::string yaml = text.str();
  // The issue's mistake: the actuation delay between controller and robot left out.
  const std::string edge = "{from: controller.command, to: robot.command, delay: true}";
  const auto delay = yaml.find(edge);
  REQUIRE(delay != std::string::npos);
  yaml.replace(delay, edge.size(), "controller.command -> robot.command");
  const std::string config_dir = std::string(OMNIFLOW_SOURCE_DIR) + "/config/";
  std::string absolute;
  for (std::size_t from = 0, at = 0; from < yaml.size(); from = at + 10) {
    at = yaml.find("../config/", from);
    absolute += yaml.substr(from, at == std::string::npos ? std::string::npos : at - from);
    if (at == std::string::npos) break;
    absolute += config_dir;
  }
  yaml = absolute;
  const auto graph = omniflow::testing::write_graph(yaml, "warehouse_no_delay");
  std::string output;
  const int code = omniflow::testing::run_cli("check " + graph.string(), output);
  INFO(output);
  CHECK(code == 3);
  CHECK_THAT(output, Catch::Contains("cycle without a delay: controller -> robot -> filter -> "
                                     "controller"));
}

TEST_CASE("time values must fit logical time: no infinite runs from a valid-looking file") {
  for (const char* duration : {".inf", "1e300", "-.inf", ".nan"}) {
    std::string yaml = kBase;
    yaml.replace(yaml.find("duration_s: 1"), 13, std::string("duration_s: ") + duration);
    INFO(duration);
    CHECK_THAT(omniflow::testing::check_graph(yaml),
               Catch::Contains(":3:15: error: duration_s must be 0 (run until stopped) or a finite "
                               "number of seconds up to 1e+09"));
  }
  CHECK_THAT(omniflow::testing::check_graph(kBase, {"scheduler.duration_s=1e300"}),
             Catch::Contains("duration_s must be 0 (run until stopped) or a finite number"));
  std::string output;
  CHECK(omniflow::testing::run_cli(
            "run " + omniflow::testing::write_graph(kBase).string() + " --duration 1e300",
            output) == 3);
  CHECK_THAT(output, Catch::Contains("duration_s must be 0 (run until stopped) or a finite"));
  std::string yaml = kBase;
  yaml.replace(yaml.find("base_rate_hz: 1000"), 18, "base_rate_hz: .inf");
  CHECK_THAT(omniflow::testing::check_graph(yaml),
             Catch::Contains("base_rate_hz must be greater than 0 and at most 1e9"));
  // A deadline or a period past the longest run (found by fuzz_graph: 1e108 s overflowed the
  // tick count) is refused as such, not converted.
  yaml = kBase;
  yaml.replace(yaml.find("trigger: input"), 14, "trigger: input\n    deadline_s: 1e108");
  CHECK_THAT(omniflow::testing::check_graph(yaml),
             Catch::Contains("deadline_s 1e+108 of node 'lpf' is longer than the longest run"));
  yaml = kBase;
  yaml.replace(yaml.find(" rate_hz: 100"), 13, " rate_hz: 1e-300");
  CHECK_THAT(omniflow::testing::check_graph(yaml),
             Catch::Contains("of node 'src' is less than once in the longest run"));
}

TEST_CASE("a key twice, or a second YAML document, is an error, not a silent merge") {
  CHECK_THAT(omniflow::testing::check_graph(
                 kBase + "nodes:\n  - {name: x, plugin: signal_generator, rate_hz: 10}\n"),
             Catch::Contains(":15:1: error: duplicate key 'nodes' (first at line 4)"));
  std::string yaml = kBase;
  yaml.replace(yaml.find("      cutoff_hz: 5\n"), 19, "      cutoff_hz: 5\n      cutoff_hz: 6\n");
  CHECK_THAT(omniflow::testing::check_graph(yaml),
             Catch::Contains(":13:7: error: duplicate key 'cutoff_hz' (first at line 12)"));
  CHECK_THAT(omniflow::testing::check_graph(kBase + "---\nnodes: []\n"),
             Catch::Contains("the graph file holds more than one YAML document; it must be one"));
}

TEST_CASE("one mistake, one message: an unknown or empty plugin does not cascade") {
  std::string yaml = kBase;
  yaml.replace(yaml.find("plugin: signal_generator"), 24, "plugin: signal_generatr");
  const std::string output = omniflow::testing::check_graph(yaml);
  CHECK_THAT(output, Catch::Contains("unknown plugin 'signal_generatr'"));
  CHECK_THAT(output, !Catch::Contains("is not connected"));
  yaml = kBase;
  yaml.replace(yaml.find("plugin: signal_generator"), 24, "plugin: ''");
  CHECK_THAT(omniflow::testing::check_graph(yaml),
             Catch::Contains(":6:13: error: node 'src' has an empty 'plugin'"));
}
