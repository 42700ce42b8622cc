// The framework's steady-state tick does no heap allocation: proven with a counting allocator.
#define CATCH_CONFIG_MAIN
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include <catch2/catch.hpp>

#include "graph_harness.hpp"
#include "omniflow/dds/publisher.hpp"
#include "omniflow/recorder.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<std::uint64_t> g_allocations{0};
/// When set, only threads marked t_counted count: the scheduler's thread, not the DDS threads
/// beside it (the publisher's and Cyclone's, which allocate by design, off the tick's path).
std::atomic<bool> g_marked_threads_only{false};
thread_local bool t_counted = false;

void* counted_allocate(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed) &&
      (!g_marked_threads_only.load(std::memory_order_relaxed) || t_counted))
    g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
}  // namespace

void* operator new(std::size_t size) {
  return counted_allocate(size);
}
void* operator new[](std::size_t size) {
  return counted_allocate(size);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}

namespace {
std::uint64_t count_allocations(std::optional<omniflow::ResolvedGraph> graph,
                                const std::string& errors, int warm_up = 500);

std::uint64_t allocations_in_steady_state(const std::string& yaml, int threads) {
  std::string errors;
  auto graph =
      omniflow::testing::resolve(yaml, errors, {"scheduler.threads=" + std::to_string(threads)});
  return count_allocations(std::move(graph), errors);
}

std::uint64_t count_allocations(std::optional<omniflow::ResolvedGraph> graph,
                                const std::string& errors, int warm_up) {
  INFO(errors);
  REQUIRE(graph);
  omniflow::Scheduler scheduler(std::move(*graph));
  omniflow::StreamDigest digest(scheduler.graph());
  scheduler.set_observer(&digest);
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  // Warm-up: every slot gets written once, so images reach their final capacity.
  for (int i = 0; i < warm_up; ++i)
    REQUIRE(scheduler.step());
  g_allocations = 0;
  g_counting = true;
  for (int i = 0; i < 3000; ++i) {
    if (!scheduler.step()) break;
  }
  g_counting = false;
  const std::uint64_t counted = g_allocations.load();
  REQUIRE(scheduler.stop().is_ok());
  return counted;
}

const std::string kGraph = R"(
scheduler: {base_rate_hz: 1000, duration_s: 10}
nodes:
  - {name: noise, plugin: signal_generator, rate_hz: 1000, deadline_s: 0, params: {waveform: noise}}
  - {name: smooth, plugin: low_pass_filter, trigger: input, deadline_s: 0, params: {cutoff_hz: 3}}
  - {name: camera, plugin: synthetic_camera, rate_hz: 50, params: {width_px: 64, height_px: 48}}
  - {name: vision, plugin: image_statistics, trigger: image, deadline_s: 0.01}
  - {name: counter, plugin: counter_source, rate_hz: 100}
  - {name: probe, plugin: scalar_probe, rate_hz: 250}
connections:
  - noise.value -> smooth.input
  - smooth.output -> probe.input
  - vision.mean_intensity -> probe.aux
  - camera.image -> vision.image
)";
}  // namespace

TEST_CASE("steady-state ticks allocate nothing, on one thread and with workers") {
  for (int threads : {1, 2, 3}) {
    INFO(threads << " threads");
    CHECK(allocations_in_steady_state(kGraph, threads) == 0);
  }
}

TEST_CASE("the counting allocator does see a node that allocates") {
  std::string graph = kGraph;
  graph.replace(graph.find("rate_hz: 100}"), 13, "rate_hz: 100, params: {allocate: true}}");
  CHECK(allocations_in_steady_state(graph, 1) >= 300);
}

TEST_CASE("the navigation loop allocates nothing while the robot drives a plan") {
  // After the first plan (50 ms) and before the first goal (about 40 s): the simulator, filter,
  // controller and mission at 1 kHz / 100 Hz. Plans, maps and goals allocate when they change.
  for (int threads : {1, 2}) {
    INFO(threads << " threads");
    std::string errors;
    auto graph = omniflow::testing::resolve_file(
        std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim.yaml", errors,
        {"scheduler.threads=" + std::to_string(threads), "mission.report_png=''",
         "dds.enabled=false"});
    CHECK(count_allocations(std::move(graph), errors, 1000) == 0);
  }
}

TEST_CASE("the drives on the virtual CAN bus allocate nothing while the robot drives") {
  // omni_drive and drive_board_sim in the loop of warehouse_sim_can.yaml, for both protocols.
  for (const std::string protocol : {"stm32", "cia402"}) {
    INFO(protocol);
    std::string errors;
    auto graph = omniflow::testing::resolve_file(
        std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim_can.yaml", errors,
        {"drive.protocol=" + protocol, "board.protocol=" + protocol, "mission.report_png=''"});
    CHECK(count_allocations(std::move(graph), errors, 1000) == 0);
  }
}

TEST_CASE("recording allocates nothing on the scheduler thread") {
  // The writer thread is left out (drained after the count), so what is measured is exactly
  // the real-time side: serialising every message of every channel into the ring.
  std::string errors;
  auto graph = omniflow::testing::resolve_file(
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim.yaml", errors,
      {"scheduler.threads=1", "mission.report_png=''", "dds.enabled=false"});
  INFO(errors);
  REQUIRE(graph);
  omniflow::Scheduler scheduler(std::move(*graph));
  const auto file = omniflow::testing::make_temp_dir("record-alloc") / "run.mcap";
  omniflow::Recorder::Options options;
  options.file = file;
  options.ring_bytes = std::size_t{256} << 20;
  options.background_writer = false;
  omniflow::Recorder recorder(scheduler.graph(), options);
  scheduler.set_observer(&recorder);
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  for (int i = 0; i < 1000; ++i)
    REQUIRE(scheduler.step());
  g_allocations = 0;
  g_counting = true;
  for (int i = 0; i < 3000; ++i)
    REQUIRE(scheduler.step());
  g_counting = false;
  CHECK(g_allocations.load() == 0);
  REQUIRE(scheduler.stop().is_ok());
  recorder.finish();
  CHECK(recorder.dropped() == 0);
  CHECK(recorder.recorded() > 4000 * 4);
  CHECK(recorder.error().empty());
}

TEST_CASE("publishing on DDS allocates nothing on the scheduler thread") {
  // The known-map graph's dds: section (state at 50 Hz, map, plan, wheels, tracking, health) with
  // the publisher attached as the CLI attaches it. Its threads and Cyclone's convert and write
  // off the tick's path; what is counted is the scheduler thread: decimation, the ring, the post.
  // Both ways a publisher thread waits: asleep on its semaphore, and polling.
  const std::string spin = GENERATE(std::string("0"), std::string("0.01"));
  INFO("dds.publisher_spin_s=" << spin);
  std::string errors;
  auto graph = omniflow::testing::resolve_file(
      std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_sim.yaml", errors,
      {"scheduler.threads=1", "mission.report_png=''", "dds.publisher_spin_s=" + spin,
       "dds.namespace=no_allocation_" + std::to_string(getpid())});
  INFO(errors);
  REQUIRE(graph);
  CHECK(graph->spec.dds.publisher_spin_s == std::stod(spin));
  omniflow::Scheduler scheduler(std::move(*graph));
  omniflow::dds::Publisher publisher(scheduler.graph(), scheduler);
  scheduler.set_observer(&publisher);
  REQUIRE(scheduler.configure().is_ok());
  REQUIRE(scheduler.start().is_ok());
  for (int i = 0; i < 1000; ++i)
    REQUIRE(scheduler.step());
  g_allocations = 0;
  t_counted = true;
  g_marked_threads_only = true;
  g_counting = true;
  for (int i = 0; i < 3000; ++i)
    REQUIRE(scheduler.step());
  g_counting = false;
  g_marked_threads_only = false;
  t_counted = false;
  CHECK(g_allocations.load() == 0);
  REQUIRE(scheduler.stop().is_ok());
  publisher.finish();
  std::uint64_t written = 0;
  for (const auto& topic : publisher.statistics()) {
    INFO(topic.topic);
    CHECK(topic.dropped == 0);
    CHECK(topic.failed == 0);
    written += topic.written;
  }
  CHECK(written >= 4000 / 20 * 4);  // odom, filter_state, wheels, command at 50 Hz
}

TEST_CASE("the camera renders without allocating once its slots have their size") {
  // warehouse_camera_sim: the tour with camera_sim at 60 Hz on a worker. The warm-up (1 s, 60
  // frames) writes every image slot once; then 180 frames are rendered under the count.
  for (int threads : {1, 3}) {
    INFO(threads << " threads");
    std::string errors;
    auto graph = omniflow::testing::resolve_file(
        std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/warehouse_camera_sim.yaml", errors,
        {"scheduler.threads=" + std::to_string(threads), "mission.report_png=''",
         "camera.publish_depth=true", "camera.motion_blur_samples=3"});
    CHECK(count_allocations(std::move(graph), errors, 1000) == 0);
  }
}

TEST_CASE("direct VO tracks without allocating once its slots have their size") {
  // vo_warehouse_sim: camera_sim and direct_vo at 60 Hz on a worker. The first frame sizes the
  // VO (its one allocation); the warm-up (6 s) takes it through initialisation and several
  // keyframes, so every keyframe-point slot has been written; then 3 s are counted: tracking,
  // depth updates and keyframes (and, with manhattan_heading, each keyframe's heading from its
  // lines).
  for (int threads : {1, 3}) {
    for (const char* manhattan : {"false", "true"}) {
      INFO(threads << " threads, manhattan_heading " << manhattan);
      std::string errors;
      auto graph = omniflow::testing::resolve_file(
          std::filesystem::path(OMNIFLOW_SOURCE_DIR) / "graphs/vo_warehouse_sim.yaml", errors,
          {"scheduler.threads=" + std::to_string(threads), "mission.report_png=''",
           std::string("vo.manhattan_heading=") + manhattan});
      CHECK(count_allocations(std::move(graph), errors, 6000) == 0);
    }
  }
}
