// The omniflow command as a user runs it: exit codes, output, and clean stops on signals.
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include <fmt/format.h>
#include <catch2/catch.hpp>

#include "graph_harness.hpp"

extern char** environ;

using omniflow::testing::run_cli;
using omniflow::testing::run_cli_as;
using omniflow::testing::write_graph;

namespace {
const std::string kGraph = R"(scheduler: {base_rate_hz: 1000, duration_s: 0.5, seed: 1}
nodes:
  - {name: src, plugin: signal_generator, rate_hz: 1000, deadline_s: 0, params: {waveform: noise}}
  - {name: lpf, plugin: low_pass_filter, trigger: input, params: {cutoff_hz: 4}}
connections: ["src.value -> lpf.input"]
)";
}  // namespace

TEST_CASE("version") {
  std::string out;
  CHECK(run_cli("version", out) == 0);
  CHECK_THAT(out, Catch::StartsWith("omniflow 0.1.0 (plugin ABI " +
                                    std::to_string(omniflow::kPluginAbiVersion) + ")"));
}

TEST_CASE("usage errors exit 2") {
  std::string out;
  CHECK(run_cli("frobnicate", out) == 2);
  CHECK(run_cli("", out) == 2);
  CHECK(run_cli("run", out) == 2);
  // An unknown command is named as such, with or without --help.
  CHECK(run_cli("simulate", out) == 2);
  CHECK_THAT(out, Catch::Contains("unknown command 'simulate' (commands: run,"));
  CHECK(run_cli("simulate --help", out) == 2);
  CHECK_THAT(out, Catch::Contains("unknown command 'simulate'"));
  // A command group without its subcommand.
  CHECK(run_cli("monitor", out) == 2);
}

TEST_CASE("check: 0 for a good graph, 3 with file:line:column errors for a bad one") {
  std::string out;
  const auto good = write_graph(kGraph);
  CHECK(run_cli("check " + good.string(), out) == 0);
  CHECK_THAT(out, Catch::Contains("ok: 2 nodes, 1 connections"));
  std::string bad_text = kGraph;
  bad_text.replace(bad_text.find("cutoff_hz: 4"), 12, "cutof_hz: 4");
  const auto bad = write_graph(bad_text);
  CHECK(run_cli("check " + bad.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains(bad.string() + ":4:67: error: unknown parameter 'cutof_hz'"));
  CHECK_THAT(out, Catch::Contains("missing required parameter 'cutoff_hz' (double, Hz)"));
  CHECK_THAT(out, Catch::Contains("2 errors"));
  CHECK(run_cli("check /nonexistent/graph.yaml", out) == 3);
  CHECK_THAT(out, Catch::Contains("/nonexistent/graph.yaml: error: no such graph file"));
}

TEST_CASE("check: a value that only the node can judge is refused too, at the node's line") {
  // The controller's speed against what its wheels allow: no declaration can say it, configure
  // does, and check runs configure (nothing starts).
  const std::filesystem::path graph =
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim.yaml";
  std::ifstream file(graph);
  int line = 0, controller_line = 0;
  for (std::string text; std::getline(file, text);) {
    ++line;
    if (text.find("- name: controller") != std::string::npos) controller_line = line;
  }
  REQUIRE(controller_line > 0);
  std::string out;
  CHECK(run_cli("check " + graph.string() + " --set controller.speed_m_per_s=5", out) == 3);
  CHECK_THAT(out, Catch::Contains(fmt::format("warehouse_sim.yaml:{}:", controller_line)));
  CHECK_THAT(out, Catch::Contains("node 'controller' (omni_controller): configure failed: "
                                  "speed_m_per_s = 5 m/s is more than the wheels can give"));
  CHECK(run_cli("check " + graph.string() + " --set controller.speed_m_per_s=1.15", out) == 0);
}

TEST_CASE("plugins lists ports, types, parameters, units and defaults") {
  std::string out;
  CHECK(run_cli("plugins", out) == 0);
  CHECK_THAT(out, Catch::Contains("signal_generator 1.0.0"));
  CHECK_THAT(out, Catch::Contains("omniflow.Scalar"));
  CHECK_THAT(out, Catch::Contains("frequency_hz"));
  CHECK_THAT(out, Catch::Contains("Hz"));
  CHECK_THAT(out, Catch::Contains("default 1.0"));
  CHECK_THAT(out, Catch::Contains("cutoff_hz          double  Hz       REQUIRED"));
  CHECK_THAT(out, Catch::Contains("counter_source"));  // from OMNIFLOW_PLUGIN_PATH
}

TEST_CASE("graph --dot prints the wired graph") {
  std::string out;
  CHECK(run_cli("graph --dot " + write_graph(kGraph).string(), out) == 0);
  CHECK_THAT(out, Catch::StartsWith("digraph omniflow {"));
  CHECK_THAT(out,
             Catch::Contains("\"src\" -> \"lpf\" [label=\"value -> input\\nomniflow.Scalar\"]"));
}

TEST_CASE("run: --digest is the same for any --threads, and --set changes it") {
  const auto graph = write_graph(kGraph).string();
  std::string one;
  std::string two;
  std::string changed;
  CHECK(run_cli("run -q --digest --threads 1 " + graph, one) == 0);
  CHECK(run_cli("run -q --digest --threads 2 " + graph, two) == 0);
  CHECK(run_cli("run -q --digest --set lpf.cutoff_hz=5 " + graph, changed) == 0);
  auto digest_of = [](const std::string& out) {
    const auto at = out.find("\nall ");
    REQUIRE(at != std::string::npos);
    return out.substr(at, out.find('\n', at + 1) - at);
  };
  CHECK(digest_of(one) == digest_of(two));
  CHECK(digest_of(one) != digest_of(changed));
  CHECK_THAT(one, Catch::Contains("completed after 0.500 s of logical time"));
}

TEST_CASE("run: a failing node gives exit 1 and says which, a bad --set gives 3") {
  std::string out;
  const auto graph = write_graph(
      "nodes:\n  - {name: crashy, plugin: counter_source, rate_hz: 100, params: {throw_at: 5}}\n");
  CHECK(run_cli("run -q " + graph.string(), out) == 1);
  CHECK_THAT(out, Catch::Contains("error: node 'crashy' failed: threw: thrown on request"));
  CHECK(run_cli("run -q --set crashy.nope=1 " + graph.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("unknown parameter 'nope'"));
}

namespace {
/// Starts `omniflow ARGS` with the fixture plugins on the path and returns its pid.
pid_t spawn_cli(std::vector<std::string> args) {
  const std::string cli = omniflow::testing::cli_path().string();
  args.insert(args.begin(), cli);
  std::vector<char*> argv;
  for (auto& a : args)
    argv.push_back(a.data());
  argv.push_back(nullptr);
  std::string plugin_env =
      "OMNIFLOW_PLUGIN_PATH=" + omniflow::testing::fixture_plugin_dir().string();
  std::vector<char*> env{plugin_env.data()};
  for (char** e = environ; *e != nullptr; ++e)
    env.push_back(*e);
  env.push_back(nullptr);
  pid_t pid = 0;
  REQUIRE(posix_spawn(&pid, cli.c_str(), nullptr, nullptr, argv.data(), env.data()) == 0);
  return pid;
}

/// Waits (up to a minute, however loaded the machine) for a node's marker file to appear.
void wait_for(const std::filesystem::path& marker) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!std::filesystem::exists(marker) && std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  REQUIRE(std::filesystem::exists(marker));
}
}  // namespace

TEST_CASE("SIGTERM and SIGINT stop a run cleanly: every stop() runs, exit 0") {
  for (int signal_number : {SIGTERM, SIGINT}) {
    const auto dir = omniflow::testing::make_temp_dir("signal");
    const auto started = dir / "started";
    const auto marker = dir / "stopped";
    const auto graph = write_graph(
        "scheduler: {duration_s: 0}\nnodes:\n  - {name: src, plugin: counter_source, rate_hz: "
        "1000, params: {start_marker: " +
        started.string() + ", stop_marker: " + marker.string() + "}}\n");
    const pid_t pid = spawn_cli({"run", "-q", graph.string()});
    wait_for(started);  // signal once the run has begun
    REQUIRE(kill(pid, signal_number) == 0);
    int status = 0;
    REQUIRE(waitpid(pid, &status, 0) == pid);
    INFO("signal " << signal_number);
    REQUIRE(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
    CHECK(std::filesystem::exists(marker));
  }
}

TEST_CASE("a signal during start-up stops cleanly too, with a complete log") {
  // The node's configure() takes 2 s after it writes its marker; the signal comes inside it.
  for (int signal_number : {SIGTERM, SIGINT}) {
    const auto dir = omniflow::testing::make_temp_dir("signal-start");
    const auto configuring = dir / "configuring";
    const auto log = dir / "run.mcap";
    const auto graph = write_graph(
        "scheduler: {duration_s: 0}\nnodes:\n  - {name: src, plugin: counter_source, rate_hz: "
        "1000, params: {configure_marker: " +
        configuring.string() + ", configure_s: 2}}\n");
    // As a script's background job: SIGINT ignored on entry (inherited through exec), which
    // the run must not keep.
    signal(SIGINT, SIG_IGN);
    const pid_t pid = spawn_cli({"run", "-q", graph.string(), "--record", log.string()});
    signal(SIGINT, SIG_DFL);
    wait_for(configuring);
    REQUIRE(kill(pid, signal_number) == 0);
    int status = 0;
    REQUIRE(waitpid(pid, &status, 0) == pid);
    INFO("signal " << signal_number);
    REQUIRE(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
    std::string out;
    CHECK(run_cli("log info " + log.string(), out) == 0);  // complete: header to footer
    CHECK_THAT(out, Catch::Contains("src.count"));
  }
}

TEST_CASE("realtime mode without privileges says so loudly and still runs") {
  if (geteuid() != 0 || std::system("command -v setpriv > /dev/null") != 0) {
    WARN("needs root and setpriv to drop privileges; skipped");
    return;
  }
  const auto graph = write_graph(
      "scheduler: {mode: realtime, duration_s: 0.2}\n"
      "nodes:\n  - {name: src, plugin: counter_source, rate_hz: 100}\n");
  std::filesystem::permissions(graph.parent_path(), std::filesystem::perms::all,
                               std::filesystem::perm_options::add);
  std::string out;
  const std::string as_nobody = "--reuid=nobody --regid=nogroup --clear-groups";
  // A checkout under a private directory (mktemp -d is 0700) hides the build from nobody.
  if (run_cli_as(as_nobody, "plugins", out) != 0 ||
      out.find("counter_source") == std::string::npos) {
    WARN("user nobody cannot reach this build's plugins here; skipped: " << out);
    return;
  }
  const int code = run_cli_as(as_nobody, "run -q " + graph.string(), out);
  CHECK(code == 0);
  CHECK_THAT(out, Catch::Contains("WARNING: SCHED_FIFO priority 80 refused"));
  CHECK_THAT(out, Catch::Contains("completed after 0.200 s"));
}

TEST_CASE("a graph that is a directory, a FIFO, binary or unreadable: each is said, none blocks") {
  std::string out;
  const auto dir = omniflow::testing::make_temp_dir("odd-graphs");
  CHECK(run_cli("check " + dir.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("is a directory, not a graph file"));
  // A device is on every machine; a FIFO needs a file system that can hold one, which some CI
  // sandboxes' temporary directories cannot (mkfifo fails there with EPERM or ENOTSUP).
  CHECK(run_cli("check /dev/null", out) == 3);
  CHECK_THAT(out, Catch::Contains("is not a regular file (a FIFO or a device?)"));
  std::filesystem::path fifo;
  for (const auto& place :
       {dir, std::filesystem::path("/dev/shm"), std::filesystem::path("/run")}) {
    const auto candidate = place / fmt::format("omniflow-graph-{}.fifo", getpid());
    if (mkfifo(candidate.c_str(), 0644) == 0) {
      fifo = candidate;
      break;
    }
    WARN("mkfifo " << candidate << ": " << std::strerror(errno));
  }
  if (!fifo.empty()) {
    CHECK(run_cli("check " + fifo.string(), out) == 3);  // returns: it does not wait for a writer
    CHECK_THAT(out, Catch::Contains("is not a regular file (a FIFO or a device?)"));
    std::filesystem::remove(fifo);
  }
  const auto binary = dir / "binary.yaml";
  std::ofstream(binary) << std::string("nodes: []\n\0\x01", 13);
  CHECK(run_cli("check " + binary.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("binary.yaml:2:1: error: the graph file holds a NUL byte"));
  // CR-only line ends: yaml-cpp would read one long line and complain about its structure.
  const auto classic_mac = dir / "classic-mac.yaml";
  std::ofstream(classic_mac) << "omniflow: 1\rnodes: []\r";
  CHECK(run_cli("check " + classic_mac.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("classic-mac.yaml:1:12: error: the graph file ends a line with "
                                  "a lone carriage return (CR-only line ends"));
  // CR LF is fine: an empty graph, valid.
  const auto windows = dir / "windows.yaml";
  std::ofstream(windows) << "omniflow: 1\r\nnodes: []\r\n";
  CHECK(run_cli("check " + windows.string(), out) == 0);
  CHECK_THAT(out, !Catch::Contains("carriage return"));
  // Nesting past what the parser can recurse: refused by depth, with where it got too deep.
  const auto deep = dir / "deep.yaml";
  std::ofstream(deep) << "omniflow: 1\nnodes: " << std::string(5000, '[') << std::string(5000, ']')
                      << "\n";
  CHECK(run_cli("check " + deep.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("deep.yaml:2:72: error: the graph file nests '[' and '{' more "
                                  "than 64 levels deep"));
  // A ',' where yaml-cpp 0.7.0 would loop allocating until memory runs out (found by fuzzing).
  const auto comma = dir / "comma.yaml";
  std::ofstream(comma) << "  nodes: []\n , x\n";
  CHECK(run_cli("check " + comma.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("comma.yaml:2:2: error: the graph file holds more than one "
                                  "YAML document"));
  // The same as the first token after comment lines.
  std::ofstream(comma) << "# a graph\n# [draft\n, x\n";
  CHECK(run_cli("check " + comma.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("comma.yaml:3:1: error: the graph file holds more than one"));
  // And after a block list at the document's own indentation (the third finding).
  std::ofstream(comma) << "  - a\n  , b\n";
  CHECK(run_cli("check " + comma.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("comma.yaml:2:3: error: the graph file holds more than one"));
  // Aliases of aliases: 13 lines that stand for 16 million nodes (found by fuzzing: the checks
  // walked them for minutes). Refused by their expanded size, at once.
  std::string laughs = "a0: &a0 [x, x]\n";
  for (int level = 1; level <= 12; ++level) {
    const auto below = fmt::format("*a{}", level - 1);
    laughs += fmt::format("a{}: &a{} [{}, {}, {}, {}]\n", level, level, below, below, below, below);
  }
  const auto aliases = dir / "aliases.yaml";
  std::ofstream(aliases) << laughs << "nodes: []\n";
  CHECK(run_cli("check " + aliases.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("aliases.yaml:1:1: error: the graph file stands for more than "
                                  "100000 YAML nodes once its aliases"));
  // Brackets in a comment are not nesting.
  const auto commented = dir / "commented.yaml";
  std::ofstream(commented) << "omniflow: 1  # " << std::string(100, '[') << "\nnodes: []\n";
  CHECK(run_cli("check " + commented.string(), out) == 0);
  CHECK(run_cli("check " + (dir / "missing.yaml").string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("no such graph file"));
  // Unreadable: as a user without the rights (root reads everything).
  const auto locked = write_graph(kGraph);
  std::filesystem::permissions(locked, std::filesystem::perms::owner_write);
  const std::string as_nobody = "--reuid=nobody --regid=nogroup --clear-groups";
  std::filesystem::permissions(locked.parent_path(), std::filesystem::perms::all,
                               std::filesystem::perm_options::add);
  // A checkout under a private directory (mktemp -d is 0700) hides the CLI from nobody.
  if (geteuid() == 0 && std::system("command -v setpriv > /dev/null") == 0 &&
      run_cli_as(as_nobody, "version", out) == 0) {
    CHECK(run_cli_as(as_nobody, "check " + locked.string(), out) == 3);
    CHECK_THAT(out, Catch::Contains("cannot be read: permission denied"));
  } else {
    WARN("needs root, setpriv and a build that user nobody can run; the unreadable case skipped");
  }
}

TEST_CASE("path and directory parameters: a directory for a file, or a file for a directory") {
  std::string out;
  const auto dir = omniflow::testing::make_temp_dir("path-params");
  const auto graph =
      write_graph(fmt::format(R"(nodes:
  - {{name: map, plugin: map_server, rate_hz: 1, params: {{map: "{}"}}}}
  - {{name: seq, plugin: camera_sequence, rate_hz: 1000,
     params: {{path: "{}", calibration: "{}/config/cameras/sim.yaml"}}}}
)",
                              dir.string(), (dir / "x.txt").string(), OMNIFLOW_SOURCE_DIR));
  std::ofstream(dir / "x.txt") << "x";
  CHECK(run_cli("check " + graph.string(), out) == 3);
  CHECK_THAT(out, Catch::Contains("is a directory; this parameter names a file"));
  CHECK_THAT(out, Catch::Contains("x.txt' is not a directory"));
}
