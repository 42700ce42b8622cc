#include "graph_harness.hpp"

#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string_view>

#include <fmt/format.h>

namespace omniflow::testing {

std::filesystem::path fixture_plugin_dir() {
  return OMNIFLOW_TEST_PLUGIN_DIR;
}

std::filesystem::path cli_path() {
  return OMNIFLOW_CLI;
}

namespace {
/// The directory that holds every temp directory of this process, removed with everything in it
/// when the process exits: a test binary makes hundreds of them a run, and /tmp is not ours to
/// fill. OMNIFLOW_KEEP_TEST_FILES=1 keeps it, for a look at what a failing test wrote.
class TempRoot final {
 public:
  TempRoot()
      : path_(std::filesystem::temp_directory_path() / fmt::format("omniflow-test-{}", getpid())) {
    std::filesystem::create_directories(path_);
  }
  TempRoot(const TempRoot&) = delete;
  TempRoot& operator=(const TempRoot&) = delete;
  ~TempRoot() {
    const char* keep = std::getenv("OMNIFLOW_KEEP_TEST_FILES");
    if (keep != nullptr && std::string_view(keep) == "1") return;
    std::error_code ignored;  // A destructor at exit has no one to report to.
    std::filesystem::remove_all(path_, ignored);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};
}  // namespace

std::filesystem::path make_temp_dir(const std::string& label) {
  static const TempRoot root;
  static std::atomic<int> counter{0};
  auto dir = root.path() / fmt::format("{}-{}", label, counter++);
  std::filesystem::create_directories(dir);
  return dir;
}

std::filesystem::path write_graph(const std::string& yaml, const std::string& label) {
  const auto path = make_temp_dir(label) / "graph.yaml";
  std::ofstream(path) << yaml;
  return path;
}

namespace {
struct Loaded {
  std::optional<ResolvedGraph> graph;
  std::string diagnostics;
};

Loaded load_file(const std::filesystem::path& file, const std::vector<std::string>& overrides) {
  Diagnostics diagnostics;
  Loaded loaded;
  auto spec = parse_graph_file(file, diagnostics);
  if (spec) {
    for (const auto& assignment : overrides)
      apply_override(*spec, assignment, diagnostics);
    spec->plugin_path.push_back(fixture_plugin_dir());
    auto registry = PluginRegistry::discover(plugin_search_path(spec->plugin_path));
    loaded.graph = resolve_graph(*spec, registry, diagnostics);
    if (diagnostics.has_errors()) loaded.graph.reset();
  }
  std::ostringstream text;
  for (const auto& d : diagnostics.all()) {
    if (d.severity == Severity::kError) text << to_string(d) << '\n';
  }
  loaded.diagnostics = text.str();
  return loaded;
}

Loaded load(const std::string& yaml, const std::vector<std::string>& overrides) {
  return load_file(write_graph(yaml), overrides);
}

class Capture final : public MessageObserver {
 public:
  Capture(const ResolvedGraph& graph, RunOutcome& outcome)
      : graph_(graph), outcome_(outcome), digest_(graph) {}
  void on_publish(int channel, std::int64_t time_ns, const void* message) override {
    digest_.on_publish(channel, time_ns, message);
    keep(channel, message, outcome_.paths);
    keep(channel, message, outcome_.poses);
    keep(channel, message, outcome_.wheel_commands);
    keep(channel, message, outcome_.wheel_speeds);
    keep(channel, message, outcome_.filter_states);
    keep(channel, message, outcome_.tracking);
    keep(channel, message, outcome_.images);
    keep(channel, message, outcome_.poses3);
    keep(channel, message, outcome_.vo_status);
    keep(channel, message, outcome_.grids);
    keep(channel, message, outcome_.point_sets);
    keep(channel, message, outcome_.can_frames);
    keep(channel, message, outcome_.drive_status);
    if (graph_.channels[static_cast<std::size_t>(channel)].type->name == Scalar::kTypeName) {
      const auto& scalar = *static_cast<const Scalar*>(message);
      outcome_.scalars[graph_.channel_name(channel)].push_back(
          {time_ns, scalar.header.stamp_ns, scalar.header.sequence_number, scalar.value});
    }
  }
  template <class T>
  void keep(int channel, const void* message, std::map<std::string, std::vector<T>>& into) {
    if (graph_.channels[static_cast<std::size_t>(channel)].type->name == T::kTypeName) {
      into[graph_.channel_name(channel)].push_back(*static_cast<const T*>(message));
    }
  }
  void finish() {
    for (std::size_t c = 0; c < graph_.channels.size(); ++c) {
      outcome_.digests[graph_.channel_name(static_cast<int>(c))] =
          digest_.channel_digest(static_cast<int>(c));
    }
    outcome_.combined_digest = digest_.combined();
  }

 private:
  const ResolvedGraph& graph_;
  RunOutcome& outcome_;
  StreamDigest digest_;
};
}  // namespace

namespace {
RunOutcome run_loaded(Loaded loaded) {
  RunOutcome outcome;
  if (!loaded.graph) {
    outcome.error = loaded.diagnostics.empty() ? "graph did not load" : loaded.diagnostics;
    return outcome;
  }
  outcome.scheduler = std::make_unique<Scheduler>(std::move(*loaded.graph));
  Capture capture(outcome.scheduler->graph(), outcome);
  outcome.scheduler->set_observer(&capture);
  if (Status s = outcome.scheduler->configure(); !s.is_ok()) {
    outcome.error = s.message();
    return outcome;
  }
  if (Status s = outcome.scheduler->start(); !s.is_ok()) {
    outcome.error = s.message();
    return outcome;
  }
  outcome.reason = outcome.scheduler->run();
  if (Status s = outcome.scheduler->stop(); !s.is_ok()) outcome.error = s.message();
  outcome.scheduler->set_observer(nullptr);
  capture.finish();
  return outcome;
}
}  // namespace

RunOutcome run_graph(const std::string& yaml, const std::vector<std::string>& overrides) {
  return run_loaded(load(yaml, overrides));
}

RunOutcome run_graph_file(const std::filesystem::path& file,
                          const std::vector<std::string>& overrides) {
  return run_loaded(load_file(file, overrides));
}

std::optional<ResolvedGraph> resolve_file(const std::filesystem::path& file, std::string& errors,
                                          const std::vector<std::string>& overrides) {
  Loaded loaded = load_file(file, overrides);
  errors = loaded.diagnostics;
  return std::move(loaded.graph);
}

std::optional<ResolvedGraph> resolve(const std::string& yaml, std::string& errors,
                                     const std::vector<std::string>& overrides) {
  Loaded loaded = load(yaml, overrides);
  errors = loaded.diagnostics;
  return std::move(loaded.graph);
}

std::string check_graph(const std::string& yaml, const std::vector<std::string>& overrides) {
  return load(yaml, overrides).diagnostics;
}

namespace {
int run_command(const std::string& command, std::string& output) {
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return -1;
  std::array<char, 4096> buffer{};
  output.clear();
  while (std::fgets(buffer.data(), buffer.size(), pipe) != nullptr)
    output += buffer.data();
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}
}  // namespace

int run_cli(const std::string& arguments, std::string& output) {
  return run_command(fmt::format("OMNIFLOW_PLUGIN_PATH={} {} {} 2>&1",
                                 fixture_plugin_dir().string(), OMNIFLOW_CLI, arguments),
                     output);
}

int run_cli_as(const std::string& setpriv_arguments, const std::string& arguments,
               std::string& output) {
  return run_command(
      fmt::format("OMNIFLOW_PLUGIN_PATH={} setpriv {} {} {} 2>&1", fixture_plugin_dir().string(),
                  setpriv_arguments, OMNIFLOW_CLI, arguments),
      output);
}

int run_cli_after(const std::string& shell_commands, const std::string& arguments,
                  std::string& output) {
  return run_command(fmt::format("{}; OMNIFLOW_PLUGIN_PATH={} {} {} 2>&1", shell_commands,
                                 fixture_plugin_dir().string(), OMNIFLOW_CLI, arguments),
                     output);
}

}  // namespace omniflow::testing
