// The receiving end of scripts/bench-dds: a separate process that reads one topic and measures,
// per sample, the time from its source timestamp (the wall clock when the graph's tick
// published it, on the scheduler's thread) to its receipt here. Both ends are on one machine,
// so they share CLOCK_REALTIME.
//
//   omniflow-bench-dds-receive --topic rt/bench/odom --type nav_msgs::msg::dds_::Odometry_
//                              --seconds 60 [--config config/cyclonedds.xml]
#include <time.h>

#include <atomic>
#include <thread>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "omniflow/dds/reader.hpp"
#include "omniflow/histogram.hpp"

int main(int argc, char** argv) {
  CLI::App app{"omniflow DDS benchmark receiver: latency from the graph's publish to receipt"};
  std::string topic = "rt/bench/odom";
  std::string type = "nav_msgs::msg::dds_::Odometry_";
  std::string config;
  double seconds = 60.0;
  double wait_s = 10.0;
  bool reliable = false;
  app.add_option("--topic", topic, "DDS topic");
  app.add_option("--type", type, "DDS type name");
  app.add_option("--config", config, "Cyclone DDS XML")->check(CLI::ExistingFile);
  app.add_option("--seconds", seconds, "Measure this long after the first sample")
      ->check(CLI::Range(1.0, 3600.0));
  app.add_option("--wait", wait_s, "Longest wait for the first sample, s");
  app.add_flag("--reliable", reliable, "Read reliably (the writer must offer it)");
  CLI11_PARSE(app, argc, argv);
  try {
    const auto participant =
        omniflow::dds::create_participant(0, config, "omniflow-bench-dds-receive");
    const dds_topic_descriptor_t* descriptor = omniflow::dds::find_descriptor(type);
    if (descriptor == nullptr) throw std::runtime_error("unknown type " + type);
    const omniflow::dds::Entity dds_topic(omniflow::dds::checked(
        dds_create_topic(participant.get(), descriptor, topic.c_str(), nullptr, nullptr), "topic"));
    // Taken in Cyclone's receive thread (a listener, as ddsperf's ping/pong does): the time to
    // wake another thread is not the wire's.
    struct State {
      omniflow::DurationHistogram latency;
      std::atomic<std::uint64_t> samples{0};
      std::atomic<std::int64_t> first_ns{0};
    } state;
    dds_listener_t* listener = dds_create_listener(&state);
    dds_lset_data_available(listener, [](dds_entity_t reader, void* arg) {
      auto& s = *static_cast<State*>(arg);
      void* samples[64] = {};
      dds_sample_info_t infos[64];
      const int n = dds_take(reader, samples, infos, 64, 64);
      timespec ts{};
      clock_gettime(CLOCK_REALTIME, &ts);
      const std::int64_t now = static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
      for (int k = 0; k < n; ++k) {
        if (!infos[k].valid_data) continue;
        std::int64_t expected = 0;
        s.first_ns.compare_exchange_strong(expected, now);
        s.samples.fetch_add(1);
        s.latency.record(std::max<std::int64_t>(0, now - infos[k].source_timestamp));
      }
      if (n > 0) dds_return_loan(reader, samples, n);
    });
    omniflow::dds::Qos qos;
    dds_qset_reliability(qos.get(),
                         reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT,
                         DDS_MSECS(100));
    dds_qset_history(qos.get(), DDS_HISTORY_KEEP_LAST, 256);
    const omniflow::dds::Entity reader(omniflow::dds::checked(
        dds_create_reader(participant.get(), dds_topic.get(), qos.get(), listener), "reader"));
    dds_delete_listener(listener);
    auto now = [] {
      timespec ts{};
      clock_gettime(CLOCK_REALTIME, &ts);
      return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
    };
    const std::int64_t give_up = now() + static_cast<std::int64_t>(wait_s * 1e9);
    for (;;) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      const std::int64_t t = now();
      const std::int64_t first = state.first_ns.load();
      if (first == 0 && t > give_up) {
        fmt::print(stderr, "bench-dds-receive: no sample on {} within {:g} s\n", topic, wait_s);
        return 1;
      }
      if (first != 0 && t - first > static_cast<std::int64_t>(seconds * 1e9)) break;
      dds_subscription_matched_status_t matched{};
      dds_get_subscription_matched_status(reader.get(), &matched);
      if (first != 0 && matched.current_count == 0) break;  // the graph ended
    }
    auto us = [](std::int64_t ns) { return static_cast<double>(ns) * 1e-3; };
    fmt::print(
        "received {} samples; latency from the graph's publish to receipt: p50 {:.1f} us, "
        "p90 {:.1f} us, p99 {:.1f} us, max {:.1f} us\n",
        state.samples.load(), us(state.latency.percentile_ns(0.5)),
        us(state.latency.percentile_ns(0.9)), us(state.latency.percentile_ns(0.99)),
        us(state.latency.max_ns()));
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "bench-dds-receive: {}\n", e.what());
    return 1;
  }
}
