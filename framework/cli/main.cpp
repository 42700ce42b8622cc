// The `omniflow` command. Exit codes are documented in docs/cli.md and `omniflow --help`.
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <iostream>
#include <mutex>
#include <thread>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <CLI/CLI.hpp>

#include "eval_traj.hpp"
#include "log_commands.hpp"
#include "monitor.hpp"
#include "omniflow/dds/publisher.hpp"
#include "omniflow/graph.hpp"
#include "omniflow/recorder.hpp"
#include "omniflow/replay.hpp"
#include "omniflow/scheduler.hpp"
#include "omniflow/version.hpp"

namespace {

using namespace omniflow;

enum ExitCode : int {
  kExitOk = 0,
  kExitRunFailed = 1,
  kExitUsage = 2,
  kExitGraphInvalid = 3,
  kExitInternal = 4,
  kExitLogIncomplete = 5,
  kExitReplayDiffers = 6,
};

std::atomic<bool> g_stop_requested{false};
std::atomic<int> g_signal{0};

void on_signal(int signal_number) {
  g_signal.store(signal_number);
  g_stop_requested.store(true);
}

void install_signal_handlers() {
  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  // A second Ctrl-C takes the default action, for a node that never returns from tick().
  action.sa_flags = SA_RESETHAND;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

std::string micros(std::int64_t ns) {
  return fmt::format("{:.1f}", static_cast<double>(ns) / 1e3);
}

std::vector<std::string> collect_overrides(const std::vector<std::string>& sets,
                                           const std::optional<double>& duration,
                                           const std::optional<int>& threads,
                                           const std::string& mode) {
  std::vector<std::string> overrides = sets;
  if (duration) overrides.push_back(fmt::format("scheduler.duration_s={}", *duration));
  if (threads) overrides.push_back(fmt::format("scheduler.threads={}", *threads));
  if (!mode.empty()) overrides.push_back("scheduler.mode=" + mode);
  return overrides;
}

/// Loads and checks; prints every diagnostic to stderr.
std::optional<ResolvedGraph> load_checked(const std::string& file,
                                          const std::vector<std::string>& overrides,
                                          std::unique_ptr<PluginRegistry>& registry) {
  Diagnostics diagnostics;
  LoadedGraph loaded = load_graph(file, overrides, diagnostics);
  diagnostics.print(std::cerr);
  if (diagnostics.has_errors()) {
    fmt::print(stderr, "{}: {} error{}\n", file, diagnostics.error_count(),
               diagnostics.error_count() == 1 ? "" : "s");
  }
  registry = std::move(loaded.registry);
  return std::move(loaded.graph);
}

int command_check(const std::string& file, const std::vector<std::string>& overrides) {
  std::unique_ptr<PluginRegistry> registry;
  auto graph = load_checked(file, overrides, registry);
  if (!graph) return kExitGraphInvalid;
  // Every node configures too (nothing starts: no device opens, no thread runs), so that what
  // only a node can judge, a parameter against another one, is refused here and not at run.
  {
    Scheduler scheduler(*graph);
    if (Status status = scheduler.configure(); !status.is_ok()) {
      SourceLocation where{file, 0, 0};
      for (std::size_t i = 0; i < graph->nodes.size(); ++i) {
        if (scheduler.node_state(static_cast<int>(i)) != NodeState::kFailed) continue;
        for (const NodeSpec& spec : graph->spec.nodes) {
          if (spec.name == graph->nodes[i].name) where = spec.location;
        }
      }
      fmt::print(stderr, "{}\n{}: 1 error\n",
                 to_string(Diagnostic{Severity::kError, where, status.message()}), file);
      return kExitGraphInvalid;
    }
  }
  fmt::print("{}: ok: {} nodes, {} connections, base rate {:g} Hz, {} mode\n", file,
             graph->nodes.size(), graph->spec.connections.size(),
             graph->spec.scheduler.base_rate_hz, to_string(graph->spec.scheduler.mode));
  return kExitOk;
}

int command_graph(const std::string& file, const std::vector<std::string>& overrides) {
  std::unique_ptr<PluginRegistry> registry;
  auto graph = load_checked(file, overrides, registry);
  if (!graph) return kExitGraphInvalid;
  fmt::print("{}", to_dot(*graph));
  return kExitOk;
}

void print_plugin(const LoadedPlugin& plugin) {
  const PluginDescriptor& d = *plugin.descriptor;
  fmt::print("{} {}\n  {}\n  file: {}\n", d.name, d.version, d.description, plugin.file.string());
  for (PortDirection direction : {PortDirection::kInput, PortDirection::kOutput}) {
    fmt::print("  {}:", direction == PortDirection::kInput ? "inputs" : "outputs");
    bool any = false;
    for (std::size_t i = 0; i < d.port_count; ++i) {
      const PortDecl& port = d.ports[i];
      if (port.direction != direction) continue;
      any = true;
      fmt::print("\n    {:<18} {:<22} {}{}", port.name, port.type_name,
                 direction == PortDirection::kInput && !port.required ? "(optional) " : "",
                 port.doc);
    }
    fmt::print("{}\n", any ? "" : " none");
  }
  fmt::print("  parameters:{}\n", d.param_count == 0 ? " none" : "");
  for (std::size_t i = 0; i < d.param_count; ++i) {
    const ParamDecl& p = d.params[i];
    std::string constraint;
    if (p.type == ParamType::kInt || p.type == ParamType::kDouble) {
      if (p.min > -1e300 || p.max < 1e300)
        constraint = fmt::format(" range [{:g}, {:g}]", p.min, p.max);
    }
    if (p.choices != nullptr) constraint = fmt::format(" one of {}", p.choices);
    fmt::print("    {:<18} {:<7} {:<8} {}{}\n      {}\n", p.name, to_string(p.type),
               *p.unit ? p.unit : "-",
               p.default_value ? fmt::format("default {}", p.default_value) : "REQUIRED",
               constraint, p.doc);
  }
}

/// A Markdown table cell: pipes escaped, so "a|b" choices do not split the cell.
std::string cell(std::string_view text) {
  std::string out;
  for (char c : text) {
    if (c == '|') out += '\\';
    out += c;
  }
  return out;
}

/// The ports and parameters tables of a plugin's README, as its descriptor declares them.
void print_plugin_markdown(const LoadedPlugin& plugin) {
  const PluginDescriptor& d = *plugin.descriptor;
  fmt::print("| port | direction | type | what |\n|---|---|---|---|\n");
  for (std::size_t i = 0; i < d.port_count; ++i) {
    const PortDecl& port = d.ports[i];
    const char* direction = port.direction == PortDirection::kOutput ? "output"
                            : port.required                          ? "input, required"
                                                                     : "input, optional";
    fmt::print("| `{}` | {} | `{}` | {} |\n", port.name, direction, port.type_name, cell(port.doc));
  }
  if (d.param_count == 0) return;
  fmt::print("\n| parameter | type | unit | default | range | what |\n|---|---|---|---|---|---|\n");
  for (std::size_t i = 0; i < d.param_count; ++i) {
    const ParamDecl& p = d.params[i];
    std::string range;
    if ((p.type == ParamType::kInt || p.type == ParamType::kDouble) &&
        (p.min > -1e300 || p.max < 1e300))
      range = fmt::format("[{:g}, {:g}]", p.min, p.max);
    if (p.choices != nullptr) range = cell(p.choices);
    fmt::print(
        "| `{}` | {} | {} | {} | {} | {} |\n", p.name, to_string(p.type), *p.unit ? p.unit : "",
        p.default_value ? fmt::format("`{}`", p.default_value) : "required", range, cell(p.doc));
  }
}

int command_plugins(const std::vector<std::string>& extra_path, const std::string& markdown) {
  std::vector<std::filesystem::path> path(extra_path.begin(), extra_path.end());
  PluginRegistry registry = PluginRegistry::discover(plugin_search_path(path));
  if (!markdown.empty()) {
    const LoadedPlugin* plugin = registry.find(markdown);
    if (plugin == nullptr) {
      fmt::print(stderr, "no plugin named '{}' (omniflow plugins lists them)\n", markdown);
      return kExitUsage;
    }
    print_plugin_markdown(*plugin);
    return kExitOk;
  }
  fmt::print("search path:");
  for (const auto& dir : registry.directories())
    fmt::print(" {}", dir.string());
  fmt::print("\n\n");
  for (const auto& name : registry.names()) {
    print_plugin(*registry.find(name));
    fmt::print("\n");
  }
  for (const auto& problem : registry.problems())
    fmt::print(stderr, "warning: {}\n", problem);
  if (registry.plugins().empty()) {
    fmt::print(stderr, "no plugins found; set OMNIFLOW_PLUGIN_PATH or build the plugins\n");
  }
  return kExitOk;
}

/// Prints the one-line status while the graph runs, from its own thread, reading only atomics.
class StatusLine final {
 public:
  StatusLine(const Scheduler& scheduler, bool enabled) : scheduler_(scheduler) {
    if (!enabled) return;
    interactive_ = isatty(STDERR_FILENO) == 1;
    thread_ = std::thread([this] { loop(); });
  }
  ~StatusLine() {
    if (!thread_.joinable()) return;
    {
      std::lock_guard lock(mutex_);
      done_ = true;
    }
    wake_.notify_all();
    thread_.join();
    if (interactive_) fmt::print(stderr, "\n");
  }

 private:
  void loop() {
    const auto begin = std::chrono::steady_clock::now();
    const auto interval = interactive_ ? std::chrono::milliseconds(250) : std::chrono::seconds(5);
    std::unique_lock lock(mutex_);
    while (!wake_.wait_for(lock, interval, [this] { return done_; })) {
      const double wall =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
      const auto& graph = scheduler_.graph();
      const double logical = static_cast<double>(scheduler_.instants()) *
                             static_cast<double>(graph.base_period_ns) / 1e9;
      const double total = graph.spec.scheduler.duration_s;
      std::uint64_t ticks = 0;
      std::int64_t slowest_p99 = 0;
      std::string slowest = "-";
      for (std::size_t i = 0; i < graph.nodes.size(); ++i) {
        const NodeStatistics& stats = scheduler_.statistics(static_cast<int>(i));
        ticks += stats.ticks.load(std::memory_order_relaxed);
        if (const auto p99 = stats.execution.percentile_ns(0.99); p99 > slowest_p99) {
          slowest_p99 = p99;
          slowest = graph.nodes[i].name;
        }
      }
      const DurationHistogram& wake = scheduler_.wakeup_latency();
      const std::string line = fmt::format(
          "[omniflow] t={:.2f}{} s  x{:.1f} real time  {} node ticks  {} misses  slowest: {} "
          "p99 {} us{}",
          logical, total > 0 ? fmt::format("/{:.2f}", total) : "", wall > 0 ? logical / wall : 0.0,
          ticks, scheduler_.total_deadline_misses(), slowest, micros(slowest_p99),
          wake.count() > 0 ? fmt::format("  wake-up p99 {} us", micros(wake.percentile_ns(0.99)))
                           : "");
      if (interactive_) {
        fmt::print(stderr, "\r{:<130}", line);
      } else {
        fmt::print(stderr, "{}\n", line);
      }
      std::fflush(stderr);
    }
  }

  const Scheduler& scheduler_;
  bool interactive_ = false;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool done_ = false;
  std::thread thread_;
};

void print_report(const Scheduler& scheduler, const StreamDigest* digest) {
  const auto& graph = scheduler.graph();
  fmt::print("\n{:<20} {:<20} {:>9} {:>10} {:>10} {:>10} {:>7} {:>8}  {}\n", "node", "plugin",
             "ticks", "p50 us", "p99 us", "max us", "misses", "skipped", "state");
  for (std::size_t i = 0; i < graph.nodes.size(); ++i) {
    const int n = static_cast<int>(i);
    const NodeStatistics& s = scheduler.statistics(n);
    const NodeState state = scheduler.node_state(n);
    const char* state_name = state == NodeState::kFailed    ? "FAILED"
                             : state == NodeState::kStopped ? "stopped"
                             : state == NodeState::kRunning ? "running"
                                                            : "configured";
    fmt::print("{:<20} {:<20} {:>9} {:>10} {:>10} {:>10} {:>7} {:>8}  {}{}\n", graph.nodes[i].name,
               graph.nodes[i].plugin_name, s.ticks.load(), micros(s.execution.percentile_ns(0.5)),
               micros(s.execution.percentile_ns(0.99)), micros(s.execution.max_ns()),
               s.deadline_misses.load(), s.skipped_releases.load(), state_name,
               scheduler.node_failure(n).empty() ? "" : ": " + scheduler.node_failure(n));
  }
  const DurationHistogram& wake = scheduler.wakeup_latency();
  if (wake.count() > 0) {
    fmt::print(
        "\ncontrol loop wake-up latency: p50 {} us, p99 {} us, max {} us over {} wake-ups; "
        "{} instants started late (catch-up)\n",
        micros(wake.percentile_ns(0.5)), micros(wake.percentile_ns(0.99)), micros(wake.max_ns()),
        wake.count(), scheduler.late_instants());
  }
  if (digest != nullptr) {
    fmt::print("\n{:<36} {:>9}  {}\n", "channel", "messages", "digest");
    for (std::size_t c = 0; c < graph.channels.size(); ++c) {
      fmt::print("{:<36} {:>9}  {:016x}\n", graph.channel_name(static_cast<int>(c)),
                 digest->message_count(static_cast<int>(c)),
                 digest->channel_digest(static_cast<int>(c)));
    }
    fmt::print("{:<36} {:>9}  {:016x}\n", "all", "", digest->combined());
  }
}

/// Hands each message to every observer in turn (the digest and the recorder).
class Observers final : public MessageObserver {
 public:
  void add(MessageObserver* observer) { observers_.push_back(observer); }
  bool empty() const { return observers_.empty(); }
  void on_publish(int channel, std::int64_t time_ns, const void* message) override {
    for (MessageObserver* o : observers_)
      o->on_publish(channel, time_ns, message);
  }

 private:
  std::vector<MessageObserver*> observers_;
};

/// What reached DDS, per topic; drops and failures are said even with --quiet.
void print_dds_report(const dds::Publisher& publisher, bool quiet) {
  const auto statistics = publisher.statistics();
  if (!quiet) {
    fmt::print("\n{:<28} {:<46} {:>8} {:>8} {:>8} {:>7} {:>18}\n", "DDS topic", "type", "queued",
               "written", "dropped", "failed", "tick->write p50/99");
    for (const auto& t : statistics) {
      fmt::print("{:<28} {:<46} {:>8} {:>8} {:>8} {:>7} {:>18}\n", t.topic, t.type, t.queued,
                 t.written, t.dropped, t.failed,
                 t.written > 0 && t.handoff_p50_ns > 0
                     ? fmt::format("{:.0f}/{:.0f} us", static_cast<double>(t.handoff_p50_ns) * 1e-3,
                                   static_cast<double>(t.handoff_p99_ns) * 1e-3)
                     : std::string("-"));
    }
  }
  for (const auto& t : statistics) {
    if (t.dropped > 0) {
      fmt::print(stderr,
                 "WARNING: DDS topic {} dropped {} of {} messages: the publisher fell behind "
                 "(raise its queue_kib or lower its rate_hz)\n",
                 t.topic, t.dropped, t.dropped + t.queued);
    }
  }
  if (!publisher.first_error().empty())
    fmt::print(stderr, "WARNING: DDS: {}\n", publisher.first_error());
}

struct RecordOptions {
  std::string file;
  std::vector<std::string> channels;
  std::string compression = "zstd";
  std::size_t ring_mib = 64;
};

int command_run(const std::string& file, const std::vector<std::string>& overrides, bool quiet,
                bool show_digest, const RecordOptions& record) {
  // First of all: a Ctrl-C or SIGTERM while plugins load or nodes configure (a second for the
  // warehouse graph) must stop the run cleanly too, not kill it with an empty log.
  install_signal_handlers();
  std::unique_ptr<PluginRegistry> registry;
  auto graph = load_checked(file, overrides, registry);
  if (!graph) return kExitGraphInvalid;
  Scheduler scheduler(std::move(*graph));
  StreamDigest digest(scheduler.graph());
  Observers observers;
  if (show_digest) observers.add(&digest);
  std::unique_ptr<Recorder> recorder;
  if (!record.file.empty()) {
    try {
      Recorder::Options options;
      options.file = record.file;
      options.channels = record.channels;
      options.compression = mcap::parse_compression(record.compression);
      options.ring_bytes = record.ring_mib << 20;
      std::string joined;
      for (const auto& o : overrides)
        joined += (joined.empty() ? "" : "\n") + o;
      options.wait_when_full = scheduler.graph().spec.scheduler.mode == SchedulerMode::kSimulated;
      options.run_metadata = {{"graph", std::filesystem::absolute(file).string()},
                              {"overrides", joined}};
      recorder = std::make_unique<Recorder>(scheduler.graph(), options);
    } catch (const std::exception& e) {
      fmt::print(stderr, "error: {}\n", e.what());
      return std::string_view(e.what()).find("no such channel") != std::string_view::npos
                 ? kExitUsage
                 : kExitRunFailed;
    }
    observers.add(recorder.get());
  }
  std::unique_ptr<dds::Publisher> publisher;
  if (scheduler.graph().spec.dds.enabled) {
    try {
      publisher = std::make_unique<dds::Publisher>(scheduler.graph(), scheduler);
    } catch (const std::exception& e) {
      fmt::print(stderr, "error: DDS: {}\n", e.what());
      return kExitRunFailed;
    }
    observers.add(publisher.get());
  }
  if (!observers.empty()) scheduler.set_observer(&observers);
  if (Status status = scheduler.configure(); !status.is_ok()) {
    fmt::print(stderr, "error: {}\n", status.message());
    return kExitRunFailed;
  }
  if (Status status = scheduler.start(); !status.is_ok()) {
    fmt::print(stderr, "error: {}\n", status.message());
    return kExitRunFailed;
  }
  for (const auto& warning : scheduler.warnings()) {
    fmt::print(stderr, "WARNING: {}\n", warning);
  }
  StopReason reason;
  {
    StatusLine status_line(scheduler, !quiet);
    reason = scheduler.run(&g_stop_requested);
  }
  const Status stopped = scheduler.stop();
  if (!quiet || show_digest) print_report(scheduler, show_digest ? &digest : nullptr);
  const double logical = static_cast<double>(scheduler.instants()) *
                         static_cast<double>(scheduler.graph().base_period_ns) / 1e9;
  const int signal_number = g_signal.load();
  fmt::print(stderr, "[omniflow] {} after {:.3f} s of logical time{}\n", to_string(reason), logical,
             signal_number != 0 ? fmt::format(" (signal {})", strsignal(signal_number)) : "");
  if (reason == StopReason::kFinished)
    fmt::print(stderr, "[omniflow] {}\n", scheduler.finished_by());
  if (!stopped.is_ok()) fmt::print(stderr, "error: {}\n", stopped.message());
  bool any_failed = false;
  for (std::size_t i = 0; i < scheduler.graph().nodes.size(); ++i) {
    if (scheduler.node_state(static_cast<int>(i)) == NodeState::kFailed) {
      any_failed = true;
      fmt::print(stderr, "error: node '{}' failed: {}\n", scheduler.graph().nodes[i].name,
                 scheduler.node_failure(static_cast<int>(i)));
    }
  }
  if (publisher) {
    publisher->finish();
    print_dds_report(*publisher, quiet);
  }
  bool record_failed = false;
  if (recorder) {
    recorder->finish();
    // What reached the file, not what was handed to the recorder: on a full disk they differ.
    fmt::print(stderr, "[omniflow] recorded {} messages to {} ({:.2f} MiB)\n", recorder->written(),
               record.file, static_cast<double>(recorder->bytes_written()) / (1 << 20));
    if (recorder->oversize() > 0) {
      record_failed = true;
      fmt::print(stderr,
                 "error: the recorder dropped {} messages larger than its ring buffer: '{}' "
                 "needs {:.1f} MiB, the ring holds {} MiB; record with --record-ring-mib {} or "
                 "more, or leave the channel out (--record-channel)\n",
                 recorder->oversize(), recorder->oversize_channel(),
                 static_cast<double>(recorder->oversize_bytes()) / (1 << 20),
                 recorder->ring_bytes() >> 20, (recorder->oversize_bytes() >> 20) * 2 + 1);
    }
    if (recorder->dropped() > recorder->oversize()) {
      record_failed = true;
      fmt::print(stderr,
                 "error: the recorder dropped {} messages: its ring buffer was full (the disk "
                 "is slower than the graph)\n",
                 recorder->dropped() - recorder->oversize());
    }
    if (!recorder->error().empty()) {
      record_failed = true;
      fmt::print(stderr, "error: recording incomplete: {} ({} of {} messages reached the file)\n",
                 recorder->error(), recorder->written(), recorder->recorded());
    }
  }
  if (reason == StopReason::kNodeFailure || reason == StopReason::kDeadlineMiss || any_failed ||
      !stopped.is_ok() || record_failed) {
    return kExitRunFailed;
  }
  return kExitOk;
}

int command_replay(const std::string& log_file, std::string graph_file,
                   const std::vector<std::string>& user_overrides, bool verify) {
  std::shared_ptr<mcap::Contents> log;
  try {
    log = std::make_shared<mcap::Contents>(mcap::read(log_file));
  } catch (const std::runtime_error& e) {
    fmt::print(stderr, "error: {}\n", e.what());
    return kExitUsage;  // not a log at all, as for the log commands
  }
  for (const auto& problem : log->problems)
    fmt::print(stderr, "WARNING: {}: {}\n", log_file, problem);
  if (!log->complete) {
    fmt::print(stderr, "WARNING: {}: replaying the {} messages recovered from an incomplete log\n",
               log_file, log->messages.size());
  }
  std::vector<std::string> overrides;
  const auto run = log->metadata.find("omniflow.run");
  if (graph_file.empty()) {
    if (run == log->metadata.end() || run->second.count("graph") == 0) {
      fmt::print(stderr, "error: {}: the log does not say which graph recorded it; give --graph\n",
                 log_file);
      return kExitUsage;
    }
    graph_file = run->second.at("graph");
  }
  if (run != log->metadata.end() && run->second.count("overrides") != 0) {
    // The recording's overrides first, so the user's --set can change them.
    std::string recorded = run->second.at("overrides");
    for (std::size_t start = 0; start < recorded.size();) {
      const auto end = std::min(recorded.find('\n', start), recorded.size());
      if (end > start) overrides.push_back(recorded.substr(start, end - start));
      start = end + 1;
    }
  }
  overrides.insert(overrides.end(), user_overrides.begin(), user_overrides.end());
  std::unique_ptr<PluginRegistry> registry;
  auto graph = load_checked(graph_file, overrides, registry);
  if (!graph) return kExitGraphInvalid;
  install_signal_handlers();
  ReplayResult result;
  try {
    Replay replay(std::move(*graph), log, verify);
    result = replay.run(&g_stop_requested);
  } catch (const std::exception& e) {
    fmt::print(stderr, "error: replay of {}: {}\n", log_file, e.what());
    return kExitRunFailed;
  }
  if (!result.failures.empty() || result.reason == StopReason::kNodeFailure) {
    for (const auto& failure : result.failures)
      fmt::print(stderr, "error: replay of {}: {}\n", log_file, failure);
    fmt::print(stderr, "error: replay of {} stopped at {:.3f} s of logical time\n", log_file,
               static_cast<double>(result.logical_ns) * 1e-9);
    return kExitRunFailed;
  }
  const double logical = static_cast<double>(result.logical_ns) * 1e-9;
  fmt::print(
      "replay: {:.3f} s of logical time in {:.3f} s ({:.0f}x real time); sources from the "
      "log: {}\n",
      logical, result.wall_s, logical / std::max(result.wall_s, 1e-9),
      fmt::join(result.sources, ", "));
  if (!verify) return kExitOk;
  std::size_t identical = 0, differing = 0, unverified = 0;
  for (const auto& c : result.channels) {
    if (!c.verified) {
      ++unverified;
      continue;
    }
    if (c.differing == 0 && c.recorded == c.replayed) {
      ++identical;
      continue;
    }
    ++differing;
    fmt::print(
        "  DIFFERS  {:<28} {} of {} messages differ (replayed {}); first at {:.3f} s, "
        "message {}: {}\n",
        c.channel, c.differing + (c.recorded > c.replayed ? c.recorded - c.replayed : 0),
        c.recorded, c.replayed, c.first ? static_cast<double>(c.first->time_ns) * 1e-9 : 0.0,
        c.first ? c.first->index : 0, c.first ? c.first->what : "message counts differ");
  }
  fmt::print(
      "verify: {} channels identical, {} differ, {} not compared (sources or not "
      "recorded)\n",
      identical, differing, unverified);
  if (const auto first = result.first_divergence()) {
    const auto dot = first->channel.find('.');
    fmt::print("first divergence: node '{}', port '{}', at {:.3f} s (message {}): {}\n",
               first->channel.substr(0, dot), first->channel.substr(dot + 1),
               static_cast<double>(first->time_ns) * 1e-9, first->index, first->what);
  }
  return result.identical() ? kExitOk : kExitReplayDiffers;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"omniflow: deterministic real-time dataflow for robots"};
  app.require_subcommand(1);
  app.footer(
      "Exit codes: 0 success (including a clean stop on Ctrl-C/SIGTERM), 1 the run failed "
      "(a node failed, or a deadline-miss policy stopped it), 2 usage error (or an input that is "
      "not an MCAP log), 3 the graph is invalid, 4 internal error, 5 the log is incomplete or "
      "damaged (what was readable is shown), 6 replay --verify found a difference. eval-traj: 1 "
      "the ATE is above --max-ate, 2 an input file is not a trajectory. See docs/cli.md.");

  std::string graph_file;
  std::vector<std::string> sets;
  std::optional<double> duration;
  std::optional<int> threads;
  std::string mode;
  bool quiet = false;
  bool digest = false;
  bool dot = false;
  std::vector<std::string> plugin_dirs;

  auto* run = app.add_subcommand("run", "Run a graph");
  run->add_option("graph", graph_file, "Graph file (YAML)")->required();
  run->add_option("--set", sets, "Override: node.param=value or scheduler.key=value");
  run->add_option("--duration", duration, "Logical duration in seconds (0: until stopped)");
  run->add_option("--threads", threads, "Total threads, including the control loop");
  run->add_option("--mode", mode, "simulated or realtime")
      ->check(CLI::IsMember({"simulated", "realtime"}));
  run->add_flag("--quiet,-q", quiet, "No status line and no report");
  run->add_flag("--digest", digest, "Print a digest of every output stream at the end");
  RecordOptions record;
  run->add_option("--record", record.file, "Record to this MCAP file (every channel by default)");
  run->add_option("--record-channel", record.channels,
                  "Record only this channel (node.port); repeat for more");
  run->add_option("--record-compression", record.compression,
                  "Chunk compression: zstd (default) or none")
      ->check(CLI::IsMember({"zstd", "none"}));
  run->add_option("--record-ring-mib", record.ring_mib,
                  "Recorder ring buffer in MiB (default 64); must hold the largest message")
      ->check(CLI::Range(1, 65536));

  auto* log = app.add_subcommand("log", "Inspect and export MCAP recordings");
  log->require_subcommand(1);
  std::string log_file;
  std::string export_channel;
  std::string export_output;
  bool export_tum = false;
  bool export_csv = false;
  auto* log_info = log->add_subcommand("info", "Channels, message counts, rates, duration, size");
  log_info->add_option("file", log_file, "MCAP file")->required();
  std::string repair_output;
  auto* log_repair = log->add_subcommand(
      "repair", "Rewrite what is readable in a cut or damaged log as a complete file");
  log_repair->add_option("file", log_file, "MCAP file to repair")->required();
  log_repair->add_option("output", repair_output, "Where to write the repaired file")->required();
  auto* log_export = log->add_subcommand("export", "One channel as CSV or TUM trajectory");
  log_export->add_option("file", log_file, "MCAP file")->required();
  log_export->add_option("--channel", export_channel, "Channel (node.port)")->required();
  auto* csv_flag =
      log_export->add_flag("--csv", export_csv, "CSV: one column per field (the default)");
  log_export->add_flag("--tum", export_tum, "TUM trajectory format (pose channels)")
      ->excludes(csv_flag);
  log_export->add_option("--output,-o", export_output, "Output file (default: standard output)");

  auto* check = app.add_subcommand("check", "Validate a graph without running it");
  check->add_option("graph", graph_file, "Graph file (YAML)")->required();
  check->add_option("--set", sets, "Override: node.param=value or scheduler.key=value");

  auto* plugins = app.add_subcommand("plugins", "List plugins with their ports and parameters");
  plugins->add_option("--plugin-path", plugin_dirs, "Extra directory to search first");
  std::string markdown_plugin;
  plugins->add_option(
      "--markdown", markdown_plugin,
      "Print one plugin's ports and parameters as the Markdown tables of its README");

  auto* graph = app.add_subcommand("graph", "Print the wired graph");
  graph->add_option("graph", graph_file, "Graph file (YAML)")->required();
  graph->add_flag("--dot", dot, "Graphviz dot output (the only format so far)");
  graph->add_option("--set", sets, "Override: node.param=value or scheduler.key=value");

  auto* replay =
      app.add_subcommand("replay", "Replay a recording, recomputing all but its sources");
  std::string replay_log;
  bool verify = false;
  replay->add_option("log", replay_log, "MCAP file written by run --record")->required();
  replay->add_option("--graph", graph_file, "Graph to replay through (default: the recorded one)");
  replay->add_option("--set", sets, "Override: node.param=value or scheduler.key=value");
  replay->add_option("--threads", threads, "Total threads, including the control loop");
  replay->add_flag("--verify", verify,
                   "Compare every recomputed message with the recording, bit for bit");

  auto* eval = app.add_subcommand(
      "eval-traj", "An estimated trajectory against its ground truth (TUM format): ATE and RPE");
  cli::EvalTrajOptions eval_options;
  eval->add_option("estimate", eval_options.estimate, "Estimated trajectory (TUM format)")
      ->required();
  eval->add_option("ground_truth", eval_options.ground_truth, "Ground truth (TUM format)")
      ->required();
  eval->add_option("--align", eval_options.align,
                   "se3 (default), sim3 (monocular: finds the scale) or none")
      ->check(CLI::IsMember({"se3", "sim3", "none"}));
  eval->add_option("--max-dt", eval_options.max_dt_s,
                   "Largest time difference of an associated pair, s")
      ->check(CLI::Range(0.0, 10.0));
  eval->add_option("--plot", eval_options.plot, "Draw both trajectories from above into this PNG");
  eval->add_option("--max-ate", eval_options.max_ate_m, "Exit 1 when the ATE RMSE is above this, m")
      ->check(CLI::NonNegativeNumber);

  cli::MonitorOptions monitor_options;
  auto* monitor = cli::add_monitor_command(app, monitor_options);

  auto* idl = app.add_subcommand("idl", "Print the OMG IDL of every message type (for DDS)");
  auto* version = app.add_subcommand("version", "Print the version");

  // An unknown command: CLI11 would call it a missing subcommand (and show help with exit 0
  // when --help follows it). Say what it is instead.
  if (argc > 1 && argv[1][0] != '-') {
    std::vector<std::string> commands;
    for (const auto* command : app.get_subcommands([](CLI::App*) { return true; }))
      commands.push_back(command->get_name());
    if (std::find(commands.begin(), commands.end(), argv[1]) == commands.end()) {
      fmt::print(stderr, "omniflow: unknown command '{}' (commands: {}; omniflow --help)\n",
                 argv[1], fmt::join(commands, ", "));
      return kExitUsage;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? kExitOk : kExitUsage;
  }

  try {
    const auto overrides = collect_overrides(sets, duration, threads, mode);
    if (*monitor) {
      install_signal_handlers();
      return cli::run_monitor(*monitor, monitor_options, g_stop_requested);
    }
    if (*run) return command_run(graph_file, overrides, quiet, digest, record);
    if (*log_info) return cli::log_info(log_file);
    if (*log_repair) return cli::log_repair(log_file, repair_output);
    if (*idl) {
      fmt::print("{}", message_types_idl());
      return kExitOk;
    }
    if (*eval) return cli::eval_traj(eval_options);
    if (*replay) return command_replay(replay_log, graph_file, overrides, verify);
    if (*log_export) return cli::log_export(log_file, export_channel, export_tum, export_output);
    if (*check) return command_check(graph_file, overrides);
    if (*graph) return command_graph(graph_file, overrides);
    if (*plugins) return command_plugins(plugin_dirs, markdown_plugin);
    if (*version) {
      fmt::print("omniflow {} (plugin ABI {})\n", kVersion, kPluginAbiVersion);
      return kExitOk;
    }
  } catch (const std::exception& e) {
    fmt::print(stderr, "internal error: {}\n", e.what());
    return kExitInternal;
  }
  return kExitUsage;
}
