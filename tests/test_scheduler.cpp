// The scheduler's semantics (docs/scheduler.md), one property per test.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"

using omniflow::StopReason;
using omniflow::testing::run_graph;

namespace {
std::vector<double> values(const std::vector<omniflow::testing::ScalarSample>& samples) {
  std::vector<double> out;
  for (const auto& s : samples)
    out.push_back(s.value);
  return out;
}
std::vector<std::int64_t> times_ms(const std::vector<omniflow::testing::ScalarSample>& samples) {
  std::vector<std::int64_t> out;
  for (const auto& s : samples)
    out.push_back(s.time_ns / 1'000'000);
  return out;
}
}  // namespace

TEST_CASE("logical execution time: outputs become visible one period after release") {
  for (int threads : {1, 2}) {
    const auto outcome = run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.1}
nodes:
  - {name: src, plugin: counter_source, rate_hz: 100}
  - {name: probe, plugin: scalar_probe, rate_hz: 100}
connections: ["src.count -> probe.input"]
)",
                                   {"scheduler.threads=" + std::to_string(threads)});
    REQUIRE(outcome.error.empty());
    const auto& count = outcome.scalars.at("src.count");
    // Released at 0, 10, ..., 90 ms; visible at 10, ..., 90 ms (the one due at 100 ms is past the
    // end).
    CHECK(times_ms(count) == std::vector<std::int64_t>{10, 20, 30, 40, 50, 60, 70, 80, 90});
    CHECK(values(count) == std::vector<double>{0, 1, 2, 3, 4, 5, 6, 7, 8});
    const auto& seen = outcome.scalars.at("probe.seen");
    // The probe released at t reads what was visible at t, and shows it at t + 10 ms.
    REQUIRE(seen.size() == 9);
    CHECK(std::isnan(seen[0].value));
    for (std::size_t k = 1; k < seen.size(); ++k) {
      CHECK(seen[k].value == static_cast<double>(k - 1));
      CHECK(seen[k].sequence == 1);  // fresh
    }
  }
}

TEST_CASE("synchronous nodes (deadline 0) pass data within the same instant, in graph order") {
  const auto outcome = run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.05}
nodes:
  - {name: z_probe, plugin: scalar_probe, rate_hz: 100, deadline_s: 0}
  - {name: a_src, plugin: counter_source, rate_hz: 100, deadline_s: 0}
connections: ["a_src.count -> z_probe.input"]
)");
  REQUIRE(outcome.error.empty());
  CHECK(times_ms(outcome.scalars.at("a_src.count")) ==
        std::vector<std::int64_t>{0, 10, 20, 30, 40});
  CHECK(times_ms(outcome.scalars.at("z_probe.seen")) ==
        std::vector<std::int64_t>{0, 10, 20, 30, 40});
  CHECK(values(outcome.scalars.at("z_probe.seen")) == std::vector<double>{0, 1, 2, 3, 4});
}

TEST_CASE("ties in execution order are broken by node name") {
  std::string errors;
  auto graph = omniflow::testing::resolve(R"(
nodes:
  - {name: delta, plugin: counter_source, rate_hz: 10, deadline_s: 0}
  - {name: bravo, plugin: scalar_probe, rate_hz: 10, deadline_s: 0}
  - {name: alpha, plugin: scalar_probe, rate_hz: 10, deadline_s: 0}
  - {name: charlie, plugin: counter_source, rate_hz: 10}
connections: ["delta.count -> alpha.input", "charlie.count -> bravo.input"]
)",
                                          errors);
  REQUIRE(graph);
  std::vector<std::string> order;
  for (const auto& node : graph->nodes)
    order.push_back(node.name);
  // alpha depends on delta within the instant; the others are free and sorted by name.
  CHECK(order == std::vector<std::string>{"bravo", "charlie", "delta", "alpha"});
}

TEST_CASE("a delayed connection reads the value from before the current instant") {
  const auto outcome = run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.03}
nodes:
  - {name: src, plugin: counter_source, rate_hz: 100, deadline_s: 0}
  - {name: probe, plugin: scalar_probe, rate_hz: 100, deadline_s: 0}
connections: [{from: src.count, to: probe.input, delay: true}]
)");
  REQUIRE(outcome.error.empty());
  const auto& seen = outcome.scalars.at("probe.seen");
  REQUIRE(seen.size() == 3);
  CHECK(std::isnan(seen[0].value));
  CHECK(seen[1].value == 0.0);
  CHECK(seen[2].value == 1.0);
}

TEST_CASE("a triggered node runs when its trigger input receives a message") {
  const auto outcome = run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.05}
nodes:
  - {name: src, plugin: counter_source, rate_hz: 100, deadline_s: 0}
  - {name: probe, plugin: scalar_probe, trigger: input}
connections: ["src.count -> probe.input"]
)");
  REQUIRE(outcome.error.empty());
  // Default deadline of a triggered node: one base period.
  CHECK(times_ms(outcome.scalars.at("probe.seen")) == std::vector<std::int64_t>{1, 11, 21, 31, 41});
  CHECK(values(outcome.scalars.at("probe.seen")) == std::vector<double>{0, 1, 2, 3, 4});
}

TEST_CASE("a slow reader of a fast producer sees the latest value") {
  const auto outcome = run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.05}
nodes:
  - {name: src, plugin: counter_source, rate_hz: 1000, deadline_s: 0}
  - {name: probe, plugin: scalar_probe, rate_hz: 100, deadline_s: 0}
connections: ["src.count -> probe.input"]
)");
  REQUIRE(outcome.error.empty());
  CHECK(values(outcome.scalars.at("probe.seen")) == std::vector<double>{0, 10, 20, 30, 40});
}

TEST_CASE("a node that fails is stopped and reported, and the graph stops safely") {
  const auto marker = omniflow::testing::make_temp_dir("fail") / "stopped";
  for (const char* how : {"fail_at", "throw_at"}) {
    for (int threads : {1, 2}) {
      const auto outcome = run_graph(
          R"(
scheduler: {base_rate_hz: 1000, duration_s: 1}
nodes:
  - {name: bad, plugin: counter_source, rate_hz: 100}
  - {name: other, plugin: counter_source, rate_hz: 100, params: {stop_marker: )" +
              marker.string() + R"(}}
)",
          {std::string("bad.") + how + "=3", "scheduler.threads=" + std::to_string(threads)});
      INFO(how << " with " << threads << " threads");
      REQUIRE(outcome.error.empty());
      CHECK(outcome.reason == StopReason::kNodeFailure);
      const int bad = outcome.scheduler->graph().find_node("bad");
      CHECK(outcome.scheduler->node_state(bad) == omniflow::NodeState::kFailed);
      CHECK_THAT(outcome.scheduler->node_failure(bad),
                 Catch::Contains(std::string(how) == "fail_at" ? "failed on request"
                                                               : "threw: thrown on request"));
      CHECK(std::filesystem::exists(marker));  // the other node's stop() ran
      std::filesystem::remove(marker);
      CHECK(outcome.scalars.at("bad.count").size() == 3);
    }
  }
}

TEST_CASE("a node that finishes ends the run after its outputs and the rest of that instant") {
  for (int threads : {1, 2}) {
    INFO(threads << " threads");
    const auto outcome = run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 1}
nodes:
  - {name: done, plugin: counter_source, rate_hz: 100, params: {finish_at: 4}}
  - {name: other, plugin: counter_source, rate_hz: 100, deadline_s: 0}
)",
                                   {"scheduler.threads=" + std::to_string(threads)});
    REQUIRE(outcome.error.empty());
    CHECK(outcome.reason == StopReason::kFinished);
    CHECK_THAT(outcome.scheduler->finished_by(), Catch::Equals("node 'done': finished on request"));
    // Release 4 happens at 40 ms and commits at its deadline, 50 ms; the synchronous node
    // released at 50 ms still runs in that instant.
    CHECK(outcome.scalars.at("done.count").size() == 5);
    CHECK(outcome.scalars.at("other.count").size() == 6);
    CHECK(outcome.scheduler->instants() == 51);
  }
}

TEST_CASE("on_failure: continue keeps the rest of the graph running") {
  const auto outcome = run_graph(R"(
scheduler: {base_rate_hz: 1000, duration_s: 0.1}
nodes:
  - {name: bad, plugin: counter_source, rate_hz: 100, on_failure: continue, params: {throw_at: 2}}
  - {name: good, plugin: counter_source, rate_hz: 100}
)");
  REQUIRE(outcome.error.empty());
  CHECK(outcome.reason == StopReason::kCompleted);
  CHECK(outcome.scalars.at("good.count").size() == 9);
  CHECK(outcome.scalars.at("bad.count").size() == 2);
}

TEST_CASE("configure and start failures name the node, and started nodes are stopped again") {
  const auto marker = omniflow::testing::make_temp_dir("start") / "stopped";
  auto outcome = run_graph(R"(
nodes:
  - {name: picky, plugin: counter_source, rate_hz: 100, params: {fail_configure: true}}
)");
  CHECK(outcome.error == "node 'picky' (counter_source): configure failed: refused on request");
  outcome = run_graph(R"(
nodes:
  - {name: first, plugin: counter_source, rate_hz: 100, params: {stop_marker: )" +
                      marker.string() + R"(}}
  - {name: second, plugin: counter_source, rate_hz: 100, params: {fail_start: true}}
)");
  CHECK(outcome.error == "node 'second' (counter_source): start failed: start refused on request");
  CHECK(std::filesystem::exists(marker));
}

TEST_CASE("large messages reach readers without a copy") {
  std::string errors;
  auto graph = omniflow::testing::resolve(R"(
scheduler: {base_rate_hz: 100, duration_s: 0.5, threads: 2}
nodes:
  - {name: camera, plugin: synthetic_camera, rate_hz: 50}
  - {name: probe, plugin: image_probe, trigger: image}
connections: ["camera.image -> probe.image"]
)",
                                          errors);
  REQUIRE(graph);
  omniflow::Scheduler scheduler(std::move(*graph));
  struct Addresses final : omniflow::MessageObserver {
    const omniflow::ResolvedGraph* graph = nullptr;
    std::set<std::uintptr_t> camera_buffers;
    std::vector<std::uintptr_t> probe_saw;
    void on_publish(int channel, std::int64_t, const void* message) override {
      const std::string name = graph->channel_name(channel);
      if (name == "camera.image") {
        camera_buffers.insert(reinterpret_cast<std::uintptr_t>(
            static_cast<const omniflow::Image*>(message)->data.data()));
      } else if (name == "probe.address") {
        probe_saw.push_back(
            static_cast<std::uintptr_t>(static_cast<const omniflow::Scalar*>(message)->value));
      }
    }
  } addresses;
  addresses.graph = &scheduler.graph();
  scheduler.set_observer(&addresses);
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  scheduler.run();
  REQUIRE(scheduler.stop().is_ok());
  REQUIRE(addresses.probe_saw.size() >= 20);
  for (auto address : addresses.probe_saw)
    CHECK(addresses.camera_buffers.count(address) == 1);
  // Slots are reused: one reader means at most four buffers for the whole run.
  CHECK(addresses.camera_buffers.size() <= 4);
}

TEST_CASE("a stop request ends an unlimited run, and every node's stop runs") {
  const auto marker = omniflow::testing::make_temp_dir("stopflag") / "stopped";
  std::string errors;
  auto graph = omniflow::testing::resolve(R"(
scheduler: {duration_s: 0}
nodes:
  - {name: src, plugin: counter_source, rate_hz: 1000, params: {stop_marker: )" +
                                              marker.string() + R"(}}
)",
                                          errors);
  REQUIRE(graph);
  omniflow::Scheduler scheduler(std::move(*graph));
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  std::atomic<bool> stop{false};
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    stop = true;
  });
  CHECK(scheduler.run(&stop) == StopReason::kStopRequested);
  stopper.join();
  CHECK(scheduler.instants() > 0);
  REQUIRE(scheduler.stop().is_ok());
  CHECK(std::filesystem::exists(marker));
}

TEST_CASE("step() advances one base period at a time") {
  std::string errors;
  auto graph = omniflow::testing::resolve(
      "scheduler: {duration_s: 0.005}\nnodes:\n  - {name: s, plugin: counter_source, rate_hz: "
      "1000}\n",
      errors);
  REQUIRE(graph);
  omniflow::Scheduler scheduler(std::move(*graph));
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  int steps = 0;
  while (scheduler.step())
    ++steps;
  CHECK(steps == 5);
  CHECK(scheduler.now_ns() == 5'000'000);
  CHECK(scheduler.stop_reason() == StopReason::kCompleted);
  REQUIRE(scheduler.stop().is_ok());
}

namespace {
/// One realtime run of `graph` with its node's `on_miss: %s` set to `policy`.
omniflow::testing::RunOutcome run_with_policy(std::string graph, const char* policy) {
  graph.replace(graph.find("%s"), 2, policy);
  return run_graph(graph);
}

/// `skip`: only the jobs that did not spin (odd counts) ever reach readers.
void check_late_results_discarded(const omniflow::testing::RunOutcome& outcome) {
  REQUIRE(outcome.error.empty());
  // Releases that overran the one before are skipped on a loaded machine, so count the slow
  // jobs that actually ran (even release numbers) rather than assume all 20 releases did.
  const auto& statistics = outcome.scheduler->statistics(0);
  const auto jobs = statistics.ticks.load();
  REQUIRE(jobs >= 4);
  CHECK(statistics.deadline_misses.load() >= jobs / 2);
  const auto published = outcome.scalars.count("slow.count")
                             ? outcome.scalars.at("slow.count")
                             : std::vector<omniflow::testing::ScalarSample>{};
  for (const auto& sample : published)
    CHECK(static_cast<long>(sample.value) % 2 == 1);
}

/// `stop`: the graph stops safely, because of the miss.
void check_stopped_by_miss(const omniflow::testing::RunOutcome& outcome) {
  REQUIRE(outcome.error.empty());
  CHECK(outcome.reason == StopReason::kDeadlineMiss);
}

/// `hold`: readers are handed the previous message again.
void check_previous_repeated(const omniflow::testing::RunOutcome& outcome) {
  REQUIRE(outcome.error.empty());
  const auto& published = outcome.scalars.at("slow.count");
  bool repeated = false;
  for (std::size_t k = 1; k < published.size(); ++k)
    repeated |= published[k].value == published[k - 1].value;
  CHECK(repeated);
}
}  // namespace

// Realtime: a job that overruns its deadline is a miss, and the policy decides what readers see.
// The slow job spins 6 ms against a 2 ms deadline, so these hold on any machine that runs at all:
// a miss is judged by when the job returned, however late the scheduler thread itself runs.
TEST_CASE("realtime deadline misses are counted and handled by policy") {
  const std::string graph = R"(
scheduler: {mode: realtime, base_rate_hz: 1000, duration_s: 0.2, threads: 2}
nodes:
  - {name: slow, plugin: counter_source, rate_hz: 100, deadline_s: 0.002, on_miss: %s,
     params: {busy_us: 6000, busy_every: 2}}
)";
  SECTION("skip: late results are discarded") {
    check_late_results_discarded(run_with_policy(graph, "skip"));
  }
  SECTION("hold: readers are handed the previous message again") {
    check_previous_repeated(run_with_policy(graph, "hold"));
  }
  SECTION("stop: the graph stops safely") {
    const auto outcome = run_with_policy(graph, "stop");
    check_stopped_by_miss(outcome);
    CHECK(outcome.scheduler->instants() < 50);
  }
}

// The same policies for a synchronous node (deadline 0), whose deadline is the end of its own
// instant: a job that spins 4 ms in a 1 ms instant missed it, and `skip` means its readers see
// no new message from it, as docs/scheduler.md says.
TEST_CASE("a synchronous node's late result follows its miss policy too") {
  const std::string graph = R"(
scheduler: {mode: realtime, base_rate_hz: 1000, duration_s: 0.2, threads: 1}
nodes:
  - {name: slow, plugin: counter_source, rate_hz: 100, deadline_s: 0, on_miss: %s,
     params: {busy_us: 4000, busy_every: 2}}
)";
  SECTION("skip") {
    const auto outcome = run_with_policy(graph, "skip");
    REQUIRE(outcome.scalars.count("slow.count") == 1);  // the jobs that did not spin published
    check_late_results_discarded(outcome);
  }
  SECTION("hold") {
    check_previous_repeated(run_with_policy(graph, "hold"));
  }
  SECTION("stop") {
    check_stopped_by_miss(run_with_policy(graph, "stop"));
  }
}
