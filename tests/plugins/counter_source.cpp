// Test fixture: counts releases, and misbehaves on request (fail, throw, spin, allocate).
#include <chrono>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <thread>

#include "omniflow/plugin.hpp"

namespace {
using omniflow::ParamType;
using omniflow::PortDirection;

constexpr omniflow::ParamDecl kParams[] = {
    {"start", ParamType::kInt, "", "0", -1e12, 1e12, nullptr, "First value"},
    {"step", ParamType::kDouble, "", "1.0", -1e12, 1e12, nullptr, "Increment per release"},
    {"fail_at", ParamType::kInt, "", "-1", -1, 1e12, nullptr,
     "Release index whose tick returns an error"},
    {"throw_at", ParamType::kInt, "", "-1", -1, 1e12, nullptr, "Release index whose tick throws"},
    {"finish_at", ParamType::kInt, "", "-1", -1, 1e12, nullptr,
     "Release index whose tick publishes and then ends the run"},
    {"busy_us", ParamType::kInt, "us", "0", 0, 1e7, nullptr, "Spin this long in every tick"},
    {"busy_every", ParamType::kInt, "", "1", 1, 1e9, nullptr, "Spin only every n-th release"},
    {"allocate", ParamType::kBool, "", "false", 0, 0, nullptr,
     "Allocate on the heap in every tick"},
    {"fail_configure", ParamType::kBool, "", "false", 0, 0, nullptr, "configure() refuses"},
    {"fail_start", ParamType::kBool, "", "false", 0, 0, nullptr, "start() fails"},
    {"start_marker", ParamType::kString, "", "", 0, 0, nullptr,
     "File written by start(), so a test knows the run has begun"},
    {"stop_marker", ParamType::kString, "", "", 0, 0, nullptr, "File written by stop()"},
    {"configure_marker", ParamType::kString, "", "", 0, 0, nullptr,
     "File written at the start of configure(), which then takes configure_s to finish"},
    {"configure_s", ParamType::kDouble, "s", "0", 0, 60, nullptr,
     "How long configure() takes after writing configure_marker (a slow start-up)"},
};
constexpr omniflow::PortDecl kPorts[] = {
    {"count", PortDirection::kOutput, omniflow::Scalar::kTypeName, false, "start + step * n"},
};

class CounterSource final : public omniflow::Node {
 public:
  omniflow::Status configure(omniflow::ConfigureContext& context) override {
    const auto& p = context.params();
    if (p.get_bool("fail_configure")) return omniflow::Status::error("refused on request");
    if (const auto& marker = p.get_string("configure_marker"); !marker.empty()) {
      std::ofstream(marker) << "configuring\n";
      std::this_thread::sleep_for(std::chrono::duration<double>(p.get_double("configure_s")));
    }
    start_ = static_cast<double>(p.get_int("start"));
    step_ = p.get_double("step");
    fail_at_ = p.get_int("fail_at");
    throw_at_ = p.get_int("throw_at");
    finish_at_ = p.get_int("finish_at");
    busy_ns_ = p.get_int("busy_us") * 1000;
    busy_every_ = p.get_int("busy_every");
    allocate_ = p.get_bool("allocate");
    fail_start_ = p.get_bool("fail_start");
    start_marker_ = p.get_string("start_marker");
    stop_marker_ = p.get_string("stop_marker");
    output_ = context.output<omniflow::Scalar>("count");
    return omniflow::Status::ok();
  }
  omniflow::Status start() override {
    if (!start_marker_.empty()) std::ofstream(start_marker_) << "started\n";
    return fail_start_ ? omniflow::Status::error("start refused on request")
                       : omniflow::Status::ok();
  }
  omniflow::Status tick(const omniflow::TickContext& context) override {
    const auto n = static_cast<std::int64_t>(context.release_index);
    if (n == fail_at_) return omniflow::Status::error("failed on request");
    if (n == throw_at_) throw std::runtime_error("thrown on request");
    if (busy_ns_ > 0 && n % busy_every_ == 0) {
      const auto until = std::chrono::steady_clock::now() + std::chrono::nanoseconds(busy_ns_);
      while (std::chrono::steady_clock::now() < until) {
      }
    }
    if (allocate_) garbage_ = std::make_unique<double[]>(16);
    auto& message = output_.write();
    message.header = {context.time_ns, static_cast<std::uint32_t>(n),
                      omniflow::Frame::kUnspecified};
    message.value = start_ + step_ * static_cast<double>(n);
    if (n == finish_at_) return omniflow::Status::finished("finished on request");
    return omniflow::Status::ok();
  }
  omniflow::Status stop() override {
    if (!stop_marker_.empty()) std::ofstream(stop_marker_) << "stopped\n";
    return omniflow::Status::ok();
  }

 private:
  double start_ = 0;
  double step_ = 1;
  std::int64_t fail_at_ = -1;
  std::int64_t throw_at_ = -1;
  std::int64_t finish_at_ = -1;
  std::int64_t busy_ns_ = 0;
  std::int64_t busy_every_ = 1;
  bool allocate_ = false;
  bool fail_start_ = false;
  std::string start_marker_;
  std::string stop_marker_;
  std::unique_ptr<double[]> garbage_;
  omniflow::Output<omniflow::Scalar> output_;
};
}  // namespace

OMNIFLOW_PLUGIN(CounterSource, "counter_source", "1.0.0",
                "Test fixture: counter that misbehaves on request", kParams, kPorts)
